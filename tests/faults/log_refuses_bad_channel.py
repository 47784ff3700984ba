#!/usr/bin/env python3
"""Issue 17.1: one datagram must not make the rest of a log unreadable.

A real logger records a synthetic run (PEA_SENSOR and PEA_REFERENCE, N samples, over
real udpm) while raw udpm datagrams with an empty channel name (LC02 header, then a
NUL) are sent at it half way. Before the fix the logger wrote them as events of
channel length 0, where lcm.EventLog, lcm-logplayer and pea_metrics stop; pea_metrics
then computed its metrics on half the run and exited 0. Checked:

- the logger refuses each one: exit 0, its summary and its final PEA_LOGGER_STATUS
  (read from the log) count exactly the datagrams sent as refused, and a
  message_refused event is in the log;
- the log reads to its last byte with the stock lcm.EventLog, lcm-logplayer plays
  every event, pea_metrics pairs all N samples and exits 0;
- a log holding such an event (written here by hand, as the old logger did): the
  readers of ours say where it is torn and exit 2 (pea_metrics, export_log.py), and
  with --accept-torn warn and use the events before it (exit 0; pea_metrics: the
  samples before the tear);
- pea_metrics on a file that is not a log says "not an LCM event log", exit 2."""
import argparse
import json
import os
import struct
import subprocess
import sys
import time

import lcm

import logger_testlib as t

N = 2000            # samples of the synthetic run
BAD = 5             # empty-channel datagrams sent half way
SYNC = 0xEDA1DA01


def reference(k, utime):
    import pea
    m = pea.reference_t()
    m.utime, m.seq, m.source_id, m.sample_index = utime, k, 2, k
    m.n_positions, m.position_m, m.velocity_m_per_s = 1, [1e-6 * (k % 100)], [0.0]
    return m


def framing(raw):
    """[(offset, channel, data)] of the events of raw, walked with struct."""
    out, pos = [], 0
    while pos + 28 <= len(raw):
        sync, _, _, clen, dlen = struct.unpack_from(">IqqII", raw, pos)
        assert sync == SYNC, f"no sync word at byte {pos}"
        out.append((pos, raw[pos + 28:pos + 28 + clen].decode(), raw[pos + 28 + clen:pos + 28 + clen + dlen]))
        pos += 28 + clen + dlen
    return out


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    return p.returncode, p.stdout, p.stderr


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--logplayer", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--player-port", type=int, required=True)
    ap.add_argument("--export", required=True, help="tools/export_log.py")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    check = t.Checks()
    log = t.fresh_log(args.out, "refuses_bad_channel.lcmlog")
    lc = lcm.LCM(t.url(args.port))
    logger = t.Logger(args.build, log, args.port)
    check(logger.wait_ready(lc), "logger ready")
    send_raw = t.raw_sender(args.port)
    t0 = time.monotonic()
    for k in range(N):
        utime = int(time.time() * 1e6)
        lc.publish("PEA_SENSOR", t.sensor(k, 1, utime, k, 1e-6 * (k % 100) + 1e-9).encode())
        lc.publish("PEA_REFERENCE", reference(k, utime).encode())
        if k == N // 2:
            for i in range(BAD):
                send_raw(b"LC02" + struct.pack(">I", 1000 + i) + b"\0" + b"payload")
        delay = t0 + k / 5000 - time.monotonic()   # 5 kHz: well within the logger's pace
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.3)
    rc = logger.stop()
    summary = [ln for ln in logger.stderr.splitlines() if " events, " in ln]
    check(rc == 0, f"logger exit {rc} (want 0)")
    check(summary and f"not recorded: {BAD} refused (no valid LCM log channel)" in summary[-1],
          f"logger summary counts {BAD} refused: {summary[-1] if summary else '(none)'}")

    events, accounted, torn = t.read_events(log)
    size = os.path.getsize(log)
    check(torn == 0 and accounted == size, f"lcm.EventLog reads all {size} bytes ({len(events)} events)")
    status = t.last_status(events)
    check(getattr(status, "refused", None) == BAD,
          f"final PEA_LOGGER_STATUS in the log: refused {getattr(status, 'refused', '-')} (want {BAD})")
    import pea
    told = [pea.event_t.decode(ev.data) for ev in events if ev.channel == "PEA_EVENT"]
    check(any(e.code == "message_refused" for e in told), "a message_refused event is in the log")
    sensors = sum(1 for ev in events if ev.channel == "PEA_SENSOR")
    check(sensors == N, f"{sensors} PEA_SENSOR events in the log (want {N})")
    prc, played = t.logplayer_count(args.logplayer, log, args.player_port)
    check(prc == 0 and played == len(events), f"lcm-logplayer plays {played} events (want {len(events)}), exit {prc}")
    metrics = os.path.join(args.build, "controller", "pea_metrics")
    mrc, out, err = run([metrics, "--json", log])
    got = json.loads(out)["samples"] if mrc == 0 and out.strip() else None
    check(mrc == 0 and got == N and "torn" not in err, f"pea_metrics: exit {mrc}, {got} samples (want {N})")

    # The old logger's log: an event of channel length 0 in the middle, as it wrote them.
    with open(log, "rb") as f:
        data = f.read()
    frames = framing(data)
    cut_at = [off for off, ch, _ in frames if ch == "PEA_SENSOR"][N // 2]
    bad_event = struct.pack(">IqqII", SYNC, 0, 0, 0, 7) + b"payload"
    torn_log = os.path.join(args.out, "refuses_bad_channel.torn.lcmlog")
    with open(torn_log, "wb") as f:
        f.write(data[:cut_at] + bad_event + data[cut_at:])
    before = sum(1 for off, _, _ in frames if off < cut_at)
    want = f"torn at byte {cut_at} of {len(data) + len(bad_event)} (after {before} events)"
    mrc, out, err = run([metrics, "--json", torn_log])
    check(mrc == 2 and f"pea_metrics: {torn_log}: {want}: LCM's reader stops there" in err and "--accept-torn" in err and not out,
          f"pea_metrics on the old log: exit {mrc} (want 2), stderr {err.strip()!r}")
    mrc, out, err = run([metrics, "--json", "--accept-torn", torn_log])
    got = json.loads(out)["samples"] if mrc == 0 and out.strip() else None
    check(mrc == 0 and got == N // 2 and f"pea_metrics: warning: {torn_log}: {want}; using the" in err,
          f"pea_metrics --accept-torn: exit {mrc}, {got} samples (want the {N // 2} before the tear), "
          f"stderr {err.strip()!r}")
    erc, _, err = run([sys.executable, args.export, torn_log, "--csv", os.path.join(args.out, "refuses_csv")])
    check(erc == 2 and f"export_log: {torn_log}: {want}" in err,
          f"export_log.py on the old log: exit {erc} (want 2), stderr {err.strip()!r}")
    erc, _, err = run([sys.executable, args.export, "--accept-torn", torn_log, "--csv",
                       os.path.join(args.out, "refuses_csv")])
    check(erc == 0 and f"warning: {torn_log}: {want}" in err,
          f"export_log.py --accept-torn: exit {erc} (want 0), stderr {err.strip()!r}")

    notalog = os.path.join(args.out, "refuses_bad_channel.txt")
    with open(notalog, "w") as f:
        f.write("not a log\n")
    mrc, _, err = run([metrics, notalog])
    check(mrc == 2 and err.strip() == f"pea_metrics: {notalog}: not an LCM event log (no event in its 10 bytes)",
          f"pea_metrics on a text file: exit {mrc} (want 2), stderr {err.strip()!r}")
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
