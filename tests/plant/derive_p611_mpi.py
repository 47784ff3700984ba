#!/usr/bin/env python3
"""Derives the [mpi] weights of config/actuators/p611_1s.ini (seed 001's P-611.1S-like
stage) and, with --check, that the preset holds them.

Seed 001 (docs/papers.md) models its stage with the modified Prandtl-Ishlinskii operator but gives no
weights. They are identified here the way seed 001 does it (thresholds fixed at equal
intervals, weights by least squares, pea_identify --model mpi) from the loop the preset
had before: seed 000's Bouc-Wen shape moved to 100 V
(the [hysteresis] Bouc-Wen keys of the same file, derive_presets.py), on the input of
config/experiments/seed001_identification.ini: a 1 Hz 0-100 V sine, 2 periods, here
sampled at 1 kHz (slow against the 350 Hz stage: the loop is quasi-static, y = d u - h).
Bouc-Wen n = 1 is integrated in its rate-independent form exactly per sample (a linear
ODE in u on each side of h = 0, split where h crosses 0).

The plant gets a finer operator (PLAYS plays, DEAD_ZONES dead zones) than the model the
seed-001 experiments identify and invert (10 and 4, as seed 001's controller): with the
same structure on both sides the controller's fit would be exact up to the sensor
noise, a structural match no real stage offers.

usage: derive_p611_mpi.py --identify BUILD/hysteresis/pea_identify [--check p611_1s.ini]
"""
import argparse
import configparser
import math
import os
import subprocess
import sys
import tempfile

PLAYS, DEAD_ZONES = 24, 6  # the plant's; the seed-001 controller fits 10 and 4


def bouc_wen_observe(a, beta, gamma, h, du):
    """dh/du = a - (beta sgn du + gamma sgn h) h over an increment du (n = 1), exact."""
    if du == 0.0:
        return h
    if du < 0.0:
        return -bouc_wen_observe(a, beta, gamma, -h, -du)
    s = du
    for _ in range(2):
        side = 1.0 if h > 0 else -1.0 if h < 0 else (1.0 if a >= 0 else -1.0)
        k = beta + side * gamma
        slope = a - k * h
        if h != 0.0 and slope * side < 0.0:  # heading for h = 0: where does it get there?
            f0 = -h / slope
            if k * f0 < 1.0:
                s0 = -math.log1p(-k * f0) / k
                if s0 < s:
                    h, s = 0.0, s - s0
                    continue
        return h + slope * (-math.expm1(-k * s) / k)
    return h


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--identify", required=True)
    ap.add_argument("--preset", default=os.path.join(os.path.dirname(__file__), "../../config/actuators/p611_1s.ini"))
    ap.add_argument("--check", action="store_true", help="exit 1 unless the preset's [mpi] holds these values")
    args = ap.parse_args()
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",))
    ini.read(args.preset)
    hy = ini["hysteresis"]
    d, alpha = float(hy["d_m_per_V"]), float(hy["alpha"])
    beta, gamma = float(hy["beta_per_V"]), float(hy["gamma_per_V"])
    fs, f, n = 1000.0, 1.0, 2000
    with tempfile.TemporaryDirectory() as tmp:
        csv = os.path.join(tmp, "uy.csv")
        h, u_prev = 0.0, 0.0
        with open(csv, "w") as out:
            out.write("t_s,u_V,y_m\n")
            for k in range(n + 1):
                u = 50.0 * (1.0 - math.cos(2.0 * math.pi * f * k / fs))
                h = bouc_wen_observe(alpha * d, beta, gamma, h, u - u_prev)
                u_prev = u
                out.write(f"{k / fs:.6f},{u:.12g},{d * u - h:.12g}\n")
        params = os.path.join(tmp, "mpi.ini")
        subprocess.run([args.identify, "--model", "mpi", "--csv", csv, "--out", params, "--plays", str(PLAYS),
                        "--dead-zones", str(DEAD_ZONES)], check=True, stdout=sys.stderr)
        fit = configparser.ConfigParser(inline_comment_prefixes=(";", "#"))
        fit.read(params)
    keys = ("play_threshold_V", "play_weight_m_per_V", "dead_zone_threshold_m", "dead_zone_weight")
    derived = {k: [float(v) for v in fit["mpi"][k].split(",")] for k in keys}
    for k in keys:
        print(f"{k} = " + ", ".join(f"{v:.6g}" for v in derived[k]))
    if not args.check:
        return 0
    ok = True
    for k in keys:
        got = [float(v) for v in ini["mpi"][k].split(",")]
        scale = max(abs(v) for v in derived[k])
        good = len(got) == len(derived[k]) and all(abs(g - w) <= 1e-4 * scale for g, w in zip(got, derived[k]))
        ok &= good
        print(f"{'ok  ' if good else 'FAIL'} [mpi] {k}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
