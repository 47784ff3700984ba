#!/usr/bin/env python3
"""tools/export_log.py as ./hil export LOG OUTDIR runs it (CSV and PNG into one
directory), round trip: every CSV row equals the message decoded here from the log
(stock lcm.EventLog, each channel's pea type chosen by its name, not by the
exporter's fingerprint table), field by field, exactly; one row per event; the four
plots are valid PNG files (signature, IHDR first with a picture of at least 200 x 200
pixels, every chunk's CRC right, IEND last) of more than 5 kB; the exporter names
every file it wrote on stdout."""
import argparse
import csv
import json
import math
import os
import subprocess
import struct
import sys
import zlib

import lcm

import logger_testlib as t

TYPES = {"SENSOR": "sensor_t", "COMMAND": "command_t", "REFERENCE": "reference_t", "TRUTH": "plant_truth_t",
         "CONTROLLER_STATUS": "controller_status_t", "HEARTBEAT": "heartbeat_t", "EVENT": "event_t",
         "LOGGER_STATUS": "logger_status_t", "LOG_METADATA": "event_t"}


def parse(text, typename, is_array):
    if is_array:
        return json.loads(text)
    if typename in ("double", "float"):
        return float(text)
    if typename == "boolean":
        return {"1": True, "0": False}[text]
    if typename == "string":
        return text
    return int(text)


def same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    return a == b


def png_problem(path):
    """None for a valid PNG file of a plot, else what is wrong with it."""
    if not os.path.exists(path):
        return "missing"
    with open(path, "rb") as f:
        raw = f.read()
    if len(raw) <= 5000 or raw[:8] != b"\x89PNG\r\n\x1a\n":
        return f"{len(raw)} bytes, signature {raw[:8]!r}"
    pos, kinds = 8, []
    while pos + 12 <= len(raw):
        length, kind = struct.unpack_from(">I4s", raw, pos)
        if pos + 12 + length > len(raw):
            return f"cut in chunk {kind!r} at byte {pos} of {len(raw)}"
        body = raw[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack_from(">I", raw, pos + 8 + length)
        if crc != zlib.crc32(kind + body):
            return f"bad CRC in chunk {kind!r} at byte {pos}"
        if kind == b"IHDR" and min(struct.unpack(">II", body[:8])) < 200:
            return f"picture of {struct.unpack('>II', body[:8])} pixels"
        kinds.append(kind)
        pos += 12 + length
    if kinds[:1] != [b"IHDR"] or kinds[-1:] != [b"IEND"] or pos != len(raw):
        return f"chunks {kinds[:1]} .. {kinds[-1:]}, ending at byte {pos} of {len(raw)}"
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--python", required=True)
    ap.add_argument("--tool", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    check = t.Checks()
    import pea
    csv_dir = plot_dir = os.path.join(args.out, "export")
    if os.path.isdir(csv_dir):
        for f in os.listdir(csv_dir):
            os.remove(os.path.join(csv_dir, f))
    run = subprocess.run([args.python, args.tool, args.log, "--csv", csv_dir, "--plots", plot_dir],
                         capture_output=True, text=True)
    check(run.returncode == 0, f"export_log.py exit {run.returncode} {run.stderr.strip()}")
    written = {ln.split(": ")[1] for ln in run.stdout.splitlines() if ln.startswith(("csv: ", "plot: "))}
    files = {os.path.join(csv_dir, f) for f in os.listdir(csv_dir)} if os.path.isdir(csv_dir) else set()
    check(bool(files) and written == files, f"stdout names the {len(files)} files written, and only those")
    by_channel = {}
    for ev in lcm.EventLog(args.log, "r"):
        suffix = ev.channel[len("PEA_"):] if ev.channel.startswith("PEA_") else None
        if suffix in TYPES:
            by_channel.setdefault(ev.channel, []).append((ev.timestamp, getattr(pea, TYPES[suffix]).decode(ev.data)))
    check(len(by_channel) >= 8, f"{len(by_channel)} pea channels in the log")
    for channel, msgs in sorted(by_channel.items()):
        cls = type(msgs[0][1])
        path = os.path.join(csv_dir, channel + ".csv")
        if not os.path.exists(path):
            check(False, f"{path} written")
            continue
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        header, rows = rows[0], rows[1:]
        check(header == ["log_timestamp_us"] + list(cls.__slots__), f"{channel}: header = the fields of {cls.__name__}")
        bad = []
        for (ts, msg), row in zip(msgs, rows):
            if int(row[0]) != ts:
                bad.append(("log_timestamp_us", row[0], ts))
            for field, typename, dims, text in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__, row[1:]):
                value, want = parse(text, typename, dims is not None), getattr(msg, field)
                if not same(value, want):
                    bad.append((field, text, want))
        check(len(rows) == len(msgs) and not bad,
              f"{channel}: {len(rows)} rows for {len(msgs)} events, every field equal"
              + (f"; first difference {bad[0]}" if bad else ""))
    for name in ("tracking", "error", "hysteresis", "timing"):
        problem = png_problem(os.path.join(plot_dir, name + ".png"))
        check(problem is None, f"plot {name}.png a valid PNG" + (f": {problem}" if problem else ""))
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
