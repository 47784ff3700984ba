#!/usr/bin/env python3
"""Sensor silence: a controller alone (no plant) gets sensor samples 0..4 from this
script, answered with enable = true; then nothing for longer than
sensor_timeout_periods sample periods: it must publish a sensor_silence error event;
sample 5, arriving after it, re-arms it (a sensor_resumed event) and is answered with
enable = true, status fault 0 (the fault is never latched for the rest of a run)."""
import argparse
import os
import subprocess
import sys
import time

import lcm

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controller", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    import pea
    url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    lc = lcm.LCM(url)
    got = {"commands": {}, "events": [], "status": {}, "ready": False}
    lc.subscribe("PEA_COMMAND", lambda c, d: got["commands"].__setitem__(pea.command_t.decode(d).sample_index,
                                                                          pea.command_t.decode(d)))
    lc.subscribe("PEA_EVENT", lambda c, d: got["events"].append(pea.event_t.decode(d)))
    lc.subscribe("PEA_CONTROLLER_STATUS", lambda c, d: got["status"].__setitem__(
        pea.controller_status_t.decode(d).sample_index, pea.controller_status_t.decode(d)))

    def hb(c, d):
        m = pea.heartbeat_t.decode(d)
        if m.node == "controller" and m.state >= 1:
            got["ready"] = True

    lc.subscribe("PEA_HEARTBEAT", hb)
    proc = subprocess.Popen([args.controller, "--config", args.config, "--lcm-url", url], stdout=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 10
        while not got["ready"] and time.monotonic() < t_end:
            lc.handle_timeout(100)

        def send(k):
            s = pea.sensor_t()
            s.utime, s.seq, s.source_id, s.sample_index, s.t_s, s.n_positions, s.status = k * 100, k, 1, k, k * 1e-4, 1, 0
            lc.publish("PEA_SENSOR", s.encode())
            t_wait = time.monotonic() + 2
            while k not in got["commands"] and time.monotonic() < t_wait:
                lc.handle_timeout(50)

        for k in range(5):
            send(k)
        t_silence = time.monotonic()
        while not any(e.code == "sensor_silence" for e in got["events"]) and time.monotonic() < t_silence + 5:
            lc.handle_timeout(50)
        waited = time.monotonic() - t_silence
        send(5)
        for _ in range(5):
            lc.handle_timeout(50)
    finally:
        proc.terminate()
        proc.wait(5)

    check = loop_log.Checks()
    c = got["commands"]
    check(got["ready"], "controller up")
    check(all(k in c and c[k].enable for k in range(5)), "samples 0..4 answered with enable = true")
    ev = [e for e in got["events"] if e.code == "sensor_silence"]
    check(ev and ev[0].severity == 2 and ev[0].sample_index == 4, f"sensor_silence error event after sample 4 "
          f"({waited:.2f} s)")
    resumed = [e for e in got["events"] if e.code == "sensor_resumed"]
    check(resumed and resumed[0].sample_index == 5, "sample 5 after the silence re-arms it: sensor_resumed at 5")
    check(5 in c and c[5].enable, "sample 5 answered with enable = true")
    check(5 in got["status"] and got["status"][5].fault == 0 and got["status"][5].mode != 0,
          "status: fault 0, mode not idle")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
