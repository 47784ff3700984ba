#!/usr/bin/env python3
"""Plots a logged closed-loop run on one page: reference and position, tracking error,
and the hysteresis loop (position against amplifier voltage). The log is read by
tools/loop_log.py (PYTHONPATH must hold the generated types, e.g. build/python); the
plots are those of tools/export_plots.py. Exit status: 0 written, 2 a log that cannot
be read or holds no paired SENSOR and REFERENCE samples.

  tools/plot_run.py out/run.lcmlog -o out/run.png --title 'seed 000, PI'"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import export_plots  # noqa: E402
import loop_log  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", help="LCM event log of the run")
    ap.add_argument("-o", "--output", required=True, metavar="PNG", help="PNG file to write")
    ap.add_argument("--prefix", default="PEA_", help="channel prefix of the run (default PEA_)")
    ap.add_argument("--title", default="", help="title of the tracking plot")
    loop_log.add_accept_torn_argument(ap)
    args = ap.parse_args(argv)
    run = loop_log.read(args.log, args.prefix, accept_torn=args.accept_torn)
    if not run.common("y", "r"):
        raise loop_log.LogError(f"{args.log}: {export_plots.NO_PAIRS}")
    fig, ax = export_plots.plt.subplots(3, 1, figsize=(8, 10))
    for a, draw in zip(ax, (export_plots.tracking, export_plots.error, export_plots.hysteresis)):
        why = draw(a, run, args.title)
        if why:
            a.set_title(why)
    export_plots.save(fig, args.output)
    print(f"plot: {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(loop_log.exit_code(main))
