#!/usr/bin/env python3
"""The vcan scenario of the daq_bridge tests, run INSIDE tests/vcan/run_in_vcan.sh
(one VM boot for all of it). It records; the checks (check_vcan_*.py) judge on the
host from what it wrote into --out:

  can.log      candump -L of vcan0, error frames included
  run.lcmlog   every LCM channel (logger)
  scenario.json  phase times (wall clock, s), commands sent, what the driver saw, mode

Phases:
  loop     logger, daq_bridge (auto-arm), controller, board_emulator: the controller
           tracks a 1 Hz sine through the bridge for --loop-s seconds
  kill     the controller is SIGKILLed; wait for daq_bridge's safe_reached event
  commands this script is the controller: arm through PEA_PARAM, then known
           voltages, out-of-range ones, then NaN (must fault) and more after it
  inject   board_emulator stopped; cansend a SAMPLE frame (must reach PEA_SENSOR),
           then error frames: error-passive with counters, bus-off, restarted
"""
import argparse
import json
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--python-path", required=True, help="folder of the generated pea Python package")
    ap.add_argument("--loop-s", type=float, default=6.0)
    args = ap.parse_args()
    sys.path.insert(0, args.python_path)
    import lcm
    from pea import command_t, param_t, event_t, sensor_t, bridge_status_t

    out = args.out
    os.makedirs(out, exist_ok=True)
    b, src, url = args.build, args.source, args.lcm_url
    bridge_cfg = ["--config", f"{src}/config/can/bridge.ini", "--config", f"{src}/tests/daq_bridge/vcan_bridge.ini"]
    result = {"mode": os.environ.get("PEA_VCAN_MODE", "unknown"), "phases": {}, "commands": [], "seen": {}}
    procs = {}

    def start(name, cmd, **kw):
        log = open(os.path.join(out, f"{name}.stderr"), "w")
        procs[name] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log, **kw)

    def stop(name, sig=signal.SIGTERM):
        p = procs.get(name)
        if p and p.poll() is None:
            p.send_signal(sig)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def wait_for(what, pred, timeout_s):
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            with lock:
                if pred(state):
                    return True
            time.sleep(0.01)
        result["seen"][what] = False
        return False

    def mark(name):
        result["phases"][name] = time.time()

    seq = [0]

    def publish_command(v, enable=True):
        m = command_t()
        m.utime = int(time.time() * 1e6)
        m.seq = seq[0]
        seq[0] += 1
        m.source_id = 5
        m.sample_index = 0
        m.voltage_V = v
        m.enable = enable
        lc.publish("PEA_COMMAND", m.encode())

    # A steady 250 Hz command stream (as a controller would send), value set by hold().
    current = {"V": None}

    def commander():
        while running[0]:
            v = current["V"]
            if v is not None:
                publish_command(v)
            time.sleep(0.004)

    def hold(v, seconds):
        result["commands"].append({"t": time.time(), "V": v if math.isfinite(v) else str(v)})
        current["V"] = v
        time.sleep(seconds)

    rc = 1
    running = [True]
    lc = None
    try:
        dump = open(os.path.join(out, "can.log"), "w")
        procs["candump"] = subprocess.Popen(["candump", "-L", "vcan0,0:0,#FFFFFFFF"], stdout=dump,
                                            stderr=subprocess.DEVNULL)
        start("logger", [f"{b}/logger/logger", "-o", os.path.join(out, "run.lcmlog"), "--lcm-url", url])
        start("daq_bridge", [f"{b}/daq_bridge/daq_bridge", *bridge_cfg, "--lcm-url", url])
        start("controller", [f"{b}/controller/controller", "--config", f"{src}/tests/daq_bridge/vcan_loop.ini",
                             "--lcm-url", url])
        # The logger records from the start: wait until it wrote something (the bridge's
        # heartbeat), then give the controller time to subscribe.
        t_end = time.monotonic() + 30
        log_path = os.path.join(out, "run.lcmlog")
        while time.monotonic() < t_end and not (os.path.exists(log_path) and os.path.getsize(log_path) > 0):
            time.sleep(0.1)
        time.sleep(1.0)
        mark("loop_start")
        start("board_emulator", [f"{b}/daq_bridge/board_emulator", *bridge_cfg,
                                 "--plant-config", f"{src}/config/actuators/apa230l.ini",
                                 "--plant-config", f"{src}/tests/daq_bridge/vcan_stage.ini"])
        time.sleep(args.loop_s)  # (not counting samples here: decoding every sample in Python loads the VM)

        # No Python LCM reader during the loop: in a TCG VM it costs the loop its CPU.
        lc = lcm.LCM(url)
        state = {"events": [], "status": None, "sensor_k": -1, "ack": None, "sensor_values": []}
        lock = threading.Lock()

        def on_event(ch, data):
            e = event_t.decode(data)
            with lock:
                state["events"].append((e.node, e.code))

        def on_status(ch, data):
            with lock:
                state["status"] = bridge_status_t.decode(data)

        def on_sensor(ch, data):
            s = sensor_t.decode(data)
            with lock:
                state["sensor_k"] = s.sample_index
                state["sensor_values"].append(s.position_m)
                del state["sensor_values"][:-50]

        def on_param(ch, data):
            p = param_t.decode(data)
            if p.is_ack and p.name == "arm":
                with lock:
                    state["ack"] = (p.request_id, p.result)

        lc.subscribe("PEA_EVENT", on_event)
        lc.subscribe("PEA_BRIDGE_STATUS", on_status)
        lc.subscribe("PEA_PARAM", on_param)
    
        def pump():
            fd = lc.fileno()
            while running[0]:
                r, _, _ = select.select([fd], [], [], 0.05)
                if r:
                    lc.handle()

        th = threading.Thread(target=pump, daemon=True)
        th.start()

        # kill: the controller dies without a word.
        mark("kill")
        stop("controller", signal.SIGKILL)
        result["seen"]["safe_reached"] = wait_for(
            "safe", lambda s: ("daq_bridge", "safe_reached") in s["events"], 10)
        mark("safe_reached")

        # commands: this script is the controller now; explicit re-arm.
        threading.Thread(target=commander, daemon=True).start()
        hold(10.0, 0.3)
        mark("arm_request")
        for attempt in range(5):  # the handshake may be refused (e.g. a late command): ask again
            req = param_t()
            req.utime, req.seq, req.source_id = int(time.time() * 1e6), attempt, 5
            req.target_node, req.name, req.value = "daq_bridge", "arm", 1.0
            req.request_id, req.is_ack, req.result = 42 + attempt, False, 0
            lc.publish("PEA_PARAM", req.encode())
            wait_for("arm_ack", lambda s: s["ack"] is not None and s["ack"][0] == 42 + attempt, 2)
            with lock:
                ack = state["ack"]
            if ack and ack[1] == 0:
                break
            time.sleep(0.2)
        result["seen"]["arm_ack"] = ack
        mark("armed")
        hold(10.0, 0.3)
        for v in (10.0, 50.0, 1.0e6, 120.0, -20.0, 30.0):
            hold(v, 0.4)
        mark("nan")
        hold(float("nan"), 0.05)
        hold(100.0, 0.4)   # after the fault: must not reach the bus
        current["V"] = None
        result["seen"]["fault"] = wait_for(
            "fault", lambda s: ("daq_bridge", "non_finite_command") in s["events"], 3)
        mark("commands_end")

        # inject: the emulated boards go quiet; frames from cansend only.
        stop("board_emulator")
        time.sleep(0.3)
        lc.subscribe("PEA_SENSOR", on_sensor)
        mark("inject_sample")
        subprocess.run(["cansend", "vcan0", "110#15CD5B07D2040000"], check=True)  # 0.123456789 m, counter 1234
        result["seen"]["injected_sample"] = wait_for(
            "injected_sample", lambda s: any(abs(v - 0.123456789) < 1e-12 for v in s["sensor_values"]), 5)
        mark("inject_errors")
        subprocess.run(["cansend", "vcan0", "20000004#0010000000008899"], check=True)  # ctrl: rx passive, tec 0x88, rec 0x99
        result["seen"]["error_passive"] = wait_for(
            "error_passive", lambda s: s["status"] is not None and s["status"].can_state == 2, 5)
        subprocess.run(["cansend", "vcan0", "20000040#0000000000000000"], check=True)  # bus-off
        result["seen"]["bus_off"] = wait_for(
            "bus_off", lambda s: s["status"] is not None and s["status"].can_state == 3, 5)
        time.sleep(0.2)
        subprocess.run(["cansend", "vcan0", "20000100#0000000000000000"], check=True)  # restarted
        result["seen"]["restarted"] = wait_for(
            "restarted", lambda s: s["status"] is not None and s["status"].can_state == 0, 5)
        mark("end")
        time.sleep(0.3)
        rc = 0
    finally:
        for name in ("board_emulator", "controller", "daq_bridge"):
            stop(name)
        time.sleep(0.3)
        for name in ("logger", "candump"):
            stop(name)
        running[0] = False
        for name, p in procs.items():
            result.setdefault("exit_codes", {})[name] = p.returncode
        with open(os.path.join(out, "scenario.json"), "w") as f:
            json.dump(result, f, indent=1)
    print(f"vcan_scenario: done in {result['mode']} mode; results in {out}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
