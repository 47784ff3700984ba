#!/usr/bin/env python3
"""./hil export LOG... --format FORMAT, round trip through the format's own reader:
every field of every message equal to the message decoded here from the log (stock
lcm.EventLog, the parts read in part order, each TEST_<type> channel's type taken
from its name, not from the exporter's fingerprint table), of the type this file
expects for its LCM type (the tables below, written here, not the exporter's), floats
bit for bit (NaN as NaN, -0.0 as -0.0); rows in log order. The parts are given to the
exporter shuffled: it must put them in part order. Also: the exporter names the files
it wrote, reports the raw (non-pea) events it skipped, prints each part and its
progress to 100 %, exits 0; one part left out of the middle: exit 2, nothing written.

  mcap     mcap.reader (schema encoding jsonschema, JSON messages that strict JSON
           parsers read, log_time = the logger's receive time)
  parquet  pyarrow.parquet.read_table (Arrow types per column)
  mat      scipy.io.loadmat (MATLAB classes per field)
  csv      the csv module"""
import argparse
import collections
import csv
import glob
import json
import math
import os
import struct
import subprocess
import sys

import lcm

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "logger"))
import logger_testlib as t  # noqa: E402

JSON_TYPES = {"int8_t": "integer", "int16_t": "integer", "int32_t": "integer", "int64_t": "integer",
              "byte": "integer", "float": "number", "double": "number", "boolean": "boolean", "string": "string"}
ARROW_TYPES = {"int8_t": "int8", "int16_t": "int16", "int32_t": "int32", "int64_t": "int64", "byte": "uint8",
               "float": "float", "double": "double", "boolean": "bool", "string": "string"}
MAT_DTYPES = {"int8_t": "int8", "int16_t": "int16", "int32_t": "int32", "int64_t": "int64", "byte": "uint8",
              "float": "float32", "double": "float64", "boolean": "uint8"}
LOGGER_OWN = {"PEA_LOG_METADATA": "event_t", "PEA_LOGGER_STATUS": "logger_status_t", "PEA_HEARTBEAT": "heartbeat_t"}
FLOAT_FIELDS = {}  # type name -> its double and float fields (set in main)
NON_FINITE = {"NaN": float("nan"), "Infinity": float("inf"), "-Infinity": float("-inf")}


def same(got, want, typename):
    """got (as read back, Python or numpy scalar) equals want (from the log) in value
    and kind: floats bit for bit, booleans as booleans (or 0/1 where the format has no
    boolean), integers as integers."""
    if typename in ("double", "float"):
        if not isinstance(got, float):
            return False
        fmt = ">d" if typename == "double" else ">f"
        return (math.isnan(got) and math.isnan(want)) or struct.pack(fmt, got) == struct.pack(fmt, want)
    if typename == "boolean":
        return got is want if isinstance(got, bool) else (type(got) is int and got == int(want))
    if typename == "string":
        return isinstance(got, str) and got == want
    return type(got) is int and got == want


def expected(parts):
    """Channel -> [(log timestamp us, class, message)] in log order, from lcm.EventLog."""
    import pea
    by_channel = collections.defaultdict(list)
    raw = 0
    for path in parts:
        for ev in lcm.EventLog(path, "r"):
            if ev.channel == "TEST_RAW":
                raw += 1
                continue
            if ev.channel == "TEST_MIXED":   # two types: the fingerprint says which
                cls = next(c for c in (getattr(pea, n) for n in dir(pea))
                           if hasattr(c, "_get_packed_fingerprint") and c._get_packed_fingerprint() == ev.data[:8])
            else:
                cls = getattr(pea, LOGGER_OWN.get(ev.channel) or ev.channel[len("TEST_"):])
            by_channel[(ev.channel, cls.__name__)].append((ev.timestamp, cls, cls.decode(ev.data)))
    return by_channel, raw


def compare(check, key, want_rows, got_rows):
    """got_rows: [(timestamp, {field: value})] read back; every field of every row."""
    bad = []
    for n, ((ts, cls, msg), (got_ts, got)) in enumerate(zip(want_rows, got_rows)):
        if got_ts != ts or type(got_ts) is not int:
            bad.append((n, "log_timestamp_us", got_ts, ts))
        for field, typename, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
            want, value = getattr(msg, field), got.get(field, "<missing>")
            if dims:
                ok = isinstance(value, list) and len(value) == len(want) and all(
                    same(g, w, typename) for g, w in zip(value, want))
            else:
                ok = same(value, want, typename)
            if not ok:
                bad.append((n, field, value, want))
    check(len(got_rows) == len(want_rows) and not bad,
          f"{key[0]} ({key[1]}): {len(got_rows)} rows read back for {len(want_rows)} logged, every field equal"
          + (f"; first difference (row, field, got, want) {bad[0]!r}, {len(bad)} in all" if bad else ""))


