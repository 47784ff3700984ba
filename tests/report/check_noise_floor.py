#!/usr/bin/env python3
"""./hil report's noise floor of seed 004 (issue 23.2): the MPC and PID loops holding a
constant reference on the PK4FYC2 with 1 nm sensor noise (tools/report.py --only
seed004_mpc_noise --only seed004_pid_noise). A loop cannot beat its sensor: each
floor's RMSE is at least the preset's noise_rms_m (read from the preset, not from the
report) and within --max-factor of it; the Markdown shows the floor table.
Usage: check_noise_floor.py REPORT_OUT PRESET.ini --max-factor F"""
import argparse
import configparser
import json
import os
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out")
    ap.add_argument("preset")
    ap.add_argument("--max-factor", type=float, required=True)
    a = ap.parse_args()
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",))
    cp.read(a.preset)
    noise_m = float(cp["sensor"]["noise_rms_m"])
    metrics = json.load(open(os.path.join(a.out, "results.json")))["metrics"]
    ok = True
    for run in ("seed004_mpc_noise_floor", "seed004_pid_noise_floor"):
        m = metrics.get(run)
        good = m is not None and noise_m * 0.97 <= m["rmse_m"] <= a.max_factor * noise_m and m["samples"] >= 4000
        ok &= good
        print(f"{'ok' if good else 'FAIL'}: {run}: RMSE {m['rmse_m'] * 1e9 if m else float('nan'):.3f} nm over "
              f"{m['samples'] if m else 0} samples; the sensor's noise {noise_m * 1e9:g} nm (floor within "
              f"[0.97, {a.max_factor:g}] x it)")
    md = open(os.path.join(a.out, "README.md")).read()
    shown = "tracking against the noise floor" in md and "| noise floor |" in md
    ok &= shown
    print(f"{'ok' if shown else 'FAIL'}: README.md shows the noise floor table")
    print("all checks passed" if ok else "some checks FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
