#!/usr/bin/env python3
"""./hil frf (tools/frf.py) against a response known in closed form. The input u is
tools/chirp.py's sweep (1 to 400 Hz, 1 kHz samples); the output y is u through a
digital resonator made here (80 Hz, damping 0.1, gain 2e-6 m/V, scipy.signal.bilinear
of the continuous one) plus white noise. Both go over real udpm as PEA_COMMAND and
PEA_SENSOR into the logger node; frf.py reads its log. Where its coherence exceeds
0.99 (within 3 to 350 Hz), its magnitude must be within 2 % and its phase within 2
degrees of the resonator's own response (scipy.signal.freqz), at 90 % of those
frequencies or more (the median errors are ~0.05 % and ~0.2 deg), and within 3 % at the
resonance (Welch's ~1 Hz bins leak there); the chirp starts at its mid value at rest;
exit 0."""
import argparse
import os
import subprocess
import sys
import time

import lcm
import numpy as np
from scipy import signal

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "logger"))
import logger_testlib as t  # noqa: E402

FS, DURATION_S = 1000.0, 16.0
F_N, ZETA, GAIN = 80.0, 0.1, 2e-6


def resonator():
    wn = 2 * np.pi * F_N
    return signal.bilinear([GAIN * wn ** 2], [1.0, 2 * ZETA * wn, wn ** 2], FS)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--python", required=True)
    ap.add_argument("--frf", required=True)
    ap.add_argument("--chirp", required=True)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    import pea
    check = t.Checks()
    os.makedirs(args.out, exist_ok=True)
    csv = os.path.join(args.out, "chirp.csv")
    made = subprocess.run([args.python, args.chirp, "--out", csv, "--f0-Hz", "1", "--f1-Hz", "400", "--duration-s",
                           str(DURATION_S), "--min-m", "40", "--max-m", "60", "--rate-Hz", str(FS)],
                          capture_output=True, text=True)
    check(made.returncode == 0, f"chirp.py exit {made.returncode}: {made.stdout.strip()} {made.stderr.strip()}")
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    u = table[:, 1]   # used as volts here: 40..60 V
    check(len(u) == int(FS * DURATION_S) and abs(u[0] - 50) < 1e-9 and abs(u[1] - u[0]) < 1e-3
          and u.min() >= 40 - 1e-9 and u.max() <= 60 + 1e-9, f"chirp: {len(u)} rows, starts at 50 at rest, in 40..60")
    b, a = resonator()
    rng = np.random.default_rng(3)
    y = signal.lfilter(b, a, u - 50.0) + 2e-9 * rng.standard_normal(len(u))

    log = t.fresh_log(args.out, "frf.lcmlog")
    lc = lcm.LCM(t.url(args.port))
    logger = t.Logger(args.build, log, args.port, "--channels", "PEA_(SENSOR|COMMAND)")
    check(logger.wait_ready(lc), "logger ready")
    for k in range(len(u)):
        cmd = pea.command_t()
        cmd.seq, cmd.source_id, cmd.sample_index, cmd.voltage_V[0], cmd.n_voltages, cmd.enable = k, 2, k, float(u[k]), 1, True
        lc.publish("PEA_COMMAND", cmd.encode())
        sen = t.sensor(k, 1, 1000 + k, k, float(y[k]))
        sen.t_s = k / FS
        lc.publish("PEA_SENSOR", sen.encode())
        if k % 100 == 0:
            time.sleep(0.002)   # well under the logger's socket buffer
    check(logger.stop() == 0, "logger exit 0")
    out_dir = os.path.join(args.out, "frf")
    run = subprocess.run([args.python, args.frf, log, "--out", out_dir, "--nperseg", "1024"],
                         capture_output=True, text=True)
    print(run.stdout, run.stderr)
    check(run.returncode == 0 and "frf.png" in run.stdout, f"frf.py exit {run.returncode}")
    if run.returncode:
        return check.result()
    est = np.loadtxt(os.path.join(out_dir, "frf.csv"), delimiter=",", skiprows=1)
    f, mag, phase, coh = est.T
    _, h = signal.freqz(b, a, worN=f, fs=FS)
    use = (coh > 0.99) & (f >= 3) & (f <= 350)
    mag_err = np.abs(mag[use] / np.abs(h[use]) - 1)
    ph_err = np.abs((phase[use] - np.degrees(np.angle(h[use])) + 180) % 360 - 180)
    good = (mag_err < 0.02) & (ph_err < 2.0)
    check(use.sum() > 100, f"{use.sum()} frequencies in 3..350 Hz with coherence > 0.99")
    check(good.mean() >= 0.9, f"{good.mean():.1%} of them within 2 % and 2 deg of the resonator "
          f"(median errors {np.median(mag_err):.2%}, {np.median(ph_err):.2f} deg)")
    i = int(np.argmin(np.abs(f - F_N)))
    check(abs(mag[i] / abs(h[i]) - 1) < 0.03, f"at the {F_N:g} Hz resonance |H| {mag[i]:.4g} vs {abs(h[i]):.4g} m/V")
    png = os.path.join(out_dir, "frf.png")
    check(os.path.getsize(png) > 5000 and open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n", "frf.png is a PNG")
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
