#!/usr/bin/env python3
"""Seed 004's NARX model against the paper: prediction RMSE and maximum error on
held-out data (paper: RMSE 0.0289, max 0.178 um), and, with --bench, the tracking
indicators of Table 7 and the MPC step time of both MPC variants side by side (NARX
MPC with a direct search; the linear ARX model MPC of control_law, mpc.h's QP), run
in-process on the CVODE plant by bench_narx_mpc.

  narx_compare.py --weights W.txt (--log RUN.lcmlog | --csv RUN.csv)
                  [--bench BUILD/bench/bench_narx_mpc --plant config/actuators/pk4fyc2.ini
                   --arx arx.ini] [--max-move-V V]
The held-out data should be a run the network was not trained on (or the test tenth
of the training run: --last-fraction 0.1)."""
import argparse
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import train_narx  # noqa: E402

# Seed 004 (docs/papers.md), Table 7 (MPC vs PID): IAE and RMSE [um]; the four experiments.
TABLE7 = [
    ("triangle 0.1 Hz 1.4-38 um", ["--reference", "triangle", "--min-um", "1.4", "--max-um", "38",
                                    "--frequency-Hz", "0.1", "--duration-s", "10"], (0.4151, 1.9710), (0.0179, 0.0731)),
    ("sine 0.1 Hz 4-26 um", ["--reference", "sine", "--min-um", "4", "--max-um", "26",
                              "--frequency-Hz", "0.1", "--duration-s", "10"], (0.4220, 1.3546), (0.0147, 0.0422)),
    ("triangle 0.2 Hz 1.4-20 um", ["--reference", "triangle", "--min-um", "1.4", "--max-um", "20",
                                    "--frequency-Hz", "0.2", "--duration-s", "10"], (0.2634, 1.1567), (0.0167, 0.0624)),
    ("step 15 -> 30 um", ["--reference", "step", "--min-um", "15", "--max-um", "30", "--step-s", "5",
                           "--duration-s", "10", "--settle-s", "1"], (0.3343, 0.4290), (0.8248, 0.8812)),
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--log")
    src.add_argument("--csv")
    ap.add_argument("--prefix", default="PEA_")
    ap.add_argument("--last-fraction", type=float, default=1.0, help="score only the last part (0.1: the test tenth)")
    ap.add_argument("--bench", help="bench_narx_mpc binary: run Table 7's experiments with both MPC variants")
    ap.add_argument("--plant", help="plant INI for --bench (seed 004: config/actuators/pk4fyc2.ini)")
    ap.add_argument("--arx", help="ARX params file for the linear-model MPC (identify_from_log.py --model arx)")
    ap.add_argument("--max-move-V", type=float, help="NARX MPC trust region, driver volts")
    args = ap.parse_args(argv)

    net = train_narx.read_weights(args.weights)
    if args.log:
        u, y, Ts = train_narx.series_from_log(args.log, args.prefix)
    else:
        u, y, Ts = train_narx.series_from_csv(args.csv)
    X, Y, _ = net.layout.rows(u, y)
    first = int(round((1.0 - args.last_fraction) * len(X)))
    r1, m1, rh, mh = train_narx.errors_um(net, X[first:], Y[first:])
    print(f"narx_compare: {args.weights} on {args.log or args.csv} ({len(X) - first} samples)")
    print(f"  prediction      {'RMSE um':>10} {'max um':>10}")
    print(f"  y(k+1)          {r1:10.4f} {m1:10.4f}")
    print(f"  y(k+1..k+{net.layout.np})     {rh:10.4f} {mh:10.4f}")
    print(f"  seed 004        {0.0289:10.4f} {0.178:10.4f}")
    if not args.bench:
        return 0
    if not args.plant:
        ap.error("--bench needs --plant")
    print("\nTable 7 (seed 004: MPC vs PID, IAE um s / RMSE um), here NARX MPC and ARX MPC on the CVODE plant:")
    for name, ref_args, iae, rmse in TABLE7:
        cmd = [args.bench, "--plant", args.plant, "--narx", args.weights] + ref_args
        if args.arx:
            cmd += ["--arx", args.arx]
        if args.max_move_V:
            cmd += ["--max-move-V", str(args.max_move_V)]
        out = subprocess.run(cmd, capture_output=True, text=True)
        print(f"- {name}   (paper: MPC IAE {iae[0]}, RMSE {rmse[0]}; PID IAE {iae[1]}, RMSE {rmse[1]})")
        if out.returncode != 0:
            print(f"  bench failed ({out.returncode}): {out.stderr.strip()}")
            continue
        for line in out.stdout.splitlines()[1:]:
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
