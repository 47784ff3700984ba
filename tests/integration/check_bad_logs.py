#!/usr/bin/env python3
"""Bad logs given to the tools a user runs on logs (./hil identify = identify_from_log.py
with pea_identify, ./hil export = export_log.py, ./hil plot = plot_run.py): an empty
file, random bytes, a missing file, and copies of a real run's log cut in the middle
of an event. Each must give its one-line message and exit code, never a traceback:

- empty, random bytes, missing: exit 2, "LOG: empty file, no events", "LOG: not an LCM
  event log (no event in its N bytes)", "LOG: cannot open: ...";
- cut in the middle of event N: exit 2 and "LOG: torn at byte X of Y (after N events):
  LCM's reader stops there ...; --accept-torn to use the N events before it", X and Y
  found here by walking the LCM framing by hand (sync word, event number, timestamp,
  channel and data lengths), nothing written; with --accept-torn the warning "LOG: torn
  at byte X of Y (after N events); using the N events before it", then identification
  and export of the events before the tear: as many (u, y) pairs and SENSOR rows as the
  first N events hold, the four PNGs;
- cut so early that too few pairs remain (--accept-torn): the warning, then exit 2 and
  "only K (command, sensor) pairs; identification needs 100"."""
import argparse
import csv
import os
import random
import shutil
import struct
import subprocess
import sys

SYNC = 0xEDA1DA01
HERE = os.path.dirname(os.path.abspath(__file__))
TOOLS = os.path.join(HERE, "..", "..", "tools")
failures = 0


def check(ok, text):
    global failures
    print(("ok   " if ok else "FAIL ") + text, flush=True)
    failures += not ok


def framing(path):
    """[(offset, channel, data)] of every event, read with struct, not with lcm."""
    with open(path, "rb") as f:
        raw = f.read()
    out, pos = [], 0
    while pos + 28 <= len(raw):
        sync, _, _, clen, dlen = struct.unpack_from(">IqqII", raw, pos)
        assert sync == SYNC, f"no sync word at byte {pos} of {path}"
        channel = raw[pos + 28:pos + 28 + clen].decode()
        out.append((pos, channel, raw[pos + 28 + clen:pos + 28 + clen + dlen]))
        pos += 28 + clen + dlen
    return raw, out


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def expect_error(name, cmd, want):
    rc, _, err = run(cmd)
    lines = err.strip().splitlines()
    check(rc == 2 and lines == [want] and "Traceback" not in err,
          f"{name}: exit {rc} (want 2), stderr {lines} (want [{want!r}])")


