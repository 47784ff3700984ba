#!/usr/bin/env python3
"""./hil top (tools/top.py) as a real process hears a known traffic over real udpm:
PEA_SENSOR from sender 1 (seqs 0..599 without 10, 11 and 300) and from sender 7
(seqs 0..99 without 50), PEA_EVENT from sender 3, bytes of no pea type on
TEST_RAW, then TEST_END (--exit-on). Its final table must say, per channel, the
messages, the senders, the seq gaps (3 + 1 on PEA_SENSOR), the pea type and the last
message's first fields; exit 0."""
import argparse
import os
import subprocess
import sys
import time

import lcm

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "logger"))
import logger_testlib as t  # noqa: E402

SKIP = {1: {10, 11, 300}, 7: {50}}
COUNT = {1: 600, 7: 100}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--python", required=True)
    ap.add_argument("--tool", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    import pea
    check = t.Checks()
    url = t.url(args.port)
    top = subprocess.Popen([args.python, args.tool, "--lcm-url", url, "--interval-s", "0.2", "--exit-on", "TEST_END"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = top.stdout.readline()
    check(first.startswith("top: listening"), f"top up: {first.strip()}")
    lc = lcm.LCM(url)
    sent = 0
    for src in (1, 7):
        for k in range(COUNT[src]):
            if k in SKIP[src]:
                continue
            lc.publish("PEA_SENSOR", t.sensor(k, src, 1000 + k, k, position_m=1e-6 * k).encode())
            sent += 1
            if sent % 50 == 0:
                time.sleep(0.002)   # well under top's socket buffer, even on a loaded machine
    for k in range(3):
        ev = pea.event_t()
        ev.seq, ev.source_id, ev.node, ev.code, ev.text, ev.severity = k, 3, "tester", "probe", "hello", 0
        lc.publish("PEA_EVENT", ev.encode())
    lc.publish("TEST_RAW", b"not a pea message at all")
    lc.publish("TEST_END", b"end")
    try:
        out, _ = top.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        top.kill()
        out, _ = top.communicate()
    check(top.returncode == 0, f"top exit {top.returncode} (0)")
    final = out.strip().split("\n\n")[-1].splitlines()
    rows = {ln.split()[0]: ln.split(None, 6) for ln in final[1:] if ln.strip()}
    print("\n".join(final))
    sensor, event, raw = rows.get("PEA_SENSOR"), rows.get("PEA_EVENT"), rows.get("TEST_RAW")
    n_sensor = sum(COUNT.values()) - sum(len(s) for s in SKIP.values())
    check(final[:1] and final[0].split()[:6] == ["channel", "type", "msgs", "rate_Hz", "senders", "seq_gaps"],
          "the table's header")
    check(sensor is not None and sensor[1:3] == ["pea.sensor_t", str(n_sensor)] and sensor[4] == "1,7"
          and sensor[5] == "4", f"PEA_SENSOR: pea.sensor_t, {n_sensor} messages, senders 1,7, 4 seq gaps: {sensor}")
    check(sensor is not None and "sample_index=99" in sensor[6] and "position_m=9.9e-05" in sensor[6],
          f"PEA_SENSOR last values are the last message's (sample_index 99, position 9.9e-05 m)")
    check(event is not None and event[1:3] == ["pea.event_t", "3"] and event[4:6] == ["3", "0"]
          and "node='tester'" in event[6], f"PEA_EVENT: 3 messages from sender 3, no gap, node tester: {event}")
    check(raw is not None and raw[1:3] == ["-", "1"] and raw[6] == "24 bytes", f"TEST_RAW: no pea type, 1 message of 24 bytes: {raw}")
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
