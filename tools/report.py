#!/usr/bin/env python3
"""Reproduces every experiment of the four seed papers in simulation and prints each
table in the paper's own layout, our numbers beside the paper's (`./hil report`).

Every config/experiments/seed*.ini with an [experiment] section is one run:

  kind = identification   the paper's excitation, logged open loop on the simulated
                          actuator; the models are fitted to this log only
  kind = tracking         the paper's tracking experiment; `identify` names the model
                          fitted to the log of its `identification` file (linear |
                          bouc-wen | pi | mpi | memory-pi | arx | narx | none), which
                          reaches the controller through a small override INI (narx:
                          tools/train_narx.py on the log, 70/20/10 split, identify_options
                          passed to it; [mpc] narx_file)

with `actuator` (a preset) and `plant` (overrides: sensor noise) for plant_sim only,
`duration_s`, `metrics_from_s`, and `seed`, `table`, `row`, `column` placing it in its
paper's table; `worse_because` explains a number of ours worse than the paper's.
An [excitation] section (kind = triangle_steps: period_s, amplitude_m, steps_m,
step_hold_s, seed) makes the reference a CSV this tool writes before the run: seed
004's triangle with random steps added (the moves a NARX network must have seen to
predict for an MPC; tests/narx/simulate_hysteresis.py does the same to the voltage).

Stages (each two runs at a time on distinct LCM ports, lockstep): identification runs,
identification fits, tracking runs, metrics (build/controller/pea_metrics, cross-checked
against numpy on the same log), then the tables, the orderings each paper claims
(ok / NOT MET), the PNG figures and a Markdown summary in --out.
Exit status: 0 every ordering holds, 1 an ordering is not met or a run failed,
2 bad usage."""
import argparse
import configparser
import glob
import json
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm_url  # noqa: E402
import report_tables  # noqa: E402  (the papers' tables and orderings)
import report_plots  # noqa: E402

IDENTIFY_MODELS = ("none", "linear", "bouc-wen", "pi", "mpi", "memory-pi", "arx", "narx", "lstm")
# The [experiment] keys this tool reads: any other is a typo, refused with its line.
EXPERIMENT_KEYS = {"kind", "seed", "table", "row", "column", "actuator", "plant", "identification", "identify",
                   "identify_options", "duration_s", "metrics_from_s", "worse_because"} | {
                      f"worse_because_{i}" for i in range(2, 50)}


def key_line(path, section, key):
    """The line of path that sets [section] key (1-based), or 0."""
    current = None
    with open(path, errors="replace") as f:
        for n, line in enumerate(f, 1):
            text = line.strip()
            if text.startswith("[") and text.endswith("]"):
                current = text[1:-1].strip()
            elif current == section and "=" in text and text.split("=", 1)[0].strip() == key:
                return n
    return 0


class Experiment:
    """One config/experiments file: its [experiment] section, paths resolved."""

    def __init__(self, path):
        cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), interpolation=None, strict=False)
        cp.optionxform = str
        try:
            cp.read(path)
        except configparser.Error as err:
            raise ValueError(f"{path}: {err}") from None
        if not cp.has_section("experiment"):
            raise ValueError(f"{path}: no [experiment] section")
        s = dict(cp["experiment"])
        for key in s:
            if key not in EXPERIMENT_KEYS:
                raise ValueError(f"{path}:{key_line(path, 'experiment', key)}: [experiment] unknown key '{key}' "
                                 f"(keys: {', '.join(sorted(k for k in EXPERIMENT_KEYS if '_because_' not in k))}, "
                                 f"worse_because_2 ...)")
        here = os.path.dirname(os.path.abspath(path))

        def rel(p):
            return os.path.normpath(os.path.join(here, p.strip()))

        self.path = os.path.abspath(path)
        self.name = os.path.splitext(os.path.basename(path))[0]
        self.kind = s.get("kind", "")
        if self.kind not in ("identification", "tracking"):
            raise ValueError(f"{path}: [experiment] kind must be identification or tracking")
        self.seed = s.get("seed", "")
        self.table = s.get("table", "")
        self.row = s.get("row", self.name)
        self.column = s.get("column", "")
        self.actuator = rel(s["actuator"])
        self.plants = [rel(p) for p in s.get("plant", "").split(",") if p.strip()]
        self.identification = rel(s["identification"]) if s.get("identification") else None
        self.identify = s.get("identify", "none")
        if self.identify not in IDENTIFY_MODELS:
            raise ValueError(f"{path}: identify = {self.identify}: not one of {', '.join(IDENTIFY_MODELS)}")
        if self.identify != "none" and not self.identification:
            raise ValueError(f"{path}: identify = {self.identify} needs an identification file")
        self.identify_options = s.get("identify_options", "").split()
        self.duration_s = float(s["duration_s"])
        self.metrics_from_s = float(s.get("metrics_from_s", "0"))
        # worse_because, worse_because_2, ...: one reason over several short lines
        self.worse_because = " ".join(
            [s.get("worse_because", "")] + [s[f"worse_because_{i}"] for i in range(2, 50) if f"worse_because_{i}" in s]).strip()
        self.reference = dict(cp["reference"]) if cp.has_section("reference") else {}
        self.excitation = dict(cp["excitation"]) if cp.has_section("excitation") else None
        self.sample_period_s = float(cp["controller"].get("sample_period_s", "1e-4")) if cp.has_section(
            "controller") else 1e-4
        for p in [self.actuator] + self.plants + ([self.identification] if self.identification else []):
            if not os.path.isfile(p):
                raise ValueError(f"{path}: no such file: {p}")


