#!/usr/bin/env python3
"""Maximum zero-drop message rate of the pea-hil logger and of lcm-logger, in the
same run: at each rate, one logger then the other (never both at once: on 2 cores
they would compete for the CPU) records the udpm stream (same URL, same 4 MiB
socket receive buffer, same 100 ms flush interval) while bench_logger_publisher
sends PEA_SENSOR-sized messages (56-byte pea_sensor_t) at that rate for --seconds.
Each log is read back with lcm.EventLog and the messages counted; a rate is
zero-drop for a logger when its log holds every message sent. The rates climb
until both loggers have lost messages at one.

Prints one row per rate and, at the end, each logger's highest zero-drop rate and
the ratio ours / lcm-logger. A benchmark, not a test: figures depend on the machine."""
import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time

import lcm

CHANNEL = "BENCH_SENSOR"


def count(path):
    if not os.path.exists(path):
        return 0
    return sum(1 for ev in lcm.EventLog(path, "r") if ev.channel == CHANNEL)


def one_run(args, which, rate_hz, tmp):
    """(messages sent, rate achieved, messages in the log) of one logger at rate_hz."""
    url = f"udpm://239.255.76.67:{args.port}?ttl=0&recv_buf_size=4194304"
    path = os.path.join(tmp, f"{which}.lcmlog")
    if os.path.exists(path):
        os.remove(path)
    if which == "ours":
        cmd = [f"{args.build}/logger/logger", "-o", path, "--lcm-url", url, "--channels", CHANNEL,
               "--flush-interval-s", "0.1"]
    else:
        cmd = [args.lcm_logger, "-q", "-f", "-c", CHANNEL, "--flush-interval=100", "-l", url, path]
    proc = subprocess.Popen(cmd, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True)
    time.sleep(1.0)
    n = int(rate_hz * args.seconds)
    pub = subprocess.run([f"{args.build}/bench/bench_logger_publisher", url, CHANNEL, str(rate_hz), str(n)],
                         capture_output=True, text=True, check=True)
    achieved = float(pub.stdout.split()[1])
    time.sleep(args.settle_s)  # it has received and written everything it will
    # .venv/bin/lcm-logger is a Python wrapper around the lcm-logger binary: signal
    # the whole session, so that the binary itself drains and closes its log.
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    return n, achieved, count(path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--lcm-logger", default=os.path.join(os.path.dirname(sys.executable), "lcm-logger"))
    ap.add_argument("--port", type=int, default=7919)
    ap.add_argument("--seconds", type=float, default=2.0, help="publishing time per rate")
    ap.add_argument("--settle-s", type=float, default=2.0, help="wait after publishing, before SIGINT")
    ap.add_argument("--rates", default="2000,5000,10000,20000,40000,60000,80000,100000,120000,160000,200000,250000,320000")
    args = ap.parse_args()
    best = {"ours": 0, "lcm-logger": 0}
    print(f"{'rate [msg/s]':>12} {'achieved':>9} {'sent':>8} {'ours':>8} {'lcm-logger':>10}")
    with tempfile.TemporaryDirectory(prefix="pea-bench-logger-") as tmp:
        rates = [float(r) for r in args.rates.split(",")]
        for rate in rates:
            runs = {which: one_run(args, which, rate, tmp) for which in best}
            (n, achieved, a), (n_b, achieved_b, b) = runs["ours"], runs["lcm-logger"]
            print(f"{rate:12.0f} {min(achieved, achieved_b):9.0f} {n:8d} {a:8d} {b:10d}", flush=True)
            # The publisher may fall short of the nominal rate on a busy machine:
            # a logger is credited with the rate actually achieved in its own run.
            if a == n:
                best["ours"] = max(best["ours"], achieved)
            if b == n_b:
                best["lcm-logger"] = max(best["lcm-logger"], achieved_b)
            last = rate
            if a < n and b < n_b:
                break
    print(f"rates tried: {rates[0]:.0f}..{last:.0f} msg/s, each logger alone")
    ratio = best["ours"] / best["lcm-logger"] if best["lcm-logger"] else float("inf")
    print(f"max zero-drop rate: ours {best['ours']:.0f} msg/s, lcm-logger {best['lcm-logger']:.0f} msg/s, "
          f"ratio {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