def pairs_in(events, decimate):
    """(u, y) pairs identification may use from these events: an enabled command k whose
    sensor sample k+1 is among them, every decimate-th."""
    import pea
    cmds, sensors = {}, set()
    for _, channel, data in events:
        if channel == "PEA_COMMAND":
            m = pea.command_t.decode(data)
            cmds[m.sample_index] = m.enable
        elif channel == "PEA_SENSOR":
            sensors.add(pea.sensor_t.decode(data).sample_index)
    ks = [k for k in sorted(cmds) if cmds[k] and k + 1 in sensors]
    return len(ks[::decimate])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--identify", required=True, help="pea_identify binary")
    ap.add_argument("--log", required=True, help="a real run's log (the loop_log fixture's)")
    ap.add_argument("--out", required=True, help="directory for the bad copies and outputs")
    args = ap.parse_args()
    d = os.path.join(args.out, "bad_logs")
    os.makedirs(d, exist_ok=True)
    identify = [sys.executable, os.path.join(TOOLS, "identify_from_log.py"), "--identify", args.identify,
                "--model", "bouc-wen", "--decimate", "10", "--quiet", "--amplification", "11.5"]
    export = [sys.executable, os.path.join(TOOLS, "export_log.py")]
    plot = [sys.executable, os.path.join(TOOLS, "plot_run.py")]

    empty, noise, missing = (os.path.join(d, n) for n in ("empty.lcmlog", "random.lcmlog", "missing.lcmlog"))
    open(empty, "wb").close()
    data = bytearray(random.Random(1).randbytes(65536))
    while (i := data.find(struct.pack(">I", SYNC))) >= 0:  # no event can start in it
        data[i] ^= 0xFF
    with open(noise, "wb") as f:
        f.write(data)
    if os.path.exists(missing):
        os.remove(missing)
    for path, message in ((empty, "empty file, no events"),
                          (noise, "not an LCM event log (no event in its 65536 bytes)"),
                          (missing, "cannot open: No such file or directory")):
        name = os.path.basename(path)
        expect_error(f"identify {name}", identify + ["--log", path, "--out", os.path.join(d, "x.ini")],
                     f"identify_from_log: {path}: {message}")
        expect_error(f"export {name}", export + [path, "--csv", os.path.join(d, "x"), "--plots", os.path.join(d, "x")],
                     f"export_log: {path}: {message}")
        expect_error(f"plot {name}", plot + [path, "-o", os.path.join(d, "x.png")], f"plot_run: {path}: {message}")

    raw, events = framing(args.log)
    check(len(events) > 1000, f"{len(events)} events in {args.log}")
    for label, n in (("torn", len(events) // 2), ("short", 50)):
        offset, channel, payload = events[n]
        cut = offset + 28 + len(channel) + len(payload) // 2   # inside event n's payload
        path = os.path.join(d, label + ".lcmlog")
        with open(path, "wb") as f:
            f.write(raw[:cut])
        warning = (f"warning: {path}: torn at byte {offset} of {cut} (after {n} events); "
                   f"using the {n} events before it")
        refusal = (f"{path}: torn at byte {offset} of {cut} (after {n} events): LCM's reader stops there and "
                   f"the rest is unread; --accept-torn to use the {n} events before it")
        expect_error(f"identify {label} without --accept-torn",
                     identify + ["--log", path, "--out", os.path.join(d, "x.ini")], f"identify_from_log: {refusal}")
        refused_dir = os.path.join(d, label + "-refused")
        shutil.rmtree(refused_dir, ignore_errors=True)
        expect_error(f"export {label} without --accept-torn", export + [path, "--csv", refused_dir],
                     f"export_log: {refusal}")
        check(not os.path.exists(refused_dir), f"export {label} without --accept-torn: nothing written")
        expect_error(f"plot {label} without --accept-torn", plot + [path, "-o", os.path.join(d, "x.png")],
                     f"plot_run: {refusal}")
        pairs = pairs_in(events[:n], 10 if label == "torn" else 1)  # rows written; pairs found
        ini, csv_path = os.path.join(d, label + ".ini"), os.path.join(d, label + ".csv")
        for f in (ini, csv_path):
            if os.path.exists(f):
                os.remove(f)
        rc, _, err = run(identify + ["--accept-torn", "--log", path, "--out", ini])
        lines = err.strip().splitlines()
        if label == "short":
            want = f"identify_from_log: {path}: only {pairs} (command, sensor) pairs; identification needs 100"
            check(rc == 2 and lines == [warning, want], f"identify {label}: exit {rc} (want 2), stderr {lines}")
            continue
        rows = sum(1 for ln in open(csv_path) if ln[0].isdigit()) if os.path.exists(csv_path) else -1
        check(rc == 0 and lines[:1] == [warning] and "Traceback" not in err,
              f"identify {label}: exit {rc} (want 0), first stderr line {lines[:1]} (want [{warning!r}])")
        check(rows == pairs and os.path.exists(ini) and "d_m_per_V" in open(ini).read(),
              f"identify {label}: {rows} (u, y) rows (want {pairs}, from the {n} events before the tear), INI written")
        out = os.path.join(d, label + "-export")
        rc, stdout, err = run(export + ["--accept-torn", path, "--csv", out, "--plots", out])
        check(rc == 0 and err.strip().splitlines() == [warning],
              f"export {label}: exit {rc} (want 0), stderr {err.strip().splitlines()} (want [{warning!r}])")
        sensors = sum(1 for _, ch, _ in events[:n] if ch == "PEA_SENSOR")
        with open(os.path.join(out, "PEA_SENSOR.csv"), newline="") as f:
            got = sum(1 for _ in csv.reader(f)) - 1
        check(got == sensors, f"export {label}: PEA_SENSOR.csv has {got} rows (want {sensors})")
        pngs = [p for p in ("tracking", "error", "hysteresis", "timing") if f"plot: {os.path.join(out, p)}.png" in stdout]
        check(len(pngs) == 4, f"export {label}: plots written {pngs}")
    print("all checks passed" if not failures else f"{failures} checks failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
