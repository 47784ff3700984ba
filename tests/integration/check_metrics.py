#!/usr/bin/env python3
"""pea_metrics against an independent computation: the indicators of seed 004 (docs/papers.md),
Table 5, computed here with numpy from the log's SENSOR and REFERENCE samples."""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--metrics", required=True, help="pea_metrics binary")
    ap.add_argument("--log", required=True)
    ap.add_argument("--from-s", type=float, default=0.5)
    args = ap.parse_args()
    run = loop_log.read(args.log)
    y, r, t = run.y, run.r, run.t
    ks = sorted(k for k in y if k in r)
    T = (t[ks[-1]] - t[ks[0]]) / (ks[-1] - ks[0])
    ks = [k for k in ks if t[k] >= args.from_s]
    rr, yy = np.array([r[k] for k in ks]), np.array([y[k] for k in ks])
    e = rr - yy
    expected = {
        "samples": len(ks),
        "rmse_m": float(np.sqrt(np.mean(e ** 2))),
        "max_abs_error_m": float(np.max(np.abs(e))),
        "iae_m_s": float(np.sum(np.abs(e)) * T),
        "miae_m_s": float(np.sum(np.abs(e)) * T / len(ks)),
        "rrmse_percent": float(100 * np.sqrt(np.sum(e ** 2) / np.sum(rr ** 2))),
        "range_m": float(rr.max() - rr.min()),
    }
    out = subprocess.run([args.metrics, "--json", "--from-s", str(args.from_s), args.log],
                         check=True, capture_output=True, text=True).stdout
    got = json.loads(out)
    failures = 0
    for key, want in expected.items():
        ok = abs(got[key] - want) <= 1e-6 * abs(want) + 1e-15
        print(f"{'ok  ' if ok else 'FAIL'} {key}: pea_metrics {got[key]:.9g}, numpy {want:.9g}")
        failures += not ok
    print("1 passed, 0 failed" if not failures else "0 passed, 1 failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
