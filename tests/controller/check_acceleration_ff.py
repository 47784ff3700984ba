#!/usr/bin/env python3
"""Seed 003's acceleration-feedforward tuning in closed loop (tools/run_loop.py:
logger, controller, plant_sim in lockstep), judged independently of the C code and
of the tuning tool:

  run 1 with k_fa = 0 (the configs' value), then --steps times: tools/
  tune_acceleration_ff.py on the last log -> [feedforward] override -> the next run.

Checks (stock lcm.EventLog through tools/loop_log.py, numpy):
- the tool: --help documents the INI key, and a log without the loop's channels is
  refused with exit 2 and a message naming them;
- every run: every sensor sample answered, status mode 2 (ff) on every sample;
- the controller applies k_fa r'' with r'' the sine's own (r = min + (max - min)/2
  (1 - cos w t), r'' = (max - min)/2 w^2 cos w t, from the configs' [reference]):
  u_ff(run i) - u_ff(run 1) = k_fa,i r''(t_k) on every unclamped sample (the MPI inverse
  sees only r, so it is the same in both runs);
- the tool's corr(e, r'') (second difference of the logged r) equals the one computed
  here with the analytic r'';
- final run: |corr(e, r'')| <= --max-correlation; RMSE of run 1 / RMSE of the final
  run >= --rmse-factor; max |e| and RMSE within the bounds given;
- converged: the tool's next step on the final run is below --converged-fraction of k_fa;
- the tuned k_fa agrees with the optimum computed here from the plant preset alone
  (--preset), two ways (optimum_from_preset says how): within --reference-tolerance
  with the closed form k_fa* = (1 - 1/Re H(jw)) / (G w^2), which is m / (k G) for a
  bare mass-spring stage (H the stage's normalised frequency response with the
  amplifier's first-order lag and the sample-and-hold e^(-jwT/2) sinc(wT/2), G the
  small-signal gain in m/V of the preset's MPI along the tracked loop: seed 001 (docs/papers.md) eq.
  (1), (6), (8) re-implemented here, driven quasi-statically by the voltage path that
  makes it follow r, G = sum(dGamma a) / (eps sum(a^2)) for a perturbation eps a of
  that path, a = r''); and within --steady-state-tolerance with a steady-state
  simulation of the same stage here (the lags acting before the loop-varying gain,
  which the closed form leaves out).
Prints every number and one line per check; exit 0 when all pass."""
import argparse
import configparser
import math
import os
import re
import subprocess
import sys

import lcm
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402

KEY = "acceleration_gain_V_s2_per_m"


def ini(paths):
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), interpolation=None, strict=False)
    for p in paths:
        with open(p) as f:
            cp.read_file(f)
    return cp


# ---- the independent optimum, from the plant preset only ---------------------------
class Mpi:
    """Seed 001's modified Prandtl-Ishlinskii operator, Gamma = w_s^T S_d[w_h^T H_r[x]]:
    play y = max(x - r, min(x + r, y_prev)) (eq. (1), from y = 0), one-sided dead zone
    S_d[v] = max(v - d, 0) for d > 0, v for d = 0 (eq. (6))."""

    def __init__(self, cp):
        def floats(key):
            return np.array([float(v) for v in cp.get("mpi", key).split(",")])
        self.r, self.w = floats("play_threshold_V"), floats("play_weight_m_per_V")
        self.d, self.ws = floats("dead_zone_threshold_m"), floats("dead_zone_weight")

    def step(self, x, y_prev):
        y = np.maximum(x - self.r, np.minimum(x + self.r, y_prev))
        v = float(self.w @ y)
        return float(self.ws @ np.where(self.d > 0.0, np.maximum(v - self.d, 0.0), v)), y

    def run(self, x):
        y, out = np.zeros_like(self.r), np.empty_like(x)
        for i, xi in enumerate(x):
            out[i], y = self.step(xi, y)
        return out

    def inverse_path(self, z, lo_V, hi_V):
        """x(t) with Gamma[x](t) = z(t), sample by sample by bisection (Gamma increases
        with x for the preset's weights: every partial sum of w_s is > 0)."""
        y, x = np.zeros_like(self.r), np.empty_like(z)
        for i, zi in enumerate(z):
            lo, hi = lo_V, hi_V
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if self.step(mid, y)[0] < zi else (lo, mid)
            x[i] = 0.5 * (lo + hi)
            y = self.step(x[i], y)[1]
        return x


