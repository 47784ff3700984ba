#!/usr/bin/env python3
"""bench_bridge_vcan: daq_bridge against candump on vcan, each pair in the same run
(issue 11). One VM boot (tests/vcan/run_in_vcan.sh; a netns where the kernel has
vcan). Inside, daq_bridge and `candump -L` listen on vcan0, and bench_bridge_sink
(bench/bridge_sink.c) on the LCM group, while this script injects SAMPLE frames from
a raw CAN socket:

  burst    --burst frames as fast as the socket takes them: frames/s that candump
           received (its kernel timestamps) and that daq_bridge turned into PEA_SENSOR
           (the sink's kernel receive times), over the same burst; frames each one
           lost, and where the bridge's were lost: on its CAN socket (SO_RXQ_OVFL,
           gaps in the sample index) or on the way to the sink (PEA_SENSOR seq gaps)
  latency  --paced frames at --paced-rate-Hz, twice: the injector sleeping between
           frames ("idle"), then busy-waiting ("loaded": one of the VM's two vCPUs
           taken by the injector, as in the first version of this bench). From the
           injector's wall clock just before send() to
             candump   the kernel receive timestamp of candump's socket (the floor:
                       the kernel's path alone, no process has run yet);
             bridge    the kernel receive timestamp, at the sink's UDP socket, of the
                       bridge's PEA_SENSOR. So this is CAN socket -> daq_bridge
                       wakes, reads, encodes -> lcm_publish -> loopback. The sink
                       sleeps until the end and only then reads what the kernel
                       queued with its arrival times: the measuring side takes no
                       CPU from the measured ones (the logger this bench used first
                       took more CPU per frame than the bridge: 0.7 ms per frame in
                       TCG, three threads);
             relay     the same for bench_bridge_relay (bench/bridge_relay.c): a
                       process that does nothing but read() a frame and sendto() it
                       as an LCM datagram: the floor of any process that must be
                       woken, here, to forward a frame (how much of the bridge's gap
                       to candump is the VM's scheduling rather than the bridge).
                       It runs in the paced phases only, and sends to the next port
                       up (the sink listens there too): the bridge never receives it;
           split at the bridge's own kernel CAN receive timestamp (PEA_SENSOR.utime):
           send -> bridge socket (the same kernel path as candump's) and bridge
           socket -> PEA_SENSOR on the wire (the bridge process itself).

Three rigs, one after the other in the same VM boot, each with its own candump, sink
and relay, the same measurements (the loaded injector for pea.dbc only):

  pea      config/can/bridge.ini: pea.dbc's SAMPLE 0x110, Displacement k nm
  dbc      + tests/daq_bridge/dbc/motorola_12bit.ini, a mapped foreign DBC: AI_DATA
           0x510, Position (16 bits Motorola, 0.01 um, offset -100 um) raw k, a 4-bit
           rolling Counter; the frames encoded here with cantools from the DBC
  canopen  + config/canopen/bridge_canopen.ini (SYNC loop at 1 kHz) + bench/canopen_vcan.ini:
           daq_bridge as CANopen master of board_emulator's two CiA 401 modules (it
           configures them by SDO, then SYNCs; the modules answer each SYNC with a TPDO
           at 0 V, raw 0); injected: TPDO1 of node 3, 0x183, INT16 k (CiA 401 0x6401)

Frames are matched by their data bytes (candump, relay) and by the position the bridge
published (PEA_SENSOR: k x the rig's scale), so the bridge's sample extension and gaps
do not matter; each rig starts when the bridge's own first frame is on the bus
(SETPOINT, or SYNC for CANopen). The sink's buffer (64 MiB, SO_RCVBUFFORCE as root) holds
the whole run; the bridge's CAN socket buffer is its own (daq_bridge
--can-rx-buffer-bytes, SO_RCVBUFFORCE as root, else capped by net.core.rmem_max) and
reported from its bridge_start event. CPU seconds of each process (and thread) over the run come
from /proc. Prints the figures and "summary:" lines (bench/run_all.py reads them).

Targets (this bench's, not the issue's): no frame lost that candump received, and
CAN -> LCM latency p50 at most 2x candump's, idle injector.

usage: bridge_vcan.py --build BUILD [--burst N] [--paced N] [--paced-rate-Hz R] [--rig pea|dbc|canopen]
(BUILD/python must hold the generated pea package.)"""
import argparse
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time

