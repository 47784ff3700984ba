#!/usr/bin/env python3
"""lcm-logplayer replays a log; a second logger records the replay; both logs hold
the same payloads on every channel the replay carried (the second logger's own
heartbeats and status are left out). Proves the log is a standard LCM event log
that LCM's own player reads, and that our logger records what it is sent."""
import argparse
import collections
import os
import subprocess
import sys
import time

import lcm


def by_channel(path, skip_source=None):
    import pea  # noqa: F401  (the types exist; payloads compared as bytes)
    out = collections.defaultdict(list)
    for ev in lcm.EventLog(path, "r"):
        if skip_source is not None and len(ev.data) >= 28 and int.from_bytes(ev.data[24:28], "big") == skip_source:
            continue
        out[ev.channel].append(bytes(ev.data))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--logplayer", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--logger-exit", type=int, default=0,
                    help="the second logger's expected exit status (6: the log has two senders at once on "
                         "PEA_SENSOR or PEA_COMMAND, a failed run, recorded whole)")
    args = ap.parse_args()
    url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    replayed = os.path.join(args.out, "replayed.lcmlog")
    if os.path.exists(replayed):
        os.remove(replayed)
    # Source id 99 for the second logger, so its own messages can be told apart.
    logger = subprocess.Popen([f"{args.build}/logger/logger", "-o", replayed, "--lcm-url", url,
                               "--source-id", "99"])
    time.sleep(0.5)
    # At half the speed it was recorded: the lockstep loop paces itself (each node waits
    # for the others, ~60k events/s here), lcm-logplayer does not and sends in bursts
    # that overflow socket buffers on a loaded machine; a lost tail leaves no gap.
    subprocess.run([args.logplayer, "-s", "0.5", "-l", url, args.log], check=True,
                   stdout=subprocess.DEVNULL)
    time.sleep(0.5)
    logger.terminate()
    rc = logger.wait(timeout=20)
    if rc != args.logger_exit:
        print(f"FAIL second logger exited {rc}, not {args.logger_exit}")
        return 1
    original, copy = by_channel(args.log), by_channel(replayed, skip_source=99)
    failures = 0
    for channel in sorted(original):
        same = original[channel] == copy.get(channel)
        print(f"{'ok  ' if same else 'FAIL'} {channel}: {len(original[channel])} logged, "
              f"{len(copy.get(channel, []))} replayed")
        failures += not same
    print("1 passed, 0 failed" if not failures else "0 passed, 1 failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