def failure_text(name, returncode, stderr):
    """A failed run as the report shows it: all of its stderr, one indented line each (the
    node's own error comes first, run_loop's summary last: a cut would lose one)."""
    return f"{name}: run_loop exit {returncode}:" + "".join(f"\n    {line}" for line in stderr.strip().splitlines())


def job_url(url, port_base, i):
    """The LCM URL of the i-th concurrent run: the user's udpm URL (group, options) on
    its port + i, or the report's own group on port_base + i; another provider as given
    (it is the user's to keep runs apart)."""
    if not url:
        return f"udpm://239.255.76.67:{port_base + i}?ttl=0"
    if not url.startswith("udpm://"):
        return url
    network, q, options = url[len("udpm://"):].partition("?")
    addr, _, port = network.partition(":")
    return f"udpm://{addr or '239.255.76.67'}:{int(port or 7667) + i}{q}{options}"


class Runner:
    """Runs the nodes (tools/run_loop.py) two at a time, each on its own port."""

    def __init__(self, args, out):
        self.args, self.out = args, out
        self.urls = queue.Queue()
        for i in range(args.jobs):
            self.urls.put(job_url(args.lcm_url, args.port_base, i))
        self.lock = threading.Lock()
        self.done = 0
        self.total = 0
        self.t0 = time.monotonic()
        self.failures = []

    def say(self, text):
        with self.lock:
            print(f"[{time.monotonic() - self.t0:6.1f} s] {text}", flush=True)

    def env(self):
        e = dict(os.environ)
        e["PYTHONPATH"] = os.path.join(self.args.build, "python") + (":" + e["PYTHONPATH"] if e.get(
            "PYTHONPATH") else "")
        return e

    def run_loop(self, exp, log, extra_configs):
        url = self.urls.get()
        try:
            cmd = [sys.executable, os.path.join(ROOT, "tools", "run_loop.py"), "--build", self.args.build,
                   "--log", log, "--duration-s", f"{exp.duration_s * self.args.duration_scale:g}",
                   "--lcm-url", url, "--quiet", "--timeout-s", "900"]
            for c in [exp.actuator] + exp.plants:
                cmd += ["--plant-config", c]
            if exp.excitation:
                extra_configs = extra_configs + [excitation_reference(exp, os.path.dirname(log))]
            for c in [exp.path] + extra_configs:
                cmd += ["--config", c]
            t = time.monotonic()
            p = subprocess.run(cmd, env=self.env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            with self.lock:
                self.done += 1
                n = self.done
            ok = p.returncode == 0
            self.say(f"[{n}/{self.total}] {exp.name}: {exp.duration_s * self.args.duration_scale:g} s simulated "
                     f"in {time.monotonic() - t:.1f} s wall{'' if ok else ' FAILED'}")
            if not ok:
                self.failures.append(failure_text(exp.name, p.returncode, p.stderr))
            return ok
        finally:
            self.urls.put(url)


def excitation_reference(exp, out_dir):
    """[excitation] kind = triangle_steps: writes the reference CSV (one row per sample,
    t_s, r_m) and an override INI pointing the controller at it; returns the INI."""
    x = exp.excitation
    if x.get("kind") != "triangle_steps":
        raise ValueError(f"{exp.path}: [excitation] kind must be triangle_steps")
    Ts = exp.sample_period_s
    n = int(round(exp.duration_s / Ts)) + 10
    t = np.arange(n) * Ts
    period, amp = float(x["period_s"]), float(x["amplitude_m"])
    p = (t / period) % 1.0
    r = amp * np.where(p < 0.5, 2 * p, 2 - 2 * p)
    steps, hold = float(x.get("steps_m", "0")), max(1, int(round(float(x.get("step_hold_s", "0.01")) / Ts)))
    if steps > 0:
        # levels held 1 .. 2 hold samples (uniform), as simulate_hysteresis.py
        rng = np.random.default_rng(int(x.get("seed", "1")))
        pert, k = np.zeros(n), 0
        while k < n:
            length = int(rng.integers(1, 2 * hold + 1))
            pert[k:k + length] = rng.uniform(-steps, steps)
            k += length
        r = np.clip(r + pert, 0.0, amp)
    csv = os.path.join(out_dir, exp.name + ".reference.csv")
    np.savetxt(csv, np.column_stack([t, r]), delimiter=",", header="t_s,r_m", comments="", fmt="%.9g")
    ini = os.path.join(out_dir, exp.name + ".reference.ini")
    with open(ini, "w") as f:
        f.write(f"; written by tools/report.py from [excitation] of {os.path.basename(exp.path)}\n"
                f"[reference]\nkind = csv\ncsv_path = {csv}\n")
    return ini


def read_log(path, prefix="PEA_"):
    """(t_s, r_m, y_m, u_V, u_ff_V, step_us) per sample index, from the stock lcm.EventLog."""
    import loop_log
    run = loop_log.read(path, prefix)
    ks = run.common("y", "r", "u")
    st = run.status
    return {"t": np.array([run.t[k] for k in ks]), "r": np.array([run.r[k] for k in ks]),
            "y": np.array([run.y[k] for k in ks]), "u": np.array([run.u[k] for k in ks]),
            "u_ff": np.array([st[k].u_ff_V if k in st else np.nan for k in ks]),
            "step_us": np.array([st[k].step_time_us if k in st else np.nan for k in ks])}


def identify(exp_id, model, options, log, out_dir, build):
    """Fits `model` to the identification log; returns (override INI path, fit summary)."""
    import identify_from_log as ifl  # read_pairs, fit_arx (the controller's tested helpers)
    t, u, y = ifl.read_pairs(log, "PEA_")
    stem = os.path.join(out_dir, f"{exp_id}.{model}")
    override = stem + ".use.ini"
    if model == "linear":
        # Least squares through the origin: y = g u. The open-loop operator's inverse.
        g = float(np.dot(u, y) / np.dot(u, u))
        fit_rmse = float(np.sqrt(np.mean((y - g * u) ** 2)))
        with open(override, "w") as f:
            f.write(f"; fitted by tools/report.py to {os.path.basename(log)}\n[feedforward]\ngain_m_per_V = {g:.12g}\n")
        return override, f"linear gain {g * 1e6:.4f} um/V, fit RMSE {fit_rmse * 1e6:.3f} um"
    if model == "arx":
        a, b, period, rmse = ifl.fit_arx(t, u, y, 1, 1, 1)
        with open(stem + ".ini", "w") as f:
            f.write(f"# ARX(1,1) fitted by tools/report.py to {os.path.basename(log)}, one-step RMSE {rmse:.4g} m\n"
                    f"[model]\nkind = arx\na = {', '.join(f'{v:.12g}' for v in a)}\n"
                    f"b = {', '.join(f'{v:.12g}' for v in b)}\nsample_period_s = {period:.12g}\n")
        with open(override, "w") as f:
            f.write(f"[mpc]\nmodel_file = {stem}.ini\n")
        return override, (f"ARX(1,1) a = {a[0]:.5f}, b = {b[0] * 1e6:.5f} um/V (static gain "
                          f"{b[0] / (1 - a[0]) * 1e6:.4f} um/V), one-step RMSE {rmse * 1e9:.2f} nm")
    if model == "narx":
        weights, summary = stem + ".txt", stem + ".summary.json"
        cmd = [sys.executable, os.path.join(ROOT, "tools", "train_narx.py"), "--log", log, "-o", weights,
               "--summary", summary, "--curve", stem + ".curve.csv", "--print-every", "0"] + options
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"train_narx failed ({p.returncode}): {p.stdout[-400:]}")
        with open(override, "w") as f:
            f.write(f"[mpc]\nnarx_file = {weights}\n")
        s = json.load(open(summary))
        return override, (f"NARX MLP {'-'.join(str(n) for n in s['sizes'])} ({s['parameters']} parameters, "
                          f"{s['epochs']} epochs, split {'/'.join(str(n) for n in s['split'])} rows); held-out "
                          f"test y(k+1) RMSE {s['test_rmse_um']:.4f} um, max {s['test_max_um']:.4f} um")
    if model == "lstm":
        weights, summary = stem + ".txt", stem + ".summary.json"
        cmd = [sys.executable, os.path.join(ROOT, "tools", "train_lstm_narx.py"), "--log", log, "-o", weights,
               "--summary", summary, "--curve", stem + ".curve.csv"] + options
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        with open(stem + ".train.log", "w") as f:
            f.write(p.stdout)
        if p.returncode != 0:
            raise RuntimeError(f"train_lstm_narx failed ({p.returncode}): {p.stdout[-400:]}")
        with open(override, "w") as f:
            f.write(f"[mpc]\nlstm_file = {weights}\n")
        s = json.load(open(summary))
        return override, (f"LSTM NARX dense {','.join(str(n) for n in s['dense'])} + LSTM {s['lstm_units']} "
                          f"({s['parameters']} parameters, JAX {s['jax_version']}, {s['epochs']} epochs in "
                          f"{s['train_s']:.0f} s, best {s['best_epoch']}, split {'/'.join(str(n) for n in s['split'])} "
                          f"rows); held-out test y(k+1) RMSE {s['test_rmse_um']:.4f} um, max {s['test_max_um']:.4f} um")
    csv = stem + ".csv"
    np.savetxt(csv, np.column_stack([t, u, y]), delimiter=",", header="t_s,u_V,y_m", comments="", fmt="%.12g")
    cmd = [os.path.join(build, "hysteresis", "pea_identify"), "--model", model, "--csv", csv, "--out",
           stem + ".ini", "--zero-start"] + options
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"pea_identify failed ({p.returncode}): {p.stdout[-400:]}")
    with open(override, "w") as f:
        f.write(f"[feedforward]\nparams_file = {stem}.ini\n")
    fit = next((ln[2:].strip() for ln in open(stem + ".ini") if ln.startswith("# Fit:")), "")
    return override, f"{model} {' '.join(options)} ({fit})".replace(" ()", "")


