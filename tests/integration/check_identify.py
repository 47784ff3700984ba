#!/usr/bin/env python3
"""Identification from a logged closed-loop run recovers the simulated actuator:
log -> tools/identify_from_log.py --model bouc-wen (./hil identify: the (u, y) pairs,
every 10th, into pea_identify) -> INI, whose values must be close to the seed-000 (docs/papers.md)
Table 1 parameters the plant simulated.
Tolerances reflect what the data can tell: d is fixed by the gain; alpha and beta
by the loop's width and shape; gamma alone is the least determined (30 %), the loop
bound alpha d / (beta + gamma) it enters much better (3 %)."""
import argparse
import configparser
import os
import subprocess
import sys

# Seed 000, Table 1 (what plant_sim simulates; config/actuators/apa230l.ini).
TRUE = {"d_m_per_V": 1.4310e-7, "alpha": 0.2220, "beta_per_V": 0.0150, "gamma_per_V": 0.0045}
# Measured (lockstep, so the same each run): d -0.04 %, alpha +2.7 %, beta -2.6 %,
# gamma +26.6 %, the bound -1.35 %.
TOLERANCE = {"d_m_per_V": 0.002, "alpha": 0.05, "beta_per_V": 0.05, "gamma_per_V": 0.30, "bound_m": 0.03}


def bound_m(p):
    return p["alpha"] * p["d_m_per_V"] / (p["beta_per_V"] + p["gamma_per_V"])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--identify", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    here = os.path.dirname(os.path.abspath(__file__))
    ini = os.path.join(args.out, "identified.ini")
    subprocess.run([sys.executable, os.path.join(here, "..", "..", "tools", "identify_from_log.py"),
                    "--identify", args.identify, "--log", args.log, "--model", "bouc-wen", "--out", ini,
                    "--decimate", "10", "--quiet", "--amplification", "11.5"], check=True)
    cfg = configparser.ConfigParser(inline_comment_prefixes=(";", "#"))
    cfg.read(ini)
    failures = 0
    got = {key: float(cfg["hysteresis"][key]) for key in TRUE}
    got["bound_m"], want_all = bound_m(got), dict(TRUE, bound_m=bound_m(TRUE))
    for key, want in want_all.items():
        tol = TOLERANCE[key]
        ok = abs(got[key] - want) <= tol * abs(want)
        print(f"{'ok  ' if ok else 'FAIL'} {key}: identified {got[key]:.6g}, simulated {want:.6g} "
              f"({100 * (got[key] - want) / want:+.2f} %, "
              f"tolerance {100 * tol:g} %)")
        failures += not ok
    print("1 passed, 0 failed" if not failures else "0 passed, 1 failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
