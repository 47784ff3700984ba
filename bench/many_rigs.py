#!/usr/bin/env python3
"""Many rigs on one network (issue 24, part 3): N independent rigs (plant_sim in real
time at 1 kHz + controller, bench/many_rigs.ini, one channel prefix each: R00_, R01_,
...) on one LCM multicast group, recorded by one logger, then by two loggers splitting
the rigs by channel regex (even / odd rig numbers). N doubles from 1 while the last N
held: every rig's deadline misses at most --max-late-share of its samples, no message
lost (the loggers' seq gaps and their own drops), every process exit 0.

Per N: deadline misses (plant_sim's late samples: a command not there by the next
deadline), overruns, messages lost, the logger's CPU (its rusage) per message and per
rig, against the same figures at N = 1 measured in the same run (the floor). Writes a
PNG of cost against N (--plot). Prints "summary:" rows for ./hil bench.

  many_rigs.py --build BUILD [--lcm-url URL] [--duration-s S] [--max-rigs N] [--plot PNG]
"""
import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
LOGGER_LINE = re.compile(r"logger: (\d+) events, .*?; (\d+) messages missing \(seq gaps\) in (\d+) streams; "
                         r"(\d+) dropped by the logger")
PLANT_LINE = re.compile(r"plant_sim: (\d+) samples, (\d+) late, (\d+) overruns, (\d+) command timeouts")


def wait_rusage(p, timeout_s):
    """Waits for p (killed after timeout_s) and returns its CPU seconds (user + system),
    from wait4."""
    t_end = time.monotonic() + timeout_s
    while True:
        pid, status, ru = os.wait4(p.pid, os.WNOHANG)
        if pid:
            p.returncode = os.waitstatus_to_exitcode(status)
            return ru.ru_utime + ru.ru_stime
        if time.monotonic() > t_end:
            p.kill()
            t_end = float("inf")
        time.sleep(0.02)


def run(args, n_rigs, regexes, tmp):
    """One run of n_rigs rigs and one logger per regex: a dict of what was measured."""
    b, url = args.build, args.lcm_url
    cfg = ["--config", os.path.join(HERE, "many_rigs.ini")]
    loggers = []
    for i, rx in enumerate(regexes):
        path = os.path.join(tmp, f"n{n_rigs}_{len(regexes)}_{i}.lcmlog")
        out = open(path + ".out", "w+")
        p = subprocess.Popen([f"{b}/logger/logger", "-o", path, "--channels", rx, "--lcm-url", url],
                             stdout=out, stderr=subprocess.STDOUT)
        loggers.append((p, path, out))
    # Each logger writes its metadata event first: it is subscribed from then on.
    t_end = time.monotonic() + 30
    while not all(os.path.exists(pa) and os.path.getsize(pa) > 0 for _, pa, _ in loggers):
        if time.monotonic() > t_end:
            raise RuntimeError("a logger did not start within 30 s")
        time.sleep(0.05)
    rigs = []
    for r in range(n_rigs):
        prefix = ["--channel-prefix", f"R{r:02d}_", "--lcm-url", url]
        out = open(os.path.join(tmp, f"rig{r}.out"), "w+")
        c = subprocess.Popen([f"{b}/controller/controller", *cfg, "--exit-after-run", *prefix],
                             stdout=out, stderr=subprocess.STDOUT)
        p = subprocess.Popen([f"{b}/plant_sim/plant_sim", *cfg, "--mode", "realtime", "--duration-s",
                              str(args.duration_s), "--wait-for", "controller", "--insecure", *prefix],
                             stdout=out, stderr=subprocess.STDOUT)
        rigs.append((c, p, out))
    res = {"n": n_rigs, "loggers": len(regexes), "samples": 0, "late": 0, "overruns": 0, "failed": [],
           "cpu_rigs_s": 0.0}
    for r, (c, p, out) in enumerate(rigs):
        res["cpu_rigs_s"] += wait_rusage(p, args.duration_s + 60) + wait_rusage(c, 30)
        out.seek(0)
        text = out.read()
        m = PLANT_LINE.search(text)
        if p.returncode != 0 or c.returncode != 0 or not m:
            res["failed"].append(f"rig {r}: plant_sim exit {p.returncode}, controller exit {c.returncode}")
            continue
        res["samples"] += int(m.group(1))
        res["late"] += int(m.group(2))
        res["overruns"] += int(m.group(3))
    res["events"] = res["lost"] = 0
    res["cpu_logger_s"] = 0.0
    for p, path, out in loggers:
        p.send_signal(signal.SIGTERM)
        res["cpu_logger_s"] += wait_rusage(p, 60)
        out.seek(0)
        m = LOGGER_LINE.search(out.read())
        if p.returncode != 0 or not m:
            res["failed"].append(f"logger {path}: exit {p.returncode}")
            continue
        res["events"] += int(m.group(1))
        res["lost"] += int(m.group(2)) + int(m.group(4))
        os.unlink(path)
    expected = n_rigs * round(args.duration_s * 1000)
    if res["samples"] < expected and not res["failed"]:
        res["failed"].append(f"{res['samples']} samples of {expected}")
    res["late_share"] = res["late"] / max(1, res["samples"])
    res["us_per_msg"] = 1e6 * res["cpu_logger_s"] / max(1, res["events"])
    res["logger_share_per_rig"] = res["cpu_logger_s"] / args.duration_s / n_rigs
    res["held"] = not res["failed"] and res["lost"] == 0 and res["late_share"] <= args.max_late_share
    return res


