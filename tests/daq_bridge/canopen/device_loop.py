#!/usr/bin/env python3
"""The closed loop through CANopen, INSIDE tests/vcan/run_in_vcan.sh: the plant behind
board_emulator as two CiA 401 modules (node 2 AO, node 3 AI: bridge_canopen.ini) <-vcan0->
daq_bridge as CANopen master <-LCM-> the controller tracking vcan_canopen_loop.ini's sine,
at 10 Hz (vcan_canopen.ini: the SYNC loop a qemu TCG VM keeps on a loaded host); the
logger records every channel, candump every frame.

Each phase starts on an event, never on a time: the modules' boot-ups, then the
bridge's RPDOs flowing (it configured the nodes by SDO and armed), then --loop-frames
TPDOs of the AI node; then SIGTERM to the bridge (safe, nodes pre-operational) and the
others; then a marker frame on vcan0 and a marker message on LCM, waited for in candump's
log and the logger's, so that both hold everything sent before. Records into --out:
can.log, run.lcmlog, *.stderr, phases.json (times, exit codes). device_check_loop.py
judges on the host.

--bridge-config FILE gives daq_bridge alone one more INI (board_emulator keeps the rig's):
e.g. another [canopen] setpoint_gain, to see the check refuse a wrong gain."""
import argparse
import json
import os
import subprocess
import sys
import time

from procs import stop


def wait_for(pred, timeout_s, what, phases):
    """Polls pred() until it holds; records what was missing."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.2)
    phases.setdefault("timed_out", []).append(what)
    return False


class Counter:
    """Frames of each ID in candump's log, read on from where it was: rereading the
    whole log at every poll took CPU from the loop inside the TCG VM."""

    def __init__(self, path):
        self.path, self.offset, self.tail, self.counts = path, 0, "", {}

    def __call__(self, can_id):
        if os.path.exists(self.path):
            with open(self.path, errors="replace") as f:
                f.seek(self.offset)
                chunk = f.read()
                self.offset = f.tell()
            lines = (self.tail + chunk).split("\n")
            self.tail = lines.pop()
            for ln in lines:
                parts = ln.split()
                if len(parts) == 3:
                    key = parts[2].split("#", 1)[0]
                    self.counts[key] = self.counts.get(key, 0) + 1
        return self.counts.get(f"{can_id:03X}", 0)


END_ID, END_CHANNEL = 0x7FF, "DEVICE_LOOP_END"   # neither is used by the loop


def end_markers(url, can_log, lcm_log, frames, phases):
    """A frame and a message sent after every process of the loop exited: once candump and
    the logger have written them, they have written everything before (each in order)."""
    subprocess.run(["cansend", "vcan0", f"{END_ID:03X}#E0F0"], check=False)
    wait_for(lambda: frames(END_ID) > 0, 60, "candump's end marker", phases)
    import lcm
    lc = lcm.LCM(url)

    def logged():
        lc.publish(END_CHANNEL, b"end")
        return os.path.exists(lcm_log) and END_CHANNEL.encode() in open(lcm_log, "rb").read()
    wait_for(logged, 60, "the logger's end marker", phases)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--loop-frames", type=int, default=400, help="TPDOs of the AI node to record (40 s: 4 periods)")
    ap.add_argument("--bridge-config", action="append", default=[], help="one more INI for daq_bridge only")
    args = ap.parse_args()
    b, src, out, url = args.build, args.source, args.out, args.lcm_url
    os.makedirs(out, exist_ok=True)
    cfg = ["--config", f"{src}/config/can/bridge.ini", "--config", f"{src}/config/canopen/bridge_canopen.ini",
           "--config", f"{src}/tests/daq_bridge/canopen/vcan_canopen.ini",
           "--config", f"{src}/tests/daq_bridge/canopen/device_loop.ini"]
    plant = ["--plant-config", f"{src}/config/actuators/apa230l.ini",
             "--plant-config", f"{src}/tests/daq_bridge/vcan_stage.ini"]
    can_log = os.path.join(out, "can.log")
    procs, phases = {}, {"exit_codes": {}}

    def start(name, cmd, stdout=subprocess.DEVNULL):
        procs[name] = subprocess.Popen(cmd, stdout=stdout, stderr=open(os.path.join(out, f"{name}.stderr"), "w"))

    def finish(name, timeout_s=120):
        p = procs.get(name)
        if p is None:
            return
        phases["exit_codes"][name] = stop(p, timeout_s=timeout_s)

    frames = Counter(can_log)

    try:
        # The recorders at the lowest priority: the VM's two vCPUs go to the loop first.
        start("candump", ["nice", "-n", "19", "candump", "-L", "-r", "8388608", "vcan0"], stdout=open(can_log, "w"))
        start("logger", ["nice", "-n", "19", f"{b}/logger/logger", "-o", os.path.join(out, "run.lcmlog"), "--lcm-url", url])
        start("board_emulator", [f"{b}/board_emulator/board_emulator", *cfg, *plant])
        phases["booted"] = wait_for(lambda: frames(0x702) > 0 and frames(0x703) > 0, 300, "the modules' boot-ups",
                                    phases)
        extra = [a for f in args.bridge_config for a in ("--config", f)]
        start("daq_bridge", [f"{b}/daq_bridge/daq_bridge", *cfg, *extra, "--lcm-url", url])
        start("controller", [f"{b}/controller/controller", "--config", f"{src}/tests/daq_bridge/canopen/vcan_canopen_loop.ini",
                             "--lcm-url", url])
        phases["flowing"] = wait_for(lambda: frames(0x202) > 0, 600, "the bridge's first RPDO", phases)
        phases["loop_start"] = time.time()
        n0 = frames(0x183)
        phases["recorded"] = wait_for(lambda: frames(0x183) >= n0 + args.loop_frames, 600,
                                      f"{args.loop_frames} TPDOs of node 3", phases)
        phases["stop"] = time.time()
        finish("daq_bridge")
    finally:
        for name in ("daq_bridge", "controller", "board_emulator"):
            finish(name)
        end_markers(url, can_log, os.path.join(out, "run.lcmlog"), frames, phases)
        for name in ("logger", "candump"):
            finish(name)
        phases["mode"] = os.environ.get("PEA_VCAN_MODE", "unknown")
        json.dump(phases, open(os.path.join(out, "phases.json"), "w"), indent=1)
    print("device_loop: recorded" if not phases.get("timed_out") else f"device_loop: timed out: {phases['timed_out']}")
    return 0 if not phases.get("timed_out") else 1


if __name__ == "__main__":
    sys.exit(main())
