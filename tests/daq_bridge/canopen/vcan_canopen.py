#!/usr/bin/env python3
"""The vcan scenario of daq_bridge as CANopen master, run INSIDE tests/vcan/run_in_vcan.sh
(one VM boot). The device is peer.py (python-canopen LocalNode: nodes 2 and 3 with
config/canopen/pea_cia401.eds). It records into --out; check_canopen.py judges on the host:

  can.log (candump -L), run.lcmlog (every LCM channel), peer_run1.json / peer_run2.json
  (the peer's OD values, NMT states, RPDOs applied), phases.json (times, exit codes,
  the bridge's stderr per run)

Stages, each started when the previous one's event was seen (never on a fixed time):
  run1            two modules (AO node 2, AI node 3): SDO set-up, NMT start, the
                  controller closes the loop through SYNC/TPDO/RPDO for --loop-frames
                  RPDOs; then EMCY 0x8110 from node 2 (fault), EMCY 0x0000 (reset,
                  logged), re-arm, a third party's NMT stop of node 3 (fault); SIGTERM:
                  the AO is driven to safe, the nodes pre-operational, exit 5 (failed run)
  refuse_mapping  the peer's node 3 keeps its own TPDO mapping (read-back differs):
                  daq_bridge must refuse at start (exit 2)
  refuse_silent   ai_node = 9, which nobody answers: SDO timeout, refused (exit 2)
  run2            one module (node 2 both): loop flowing, then the peer is SIGKILLed:
                  heartbeat timeout, fault; SIGTERM: exit 5
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import time

from procs import stop


def wait_for(pred, timeout_s, what):
    """Polls pred() until it holds; False after timeout_s (the check says what was missing)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.05)
    print(f"vcan_canopen: timed out waiting for {what}", file=sys.stderr)
    return False


