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

Runs --jobs (2) at a time on distinct LCM ports, lockstep, as one dependency graph: each
identification run, then its fits as soon as its log is written, then the tracking runs
that use a fit as soon as it is written (the tracking runs with no fit fill the gaps);
metrics (build/controller/pea_metrics, cross-checked against numpy on the same log) with
each tracking run; then the tables, the orderings each paper claims
(ok / NOT MET), the PNG figures and a Markdown summary in --out.
Exit status: 0 every ordering holds, 1 an ordering is not met or a run failed,
2 bad usage."""
import argparse
import configparser
import glob
import heapq
import itertools
import json
import os
import queue
import shutil
import subprocess
import sys
import threading
import time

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


# run_graph priorities, lowest first: a fit unblocks tracking runs, an identification run
# unblocks fits; a tracking run unblocks nothing. Runs of one kind: the longest first
# (run_priority), so that no long run is left to the end to run alone.
PRIORITY_FIT, PRIORITY_IDENT, PRIORITY_TRACK = 0, 1, 2


def run_priority(kind, exp):
    return (kind, -exp.duration_s)


def run_graph(workers, tasks):
    """Runs (priority, fn) tasks on `workers` threads, the lowest priority first (then in
    the order given; a priority is anything that orders, e.g. a tuple); each fn returns the (priority, fn) tasks it unblocks. Returns when
    every task, and every task they unblocked, has run. An exception in a task ends the
    run with it, after the tasks already running have finished."""
    ready, lock, seq = [], threading.Condition(), itertools.count()
    state = {"pending": 0, "error": None}

    def push(items):
        for prio, fn in items:
            heapq.heappush(ready, (prio if isinstance(prio, tuple) else (prio,), next(seq), fn))
            state["pending"] += 1
        lock.notify_all()

    def worker():
        while True:
            with lock:
                while not ready and state["pending"] and state["error"] is None:
                    lock.wait()
                if not ready or state["error"] is not None:
                    return
                _, _, fn = heapq.heappop(ready)
            try:
                more = fn() or []
                with lock:
                    push(more)
            except BaseException as err:  # noqa: BLE001 - handed to the caller below
                with lock:
                    state["error"] = state["error"] or err
            with lock:
                state["pending"] -= 1
                lock.notify_all()

    with lock:
        push(tasks)
    threads = [threading.Thread(target=worker) for _ in range(workers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if state["error"] is not None:
        raise state["error"]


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

    def run_loop(self, exp, log, extra_configs, plant_configs=None, label=None):
        """Runs exp, logging to log; plant_configs (default: its actuator and plant files)
        configure plant_sim, extra_configs are INIs applied after the experiment's own."""
        url = self.urls.get()
        try:
            cmd = [sys.executable, os.path.join(ROOT, "tools", "run_loop.py"), "--build", self.args.build,
                   "--log", log, "--duration-s", f"{exp.duration_s * self.args.duration_scale:g}",
                   "--lcm-url", url, "--quiet", "--timeout-s", "900"]
            for c in plant_configs or [exp.actuator] + exp.plants:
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
            self.say(f"[{n}/{self.total}] {label or exp.name}: {exp.duration_s * self.args.duration_scale:g} s simulated "
                     f"in {time.monotonic() - t:.1f} s wall{'' if ok else ' FAILED'}")
            if not ok:
                self.failures.append(failure_text(label or exp.name, p.returncode, p.stderr))
            return ok
        finally:
            self.urls.put(url)