def optimum_from_preset(preset, ref, points_per_period=400, periods=3, substeps=8, steady_periods=4):
    """k_fa* from the plant preset only (never the log, never the C code), two ways:

    closed form: (1 - 1/Re H(jw)) / (G w^2) = m / (k G) for a bare stage, H the normalised
      linear part (stage, amplifier lag, sample-hold, sensor), G the MPI's small-signal
      gain along the tracked loop (quasi-static, r''-weighted: the loop's tips count most);
    steady state: the same stage simulated here sample by sample over `steady_periods`
      periods, the MPI on the amplifier output (exact first-order response to the held
      command, `substeps` points per sample), the stage's answer to the fundamental of
      the MPI output by its phasor; k_fa found by the secant method on the in-phase part
      of e at r''. It keeps what the closed form drops: the lags acting before a gain
      that varies along the loop."""
    cp = ini([preset])
    num = lambda s, k, default=None: float(cp.get(s, k)) if cp.has_option(s, k) else default  # noqa: E731
    m, b, k = num("dynamics", "mass_kg"), num("dynamics", "damping_N_s_per_m"), num("dynamics", "stiffness_N_per_m")
    af = num("dynamics", "amplification", 1.0)
    g_amp = num("amplifier", "gain", 1.0)  # plant.c's default: the command is the output setpoint
    f_amp = num("amplifier", "bandwidth_Hz", 0.0)
    f_sensor = num("sensor", "bandwidth_Hz", 0.0)
    T = num("plant", "sample_period_s")
    lo_V, hi_V = num("amplifier", "min_V"), num("amplifier", "max_V")
    if cp.get("hysteresis", "model", fallback="") != "mpi" or not f_amp > 0.0:
        raise SystemExit(f"{preset}: the reference optimum here needs [hysteresis] model = mpi and an amplifier "
                         f"bandwidth")
    mpi = Mpi(cp)
    w = 2.0 * math.pi * ref["f_Hz"]
    span = ref["max_m"] - ref["min_m"]
    s = 1j * w
    M = af * k / (m * s * s + b * s + k)  # stage, output per free stack displacement
    if f_sensor > 0.0:
        M /= 1.0 + s / (2.0 * math.pi * f_sensor)
    H = M / af * np.exp(-s * T / 2) * np.sinc(w * T / 2 / math.pi) / (1.0 + s / (2.0 * math.pi * f_amp))

    # closed form
    t = np.arange(periods * points_per_period) / (points_per_period * ref["f_Hz"])
    r = ref["min_m"] + 0.5 * span * (1.0 - np.cos(w * t))
    a = 0.5 * span * w * w * np.cos(w * t)
    # stack displacement x = Gamma[va] at rest (k x = k Gamma), output y = AF x, va = g u
    va = mpi.inverse_path(r / af, g_amp * lo_V, g_amp * hi_V)
    eps = 0.05 / float(np.max(np.abs(a)))  # 0.05 V at the largest |r''|
    last = slice((periods - 1) * points_per_period, periods * points_per_period)
    dz = af * (mpi.run(va + g_amp * eps * a) - mpi.run(va - g_amp * eps * a))
    G = float(np.sum(dz[last] * a[last]) / (2.0 * eps * np.sum(a[last] ** 2)))
    chord = float(np.ptp(r[last]) / (np.ptp(va[last]) / g_amp))
    k_closed = (1.0 - 1.0 / H.real) / (G * w * w)

    # steady state, on the controller's sample grid
    n = int(round(steady_periods / (ref["f_Hz"] * T)))
    tk = np.arange(n) * T
    rk = ref["min_m"] + 0.5 * span * (1.0 - np.cos(w * tk))
    ak = 0.5 * span * w * w * np.cos(w * tk)
    u0 = mpi.inverse_path(rk / af, g_amp * lo_V, g_amp * hi_V) / g_amp  # the exact inverse, sample by sample
    decay = math.exp(-2.0 * math.pi * f_amp * T / substeps)
    ts = (tk[:, None] + T * np.arange(1, substeps + 1)[None, :] / substeps).ravel()
    tail = ts > ts[-1] - 2.0 / ref["f_Hz"] + 1e-12  # the last two periods

    def in_phase_error(k_fa):
        """Re(E1 conj(A1)): the part of e in phase with r'' (zero where they are uncorrelated)."""
        v, state, z = 0.0, np.zeros_like(mpi.r), np.empty(n * substeps)
        for i, ui in enumerate(g_amp * (u0 + k_fa * ak)):
            for j in range(substeps):
                v = ui + (v - ui) * decay
                z[i * substeps + j], state = mpi.step(v, state)
        Z1 = 2.0 * np.mean(z[tail] * np.exp(-1j * w * ts[tail]))  # z ~ Re(Z1 e^(jwt)) + ...
        E1 = -0.5 * span - M * Z1                                    # r - mean r = Re(-span/2 e^(jwt))
        return float((E1 * (0.5 * span * w * w)).real)

    k0, k1 = 0.0, m / (k * G)
    c0, c1 = in_phase_error(k0), in_phase_error(k1)
    for _ in range(4):
        k0, c0, k1 = k1, c1, k1 - c1 * (k1 - k0) / (c1 - c0)
        c1 = in_phase_error(k1)
    return {"k_closed": k_closed, "k_steady": k1, "G": G, "chord": chord, "m_over_kG": m / (k * G), "re_H": H.real,
            "m_over_kd": m / (k * num("hysteresis", "d_m_per_V")) if cp.has_option("hysteresis", "d_m_per_V") else None}


