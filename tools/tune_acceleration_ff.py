#!/usr/bin/env python3
"""One step of seed 003's tuning of the acceleration feedforward u_ff = k_fa r'' from a
logged run: the gain is right when the tracking error is uncorrelated with the
reference acceleration (seed 003, docs/papers.md; for a mass the optimum is k_fa = m, docs/models.md).

From the log (tools/loop_log.py read(): PEA_REFERENCE r, PEA_SENSOR y, PEA_COMMAND u,
PEA_CONTROLLER_STATUS), on the samples from --settle-s on:

  r''   the second central difference of the logged r, (r(k+1) - 2 r(k) + r(k-1)) / T^2:
        reference_t carries r and r' only (lcmtypes/reference_t.lcm), no r''. For a
        sine sampled at T this is the controller's exact r'' times
        (sin(w T/2) / (w T/2))^2, within 0.1 % below w T = 0.1 (160 Hz at 10 kHz),
        a factor that does not change where the correlation is zero.
  e     r - y
  G     the actuator's gain in m/V: the least-squares slope of y(k) on u(k) over the
        same samples, cov(y, u) / var(u), i.e. the in-phase gain of the logged loop at
        the run's frequency (it includes the stage's dynamic amplification, as the
        update needs). With hysteresis it is the loop's chord slope, lower than the
        small-signal slope at the loop's tips where |r''| is largest, so the step
        overshoots by that ratio (16 % on the P-611.1S preset's MPI at 150 Hz): iterate.
        --gain-m-per-V gives G instead.
  dk    = cov(e, r'') / (G var(r'')), the k_fa change that makes e uncorrelated with
        r'' if the actuator answered a change of u with G: with
        u -> u + dk r'', y -> y + G dk r'', so cov(e, r'') -> cov(e, r'') - G dk var(r'').

It prints corr(e, r'') of the run, G, dk and the proposed k_fa = k_fa(run) + dk, and
with --out writes the INI override to give the controller next:

    [feedforward]
    acceleration_gain_V_s2_per_m = ...

k_fa(run) is the acceleration_gain_V_s2_per_m of the --config files of the run (read
in order, the last one wins, as the nodes do), or --current-gain-V-s2-per-m; with
neither, 0. Repeat run -> tune until |corr| is small: seed 003's procedure is manual
iteration, and the update is exact only for a linear actuator without feedback (with
feedback the loop's sensitivity scales the step as well).

Where it applies: the controller adds k_fa r'' in modes ff and ff+fb only (for model =
none as a term alone), and its reference generator gives r'' for kind = sine only (0
for the other kinds: a triangle's corners are not fed forward), so tune on a sine
run; for a pure sine r'' = -w^2 (r - mean r), so the step also absorbs a static gain
error of the feedforward in phase with r (make the hysteresis inverse good first).
It warns (stderr, still exit 0) when the status shows a mode without feedforward, when
r'' is impulsive (not a sine: peak above 4x its RMS) and when the proposed k_fa is
negative (no mass is: what it fits is not inertia).

Examples:
  tools/tune_acceleration_ff.py --log run1.lcmlog --settle-s 0.1 \\
      --config config/controllers/seed003_acceleration_ff.ini --out kfa.ini
  # then run again with --config ... --config kfa.ini, and tune that log

Exit status: 0 ok; 2 for a log that cannot be read, lacks the reference, sensor or
command channel, holds too few samples after --settle-s, or has no reference
acceleration (var(r'') = 0), and for bad options."""
import argparse
import configparser
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import loop_log  # noqa: E402

MIN_SAMPLES = 100
CREST_MAX = 4.0  # peak / RMS of r'' above which it is not a smooth (sine) acceleration
KEY = "acceleration_gain_V_s2_per_m"
MODES_WITH_FEEDFORWARD = {2: "ff", 3: "ff+fb"}  # controller_status_t.mode
MODE_NAMES = {0: "idle", 1: "fb", 2: "ff", 3: "ff+fb", 4: "mpc"}
# loop_log.LogError where loop_log has it; an unreadable file raises OSError otherwise
LOG_ERRORS = (getattr(loop_log, "LogError", OSError), OSError)


class UsageError(RuntimeError):
    """A log or option this tool cannot use; one line, exit 2."""


