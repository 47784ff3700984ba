#!/usr/bin/env python3
"""Rotation loses nothing, over real udpm between real processes. The logger writes
to a timestamped pattern (pea-%Y%m%d-%H%M%S.lcmlog) while this process publishes
PEA_SENSOR with seq 0, 1, 2, ... at --rate-hz; then SIGTERM.

--case sighup: SIGHUP twice mid-stream, each right after 10,000 messages sent at full
  speed (the logger has a backlog when it rotates): exactly three parts.
--case size: --max-file-mb, with such a flood in the middle: many parts, each ending
  with the event that brought it to the limit (size - its last event < limit <=
  size, the last part below it); then a limit below the metadata event's own size:
  every part holds its metadata and exactly one record (no run of empty parts while
  idle), the last one at most one.

Every case, read back with the stock lcm.EventLog, in name order (byte order, as
sorted() gives): every file reads whole (no torn tail); the names follow the pattern,
part 0 the expansion itself, part k with _k (3 digits) before the extension, so that
name order is part order; the time in each name is when the part was opened (the
metadata's file_opened_utc, within 1 s) and inside the run; each part starts with the
metadata event (seq, file and file_part its own) and holds no other; per (channel,
source) seq runs contiguous from first to last across the files, each message once;
the PEA_SENSOR messages are exactly the ones published. The kernel's drop counter of
the logger's sockets, read before the stop, is 0: the flood is sized below the socket
buffer, so a drop is a loss the logger must not have. The final status is the last event of the last part, names that part and
counts, per stream, exactly what the files hold, and no loss of its own; the
logger's summary line counts the events and files found."""
import argparse
import calendar
import os
import re
import shutil
import signal
import sys
import time

import lcm

import logger_testlib as t

PATTERN = "pea-%Y%m%d-%H%M%S.lcmlog"
NAME_RE = re.compile(r"pea-(\d{8}-\d{6})(?:_(\d{3,}))?\.lcmlog")
FLOOD = 10000  # messages at full speed (a backlog for the logger); fewer than the ~13,000
               # small datagrams its 16 MiB socket buffer holds


def fresh(folder):
    shutil.rmtree(folder, ignore_errors=True)
    os.makedirs(folder)
    return folder


def first(items, n=5):
    return "; ".join(items[:n]) + (f"; ... ({len(items)} in all)" if len(items) > n else "")


