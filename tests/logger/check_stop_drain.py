#!/usr/bin/env python3
"""SIGINT and SIGTERM while a fast publisher is still sending: the logger drains,
writes its final PEA_LOGGER_STATUS, closes and exits 0, and the log holds every
message sent before the signal. Over real udpm between real processes; the log
read back with the stock lcm.EventLog.

This process publishes PEA_SENSOR with seq 0, 1, 2, ... at --rate-hz for 1 s, then
10,000 as fast as it can (a backlog in the logger's socket buffer and queue), then
signals the logger and publishes on at --rate-hz:
  SIGINT, for 1 s more (less than the logger's drain limit, 3 s): the logger goes on
    recording until the network has been quiet for 0.3 s, so the log holds exactly
    every message published, before and after the signal;
  SIGTERM, on past the drain limit: the logger stops 3 s after the signal (no
    earlier: traffic never went quiet; not much later) while messages still come; the
    log holds PEA_SENSOR seq 0..L without a hole, with L at or after the last seq
    published before the signal.
Both: the log reads whole, starts with the metadata event and ends with the final
status, which counts per stream exactly what the log holds and no loss of its own;
the summary line counts the events in the log. The kernel's drop counter of the
logger's sockets, read while it runs, is 0: the flood is sized below the socket
buffer, so a drop is a loss the logger must not have."""
import argparse
import os
import shutil
import signal
import sys
import time

import lcm

import logger_testlib as t

DRAIN_MAX_S = 3.0   # logger_config_default's drain_max_s
DRAIN_QUIET_S = 0.3  # ... and drain_quiet_s
FLOOD = 10000        # sent at full speed just before the signal: below the ~13,000 small
                     # datagrams the logger's 16 MiB socket buffer holds