# ---- the runs ---------------------------------------------------------------------
def judge(log, ref, settle_s):
    run = loop_log.read(log)
    n = max(run.y) if run.y else 0
    ks = [k for k in run.common("y", "r", "status") if run.t[k] >= settle_s]
    t = np.array([run.t[k] for k in ks])
    e = np.array([run.r[k] - run.y[k] for k in ks])
    w = 2.0 * math.pi * ref["f_Hz"]
    a = 0.5 * (ref["max_m"] - ref["min_m"]) * w * w * np.cos(w * t)
    return {"run": run, "n": n, "answered": n > 0 and all(k in run.u for k in range(n)),
            "modes": sorted({m.mode for m in run.status.values()}), "rmse_um": float(np.sqrt(np.mean(e ** 2))) * 1e6,
            "max_um": float(np.max(np.abs(e))) * 1e6, "corr": float(np.corrcoef(e, a)[0, 1])}


def tune(tool, log, settle_s, configs, out):
    cmd = [sys.executable, tool, "--log", log, "--settle-s", str(settle_s), "--out", out]
    cmd += [a for c in configs for a in ("--config", c)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    for line in p.stdout.splitlines():
        print("     | " + line)
    if p.returncode != 0:
        raise SystemExit(f"FAIL tune_acceleration_ff.py exit {p.returncode}: {p.stderr.strip()}")
    corr = re.search(r"corr\(e, r''\) before\s+([-+0-9.eE]+)", p.stdout)
    return float(ini([out]).get("feedforward", KEY)), float(corr.group(1)) if corr else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--run-loop", required=True)
    ap.add_argument("--tool", required=True, help="tools/tune_acceleration_ff.py")
    ap.add_argument("--out", required=True, help="folder for the logs and overrides")
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--config", action="append", default=[], help="every node (the controller's, run 1)")
    ap.add_argument("--plant-config", action="append", default=[])
    ap.add_argument("--preset", required=True, help="the plant preset, for the reference optimum")
    ap.add_argument("--duration-s", type=float, required=True)
    ap.add_argument("--settle-s", type=float, required=True)
    ap.add_argument("--steps", type=int, default=2, help="tuning steps (runs: steps + 1)")
    ap.add_argument("--max-correlation", type=float, required=True)
    ap.add_argument("--rmse-factor", type=float, required=True)
    ap.add_argument("--max-error-um", type=float, required=True)
    ap.add_argument("--rmse-um", type=float, required=True)
    ap.add_argument("--reference-tolerance", type=float, required=True, help="relative, to the closed form")
    ap.add_argument("--steady-state-tolerance", type=float, required=True, help="relative, to the steady-state model")
    ap.add_argument("--converged-fraction", type=float, required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    check = loop_log.Checks()

    # the tool's command line
    h = subprocess.run([sys.executable, args.tool, "--help"], capture_output=True, text=True)
    check(h.returncode == 0 and KEY in h.stdout and "--settle-s" in h.stdout,
          f"tune_acceleration_ff.py --help (exit {h.returncode}) documents {KEY}")
    bare = os.path.join(args.out, "no_loop_channels.lcmlog")
    log = lcm.EventLog(bare, "w", overwrite=True)
    log.write_event(0, "PEA_HEARTBEAT", b"\0" * 8)
    log.close()
    p = subprocess.run([sys.executable, args.tool, "--log", bare], capture_output=True, text=True)
    check(p.returncode == 2 and all(c in p.stderr for c in ("PEA_REFERENCE", "PEA_SENSOR", "PEA_COMMAND")),
          f"a log without the loop's channels: exit {p.returncode}, '{p.stderr.strip()[:90]}...'")

    cfg = ini(args.config)
    ref = {"min_m": cfg.getfloat("reference", "min_m"), "max_m": cfg.getfloat("reference", "max_m"),
           "f_Hz": cfg.getfloat("reference", "frequency_Hz")}
    u_lim = (cfg.getfloat("controller", "u_min_V"), cfg.getfloat("controller", "u_max_V"))
    k_runs = [float(cfg.get("feedforward", KEY, fallback="0"))]
    configs, results = list(args.config), []
    for i in range(args.steps + 1):
        log = os.path.join(args.out, f"acceleration_ff_{i + 1}.lcmlog")
        cmd = loop_log.run_loop_command(args.run_loop, args.build, log, args.port, args.duration_s,
                                        configs, args.plant_config)
        if subprocess.run(cmd).returncode != 0:
            print(f"FAIL run_loop (run {i + 1})")
            return 1
        res = judge(log, ref, args.settle_s)
        results.append(res)
        print(f"     run {i + 1}: k_fa {k_runs[i]:.6g} V s^2/m: RMSE {res['rmse_um']:.4f} um, max |e| "
              f"{res['max_um']:.4f} um, corr(e, r'') {res['corr']:+.4f}")
        check(res["answered"], f"run {i + 1}: {res['n']} samples, each answered by a command")
        check(res["modes"] == [2], f"run {i + 1}: status mode 2 (ff) on every sample (modes {res['modes']})")
        if i:
            s1, si = results[0]["run"].status, res["run"].status
            w = 2.0 * math.pi * ref["f_Hz"]
            dev = [abs(si[k].u_ff_V[0] - s1[k].u_ff_V[0] - k_runs[i] * 0.5 * (ref["max_m"] - ref["min_m"]) * w * w
                       * math.cos(w * res["run"].t[k]))
                   for k in sorted(si) if k in s1 and k in res["run"].t
                   and all(u_lim[0] < s.u_ff_V[0] < u_lim[1] for s in (s1[k], si[k]))]
            check(len(dev) > 0.9 * res["n"] and max(dev) < 1e-9,
                  f"run {i + 1}: u_ff - u_ff(run 1) = k_fa r'' on {len(dev)} samples, max deviation "
                  f"{max(dev) if dev else float('nan'):.2e} V")
        override = os.path.join(args.out, f"acceleration_ff_{i + 1}.ini")
        k_next, c_tool = tune(args.tool, log, args.settle_s, configs, override)
        check(abs(c_tool - res["corr"]) < 1e-3,
              f"run {i + 1}: the tool's corr(e, r'') {c_tool:+.4f} = {res['corr']:+.4f} (analytic r'') within 1e-3")
        k_runs.append(k_next)
        configs = list(args.config) + [override]
    first, final, k_final = results[0], results[-1], k_runs[-2]
    check(abs(final["corr"]) <= args.max_correlation,
          f"final run: |corr(e, r'')| {abs(final['corr']):.4f} <= {args.max_correlation} (run 1: {first['corr']:+.4f})")
    factor = first["rmse_um"] / final["rmse_um"]
    check(factor >= args.rmse_factor, f"RMSE run 1 / final {first['rmse_um']:.4f} / {final['rmse_um']:.4f} um = "
          f"{factor:.3f} >= {args.rmse_factor}")
    check(final["max_um"] <= args.max_error_um, f"final run: max |e| {final['max_um']:.4f} <= {args.max_error_um} um")
    check(final["rmse_um"] <= args.rmse_um, f"final run: RMSE {final['rmse_um']:.4f} <= {args.rmse_um} um")
    step = abs(k_runs[-1] - k_final)
    check(step <= args.converged_fraction * abs(k_final),
          f"converged: the next step |{k_runs[-1] - k_final:+.3g}| <= {args.converged_fraction} x k_fa {k_final:.6g}")
    o = optimum_from_preset(args.preset, ref)
    print(f"     preset: small-signal gain along the loop G {o['G']:.5g} m/V (loop chord {o['chord']:.5g} m/V), "
          f"m/(k G) {o['m_over_kG']:.5g}, Re H(jw) {o['re_H']:.5f}"
          + (f"; m/(k d_m_per_V) {o['m_over_kd']:.5g}" if o["m_over_kd"] else ""))
    for name, value, tol in (("closed form (1 - 1/Re H)/(G w^2)", o["k_closed"], args.reference_tolerance),
                             ("steady-state model", o["k_steady"], args.steady_state_tolerance)):
        rel = (k_final - value) / value
        check(abs(rel) <= tol, f"tuned k_fa {k_final:.6g} = preset optimum, {name}, {value:.6g} V s^2/m "
              f"within {tol:.1%} ({rel:+.2%})")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