def read_mcap(check, path, want):
    from mcap.reader import make_reader
    got = collections.defaultdict(list)
    schemas = {}
    strict = []

    def reject(token):
        strict.append(token)
        return NON_FINITE[token]
    with open(path, "rb") as f:
        for schema, channel, msg in make_reader(f).iter_messages():
            key = (channel.metadata.get("lcm_channel", channel.topic), schema.name.split(".")[-1])
            schemas[key] = (schema, channel)
            value = json.loads(msg.data, parse_constant=reject)
            for k in FLOAT_FIELDS.get(key[1], ()) & value.keys():   # "NaN", "Infinity", "-Infinity" (schema note)
                v = value[k]
                value[k] = [NON_FINITE.get(x, x) for x in v] if isinstance(v, list) else NON_FINITE.get(v, v)
            if msg.log_time % 1000:
                strict.append(f"log_time {msg.log_time} ns not whole us")
            got[key].append((msg.log_time // 1000, value))
    check(not strict, f"MCAP messages are strict JSON (no NaN/Infinity tokens) {strict[:3]}")
    for key, rows in sorted(want.items()):
        cls = rows[0][1]
        schema, channel = schemas.get(key, (None, None))
        if schema is None:
            check(False, f"{key}: a channel in the MCAP file")
            continue
        js = json.loads(schema.data)
        types_ok = all(js["properties"][f]["type"] == ("array" if d else JSON_TYPES[tn])
                       and (not d or js["properties"][f]["items"]["type"] == JSON_TYPES[tn])
                       for f, tn, d in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__))
        check(schema.encoding == "jsonschema" and channel.message_encoding == "json" and schema.name == f"pea.{cls.__name__}"
              and list(js["properties"]) == list(cls.__slots__) and js["required"] == list(cls.__slots__) and types_ok,
              f"{key}: JSON schema pea.{cls.__name__}, every field in order with its JSON type")
        compare(check, key, rows, got[key])


def read_parquet(check, folder, want):
    import pyarrow.parquet as pq
    for key, rows in sorted(want.items()):
        cls = rows[0][1]
        name = key[0] + ("" if key[0] != "TEST_MIXED" or key[1] == first_type(want, key[0]) else "." + key[1])
        path = os.path.join(folder, name + ".parquet")
        if not os.path.exists(path):
            check(False, f"{path} written")
            continue
        table = pq.read_table(path)
        want_types = ["int64"] + [f"list<{ARROW_TYPES[tn]}>" if d else ARROW_TYPES[tn]
                                  for tn, d in zip(cls.__typenames__, cls.__dimensions__)]
        got_types = [f"list<{f.type.value_type}>" if hasattr(f.type, "value_type") else str(f.type) for f in table.schema]
        check(table.schema.names == ["log_timestamp_us"] + list(cls.__slots__) and got_types == want_types,
              f"{key}: columns log_timestamp_us + the fields, Arrow types {want_types if got_types != want_types else 'as the LCM types'}"
              + (f" (got {got_types})" if got_types != want_types else ""))
        compare(check, key, rows, [(r["log_timestamp_us"], r) for r in table.to_pylist()])


def first_type(want, channel):
    """The type that came first on a channel (its file has the channel's own name)."""
    return min(((rows[0][0], k[1]) for k, rows in want.items() if k[0] == channel))[1]


def read_mat(check, path, want):
    import numpy as np
    import scipy.io
    mat = scipy.io.loadmat(path)   # not simplified: a cell {''} stays a cell of one empty string

    def text(v):   # a char array: ['ab'] or an empty one
        return str(v[0]) if np.size(v) else ""

    def scalar(v, tn):
        return float(v) if tn in ("double", "float") else int(v)

    for key, rows in sorted(want.items()):
        cls = rows[0][1]
        var = key[0] + ("" if key[0] != "TEST_MIXED" or key[1] == first_type(want, key[0]) else "_" + key[1])
        if var not in mat:
            check(False, f"{key}: variable {var} in {path}")
            continue
        s = mat[var][0, 0]
        fields = list(zip(cls.__slots__, cls.__typenames__, cls.__dimensions__))
        bad_class = [(f, str(s[f].dtype)) for f, tn, d in fields
                     if (not d and tn != "string" and str(s[f].dtype) != MAT_DTYPES[tn])
                     or ((d or tn == "string") and s[f].dtype != object)]
        check(not bad_class and str(s["log_timestamp_us"].dtype) == "int64",
              f"{key}: each numeric field a column in its MATLAB class, strings and arrays cells"
              + (f"; wrong: {bad_class}" if bad_class else ""))
        got = []
        for i in range(len(rows)):
            row = {}
            for f, tn, d in fields:
                v = s[f][i, 0]
                if d and tn == "string":
                    row[f] = [text(x) for x in v.ravel()] if np.size(v) else []
                elif d:
                    bad = np.size(v) and str(v.dtype) != MAT_DTYPES[tn]
                    row[f] = [("wrong class " + str(v.dtype)) if bad else scalar(x, tn) for x in v.ravel()]
                elif tn == "string":
                    row[f] = text(v)
                else:
                    row[f] = scalar(v, tn)
            got.append((int(s["log_timestamp_us"][i, 0]), row))
        compare(check, key, rows, got)


def read_csv(check, folder, want):
    def parse(text, tn):
        if tn in ("double", "float"):
            return float(text)
        if tn == "boolean":
            return {"1": True, "0": False}[text]
        if tn == "string":
            return text
        return int(text)

    for key, rows in sorted(want.items()):
        cls = rows[0][1]
        name = key[0] + ("" if key[0] != "TEST_MIXED" or key[1] == first_type(want, key[0]) else "." + key[1])
        path = os.path.join(folder, name + ".csv")
        if not os.path.exists(path):
            check(False, f"{path} written")
            continue
        with open(path, newline="") as f:
            table = list(csv.reader(f))
        check(table[0] == ["log_timestamp_us"] + list(cls.__slots__), f"{key}: header = the fields")
        got = []
        for r in table[1:]:
            row = {}
            for f, tn, d, text in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__, r[1:]):
                row[f] = [NON_FINITE.get(x, x) if tn in ("double", "float") else x for x in json.loads(text)] if d \
                    else parse(text, tn)
            got.append((int(r[0]), row))
        compare(check, key, rows, got)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python", required=True)
    ap.add_argument("--tool", required=True, help="tools/export_log.py")
    ap.add_argument("--parts", required=True, help="folder of the rotated log run*.lcmlog")
    ap.add_argument("--format", required=True, choices=("mcap", "parquet", "mat", "csv"))
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    import pea
    check = t.Checks()
    parts = sorted(glob.glob(os.path.join(args.parts, "run*.lcmlog")))   # run.lcmlog, run_001.lcmlog, ...
    check(len(parts) >= 3, f"{len(parts)} parts in {args.parts}")
    out = os.path.join(args.out, "export." + args.format if args.format in ("mcap", "mat") else "export_" + args.format)
    subprocess.run(["rm", "-rf", out], check=True)
    shuffled = parts[1:][::-1] + parts[:1]
    gap = subprocess.run([args.python, args.tool, parts[0], parts[2], "--format", args.format, "-o", out],
                         capture_output=True, text=True)
    check(gap.returncode == 2 and "a part is missing" in gap.stderr and not os.path.exists(out),
          f"parts 0 and 2 without 1: exit {gap.returncode} (2), '{gap.stderr.strip()}', nothing written")
    run = subprocess.run([args.python, args.tool, *shuffled, "--format", args.format, "-o", out,
                          "--progress-min-events", "1"], capture_output=True, text=True)
    check(run.returncode == 0, f"export exit {run.returncode} (0) {run.stderr.strip()[-300:]}")
    part_lines = [ln for ln in run.stderr.splitlines() if ln.startswith("export: part ")]
    check([ln.split(": ")[2].split(" (")[0] for ln in part_lines] == parts,
          f"progress names the {len(parts)} parts in part order ({len(part_lines)} lines)")
    check(run.stderr.splitlines()[-1:] and "100 %" in run.stderr.splitlines()[-1], "progress reaches 100 %")
    want, raw = expected(parts)
    for cls_name in {k[1] for k in want}:
        cls = getattr(pea, cls_name)
        FLOAT_FIELDS[cls_name] = {f for f, tn in zip(cls.__slots__, cls.__typenames__) if tn in ("double", "float")}
    n_types = len({k[1] for k in want if k[0] != "TEST_MIXED"})
    all_types = {n for n in dir(pea) if hasattr(getattr(pea, n), "_get_packed_fingerprint")}
    check(n_types == len(all_types) and len({k[1] for k in want if k[0] == "TEST_MIXED"}) >= 2,
          f"the log has every pea type ({n_types} of {len(all_types)}) and a channel with two")
    check(f"skipped TEST_RAW: {raw} events of a type not in package pea" in run.stdout,
          f"the {raw} raw events reported skipped")
    written = [ln for ln in run.stdout.splitlines() if ln.startswith(args.format + ": ")]
    check(bool(written) and all(out in ln for ln in written), f"{len(written)} lines name what was written under {out}")
    {"mcap": read_mcap, "parquet": read_parquet, "mat": read_mat, "csv": read_csv}[args.format](check, out, want)
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
