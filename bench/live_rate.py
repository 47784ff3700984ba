#!/usr/bin/env python3
"""./hil live at the loop's full rate: the demo's loop in real time at 10 kHz (plant_sim
--mode realtime, controller, logger: tools/run_loop.py), the Foxglove bridge
(tools/live.py) with no decimation, and one WebSocket client (the websockets package,
tests/tools/check_live.py's protocol client) subscribed to PEA_SENSOR,
PEA_CONTROLLER_STATUS, PEA_EVENT and PEA_PARAM. Prints, per channel, what the bridge
received, forwarded and counted lost before it (seq gaps: it fell behind), and what the
client got; the summary line: lost must be 0 and the client must get every forwarded
message. The loop's own late samples (plant_sim's count) are the floor of the same run:
a sample the loop missed is not the bridge's.
Usage: live_rate.py --build BUILD [--duration-s 3] [--lcm-url URL]"""
import argparse
import asyncio
import os
import re
import signal
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests", "tools"))
sys.path.insert(0, os.path.join(ROOT, "tests", "logger"))

SUMMARY = re.compile(r"live: (PEA_\w+): (\d+) received, (\d+) forwarded, (\d+) decimated \(every \d+\), "
                     r"(\d+) not wanted \(no client\), (\d+) lost before the bridge")


async def run(args, work):
    from check_live import connected, start_bridge
    key = os.path.join(work, "live.key")
    subprocess.run([os.path.join(ROOT, "tools", "keygen.sh"), key], check=True, stdout=subprocess.DEVNULL)
    cfg = os.path.join(work, "live_rate.ini")
    with open(cfg, "w") as f:
        f.write("[server]\nstatus_period_s = 0.5\n")
    rt = os.path.join(work, "realtime.ini")
    with open(rt, "w") as f:
        f.write(f"[run]\nmode = realtime\nduration_s = {args.duration_s}\n")
    ns = argparse.Namespace(python=sys.executable, tool=os.path.join(ROOT, "tools", "live.py"), url=args.lcm_url,
                            key=key)
    bridge, uri, line = await start_bridge(ns, cfg)
    if uri is None:
        print(f"live_rate: the bridge did not start: {line}", file=sys.stderr)
        return 1
    async with connected(uri) as c:
        await c.until(lambda: len(c.subs) >= 1, 30, "an advertised channel")
        loop = await asyncio.create_subprocess_exec(
            sys.executable, os.path.join(ROOT, "tools", "run_loop.py"), "--build", args.build,
            "--log", os.path.join(work, "live_rate.lcmlog"), "--config",
            os.path.join(ROOT, "config", "experiments", "seed000_pi_demo.ini"), "--config", rt,
            "--lcm-url", args.lcm_url, "--key-file", key, "--timeout-s", "300",
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        loop_out = (await loop.communicate())[0].decode()
        await asyncio.sleep(1.0)  # a bench, not a test: what is still in flight reaches the client
        got = {topic: len(msgs) for topic, msgs in c.got.items()}
    bridge.send_signal(signal.SIGTERM)
    bridge_out = (await bridge.communicate())[0].decode()
    late = re.search(r"plant_sim: (\d+) samples, (\d+) late", loop_out)
    rows, lost_total, short = [], 0, []
    for m in SUMMARY.finditer(bridge_out):
        ch, received, forwarded, lost = m.group(1), int(m.group(2)), int(m.group(3)), int(m.group(6))
        if ch not in ("PEA_SENSOR", "PEA_CONTROLLER_STATUS", "PEA_COMMAND", "PEA_REFERENCE", "PEA_TRUTH"):
            continue
        client = got.get(ch)
        rows.append(f"  {ch}: {received} received, {forwarded} forwarded, {lost} lost before the bridge"
                    + (f"; the client got {client}" if client is not None else ""))
        lost_total += lost
        if client is not None and client != forwarded:
            short.append(f"{ch} {client} of {forwarded}")
    print(f"loop: exit {loop.returncode}; " + (f"plant_sim {late.group(1)} samples, {late.group(2)} late (the "
                                               f"loop's own misses, same run)" if late else loop_out.strip()[-300:]))
    print("\n".join(rows))
    n = int(late.group(1)) if late else 0
    ok = loop.returncode == 0 and rows and lost_total == 0 and not short
    print(f"summary: ./hil live, 10 kHz real-time loop, 1 client, no decimation | {lost_total} messages lost "
          f"before the bridge over {len(rows)} channels of {n} samples, client got "
          f"{'every forwarded message' if not short else ', '.join(short)}; the loop's own late samples "
          f"{late.group(2) if late else '?'} | 0 lost, all forwarded received | {'met' if ok else 'MISSED'}")
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--duration-s", type=float, default=3.0)
    ap.add_argument("--lcm-url", default="udpm://239.255.76.67:27270?ttl=0")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as work:
        return asyncio.run(run(args, work))


if __name__ == "__main__":
    sys.exit(main())