def gain_from_configs(paths):
    """[feedforward] acceleration_gain_V_s2_per_m of the INI files, the last one that sets it."""
    k_fa = None
    for path in paths:
        cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), interpolation=None, strict=False)
        try:
            with open(path) as f:
                cp.read_file(f)
        except (OSError, configparser.Error) as err:
            raise UsageError(f"--config {path}: {err}") from None
        if cp.has_option("feedforward", KEY):
            try:
                k_fa = float(cp.get("feedforward", KEY))
            except ValueError:
                raise UsageError(f"--config {path}: [feedforward] {KEY} is not a number") from None
    return k_fa


def analyse(run, settle_s, gain_m_per_V=None, prefix="PEA_"):
    """The regression of one run: a dict with n, T_s, corr, cov, var_a, G, dk, rmse_m."""
    missing = [prefix + ch for ch, m in (("REFERENCE", run.r), ("SENSOR", run.y), ("COMMAND", run.u)) if not m]
    if missing:
        raise UsageError(f"no {', '.join(missing)} messages in the log: the tuning needs the reference r, the "
                         f"measurement y and the command u of each sample, as the logger records them in a "
                         f"closed-loop run (another channel prefix: --prefix)")
    ks = run.common("r", "y", "u")
    # r'' by the central difference: only samples whose neighbours are logged too
    inner = [k for k in ks if k - 1 in run.r and k + 1 in run.r and run.t[k] >= settle_s]
    if len(inner) < MIN_SAMPLES:
        raise UsageError(f"only {len(inner)} samples with r, y and u from t = {settle_s:g} s on; the "
                         f"regression needs {MIN_SAMPLES}")
    t = np.array([run.t[k] for k in ks])
    T_s = float(np.median(np.diff(t)))
    if not T_s > 0.0:
        raise UsageError("the sensor times do not increase: no sample period")
    r = np.array([run.r[k] for k in inner])
    a = np.array([run.r[k + 1] - 2.0 * run.r[k] + run.r[k - 1] for k in inner]) / T_s ** 2
    y = np.array([run.y[k] for k in inner])
    u = np.array([run.u[k] for k in inner])
    e = r - y
    var_a = float(np.var(a))
    if not var_a > 0.0:
        raise UsageError("the reference has no acceleration after the settle time (var(r'') = 0): tune on a "
                         "sine run (the controller gives r'' for [reference] kind = sine only)")
    cov_ea = float(np.mean((e - e.mean()) * (a - a.mean())))
    var_e = float(np.var(e))
    corr = cov_ea / math.sqrt(var_e * var_a) if var_e > 0.0 else 0.0
    if gain_m_per_V is None:
        var_u = float(np.var(u))
        if not var_u > 0.0:
            raise UsageError("the command is constant after the settle time: no gain to estimate "
                             "(give --gain-m-per-V)")
        G = float(np.mean((y - y.mean()) * (u - u.mean()))) / var_u
        if not G > 0.0:
            raise UsageError(f"the least-squares slope of y on u is {G:.4g} m/V, not > 0: give --gain-m-per-V")
    else:
        G = gain_m_per_V
    crest = float(np.max(np.abs(a - a.mean()))) / math.sqrt(var_a)
    return {"crest": crest, "n": len(inner), "T_s": T_s, "from_s": float(run.t[inner[0]]), "corr": corr, "cov": cov_ea,
            "var_a": var_a, "G": G, "dk": cov_ea / (G * var_a), "rmse_m": float(np.sqrt(np.mean(e ** 2))),
            "a_rms": math.sqrt(float(np.mean(a ** 2))), "u_rms_V": float(np.std(u))}