RELAY_CHANNEL = "BENCH_BRIDGE_RELAY"

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
P50_TARGET_RATIO = 2.0


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * (len(v) - 1) + 0.5))]


def cpu_s(pid):
    """{thread name/tid: CPU seconds} of a process, from /proc (utime + stime)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                s = f.read()
            name = s[s.index("(") + 1:s.rindex(")")]
            fields = s[s.rindex(")") + 2:].split()
            out[f"{name}/{tid}"] = (int(fields[11]) + int(fields[12])) / tick
    except (FileNotFoundError, ProcessLookupError):
        pass
    return out


def sysctl(name, value=None):
    path = "/proc/sys/" + name.replace(".", "/")
    try:
        if value is not None:
            with open(path, "w") as f:
                f.write(str(value))
        with open(path) as f:
            return int(f.read().split()[0])
    except OSError:
        return -1


# Each rig: the bridge's extra INIs, the SAMPLE frame's ID, the ID of the bridge's own
# first frame (ready), the position of frame k as a + b k [m], and the paced phases.
RIGS = {
    "pea": {"configs": [], "sample_id": 0x110, "ready_id": 0x100, "a_m": 0.0, "b_m": 1e-9,
            "phases": ("idle", "loaded"), "label": ""},
    "dbc": {"configs": ["tests/daq_bridge/dbc/motorola_12bit.ini"], "sample_id": 0x510, "ready_id": 0x500,
            "a_m": -100e-6, "b_m": 0.01e-6, "phases": ("idle",), "label": "mapped DBC motorola_12bit.dbc, "},
    "canopen": {"configs": ["config/canopen/bridge_canopen.ini", "bench/canopen_vcan.ini"], "sample_id": 0x183,
                "ready_id": 0x080, "a_m": 0.0, "b_m": 1e-8, "phases": ("idle",), "device": True,
                "label": "CANopen TPDO, "},
}


def rig_frames(rig, n):
    """The data bytes of SAMPLE frames k = 1..n (k also indexes the paced phases)."""
    ks = range(1, n + 1)
    if rig == "pea":
        # Displacement = k nm (0|32), Counter = k mod 65536 (32|16), Status 0.
        return [struct.pack("<iHBB", k, k & 0xFFFF, 0, 0) for k in ks]
    if rig == "canopen":
        return [struct.pack("<h", k) for k in ks]   # CiA 401 0x6401 INT16, little-endian
    import cantools   # the vendor DBC, encoded by cantools (not the bridge's packer)
    db = cantools.database.load_file(os.path.join(SRC, "tests/daq_bridge/dbc/motorola_12bit.dbc"))
    msg = db.get_message_by_name("AI_DATA")
    out = []
    for k in ks:
        data = msg.encode({"Position": k * 0.01 - 100.0, "Counter": k % 16, "Flags": 0}, scaling=True)
        pos_m = 1e-6 * msg.decode(data)["Position"]   # sample_gain_m = 1e-6 (motorola_12bit.ini)
        if abs(pos_m - (RIGS[rig]["a_m"] + RIGS[rig]["b_m"] * k)) > 1e-12:
            raise SystemExit(f"bridge_vcan: AI_DATA frame {k} decodes to {pos_m} m, not a + b k")
        out.append(bytes(data))
    return out


def wait_frame(can_id, timeout_s):
    """True once a frame of can_id is on vcan0 (the bridge has started its loop)."""
    r = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    r.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, struct.pack("=II", can_id, 0x7FF))
    r.bind(("vcan0",))
    r.settimeout(timeout_s)
    try:
        r.recv(16)
        return True
    except socket.timeout:
        return False
    finally:
        r.close()


def inside_rig(args, rig, frames, out, procs, info, host, port):
    """One rig in the VM: candump, sink, [board_emulator,] daq_bridge, [relay]; the burst
    and the paced phases; records rig-prefixed files in out."""
    b, url, spec = args.build, args.lcm_url, RIGS[rig]
    cfg = ["--config", f"{SRC}/config/can/bridge.ini"]
    for c in spec["configs"]:
        cfg += ["--config", f"{SRC}/{c}"]
    cfg += ["--interface", "vcan0"]
    sid = spec["sample_id"]
    dump = open(os.path.join(out, f"{rig}.can.log"), "w")
    procs["candump"] = subprocess.Popen(["candump", "-L", f"vcan0,{sid:03X}:7FF"], stdout=dump,
                                        stderr=subprocess.DEVNULL)
    sink_out = os.path.join(out, f"{rig}.sink.txt")
    procs["sink"] = subprocess.Popen([args.sink, sink_out, host, str(64 << 20), port, str(int(port) + 1)],
                                     stdout=subprocess.DEVNULL,
                                     stderr=open(os.path.join(out, f"{rig}.sink.stderr"), "w"))
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and not (os.path.exists(sink_out) and os.path.getsize(sink_out) > 0):
        time.sleep(0.1)
    if spec.get("device"):
        procs["board_emulator"] = subprocess.Popen(
            [f"{b}/board_emulator/board_emulator", *cfg, "--plant-config", f"{SRC}/config/actuators/apa230l.ini",
             "--plant-config", f"{SRC}/tests/daq_bridge/vcan_stage.ini"],
            stdout=subprocess.DEVNULL, stderr=open(os.path.join(out, f"{rig}.emulator.stderr"), "w"))
    # After the sink listens: the bridge's start event (receive buffer granted) is recorded.
    procs["daq_bridge"] = subprocess.Popen([f"{b}/daq_bridge/daq_bridge", *cfg, "--lcm-url", url, *args.bridge_args],
                                           stdout=subprocess.DEVNULL,
                                           stderr=open(os.path.join(out, f"{rig}.bridge.stderr"), "w"))
    # The bridge's first own frame: its start-up (cantools, python-canopen and the SDO
    # set-up take minutes in TCG) is over.
    if not wait_frame(spec["ready_id"], 900):
        print(f"bridge_vcan: {rig}: no frame {spec['ready_id']:03X} from daq_bridge in 900 s", file=sys.stderr)
        return False
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    s.bind(("vcan0",))

    def frame(k):
        d = frames[k - 1]
        return struct.pack("<IB3x8s", sid, len(d), d)

    def cpu_all():
        return {name: cpu_s(p.pid) for name, p in procs.items()}

    sent = {"cpu": {"start": cpu_all()}, "t_ready": time.time()}
    burst = [frame(k) for k in range(1, args.burst + 1)]
    t0 = time.time()
    for f in burst:
        s.send(f)
    t1 = time.time()
    sent["burst"] = {"first": 1, "n": args.burst, "t0": t0, "t1": t1}
    time.sleep(1.0)
    if args.relay:
        procs["relay"] = subprocess.Popen([args.relay, "vcan0", hex(sid), host, str(int(port) + 1), RELAY_CHANNEL],
                                          stdout=subprocess.DEVNULL,
                                          stderr=open(os.path.join(out, f"{rig}.relay.stderr"), "w"))
        time.sleep(1.5)
    sent["cpu"]["burst"] = cpu_all()
    period = 1.0 / args.paced_rate_Hz
    k0 = args.burst + 1
    for phase in spec["phases"]:
        send_t = []
        next_t = time.monotonic()
        for k in range(k0, k0 + args.paced):
            f = frame(k)
            next_t += period
            if phase == "idle":
                dt = next_t - time.monotonic()
                if dt > 0:
                    time.sleep(dt)
            else:
                while time.monotonic() < next_t:
                    pass
            send_t.append(time.time())
            s.send(f)
        sent[phase] = {"first": k0, "n": args.paced, "send_t": send_t}
        k0 += args.paced
        time.sleep(1.0)
        sent["cpu"][phase] = cpu_all()
    s.close()
    for name in [n for n in procs if n != "sink"] + ["sink"]:   # the sink last: it reads at its end
        procs[name].terminate()
        procs[name].wait(timeout=120)
    procs.clear()
    sent["info"] = info
    json.dump(sent, open(os.path.join(out, f"{rig}.sent.json"), "w"))
    return True


def inside(args):
    """In the VM (or netns): each rig in turn, recorded into args.out."""
    info = {"rmem_max_before": sysctl("net.core.rmem_max"), "rmem_default": sysctl("net.core.rmem_default")}
    if args.rmem_max_bytes > 0 and info["rmem_max_before"] < args.rmem_max_bytes:
        sysctl("net.core.rmem_max", args.rmem_max_bytes)
    info["rmem_max"] = sysctl("net.core.rmem_max")
    try:
        info["clocksource"] = open("/sys/devices/system/clocksource/clocksource0/current_clocksource").read().strip()
    except OSError:
        info["clocksource"] = "?"
    info["cpus"] = os.cpu_count()
    # candump and the sink write to the VM's tmpfs: a 9p share costs a VM exit per
    # write and would make them drop frames; copied to args.out after each rig.
    out = tempfile.mkdtemp(prefix="bench-bridge-", dir=os.environ.get("TMPDIR", "/tmp"))
    host, port = args.lcm_url[len("udpm://"):].split("?")[0].split(":")
    frames = json.load(open(os.path.join(args.out, "frames.json")))
    rc = 0
    for rig in args.rig:
        procs = {}
        try:
            ok = inside_rig(args, rig, [bytes.fromhex(h) for h in frames[rig]], out, procs, info, host, port)
        finally:
            for p in procs.values():
                p.kill()
                p.wait()
        rc = rc or (0 if ok else 1)
        for name in os.listdir(out):
            if name.startswith(rig + "."):
                shutil.copy(os.path.join(out, name), os.path.join(args.out, name))
                os.unlink(os.path.join(out, name))
    return rc


def cpu_delta(cpu, a, b_):
    """{process: (total CPU s, {thread: s})} between two snapshots."""
    out = {}
    for proc, threads in cpu[b_].items():
        d = {t: v - cpu[a].get(proc, {}).get(t, 0.0) for t, v in threads.items()}
        out[proc] = (sum(d.values()), d)
    return out


def analyse(args, rig):
    sys.path.insert(0, os.path.join(args.build, "python"))
    from pea import bridge_status_t, event_t, sensor_t
    spec = RIGS[rig]
    sent = json.load(open(os.path.join(args.out, f"{rig}.sent.json")))
    info = sent["info"]
    frames = json.load(open(os.path.join(args.out, "frames.json")))[rig]
    k_of = {h: k for k, h in enumerate(frames, start=1)}
    sid = f"{spec['sample_id']:03X}#"
    cand = {}   # k -> kernel receive time (candump -L)
    foreign = 0   # sample frames not injected (the CANopen modules' own TPDOs)
    for line in open(os.path.join(args.out, f"{rig}.can.log")):
        parts = line.split()
        if len(parts) == 3 and parts[2].startswith(sid):
            k = k_of.get(parts[2][len(sid):].lower())
            if k is None:
                foreign += 1
            else:
                cand.setdefault(k, float(parts[0].strip("()")))
    bridge = {}     # k -> sink (kernel) receive time of the bridge's PEA_SENSOR
    bridge_rx = {}  # k -> the bridge's kernel CAN receive time (PEA_SENSOR.utime)
    relay = {}      # k -> sink (kernel) receive time of the relay's datagram
    seqs, status, start_text = [], None, ""
    sink_dropped = {}
    for line in open(os.path.join(args.out, f"{rig}.sink.txt")):
        parts = line.split()
        if len(parts) == 3 and parts[0] == "dropped":
            sink_dropped[parts[1]] = int(parts[2])
        if len(parts) != 4:
            continue
        t_s, channel, data = int(parts[1]) * 1e-6, parts[2], bytes.fromhex(parts[3])
        if channel == RELAY_CHANNEL:
            k = k_of.get(data[:len(frames[0]) // 2].hex())   # the relay sends all 8 data bytes
            if k is not None:
                relay.setdefault(k, t_s)
        elif channel == "PEA_SENSOR":
            m = sensor_t.decode(data)
            x = (m.position_m[0] - spec["a_m"]) / spec["b_m"]
            k = round(x)
            if 1 <= k <= len(frames) and abs(x - k) < 1e-3:
                bridge.setdefault(k, t_s)
                bridge_rx.setdefault(k, m.utime * 1e-6)
            seqs.append(m.seq)
        elif channel == "PEA_BRIDGE_STATUS":
            status = bridge_status_t.decode(data)
        elif channel == "PEA_EVENT":
            e = event_t.decode(data)
            if e.code == "bridge_start":
                start_text = e.text
    mode = open(os.path.join(args.out, "mode")).read().strip() if os.path.exists(
        os.path.join(args.out, "mode")) else "?"
    bu = sent["burst"]
    ks = range(bu["first"], bu["first"] + bu["n"])

    def rate(times):
        t = sorted(times)
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else float("nan")

    phases = ("burst",) + tuple(spec["phases"])
    n_all = sum(sent[p]["n"] for p in phases)
    # Missing seqs, not steps in the sink's order: the VM's vcan reorders frames now and
    # then (per-CPU backlogs of netif_rx), and the bridge's messages follow its frames.
    seq_gaps = max(seqs) - min(seqs) + 1 - len(set(seqs)) if seqs else 0
    c_t = [cand[k] for k in ks if k in cand]
    b_t = [bridge[k] for k in ks if k in bridge]
    both = sum(1 for k in ks if k in cand and k in bridge)
    missed = len(c_t) - both   # frames candump got that never reached LCM from the bridge
    inj = bu["n"] / (bu["t1"] - bu["t0"])
    c_rate, b_rate = rate(c_t), rate(b_t)
    print(f"\nbridge_vcan, rig {rig} ({mode}): {start_text}")
    print(f"  {info.get('cpus', '?')} vCPUs, clocksource {info.get('clocksource', '?')}; net.core.rmem_max "
          f"{info['rmem_max']} (was {info['rmem_max_before']}), rmem_default {info['rmem_default']}")
    print(f"burst of {bu['n']} SAMPLE frames (0x{spec['sample_id']:03X}) injected at {inj:,.0f} frames/s"
          + (f"; {foreign} of the modules' own TPDOs beside them" if foreign else ""))
    print(f"  candump   received {len(c_t):6d} ({bu['n'] - len(c_t)} lost) at {c_rate:,.0f} frames/s")
    print(f"  daq_bridge -> LCM  {len(b_t):6d} ({bu['n'] - len(b_t)} lost, {missed} of them received by candump) "
          f"at {b_rate:,.0f} frames/s = {b_rate / c_rate:.2f}x candump")
    if status is not None:
        print(f"  where, over the whole run ({n_all} frames): bridge CAN socket overflows (SO_RXQ_OVFL) "
              f"{status.rx_overflows}, sample-index gaps {status.sample_gaps}; PEA_SENSOR seqs missing at the "
              f"sink {seq_gaps} (sink socket drops {sink_dropped}); frames the bridge received {status.rx_frames}")
    cpu = sent["cpu"]
    steps = [("start", "burst", "burst")] + [(a, p, f"{p} paced") for a, p in zip(phases, phases[1:])]
    for a, b_, what in steps:
        d = cpu_delta(cpu, a, b_)
        n = bu["n"] if what == "burst" else sent[b_]["n"]
        print(f"  CPU over the {what} phase, us per injected frame: " + ", ".join(
            f"{p} {1e6 * tot / n:.0f} ({', '.join(f'{t.split(chr(47))[0]} {1e6 * v / n:.0f}' for t, v in th.items() if v > 0)})"
            for p, (tot, th) in d.items()))
    results = {}
    for phase in spec["phases"]:
        pa = sent[phase]
        lat_c, lat_b, lat_in, lat_proc, lat_r = [], [], [], [], []
        for i, t_send in enumerate(pa["send_t"]):
            k = pa["first"] + i
            if k in cand:
                lat_c.append(1e6 * (cand[k] - t_send))
            if k in relay:
                lat_r.append(1e6 * (relay[k] - t_send))
            if k in bridge:
                lat_b.append(1e6 * (bridge[k] - t_send))
                lat_in.append(1e6 * (bridge_rx[k] - t_send))
                lat_proc.append(1e6 * (bridge[k] - bridge_rx[k]))
        if not lat_c or not lat_b:
            print(f"bridge_vcan: no paced frames matched ({rig}, {phase})", file=sys.stderr)
            return 1
        c50, c99, b50, b99 = pct(lat_c, 0.5), pct(lat_c, 0.99), pct(lat_b, 0.5), pct(lat_b, 0.99)
        r50 = pct(lat_r, 0.5) if lat_r else None
        results[phase] = (c50, c99, b50, b99, r50)
        print(f"latency from send(), {phase} injector: {pa['n']} frames at {args.paced_rate_Hz:g} Hz "
              f"(candump {len(lat_c)}, bridge {len(lat_b)} matched):")
        print(f"  candump kernel timestamp              p50 {c50:8.1f} us  p99 {c99:8.1f} us")
        if lat_r:
            print(f"  relay datagram at sink (C floor)      p50 {pct(lat_r, 0.5):8.1f} us  p99 {pct(lat_r, 0.99):8.1f} us  "
                  f"({len(lat_r)} matched)")
        print(f"  daq_bridge PEA_SENSOR at sink         p50 {b50:8.1f} us  p99 {b99:8.1f} us  "
              f"= {b50 / c50:.1f}x / {b99 / c99:.1f}x candump")
        print(f"    send -> bridge CAN socket timestamp p50 {pct(lat_in, 0.5):8.1f} us  p99 {pct(lat_in, 0.99):8.1f} us")
        print(f"    bridge CAN socket -> PEA_SENSOR     p50 {pct(lat_proc, 0.5):8.1f} us  "
              f"p99 {pct(lat_proc, 0.99):8.1f} us  max {max(lat_proc):8.1f} us")
    lost = bu["n"] - len(b_t)
    label = spec["label"]
    print(f"summary: bridge frames/s / candump, {label}vcan burst ({mode}) | {b_rate:,.0f} / {c_rate:,.0f} frames/s = "
          f"{b_rate / c_rate:.2f}x, {lost} of {bu['n']} lost ({missed} that candump received) | "
          f"none lost that candump got | {'met' if missed == 0 else 'MISSED'}")
    for phase, what in (("idle", "idle injector"), ("loaded", "injector busy-waiting")):
        if phase not in results:
            continue
        c50, c99, b50, b99, r50 = results[phase]
        target = f"p50 <= {P50_TARGET_RATIO:g}x candump" if phase == "idle" else ""
        verdict = ("met" if b50 <= P50_TARGET_RATIO * c50 else "MISSED") if phase == "idle" else ""
        floor = f"; C relay {r50:.0f} us p50" if r50 is not None else ""
        print(f"summary: CAN -> LCM latency p50 / p99, {label}{what} ({mode}) | {b50:.0f} / {b99:.0f} us "
              f"(candump {c50:.0f} / {c99:.0f} us = {b50 / c50:.1f}x / {b99 / c99:.1f}x{floor}) | {target} | {verdict}")
    return 0


def build_helper(build, out, name):
    """BUILD/bench/bench_bridge_NAME, else bench/bridge_NAME.c compiled here (libc only)."""
    exe = os.path.join(build, "bench", f"bench_bridge_{name}")
    if os.path.exists(exe):
        return exe
    exe = os.path.join(out, f"bench_bridge_{name}")
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc and subprocess.run([cc, "-O2", "-o", exe, os.path.join(HERE, f"bridge_{name}.c")]).returncode == 0:
        return exe
    print(f"bridge_vcan: cannot build bench/bridge_{name}.c (no C compiler?)", file=sys.stderr)
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--burst", type=int, default=20000)
    ap.add_argument("--paced", type=int, default=2000)
    ap.add_argument("--paced-rate-Hz", type=float, default=500.0)
    ap.add_argument("--lcm-url", default="udpm://239.255.76.67:28529?ttl=0")
    ap.add_argument("--rmem-max-bytes", type=int, default=0,
                    help="raise the VM's net.core.rmem_max to this first (default 0: leave it)")
    ap.add_argument("--bridge-arg", dest="bridge_args", action="append", default=[],
                    help="extra daq_bridge argument (repeatable)")
    ap.add_argument("--no-relay", action="store_true", help="leave out the C relay floor")
    ap.add_argument("--rig", action="append", choices=list(RIGS),
                    help="the rigs to measure, in this order (default: all: pea dbc canopen)")
    ap.add_argument("--relay", help=argparse.SUPPRESS)
    ap.add_argument("--sink", help=argparse.SUPPRESS)
    ap.add_argument("--out")
    ap.add_argument("--keep", help="copy the run's files to this folder")
    ap.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    args.build = os.path.abspath(args.build)
    args.rig = args.rig or list(RIGS)
    if args.inside:
        with open(os.path.join(args.out, "mode"), "w") as f:
            f.write(os.environ.get("PEA_VCAN_MODE", "?"))
        return inside(args)
    os.makedirs(os.path.join(args.build, "bench"), exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bench-bridge-vcan-", dir=os.path.join(args.build, "bench")) as out:
        args.out = out
        sink = build_helper(args.build, out, "sink")
        if not sink:
            return 1
        relay = None if args.no_relay else build_helper(args.build, out, "relay")
        n = args.burst + 2 * args.paced
        json.dump({rig: [d.hex() for d in rig_frames(rig, n)] for rig in args.rig},
                  open(os.path.join(out, "frames.json"), "w"))
        cmd = [f"{SRC}/tests/vcan/run_in_vcan.sh", sys.executable, os.path.abspath(__file__), "--inside",
               "--build", args.build, "--out", out, "--burst", str(args.burst), "--paced", str(args.paced),
               "--paced-rate-Hz", str(args.paced_rate_Hz), "--lcm-url", args.lcm_url,
               "--rmem-max-bytes", str(args.rmem_max_bytes), f"--sink={sink}", *(f"--rig={r}" for r in args.rig)] + ([f"--relay={relay}"] if relay else []) + [f"--bridge-arg={a}" for a in args.bridge_args]
        # A VM boot for all rigs: the CANopen one's python-canopen set-up takes minutes in TCG.
        env = dict(os.environ, PEA_VCAN_RW_DIRS=out, PEA_VCAN_TIMEOUT=os.environ.get("PEA_VCAN_TIMEOUT", "2400"))
        rc = subprocess.run(cmd, cwd=out, env=env).returncode
        if args.keep:
            shutil.copytree(out, args.keep, dirs_exist_ok=True)
        if rc == 77:
            print("bridge_vcan: SKIPPED (no vcan here; see above)")
            return 77
        if rc != 0:
            print(f"bridge_vcan: the VM run failed ({rc})", file=sys.stderr)
            return rc
        rc = 0
        for rig in args.rig:
            rc = analyse(args, rig) or rc
        return rc


if __name__ == "__main__":
    sys.exit(main())
