#!/usr/bin/env python3
"""Closes one loop (tools/run_loop.py: logger, controller, plant_sim in lockstep) and
checks the log independently of the C code (stock lcm.EventLog + numpy):

- every sensor sample answered by a command, contiguous;
- max |r - y| and RMSE after --settle-s within the bounds given (none for an
  excitation run: open loop, its log is what identification needs);
- optional: the controller status mode (--mode), and that u_ff + u_fb = u;
- optional: --fast-feedback-every N: u_fb changes only on samples k % N == 0 while
  u_ff changes on the others too (multirate, seed 001 (docs/papers.md)).
Prints the metrics and one line per check; exit 0 when all pass."""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    loop_log.add_run_arguments(ap)
    ap.add_argument("--settle-s", type=float, default=0.0)
    ap.add_argument("--max-error-um", type=float)
    ap.add_argument("--rmse-um", type=float)
    ap.add_argument("--mode", type=int)
    ap.add_argument("--multirate", type=int, help="feedback decimation N to verify")
    args = ap.parse_args()

    run = loop_log.run_and_read(args)
    if run is None:
        return 1
    y, t, r, u, st = run.y, run.t, run.r, run.u, run.status
    check = loop_log.Checks()

    n = max(y) if y else 0
    check(n > 0 and all(k in u for k in range(n)), f"{n} samples, each answered by a command")
    ks = [k for k in range(n + 1) if k in r and k in y and t[k] >= args.settle_s]
    e = np.array([r[k] - y[k] for k in ks]) * 1e6
    max_e = float(np.max(np.abs(e))) if len(e) else float("inf")
    rmse = float(np.sqrt(np.mean(e ** 2))) if len(e) else float("inf")
    print(f"     tracking from t = {args.settle_s} s: max |e| {max_e:.4f} um, RMSE {rmse:.4f} um, "
          f"range {(max(r.values()) - min(r.values())) * 1e6:.1f} um")
    if args.max_error_um is not None:
        check(max_e <= args.max_error_um, f"max |e| {max_e:.4f} <= {args.max_error_um} um")
    if args.rmse_um is not None:
        check(rmse <= args.rmse_um, f"RMSE {rmse:.4f} <= {args.rmse_um} um")
    s = [st[k] for k in sorted(st)]
    check(len(s) >= n and all(abs(m.u_ff_V[0] + m.u_fb_V[0] - m.u_V[0]) < 1e-9 for m in s), "status: u_ff + u_fb = u, every sample")
    if args.mode is not None:
        check(all(m.mode == args.mode for m in s), f"status mode {args.mode} on every sample")
    if args.multirate:
        N = args.multirate
        fb_changes = [k for k in range(1, len(s)) if abs(s[k].u_fb_V[0] - s[k - 1].u_fb_V[0]) > 1e-12]
        ff_changes_between = [k for k in range(1, len(s)) if k % N and abs(s[k].u_ff_V[0] - s[k - 1].u_ff_V[0]) > 1e-12]
        # between slow instants u_fb changes only where the sum is clamped (u_fb = u - u_ff)
        unclamped_off = [k for k in fb_changes if k % N and 0.0 < s[k].u_V[0] < 150.0 and 0.0 < s[k - 1].u_V[0] < 150.0]
        check(not unclamped_off and len(fb_changes) > 10, f"feedback changes only every {N}th sample "
              f"({len(fb_changes)} changes, {len(unclamped_off)} off the slow grid)")
        check(len(ff_changes_between) > len(s) // 2, "feedforward changes at the fast rate")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