def metrics(build, log, from_s, data):
    """pea_metrics --json on the log, with RMSE and max |e| recomputed by numpy."""
    p = subprocess.run([os.path.join(build, "controller", "pea_metrics"), "--json", "--from-s", f"{from_s:g}", log],
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, check=True)
    m = json.loads(p.stdout)
    sel = data["t"] >= from_s - 1e-9
    e = data["r"][sel] - data["y"][sel]
    rmse, emax = float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))
    m["mean_abs_error_m"] = float(np.mean(np.abs(e)))
    m["numpy_agrees"] = bool(abs(rmse - m["rmse_m"]) <= 1e-6 * rmse + 1e-15
                             and abs(emax - m["max_abs_error_m"]) <= 1e-6 * emax + 1e-15
                             and int(np.sum(sel)) == m["samples"])
    m["loop_width_m"] = report_tables.loop_width(data["r"][sel], data["y"][sel])
    return m


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.environ.get("PEA_BUILD_DIR", os.path.join(ROOT, "build")))
    ap.add_argument("--out", help="folder for logs, fits, figures and README.md (default out/report-DATE)")
    ap.add_argument("--publish", metavar="DIR", help="also copy README.md and the figures there (docs/report)")
    ap.add_argument("--only", action="append", default=[],
                    help="only experiment files whose name starts with this (repeatable), e.g. seed004")
    ap.add_argument("--experiments", default=os.path.join(ROOT, "config", "experiments"))
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2: one per core)")
    ap.add_argument("--lcm-url", type=lcm_url.argument, default=os.environ.get("LCM_DEFAULT_URL"),
                    help="LCM URL of the runs (default $LCM_DEFAULT_URL, else udpm://239.255.76.67:PORT-BASE"
                         "?ttl=0): run i of the --jobs at a time uses its port + i, the same group and "
                         "options (a udpm URL without a port: LCM's 7667)")
    ap.add_argument("--port-base", type=int, default=7680,
                    help="without --lcm-url / $LCM_DEFAULT_URL: LCM udpm ports port-base .. port-base+jobs-1")
    ap.add_argument("--duration-scale", type=float, default=1.0, help="scale every duration (quick looks)")
    args = ap.parse_args(argv)
    if args.jobs < 1 or args.duration_scale <= 0:
        ap.error("--jobs >= 1 and --duration-scale > 0")
    for b in ("plant_sim/plant_sim", "controller/controller", "logger/logger", "controller/pea_metrics",
              "hysteresis/pea_identify"):
        if not os.access(os.path.join(args.build, b), os.X_OK):
            print(f"report: {b} not built in {args.build}", file=sys.stderr)
            return 2
    sys.path.insert(0, os.path.join(args.build, "python"))  # the generated pea types
    out = os.path.abspath(args.out or os.path.join(ROOT, "out", time.strftime("report-%Y%m%d-%H%M%S")))
    logs = os.path.join(out, "logs")
    os.makedirs(logs, exist_ok=True)

    files = sorted(glob.glob(os.path.join(args.experiments, "seed*.ini")))
    exps, skipped = [], []
    for f in files:
        try:
            e = Experiment(f)
        except KeyError as err:
            print(f"report: {f}: [experiment] lacks {err}", file=sys.stderr)
            return 2
        except ValueError as err:
            if "no [experiment] section" in str(err):
                skipped.append(os.path.basename(f))
                continue
            print(f"report: {err}", file=sys.stderr)
            return 2
        if not args.only or any(e.name.startswith(o) for o in args.only):
            exps.append(e)
    tracking = [e for e in exps if e.kind == "tracking"]
    if not tracking:
        print("report: no tracking experiments selected", file=sys.stderr)
        return 2
    by_path = {e.path: e for e in exps}
    ident_paths = sorted({e.identification for e in tracking if e.identification and e.identify != "none"})
    idents = [by_path.get(p) or Experiment(p) for p in ident_paths]
    runner = Runner(args, out)
    runner.total = len(idents) + len(tracking)
    print(f"report: {len(tracking)} tracking experiments, {len(idents)} identification runs, "
          f"{args.jobs} at a time, lockstep; logs in {logs}" + (f" (durations x {args.duration_scale:g})"
                                                                   if args.duration_scale != 1 else ""), flush=True)
    t_start = time.monotonic()

    # 1. identification runs
    ident_log = {e.path: os.path.join(logs, e.name + ".lcmlog") for e in idents}
    with ThreadPoolExecutor(args.jobs) as pool:
        ok = list(pool.map(lambda e: runner.run_loop(e, ident_log[e.path], []), idents))
    good_ident = {e.path for e, k in zip(idents, ok) if k}

    # 2. fits, one per (identification, model, options)
    fits = {}
    jobs_fit = sorted({(e.identification, e.identify, tuple(e.identify_options)) for e in tracking
                       if e.identify != "none" and e.identification in good_ident})

    def do_fit(key):
        ipath, model, opts = key
        eid = os.path.splitext(os.path.basename(ipath))[0]
        try:
            fits[key] = identify(eid, model, list(opts), ident_log[ipath], logs, args.build)
            runner.say(f"identified {model} from {eid}: {fits[key][1]}")
        except (RuntimeError, SystemExit) as err:
            runner.failures.append(f"identify {model} from {eid}: {err}")
    with ThreadPoolExecutor(args.jobs) as pool:
        list(pool.map(do_fit, jobs_fit))

    # 3. tracking runs
    results = {}

    def do_track(e):
        extra = []
        if e.identify != "none":
            key = (e.identification, e.identify, tuple(e.identify_options))
            if key not in fits:
                runner.failures.append(f"{e.name}: no identified {e.identify} model")
                return
            extra = [fits[key][0]]
        log = os.path.join(logs, e.name + ".lcmlog")
        if not runner.run_loop(e, log, extra):
            return
        import loop_log
        try:
            data = read_log(log)
        except loop_log.LogError as err:  # a torn log: the run's result would be part of it
            runner.failures.append(f"{e.name}: {err}")
            return
        m = metrics(args.build, log, e.metrics_from_s * args.duration_scale, data)
        if not m["numpy_agrees"]:
            runner.failures.append(f"{e.name}: pea_metrics and numpy disagree on the same log")
        if e.identify in ("narx", "lstm"):
            stem = os.path.join(logs, f"{os.path.splitext(os.path.basename(e.identification))[0]}.{e.identify}")
            m[e.identify] = json.load(open(stem + ".summary.json"))
        sel = data["t"] >= e.metrics_from_s * args.duration_scale - 1e-9
        m["step_median_us"] = float(np.nanmedian(data["step_us"][sel]))
        m["step_p99_us"] = float(np.nanpercentile(data["step_us"][sel], 99))
        results[e.name] = {"exp": e, "m": m, "data": data, "log": log,
                           "fit": fits.get((e.identification, e.identify, tuple(e.identify_options)), (None, ""))[1]}
    with ThreadPoolExecutor(args.jobs) as pool:
        list(pool.map(do_track, tracking))
    wall_s = time.monotonic() - t_start

    # 4. tables, orderings, figures, Markdown
    ident_data = {}
    for e in idents:
        if e.path in good_ident:
            ident_data[e.path] = ident_data[e.seed] = read_log(ident_log[e.path])  # by file; by seed: the last
    text, md, orderings = report_tables.render(results, ident_data)
    print(text)
    figures = report_plots.plot_all(results, ident_data, out)
    for f in runner.failures:
        print(f"FAILED {f}")
    all_ok = not runner.failures and all(ok for _, ok in orderings)
    verdict = ("NOT all met" if not all_ok else "all hold" if orderings else
               "none judged (the rows a paper compares were not all run here)")
    cmd = "./hil report" + "".join(f" --only {o}" for o in args.only) + (
        f" --duration-scale {args.duration_scale:g}" if args.duration_scale != 1 else "")
    header = (f"# Seed papers reproduced in simulation\n\nGenerated by `{cmd}` (tools/report.py) in "
              f"{wall_s:.0f} s wall on {os.cpu_count()} cores, {len(tracking)} tracking experiments and "
              f"{len(idents)} identification runs in lockstep, {args.jobs} at a time. Every model the "
              f"controllers use was fitted to a logged identification run on the simulated actuator (never "
              f"read from its preset), with sensor noise and amplifier bandwidth on. Experiment files: "
              f"`config/experiments/seed*.ini`; the papers (seed 000 .. seed 004) and which file gives "
              f"which table: `docs/papers.md`.\n\n"
              f"**Orderings: {verdict}.**\n\n")
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write(header + md + "".join(f"\nFAILED {x}\n" for x in runner.failures)
                + "\n## Figures\n\n" + "".join(f"![{os.path.basename(p)}]({os.path.basename(p)})\n\n"
                                               for p in figures))
    summary = {name: {k: v for k, v in r["m"].items()} for name, r in results.items()}
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump({"wall_s": wall_s, "orderings": orderings, "metrics": summary,
                   "failures": runner.failures}, f, indent=1)
    if args.publish:
        os.makedirs(args.publish, exist_ok=True)
        for p in [os.path.join(out, "README.md")] + figures:
            shutil.copy(p, args.publish)
    print(f"report: {wall_s:.0f} s wall; summary {os.path.join(out, 'README.md')}; figures in {out}"
          + (f"; published to {args.publish}" if args.publish else ""))
    print(f"report: orderings {verdict}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