def case(args, check, lc, sig, after_s):
    what = signal.Signals(sig).name
    folder = os.path.join(args.out, "stop-drain")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, f"{what.lower()}.lcmlog")
    if os.path.exists(path):
        os.unlink(path)
    logger = t.Logger(args.build, path, args.port, "--status-period-s", "0.2")
    check(logger.wait_ready(lc), f"{what}: logger ready")
    pid = logger.proc.pid
    pub = t.Publisher(lc, args.rate_hz)
    pub.run(1.0)
    pub.flood(FLOOD)  # the signal comes with these still in the socket buffer and queue
    sent_before = pub.seq  # seq 0..sent_before-1 went out before the signal
    signalled_at = time.monotonic()
    logger.proc.send_signal(sig)
    state = {"exited_at": None, "drops": [], "bursts": 0, "last": (signalled_at, pub.seq), "stall": (0.0, 0)}

    def watch(p):
        """The exit time, the drop counter every 20 bursts while the logger runs, and
        the publisher's longest stall before the exit (with the seq it stopped at)."""
        now = time.monotonic()
        if state["exited_at"] is None and logger.proc.poll() is not None:
            state["exited_at"] = now
        if state["exited_at"] is None:
            if now - state["last"][0] > state["stall"][0]:
                state["stall"] = (now - state["last"][0], state["last"][1])
            state["last"] = (now, p.seq)
        state["bursts"] += 1
        if state["exited_at"] is None and state["bursts"] % 20 == 0:
            d = t.udp_drops(pid)
            if d is not None:
                state["drops"].append((now, d))
        # Once the logger is gone, 0.3 s more is enough to show it left traffic behind.
        return state["exited_at"] is not None and now - state["exited_at"] > 0.3

    pub.run(after_s, watch)
    published_until = time.monotonic()
    final_drops = t.udp_drops(pid) if logger.proc.poll() is None else None
    rc = logger.wait(timeout_s=DRAIN_MAX_S + 10)
    ended_at = state["exited_at"] or time.monotonic()
    cut_off = after_s > DRAIN_MAX_S
    if cut_off:
        # Past the drain limit the logger stops reading while the publisher goes on: what the
        # kernel drops then was published after the stop, which the log must not hold anyway
        # (a drop before it would be a hole in the seqs, checked below).
        before_limit = [d for at, d in state["drops"] if at < signalled_at + DRAIN_MAX_S - 0.1]
        drops = before_limit[-1] if before_limit else None
        judged = "before the drain limit"
    else:
        drops = final_drops if final_drops is not None else (state["drops"][-1][1] if state["drops"] else None)
        judged = "while it recorded"
    check(rc == 0 and drops == 0, f"{what}: logger exited {rc}; kernel drops on its sockets {judged}: {drops} "
          f"(must be 0: the flood fits the socket buffer)")

    took = ended_at - signalled_at
    if cut_off:
        check(state["exited_at"] is not None and DRAIN_MAX_S - 0.05 <= took <= DRAIN_MAX_S + 1.5,
              f"{what}: stopped {took:.2f} s after the signal while messages kept coming "
              f"(drain limit {DRAIN_MAX_S} s)")
    # A loaded machine can stall this publisher itself for DRAIN_QUIET_S: the network
    # is then quiet and the logger rightly stops; it must hold everything sent before.
    stall_s, stall_seq = state["stall"]
    stalled = not cut_off and state["exited_at"] is not None and stall_s >= 0.9 * DRAIN_QUIET_S
    if stalled:
        print(f"     the publisher stalled {stall_s:.2f} s after seq {stall_seq - 1}: the logger stopped on the "
              f"quiet network {took:.2f} s after the signal", flush=True)
    elif not cut_off:
        check(state["exited_at"] is None and took - (published_until - signalled_at) <= DRAIN_QUIET_S + 1.5,
              f"{what}: still recording when the publisher stopped {published_until - signalled_at:.2f} s after "
              f"the signal; exited {took:.2f} s after it")

    events, accounted, torn = t.read_events(path)
    check(torn == 0 and accounted == os.path.getsize(path) and events and events[0].channel == "PEA_LOG_METADATA",
          f"{what}: the log reads whole ({len(events)} events) and starts with the metadata event")
    if not events:
        return
    streams = t.seqs_by_stream(events)
    status = t.last_status(events)
    check(status is not None and events[-1].channel == "PEA_LOGGER_STATUS"
          and t.seq_of(events[-1].data) == (status.seq, 4),
          f"{what}: the final PEA_LOGGER_STATUS is the last event")
    if status is None:
        return
    sensor = streams.get(("PEA_SENSOR", 1), [])
    sent = pub.sent_seqs()
    last = sensor[-1] if sensor else -1
    holes = (last + 1) - len(set(sensor))
    before = [s for s in sent if s < sent_before]
    missing_before = len(set(before) - set(sensor))
    ordered = sensor == sorted(set(sensor)) and set(sensor) <= set(sent)
    check(ordered and missing_before == 0 and holes == 0,
          f"{what}: every one of the {len(before)} messages sent before the signal is in the log, once: "
          f"PEA_SENSOR seq 0..{last} without a hole ({len(sensor)} logged, {missing_before} missing)")
    if cut_off:
        check(last < pub.seq - 1, f"{what}: messages published after the stop are not in the log "
              f"(the last logged is seq {last}, the publisher went on to {pub.seq - 1})")
    elif stalled:
        before_stall = [q for q in sent if q < stall_seq]
        check(ordered and set(before_stall) <= set(sensor) and holes == 0,
              f"{what}: the log holds every one of the {len(before_stall)} messages published before the "
              f"publisher's stall, without a hole ({len(sensor)} logged)")
    else:
        check(ordered and sensor == sent, f"{what}: the log holds exactly the {len(sent)} messages published, "
              f"{len(sensor)} logged")
    reported = {(c, s): (r, g) for c, s, r, g in
                zip(status.channel, status.stream_source_id, status.received, status.gaps)}
    miscounted = [f"{key}: status {reported.get(key)}, log ({len(seqs)}, {seqs[-1] - seqs[0] + 1 - len(set(seqs))})"
                  for key, seqs in sorted(streams.items()) if key != ("PEA_LOGGER_STATUS", 4)
                  and reported.get(key) != (len(seqs), seqs[-1] - seqs[0] + 1 - len(set(seqs)))]
    check(not miscounted, f"{what}: the final status counts per stream exactly what the log holds "
          f"(PEA_SENSOR: received {reported.get(('PEA_SENSOR', 1))})" + (": " + "; ".join(miscounted) if miscounted else ""))
    own = {k: getattr(status, k) for k in ("queue_dropped", "too_large_dropped", "write_lost")}
    check(not any(own.values()) and status.file_part == 0 and status.file_name == path,
          f"{what}: the final status: no loss of its own {own}, names the file")
    s = t.summary(logger.stderr)
    check(s is not None and s[0] == len(events) and s[2] == 1 and s[6] == 0,
          f"{what}: summary counts {s[0] if s else '-'} events = {len(events)} in the log, "
          f"{s[6] if s else '-'} dropped")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--rate-hz", type=float, default=40000)
    args = ap.parse_args()
    check = t.Checks()
    lc = lcm.LCM(t.url(args.port))
    case(args, check, lc, signal.SIGINT, 1.0)
    case(args, check, lc, signal.SIGTERM, DRAIN_MAX_S + 1.5)
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