def text(path):
    return open(path, errors="replace").read() if os.path.exists(path) else ""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--python-path", required=True)
    ap.add_argument("--loop-frames", type=int, default=150, help="RPDOs to record in run1's closed loop")
    args = ap.parse_args()
    b, src, out, url = args.build, args.source, args.out, args.lcm_url
    here = f"{src}/tests/daq_bridge/canopen"
    os.makedirs(out, exist_ok=True)
    base = ["--config", f"{src}/config/can/bridge.ini", "--config", f"{src}/config/canopen/bridge_canopen.ini",
            "--config", f"{here}/vcan_canopen.ini", "--lcm-url", url]
    can_log = os.path.join(out, "can.log")
    procs, phases = {}, {"exit_codes": {}, "stderr": {}}
    py = sys.executable

    def start(name, cmd, **kw):
        kw.setdefault("stdout", subprocess.DEVNULL)
        kw.setdefault("stderr", open(os.path.join(out, f"{name}.stderr"), "w"))
        procs[name] = subprocess.Popen(cmd, **kw)
        return procs[name]

    def finish(name, sig=signal.SIGTERM, timeout_s=60):
        p = procs.get(name)
        if p is None:
            return None
        phases["exit_codes"][name] = stop(p, sig, timeout_s)
        phases["stderr"][name] = text(os.path.join(out, f"{name}.stderr"))
        save()
        return p.returncode

    def save():
        """phases.json after every stage: a VM killed at its timeout keeps what was done."""
        json.dump(phases, open(os.path.join(out, "phases.json"), "w"), indent=1)

    def frames(can_id):
        return text(can_log).count(f" {can_id:03X}#")

    peer_out = os.path.join(out, "peer.stdout")

    def peer(cmd):
        n = text(peer_out).count("\nok ") + text(peer_out).startswith("ok ")
        procs["peer"].stdin.write(cmd + "\n")
        procs["peer"].stdin.flush()
        return wait_for(lambda: text(peer_out).count("ok ") > n, 60, f"the peer's 'ok {cmd}'")

    def bridge_run(name, extra, timeout_s=900):
        """A daq_bridge expected to refuse at start: its exit code."""
        start(name, [f"{b}/daq_bridge/daq_bridge", *base, *extra])
        try:
            procs[name].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pass
        return finish(name)

    sys.path.insert(0, args.python_path)
    import lcm
    from pea import param_t
    lc = lcm.LCM(url)

    def arm():
        req = param_t()
        req.utime, req.seq, req.source_id = int(time.time() * 1e6), int(time.time() * 1e3) % 1000000, 5
        req.target_node, req.name, req.value = "daq_bridge", "arm", 1.0
        req.request_id, req.is_ack, req.result = 1, False, 0
        lc.publish("PEA_PARAM", req.encode())

    try:
        start("candump", ["candump", "-L", "-r", "8388608", "vcan0"], stdout=open(can_log, "w"))
        start("logger", [f"{b}/logger/logger", "-o", os.path.join(out, "run.lcmlog"), "--lcm-url", url])
        start("peer", [py, f"{here}/peer.py", "--interface", "vcan0", "--eds", f"{src}/config/canopen/pea_cia401.eds",
                       "--node", "2", "--node", "3"], stdin=subprocess.PIPE, stdout=open(peer_out, "w"), text=True)
        phases["peer_ready"] = wait_for(lambda: "peer ready" in text(peer_out), 600, "the peer")
        save()

        # run1: two modules, the closed loop, EMCY, re-arm, NMT stop by someone else.
        phases["t_run1"] = time.time()
        n0 = len(text(can_log).splitlines())
        start("run1", [f"{b}/daq_bridge/daq_bridge", *base])
        start("controller", [f"{b}/controller/controller", "--config", f"{here}/vcan_canopen_loop.ini",
                             "--lcm-url", url])
        bridge_log = os.path.join(out, "run1.stderr")
        def armed_loop():
            """The RPDOs and TPDOs since run1 armed (its first RPDO above the safe 0 V): the
            checks judge the armed window, so the wait counts that window, not the start-up."""
            lines = text(can_log).splitlines()[n0:]
            first = next((i for i, ln in enumerate(lines) if " 202#" in ln and not ln.endswith("#0000")), None)
            if first is None:
                return 0, 0
            armed = lines[first:]
            return sum(" 202#" in ln for ln in armed), sum(" 183#" in ln for ln in armed)
        # The checks want 100 of each; the peer (Python in the VM) answers most SYNCs, not all.
        phases["run1_flowing"] = wait_for(lambda: armed_loop()[0] > args.loop_frames and
                                          armed_loop()[1] > args.loop_frames * 3 // 4, 900, "run1's armed PDOs")
        peer(f"dump {out}/peer_run1.json")
        phases["t_emcy"] = time.time()
        peer("emcy 2 0x8110")
        phases["emcy_fault"] = wait_for(lambda: "canopen_emcy" in text(bridge_log), 60, "the EMCY fault")
        peer("emcy 2 0")
        phases["emcy_reset_sent"] = wait_for(lambda: " 082#0000" in text(can_log), 60, "the EMCY reset frame")
        # Re-arm (the ramp to safe first: arming is refused until the output is there).
        phases["t_rearm"] = time.time()

        def rpdo_tail(n):
            return [ln.split("#")[1].strip() for ln in text(can_log).splitlines()[-300:] if " 202#" in ln][-n:]
        phases["safe_after_emcy"] = wait_for(lambda: rpdo_tail(3) == ["0000"] * 3, 120, "the ramp to safe")

        def armed_again():
            # An armed bridge passes the controller's voltages (above the safe 0 V): a
            # non-zero RPDO among the newest ones.
            arm()
            time.sleep(0.3)
            return any(v != "0000" for v in rpdo_tail(10))
        phases["rearmed"] = wait_for(armed_again, 120, "run1 re-armed")
        phases["t_nmt_stop"] = time.time()
        subprocess.run(["cansend", "vcan0", "000#0203"], check=True)   # a third party stops node 3
        phases["nmt_stop_fault"] = wait_for(lambda: "canopen_node_state" in text(bridge_log), 60,
                                            "the NMT-stopped fault")
        phases["t_run1_stop"] = time.time()
        finish("run1", timeout_s=120)
        finish("controller")
        peer(f"dump {out}/peer_run1_end.json")

        # The start-up refusals, the peer still up.
        peer("fixed_mapping 3")
        phases["t_refuse_mapping"] = time.time()
        bridge_run("refuse_mapping", [])
        peer("normal")
        phases["t_refuse_silent"] = time.time()
        bridge_run("refuse_silent", ["--config", f"{here}/silent_node.ini"])

        # run2: one module (node 2 both); the peer dies.
        phases["t_run2"] = time.time()
        n0 = frames(0x182)
        start("run2", [f"{b}/daq_bridge/daq_bridge", *base, "--config", f"{here}/one_module.ini"])
        start("controller2", [f"{b}/controller/controller", "--config", f"{here}/vcan_canopen_loop.ini",
                              "--lcm-url", url])
        phases["run2_flowing"] = wait_for(lambda: frames(0x182) > n0 + 50, 900, "run2's TPDOs")
        peer(f"dump {out}/peer_run2.json")
        phases["t_kill_peer"] = time.time()
        finish("peer", signal.SIGKILL)
        phases["lost_fault"] = wait_for(lambda: "canopen_node_lost" in text(os.path.join(out, "run2.stderr")), 60,
                                        "the node-lost fault")
        phases["t_run2_stop"] = time.time()
        finish("run2", timeout_s=120)
        finish("controller2")
    finally:
        for name in ("run1", "run2", "controller", "controller2", "peer", "refuse_mapping", "refuse_silent"):
            if name in procs and name not in phases["exit_codes"]:
                finish(name, signal.SIGKILL if name == "peer" else signal.SIGTERM)
        time.sleep(0.3)   # the last frames reach candump and the logger
        for name in ("logger", "candump"):
            finish(name)
        phases["mode"] = os.environ.get("PEA_VCAN_MODE", "unknown")
        json.dump(phases, open(os.path.join(out, "phases.json"), "w"), indent=1)
    print("vcan_canopen: done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
