#!/usr/bin/env python3
"""The plant's MPI hysteresis against an independent evaluation of seed 001's model (docs/papers.md) as
docs/models.md states it (its own code here, not hysteresis/prandtl_ishlinskii.c):

    play:  y_i(k) = max(x(k) - r_i, min(x(k) + r_i, y_i(k-1))),  y_i(-1) = 0
    MPI:   Gamma = sum_j w_s,j S_dj[ sum_i w_h,i y_i ],  S_d[v] = max(v - d, 0), S_0[v] = v

applied to the amplifier output va at the sample instants, which is exact for the
plant's continuous va because va is monotone within each sample (a play driven
monotonically from y0 ends at max(x - r, min(x + r, y0))). The plant reports
h = d va - Gamma; Gamma = d va - h must match to 1e-9 of the stroke. Then the stack:
over a 350 Hz stage and a ~9 Hz input, x follows Gamma quasi-statically; its maximum
distance from Gamma is bounded by the spring-damper lag (b/k) max|Gamma'| plus the
ringing each kink excites (after the first 0.1 s: the input starts with a jump), checked
against 2 % of the stroke and at least half the lag (a wiring check: the MPI must be
what drives the stack).

usage: check_mpi.py --trace BUILD/tests/plant/plant_trace --preset p611_1s.ini --mechanics exact|cvode"""
import argparse
import configparser
import subprocess
import sys

import numpy as np


def lst(sec, key):
    return np.array([float(v) for v in sec[key].split(",")])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trace", required=True)
    ap.add_argument("--preset", required=True)
    ap.add_argument("--mechanics", required=True, choices=("exact", "cvode"))
    args = ap.parse_args()
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",))
    ini.read(args.preset)
    if ini["hysteresis"]["model"].strip() != "mpi":
        print(f"FAIL: {args.preset} does not use model = mpi")
        return 1
    m, d = ini["mpi"], float(ini["hysteresis"]["d_m_per_V"])
    r, wh = lst(m, "play_threshold_V"), lst(m, "play_weight_m_per_V")
    dz, ws = lst(m, "dead_zone_threshold_m"), lst(m, "dead_zone_weight")
    k_N_per_m, b = float(ini["dynamics"]["stiffness_N_per_m"]), float(ini["dynamics"]["damping_N_s_per_m"])
    out = subprocess.run([args.trace, args.preset, args.mechanics], check=True, capture_output=True, text=True)
    data = np.genfromtxt(out.stdout.splitlines(), delimiter=",", names=True)
    va, h, x = data["va_V"], data["h_m"], data["stack_m"]
    y = np.zeros_like(r)
    y = np.maximum(0.0 - r, np.minimum(0.0 + r, y))  # y(0) at va = 0 (eq. (2))
    gamma = np.empty_like(va)
    for k, xk in enumerate(va):
        y = np.maximum(xk - r, np.minimum(xk + r, y))
        v = wh @ y
        gamma[k] = sum(w * (v if dk == 0.0 else max(v - dk, 0.0)) for w, dk in zip(ws, dz))
    stroke = np.max(gamma) - np.min(gamma)
    err = np.max(np.abs((d * va - h) - gamma))
    t = data["t_s"]
    settled = t >= 0.1  # the input starts with a 5 V jump: its ringing decays in ~10 ms
    lag = b / k_N_per_m * np.max(np.abs(np.gradient(gamma, t))[settled])
    dist = np.max(np.abs(x - gamma)[settled])
    print(f"{args.mechanics}: {len(va)} samples, stroke {stroke * 1e6:.2f} um, max |Gamma_plant - Gamma_models.md| "
          f"= {err:.3g} m ({err / stroke:.2g} of the stroke); max |x - Gamma| = {dist * 1e9:.1f} nm "
          f"(spring-damper lag alone {lag * 1e9:.1f} nm)")
    fail = []
    if not stroke > 50e-6:
        fail.append("stroke below 50 um: the input did not reach the plays")
    if not err < 1e-9 * stroke:
        fail.append("the plant's Gamma differs from the docs/models.md evaluation")
    if not (dist < 0.02 * stroke and dist > 0.5 * lag):
        fail.append("the stack does not follow Gamma quasi-statically")
    if fail:
        print("FAIL: " + "; ".join(fail))
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
