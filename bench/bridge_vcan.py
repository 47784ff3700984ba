#!/usr/bin/env python3
"""bench_bridge_vcan: daq_bridge against candump on vcan, each pair in the same run
(issue 11). One VM boot (tests/vcan/run_in_vcan.sh; a netns where the kernel has
vcan). Inside, logger, daq_bridge and `candump -L` listen on vcan0 while this script
injects SAMPLE frames from a raw CAN socket:

  burst    --burst frames as fast as the socket takes them: frames/s that candump
           received (its kernel timestamps) and that daq_bridge turned into PEA_SENSOR
           (the logger's receive times), over the same burst; frames each one lost
  latency  --paced frames at --paced-rate-Hz: from the injector's wall clock just
           before send() to candump's kernel receive timestamp (the floor: the kernel's
           path alone), and to the logger's receive time of the bridge's PEA_SENSOR
           (CAN socket, bridge, LCM udpm, logger); p50 and p99 of each and the ratios

Frames are matched by their 16-bit Counter and Displacement (k nm), so the bridge's
sample extension and gaps do not matter. Prints the figures and "summary:" lines
(bench/run_all.py reads them).

usage: bridge_vcan.py --build BUILD [--burst N] [--paced N] [--paced-rate-Hz R]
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

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * (len(v) - 1) + 0.5))]


def inside(args):
    """In the VM (or netns): run the processes, inject, record into args.out."""
    b = args.build
    url = args.lcm_url
    procs = []
    # candump and the logger write to the VM's tmpfs: a 9p share costs a VM exit per
    # write and would make them drop frames; copied to args.out at the end.
    out = tempfile.mkdtemp(prefix="bench-bridge-", dir=os.environ.get("TMPDIR", "/tmp"))
    cfg = ["--config", f"{SRC}/config/can/bridge.ini", "--interface", "vcan0"]
    dump = open(os.path.join(out, "can.log"), "w")
    procs.append(subprocess.Popen(["candump", "-L", "vcan0,110:7FF"], stdout=dump, stderr=subprocess.DEVNULL))
    procs.append(subprocess.Popen([f"{b}/logger/logger", "-o", os.path.join(out, "run.lcmlog"), "--lcm-url", url],
                                  stdout=subprocess.DEVNULL, stderr=open(os.path.join(out, "logger.stderr"), "w")))
    procs.append(subprocess.Popen([f"{b}/daq_bridge/daq_bridge", *cfg, "--lcm-url", url],
                                  stdout=subprocess.DEVNULL, stderr=open(os.path.join(out, "bridge.stderr"), "w")))
    log = os.path.join(out, "run.lcmlog")
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and not (os.path.exists(log) and os.path.getsize(log) > 0):
        time.sleep(0.1)
    time.sleep(1.0)
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    s.bind(("vcan0",))

    def frame(k):
        # SAMPLE 0x110: Displacement = k nm (0|32), Counter = k mod 65536 (32|16), Status 0.
        return struct.pack("<IB3xiHBB", 0x110, 8, k, k & 0xFFFF, 0, 0)

    sent = {}
    frames = [frame(k) for k in range(1, args.burst + 1)]
    t0 = time.time()
    for f in frames:
        s.send(f)
    t1 = time.time()
    sent["burst"] = {"first": 1, "n": args.burst, "t0": t0, "t1": t1}
    time.sleep(1.0)
    period = 1.0 / args.paced_rate_Hz
    send_t = []
    k0 = args.burst + 1
    next_t = time.monotonic()
    for k in range(k0, k0 + args.paced):
        f = frame(k)
        next_t += period
        while time.monotonic() < next_t:
            pass
        send_t.append(time.time())
        s.send(f)
    sent["paced"] = {"first": k0, "n": args.paced, "send_t": send_t}
    time.sleep(1.0)
    for p in reversed(procs):
        p.terminate()
        p.wait(timeout=10)
    json.dump(sent, open(os.path.join(args.out, "sent.json"), "w"))
    for name in ("can.log", "run.lcmlog", "logger.stderr", "bridge.stderr"):
        shutil.copy(os.path.join(out, name), os.path.join(args.out, name))
    return 0


def analyse(args):
    sys.path.insert(0, os.path.join(args.build, "python"))
    import lcm
    from pea import sensor_t
    sent = json.load(open(os.path.join(args.out, "sent.json")))
    cand = {}   # k -> kernel receive time (candump -L)
    for line in open(os.path.join(args.out, "can.log")):
        parts = line.split()
        if len(parts) == 3 and parts[2].startswith("110#"):
            data = bytes.fromhex(parts[2][4:])
            cand.setdefault(struct.unpack("<i", data[:4])[0], float(parts[0].strip("()")))
    bridge = {}  # k -> logger receive time of the bridge's PEA_SENSOR
    for ev in lcm.EventLog(os.path.join(args.out, "run.lcmlog"), "r"):
        if ev.channel == "PEA_SENSOR":
            m = sensor_t.decode(ev.data)
            bridge.setdefault(round(m.position_m * 1e9), ev.timestamp * 1e-6)
    mode = open(os.path.join(args.out, "mode")).read().strip() if os.path.exists(
        os.path.join(args.out, "mode")) else "?"
    bu = sent["burst"]
    ks = range(bu["first"], bu["first"] + bu["n"])

    def rate(times):
        t = sorted(times)
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else float("nan")

    c_t = [cand[k] for k in ks if k in cand]
    b_t = [bridge[k] for k in ks if k in bridge]
    inj = bu["n"] / (bu["t1"] - bu["t0"])
    c_rate, b_rate = rate(c_t), rate(b_t)
    print(f"bridge_vcan ({mode}): burst of {bu['n']} SAMPLE frames injected at {inj:,.0f} frames/s")
    print(f"  candump   received {len(c_t):6d} ({bu['n'] - len(c_t)} lost) at {c_rate:,.0f} frames/s")
    print(f"  daq_bridge -> LCM  {len(b_t):6d} ({bu['n'] - len(b_t)} lost) at {b_rate:,.0f} frames/s "
          f"= {b_rate / c_rate:.2f}x candump")
    pa = sent["paced"]
    lat_c, lat_b = [], []
    for i, t_send in enumerate(pa["send_t"]):
        k = pa["first"] + i
        if k in cand:
            lat_c.append(1e6 * (cand[k] - t_send))
        if k in bridge:
            lat_b.append(1e6 * (bridge[k] - t_send))
    if not lat_c or not lat_b:
        print("bridge_vcan: no paced frames matched", file=sys.stderr)
        return 1
    c50, c99, b50, b99 = pct(lat_c, 0.5), pct(lat_c, 0.99), pct(lat_b, 0.5), pct(lat_b, 0.99)
    print(f"latency from send() over {pa['n']} frames at {args.paced_rate_Hz:g} Hz "
          f"(candump {len(lat_c)}, bridge {len(lat_b)} matched):")
    print(f"  candump kernel timestamp          p50 {c50:8.1f} us  p99 {c99:8.1f} us")
    print(f"  daq_bridge PEA_SENSOR at logger   p50 {b50:8.1f} us  p99 {b99:8.1f} us  "
          f"= {b50 / c50:.1f}x / {b99 / c99:.1f}x candump")
    print(f"summary: bridge frames/s / candump, vcan burst ({mode}) | {b_rate:,.0f} / {c_rate:,.0f} frames/s = "
          f"{b_rate / c_rate:.2f}x, {bu['n'] - len(b_t)} of {bu['n']} lost | |")
    print(f"summary: CAN -> LCM latency p50 / p99 ({mode}) | {b50:.0f} / {b99:.0f} us (candump {c50:.0f} / "
          f"{c99:.0f} us = {b50 / c50:.0f}x / {b99 / c99:.0f}x) | |")
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--burst", type=int, default=20000)
    ap.add_argument("--paced", type=int, default=2000)
    ap.add_argument("--paced-rate-Hz", type=float, default=500.0)
    ap.add_argument("--lcm-url", default="udpm://239.255.76.67:24129?ttl=0")
    ap.add_argument("--out")
    ap.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    args.build = os.path.abspath(args.build)
    if args.inside:
        with open(os.path.join(args.out, "mode"), "w") as f:
            f.write(os.environ.get("PEA_VCAN_MODE", "?"))
        return inside(args)
    with tempfile.TemporaryDirectory(prefix="bench-bridge-vcan-", dir=os.path.join(args.build, "bench")) as out:
        args.out = out
        cmd = [f"{SRC}/tests/vcan/run_in_vcan.sh", sys.executable, os.path.abspath(__file__), "--inside",
               "--build", args.build, "--out", out, "--burst", str(args.burst), "--paced", str(args.paced),
               "--paced-rate-Hz", str(args.paced_rate_Hz), "--lcm-url", args.lcm_url]
        env = dict(os.environ, PEA_VCAN_RW_DIRS=out)
        rc = subprocess.run(cmd, cwd=out, env=env).returncode
        if rc == 77:
            print("bridge_vcan: SKIPPED (no vcan here; see above)")
            return 77
        if rc != 0:
            print(f"bridge_vcan: the VM run failed ({rc})", file=sys.stderr)
            return rc
        return analyse(args)


if __name__ == "__main__":
    sys.exit(main())
