#!/usr/bin/env python3
"""Disk full, on a small tmpfs mounted for the test (needs root; exits 77 = skipped,
loudly, when mount is not permitted).

exit (default): the logger stops with exit status 4 and a message naming the file
and "No space left on device"; the file reads whole with lcm.EventLog (every byte
belongs to an event: no torn tail), starts with the metadata event and holds
PEA_SENSOR seq 0..L without a hole.
rotate (--on-disk-full rotate, --max-file-mb): the logger deletes its oldest file
and retries, giving up no batch; the remaining files read whole and together hold
the newest messages without a hole. The deleted files held recorded messages: that
is data lost, so on SIGTERM the logger exits 5 and says "FAILED: N received events
are not in the log"; its summary and final status (in the newest file) count the
deleted files and their events: every PEA_SENSOR seq before the first one left, and
exactly the events written less those in the files left."""
import argparse
import glob
import os
import subprocess
import sys
import tempfile
import time

import lcm

import logger_testlib as t


def publish_until(lc, logger, count, rate_hz=10000):
    """Publishes PEA_SENSOR seq 0.. until count are sent or the logger exits."""
    t0 = time.monotonic()
    seq = 0
    while seq < count and logger.proc.poll() is None:
        for _ in range(50):
            lc.publish("PEA_SENSOR", t.sensor(seq, 1, int(time.time() * 1e6)).encode())
            seq += 1
        delay = t0 + seq / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return seq


def whole(path):
    events, accounted, torn = t.read_events(path)
    return events, torn == 0 and accounted == os.path.getsize(path)


def case_exit(args, check, mnt, lc):
    path = os.path.join(mnt, "full.lcmlog")
    logger = t.Logger(args.build, path, args.port, "--flush-interval-s", "0.05")
    check(logger.wait_ready(lc), "exit: logger ready")
    sent = publish_until(lc, logger, 200000)
    rc = logger.stop(timeout_s=10)
    check(rc == 4, f"exit: logger exited {rc} (4: disk full) after {sent} messages")
    msg = logger.stderr
    check("disk full" in msg and "No space left on device" in msg and path in msg and "valid" in msg,
          "exit: clear error: " + (msg.strip().splitlines()[-1] if msg.strip() else "(none)"))
    events, ok = whole(path)
    check(ok, f"exit: {path} reads whole: {len(events)} events, {os.path.getsize(path)} bytes, no torn tail")
    check(events and events[0].channel == "PEA_LOG_METADATA", "exit: metadata event first")
    seqs = [t.seq_of(ev.data)[0] for ev in events if ev.channel == "PEA_SENSOR"]
    check(len(seqs) > 1000 and seqs == list(range(len(seqs))),
          f"exit: PEA_SENSOR seq 0..{len(seqs) - 1} without a hole")


def case_rotate(args, check, mnt, lc):
    pattern = os.path.join(mnt, "ring.lcmlog")
    logger = t.Logger(args.build, pattern, args.port, "--flush-interval-s", "0.05", "--on-disk-full", "rotate",
                      "--max-file-mb", "0.0625")
    check(logger.wait_ready(lc), "rotate: logger ready")
    sent = publish_until(lc, logger, 12000)
    time.sleep(0.2)
    alive = logger.proc.poll() is None
    rc = logger.stop()
    check(alive and rc == 5, f"rotate: kept running through {sent} messages (~1.1 MB on 256 KiB), "
          f"exit {rc} (5: received events lost)")
    files = sorted(glob.glob(os.path.join(mnt, "ring*.lcmlog")))
    check(not os.path.exists(pattern) and len(files) >= 2,
          f"rotate: the first file was deleted; {len(files)} remain: {[os.path.basename(f) for f in files]}")
    all_whole, seqs = True, []
    for f in files:
        events, ok = whole(f)
        all_whole &= ok
        seqs += [t.seq_of(ev.data)[0] for ev in events if ev.channel == "PEA_SENSOR"]
    check(all_whole, "rotate: every remaining file reads whole")
    check(seqs and seqs == list(range(seqs[0], sent)),
          f"rotate: the remaining files hold the newest messages, seq {seqs[0] if seqs else '-'}..{sent - 1}, "
          f"without a hole")
    if files:
        events, _ = whole(files[-1])
        status = t.last_status(events)
        lost = status.write_lost if status else None
        check(lost == 0, f"rotate: the final status (in the newest file) counts {lost} events lost: "
              f"room was made before any batch was given up")
        parts_opened = status.file_part + 1 if status else 0
        deleted = status.events_deleted if status else -1
        check(status is not None and status.parts_deleted == parts_opened - len(files) > 0,
              f"rotate: status counts {status.parts_deleted if status else '-'} deleted files "
              f"({parts_opened} opened, {len(files)} remain)")
        check(seqs and deleted >= seqs[0],
              f"rotate: status counts {deleted} events deleted: at least the {seqs[0] if seqs else '-'} PEA_SENSOR "
              f"seqs before the first one left")
        s = t.summary(logger.stderr)
        remaining = sum(len(whole(f)[0]) for f in files)
        # The summary comes after the last write; the final status just before it.
        dropped = s[6] if s else -1
        check(s is not None and dropped == s[0] - remaining and deleted <= dropped,
              f"rotate: the summary's {dropped} dropped = its {s[0] if s else '-'} events written - {remaining} in "
              f"the files left (the status's {deleted} at most that)")
        check(f"FAILED: {dropped} received events are not in the log" in logger.stderr,
              "rotate: " + (logger.stderr.strip().splitlines()[-1] if logger.stderr.strip() else "(none)"))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    check = t.Checks()
    lc = lcm.LCM(t.url(args.port))
    for case in (case_exit, case_rotate):
        mnt = tempfile.mkdtemp(prefix="pea-logger-tmpfs-")
        mount = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", mnt],
                               capture_output=True, text=True)
        if mount.returncode != 0:
            os.rmdir(mnt)
            print(f"SKIP: cannot mount a tmpfs (needs root or CAP_SYS_ADMIN): "
                  f"{mount.stderr.strip() or mount.returncode}", file=sys.stderr)
            print("SKIP: the disk-full behaviour is NOT tested")
            return 77
        try:
            case(args, check, mnt, lc)
        finally:
            subprocess.run(["umount", mnt], check=False)
            os.rmdir(mnt)
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
