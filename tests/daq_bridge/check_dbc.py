#!/usr/bin/env python3
"""The hand-written pack/unpack of daq_bridge/can_protocol.c against cantools reading
config/can/pea.dbc (an independent implementation of the same layout), both ways:
  1. C packs physical values; cantools decodes the bytes to the same values
     (within half an LSB: the C side rounds to the nearest step).
  2. cantools encodes random values; C unpacks the bytes to cantools' decoding of them.
Plus edge values (signed extremes, counters wrapping) and refusals (NaN, out of range)."""
import argparse
import math
import random
import subprocess
import sys

import cantools


def run(vectors, mode, lines):
    out = subprocess.run([vectors, mode], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
    return out.stdout.splitlines()


def parse(line):
    name, *kv = line.split()
    return name, {k: float(v) for k, v in (x.split("=") for x in kv)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vectors", required=True)
    ap.add_argument("--dbc", required=True)
    a = ap.parse_args()
    db = cantools.database.load_file(a.dbc)
    rng = random.Random(7)
    cases = [
        ("SETPOINT", {"Voltage": 75.5, "Counter": 3, "Enable": 1}),
        ("SETPOINT", {"Voltage": -167.77216, "Counter": 255, "Enable": 0}),
        ("SETPOINT", {"Voltage": 167.77214, "Counter": 0, "Enable": 1}),
        ("SAMPLE", {"Displacement": 123.456789e-6, "Counter": 65535, "Status": 2}),
        ("SAMPLE", {"Displacement": -2.147483648, "Counter": 0, "Status": 1}),
        ("AMP_STATUS", {"OutputVoltage": 149.99998, "Counter": 17, "Faults": 12}),
        ("AMP_HEARTBEAT", {"State": 2, "Counter": 200, "Uptime": 65535}),
        ("SENSOR_HEARTBEAT", {"State": 4, "Counter": 1, "Uptime": 7}),
    ]
    for _ in range(200):
        cases.append(("SETPOINT", {"Voltage": rng.uniform(-160, 160), "Counter": rng.randrange(256),
                                   "Enable": rng.randrange(2)}))
        cases.append(("SAMPLE", {"Displacement": rng.uniform(-1e-3, 1e-3), "Counter": rng.randrange(65536),
                                 "Status": rng.randrange(256)}))
        cases.append(("AMP_STATUS", {"OutputVoltage": rng.uniform(-160, 160), "Counter": rng.randrange(256),
                                     "Faults": rng.randrange(256)}))
    lines = [f"{n} " + " ".join(f"{k}={v!r}" for k, v in s.items()) for n, s in cases]
    frames = run(a.vectors, "pack", lines)
    n_checked = 0
    for (name, sent), fr in zip(cases, frames):
        ident, data = fr.split("#")
        msg = db.get_message_by_frame_id(int(ident, 16))
        if msg.name != name:
            sys.exit(f"FAIL: C packed {name} with ID {ident}, the DBC says that ID is {msg.name}")
        got = msg.decode(bytes.fromhex(data), decode_choices=False)
        for sig, v in sent.items():
            scale = msg.get_signal_by_name(sig).scale
            if abs(got[sig] - v) > 0.5 * scale * (1 + 1e-9):
                sys.exit(f"FAIL: {name}.{sig} = {v!r} packed by C as {data}: cantools decodes {got[sig]!r}")
        n_checked += 1
    # Refusals: NaN, infinity and out-of-range values are not packed.
    bad = ["SETPOINT Voltage=nan Counter=0 Enable=1", "SETPOINT Voltage=inf Counter=0 Enable=1",
           "SETPOINT Voltage=167.8 Counter=0 Enable=1", "SAMPLE Displacement=2.2 Counter=0 Status=0"]
    if run(a.vectors, "pack", bad) != ["REFUSED"] * len(bad):
        sys.exit(f"FAIL: C packed a non-finite or out-of-range value: {run(a.vectors, 'pack', bad)}")
    # The other way: cantools encodes, C unpacks.
    enc, expect = [], []
    for name, sent in cases:
        msg = db.get_message_by_name(name)
        data = msg.encode(sent, strict=False)
        enc.append(f"{msg.frame_id:03X}#{data.hex().upper()}")
        expect.append((name, msg.decode(data, decode_choices=False)))
    for (name, want), line in zip(expect, run(a.vectors, "unpack", enc)):
        gname, got = parse(line)
        if gname != name:
            sys.exit(f"FAIL: C classified a {name} frame as {gname}")
        for sig, v in want.items():
            if not math.isclose(got[sig], v, rel_tol=1e-12, abs_tol=1e-15):
                sys.exit(f"FAIL: {name}.{sig}: cantools encoded {v!r}, C unpacks {got[sig]!r}")
    print(f"check_dbc: {n_checked} frames packed by C decode with cantools; {len(enc)} encoded by cantools "
          f"unpack in C; {len(bad)} invalid values refused")


if __name__ == "__main__":
    main()
