#!/usr/bin/env python3
"""pea_metrics --per-level against numpy: the staircase of seed003_staircase_excitation.ini
rewritten here (levels, dwell, repeats), each settled high plateau's error recomputed
from the log with the stock lcm.EventLog, compared with pea_metrics' JSON."""
import argparse
import json
import os
import math
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--metrics", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--log", required=True)
    args = ap.parse_args()
    levels, dwell, repeats, settle = [30e-6, 60e-6, 100e-6, 150e-6, 200e-6], 0.05, 2, 0.025  # the config's
    out = subprocess.run([args.metrics, "--json", "--per-level", args.config, args.log], capture_output=True,
                         text=True, check=True).stdout.strip().splitlines()
    got = json.loads(out[-1])["levels"]
    run = loop_log.read(args.log)
    y, r, t = run.y, run.r, run.t
    errs = {j: [] for j in range(len(levels))}
    for k in sorted(set(y) & set(r)):
        plateau = math.floor(t[k] / dwell)
        j, high, into = plateau // (2 * repeats), plateau % 2, t[k] - plateau * dwell
        if j < len(levels) and high and into >= settle:
            errs[j].append(r[k] - y[k])
    ok = len(got) == len(levels)
    for j, g in enumerate(got):
        e = np.array(errs[j])
        want = (len(e), e.mean(), math.sqrt((e ** 2).mean()), np.abs(e).max())
        have = (g["samples"], g["mean_error_m"], g["rmse_m"], g["max_abs_error_m"])
        good = want[0] == have[0] and all(abs(a - b) <= 1e-12 for a, b in zip(want[1:], have[1:]))
        ok &= good
        print(("ok   " if good else "FAIL ") + f"level {j}: {have[0]} samples, mean {have[1] * 1e6:.4f} um, "
              f"RMSE {have[2] * 1e6:.4f} um (numpy: {want[0]}, {want[1] * 1e6:.4f}, {want[2] * 1e6:.4f})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