def verify_run(check, what, folder, logger, pub, drops, wall_start_s, wall_end_s):
    """The checks every case shares. Returns the parts as [(path, events)] in name order."""
    names = sorted(os.listdir(folder))
    paths = [os.path.join(folder, n) for n in names]
    parts, problems = [], {"name": [], "time": [], "whole": [], "meta": []}
    for i, (name, path) in enumerate(zip(names, paths)):
        events, accounted, torn = t.read_events(path)
        parts.append((path, events))
        m = NAME_RE.fullmatch(name)
        if not m or int(m.group(2) or 0) != i or (i == 0) != (m.group(2) is None):
            problems["name"].append(f"#{i} {name}")
        if torn or accounted != os.path.getsize(path):
            problems["whole"].append(f"{name}: torn {torn} bytes")
        metas = [k for k, ev in enumerate(events) if ev.channel == "PEA_LOG_METADATA"]
        if metas != [0]:
            problems["meta"].append(f"{name}: metadata at events {metas[:5]}")
            continue
        meta, ev = t.metadata(events[0])
        if (ev.code != "log_metadata" or ev.seq != i or meta.get("file") != path
                or meta.get("file_part") != str(i)):
            problems["meta"].append(f"{name}: code {ev.code} seq {ev.seq} file {meta.get('file')} "
                                    f"file_part {meta.get('file_part')}")
        if m:
            named_s = time.mktime(time.strptime(m.group(1), "%Y%m%d-%H%M%S"))  # local time, as strftime
            opened = meta.get("file_opened_utc", "")
            try:
                opened_s = calendar.timegm(time.strptime(opened, "%Y-%m-%dT%H:%M:%SZ"))
            except ValueError:
                opened_s = None
            if (opened_s is None or not 0 <= opened_s - named_s <= 1
                    or not int(wall_start_s) <= named_s <= wall_end_s):
                problems["time"].append(f"{name}: opened {opened}, run {wall_start_s:.0f}..{wall_end_s:.0f}")
    check(not problems["name"], f"{what}: {len(names)} files, names in byte order are parts 0.."
          f"{len(names) - 1}: {PATTERN} expanded, _NNN before .lcmlog after part 0 "
          f"({first(names, 3)}){': ' + first(problems['name']) if problems['name'] else ''}")
    check(not problems["time"], f"{what}: the time in each name is when the part was opened, inside the run"
          + (": " + first(problems["time"]) if problems["time"] else ""))
    check(not problems["whole"], f"{what}: every file reads whole with lcm.EventLog"
          + (": " + first(problems["whole"]) if problems["whole"] else ""))
    check(not problems["meta"], f"{what}: each part starts with its metadata event (seq, file, file_part "
          f"its own) and holds no other" + (": " + first(problems["meta"]) if problems["meta"] else ""))
    if not parts:
        return parts
    # Across the parts, in name order.
    all_events = [ev for _, events in parts for ev in events]
    streams = t.seqs_by_stream(all_events)
    # The final status is the last record; after it only the metadata of a part opened
    # because that status brought its part to --max-file-mb.
    holding = max((i for i, (_, events) in enumerate(parts) if len(events) > 1), default=0)
    status = t.last_status(parts[holding][1])
    last_event = parts[holding][1][-1]
    check(status is not None and last_event.channel == "PEA_LOGGER_STATUS"
          and t.seq_of(last_event.data) == (status.seq, 4) and holding >= len(parts) - 2,
          f"{what}: the last record is the logger's final status (in part {holding} of 0..{len(parts) - 1})")
    if status is None:
        return parts
    reported = {(c, s): (r, g) for c, s, r, g in
                zip(status.channel, status.stream_source_id, status.received, status.gaps)}
    broken, missing_total, miscounted = [], 0, []
    for key, seqs in sorted(streams.items()):
        if seqs != sorted(set(seqs)):
            broken.append(f"{key}: not increasing or repeated")
        holes = (seqs[-1] - seqs[0] + 1) - len(set(seqs))
        missing_total += holes
        if holes:
            broken.append(f"{key}: {holes} missing between {seqs[0]} and {seqs[-1]}")
        if key != ("PEA_LOGGER_STATUS", 4) and reported.get(key) != (len(seqs), holes):
            miscounted.append(f"{key}: status {reported.get(key)}, files ({len(seqs)}, {holes})")
    sensor = streams.get(("PEA_SENSOR", 1), [])
    sent = pub.sent_seqs()
    unsent = set(sensor) - set(sent)
    not_logged = len(set(sent) - set(sensor))
    # PEA_SENSOR against what was published (its holes, head and tail), not against itself.
    missing_total += not_logged - ((sensor[-1] - sensor[0] + 1 - len(set(sensor))) if sensor else 0)
    check(not broken and not unsent and sensor == sent and drops == 0,
          f"{what}: per stream, seq contiguous across the files, each message once; PEA_SENSOR holds "
          f"exactly the {len(sent)} published (seq 0..{pub.seq - 1}), {len(sensor)} logged, the files miss "
          f"{missing_total}; kernel drops {drops} (must be 0)" + (": " + first(broken) if broken else ""))
    check(not miscounted, f"{what}: the final status counts per stream exactly what the files hold "
          f"({len(streams) - 1} streams)" + (": " + first(miscounted) if miscounted else ""))
    own = {k: getattr(status, k) for k in ("queue_dropped", "too_large_dropped", "write_lost")}
    # It names the part open when it was composed: the one it is in, or the one before
    # when the writer rotated (by size) between the two.
    check(not any(own.values()) and holding - 1 <= status.file_part <= holding
          and status.file_name == parts[status.file_part][0],
          f"{what}: the final status: no loss of its own {own}; file_part {status.file_part}, "
          f"file {os.path.basename(status.file_name)}: that part's name, it is in part {holding}")
    s = t.summary(logger.stderr)
    check(s is not None and s[0] == len(all_events) and s[2] == len(parts) and s[3] == parts[-1][0]
          and s[6] == 0, f"{what}: summary counts {s[0] if s else '-'} events in {s[2] if s else '-'} files = "
          f"{len(all_events)} read in {len(parts)}; {s[6] if s else '-'} dropped")
    return parts


def start(args, check, what, folder, lc, *extra):
    wall_start_s = time.time()
    logger = t.Logger(args.build, os.path.join(folder, PATTERN), args.port, "--status-period-s", "0.2", *extra)
    check(logger.wait_ready(lc), f"{what}: logger ready")
    return logger, wall_start_s


