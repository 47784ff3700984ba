#!/usr/bin/env python3
"""A PID with a filtered derivative in closed loop (tools/run_loop.py: logger,
controller, plant_sim in lockstep) on a staircase reference, checked from the log
(tools/loop_log.py: the stock lcm.EventLog) independently of the C code:

- every sensor sample answered by a command; a controller status for every sample
  k = 0..n, mode 1 (feedback) on each; status error_m = r(k) - y(k) from the logged
  reference and sensor;
- the discrete law of controller/pid.h, written out below (recompute_pid), with the
  gains read here from the --config files, driven by the logged error_m and u_ff_V,
  gives the logged u_fb_V on every sample within --rel-tol relative (floor 1 V);
- the derivative acts: its largest |d(k)| is at least --min-derivative-share of the
  span of u_fb over the run (so a controller that dropped kd fails the recompute by
  that much, and a kd too small to matter fails this check);
- tracking: on every plateau of the staircase, from --settle-after-step-s after its
  step on, |r - y| <= --max-settled-error-um; past the step, y overshoots r by at most
  --max-overshoot-um.
--model-kd-V-s-per-m replaces kd in the recompute only (kd = 0: what a controller
ignoring kd would have sent): to show that the recompute check fails. --no-run checks
an existing log. Prints every number and one line per check; exit 0 when all pass,
2 when the configs lack a key the law needs."""
import argparse
import configparser
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402

GAINS = ("kp_V_per_m", "ki_V_per_m_s", "kd_V_s_per_m", "derivative_filter_s", "sample_period_s",
         "u_min_V", "u_max_V")


def controller_section(paths):
    """[controller] of the config files, later files overriding earlier ones."""
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), interpolation=None, strict=False)
    cp.optionxform = str
    for p in paths:
        with open(p) as f:
            cp.read_file(f)
    return dict(cp["controller"]) if cp.has_section("controller") else {}


