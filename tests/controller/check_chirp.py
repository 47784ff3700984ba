#!/usr/bin/env python3
"""[reference] kind = chirp over real processes: config/experiments/chirp_frf.ini, its
sweep shortened here (--sweep-s, --end-frequency-Hz), run by tools/run_loop.py
(logger, controller, plant_sim over udpm); every PEA_REFERENCE r(t_s) of the log must
equal tools/chirp.py's sweep (scipy.signal.chirp with the same fade-in, computed here)
at that t_s, to 1e-12 m; then `./hil frf` (tools/frf.py) on the log exits 0 and
writes frf.csv whose coherence is high over the swept band."""
import argparse
import csv
import os
import subprocess
import sys

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--python", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--sweep-s", type=float, default=3.0)
    ap.add_argument("--end-frequency-Hz", type=float, default=500.0)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    tools = os.path.join(args.source, "tools")
    sys.path.insert(0, tools)
    import chirp
    import configparser
    exp = os.path.join(args.source, "config", "experiments", "chirp_frf.ini")
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",))
    cp.read(exp)
    r = cp["reference"]
    lo, hi, f0 = float(r["min_m"]), float(r["max_m"]), float(r["frequency_Hz"])
    override = os.path.join(args.out, "short.ini")
    with open(override, "w") as f:
        f.write(f"[run]\nduration_s = {args.sweep_s}\n[reference]\nsweep_s = {args.sweep_s}\n"
                f"end_frequency_Hz = {args.end_frequency_Hz}\n")
    log = os.path.join(args.out, "chirp.lcmlog")
    run = subprocess.run([args.python, os.path.join(tools, "run_loop.py"), "--build", args.build, "--log", log,
                          "--config", exp, "--config", override, "--plant-config",
                          os.path.join(args.source, "config", "actuators", "apa230l.ini"),
                          "--lcm-url", args.lcm_url, "--quiet"], capture_output=True, text=True)
    import loop_log
    check = loop_log.Checks()

    check(run.returncode == 0, f"run_loop exit {run.returncode} {(run.stdout + run.stderr).strip()[-200:]}")
    lr = loop_log.read(log) if run.returncode == 0 else None
    refs = [(lr.t[k], lr.r[k]) for k in lr.common("r", "t")] if lr else []
    if refs:
        t = np.array([x[0] for x in refs])
        got = np.array([x[1] for x in refs])
        want = (lo + hi) / 2 + (hi - lo) / 2 * chirp.chirp(t, f0, args.end_frequency_Hz, args.sweep_s)
        err = np.abs(got - want)
        check(len(refs) >= 0.99 * args.sweep_s * 1e4 and err.max() <= 1e-12,
              f"{len(refs)} PEA_REFERENCE samples equal chirp.py's sweep {f0:g} -> {args.end_frequency_Hz:g} Hz "
              f"over {args.sweep_s:g} s: max |r - chirp| {err.max():.3g} m (<= 1e-12), starting at mid "
              f"{got[0] * 1e6:.3f} um")
    else:
        check(False, "no PEA_REFERENCE in the log")
    frf_out = os.path.join(args.out, "frf")
    p = subprocess.run([args.python, os.path.join(tools, "frf.py"), log, "--out", frf_out, "--nperseg", "2048"],
                       capture_output=True, text=True)
    rows = []
    if p.returncode == 0 and os.path.exists(os.path.join(frf_out, "frf.csv")):
        rows = [row for row in csv.DictReader(open(os.path.join(frf_out, "frf.csv")))]
    band = [float(x["coherence"]) for x in rows if 5.0 <= float(x["f_Hz"]) <= 0.8 * args.end_frequency_Hz]
    check(p.returncode == 0 and band and np.median(band) > 0.95,
          f"./hil frf exit {p.returncode}; coherence median {np.median(band) if band else float('nan'):.3f} over "
          f"5 Hz to {0.8 * args.end_frequency_Hz:g} Hz ({len(band)} bins; > 0.95)")
    print("all checks passed" if check.ok else "some checks FAILED")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
