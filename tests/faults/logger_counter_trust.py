#!/usr/bin/env python3
"""Issue 17.7: the logger's counters can be trusted with forged traffic on the rig.

A real logger records one real stream (PEA_SENSOR, source 1, seq 0..N-1, over real
udpm) from which known seqs are left out, while this test, as an attacker:

1. sends one forged PEA_SENSOR of source 1 with seq 2^62 after seq JUMP_AT (before
   the fix: the gaps read ~4.6e18, and the real gaps after it were never counted);
2. floods FORGED_PAIRS forged (PEA_SENSOR, source_id) pairs, one message each, more
   than the logger's 256-entry stream table holds;
3. sends BAD_DATAGRAMS malformed datagrams (too short, bad magic, unterminated
   channel).

Checked from the logger's own log (final PEA_LOGGER_STATUS, events) and its summary:
the real stream's gaps are exactly the seqs left out (before and after the forged
seq), seq_jumps = 1; untracked = the messages of the pairs beyond the table's 256,
counted here from the log's own order of arrival, and a stream_table_full event is
in the log (its delay after the first untracked message is printed: time to
detection); rx_bad = the malformed datagrams sent; the logger exits 0."""
import argparse
import os
import struct
import sys
import time

import lcm

import logger_testlib as t

N = 3000
SKIP = {100, 101, 102, 1500, 2500, 2501}   # real seqs left out: 3 before the forged seq, 3 after
JUMP_AT = 1000
FORGED_SEQ = 1 << 62
FORGED_PAIRS = 400
FLOOD_AT = 2000
BAD_DATAGRAMS = [b"LC", b"XX02\0\0\0\1PEA_SENSOR\0abc", b"LC02\0\0\0\2" + b"A" * 80]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    check = t.Checks()
    log = t.fresh_log(args.out, "counter_trust.lcmlog")
    lc = lcm.LCM(t.url(args.port))
    logger = t.Logger(args.build, log, args.port, "--status-period-s", "0.2")
    check(logger.wait_ready(lc), "logger ready")
    send_raw = t.raw_sender(args.port)
    t0 = time.monotonic()
    flood_sent_us = None
    for k in range(N):
        if k not in SKIP:
            lc.publish("PEA_SENSOR", t.sensor(k, 1, int(time.time() * 1e6)).encode())
        if k == JUMP_AT:
            lc.publish("PEA_SENSOR", t.sensor(FORGED_SEQ, 1, int(time.time() * 1e6), k).encode())
        if k == FLOOD_AT:
            flood_sent_us = int(time.time() * 1e6)
            for i in range(FORGED_PAIRS):
                lc.publish("PEA_SENSOR", t.sensor(5, 10000 + i, int(time.time() * 1e6)).encode())
            for d in BAD_DATAGRAMS:
                send_raw(d)
        delay = t0 + k / 3000 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.3)
    rc = logger.stop()
    check(rc == 0, f"logger exit {rc} (want 0)")
    summary = [ln for ln in logger.stderr.splitlines() if " events, " in ln]
    print("     " + (summary[-1] if summary else "(no summary)"))

    events, _, torn = t.read_events(log)
    check(torn == 0, f"the log reads whole ({len(events)} events)")
    st = t.last_status(events)
    if st is None:
        check(False, "a final PEA_LOGGER_STATUS in the log")
        return check.result()
    def field(name):  # None on a logger whose status lacks it (before issue 17.7)
        return getattr(st, name, None)

    streams = {(c, s): g for c, s, g in zip(st.channel, st.stream_source_id, st.gaps)}
    real_gaps = streams.get(("PEA_SENSOR", 1))
    check(real_gaps == len(SKIP), f"real stream: gaps {real_gaps} = the {len(SKIP)} seqs left out "
          f"({sorted(SKIP)}), {3} of them after the forged seq {FORGED_SEQ}")
    check(field('seq_jumps') == 1, f"seq_jumps {field('seq_jumps')} = 1 (the forged seq, counted once)")
    total = sum(st.gaps)
    check(total == len(SKIP), f"gaps over all streams {total} = {len(SKIP)} (never ~{FORGED_SEQ:.2g})")

    # Untracked, from the log: pea messages in arrival order, pairs beyond the first 256.
    seen, untracked, first_untracked_us = [], 0, None
    for ev in events:
        if ev.channel == "PEA_LOG_METADATA" or len(ev.data) < 28:
            continue
        _, src = t.seq_of(ev.data)
        if ev.channel == "PEA_LOGGER_STATUS" and src == st.source_id:
            continue   # the logger's own status is written directly, never counted
        key = (ev.channel, src)
        if key not in seen:
            if len(seen) < (field('max_streams') or 256):
                seen.append(key)
        if key not in seen:
            untracked += 1
            first_untracked_us = first_untracked_us or ev.timestamp
    check(field('max_streams') == 256 and st.n_streams == 256, f"stream table: {st.n_streams} of {field('max_streams')} tracked")
    check(untracked > 0 and field('untracked') == untracked,
          f"untracked {field('untracked')} = {untracked} messages of pairs beyond the table (counted from the log)")
    import pea
    full = [(ev.timestamp, pea.event_t.decode(ev.data)) for ev in events if ev.channel == "PEA_EVENT"]
    full = [(ts, e) for ts, e in full if e.code == "stream_table_full"]
    check(len(full) == 1, f"one stream_table_full event in the log: {full[0][1].text if full else '(none)'}")
    if full and first_untracked_us:
        print(f"     time to detection: the event {full[0][0] - first_untracked_us} us after the first untracked "
              f"message arrived ({full[0][0] - flood_sent_us} us after the flood began)")
    check(field('rx_bad') == len(BAD_DATAGRAMS), f"rx_bad {field('rx_bad')} = the {len(BAD_DATAGRAMS)} malformed datagrams sent")
    check(summary and f"; {field('untracked')} untracked (beyond 256 streams); 1 seq jumps; "
          f"{len(BAD_DATAGRAMS)} malformed datagrams" in summary[-1], "the summary says the same")
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
