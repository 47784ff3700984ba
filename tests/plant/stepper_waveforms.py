#!/usr/bin/env python3
"""Seed 003's stepper waveforms (docs/models.md, "Waveforms and the phases A-D") in numpy,
written apart from plant_sim/stepper_waveform.c: the table config/stepper/seed003_waveforms.csv
is this script's output, and test_stepper checks that the C preset equals that file.

  stepper_waveforms.py --write FILE     writes the table
  stepper_waveforms.py --check FILE     exit 0 when FILE holds this table (1e-11 V), else 1"""
import argparse
import sys

import numpy as np

CLAMP_LOW_V, CLAMP_HIGH_V, SHEAR_V, TAU_RAD, N_POINTS = 0.0, 150.0, 100.0, np.pi / 4, 1024
HEADER = "alpha_rad,c1_V,c2_V,s1_V,s2_V"


def ramp(t):
    """Raised cosine 0 -> 1 over [0, 1]."""
    t = np.clip(t, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * t))


def group1(alpha):
    """Clamp and shear voltage of group 1 at alpha in [0, 2 pi), by the table of docs/models.md."""
    tau, drive = TAU_RAD, np.pi - TAU_RAD
    up = np.select([alpha < np.pi - tau / 2, alpha < np.pi, alpha < 2 * np.pi - tau],
                   [np.ones_like(alpha), 1.0 - ramp((alpha - (np.pi - tau / 2)) / (tau / 2)), np.zeros_like(alpha)],
                   ramp((alpha - (2 * np.pi - tau)) / (tau / 2)))
    s = np.select([alpha < drive, alpha < np.pi, alpha < np.pi + drive],
                  [-1.0 + 2.0 * ramp(alpha / drive), np.ones_like(alpha), 1.0 - 2.0 * ramp((alpha - np.pi) / drive)],
                  -np.ones_like(alpha))
    return CLAMP_LOW_V + (CLAMP_HIGH_V - CLAMP_LOW_V) * up, SHEAR_V * s


def table():
    alpha = 2 * np.pi * np.arange(N_POINTS) / N_POINTS
    c1, s1 = group1(alpha)
    c2, s2 = group1(np.mod(alpha + np.pi, 2 * np.pi))
    return np.column_stack([alpha, c1, c2, s1, s2])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="FILE", help="write the table to FILE")
    g.add_argument("--check", metavar="FILE", help="compare FILE with the table")
    a = ap.parse_args()
    t = table()
    if a.write:
        with open(a.write, "w") as f:
            f.write("# Seed 003's stepper waveforms (docs/models.md): c1, c2 clamp, s1, s2 shear voltages over the\n"
                    "# commutation angle; written by tests/plant/stepper_waveforms.py. A user table has this form.\n")
            f.write(HEADER + "\n")
            for row in t:
                f.write(",".join(f"{v:.15g}" for v in row) + "\n")
        return 0
    with open(a.check) as f:
        lines = [ln for ln in f if ln.strip() and not ln.startswith("#")]
    if lines[0].strip() != HEADER:
        print(f"{a.check}: header {lines[0].strip()!r}, expected {HEADER!r}")
        return 1
    got = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    if got.shape != t.shape:
        print(f"{a.check}: {got.shape[0]} rows of {got.shape[1]}, expected {t.shape[0]} of {t.shape[1]}")
        return 1
    worst = float(np.max(np.abs(got - t)))
    print(f"{a.check}: {t.shape[0]} rows, max |file - numpy| {worst:.3g} V")
    return 0 if worst <= 1e-11 else 1


if __name__ == "__main__":
    sys.exit(main())
