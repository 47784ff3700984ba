#!/usr/bin/env python3
"""Exports LCM event logs of pea-hil (one run, the parts of a rotated run put in part
order, or with --merge the logs of several loggers merged in time order) into the formats other tools read (tools/export_formats.py: CSV, MCAP
with JSON schemas for Foxglove and PlotJuggler, Parquet for pandas and polars, MAT
for MATLAB) and into plots (tracking, tracking error, hysteresis loop, loop timing:
tools/export_plots.py), printing each file it writes. The logs are read by
tools/loop_log.py; every message whose fingerprint is one of the generated pea types
(package `pea` on PYTHONPATH, e.g. build/python, or the earlier definitions of
lcmtypes/legacy, pea_v1 .. pea_v4: logs written before a type changed) is decoded,
with every field, in its own type; other messages are counted and skipped. Progress goes to stderr: each
part of a rotated run, and every 10 % of a long log.

Exit status: 0 written (a log torn in the middle of an event is exported up to the
tear with --accept-torn, with a warning), 1 some events did not decode, 2 a log that
is empty, torn, not an LCM event log, or a rotated run with a part missing.

Examples:
  ./hil export out/run.lcmlog out/export          (CSV and PNG into one directory)
  ./hil export out/run.lcmlog --format mcap       (out/run.mcap: open it in Foxglove)
  ./hil export out/logs/pea-20260509-101500*.lcmlog --format parquet -o out/parquet
  ./hil export host1.lcmlog host2.lcmlog --merge --format mcap -o rigs.mcap
                                                  (one logger per channel group)
  PYTHONPATH=build/python tools/export_log.py out/run.lcmlog --format mat --format csv"""
import argparse
import collections
import heapq
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import export_formats  # noqa: E402
import loop_log  # noqa: E402


ROTATED = re.compile(r"^(.*?)(?:_(\d{3,}))?(\.[^./]+)$")  # logger -o: parts get _001, _002 before the extension


def in_rotation_order(paths):
    """The parts of one rotated run (logger: NAME.lcmlog, NAME_001.lcmlog, ...) in part
    order, whatever order they were given in; other lists as given. A part missing
    between two given ones is an error: the run would have a hole."""
    parsed = [ROTATED.match(os.path.basename(p)) for p in paths]
    if len(paths) < 2 or not all(parsed) or len({(os.path.dirname(p), m[1], m[3]) for p, m in zip(paths, parsed)}) != 1:
        return list(paths)
    parts = sorted(zip((int(m[2] or 0) for m in parsed), paths))
    numbers = [n for n, _ in parts]
    if numbers != list(range(numbers[0], numbers[0] + len(numbers))):
        raise loop_log.LogError(f"{parts[0][1]}: parts {numbers} of one rotated run: a part is missing")
    return [p for _, p in parts]


class Progress:
    """One line on stderr per part of a rotated run, and every 10 % on a long log."""

    def __init__(self, min_events):
        self.min_events, self.total, self.done, self.next_share = min_events, 0, 0, 0.1

    def part(self, index, path, counts):
        self.total = sum(counts)
        if len(counts) > 1:
            print(f"export: part {index + 1} of {len(counts)}: {path} ({counts[index]:,} events)",
                  file=sys.stderr, flush=True)

    def event(self):
        self.done += 1
        if self.total >= self.min_events and self.done >= self.next_share * self.total:
            print(f"export: {100 * self.done // self.total} % ({self.done:,} of {self.total:,} events)",
                  file=sys.stderr, flush=True)
            self.next_share += 0.1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("logs", nargs="+", metavar="LOG", help="event log(s); the parts of a rotated run in part order")
    ap.add_argument("--format", choices=sorted(export_formats.WRITERS), action="append", default=[],
                    help="write this format (repeatable) to --out, or beside the first log: "
                         + ", ".join(f"{k} {v}" for k, v in sorted(export_formats.DEFAULT_OUT.items())))
    ap.add_argument("-o", "--out", metavar="PATH", help="where --format writes (one --format only): a folder "
                    "for csv and parquet, a file for mcap and mat")
    ap.add_argument("--csv", metavar="DIR", help="write one CSV per channel into DIR")
    ap.add_argument("--plots", metavar="DIR", help="write tracking, error, hysteresis and timing PNGs into DIR")
    ap.add_argument("--merge", action="store_true",
                    help="the logs were recorded at the same time by several loggers (one per channel "
                         "group, e.g. --channels REGEX on hosts of their own): merge their events in time "
                         "order (each event's receive time) instead of one after the other")
    ap.add_argument("--prefix", default="PEA_", help="channel prefix of the run (default PEA_)")
    ap.add_argument("--title", default="", help="title of the tracking plot")
    ap.add_argument("--progress-min-events", type=int, default=100_000, metavar="N",
                    help="print progress every 10 %% on logs of at least N events (default 100000)")
    loop_log.add_accept_torn_argument(ap)
    args = ap.parse_args(argv)
    if not (args.csv or args.plots or args.format):
        ap.error("nothing to do: give --format FORMAT, --csv DIR and/or --plots DIR")
    if args.out and len(args.format) != 1:
        ap.error("--out goes with exactly one --format")
    logs = list(args.logs) if args.merge else in_rotation_order(args.logs)
    stem = os.path.splitext(logs[0])[0]
    outputs = [(fmt, args.out or export_formats.DEFAULT_OUT[fmt].format(stem=stem)) for fmt in args.format]
    if args.csv:
        outputs.append(("csv", args.csv))
    types = export_formats.pea_schema.pea_types_all_generations()
    progress = Progress(args.progress_min_events)
    if args.merge:
        # Every log is checked before anything is read (loop_log.events): a bad one, nothing written.
        each = [loop_log.events(path, accept_torn=args.accept_torn) for path in logs]
        log_events = heapq.merge(*each, key=lambda ev: ev.timestamp)
    else:
        log_events = loop_log.events(logs, accept_torn=args.accept_torn, on_part=progress.part)  # a bad log: nothing written
    writers = [export_formats.WRITERS[fmt](out) for fmt, out in outputs]
    run = loop_log.Run()
    unknown, undecodable = collections.Counter(), collections.Counter()
    for ev in log_events:
        progress.event()
        cls = types.get(bytes(ev.data[:8]))
        if cls is None:
            unknown[ev.channel] += 1
            continue
        try:
            msg = cls.decode(ev.data)
        except Exception:  # noqa: BLE001  (a corrupt payload)
            undecodable[ev.channel] += 1
            continue
        for w in writers:
            w.write(ev.channel, cls, ev.timestamp, msg)
        if args.plots and ev.channel.startswith(args.prefix):
            run.add(ev.channel[len(args.prefix):], msg, ev.timestamp)
    for w in writers:
        w.close()
    for channel, n in sorted(unknown.items()):
        print(f"skipped {channel}: {n} events of a type not in package pea")
    for channel, n in sorted(undecodable.items()):
        print(f"skipped {channel}: {n} events that do not decode", file=sys.stderr)
    if args.plots:
        import export_plots
        os.makedirs(args.plots, exist_ok=True)
        for path, why in export_plots.write_all(run, args.plots, args.title):
            print(f"plot: {path}" if path else f"plot skipped: {why}")
    return 1 if undecodable else 0


if __name__ == "__main__":
    sys.exit(loop_log.exit_code(main))
