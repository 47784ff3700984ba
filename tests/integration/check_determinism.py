#!/usr/bin/env python3
"""Lockstep determinism: two runs of the same experiment give identical payloads
on the loop channels.

Compared, sample by sample on each channel: SENSOR, COMMAND, REFERENCE, TRUTH (whole
payloads, byte for byte, but for the seq field, which counts publishes, and on
SENSOR and COMMAND the run_nonce, random per run by design: common/pea_guard.h) and
CONTROLLER_STATUS (every field but seq and step_time_us, the measured wall time of
the step). A sample the plant re-sent (its answer took longer than the lockstep
timeout on a busy machine) appears twice in a log; the repeat must equal the first
copy, and is then compared once.
Heartbeats, events and logger status carry wall-clock times and are not compared."""
import argparse
import os
import subprocess
import sys

import lcm

EXACT = ["SENSOR", "COMMAND", "REFERENCE", "TRUTH"]


def payloads(path, prefix):
    """{channel: [payload per sample index, in order]}, and the repeats that differ."""
    import pea
    out = {name: {} for name in EXACT + ["CONTROLLER_STATUS"]}
    bad_repeats = []
    for ev in lcm.EventLog(path, "r"):
        name = ev.channel[len(prefix):] if ev.channel.startswith(prefix) else None
        if name in EXACT:
            payload = ev.data[:16] + ev.data[24:]  # bytes 16..24: seq
            if name in ("SENSOR", "COMMAND"):  # run_nonce: the int64 before auth_epoch and the MAC
                payload = payload[:-32] + payload[-24:]
        elif name == "CONTROLLER_STATUS":
            m = pea.controller_status_t.decode(ev.data)
            payload = tuple(getattr(m, f) for f in m.__slots__ if f not in ("seq", "step_time_us"))
        else:
            continue
        k = int.from_bytes(ev.data[28:36], "big", signed=True)  # sample_index, after source_id
        if k in out[name]:
            if out[name][k] != payload:
                bad_repeats.append(f"{name} sample {k}")
            continue
        out[name][k] = payload
    return {name: [d[k] for k in sorted(d)] for name, d in out.items()}, bad_repeats


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--ports", type=int, nargs=2, required=True)
    ap.add_argument("--duration-s", type=float, default=1.0)
    args = ap.parse_args()
    here = os.path.dirname(os.path.abspath(__file__))
    run_loop = os.path.join(here, "..", "..", "tools", "run_loop.py")
    logs = []
    failures = 0
    for i, port in enumerate(args.ports):
        log = os.path.join(args.out, f"determinism-{i}.lcmlog")
        subprocess.run([sys.executable, run_loop, "--build", args.build, "--log", log, "--quiet",
                        "--duration-s", str(args.duration_s),
                        "--lcm-url", f"udpm://239.255.76.67:{port}?ttl=0"], check=True)
        loop, bad_repeats = payloads(log, "PEA_")
        logs.append(loop)
        if bad_repeats:
            print(f"FAIL run {i}: re-sent samples differ from their first copy: {bad_repeats[:5]}")
            failures += 1
    for name in EXACT + ["CONTROLLER_STATUS"]:
        a, b = logs[0][name], logs[1][name]
        first_diff = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)
        same = len(a) == len(b) and first_diff is None and len(a) > 0
        print(f"{'ok  ' if same else 'FAIL'} {name}: {len(a)} vs {len(b)} samples"
              + ("" if first_diff is None else f", first difference at message {first_diff}"))
        failures += not same
    print("1 passed, 0 failed" if not failures else "0 passed, 1 failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
