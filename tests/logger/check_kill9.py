#!/usr/bin/env python3
"""kill -9 mid-run: the log reads cleanly to its tail, with the stock Python
lcm.EventLog and with lcm-logplayer, and loses at most about one flush interval.

How the loss is measured: a publisher sends PEA_SENSOR at --rate-hz with seq
0, 1, 2, ... and notes the monotonic time of each publish. SIGKILL goes to the
logger mid-stream at time T_kill. The log must hold seq 0..L without a hole (only
the tail may be missing), and the newest logged message must have been published no
earlier than T_kill - flush interval - a scheduling allowance (--slack-s; the
writer thread wakes every 1 ms, CI machines are noisy). The measured loss is
printed. A copy of the log cut in the middle of its last event shows what a torn
tail reads as: every whole event before it, and no error."""
import argparse
import os
import signal
import sys
import time

import lcm

import logger_testlib as t


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--logplayer", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--player-port", type=int, required=True)
    ap.add_argument("--flush-interval-s", type=float, default=0.2)
    ap.add_argument("--rate-hz", type=float, default=4000)
    ap.add_argument("--slack-s", type=float, default=0.3)
    args = ap.parse_args()
    check = t.Checks()
    path = os.path.join(args.out, "kill9.lcmlog")
    lc = lcm.LCM(t.url(args.port))
    logger = t.Logger(args.build, path, args.port, "--flush-interval-s", str(args.flush_interval_s))
    check(logger.wait_ready(lc), "logger ready")
    sent_at = []
    t0 = time.monotonic()
    kill_at = None
    seq = 0
    while True:
        now = time.monotonic()
        if kill_at is None and now - t0 >= 1.5:
            logger.proc.send_signal(signal.SIGKILL)
            kill_at = now
        if kill_at is not None and now - kill_at >= 0.2:
            break
        # Publish in bursts of 20 to reach the rate from Python.
        for _ in range(20):
            lc.publish("PEA_SENSOR", t.sensor(seq, 1, int(time.time() * 1e6)).encode())
            sent_at.append(time.monotonic())
            seq += 1
        delay = t0 + seq / args.rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    rc = logger.stop(timeout_s=5)
    check(rc == -signal.SIGKILL, f"logger died of SIGKILL ({rc})")
    try:
        events, accounted, torn = t.read_events(path)
        check(True, f"lcm.EventLog reads {len(events)} events, {accounted} bytes; torn tail {torn} bytes")
    except Exception as e:  # noqa: BLE001
        check(False, f"lcm.EventLog failed: {e}")
        return check.result()
    seqs = [t.seq_of(ev.data)[0] for ev in events if ev.channel == "PEA_SENSOR"]
    check(seqs == list(range(len(seqs))), f"PEA_SENSOR seq 0..{len(seqs) - 1} without a hole")
    if not seqs:
        return check.result()
    last = seqs[-1]
    sent_before_kill = sum(1 for s in sent_at if s <= kill_at)
    lost_s = kill_at - sent_at[last]
    bound = args.flush_interval_s + args.slack_s
    check(lost_s <= bound,
          f"loss: {sent_before_kill - 1 - last} messages published before the kill are not in the log, "
          f"the newest logged was published {lost_s * 1e3:.0f} ms before the kill "
          f"(flush interval {args.flush_interval_s * 1e3:.0f} ms, bound {bound * 1e3:.0f} ms)")
    rc, played = t.logplayer_count(args.logplayer, path, args.player_port)
    check(rc == 0 and played == len(events), f"lcm-logplayer plays {played} events, exit {rc}")
    # A torn tail: the same log cut 5 bytes into its last event.
    cut = os.path.join(args.out, "kill9-torn.lcmlog")
    with open(path, "rb") as f:
        data = f.read()
    last_len = t.EVENT_HEADER_BYTES + len(events[-1].channel) + len(events[-1].data)
    with open(cut, "wb") as f:
        f.write(data[:accounted - last_len + 5])
    cut_events, _, cut_torn = t.read_events(cut)
    check(len(cut_events) == len(events) - 1 and cut_torn == 5,
          f"torn copy: lcm.EventLog reads {len(cut_events)} whole events, stops before the 5 torn bytes")
    rc, played = t.logplayer_count(args.logplayer, cut, args.player_port)
    check(rc == 0 and played == len(events) - 1, f"torn copy: lcm-logplayer plays {played} events, exit {rc}")
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
