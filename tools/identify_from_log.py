#!/usr/bin/env python3
"""Identification from a logged excitation run (./hil identify): pairs the command u(k)
(PEA_COMMAND voltage_V, held over [k, k+1); disabled commands left out) with the
measured response y(k+1) (PEA_SENSOR position_m), read by tools/loop_log.py, then

  --model bouc-wen|pi|mpi|memory-pi: writes them as CSV (t_s,u_V,y_m; t_s = t(k+1))
      beside --out and runs pea_identify on it, which prints its progress and fit
      report and writes the params INI the controller's [feedforward] reads; options
      this tool does not know go to pea_identify (after -- or not): --amplification
      11.5, --plays 7, --zero-start, ... (pea_identify --help);
  --model arx: fits y(k) = sum a_i y(k-i) + sum b_j u(k-j) by linear least squares
      (numpy) at the log's sample period (or every --decimate-th sample) and writes
      the [model] INI the controller's [mpc] reads;
  --csv-only OUT.csv: writes the CSV only (for pea_identify by hand, or
      tools/train_narx.py --csv with --decimate 1).

Models come from logged data only, never from the plant's preset.

Examples:
  ./hil identify --model bouc-wen --log run.lcmlog --out bw.ini --amplification 11.5
  tools/identify_from_log.py --identify build/hysteresis/pea_identify --log run.lcmlog \\
      --model mpi --out mpi.ini -- --plays 7 --dead-zones 3
  tools/identify_from_log.py --log run.lcmlog --model arx --na 1 --nb 1 --out arx.ini
  tools/identify_from_log.py --log run.lcmlog --csv-only uy.csv --decimate 10 --from-s 0.5

Exit status: pea_identify's (0 ok, 1 the fit failed, 2 bad input), or 2 for a log
that cannot be read or holds too few (u, y) pairs. A log torn in the middle of an
event is used up to the tear, with a warning."""
import argparse
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import loop_log  # noqa: E402

MIN_PAIRS = 100


def read_pairs(path, prefix="PEA_", from_s=0.0, accept_torn=False):
    """(t_s, u_V, y_m) arrays: t(k+1), u(k), y(k+1) for each enabled command k whose
    sensor sample k+1 is logged, from t(k+1) >= from_s on."""
    run = loop_log.read(path, prefix, accept_torn=accept_torn)
    ks = [k for k in sorted(run.command) if run.command[k].enable and k + 1 in run.y and run.t[k + 1] >= from_s]
    if len(ks) < MIN_PAIRS:
        raise loop_log.LogError(f"{path}: only {len(ks)} (command, sensor) pairs"
                                f"{f' from t = {from_s:g} s' if from_s else ''}; identification needs {MIN_PAIRS}")
    return (np.array([run.t[k + 1] for k in ks]), np.array([run.u[k] for k in ks]),
            np.array([run.y[k + 1] for k in ks]))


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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 allow_abbrev=False)
    ap.add_argument("--log", required=True, help="LCM event log of the excitation run")
    ap.add_argument("--model", choices=["bouc-wen", "pi", "mpi", "memory-pi", "arx"],
                    help="hysteresis model (fitted by pea_identify) or arx")
    ap.add_argument("--out", metavar="PARAMS.ini", help="params INI to write")
    ap.add_argument("--csv-only", metavar="OUT.csv", help="write the (t_s,u_V,y_m) CSV only, no fit")
    ap.add_argument("--identify", metavar="PEA_IDENTIFY", help="pea_identify binary (hysteresis models)")
    ap.add_argument("--prefix", default="PEA_", help="channel prefix of the run (default PEA_)")
    ap.add_argument("--decimate", type=int, default=1, metavar="N", help="keep every Nth pair (default 1)")
    ap.add_argument("--from-s", type=float, default=0.0, metavar="T_S", help="leave out pairs before t = T_S [s]")
    ap.add_argument("--na", type=int, default=1, help="arx: past outputs (default 1)")
    ap.add_argument("--nb", type=int, default=1, help="arx: past inputs (default 1)")
    ap.add_argument("--quiet", action="store_true", help="print only warnings and errors (not pea_identify's report)")
    loop_log.add_accept_torn_argument(ap)
    args, extra = ap.parse_known_args(argv)
    extra = extra[1:] if extra[:1] == ["--"] else extra
    if args.decimate < 1:
        ap.error("--decimate: expected a positive integer")
    if not args.csv_only and not (args.model and args.out):
        ap.error("give --model MODEL --out PARAMS.ini, or --csv-only OUT.csv")
    if extra and (args.csv_only or args.model == "arx"):
        ap.error(f"unknown options {' '.join(extra)} (pea_identify options go with a hysteresis model)")
    if args.model not in (None, "arx") and not args.csv_only and not args.identify:
        ap.error(f"--model {args.model} needs --identify PEA_IDENTIFY (./hil identify gives it)")
    # Everything that can be refused is refused before the log is read and the CSV written.
    for path in (args.out, args.csv_only):
        folder = os.path.dirname(os.path.abspath(path)) if path else None
        if folder and not os.path.isdir(folder):
            ap.error(f"cannot write {path}: no folder {folder}")
        if folder and not os.access(folder, os.W_OK):
            ap.error(f"cannot write {path}: the folder {folder} is not writable")
    csv = args.csv_only or (os.path.splitext(args.out)[0] + ".csv")
    cmd = [args.identify, "--model", args.model, "--csv", csv, "--out", args.out] + extra
    if args.model not in (None, "arx") and not args.csv_only:
        try:
            checked = subprocess.run(cmd + ["--check-options"])
        except OSError as err:
            print(f"identify_from_log: cannot run {args.identify}: {err.strerror}", file=sys.stderr)
            return 2
        if checked.returncode != 0:
            return checked.returncode
    say = (lambda *a, **k: None) if args.quiet else print
    t, u, y = read_pairs(args.log, args.prefix, args.from_s, args.accept_torn)
    if args.model == "arx" and not args.csv_only:
        a, b, period, rmse = fit_arx(t, u, y, args.na, args.nb, args.decimate)
        with open(args.out, "w") as f:
            f.write(f"# ARX({args.na},{args.nb}) fitted by identify_from_log.py to {os.path.basename(args.log)}\n"
                    f"# ({len(u) // args.decimate} samples), one-step RMSE {rmse:.4g} m.\n[model]\nkind = arx\n"
                    f"a = {', '.join(f'{v:.12g}' for v in a)}\nb = {', '.join(f'{v:.12g}' for v in b)}\n"
                    f"sample_period_s = {period:.12g}\n")
        say(f"identify_from_log: arx a = {a}, b = {b}, T = {period:g} s, one-step RMSE {rmse:.3g} m -> {args.out}")
        return 0
    t, u, y = t[::args.decimate], u[::args.decimate], y[::args.decimate]
    with open(csv, "w") as f:
        f.write(f"# from {args.log}: u = command(k), y = sensor(k+1)\nt_s,u_V,y_m\n")
        f.writelines(f"{a:.9g},{b:.17g},{c:.17g}\n" for a, b, c in zip(t, u, y))
    say(f"identify_from_log: {len(t)} (u, y) pairs -> {csv}", flush=True)
    if args.csv_only:
        return 0
    try:
        return subprocess.run(cmd, stdout=subprocess.DEVNULL if args.quiet else None).returncode
    except OSError as err:
        print(f"identify_from_log: cannot run {args.identify}: {err.strerror}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(loop_log.exit_code(main))
