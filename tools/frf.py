#!/usr/bin/env python3
"""Estimates the frequency response of a logged run (a chirp or any broadband
excitation: tools/chirp.py) from its input and output samples paired by sample index,
with Welch's averaged cross-spectra (scipy.signal): H1(f) = Puy(f) / Puu(f) and the
coherence |Puy|^2 / (Puu Pyy). Default input PEA_COMMAND voltage_V, output PEA_SENSOR
position_m: the actuator's response in m/V; --input reference gives the closed loop's
r -> y. Writes a CSV (f_Hz, magnitude, phase_deg, coherence) and a PNG (magnitude,
phase, coherence) and prints the response at a few frequencies.

  ./hil frf out/chirp/run.lcmlog --out out/chirp/frf      (frf.csv, frf.png)

Exit 0 written, 2 a log that cannot be read or lacks the samples."""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import loop_log  # noqa: E402


def estimate(u, y, fs_Hz, nperseg):
    """f [Hz], H1 = Puy / Puu (complex), coherence (0..1) by Welch's method."""
    from scipy import signal
    f, p_uu = signal.welch(u, fs_Hz, nperseg=nperseg)
    _, p_uy = signal.csd(u, y, fs_Hz, nperseg=nperseg)
    _, coh = signal.coherence(u, y, fs_Hz, nperseg=nperseg)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = p_uy / p_uu
    return f, h, coh


def main(argv=None):
    ap = argparse.ArgumentParser(prog="./hil frf", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("logs", nargs="+", metavar="LOG")
    ap.add_argument("--out", required=True, help="folder for frf.csv and frf.png")
    ap.add_argument("--input", choices=("command", "reference"), default="command")
    ap.add_argument("--nperseg", type=int, default=4096, help="samples per Welch segment (default 4096)")
    loop_log.add_accept_torn_argument(ap)
    args = ap.parse_args(argv)
    run = loop_log.read(args.logs, accept_torn=args.accept_torn,
                        channels=("SENSOR", "COMMAND" if args.input == "command" else "REFERENCE"))
    source = run.u if args.input == "command" else run.r
    ks = sorted(k for k in run.y if k in source and k in run.t)
    if len(ks) < 2 * args.nperseg:
        raise loop_log.LogError(f"{args.logs[0]}: {len(ks)} samples with input and output, fewer than "
                                f"2 segments of {args.nperseg}")
    t = np.array([run.t[k] for k in ks])
    dt = np.diff(t)
    fs = 1.0 / float(np.median(dt))
    u = np.array([source[k] for k in ks])
    y = np.array([run.y[k] for k in ks])
    f, h, coh = estimate(u - u.mean(), y - y.mean(), fs, args.nperseg)
    os.makedirs(args.out, exist_ok=True)
    csv_path = os.path.join(args.out, "frf.csv")
    phase = np.degrees(np.unwrap(np.angle(h[1:])))
    np.savetxt(csv_path, np.column_stack([f[1:], np.abs(h[1:]), phase, coh[1:]]), delimiter=",",
               header="f_Hz,magnitude,phase_deg,coherence", comments="", fmt="%.9g")
    unit = "m/V" if args.input == "command" else "m/m"
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(3, 1, sharex=True, figsize=(8, 8))
    ax[0].loglog(f[1:], np.abs(h[1:]))
    ax[0].set_ylabel(f"|H| [{unit}]")
    ax[1].semilogx(f[1:], phase)
    ax[1].set_ylabel("phase [deg]")
    ax[2].semilogx(f[1:], coh[1:])
    ax[2].set_ylabel("coherence")
    ax[2].set_ylim(0, 1.05)
    ax[2].set_xlabel("f [Hz]")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"frequency response, {'u -> y' if args.input == 'command' else 'r -> y'}, "
                 f"{len(ks):,} samples at {fs:g} Hz")
    png_path = os.path.join(args.out, "frf.png")
    fig.savefig(png_path, dpi=100)
    print(f"frf: {len(ks):,} samples at {fs:g} Hz, Welch segments of {args.nperseg} ({fs / args.nperseg:.3g} Hz)")
    for target in (1, 10, 100, 1000):
        if f[1] <= target <= f[-1]:
            i = int(np.argmin(np.abs(f - target)))
            print(f"frf: {f[i]:8.3f} Hz  |H| {abs(h[i]):.4g} {unit}  phase {np.degrees(np.angle(h[i])):7.2f} deg  "
                  f"coherence {coh[i]:.3f}")
    print(f"frf: {csv_path}\nfrf: {png_path}")
    return 0


if __name__ == "__main__":
    sys.exit(loop_log.exit_code(main))
