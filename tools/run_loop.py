#!/usr/bin/env python3
"""Runs one closed-loop experiment as three real processes over LCM: logger,
controller and plant_sim (lockstep), each given the same config files. Waits for
the run to complete, checks every exit code, and prints the path of the log.

A run that lost control or data (samples in fault, in command timeout at 0 V or held,
missing from the log, commands clamped at one bound for more than a tenth of the
samples) is a failed run: one line says how many samples and why, exit 1. Every run
ends with a saturation summary line (samples clamped at each bound, per node).

Used by `./hil demo` and the integration tests."""
import argparse
import os
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm_url  # noqa: E402


def wait_for_heartbeat(url, channel, node, timeout_s):
    """True once a heartbeat of `node` is heard on `channel` (LCM over `url`)."""
    import lcm
    seen = []
    lc = lcm.LCM(url) if url else lcm.LCM()

    def handler(_channel, data):
        # heartbeat_t: fingerprint, utime, seq, source_id, then the node name as an
        # LCM string (int32 length incl. NUL, bytes): decoded here without the types.
        n = int.from_bytes(data[28:32], "big")
        if data[32:32 + n - 1].decode(errors="replace") == node:
            seen.append(True)

    sub = lc.subscribe(channel, handler)
    deadline = time.monotonic() + timeout_s
    while not seen and time.monotonic() < deadline:
        lc.handle_timeout(100)
    lc.unsubscribe(sub)
    return bool(seen)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True, help="CMake build folder with the node binaries")
    ap.add_argument("--log", required=True, help="event log to write")
    ap.add_argument("--config", action="append", default=[], help="INI file for every node (repeatable)")
    ap.add_argument("--plant-config", action="append", default=[], help="INI file for plant_sim only")
    ap.add_argument("--duration-s", type=float, help="simulated time (default: the config's, else 5 s)")
    ap.add_argument("--lcm-url", type=lcm_url.argument, help="LCM URL for all three nodes (default: LCM's)")
    ap.add_argument("--channel-prefix", help="channel prefix for all three nodes")
    ap.add_argument("--timeout-s", type=float, default=600.0, help="wall-time limit of the run")
    ap.add_argument("--netns", nargs=3, metavar=("PLANT", "CONTROLLER", "LOGGER"),
                    help="run each node in this network namespace (ip netns exec): separate hosts")
    ap.add_argument("--key-file", help="the rig's key, given to every node: commands, samples, events and "
                    "heartbeats are signed and checked")
    ap.add_argument("--rt-priority", type=int, metavar="N",
                    help="run every node under SCHED_FIFO priority N (chrt; needs the permission)")
    ap.add_argument("--saturation-fail-share", type=float, default=None, metavar="SHARE",
                    help="a run with more than this share of its samples clamped at one bound fails "
                         "(default 0.10; warned above 0.01)")
    ap.add_argument("--accept-loss", action="store_true",
                    help="messages lost on the way (missing samples, logger gaps) are warnings, not a "
                         "failed run: for a network made lossy on purpose (lost control still fails)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--wait-heartbeat", metavar="NODE", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    ns = dict(zip(("plant_sim", "controller", "logger"), args.netns)) if args.netns else {}
    if args.wait_heartbeat:
        return 0 if wait_for_heartbeat(args.lcm_url, (args.channel_prefix or "PEA_") + "HEARTBEAT",
                                       args.wait_heartbeat, 15.0) else 1

    common = []
    if args.lcm_url:
        common += ["--lcm-url", args.lcm_url]
    if args.channel_prefix:
        common += ["--channel-prefix", args.channel_prefix]
    configs = [a for c in args.config for a in ("--config", c)]
    plant_configs = [a for c in args.plant_config for a in ("--config", c)]
    b = args.build
    os.makedirs(os.path.dirname(os.path.abspath(args.log)), exist_ok=True)
    if os.path.exists(args.log):
        os.remove(args.log)

    procs = {}

    def in_ns(name, cmd):
        if args.rt_priority:
            cmd = ["chrt", "-f", str(args.rt_priority)] + cmd
        return ["ip", "netns", "exec", ns[name]] + cmd if name in ns else cmd

    def start(name, cmd):
        procs[name] = subprocess.Popen(in_ns(name, cmd), stdout=subprocess.DEVNULL if args.quiet else None)

    # The logger first, and only then the others: it records every message from
    # each node's first heartbeat on (the seq check of the tests relies on it).
    keyed = ["--key-file", args.key_file] if args.key_file else []  # every node: heartbeats and events are signed
    start("logger", [f"{b}/logger/logger", "-o", args.log, "--exit-after-run"] + common + keyed)
    heartbeat_channel = (args.channel_prefix or "PEA_") + "HEARTBEAT"
    if "logger" in ns:  # listen where the logger is
        waited = subprocess.run(in_ns("logger", [sys.executable, os.path.abspath(__file__), "--wait-heartbeat",
                                                 "logger", "--build", b, "--log", "-"]
                                      + (["--lcm-url", args.lcm_url] if args.lcm_url else [])
                                      + (["--channel-prefix", args.channel_prefix] if args.channel_prefix else [])))
        logger_up = waited.returncode == 0
    else:
        logger_up = wait_for_heartbeat(args.lcm_url, heartbeat_channel, "logger", 15.0)
    if not logger_up:
        procs["logger"].kill()
        print("run_loop: the logger did not come up within 15 s", file=sys.stderr)
        return 1
    start("controller", [f"{b}/controller/controller", "--exit-after-run"] + configs + common + keyed)
    plant_cmd = [f"{b}/plant_sim/plant_sim", "--wait-for", "controller,logger"] + plant_configs + configs + common + keyed
    if args.duration_s:
        plant_cmd += ["--duration-s", str(args.duration_s)]
    t0 = time.monotonic()
    start("plant_sim", plant_cmd)

    codes = {}
    try:
        # Until the plant ends the run; a node that fails before that (a bad config:
        # exit 2) ends it at once rather than leaving the plant to wait for it.
        while procs["plant_sim"].poll() is None:
            failed = {n: procs[n].poll() for n in ("controller", "logger") if procs[n].poll() not in (None, 0)}
            if failed:
                print(f"run_loop: {', '.join(failed)} exited (code {', '.join(map(str, failed.values()))}) "
                      f"before the run ended; stopping the run", file=sys.stderr)
                break
            if time.monotonic() - t0 > args.timeout_s:
                raise subprocess.TimeoutExpired(plant_cmd, args.timeout_s)
            time.sleep(0.05)
        else:
            codes["plant_sim"] = procs["plant_sim"].returncode
        # The others exit on the plant's run_complete event; on a lossy network that
        # one event may be lost, so after a grace period they get SIGTERM, on which
        # they drain and close cleanly (exit 0) all the same.
        for name in ("controller", "logger") if "plant_sim" in codes else ():
            try:
                procs[name].wait(timeout=3)
            except subprocess.TimeoutExpired:
                print(f"run_loop: {name} missed the end of the run; stopping it", file=sys.stderr)
                procs[name].send_signal(signal.SIGTERM)
    except subprocess.TimeoutExpired:
        print(f"run_loop: timed out after {time.monotonic() - t0:.0f} s", file=sys.stderr)
    finally:
        for name, p in procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
            try:
                codes[name] = p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = "killed"
    wall_s = time.monotonic() - t0
    bad = {n: c for n, c in codes.items() if c != 0}
    verdict = judge_log(args)
    failures = verdict.failures if verdict else []
    if bad or len(codes) < 3:
        failures = failures + [f"nodes failed: {bad or 'not all exited'} (exit codes {codes})"]
    if failures or verdict is None:
        if failures:
            print(f"run_loop: FAILED: {'; '.join(failures)}", file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"run_loop: run complete in {wall_s:.1f} s wall; log {args.log}")
    return 0


def judge_log(args):
    """The log's verdict (tools/loop_log.py judge), the saturation summary and the warnings
    printed (the caller says the failures in one line). None when the log is unreadable."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    sys.path.append(os.path.join(args.build, "python"))  # the generated types, when not on PYTHONPATH
    import loop_log
    try:
        from pea_param import load_key  # the logger's status is judged only when signed with the rig's key
        key = load_key(args.key_file) if args.key_file else None
        run = loop_log.read(args.log, prefix=args.channel_prefix or "PEA_", channels=loop_log.JUDGED, key=key)
    except loop_log.LogError as err:
        print(f"run_loop: FAILED: {err}", file=sys.stderr)
        return None
    share = loop_log.SATURATION_FAIL_SHARE if args.saturation_fail_share is None else args.saturation_fail_share
    v = loop_log.judge(run, share, accept_loss=args.accept_loss)
    print("run_loop: saturation: " + ("; ".join(v.saturation) or "no node reported it"), flush=True)
    for w in v.warnings:
        print(f"run_loop: warning: {w}", file=sys.stderr)
    return v


if __name__ == "__main__":
    sys.exit(main())
