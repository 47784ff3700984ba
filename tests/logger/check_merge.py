#!/usr/bin/env python3
"""Two loggers splitting one rig's channels by --channels REGEX (as on two logger
hosts), and `export_log.py --merge` putting their logs back in time order: over real
udpm, plant_sim (real time, 1 kHz, 2 s) and controller, recorded at the same time by a
third logger taking everything (the reference). Checks, with the stock lcm.EventLog
and the mcap package's reader (not the exporter's code):
  - each split log holds exactly its regex's channels; together, for every rig channel,
    the same datagrams (payload bytes) as the reference log, none lost;
  - the merged MCAP has one message per event of the two logs, in non-decreasing
    log time across channels, each (channel, seq) of the reference's;
  - the same export without --merge (the logs one after the other) is not in time
    order: the check above can fail."""
import argparse
import collections
import os
import subprocess
import sys
import time

import lcm

import logger_testlib as t

RIG = ("SENSOR", "REFERENCE", "TRUTH", "COMMAND", "CONTROLLER_STATUS", "EVENT")
SPLIT = {"a": "PEA_(SENSOR|REFERENCE|TRUTH)", "b": "PEA_(COMMAND|CONTROLLER_STATUS|EVENT)"}


def payloads(path, channels):
    out = collections.Counter()
    for ev in lcm.EventLog(path, "r"):
        if ev.channel in channels:
            out[(ev.channel, bytes(ev.data))] += 1
    return out


def mcap_order(path):
    """(channel, log_time_ns, seq, source_id) of every message, in file order."""
    from mcap.reader import make_reader
    import json
    rows = []
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            body = json.loads(message.data)
            rows.append((channel.topic, message.log_time, body.get("seq"), body.get("source_id")))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--python", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    b, url = args.build, t.url(args.port)
    cfg = ["--config", os.path.join(args.source, "bench", "many_rigs.ini")]
    logs = {k: t.fresh_log(args.out, f"merge_{k}.lcmlog") for k in ("all", "a", "b")}
    # The split loggers publish their own status and heartbeat under prefixes of their
    # own: the rig's channels carry one logger's, the reference's.
    loggers = {"all": t.Logger(b, logs["all"], args.port)}
    for k, rx in SPLIT.items():
        loggers[k] = t.Logger(b, logs[k], args.port, "--channels", rx, "--channel-prefix", f"LOG{k.upper()}_")
    ok = True

    def check(cond, what):
        nonlocal ok
        print(("ok   " if cond else "FAIL ") + what)
        ok = ok and cond

    # Each logger writes its metadata event once subscribed.
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and not all(os.path.exists(p) and os.path.getsize(p) > 0 for p in logs.values()):
        time.sleep(0.05)
    common = ["--lcm-url", url]
    ctrl = subprocess.Popen([f"{b}/controller/controller", *cfg, "--exit-after-run", *common])
    plant = subprocess.run([f"{b}/plant_sim/plant_sim", *cfg, "--mode", "realtime", "--duration-s", "2",
                            "--wait-for", "controller,logger", "--insecure", *common], timeout=120)
    rc_ctrl = ctrl.wait(timeout=60)
    check(plant.returncode == 0 and rc_ctrl == 0, f"plant_sim exit {plant.returncode}, controller exit {rc_ctrl}")
    for k, lg in loggers.items():
        rc = lg.stop()
        s = t.summary(lg.stderr)
        check(rc == 0 and s is not None and s[4] == 0 and s[6] == 0,
              f"logger {k} exit {rc}, nothing lost: {lg.stderr.strip().splitlines()[-1] if lg.stderr.strip() else ''}")

    rig = {"PEA_" + c for c in RIG}
    ref = payloads(logs["all"], rig)
    split = {k: payloads(logs[k], {ev.channel for ev in lcm.EventLog(logs[k], "r")}) for k in SPLIT}
    import re
    for k, rx in SPLIT.items():
        strays = sorted({ch for ch, _ in split[k] if not re.fullmatch(rx, ch) and not ch.startswith(f"LOG{k.upper()}_")
                         and ch != "PEA_LOG_METADATA"})
        check(not strays, f"log {k} holds only {rx} (and its own status): strays {strays}")
    joined = collections.Counter({key: n for k in SPLIT for key, n in split[k].items() if key[0] in rig})
    per_channel = collections.Counter(ch for ch, _ in ref.elements())
    check(len(ref) > 0 and joined == ref,
          f"the two logs together hold the reference's {sum(ref.values())} rig datagrams, byte for byte "
          f"({dict(per_channel)}); missing {sum((ref - joined).values())}, extra {sum((joined - ref).values())}")

    tool = os.path.join(args.source, "tools", "export_log.py")
    rows = {}
    for mode in ("merge", "concatenated"):
        out = os.path.join(args.out, f"merge_{mode}.mcap")
        cmd = [args.python, tool, logs["a"], logs["b"], "--format", "mcap", "-o", out] + (["--merge"] if mode == "merge" else [])
        p = subprocess.run(cmd, capture_output=True, text=True)
        check(p.returncode == 0 and out in p.stdout, f"export {mode}: exit {p.returncode}, names {out}: "
              f"{(p.stdout + p.stderr).strip()[-300:]}")
        rows[mode] = mcap_order(out) if os.path.exists(out) else []
    m = rows["merge"]
    n_events = sum(1 for k in SPLIT for _ in lcm.EventLog(logs[k], "r"))
    # A logger's own log is in receive order, its kernel timestamps a few us out of
    # order at times: a merge can keep those steps back, never add one between logs.
    def steps_back(times):
        return sum(1 for a, b in zip(times, times[1:]) if b < a)
    own = sum(steps_back([ev.timestamp for ev in lcm.EventLog(logs[k], "r")]) for k in SPLIT)
    backwards = [(a, b) for a, b in zip(m, m[1:]) if b[1] < a[1]]
    check(len(m) > 0 and len(backwards) <= own, f"merged: {len(m)} messages in log time order: {len(backwards)} "
          f"steps back, no more than the {own} within the two logs themselves (e.g. {backwards[:1]})")
    ref_keys = {(ev.channel, *t.seq_of(ev.data)) for ev in lcm.EventLog(logs["all"], "r")
                if ev.channel in rig}
    merged_keys = {(ch, seq, src) for ch, _, seq, src in m if ch in rig}
    check(merged_keys == ref_keys, f"merged: each of the reference's {len(ref_keys)} rig messages (channel, seq, "
          f"source) once: missing {len(ref_keys - merged_keys)}, extra {len(merged_keys - ref_keys)}")
    check(len(m) == n_events, f"merged: {len(m)} messages for the {n_events} events of the two logs")
    c = rows["concatenated"]
    back_c = steps_back([row[1] for row in c])
    check(back_c > own, f"without --merge the logs follow each other: {back_c} steps back in log time, "
          f"more than their own {own} (the order check can fail)")
    print("all checks passed" if ok else "some checks FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
