#!/usr/bin/env python3
"""Closes a loop with the controller's NARX MPC ([mpc] narx_file; tools/run_loop.py:
logger, controller, plant_sim in lockstep) and checks the log independently of the C
code (stock lcm.EventLog, numpy, the weights read by tools/train_narx.py):

- every sensor sample answered by a command, controller status mode 4 (MPC);
- the decisions: at every --every-th sample, the driver input v(k) = u(k) / gain the
  controller commanded minimises seed 004's cost (docs/papers.md), recomputed here in numpy from the
  logged history (y(k), y(k-1), u(k-1), u(k-2)), the logged reference r(k+1..k+Np),
  the disturbance estimate d(k) = y(k) - y_model(k | k-1) of mpc_narx.h and the soft
  bounds, over a dense grid of the trust region [v(k-1) -+ max_move] in [0, 10] V;
- tracking after --settle-s: RMSE and max |e| at most --fraction / --fraction-max of the same
  reference's open-loop error, computed here by tests/narx/simulate_hysteresis.py's
  model of the actuator driven by the static inverse u = r / d (the preset's d).
Exit 0 when all pass."""
import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools"))
sys.path.insert(0, HERE)
import loop_log  # noqa: E402
import train_narx  # noqa: E402
import simulate_hysteresis as sim  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    loop_log.add_run_arguments(ap, duration_default=3.0)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--settle-s", type=float, default=1.0)
    ap.add_argument("--gain", type=float, default=15.0, help="driver gain (the config's)")
    ap.add_argument("--max-move", type=float, default=1.0, help="trust region, driver V (the config's)")
    ap.add_argument("--output-max-m", type=float, default=38.5e-6, help="soft bound (the config's)")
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

    # the decisions
    net = train_narx.read_weights(args.weights)
    L = net.layout
    if (L.ny, L.nu, L.np, L.deriv) != (2, 2, 6, 1):
        print(f"FAIL this check is written for ny = nu = 2, Np = 6 with the derivative, not {args.weights}")
        return 1

    def predict(yk, yk1, uk1, uk2, v):
        """y_model(k+1..k+6) for driver inputs v (array), u held at gain v."""
        v = np.atleast_1d(v)
        X = np.zeros((len(v), L.n_inputs))
        X[:, :6] = args.gain * v[:, None]
        X[:, 6], X[:, 7], X[:, 8], X[:, 9] = uk1, uk2, yk, yk1
        X[:, 10] = (yk - yk1) / L.Ts
        return net.predict(X)

    worst, checked = -np.inf, 0
    for k in range(4, n - 7, args.every):
        # d(k): this sample's y against the model's y(k | k-1) for the move applied at k-1
        d = Y[k] - predict(Y[k - 1], Y[k - 2], U[k - 2], U[k - 3], U[k - 1] / args.gain)[0, 0]
        v_prev = U[k - 1] / args.gain
        lo, hi = max(0.0, v_prev - args.max_move), min(10.0, v_prev + args.max_move)
        grid = np.append(np.linspace(lo, hi, 4001), U[k] / args.gain)
        P = predict(Y[k], Y[k - 1], U[k - 1], U[k - 2], grid) + d
        eps = np.maximum(0.0, np.maximum(np.max(P - args.output_max_m, axis=1), np.max(-P, axis=1)))
        J = np.sum(((R[k + 1:k + 7] - P) / 1e-6) ** 2, axis=1) + 1e4 * (eps / 1e-6) ** 2
        v = U[k] / args.gain
        inside = lo - 1e-9 <= v <= hi + 1e-9
        excess = (J[-1] - np.min(J[:-1])) / (1.0 + np.min(J[:-1]))
        worst = max(worst, excess if inside else np.inf)
        checked += 1
    check(worst <= 1e-4, f"{checked} decisions: each minimises the cost recomputed in numpy within the trust "
                         f"region (worst relative excess over a 4001-point grid {worst:.2e} <= 1e-4; negative: better than the grid)")

    # tracking against the open loop's error on the same reference
    sel = T >= args.settle_s
    e = (R - Y)[sel] * 1e6
    rmse, emax = float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))
    u_ol = np.clip(R / sim.D_M_PER_V, 0.0, 150.0)
    u_sim, y_sim = sim_open_loop(u_ol, L.Ts)
    e_ol = (R - y_sim)[sel] * 1e6
    rmse_ol, emax_ol = float(np.sqrt(np.mean(e_ol ** 2))), float(np.max(np.abs(e_ol)))
    print(f"     tracking from t = {args.settle_s} s: NARX MPC RMSE {rmse:.4f} um, max {emax:.4f} um; "
          f"open loop (u = r / d, numpy model) RMSE {rmse_ol:.4f} um, max {emax_ol:.4f} um")
    check(rmse <= args.fraction * rmse_ol, f"RMSE {rmse:.4f} <= {args.fraction} x {rmse_ol:.4f} um")
    check(emax <= args.fraction_max * emax_ol, f"max |e| {emax:.4f} <= {args.fraction_max} x {emax_ol:.4f} um")
    return 0 if check.ok else 1


def sim_open_loop(u, Ts):
    """simulate_hysteresis.py's actuator model driven by u(k): y(k) before u(k) acts."""
    import math
    wa = 2 * math.pi * sim.AMPLIFIER_HZ
    s = np.zeros(2)
    y = np.zeros(len(u))
    dt = Ts / 20

    def f(s, uk):
        dv = wa * (uk - s[0])
        dh = sim.ALPHA * sim.D_M_PER_V * dv - sim.BETA_PER_V * abs(dv) * s[1] - sim.GAMMA_PER_V * dv * abs(s[1])
        return np.array([dv, dh])

    for k in range(len(u)):
        y[k] = sim.D_M_PER_V * s[0] - s[1]
        for _ in range(20):
            k1 = f(s, u[k]); k2 = f(s + dt / 2 * k1, u[k]); k3 = f(s + dt / 2 * k2, u[k]); k4 = f(s + dt * k3, u[k])
            s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return u, y


if __name__ == "__main__":
    sys.exit(main())
