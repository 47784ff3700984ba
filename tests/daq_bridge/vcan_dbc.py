#!/usr/bin/env python3
"""The vcan runs of the DBC-mapped layouts, INSIDE tests/vcan/run_in_vcan.sh (one VM
boot for all). For each mapping (--mapping NAME=INI, the INI's [dbc] naming a foreign
DBC): logger, daq_bridge (auto-arm) and the controller, then board_emulator with the
same mapping; once frames flow (the bridge auto-arms), the controller tracks the sine for
--loop-s seconds; then the controller is SIGKILLed and the bridge's watchdog ramps
the setpoint to safe (until its safe_reached event). Records into
--out/NAME/: can.log (candump -L), run.lcmlog (every LCM channel), phases.json.
check_vcan_dbc.py judges them on the host.

The mappings are resolved on the host first (--resolve DIR, no VM: dbc_map.py with
cantools, as daq_bridge does at start) and the VM's daq_bridge and board_emulator
load those tables (--dbc-table): importing cantools from the shared venv takes a TCG
VM minutes. That the programs run the resolver themselves is tested outside the VM
(ctest -R bridge_dbc).
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import time


def wait_for(path, pred, timeout_s):
    """True once pred(the file's text) holds (a node's event line, frames captured),
    False after timeout_s."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if os.path.exists(path) and pred(open(path, errors="replace").read()):
            return True
        time.sleep(0.1)
    return False


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--mapping", action="append", required=True, help="NAME=INI")
    ap.add_argument("--loop-s", type=float, default=4.0)
    ap.add_argument("--tables", required=True, help="folder of the resolved tables, NAME.table")
    ap.add_argument("--resolve", action="store_true", help="only write the tables (on the host)")
    args = ap.parse_args()
    if args.resolve:
        os.makedirs(args.tables, exist_ok=True)
        for spec in args.mapping:
            name, ini = spec.split("=", 1)
            with open(os.path.join(args.tables, f"{name}.table"), "w") as f:
                subprocess.run([sys.executable, f"{args.source}/daq_bridge/dbc_map.py", "--config",
                                f"{args.source}/config/can/bridge.ini", "--config", ini], stdout=f, check=True)
        return 0
    b, src, url = args.build, args.source, args.lcm_url
    # FD-capable vcan0 (MTU 72): classic and FD mappings run on the same interface.
    for cmd in (["ip", "link", "set", "vcan0", "down"], ["ip", "link", "set", "vcan0", "mtu", "72"],
                ["ip", "link", "set", "vcan0", "up"]):
        subprocess.run(cmd, check=True)
    base = ["--config", f"{src}/config/can/bridge.ini", "--config", f"{src}/tests/daq_bridge/vcan_bridge.ini",
            "--config", f"{src}/tests/daq_bridge/vcan_dbc.ini"]
    plant = ["--plant-config", f"{src}/config/actuators/apa230l.ini",
             "--plant-config", f"{src}/tests/daq_bridge/vcan_stage.ini"]
    rc = 0
    for spec in args.mapping:
        name, ini = spec.split("=", 1)
        out = os.path.join(args.out, name)
        os.makedirs(out, exist_ok=True)
        cfg = base + ["--config", ini, "--dbc-table", os.path.join(args.tables, f"{name}.table")]
        procs, phases = {}, {}

        def start(pname, cmd, stdout=subprocess.DEVNULL):
            log = open(os.path.join(out, f"{pname}.stderr"), "w")
            procs[pname] = subprocess.Popen(cmd, stdout=stdout, stderr=log)

        def stop(pname, sig=signal.SIGTERM):
            p = procs.get(pname)
            if p and p.poll() is None:
                p.send_signal(sig)
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()

        try:
            start("candump", ["candump", "-L", "-r", "8388608", "vcan0"], stdout=open(os.path.join(out, "can.log"), "w"))
            log_path = os.path.join(out, "run.lcmlog")
            start("logger", [f"{b}/logger/logger", "-o", log_path, "--lcm-url", url])
            start("daq_bridge", [f"{b}/daq_bridge/daq_bridge", *cfg, "--lcm-url", url])
            start("controller", [f"{b}/controller/controller", "--config", f"{src}/tests/daq_bridge/vcan_loop.ini",
                                 "--lcm-url", url])
            # The logger records before anything else starts (it has the bridge's heartbeat).
            wait_for(log_path, lambda t: len(t) > 0, 60)
            # Waits on what the processes say, not on time: at start each resolves its
            # mapping (dbc_map.py, cantools), which a TCG VM takes tens of seconds for.
            bridge_log = os.path.join(out, "daq_bridge.stderr")
            start("board_emulator", [f"{b}/board_emulator/board_emulator", *cfg, *plant])
            # A second of SAMPLE frames (from the table: ID, 29-bit or not): commands and samples flow, the
            # bridge auto-arms (its INFO events are in the LCM log, not on stderr).
            sample = next(ln.split() for ln in open(os.path.join(args.tables, f"{name}.table"))
                          if ln.startswith("message sample "))
            sample_id = f" {int(sample[2]):08X}#" if sample[3] == "1" else f" {int(sample[2]):03X}#"
            phases["flowing"] = wait_for(os.path.join(out, "can.log"), lambda t: t.count(sample_id) > 200, 240)
            phases["loop_start"] = time.time()
            time.sleep(args.loop_s)   # the length of the loop to record
            phases["kill"] = time.time()
            stop("controller", signal.SIGKILL)
            phases["safe_reached"] = wait_for(bridge_log, lambda t: "daq_bridge: safe_reached" in t, 60)
            time.sleep(0.3)   # a few frames at safe
            phases["end"] = time.time()
        finally:
            for pname in ("board_emulator", "controller", "daq_bridge"):
                stop(pname)
            time.sleep(0.3)
            for pname in ("logger", "candump"):
                stop(pname)
            phases["exit_codes"] = {k: p.returncode for k, p in procs.items()}
            json.dump(phases, open(os.path.join(out, "phases.json"), "w"), indent=1)
        print(f"vcan_dbc: {name} done")
    return rc


if __name__ == "__main__":
    sys.exit(main())