def check_modes(run):
    """A warning when the controller did not apply a feedforward term (mode fb or mpc)."""
    if not run.status:
        return ("no PEA_CONTROLLER_STATUS in the log: cannot check that the controller ran in mode ff or "
                "ff+fb, the only ones where it adds k_fa r''")
    modes = sorted({m.mode for m in run.status.values()})
    other = [m for m in modes if m not in MODES_WITH_FEEDFORWARD]
    if other:
        return (f"the controller ran in mode {', '.join(MODE_NAMES.get(m, str(m)) for m in other)}: it adds "
                f"k_fa r'' only in modes ff and ff+fb, so the proposed gain acts only once [controller] mode is one "
                f"of them")
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(prog="tune_acceleration_ff.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--log", required=True, nargs="+", metavar="LOG",
                    help="event log of the run (a rotated run: its parts, in order)")
    ap.add_argument("--settle-s", type=float, default=0.0,
                    help="use the samples from this time on (the start-up transient left out; default 0)")
    ap.add_argument("--config", action="append", default=[], metavar="INI",
                    help="the controller's config files of the run, for its k_fa (repeatable, in order)")
    ap.add_argument("--current-gain-V-s2-per-m", type=float, metavar="K",
                    help="k_fa of the run (instead of reading it from --config)")
    ap.add_argument("--gain-m-per-V", type=float, metavar="G",
                    help="actuator gain G for the update (default: the slope of y on u in the log)")
    ap.add_argument("--out", metavar="INI", help="write the [feedforward] override with the proposed k_fa here")
    ap.add_argument("--prefix", default="PEA_", help="channel prefix of the run (default PEA_)")
    loop_log.add_accept_torn_argument(ap)
    args = ap.parse_args(argv)
    try:
        if args.gain_m_per_V is not None and not (args.gain_m_per_V > 0.0 and math.isfinite(args.gain_m_per_V)):
            raise UsageError("--gain-m-per-V must be a finite number > 0")
        if args.current_gain_V_s2_per_m is not None:
            k_run, k_from = args.current_gain_V_s2_per_m, "--current-gain-V-s2-per-m"
        else:
            k_run = gain_from_configs(args.config)
            k_from = "--config" if k_run is not None else "assumed: no --config sets it"
            k_run = 0.0 if k_run is None else k_run
        run = loop_log.read(args.log if len(args.log) > 1 else args.log[0], args.prefix,
                            accept_torn=args.accept_torn)
        res = analyse(run, args.settle_s, args.gain_m_per_V, args.prefix)
    except UsageError as err:
        print(f"tune_acceleration_ff: {args.log[0]}: {err}", file=sys.stderr)
        return 2
    except LOG_ERRORS as err:
        print(f"tune_acceleration_ff: {err}", file=sys.stderr)
        return 2
    warnings = [check_modes(run)]
    if res["crest"] > CREST_MAX:
        warnings.append(f"r'' is impulsive (peak {res['crest']:.1f} x its RMS; a sine's is 1.4): the reference is "
                        f"not a sine, and the controller feeds r'' = 0 for every other kind, so k_fa does nothing "
                        f"on such a run and this update is meaningless")
    k_new = k_run + res["dk"]
    if k_new < 0.0:
        warnings.append(f"the proposed k_fa {k_new:.4g} is negative, no mass is: the error in phase with r'' is not "
                        f"inertia here (for a sine r'' = -w^2 (r - mean r): a gain error of the feedforward looks "
                        f"the same); correct the hysteresis inverse first, or tune at a frequency where inertia shows")
    for warning in filter(None, warnings):
        print(f"tune_acceleration_ff: warning: {warning}", file=sys.stderr)
    g_from = "--gain-m-per-V" if args.gain_m_per_V is not None else "least-squares slope of y on u"
    print(f"tune_acceleration_ff: {res['n']} samples from t = {res['from_s']:.4f} s at T = {res['T_s'] * 1e6:.1f} us "
          f"(r'': second difference of the logged r)")
    print(f"  RMSE of e = r - y           {res['rmse_m'] * 1e6:.4f} um")
    print(f"  r'' RMS                     {res['a_rms']:.4g} m/s^2")
    print(f"  corr(e, r'') before         {res['corr']:+.4f}")
    print(f"  cov(e, r'') / var(r'')      {res['cov'] / res['var_a']:.6g} s^2")
    print(f"  G ({g_from})  {res['G']:.6g} m/V")
    print(f"  k_fa of the run             {k_run:.6g} V s^2/m ({k_from})")
    print(f"  dk = cov / (G var)          {res['dk']:+.6g} V s^2/m")
    print(f"  proposed k_fa               {k_new:.6g} V s^2/m")
    print(f"  its term k_fa r'', RMS      {abs(k_new) * res['a_rms']:.4g} V (command u: {res['u_rms_V']:.4g} V RMS "
          f"about its mean)")
    if args.out:
        with open(args.out, "w") as f:
            f.write(f"; tools/tune_acceleration_ff.py on {', '.join(os.path.basename(p) for p in args.log)} "
                    f"from t = {res['from_s']:.4f} s: corr(e, r'') {res['corr']:+.4f},\n"
                    f"; G {res['G']:.6g} m/V ({g_from}), k_fa {k_run:.6g} {res['dk']:+.6g} V s^2/m\n"
                    f"[feedforward]\n{KEY} = {k_new:.9g}\n")
        print(f"  wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
