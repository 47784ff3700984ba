#!/usr/bin/env python3
"""Closes a loop with the controller's LSTM NARX MPC ([mpc] lstm_file; tools/run_loop.py:
logger, controller, plant_sim in lockstep) and checks the log independently of the C
code (stock lcm.EventLog, numpy, the weights read by tools/train_lstm_narx.py):

- every sensor sample answered by a command, controller status mode 4 (MPC);
- the decisions (control horizon 1 only): the network's state rebuilt in numpy from the
  logged history since the run's first sample (series-parallel: measured y, commanded u),
  then at every --every-th sample the driver input v(k) = u(k) / gain the controller
  commanded minimises seed 004's cost (docs/papers.md) with the disturbance estimate
  d(k) = y(k) - y_model(k | k-1) of mpc_lstm.h and the soft bounds, over a dense grid of
  the trust region [v(k-1) -+ max_move] in [0, 10] V;
- every move within the trust region;
- tracking after --settle-s: RMSE and max |e| at most --fraction / --fraction-max of the same
  reference's open-loop error (check_narx_loop.py's open loop: simulate_hysteresis.py's
  model driven by u = r / d).
Exit 0 when all pass."""
import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools"))
sys.path.insert(0, HERE)
import loop_log  # noqa: E402
import train_lstm_narx as tl  # noqa: E402
import check_narx_loop  # noqa: E402  (sim_open_loop)
import simulate_hysteresis as sim  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    loop_log.add_run_arguments(ap, duration_default=3.0)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--settle-s", type=float, default=1.0)
    ap.add_argument("--gain", type=float, default=15.0, help="driver gain (the config's)")
    ap.add_argument("--max-move", type=float, default=1.0, help="trust region, driver V (the config's)")
    ap.add_argument("--output-max-m", type=float, default=38.5e-6, help="soft bound (the config's)")
    ap.add_argument("--horizon", type=int, default=6, help="Np (the config's)")
    ap.add_argument("--control-horizon", type=int, default=1, help="Nc (the config's); > 1: no decision check")
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--fraction", type=float, default=0.1, help="RMSE bound, of the open loop's")
    ap.add_argument("--fraction-max", type=float, default=0.2, help="max |e| bound, of the open loop's")
    args = ap.parse_args()

    run = loop_log.run_and_read(args)
    if run is None:
        return 1
    y, t, r, u = run.y, run.t, run.r, run.u
    mode = {k: m.mode for k, m in run.status.items()}
    check = loop_log.Checks()
    n = max(y) + 1 if y else 0
    check(n > 100 and all(k in u and k in r for k in range(n)), f"{n} samples, each answered by a command")
    check(all(mode.get(k) == 4 for k in range(n)), "status mode 4 (MPC) on every sample")
    if not check.ok:
        return 1
    Y = np.array([y[k] for k in range(n)])
    U = np.array([u[k] for k in range(n)])
    R = np.array([r[k] for k in range(n)])
    T = np.array([t[k] for k in range(n)])
    V = U / args.gain
    dv = np.abs(np.diff(V))
    check(np.all(dv <= args.max_move * (1 + 1e-9)), f"every move within the trust region (largest {dv.max():.4f} "
                                                     f"<= {args.max_move} driver V)")

    p, norm, Ts = tl.read_weights(args.weights)
    H = p["lstm_U"].shape[1]
    Np = args.horizon
    h, c = np.zeros((1, H)), np.zeros((1, H))
    pred_next, d = None, 0.0
    worst, checked = -np.inf, 0
    for k in range(n):
        y_prev = Y[k - 1] if k > 0 else Y[0]  # the controller's reset: y(k-1) = y(first)
        if pred_next is not None:
            d = Y[k] - pred_next
        if args.control_horizon == 1 and k % args.every == 0 and k + Np < n and k > 0:
            v_prev = V[k - 1]
            lo, hi = max(0.0, v_prev - args.max_move), min(10.0, v_prev + args.max_move)
            grid = np.append(np.linspace(lo, hi, 2001), V[k])
            B = len(grid)
            hb, cb = np.repeat(h, B, 0), np.repeat(c, B, 0)
            yc, yp = np.full(B, Y[k]), np.full(B, y_prev)
            P = np.zeros((B, Np))
            for i in range(Np):
                hb, cb, yn = tl.numpy_step(p, norm, Ts, hb, cb, args.gain * grid, yc, yp)
                P[:, i] = yn + d
                yp, yc = yc, yn
            eps = np.maximum(0.0, np.maximum(np.max(P - args.output_max_m, axis=1), np.max(-P, axis=1)))
            J = np.sum(((R[k + 1:k + 1 + Np] - P) / 1e-6) ** 2, axis=1) + 1e4 * (eps / 1e-6) ** 2
            excess = (J[-1] - np.min(J[:-1])) / (1.0 + np.min(J[:-1]))
            worst = max(worst, excess)
            checked += 1
        h, c, yn = tl.numpy_step(p, norm, Ts, h, c, np.array([U[k]]), np.array([Y[k]]), np.array([y_prev]))
        pred_next = float(yn[0])
    if args.control_horizon == 1:
        check(checked > 10 and worst <= 1e-4,
              f"{checked} decisions: each minimises the cost recomputed in numpy within the trust region "
              f"(worst relative excess over a 2001-point grid {worst:.2e} <= 1e-4; negative: better than the grid)")

    sel = T >= args.settle_s
    e = (R - Y)[sel] * 1e6
    rmse, emax = float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))
    u_ol = np.clip(R / sim.D_M_PER_V, 0.0, 150.0)
    _, y_sim = check_narx_loop.sim_open_loop(u_ol, Ts)
    e_ol = (R - y_sim)[sel] * 1e6
    rmse_ol, emax_ol = float(np.sqrt(np.mean(e_ol ** 2))), float(np.max(np.abs(e_ol)))
    print(f"     tracking from t = {args.settle_s} s (Nc {args.control_horizon}): LSTM NARX MPC RMSE {rmse:.4f} um, "
          f"max {emax:.4f} um; open loop (u = r / d, numpy model) RMSE {rmse_ol:.4f} um, max {emax_ol:.4f} um")
    check(rmse <= args.fraction * rmse_ol, f"RMSE {rmse:.4f} <= {args.fraction} x {rmse_ol:.4f} um")
    check(emax <= args.fraction_max * emax_ol, f"max |e| {emax:.4f} <= {args.fraction_max} x {emax_ol:.4f} um")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
