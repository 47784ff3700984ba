#!/usr/bin/env python3
"""The hand-written pack/unpack of daq_bridge/can_protocol.c against cantools reading
config/can/pea.dbc (an independent implementation of the same layout), both ways:
  1. C packs physical values; cantools decodes the bytes to the same values
     (within half an LSB: the C side rounds to the nearest step).
  2. cantools encodes random values; C unpacks the bytes to cantools' decoding of them.
Plus edge values (signed extremes, counters wrapping) and refusals (NaN, out of range).
With --fd-dbc (config/can/pea_fd.dbc) all of it again in CAN FD: cantools must read
every message as an FD frame (VFrameFormat) with bit-rate switch (CANFD_BRS), C must
write FD frames with BRS ("ID##1..."), and a frame of the other kind (classic to the
FD decoder, FD to the classic one) is not taken for a message."""
import argparse
import math
import random
import subprocess
import sys

import cantools


def run(vectors, mode, lines, fd=False):
    out = subprocess.run([vectors, mode] + (["fd"] if fd else []), input="\n".join(lines) + "\n",
                         capture_output=True, text=True, check=True)
    return out.stdout.splitlines()


def split_frame(fr):
    """candump form: 'ID#HEX' classic, 'ID##FHEX' CAN FD with flags nibble F."""
    ident, rest = fr.split("#", 1)
    if rest.startswith("#"):
        return ident, int(rest[1], 16), rest[2:]
    return ident, None, rest


def parse(line):
    name, *kv = line.split()
    return name, {k: float(v) for k, v in (x.split("=") for x in kv)}


def check(a, dbc_path, fd):
    db = cantools.database.load_file(dbc_path)
    kind = "CAN FD" if fd else "classic"
    for msg in db.messages:
        if msg.is_fd != fd:
            sys.exit(f"FAIL: {dbc_path}: cantools reads {msg.name} as is_fd={msg.is_fd}, want {fd}")
        if fd:
            brs = msg.dbc.attributes.get("CANFD_BRS")
            if brs is None or str(brs.value) != "1":
                sys.exit(f"FAIL: {dbc_path}: {msg.name} has no CANFD_BRS 1 (got {brs and brs.value})")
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
    frames = run(a.vectors, "pack", lines, fd)
    n_checked = 0
    for (name, sent), fr in zip(cases, frames):
        ident, flags, data = split_frame(fr)
        if fd and flags != 1:
            sys.exit(f"FAIL: C packed {name} as {fr}: not a CAN FD frame with BRS (ID##1...)")
        if not fd and flags is not None:
            sys.exit(f"FAIL: C packed {name} as {fr}: a CAN FD frame in classic mode")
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
    if run(a.vectors, "pack", bad, fd) != ["REFUSED"] * len(bad):
        sys.exit(f"FAIL: C packed a non-finite or out-of-range value: {run(a.vectors, 'pack', bad, fd)}")
    # The other way: cantools encodes, C unpacks.
    enc, other, expect = [], [], []
    for name, sent in cases:
        msg = db.get_message_by_name(name)
        data = msg.encode(sent, strict=False)
        classic, fdform = f"{msg.frame_id:03X}#{data.hex().upper()}", f"{msg.frame_id:03X}##1{data.hex().upper()}"
        enc.append(fdform if fd else classic)
        other.append(classic if fd else fdform)
        expect.append((name, msg.decode(data, decode_choices=False)))
    for (name, want), line in zip(expect, run(a.vectors, "unpack", enc, fd)):
        gname, got = parse(line)
        if gname != name:
            sys.exit(f"FAIL: C classified a {name} frame as {gname}")
        for sig, v in want.items():
            if not math.isclose(got[sig], v, rel_tol=1e-12, abs_tol=1e-15):
                sys.exit(f"FAIL: {name}.{sig}: cantools encoded {v!r}, C unpacks {got[sig]!r}")
    wrong = [line for line in run(a.vectors, "unpack", other[:50], fd) if line != "UNKNOWN"]
    if wrong:
        sys.exit(f"FAIL: the {kind} decoder took frames of the other kind: {wrong[:3]}")
    print(f"check_dbc ({kind}, {dbc_path}): {n_checked} frames packed by C decode with cantools; "
          f"{len(enc)} encoded by cantools unpack in C; {len(bad)} invalid values refused; "
          f"50 frames of the other kind ignored")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vectors", required=True)
    ap.add_argument("--dbc", required=True)
    ap.add_argument("--fd-dbc", help="config/can/pea_fd.dbc: check CAN FD too")
    a = ap.parse_args()
    check(a, a.dbc, False)
    if a.fd_dbc:
        check(a, a.fd_dbc, True)


if __name__ == "__main__":
    main()