class Retarget:
    """--actuator FILE: each paper's experiment moved from the preset it names to FILE.

    Measured, never assumed: every identification experiment runs twice, on its preset
    and on FILE, with the same voltage program mapped onto FILE's amplifier range; the
    ratio of the two logs' displacement spans is the length scale s of every experiment
    fitted to it. Then, by the units in the key names:
      *_V (amplifier voltages)  v -> min_V' + (v - min_V) kV, kV = span_V' / span_V
      *_m (lengths)             x s (identification runs: x 1, they are voltage programs)
      *_m_per_V (a gain)        x s / kV            *_V_per_m* (feedback gains) x kV / s
                                                    (keeps k G, G = s/kV G_preset, so the
                                                    loop gain, and its design, unchanged)
      [mpc] driver_gain         x kV (the driver's 0-10 V span stays); output_weight and
                                slack_weight / s^2 (their cost is in m^2)
    and a tracking reference that kept a margin above the preset's remanence keeps the
    margin (x s) above FILE's, both measured on the identification logs (the lowest
    displacement after the first full loading). plant_sim runs at the experiment's own
    sample period."""

    def __init__(self, build, actuator):
        self.build, self.actuator = build, os.path.abspath(actuator)
        self.label = os.path.splitext(os.path.basename(actuator))[0]
        self.ranges = {}
        self.user_V = self.amplifier_V(self.actuator, [])
        self.scales = {}  # identification path -> {"s", "kV", "remanence_m", "preset_remanence_m", ...}

    def amplifier_V(self, actuator, plants):
        """(min_V, max_V) of [amplifier], as plant_sim reads the files (its defaults, its checks)."""
        key = (actuator, tuple(plants))
        if key not in self.ranges:
            cmd = [os.path.join(self.build, "plant_sim", "plant_sim"), "--print-config"]
            for c in [actuator] + plants:
                cmd += ["--config", c]
            p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            if p.returncode != 0:
                raise ValueError(f"{actuator}: plant_sim refuses it: {p.stderr.strip()}")
            cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), strict=False)
            cp.read_string(p.stdout)
            lo, hi = float(cp["amplifier"]["min_V"]), float(cp["amplifier"]["max_V"])
            if not hi > lo:
                raise ValueError(f"{actuator}: [amplifier] max_V {hi:g} must exceed min_V {lo:g}")
            self.ranges[key] = (lo, hi)
        return self.ranges[key]

    def kV(self, exp):
        lo, hi = self.amplifier_V(exp.actuator, exp.plants)
        return (self.user_V[1] - self.user_V[0]) / (hi - lo)

    def plant_configs(self, exp, out_dir):
        """FILE, the experiment's plant overrides, and its sample period."""
        ini = os.path.join(out_dir, f"{exp.name}.{self.label}.plant.ini")
        with open(ini, "w") as f:
            f.write(f"; written by tools/report.py --actuator: {exp.name}'s sample period\n"
                    f"[plant]\nsample_period_s = {exp.sample_period_s:.12g}\n")
        return [self.actuator] + exp.plants + [ini]

    @staticmethod
    def reach(data):
        """(displacement span, remanence) of an identification log: max - min of y, and
        the lowest y after the first full loading (the first sample at 98 % of u's span)."""
        y, u = data["y"], data["u"]
        span_u = float(np.max(u) - np.min(u))
        k_peak = int(np.argmax(u >= np.min(u) + 0.98 * span_u))
        return float(np.max(y) - np.min(y)), float(np.min(y[k_peak:]))

    def measure(self, ident, preset_log, user_log):
        (span_p, rem_p), (span_u, rem_u) = self.reach(read_log(preset_log)), self.reach(read_log(user_log))
        if not span_p > 0 or not span_u > 0:
            raise RuntimeError(f"{ident.name}: no displacement span to scale by (preset {span_p:g} m, "
                               f"{self.label} {span_u:g} m)")
        self.scales[ident.path] = {"s": span_u / span_p, "kV": self.kV(ident), "span_m": span_u,
                                   "preset_span_m": span_p, "remanence_m": rem_u, "preset_remanence_m": rem_p}
        return self.scales[ident.path]

    def override(self, exp, out_dir):
        """The INI that moves exp onto FILE (written to out_dir), and its [reference] as run."""
        cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), interpolation=None, strict=False)
        cp.optionxform = str
        cp.read(exp.path)
        kV = self.kV(exp)
        lo, hi = self.amplifier_V(exp.actuator, exp.plants)
        if exp.kind == "identification":
            s, sc = 1.0, None
        else:
            if exp.identification not in self.scales:
                raise RuntimeError(f"{exp.name}: its identification run on {self.label} did not give a scale")
            sc = self.scales[exp.identification]
            s = sc["s"]
        lines, reference = [f"; written by tools/report.py --actuator {self.actuator}: {exp.name} with "
                            f"voltages x {kV:.6g} (amplifier span), lengths x {s:.6g}"], {}

        def scaled(key, text):
            values = [float(v) for v in text.split(",")]
            if key.endswith("_m_per_V"):
                values = [v * s / kV for v in values]
            elif "_V_per_m" in key:
                values = [v * kV / s for v in values]
            elif key.endswith("_V"):
                values = [self.user_V[0] + (v - lo) * kV for v in values]
            elif key.endswith("_m"):
                values = [v * s for v in values]
            elif key == "driver_gain":
                values = [v * kV for v in values]
            elif key in ("output_weight", "slack_weight"):
                values = [v / (s * s) for v in values]
            else:
                return None
            return ", ".join(f"{v:.12g}" for v in values)

        for section in ("controller", "feedforward", "reference", "mpc"):
            if not cp.has_section(section):
                continue
            body = []
            for key, text in cp[section].items():
                try:
                    new = scaled(key, text)
                except ValueError:
                    new = None
                if section == "reference":
                    reference[key] = new if new is not None else text
                if new is not None:
                    body.append(f"{key} = {new}")
            if section == "reference" and sc and "min_m" in cp[section] and "max_m" in cp[section]:
                lo_m = float(cp[section]["min_m"])
                if lo_m >= sc["preset_remanence_m"]:
                    keep = sc["remanence_m"] + s * (lo_m - sc["preset_remanence_m"])
                    if keep > float(reference["min_m"]):
                        reference["min_m"] = f"{keep:.12g}"
                        body = [b for b in body if not b.startswith("min_m ")] + [f"min_m = {keep:.12g}"]
                if float(reference["max_m"]) <= float(reference["min_m"]):
                    raise RuntimeError(f"{exp.name}: on {self.label} the reference {reference['min_m']} .. "
                                       f"{reference['max_m']} m has no span above its remanence "
                                       f"{sc['remanence_m']:.4g} m")
            if body:
                lines += [f"[{section}]"] + body
        ini = os.path.join(out_dir, f"{exp.name}.{self.label}.ini")
        with open(ini, "w") as f:
            f.write("\n".join(lines) + "\n")
        return ini, reference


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
            "u_ff": np.array([st[k].u_ff_V[0] if k in st else np.nan for k in ks]),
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
    if model in ("narx", "lstm"):
        # A network trained on the log by its trainer, which writes the weights and a summary.
        trainer, mpc_key = {"narx": ("train_narx.py", "narx_file"), "lstm": ("train_lstm_narx.py", "lstm_file")}[model]
        weights, summary = stem + ".txt", stem + ".summary.json"
        cmd = [sys.executable, os.path.join(ROOT, "tools", trainer), "--log", log, "-o", weights,
               "--summary", summary, "--curve", stem + ".curve.csv"] + (
            ["--print-every", "0"] if model == "narx" else []) + options
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        with open(stem + ".train.log", "w") as f:
            f.write(p.stdout)
        if p.returncode != 0:
            raise RuntimeError(f"{trainer} failed ({p.returncode}): {p.stdout[-400:]}")
        with open(override, "w") as f:
            f.write(f"[mpc]\n{mpc_key} = {weights}\n")
        s = json.load(open(summary))
        split = "/".join(str(n) for n in s["split"])
        if model == "narx":
            return override, (f"NARX MLP {'-'.join(str(n) for n in s['sizes'])} ({s['parameters']} parameters, "
                              f"{s['epochs']} epochs, split {split} rows); held-out "
                              f"test y(k+1) RMSE {s['test_rmse_um']:.4f} um, max {s['test_max_um']:.4f} um")
        return override, (f"LSTM NARX dense {','.join(str(n) for n in s['dense'])} + LSTM {s['lstm_units']} "
                          f"({s['parameters']} parameters, JAX {s['jax_version']}, {s['epochs']} epochs in "
                          f"{s['train_s']:.0f} s, best {s['best_epoch']}, split {split} "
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
    ap.add_argument("--actuator", metavar="FILE",
                    help="run the papers' experiments on this actuator INI instead of their presets: each "
                         "identification run on both, the voltages mapped to FILE's amplifier range, lengths "
                         "and gains scaled by the measured ratio of the two runs (see Retarget in this file); "
                         "the tables say FILE's name and the ranges run")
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
    if not exps:
        print("report: no experiments selected", file=sys.stderr)
        return 2
    by_path = {e.path: e for e in exps}
    retarget = None
    if args.actuator:
        try:
            retarget = Retarget(args.build, args.actuator)
        except (OSError, ValueError) as err:
            print(f"report: --actuator: {err}", file=sys.stderr)
            return 2
        unsized = [e.name for e in tracking if not e.identification]
        if unsized:
            print(f"report: --actuator: {', '.join(unsized)} name no identification run to size them by",
                  file=sys.stderr)
            return 2
    ident_paths = sorted({e.identification for e in tracking if e.identification and (
        e.identify != "none" or retarget)} | {e.path for e in exps if e.kind == "identification"})
    idents = [by_path.get(p) or Experiment(p) for p in ident_paths]
    runner = Runner(args, out)
    runner.total = len(idents) * (2 if retarget else 1) + len(tracking)
    print(f"report: {len(tracking)} tracking experiments, {len(idents)} identification runs, "
          f"{args.jobs} at a time, lockstep; logs in {logs}" + (f" (durations x {args.duration_scale:g})"
                                                                   if args.duration_scale != 1 else ""), flush=True)
    t_start = time.monotonic()

    # 1-3. identification runs, fits, tracking runs, as one dependency graph: a fit starts as
    # soon as its identification log is written and a tracking run as soon as its fit is, so
    # no core waits at a stage's end for the slowest run of the stage.
    ident_log = {e.path: os.path.join(logs, e.name + ".lcmlog") for e in idents}
    fits, results, good_ident = {}, {}, set()

    def fit_key(e):
        return (e.identification, e.identify, tuple(e.identify_options))

    ident_runs_left = {e.path: 2 if retarget else 1 for e in idents}
    ident_lock = threading.Lock()

    def do_ident(e, on_preset=False):
        """One identification run (with --actuator: on FILE, or on_preset on its preset);
        when its last run is in: the fits, and the tracking runs it sizes, that it unblocks."""
        log = ident_log[e.path].replace(".lcmlog", ".preset.lcmlog") if on_preset else ident_log[e.path]
        if retarget and not on_preset:
            ini, _ = retarget.override(e, logs)
            ok = runner.run_loop(e, log, [ini], retarget.plant_configs(e, logs), f"{e.name} on {retarget.label}")
        else:
            ok = runner.run_loop(e, log, [], label=f"{e.name} on its preset" if on_preset else None)
        with ident_lock:
            ident_runs_left[e.path] -= 1
            if not ok:
                ident_runs_left[e.path] = -1  # never unblocks
            if ident_runs_left[e.path] != 0:
                return []
        if retarget:
            try:
                sc = retarget.measure(e, ident_log[e.path].replace(".lcmlog", ".preset.lcmlog"), ident_log[e.path])
            except (RuntimeError, ValueError, OSError) as err:
                runner.failures.append(f"{e.name}: {err}")
                return []
            runner.say(f"{e.name}: {retarget.label} spans {sc['span_m'] * 1e6:.4g} um, its preset "
                       f"{sc['preset_span_m'] * 1e6:.4g} um: lengths x {sc['s']:.4g}, voltages x {sc['kV']:.4g}; "
                       f"remanence {sc['remanence_m'] * 1e6:.4g} um (preset {sc['preset_remanence_m'] * 1e6:.4g} um)")
        good_ident.add(e.path)
        keys = sorted({fit_key(t) for t in tracking if t.identify != "none" and t.identification == e.path})
        return [(PRIORITY_FIT, lambda k=k: do_fit(k)) for k in keys] + (
            [(run_priority(PRIORITY_TRACK, t), lambda t=t: do_track(t)) for t in tracking
             if t.identify == "none" and t.identification == e.path] if retarget else [])

    def do_fit(key):
        ipath, model, opts = key
        eid = os.path.splitext(os.path.basename(ipath))[0]
        try:
            fits[key] = identify(eid, model, list(opts), ident_log[ipath], logs, args.build)
            runner.say(f"identified {model} from {eid}: {fits[key][1]}")
        except (RuntimeError, SystemExit) as err:
            runner.failures.append(f"identify {model} from {eid}: {err}")
            return []
        return [(run_priority(PRIORITY_TRACK, t), lambda t=t: do_track(t)) for t in tracking
                if t.identify != "none" and fit_key(t) == key]

    def do_track(e):
        extra, plant, reference = [fits[fit_key(e)][0]] if e.identify != "none" else [], None, e.reference
        if retarget:
            try:
                ini, reference = retarget.override(e, logs)
            except RuntimeError as err:
                runner.failures.append(str(err))
                return []
            extra, plant = [ini] + extra, retarget.plant_configs(e, logs)
        log = os.path.join(logs, e.name + ".lcmlog")
        if not runner.run_loop(e, log, extra, plant):
            return []
        import loop_log
        try:
            data = read_log(log)
        except loop_log.LogError as err:  # a torn log: the run's result would be part of it
            runner.failures.append(f"{e.name}: {err}")
            return []
        m = metrics(args.build, log, e.metrics_from_s * args.duration_scale, data)
        if not m["numpy_agrees"]:
            runner.failures.append(f"{e.name}: pea_metrics and numpy disagree on the same log")
        if e.identify in ("narx", "lstm"):
            stem = os.path.join(logs, f"{os.path.splitext(os.path.basename(e.identification))[0]}.{e.identify}")
            m[e.identify] = json.load(open(stem + ".summary.json"))
        sel = data["t"] >= e.metrics_from_s * args.duration_scale - 1e-9
        m["step_median_us"] = float(np.nanmedian(data["step_us"][sel]))
        m["step_p99_us"] = float(np.nanpercentile(data["step_us"][sel], 99))
        results[e.name] = {"exp": e, "m": m, "data": data, "log": log, "fit": fits.get(fit_key(e), (None, ""))[1],
                           "reference": reference, "actuator": retarget.label if retarget else None}
        return []

    run_graph(args.jobs, [(run_priority(PRIORITY_IDENT, e), lambda e=e: do_ident(e)) for e in idents]
              + ([(run_priority(PRIORITY_IDENT, e), lambda e=e: do_ident(e, on_preset=True)) for e in idents]
                 if retarget else [])
              + ([] if retarget else [(run_priority(PRIORITY_TRACK, e), lambda e=e: do_track(e)) for e in tracking
                                       if e.identify == "none"]))
    for e in tracking:  # a run that never started because what it needed failed
        if e.name not in results and not any(f.startswith(e.name + ":") for f in runner.failures):
            runner.failures.append(f"{e.name}: not run: its identification run or its {e.identify} fit failed")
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
        f" --duration-scale {args.duration_scale:g}" if args.duration_scale != 1 else "") + (
        f" --actuator {args.actuator}" if args.actuator else "")
    moved = ""
    if retarget:
        moved = (f"## On {retarget.label}\n\nEvery experiment ran on `{retarget.actuator}` instead of the preset it "
                 f"names, moved by what its identification run measured on both (tools/report.py, Retarget): "
                 f"voltages mapped onto its amplifier's {retarget.user_V[0]:g}-{retarget.user_V[1]:g} V, lengths "
                 f"scaled by the ratio of the displacement spans, feedback gains by the inverse ratio of the "
                 f"static gains (the loop gain k G of each design kept), a tracking reference kept its margin "
                 f"above the remanence.\n\n| identification | preset span um | span um | lengths x | voltages x "
                 f"| preset remanence um | remanence um |\n|---|---|---|---|---|---|---|\n" + "".join(
                     f"| {os.path.splitext(os.path.basename(path))[0]} | {sc['preset_span_m'] * 1e6:.4g} | "
                     f"{sc['span_m'] * 1e6:.4g} | {sc['s']:.4g} | {sc['kV']:.4g} | "
                     f"{sc['preset_remanence_m'] * 1e6:.4g} | {sc['remanence_m'] * 1e6:.4g} |\n"
                     for path, sc in sorted(retarget.scales.items())) + "\n")
    header = (f"# Seed papers reproduced in simulation\n\nGenerated by `{cmd}` (tools/report.py) in "
              f"{wall_s:.0f} s wall on {os.cpu_count()} cores, {len(tracking)} tracking experiments and "
              f"{len(idents)} identification runs in lockstep, {args.jobs} at a time. Every model the "
              f"controllers use was fitted to a logged identification run on the simulated actuator"
              f"{' ' + retarget.label if retarget else ''} (never "
              f"read from its preset), with sensor noise and amplifier bandwidth on. Experiment files: "
              f"`config/experiments/seed*.ini`; the papers (seed 000 .. seed 004) and which file gives "
              f"which table: `docs/papers.md`.\n\n"
              f"**Orderings: {verdict}.**\n\n" + moved)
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
