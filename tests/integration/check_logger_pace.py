#!/usr/bin/env python3
"""A lockstep run keeps pace with its logger: the logger is frozen (SIGSTOP) for
--pause-s while the loop runs, far longer than its socket buffer lasts at lockstep
speed; the plant waits for it (PEA_LOGGER_STATUS progress) instead of outrunning it.
Then the log must be whole (tests/integration/check_log.py: every channel, seq
contiguous, no sample missing) and plant_sim's run_complete must count waits for the
logger. Without the pacing the frozen logger loses the messages of the pause (its
kernel socket buffer holds ~13,000 datagrams, ~0.03 s of this loop).

Exit 0 when every check passes."""
import argparse
import os
import re
import signal
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools"))
import loop_log  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    loop_log.add_run_arguments(ap, duration_default=10.0)
    ap.add_argument("--pause-s", type=float, default=0.5, help="how long the logger is frozen")
    args = ap.parse_args()
    checks = loop_log.Checks()
    cmd = loop_log.run_loop_command(args.run_loop, args.build, args.log, args.port, args.duration_s)
    loop = subprocess.Popen(cmd)
    pattern = f"logger/logger -o {args.log}"
    pid, deadline = None, time.monotonic() + 30
    while pid is None and time.monotonic() < deadline and loop.poll() is None:
        out = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
        if out and os.path.exists(args.log) and os.path.getsize(args.log) > 200000:  # the run is under way
            pid = int(out[0])
        else:
            time.sleep(0.005)
    checks(pid is not None, f"the logger found while the loop runs ({pattern})")
    if pid is None:
        loop.kill()
        return 1
    os.kill(pid, signal.SIGSTOP)
    time.sleep(args.pause_s)
    running = loop.poll() is None
    os.kill(pid, signal.SIGCONT)
    checks(running, f"the loop was still running at the end of the {args.pause_s} s pause")
    checks(loop.wait(timeout=120) == 0, "run_loop: every node completed and exited 0")
    rc = subprocess.run([sys.executable, os.path.join(HERE, "check_log.py"), args.log, "--max-error-um", "1.0",
                         "--settle-s", "1.0", "--samples", str(round(args.duration_s * 1e4))]).returncode
    checks(rc == 0, "the log is whole (check_log.py above)")
    run = loop_log.read(args.log)
    done = [e.text for e in run.events if e.node == "plant_sim" and e.code == "run_complete"]
    waits = [int(m.group(1)) for t in done for m in [re.search(r"(\d+) waits for the logger", t)] if m]
    checks(waits and waits[0] > 0, f"plant_sim waited for the logger ({waits[0] if waits else '?'} waits)")
    return 0 if checks.ok else 1


if __name__ == "__main__":
    sys.exit(main())