def line(r, floor):
    return (f"{r['n']:3d} rigs, {r['loggers']} logger(s): {r['samples']:7d} samples, late {100 * r['late_share']:6.2f} % "
            f"({r['overruns']} overruns), {r['lost']} lost; logger {r['events']} messages, "
            f"{r['us_per_msg']:.2f} us CPU each ({r['us_per_msg'] / floor['us_per_msg']:.2f}x N = 1's), "
            f"{100 * r['logger_share_per_rig']:.2f} % of a core per rig; rigs {100 * r['cpu_rigs_s'] / args_g.duration_s / r['n']:.1f} % "
            f"of a core each; {'held' if r['held'] else 'NOT held: ' + '; '.join(r['failed'] or ['late or lost'])}")


def plot(path, one, two):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for runs, label in ((one, "one logger"), (two, "two loggers")):
        if runs:
            ns = [r["n"] for r in runs]
            a1.plot(ns, [r["us_per_msg"] for r in runs], "o-", label=label)
            a2.plot(ns, [100 * r["late_share"] for r in runs], "o-", label=label)
    for a, y in ((a1, "logger CPU per message [us]"), (a2, "deadline misses [% of samples]")):
        a.set_xscale("log", base=2)
        a.set_xticks([r["n"] for r in one])
        a.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        a.set_xlabel("rigs on one network (1 kHz each)")
        a.set_ylabel(y)
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=100)


def main():
    global args_g
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--lcm-url", default="udpm://239.255.76.67:27260?ttl=0")
    ap.add_argument("--duration-s", type=float, default=5.0, help="each run's simulated = wall time (default 5)")
    ap.add_argument("--max-rigs", type=int, default=32, help="stop doubling here (default 32)")
    ap.add_argument("--max-late-share", type=float, default=0.01,
                    help="deadline misses a rig may have and still hold (default 0.01)")
    ap.add_argument("--plot", default="out/bench/many_rigs.png", help="PNG of cost against N")
    args = args_g = ap.parse_args()
    one, two = [], []
    with tempfile.TemporaryDirectory(prefix="pea-many-rigs-") as tmp:
        n = 1
        while n <= args.max_rigs:
            one.append(run(args, n, [".*"], tmp))
            print(line(one[-1], one[0]), flush=True)
            two.append(run(args, n, ["R[0-9][02468]_.*", "R[0-9][13579]_.*"], tmp))
            print(line(two[-1], one[0]), flush=True)
            if not (one[-1]["held"] or two[-1]["held"]):
                break
            n *= 2
    if args.plot:
        plot(args.plot, one, two)
        print(f"plot: {args.plot}")
    for runs, label in ((one, "one logger"), (two, "two loggers by regex")):
        held = [r for r in runs if r["held"]]
        best = held[-1] if held else None
        stop = runs[-1] if not runs[-1]["held"] else None   # where the doubling stopped
        why = ("; at " + str(stop["n"]) + ": late " + f"{100 * stop['late_share']:.1f} %, {stop['lost']} lost"
               + (", " + "; ".join(stop["failed"]) if stop["failed"] else "")) if stop else \
            f"; every N up to {runs[-1]['n']} held"
        value = (f"largest N held {best['n'] if best else 0} (late {100 * best['late_share']:.2f} %, "
                 f"logger {best['us_per_msg']:.2f} us CPU/message = {best['us_per_msg'] / one[0]['us_per_msg']:.2f}x "
                 f"N = 1's){why}" if best else f"none held{why}")
        print(f"summary: rigs on one network at 1 kHz, {label} | {value} | late <= "
              f"{100 * args.max_late_share:g} %, 0 lost | {'met' if best else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
