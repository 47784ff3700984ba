#!/usr/bin/env python3
"""plant_sim in real time with the controller, over udpm, watched from here.

--case run:   a 1 s run at 1 kHz completes, (nearly) every sample seen here. Paced by
              absolute deadlines: a sample published more than two periods after
              its deadline on the k T grid is one the plant counted as an overrun
              (behind by a period), up to PACE_SLACK of them (a plant that sleeps
              a period after each sample drifts off the grid and counts none);
              the late samples the run_complete event and stderr report are the
              samples flagged late (status bit 2 on the next sample), up to the
              samples not seen here.
--case hold / --case zero: the controller is killed (SIGKILL) mid-run; plant_sim
              must publish a command_timeout event, flag the following sensor samples
              (status bit 4) and hold the last command or drive the amplifier to 0 V."""
import argparse
import os
import re
import signal
import subprocess
import sys
import time

import lcm
from pea import event_t, plant_truth_t, sensor_t

STATUS_LATE = 2
STATUS_TIMEOUT = 4
PACE_SLACK = 0.05  # share of samples that may be behind uncounted: preempted between the
                  # overrun check and publishing (a loaded machine)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--case", choices=("run", "hold", "zero"), required=True)
    args = ap.parse_args()

    raw = {"PEA_EVENT": [], "PEA_TRUTH": [], "PEA_SENSOR": []}
    newest = [-1]

    def on_sensor(ch, data):
        raw[ch].append(data)
        newest[0] = sensor_t.decode(data).sample_index

    # Keep the handlers cheap (decode afterwards) so the socket buffer never overflows.
    lc = lcm.LCM(args.lcm_url + "&recv_buf_size=4194304")
    lc.subscribe("PEA_EVENT", lambda ch, d: raw[ch].append(d))
    lc.subscribe("PEA_TRUTH", lambda ch, d: raw[ch].append(d))
    lc.subscribe("PEA_SENSOR", on_sensor)

    common = ["--config", args.config, "--lcm-url", args.lcm_url]
    ctrl = subprocess.Popen([f"{args.build}/controller/controller", "--exit-after-run"] + common,
                            stdout=subprocess.DEVNULL)
    plant_cmd = [f"{args.build}/plant_sim/plant_sim", "--mode", "realtime", "--mlockall"] + common
    if args.case != "run":
        plant_cmd += ["--on-command-timeout", args.case, "--command-timeout-s", "0.1"]
    plant = subprocess.Popen(plant_cmd, stderr=subprocess.PIPE, text=True)
    killed_at = None
    t0 = time.monotonic()
    try:
        while plant.poll() is None and time.monotonic() - t0 < 60:
            lc.handle_timeout(20)
            if args.case != "run" and killed_at is None and newest[0] >= 300:
                ctrl.send_signal(signal.SIGKILL)
                killed_at = newest[0]
        while lc.handle_timeout(300) > 0:  # the last messages
            pass
    finally:
        for p in (plant, ctrl):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
    events = [event_t.decode(d) for d in raw["PEA_EVENT"]]
    truth = {m.sample_index: m for m in map(plant_truth_t.decode, raw["PEA_TRUTH"])}
    sensors = {m.sample_index: m for m in map(sensor_t.decode, raw["PEA_SENSOR"])}
    stderr = plant.stderr.read()
    sys.stderr.write(stderr)
    fail = []
    if plant.returncode != 0:
        fail.append(f"plant_sim exit code {plant.returncode}")
    complete = [e for e in events if e.node == "plant_sim" and e.code == "run_complete"]
    if not complete:
        fail.append("no run_complete event")
    else:
        print("run_complete:", complete[0].text)
        m = re.search(r"(\d+) late samples", complete[0].text)
        if not m:
            fail.append("run_complete does not report the late-sample count")
    if not re.search(r"\d+ samples, \d+ late", stderr):
        fail.append("stderr does not report the late-sample count")
    if args.case == "run" and complete:
        n = complete[0].sample_index + 1  # samples 0..N, N the run_complete event's sample count
        seen = sorted(k for k in sensors if 0 <= k < n)
        period_s = 1e-3
        # Each sample's publish time against the grid of absolute deadlines k T, the
        # grid placed by the sample published earliest against it (none can be early).
        offset = {k: (sensors[k].utime * 1e-6) - k * period_s for k in seen}
        origin = min(offset.values()) if offset else 0.0
        late_by = {k: offset[k] - origin for k in seen}
        behind = sum(1 for v in late_by.values() if v > 2 * period_s)
        flagged = sum(1 for k in seen if k > 0 and sensors[k].status & STATUS_LATE)
        late = int(m.group(1)) if m else -1
        om = re.search(r"(\d+) overruns", complete[0].text)
        overruns = int(om.group(1)) if om else -1
        worst = max(late_by.values()) if late_by else float("nan")
        print(f"{len(seen)} of {n} samples seen; {behind} published more than 2 periods after their deadline "
              f"(worst {1e3 * worst:.1f} ms), {overruns} overruns reported; late samples: {late} reported, "
              f"{flagged} flagged")
        if len(seen) < 0.9 * n:
            fail.append(f"only {len(seen)} of {n} sensor samples seen")
        else:
            if overruns < 0 or behind > overruns + PACE_SLACK * n:
                fail.append(f"{behind} samples published more than 2 periods behind the absolute schedule, "
                            f"but {overruns} overruns counted: not paced by absolute deadlines")
            if not flagged <= late <= flagged + (n - len(seen)) + 1:
                fail.append(f"run_complete reports {late} late samples, {flagged} of those seen are flagged")
    else:
        timeouts = [e for e in events if e.code == "command_timeout"]
        if killed_at is None:
            fail.append("the controller was never killed")
        elif not timeouts:
            fail.append("no command_timeout event")
        else:
            # The last timeout is the kill's: a controller that starts slowly, or a stall
            # of the machine, may time out earlier and resume (command_resumed).
            k = timeouts[-1].sample_index
            print(f"controller killed at sample ~{killed_at}; command_timeout at {k}: {timeouts[-1].text}"
                  + (f" ({len(timeouts) - 1} earlier, resumed)" if len(timeouts) > 1 else ""))
            # Python sees the samples a little late, and a plant behind its schedule
            # catches up faster than real time: only the order is asserted.
            if not killed_at - 50 <= k < max(truth):
                fail.append(f"command_timeout at {k}, not after the kill at {killed_at}")
            flagged = [s for i, s in sensors.items() if i > k + 1]
            if not flagged or any(not (s.status & STATUS_TIMEOUT) for s in flagged[:-1]):
                fail.append("sensor samples after the timeout do not carry status bit 4")
            last = max(truth)
            va_then, va_end = truth[k].amplifier_V[0], truth[last].amplifier_V[0]
            print(f"amplifier {va_then:.4f} V at the timeout, {va_end:.4f} V at the end (sample {last})")
            if args.case == "hold":
                if not (va_then > 1.0 and abs(va_end - truth[k + 50].amplifier_V[0]) < 1e-6 * va_then
                        and abs(va_end - va_then) < 0.05 * va_then):
                    fail.append("the amplifier did not hold the last command")
            elif not (va_then > 1.0 and abs(va_end) < 1e-3):
                fail.append("the amplifier did not go to 0 V")
    if fail:
        print("FAIL: " + "; ".join(fail))
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
