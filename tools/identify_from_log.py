#!/usr/bin/env python3
"""Identification from a logged excitation run, as a user would do it: pairs the
command u(k) (PEA_COMMAND voltage_V, held over [k, k+1)) with the measured response
y(k+1) (PEA_SENSOR position_m), then

  --model bouc-wen|pi|mpi|memory-pi: writes them as CSV (t_s,u_V,y_m) and runs
      pea_identify, which writes the params INI the controller's [feedforward] reads;
  --model arx: fits y(k) = sum a_i y(k-i) + sum b_j u(k-j) by linear least squares
      (numpy) at the log's sample period (or every --decimate-th sample) and writes
      the [model] INI the controller's [mpc] reads.

Models come from logged data only, never from the plant's preset."""
import argparse
import os
import subprocess
import sys

import lcm
import numpy as np


def read_pairs(path, prefix):
    import pea
    u, y, t = {}, {}, {}
    for ev in lcm.EventLog(path, "r"):
        if ev.channel == prefix + "COMMAND":
            m = pea.command_t.decode(ev.data)
            u[m.sample_index] = m.voltage_V
        elif ev.channel == prefix + "SENSOR":
            m = pea.sensor_t.decode(ev.data)
            y[m.sample_index] = m.position_m
            t[m.sample_index] = m.t_s
    ks = [k for k in sorted(u) if k + 1 in y]
    if len(ks) < 100:
        sys.exit(f"identify_from_log: only {len(ks)} (u, y) pairs in {path}")
    return (np.array([t[k] for k in ks]), np.array([u[k] for k in ks]), np.array([y[k + 1] for k in ks]))


def fit_arx(t, u, y, na, nb, decimate):
    t, u, y = t[::decimate], u[::decimate], y[::decimate]
    n0 = max(na, nb)
    # y[k] is y(k+1) and u[k] is u(k): the regressors of y(k+1) are y(k+1-i) = y[k-i]
    # and u(k+1-j) = u[k+1-j].
    rows = [[y[k - i] for i in range(1, na + 1)] + [u[k + 1 - j] for j in range(1, nb + 1)]
            for k in range(n0, len(y))]
    theta, *_ = np.linalg.lstsq(np.array(rows), y[n0:], rcond=None)
    pred = np.array(rows) @ theta
    rmse = float(np.sqrt(np.mean((pred - y[n0:]) ** 2)))
    return theta[:na], theta[na:], float(np.median(np.diff(t))), rmse


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--log", required=True)
    ap.add_argument("--model", required=True, choices=["bouc-wen", "pi", "mpi", "memory-pi", "arx"])
    ap.add_argument("--out", required=True)
    ap.add_argument("--identify", help="pea_identify binary (hysteresis models)")
    ap.add_argument("--prefix", default="PEA_")
    ap.add_argument("--na", type=int, default=1)
    ap.add_argument("--nb", type=int, default=1)
    ap.add_argument("--decimate", type=int, default=1)
    ap.add_argument("extra", nargs="*", help="further pea_identify options (after --)")
    args = ap.parse_args()
    t, u, y = read_pairs(args.log, args.prefix)
    if args.model == "arx":
        a, b, period, rmse = fit_arx(t, u, y, args.na, args.nb, args.decimate)
        with open(args.out, "w") as f:
            f.write(f"# ARX({args.na},{args.nb}) fitted by identify_from_log.py to {os.path.basename(args.log)}\n"
                    f"# ({len(u) // args.decimate} samples), one-step RMSE {rmse:.4g} m.\n[model]\nkind = arx\n"
                    f"a = {', '.join(f'{v:.12g}' for v in a)}\nb = {', '.join(f'{v:.12g}' for v in b)}\n"
                    f"sample_period_s = {period:.12g}\n")
        print(f"identify_from_log: arx a = {a}, b = {b}, T = {period:g} s, one-step RMSE {rmse:.3g} m")
        return 0
    csv = os.path.splitext(args.out)[0] + ".csv"
    np.savetxt(csv, np.column_stack([t, u, y]), delimiter=",", header="t_s,u_V,y_m", comments="", fmt="%.12g")
    cmd = [args.identify, "--model", args.model, "--csv", csv, "--out", args.out, "--zero-start"] + args.extra
    return subprocess.run(cmd, stdout=subprocess.DEVNULL).returncode


if __name__ == "__main__":
    sys.exit(main())