def recompute_pid(error_m, u_ff_V, kp_V_per_m, ki_V_per_m_s, kd_V_s_per_m, derivative_filter_s,
                  sample_period_s, u_min_V, u_max_V):
    """u_fb(k) and the derivative term d(k) of pid.h's law, from a fresh start at k = 0:

      i(k) = i(k-1) + ki T e(k)                               backward Euler
      d(k) = a d(k-1) + (1 - a) kd (e(k) - e(k-1)) / T        a = tau / (tau + T), d(0) = 0
      v(k) = u_ff(k) + kp e(k) + i(k) + d(k)
      u(k) = clamp(v(k), u_min, u_max),  u_fb(k) = u(k) - u_ff(k)

    and conditional integration: when u(k) is at u_max with e(k) > 0, or at u_min with
    e(k) < 0, i(k) = i(k-1) (the candidate above still enters v(k))."""
    T, tau = sample_period_s, derivative_filter_s
    a = tau / (tau + T)
    n = len(error_m)
    u_fb, d_V, saturated = np.zeros(n), np.zeros(n), np.zeros(n, dtype=int)
    integral, derivative, previous = 0.0, 0.0, None
    for k in range(n):
        e, ff = float(error_m[k]), float(u_ff_V[k])
        candidate = integral + ki_V_per_m_s * T * e
        if previous is not None:
            derivative = a * derivative + (1.0 - a) * (kd_V_s_per_m * (e - previous) / T)
        v = ff + kp_V_per_m * e + candidate + derivative
        u, sat = v, 0
        if v > u_max_V:
            u, sat = u_max_V, 1
        elif v < u_min_V:
            u, sat = u_min_V, -1
        if not (sat > 0 and e > 0.0) and not (sat < 0 and e < 0.0):
            integral = candidate
        previous = e
        u_fb[k], d_V[k], saturated[k] = u - ff, derivative, sat
    return u_fb, d_V, saturated


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    loop_log.add_run_arguments(ap)
    ap.add_argument("--rel-tol", type=float, default=1e-9, help="u_fb recompute, relative (floor 1 V)")
    ap.add_argument("--min-derivative-share", type=float, required=True,
                    help="max |d| / (max u_fb - min u_fb) at least this")
    ap.add_argument("--settle-after-step-s", type=float, required=True)
    ap.add_argument("--max-settled-error-um", type=float, required=True)
    ap.add_argument("--max-overshoot-um", type=float, required=True)
    ap.add_argument("--model-kd-V-s-per-m", type=float, help="kd of the recompute only (to show it can fail)")
    args = ap.parse_args()

    c = controller_section(args.config)
    missing = [g for g in GAINS + ("mode",) if g not in c]
    if missing or c["mode"] != "fb" or int(c.get("feedback_decimation", "1")) != 1:
        print(f"check_pid_derivative: the configs need [controller] mode = fb, feedback_decimation 1 and "
              f"{', '.join(GAINS)}; missing {missing or 'none'}, mode {c.get('mode')}", file=sys.stderr)
        return 2
    gains = {g: float(c[g]) for g in GAINS}
    model = dict(gains)
    if args.model_kd_V_s_per_m is not None:
        model["kd_V_s_per_m"] = args.model_kd_V_s_per_m
    print("     law: " + ", ".join(f"{g} {model[g]:.6g}" for g in GAINS))

    run = loop_log.run_and_read(args)
    if run is None:
        return 1
    y, r, u, t, st = run.y, run.r, run.u, run.t, run.status
    check = loop_log.Checks()

    n = max(y) + 1 if y else 0
    ks = list(range(n))
    complete = n > 0 and all(k in u and k in st and k in r for k in ks)
    check(complete and n >= round(0.99 * args.duration_s / gains["sample_period_s"]),
          f"{n} samples, each answered by a command, a reference and a status")
    if not complete:
        return 1
    s = [st[k] for k in ks]
    check(all(m.mode == 1 for m in s), "status mode 1 (feedback) on every sample")
    e_log = np.array([m.error_m[0] for m in s])
    e_ry = np.array([r[k] - y[k] for k in ks])
    check(np.array_equal(e_log, e_ry), f"status error_m = r - y on every sample "
          f"(max difference {float(np.max(np.abs(e_log - e_ry))):.3g} m)")

    # ---- the law, sample by sample ----
    u_ff = np.array([m.u_ff_V[0] for m in s])
    u_fb_log = np.array([m.u_fb_V[0] for m in s])
    u_fb, d_V, saturated = recompute_pid(e_log, u_ff, **model)
    dev = np.abs(u_fb - u_fb_log)
    scale = np.maximum(np.abs(u_fb_log), 1.0)
    worst = int(np.argmax(dev / scale))
    print(f"     recompute: max |u_fb - logged| {float(np.max(dev)):.3g} V (worst at k = {worst}: "
          f"{u_fb[worst]:.9g} V vs {u_fb_log[worst]:.9g} V); {int(np.count_nonzero(saturated))} clamped samples")
    check(bool(np.all(dev <= args.rel_tol * scale)),
          f"u_fb recomputed from error_m with pid.h's law = logged u_fb on all {n} samples "
          f"(|diff| <= {args.rel_tol:g} x max(|u_fb|, 1 V))")
    span = float(np.max(u_fb_log) - np.min(u_fb_log))
    d_peak = float(np.max(np.abs(d_V)))
    p_rms = float(np.sqrt(np.mean((model["kp_V_per_m"] * e_log) ** 2)))
    d_rms = float(np.sqrt(np.mean(d_V ** 2)))
    share = d_peak / span if span > 0 else 0.0
    print(f"     derivative: max |d| {d_peak:.4g} V, u_fb span {span:.4g} V; RMS d {d_rms:.4g} V vs "
          f"RMS kp e {p_rms:.4g} V")
    check(share >= args.min_derivative_share,
          f"derivative share max |d| / span(u_fb) {share:.3f} >= {args.min_derivative_share}")

    # ---- tracking, plateau by plateau ----
    r_arr = np.array([r[k] for k in ks])
    steps = [0] + [k for k in range(1, n) if r_arr[k] != r_arr[k - 1]]
    bounds = steps + [n]
    settle = int(round(args.settle_after_step_s / gains["sample_period_s"]))
    settled, overshoot = [], []
    for k0, k1 in zip(bounds[:-1], bounds[1:]):
        up = np.sign(e_log[k0]) if e_log[k0] != 0 else 1.0
        overshoot.append(float(np.max(-up * e_log[k0:k1])) * 1e6)
        if k0 + settle < k1:
            settled.append(float(np.max(np.abs(e_log[k0 + settle:k1]))) * 1e6)
    print(f"     {len(steps)} plateaus (steps at t = "
          f"{', '.join(f'{t[k]:.3f}' for k in steps)} s); from {args.settle_after_step_s * 1e3:g} ms after each "
          f"step max |e| per plateau: {', '.join(f'{v:.3g}' for v in settled)} um; overshoot per step: "
          f"{', '.join(f'{v:.3g}' for v in overshoot)} um")
    check(len(steps) >= 4 and len(settled) == len(steps), f"{len(steps)} plateaus, each longer than the settling time")
    max_settled = max(settled) if settled else math.inf
    check(max_settled <= args.max_settled_error_um,
          f"settled max |e| {max_settled:.4g} <= {args.max_settled_error_um} um")
    check(max(overshoot) <= args.max_overshoot_um, f"overshoot {max(overshoot):.4g} <= {args.max_overshoot_um} um")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