def finish(check, what, logger, settle_s=0.3):
    """The drop counter once the logger has read everything, then SIGTERM."""
    time.sleep(settle_s)
    drops = t.udp_drops(logger.proc.pid)
    rc = logger.stop(signal.SIGTERM)
    check(rc == 0 and drops is not None, f"{what}: logger exited {rc}; kernel drops on its sockets: {drops}")
    return drops if drops is not None else 0, time.time()


def case_sighup(args, check, lc):
    what = "sighup"
    folder = fresh(os.path.join(args.out, "rotation-sighup"))
    logger, wall_start_s = start(args, check, what, folder, lc)
    pub = t.Publisher(lc, args.rate_hz)
    hups = []
    for _ in range(2):
        pub.run(0.5)
        pub.flood(FLOOD)  # the rotation comes with these still in the socket buffer and queue
        logger.proc.send_signal(signal.SIGHUP)
        hups.append(pub.seq)
    pub.run(0.5)
    drops, wall_end_s = finish(check, what, logger)
    parts = verify_run(check, what, folder, logger, pub, drops, wall_start_s, wall_end_s)
    firsts = [next((t.seq_of(ev.data)[0] for ev in events if ev.channel == "PEA_SENSOR"), None)
              for _, events in parts]
    check(len(parts) == 3 and None not in firsts and firsts[0] == 0 and firsts[1] < firsts[2],
          f"{what}: two SIGHUPs mid-stream (after PEA_SENSOR seq {hups[0] - 1} and {hups[1] - 1}) made "
          f"{len(parts) - 1} new parts, each with PEA_SENSOR from seq {firsts}")


def size_parts(check, what, parts, limit):
    """Every part but the last ends with the event that brought it to the limit (or
    holds a single record: its metadata alone may be above); the last is below it,
    or holds only its metadata."""
    bad = []
    for i, (path, events) in enumerate(parts):
        size = os.path.getsize(path)
        last = t.EVENT_HEADER_BYTES + len(events[-1].channel) + len(events[-1].data) if events else 0
        records = len(events) - 1
        final = i == len(parts) - 1
        if (records > 1 and size - last >= limit) or (not final and (size < limit or records < 1)) or \
                (final and size >= limit and records > 0):
            bad.append(f"#{i}: {size} bytes, {records} records, last event {last} bytes")
    check(not bad, f"{what}: every part but the last holds records and ends with the event that brought it "
          f"to {limit} bytes (size - last event < {limit} <= size); the last is below"
          + (": " + first(bad) if bad else ""))


def case_size(args, check, lc):
    what = "size"
    folder = fresh(os.path.join(args.out, "rotation-size"))
    logger, wall_start_s = start(args, check, what, folder, lc, "--max-file-mb", "0.125")
    pub = t.Publisher(lc, args.rate_hz)
    pub.run(0.4)
    pub.flood(FLOOD)
    pub.run(0.35)
    drops, wall_end_s = finish(check, what, logger)
    parts = verify_run(check, what, folder, logger, pub, drops, wall_start_s, wall_end_s)
    check(len(parts) >= 5, f"{what}: {len(parts)} parts of 128 KiB for {pub.sent} messages")
    size_parts(check, what, parts, 131072)

    # A limit below the metadata event's own size (~700 bytes): one record a part.
    what = "size below metadata"
    folder = fresh(os.path.join(args.out, "rotation-tiny"))
    logger, wall_start_s = start(args, check, what, folder, lc, "--max-file-mb", "0.0005")
    pub = t.Publisher(lc, 100, burst=1)
    pub.run(0.3)
    time.sleep(0.7)  # idle: no new parts without new records
    drops, wall_end_s = finish(check, what, logger)
    parts = verify_run(check, what, folder, logger, pub, drops, wall_start_s, wall_end_s)
    records = [len(events) - 1 for _, events in parts]
    check(len(parts) > pub.sent and all(n == 1 for n in records[:-1]) and records[-1] <= 1,
          f"{what}: {len(parts)} parts for {sum(records)} records, each part its metadata and one record "
          f"(the last at most one): {records[:8]}{' ...' if len(records) > 8 else ''}")
    size_parts(check, what, parts, 524)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--case", choices=("sighup", "size"), required=True)
    ap.add_argument("--rate-hz", type=float, default=40000)
    args = ap.parse_args()
    check = t.Checks()
    lc = lcm.LCM(t.url(args.port))
    {"sighup": case_sighup, "size": case_size}[args.case](args, check, lc)
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
