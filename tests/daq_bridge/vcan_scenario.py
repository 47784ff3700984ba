#!/usr/bin/env python3
"""The vcan scenario of the daq_bridge tests, run INSIDE tests/vcan/run_in_vcan.sh
(one VM boot for all of it). It records; the checks (check_vcan_*.py) judge on the
host from what it wrote into --out:

  can.log      candump -L of vcan0, error frames included
  run.lcmlog   every LCM channel (logger)
  scenario.json  phase times (wall clock, s), commands sent, what the driver saw, mode

vcan0 is given the CAN FD MTU (72); every stage but the first runs in CAN FD
(config/can/bridge_fd.ini), and daq_bridge and the controller share a command key
(a signed loop: daq_bridge --key-file, controller --key-file; this script signs its
own commands and params with hashlib's BLAKE2b, independently of pea_auth.c).

Phases:
  classic  daq_bridge and board_emulator in classic CAN for --classic-s seconds: frames
           flow, samples reach PEA_SENSOR; then both stop
  loop     logger, daq_bridge (auto-arm), controller, board_emulator: the controller
           tracks vcan_loop.ini's sine through the bridge for --loop-s seconds
  kill     the controller is SIGKILLed; wait for daq_bridge's safe_reached event
  commands this script is the controller: arm through PEA_PARAM, then known
           voltages, out-of-range ones, then NaN (must fault) and more after it
  auth     (inside commands, while 10 V is held) a burst of forged commands at 100 V:
           unsigned, signed with another key, replays of this script's own signed
           commands; none may move the setpoint, each is counted in bridge_status
  bridge_kill  re-armed at 60 V, daq_bridge is SIGKILLed: the emulated amplifier's
           own watchdog ramps to 0 V; daq_bridge restarts (auto_arm off, as on a rig)
           disarmed while 60 V commands keep coming; only an explicit signed arm lets
           them reach the bus
  params   re-armed after the restart: ./hil param lists the bridge's parameters, refuses
           a looser max_V, applies a tighter one (25 V: 40 V commands reach the bus at 25 V)
  second   a second signed commander (its own signing session) joins at 60 V: the
           bridge reports second_sender, goes to safe, refuses to arm again
  inject   board_emulator stopped; cansend a SAMPLE frame (must reach PEA_SENSOR),
           then error frames: error-passive with counters, bus-off, restarted
"""
import argparse
import hashlib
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
    ap.add_argument("--loop-s", type=float, default=10.0)
    ap.add_argument("--classic-s", type=float, default=2.0)
    args = ap.parse_args()
    sys.path.insert(0, args.python_path)
    import lcm
    from pea import command_t, param_t, event_t, sensor_t, bridge_status_t

    out = args.out
    os.makedirs(out, exist_ok=True)
    b, src, url = args.build, args.source, args.lcm_url
    classic_cfg = ["--config", f"{src}/config/can/bridge.ini", "--config", f"{src}/tests/daq_bridge/vcan_bridge.ini"]
    bridge_cfg = classic_cfg + ["--config", f"{src}/config/can/bridge_fd.ini"]
    result = {"mode": os.environ.get("PEA_VCAN_MODE", "unknown"), "phases": {}, "commands": [], "seen": {},
              "forged": {}}
    procs = {}
    # The IDs and rate of config/can/bridge.ini and tests/daq_bridge/vcan_bridge.ini.
    import configparser
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",), strict=False)
    cp.read([f"{src}/config/can/bridge.ini", f"{src}/tests/daq_bridge/vcan_bridge.ini"])
    SETPOINT_ID, SAMPLE_ID = int(cp["can"]["setpoint_id"], 0), int(cp["can"]["sample_id"], 0)
    RATE_HZ = float(cp["can"]["setpoint_rate_Hz"])
    # The rig's command key, made here (mode 0600 in the VM's tmpfs), as tools/keygen.sh would.
    key = os.urandom(32)
    key_file = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"pea-vcan-{os.getpid()}.key")
    fdk = os.open(key_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.write(fdk, key.hex().encode() + b"\n")
    os.close(fdk)
    auth_args = ["--key-file", key_file]
    epoch = time.time_ns() // 1000

    def sign(k, channel, encoded):
        """pea_auth.h: MAC = BLAKE2b-128(key, channel NUL encoded[:-16]), the last 16 bytes."""
        mac = hashlib.blake2b(channel.encode() + b"\0" + encoded[:-16], key=k, digest_size=16).digest()
        return encoded[:-16] + mac

    def param_tool(*argv):
        """tools/param_registry.py (./hil param), signed with the rig's key: argv, exit, output."""
        p = subprocess.run([sys.executable, f"{src}/tools/param_registry.py", "--lcm-url", url, "--key-file",
                            key_file, "--timeout-s", "10", *argv], capture_output=True, text=True,
                           env=dict(os.environ, PYTHONPATH=args.python_path))
        return {"argv": list(argv), "rc": p.returncode, "out": (p.stdout + p.stderr).strip()}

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

    def wait_amp(pred, since_s, timeout_s):
        """Until an AMP_STATUS frame candump recorded after wall time since_s has an
        OutputVoltage for which pred holds (daq_bridge dead: no LCM report of it)."""
        import cantools
        db = cantools.database.load_file(f"{src}/config/can/pea_fd.dbc")
        amp = db.get_message_by_name("AMP_STATUS")
        t_end = time.monotonic() + timeout_s
        with open(os.path.join(out, "can.log")) as f:
            while time.monotonic() < t_end:
                line = f.readline()
                if not line:
                    time.sleep(0.02)
                    continue
                parts = line.split()
                if len(parts) != 3 or float(parts[0].strip("()")) < since_s:
                    continue
                ident, rest = parts[2].split("#", 1)
                if int(ident, 16) != amp.frame_id:
                    continue
                payload = bytes.fromhex(rest[2:] if rest.startswith("#") else rest)
                if pred(amp.decode(payload, decode_choices=False)["OutputVoltage"]):
                    return True
        return False

    def mark(name):
        result["phases"][name] = time.time()

    # What the bus carried, from candump's file (no Python LCM reader during the loop:
    # in a TCG VM it costs the loop its CPU): frames of each ID and SETPOINT frames with
    # Enable 1, with their candump times, so every phase waits for the frames it needs
    # rather than for a time a loaded host may not give the VM.
    bus = {"t": [], "id": [], "enabled": []}
    bus_lock = threading.Lock()

    def tail_candump():
        pending = ""
        with open(os.path.join(out, "can.log")) as f:
            while running[0]:
                line = f.readline()
                if not line.endswith("\n"):  # nothing new, or a line candump is still writing
                    pending += line
                    time.sleep(0.02)
                    continue
                line, pending = pending + line, ""
                parts = line.split()
                if len(parts) != 3:
                    continue
                ident, rest = parts[2].split("#", 1)
                data = rest[2:] if rest.startswith("#") else rest
                can_id = int(ident, 16)
                enabled = can_id == SETPOINT_ID and len(data) >= 10 and int(data[8:10], 16) & 1
                with bus_lock:
                    bus["t"].append(float(parts[0].strip("()")))
                    bus["id"].append(can_id)
                    bus["enabled"].append(bool(enabled))

    def frames_since(t0, can_id, enabled=False):
        with bus_lock:
            return sum(1 for t, i, e in zip(bus["t"], bus["id"], bus["enabled"])
                       if t >= t0 and i == can_id and (e or not enabled))

    def wait_frames(what, t0, can_id, n, timeout_s=60.0, enabled=False):
        """Until candump holds n frames of can_id (with Enable 1) since wall time t0."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if frames_since(t0, can_id, enabled) >= n:
                return True
            time.sleep(0.02)
        result["seen"][what] = False
        return False

    seq = [0]
    run_nonce = [0]  # the bridge's current run (its PEA_SENSOR): commands answer with it
    sent_log = []   # this script's signed commands, as sent (the replay burst reuses them)

    def encode_command(v, seq_no, enable=True, ep=None):
        m = command_t()
        m.utime = int(time.time() * 1e6)
        m.seq = seq_no
        m.source_id = 5
        m.sample_index = 0
        m.n_voltages, m.voltage_V[0] = 1, v
        m.enable = enable
        m.auth_epoch = epoch if ep is None else ep
        m.run_nonce = run_nonce[0]
        return m.encode()

    publish_lock = threading.Lock()  # the commander thread and the forged burst both publish

    def publish_command(v, enable=True):
        with publish_lock:
            data = sign(key, "PEA_COMMAND", encode_command(v, seq[0], enable))
            seq[0] += 1
            lc.publish("PEA_COMMAND", data)
            sent_log.append(data)
            del sent_log[:-200]

    param_seq, param_epoch = [0], [epoch]

    def request_arm(request_id, value=1.0):
        req = param_t()
        req.utime, req.seq, req.source_id = int(time.time() * 1e6), param_seq[0], 5
        param_seq[0] += 1
        req.target_node, req.name, req.value = "daq_bridge", "arm", value
        req.request_id, req.is_ack, req.result = request_id, False, 0
        req.auth_epoch = param_epoch[0]
        lc.publish("PEA_PARAM", sign(key, "PEA_PARAM", req.encode()))

    def arm(first_id, what):
        """The signed arming handshake, asked again when refused (e.g. a late command)."""
        ack = None
        for attempt in range(5):
            rid = first_id + attempt
            request_arm(rid)
            wait_for(what, lambda s: s["ack"] is not None and s["ack"][0] == rid, 2)
            with lock:
                ack = state["ack"]
            if ack and ack[0] == rid and ack[1] == 0:
                break
            time.sleep(0.2)
        result["seen"][what] = ack
        return ack

    # A steady command stream at twice the setpoint rate (a controller sends one a
    # sample), value set by hold().
    current = {"V": None}

    def commander():
        while running[0]:
            v = current["V"]
            if v is not None:
                publish_command(v)
            time.sleep(0.5 / RATE_HZ)

    def hold(v, seconds):
        """Commands v for `seconds` and for at least that many setpoint periods on the bus
        (a loaded host stretches the phase instead of cutting it short)."""
        c = {"t": time.time(), "V": v if math.isfinite(v) else str(v)}
        result["commands"].append(c)
        current["V"] = v
        time.sleep(seconds)
        wait_frames(f"hold_{v}_at_{c['t']:.3f}", c["t"], SETPOINT_ID, int(0.9 * seconds * RATE_HZ))
        c["t_end"] = time.time()

    rc = 1
    running = [True]
    lc = None
    try:
        # CAN FD on vcan: the MTU of struct canfd_frame, set while the link is down.
        for cmd in (["ip", "link", "set", "vcan0", "down"], ["ip", "link", "set", "vcan0", "mtu", "72"],
                    ["ip", "link", "set", "vcan0", "up"]):
            subprocess.run(cmd, check=True)
        dump = open(os.path.join(out, "can.log"), "w")
        procs["candump"] = subprocess.Popen(["candump", "-L", "vcan0,0:0,#FFFFFFFF"], stdout=dump,
                                            stderr=subprocess.DEVNULL)
        threading.Thread(target=tail_candump, daemon=True).start()
        # Unkeyed: libsodium's start-up waits for the entropy pool, which a VM just booted
        # has not filled yet (the log would miss the start). Unkeyed it follows every
        # sender, the forged ones too: its second_sender event in the auth stage is right.
        start("logger", [f"{b}/logger/logger", "-o", os.path.join(out, "run.lcmlog"), "--lcm-url", url])
        # classic: a short stage in classic CAN on the same (FD-capable) interface.
        start("daq_bridge", [f"{b}/daq_bridge/daq_bridge", *classic_cfg, *auth_args, "--lcm-url", url])
        # The logger records from the start: wait until it wrote something (the bridge's
        # heartbeat).
        t_end = time.monotonic() + 30
        log_path = os.path.join(out, "run.lcmlog")
        while time.monotonic() < t_end and not (os.path.exists(log_path) and os.path.getsize(log_path) > 0):
            time.sleep(0.1)
        mark("classic_start")
        start("board_emulator", [f"{b}/board_emulator/board_emulator", *classic_cfg,
                                 "--plant-config", f"{src}/config/actuators/apa230l.ini",
                                 "--plant-config", f"{src}/tests/daq_bridge/vcan_stage.ini"])
        time.sleep(args.classic_s)
        wait_frames("classic_samples", result["phases"]["classic_start"], SAMPLE_ID,
                    int(0.9 * args.classic_s * RATE_HZ))
        mark("classic_end")
        stop("board_emulator")
        stop("daq_bridge")
        time.sleep(0.3)

        start("daq_bridge", [f"{b}/daq_bridge/daq_bridge", *bridge_cfg, *auth_args, "--lcm-url", url])
        start("controller", [f"{b}/controller/controller", "--config", f"{src}/tests/daq_bridge/vcan_loop.ini",
                             *auth_args, "--lcm-url", url])
        # Time for both to subscribe.
        time.sleep(1.0)
        mark("loop_start")
        start("board_emulator", [f"{b}/board_emulator/board_emulator", *bridge_cfg,
                                 "--plant-config", f"{src}/config/actuators/apa230l.ini",
                                 "--plant-config", f"{src}/tests/daq_bridge/vcan_stage.ini"])
        # The loop phase: loop_s of time and as many setpoints the controller drove (Enable 1).
        time.sleep(args.loop_s)
        wait_frames("loop_setpoints", result["phases"]["loop_start"], SETPOINT_ID, int(0.9 * args.loop_s * RATE_HZ),
                    enabled=True)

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
                state["sensor_values"].append(s.position_m[0])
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

        def learn_run_nonce(what):
            """The bridge's run nonce, from one PEA_SENSOR sample (then unsubscribed: decoding
            every sample in Python loads the VM)."""
            got = threading.Event()

            def grab(ch, data):
                run_nonce[0] = sensor_t.decode(data).run_nonce
                got.set()
            sub = lc.subscribe("PEA_SENSOR", grab)
            result["seen"][what] = got.wait(5)
            lc.unsubscribe(sub)

        learn_run_nonce("run_nonce")

        # kill: the controller dies without a word.
        mark("kill")
        stop("controller", signal.SIGKILL)
        result["seen"]["safe_reached"] = wait_for(
            "safe", lambda s: ("daq_bridge", "safe_reached") in s["events"], 30)
        mark("safe_reached")

        # commands: this script is the controller now; explicit re-arm.
        threading.Thread(target=commander, daemon=True).start()
        hold(10.0, 0.3)
        mark("arm_request")
        ack = arm(42, "arm_ack")
        mark("armed")
        hold(10.0, 0.3)
        # auth: forged commands at 100 V while the signed 10 V ones keep coming.
        other_key = os.urandom(32)
        forged = {"unsigned": 0, "other_key": 0, "replayed": 0}
        t_end = time.monotonic() + 5
        while len(sent_log) < 60 and time.monotonic() < t_end:
            time.sleep(0.05)
        mark("auth_start")
        fseq = 10 ** 9
        for i in range(100):
            lc.publish("PEA_COMMAND", encode_command(100.0, fseq, ep=2 ** 62))        # no MAC
            forged["unsigned"] += 1
            lc.publish("PEA_COMMAND", sign(other_key, "PEA_COMMAND",
                                           encode_command(100.0, fseq + 1, ep=2 ** 62)))  # another key
            forged["other_key"] += 1
            with publish_lock:
                replay = sent_log[-min(60, len(sent_log))]
            lc.publish("PEA_COMMAND", replay)                                             # a replay
            forged["replayed"] += 1
            # The signed 10 V go on from this loop too: a loaded VM may not schedule the
            # commander thread within the bridge's command timeout while this one floods.
            publish_command(10.0)
            fseq += 2
            time.sleep(0.003)
        hold(10.0, 0.3)
        mark("auth_end")
        result["forged"] = forged
        for v in (10.0, 50.0, 1.0e6, 120.0, -20.0, 30.0):
            hold(v, 0.4)
        mark("nan")
        hold(float("nan"), 0.05)
        hold(100.0, 0.4)   # after the fault: must not reach the bus
        current["V"] = None
        result["seen"]["fault"] = wait_for(
            "fault", lambda s: ("daq_bridge", "non_finite_command") in s["events"], 3)
        mark("commands_end")

        # bridge_kill: re-armed at 60 V, then daq_bridge dies without a word. Each step
        # waits for what the next needs (a loaded VM stalls for seconds), judged by
        # check_vcan.py bridge_kill.
        hold(0.0, 0.8)     # the fault's ramp ends at safe_V: arming needs it there
        arm(60, "rearm_after_fault")
        hold(60.0, 0.3)
        result["seen"]["amp_60V_before_kill"] = wait_for(
            "amp_60V_before_kill", lambda s: s["status"] is not None and s["status"].amplifier_V > 55.0, 10)
        hold(60.0, 0.2)    # AMP_STATUS frames at 60 V just before the kill
        mark("bridge_kill")
        stop("daq_bridge", signal.SIGKILL)
        # The board's own watchdog ([emulator] watchdog_timeout_s + 60 V / ramp): wait
        # until candump shows the amplifier at 0 V, then 0.3 s of it (the fault bits).
        result["seen"]["amp_safe_after_kill"] = wait_amp(lambda v: v <= 0.5, result["phases"]["bridge_kill"], 15)
        time.sleep(0.3)
        mark("bridge_restart")
        # As on a rig: auto_arm off (the default); commands at 60 V keep coming.
        with lock:
            state["status"] = None
        start("daq_bridge", [f"{b}/daq_bridge/daq_bridge", *bridge_cfg, "--config",
                             f"{src}/tests/daq_bridge/vcan_rearm.ini", *auth_args, "--lcm-url", url])
        # Disarmed and sending (Enable 0 at safe_V) for a while before the re-arm.
        result["seen"]["restarted_disarmed"] = wait_for(
            "restarted_disarmed", lambda s: s["status"] is not None and s["status"].tx_frames >= 100, 15)
        hold(60.0, 0.5)
        learn_run_nonce("run_nonce_after_restart")  # a new bridge process: a new run
        mark("rearm_request")
        with lock:
            state["ack"] = None
        arm(80, "rearm_after_restart")
        mark("rearmed")
        result["seen"]["amp_60V_after_rearm"] = wait_for(
            "amp_60V_after_rearm", lambda s: s["status"] is not None and s["status"].amplifier_V > 55.0, 10)
        hold(60.0, 0.2)
        mark("bridge_kill_end")

        # params: ./hil param against the re-armed bridge, signed with the rig's key: a
        # looser max_V refused, a tighter one applied and clamping the next commands.
        mark("params")
        result["params"] = [param_tool("list", "daq_bridge"), param_tool("get", "daq_bridge", "max_V")]
        result["params"] += [param_tool("set", "daq_bridge", "max_V", "1000"),
                             param_tool("set", "daq_bridge", "max_V", "25")]
        hold(40.0, 0.6)
        mark("params_end")
        # ./hil param signed as the tool (source 5) with a newer session than this script's
        # requests: later ones from here start a session of their own, as a restarted tool.
        param_epoch[0], param_seq[0] = time.time_ns() // 1000, 0

        # second: another commander with the key (a signing session of its own) joins the
        # armed bridge at 60 V while this one goes on: the bridge tells it (second_sender),
        # goes to safe and refuses arming from then on (docs/faults.md, 17.5).
        mark("second_start")
        with lock:
            n_safe = state["events"].count(("daq_bridge", "safe_reached"))

        def second_commander():
            for s2 in range(100):
                lc.publish("PEA_COMMAND", sign(key, "PEA_COMMAND", encode_command(60.0, s2, ep=epoch + 1)))
                time.sleep(0.004)
        th2 = threading.Thread(target=second_commander, daemon=True)
        th2.start()
        result["seen"]["second_sender"] = wait_for(
            "second_sender", lambda s: ("daq_bridge", "second_sender") in s["events"], 3)
        th2.join()
        # The bridge goes to safe (its ramp's pace is the VM's): the stage waits for that,
        # then holds, the first commander going on, no longer obeyed.
        result["seen"]["safe_after_second"] = wait_for(
            "safe_after_second", lambda s: s["events"].count(("daq_bridge", "safe_reached")) > n_safe, 30)
        hold(60.0, 0.5)
        mark("second_arm")
        arm(90, "arm_after_second")
        current["V"] = None
        mark("second_end")

        # inject: the emulated boards go quiet; frames from cansend only.
        stop("board_emulator")
        time.sleep(0.3)
        lc.subscribe("PEA_SENSOR", on_sensor)
        mark("inject_sample")
        subprocess.run(["cansend", "vcan0", "110##115CD5B07D2040000"], check=True)  # FD+BRS: 0.123456789 m, counter 1234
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
        os.unlink(key_file)
    print(f"vcan_scenario: done in {result['mode']} mode; results in {out}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
