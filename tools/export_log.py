#!/usr/bin/env python3
"""Exports LCM event logs of pea-hil (one run, or the parts of a rotated run in
order) into one CSV file per channel and into plots (tracking, tracking error,
hysteresis loop, loop timing: tools/export_plots.py), printing each file it writes.
The logs are read by tools/loop_log.py; every message whose fingerprint is one of the
generated pea types (package `pea` on PYTHONPATH, e.g. build/python) is decoded;
other messages are counted and skipped.

CSV: <dir>/<channel>.csv (a second type on one channel goes to
<channel>.<type>.csv). Columns: log_timestamp_us (the logger's receive time),
then every field of the type in its .lcm order. Cells round-trip exactly:
integers in decimal, floats as Python repr (shortest exact form; nan, inf),
booleans 1/0, strings as they are, arrays as JSON, byte arrays as hex.

Exit status: 0 written (a log torn in the middle of an event is exported up to the
tear, with a warning), 1 some events did not decode, 2 a log that is empty or not an
LCM event log.

Examples:
  ./hil export out/run.lcmlog out/export          (CSV and PNG into one directory)
  PYTHONPATH=build/python tools/export_log.py out/run.lcmlog --csv out/csv --plots out/plots
  tools/export_log.py out/logs/pea-20260509-101500*.lcmlog --csv out/csv"""
import argparse
import collections
import csv
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import loop_log  # noqa: E402


def pea_types():
    """Fingerprint (8 bytes) -> generated class, for every type in package pea."""
    import pea
    types = {}
    for name in dir(pea):
        cls = getattr(pea, name)
        if isinstance(cls, type) and hasattr(cls, "_get_packed_fingerprint"):
            types[cls._get_packed_fingerprint()] = cls
    return types


def cell(value):
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (bytes, bytearray)):
        return value.hex()
    if isinstance(value, (list, tuple)):
        return json.dumps([to_json(v) for v in value])
    if hasattr(value, "__slots__"):
        return json.dumps(to_json(value))
    return str(value)


def to_json(value):
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return value.hex()
    if hasattr(value, "__slots__"):
        return {f: to_json(getattr(value, f)) for f in value.__slots__}
    return value


def safe(name):
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


class CsvWriter:
    def __init__(self, out_dir):
        self.out_dir = out_dir
        self.files = {}      # (channel, type) -> (file, writer)
        self.names = {}      # channel -> first type
        self.rows = collections.Counter()
        os.makedirs(out_dir, exist_ok=True)

    def write(self, channel, cls, timestamp_us, msg):
        key = (channel, cls.__name__)
        if key not in self.files:
            first = self.names.setdefault(channel, cls.__name__)
            name = safe(channel) + ("" if first == cls.__name__ else "." + cls.__name__) + ".csv"
            f = open(os.path.join(self.out_dir, name), "w", newline="")
            w = csv.writer(f)
            w.writerow(["log_timestamp_us"] + list(cls.__slots__))
            self.files[key] = (f, w, name)
        f, w, _ = self.files[key]
        w.writerow([str(timestamp_us)] + [cell(getattr(msg, field)) for field in cls.__slots__])
        self.rows[key] += 1

    def close(self):
        for key, (f, _, name) in sorted(self.files.items()):
            f.close()
            print(f"csv: {os.path.join(self.out_dir, name)}: {self.rows[key]} rows ({key[1]})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("logs", nargs="+", metavar="LOG", help="event log(s), in order")
    ap.add_argument("--csv", metavar="DIR", help="write one CSV per channel into DIR")
    ap.add_argument("--plots", metavar="DIR", help="write tracking, error, hysteresis and timing PNGs into DIR")
    ap.add_argument("--prefix", default="PEA_", help="channel prefix of the run (default PEA_)")
    ap.add_argument("--title", default="", help="title of the tracking plot")
    loop_log.add_accept_torn_argument(ap)
    args = ap.parse_args(argv)
    if not args.csv and not args.plots:
        ap.error("nothing to do: give --csv DIR and/or --plots DIR")
    types = pea_types()
    log_events = loop_log.events(args.logs, accept_torn=args.accept_torn)  # a bad log: nothing written
    writer = CsvWriter(args.csv) if args.csv else None
    run = loop_log.Run()
    unknown, undecodable = collections.Counter(), collections.Counter()
    for ev in log_events:
        cls = types.get(bytes(ev.data[:8]))
        if cls is None:
            unknown[ev.channel] += 1
            continue
        try:
            msg = cls.decode(ev.data)
        except Exception:  # noqa: BLE001  (a corrupt payload)
            undecodable[ev.channel] += 1
            continue
        if writer:
            writer.write(ev.channel, cls, ev.timestamp, msg)
        if args.plots and ev.channel.startswith(args.prefix):
            run.add(ev.channel[len(args.prefix):], msg, ev.timestamp)
    if writer:
        writer.close()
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
