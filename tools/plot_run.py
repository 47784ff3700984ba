#!/usr/bin/env python3
"""Plots a logged closed-loop run: reference and position, tracking error, and the
hysteresis loop (position against amplifier voltage). Reads the LCM event log with
the stock lcm.EventLog and the generated Python types (package pea)."""
import argparse
import sys

import lcm
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(path, prefix):
    import pea

    sensor, reference, truth = {}, {}, {}
    for ev in lcm.EventLog(path, "r"):
        if ev.channel == prefix + "SENSOR":
            m = pea.sensor_t.decode(ev.data)
            sensor[m.sample_index] = m
        elif ev.channel == prefix + "REFERENCE":
            m = pea.reference_t.decode(ev.data)
            reference[m.sample_index] = m
        elif ev.channel == prefix + "TRUTH":
            m = pea.plant_truth_t.decode(ev.data)
            truth[m.sample_index] = m
    ks = sorted(k for k in sensor if k in reference)
    return ks, sensor, reference, truth


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("log")
    ap.add_argument("-o", "--output", required=True, help="PNG to write")
    ap.add_argument("--prefix", default="PEA_")
    ap.add_argument("--title", default="")
    args = ap.parse_args()
    ks, sensor, reference, truth = load(args.log, args.prefix)
    if not ks:
        print(f"plot_run: no paired SENSOR/REFERENCE samples in {args.log}", file=sys.stderr)
        return 1
    t = [sensor[k].t_s for k in ks]
    y_um = [sensor[k].position_m * 1e6 for k in ks]
    r_um = [reference[k].position_m * 1e6 for k in ks]
    e_um = [r - y for r, y in zip(r_um, y_um)]
    fig, ax = plt.subplots(3, 1, figsize=(8, 10))
    ax[0].plot(t, r_um, label="reference r")
    ax[0].plot(t, y_um, "--", label="measured y")
    ax[0].set(xlabel="t [s]", ylabel="displacement [um]", title=args.title or "tracking")
    ax[0].legend()
    ax[1].plot(t, e_um)
    ax[1].set(xlabel="t [s]", ylabel="error r - y [um]", title="tracking error")
    tk = [k for k in ks if k in truth]
    ax[2].plot([truth[k].amplifier_V for k in tk], [truth[k].position_m * 1e6 for k in tk])
    ax[2].set(xlabel="amplifier output [V]", ylabel="displacement [um]", title="hysteresis loop (true plant)")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.output, dpi=110)
    print(f"plot: {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
