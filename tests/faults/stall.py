#!/usr/bin/env python3
"""A 3 s stall (SIGSTOP, then SIGCONT) of one node of a closed loop run by
tools/run_loop.py, real processes on one LCM network, and the rule of docs/faults.md:
the loop either goes on with no sample in fault or in command timeout (at 0 V or
held), or it ends marked failed (run_loop exits non-zero, one line saying how many
samples and why) - never both running and silently uncontrolled.

  lockstep    the plant paces the loop: whichever node stops, the others wait for it
              and the run goes on with nothing lost (run_loop exit 0)
  realtime    plant_sim stopped: the controller may judge the silence, and re-arms on
              the next sample (sensor_resumed); no sample answered in fault, exit 0
              controller stopped: the plant times out (0 V), the controller reads its
              queue without judging silence, commands resume (command_resumed) and
              the run ends failed, naming the samples in command timeout
              logger stopped: the loop is not touched, the logger reads its queue:
              no sample in fault, none missing from the log

The stall starts when the test has heard --stall-after sensor samples (an event, not a
time); the figures (samples in fault / timeout, time to detection and to recovery) go
to OUT/stall_MODE_VICTIM.json.  usage: stall.py --build DIR --port N --out DIR
--mode lockstep|realtime --victim plant_sim|controller|logger"""
import argparse
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import lcm

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import loop_log  # noqa: E402

INI = {"lockstep": os.path.join(HERE, "stall_lockstep.ini"), "realtime": os.path.join(HERE, "kill9.ini")}
DURATION_S = {"lockstep": 2.0, "realtime": 6.0}


class Listener:
    """Counts PEA_SENSOR samples and stamps PEA_EVENT arrivals (monotonic), in a thread."""

    def __init__(self, url):
        import pea
        self.pea, self.lc = pea, lcm.LCM(url)
        self.samples, self.last_index, self.events, self.stop = 0, -1, [], False
        self.lc.subscribe("PEA_SENSOR", self._sensor)
        self.lc.subscribe("PEA_EVENT", self._event)
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _sensor(self, _channel, data):
        self.samples += 1
        if self.samples % 100 == 0:
            self.last_index = self.pea.sensor_t.decode(data).sample_index

    def _event(self, _channel, data):
        e = self.pea.event_t.decode(data)
        self.events.append((time.monotonic(), e.node, e.code, e.sample_index, e.text))

    def _loop(self):
        while not self.stop:
            self.lc.handle_timeout(50)

    def first(self, node, code, after):
        return next((e for e in self.events if e[1] == node and e[2] == code and e[0] >= after), None)


def children(pid):
    """{comm: pid} of the processes whose parent is pid (run_loop's nodes)."""
    out = {}
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            stat = open(f"/proc/{p}/stat").read()
        except OSError:
            continue
        comm, rest = stat[stat.index("(") + 1:stat.rindex(")")], stat[stat.rindex(")") + 2:].split()
        if int(rest[1]) == pid:
            out[comm] = int(p)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--mode", choices=INI, required=True)
    ap.add_argument("--victim", choices=("plant_sim", "controller", "logger"), required=True)
    ap.add_argument("--stall-s", type=float, default=3.0)
    ap.add_argument("--stall-after", type=int, default=1000, help="sensor samples heard before the stall")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    name = f"stall_{args.mode}_{args.victim}"
    log = os.path.join(args.out, name + ".lcmlog")
    fails = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what, flush=True)
        if not ok:
            fails.append(what)

    listen = Listener(url)
    cmd = [sys.executable, os.path.join(ROOT, "tools", "run_loop.py"), "--build", args.build, "--log", log,
           "--config", INI[args.mode], "--duration-s", str(DURATION_S[args.mode]), "--lcm-url", url,
           "--quiet", "--timeout-s", "120"]
    env = dict(os.environ, PYTHONPATH=os.path.join(args.build, "python"))
    loop = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while listen.samples < args.stall_after and loop.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    victim = children(loop.pid).get(args.victim)
    check(victim is not None and loop.poll() is None,
          f"the loop ran {listen.samples} samples and {args.victim} is running (pid {victim})")
    if victim is None:
        loop.kill()
        return 1
    os.kill(victim, signal.SIGSTOP)
    t_stop = time.monotonic()
    at_index = listen.last_index
    time.sleep(args.stall_s)  # the stall itself: the fault injected
    os.kill(victim, signal.SIGCONT)
    t_cont = time.monotonic()
    try:
        out, err = loop.communicate(timeout=90)
    except subprocess.TimeoutExpired:
        loop.kill()
        out, err = loop.communicate()
    t_end = time.monotonic()
    listen.stop = True
    sys.stdout.write(out)
    sys.stdout.write("".join("     run_loop: " + line + "\n" for line in err.splitlines() if "run_loop" in line))
    print(f"     {args.victim} stopped at about sample {at_index} for {args.stall_s} s; run_loop exit "
          f"{loop.returncode} {t_end - t_cont:.1f} s after SIGCONT")

    run = loop_log.read(log)
    n = max(run.y) if run.y else 0
    fault = [k for k in run.command if not run.command[k].enable or (k in run.status and run.status[k].fault)]
    timed_out = sorted(k for k, st in run.sensor_status.items() if st & loop_log.STATUS_COMMAND_TIMEOUT)
    missing = n + 1 - len(run.y)
    after_k = max(timed_out + fault) if timed_out + fault else None
    print(f"     {n} samples: {len(fault)} answered in fault, {len(timed_out)} in command timeout, "
          f"{missing} missing from the log")
    figures = {"samples": n, "fault": len(fault), "timeout": len(timed_out), "missing": missing,
               "rc": loop.returncode, "stall_at": at_index}
    for node, code in (("controller", "sensor_silence"), ("controller", "sensor_resumed"),
                       ("plant_sim", "command_timeout"), ("plant_sim", "command_resumed")):
        e = listen.first(node, code, t_stop)
        if e:
            figures[code + "_ms"] = round(1e3 * (e[0] - t_stop))
            print(f"     {node} {code} at sample {e[3]}, {1e3 * (e[0] - t_stop):.0f} ms after SIGSTOP")
    failed_line = next((line for line in err.splitlines() if line.startswith("run_loop: FAILED:")), "")
    lost = bool(fault or timed_out or missing)

    # The rule: controlled to the end with nothing lost and exit 0, or a failed run that
    # says how many samples and why.
    if loop.returncode == 0:
        check(not lost, "run_loop passed the run, and it lost nothing (no sample in fault, in command "
              "timeout or missing)")
    else:
        counted = re.search(r"[\d,]+ (samples|of [\d,]+ sensor samples|messages)", failed_line)
        check(lost or "lost" in failed_line, "run_loop failed the run, and something was lost")
        check(bool(counted), f"... and said how many and why in one line: {failed_line!r}")
    check(loop.returncode is not None and t_end - t_cont < 60, "the run ended within 60 s of the stall's end")
    # Never silently uncontrolled: whatever was lost, the loop was controlled again before
    # the end (not all of its last 200 samples in fault or timed out: a fault latched
    # since the stall would fill them).
    lost_at = set(fault) | set(timed_out)
    tail = range(max(0, n - 200), n)
    check(not all(k in lost_at for k in tail),
          f"controlled again after the stall (last sample in fault or timeout: {after_k} of {n})")
    # What each case must do beyond the rule.
    if args.mode == "lockstep":
        check(loop.returncode == 0 and not lost, "lockstep: the others waited, nothing lost, exit 0")
    elif args.victim == "plant_sim":
        check(not fault, "real time, plant stopped: no sample answered in fault (the controller re-armed)")
        if listen.first("controller", "sensor_silence", t_stop):
            check(listen.first("controller", "sensor_resumed", t_stop) is not None,
                  "... its sensor_silence ended by sensor_resumed")
    elif args.victim == "controller":
        check(not fault, "real time, controller stopped: it read its queue before judging silence (no sample "
              "answered in fault)")
        check(bool(timed_out) and loop.returncode != 0 and "command timeout" in failed_line,
              "... the plant's command timeout makes a failed run")
        check(listen.first("plant_sim", "command_resumed", t_cont) is not None, "... and commands resumed")
    else:
        # A machine stall of this shared host may time the plant out anywhere in a
        # real-time run (the rule above then fails the run, saying so); what the
        # logger's stall itself must not cost is a fault or a hole in the log.
        check(not fault and not missing, "real time, logger stopped: no sample in fault, none missing from "
              "the log (the logger read its queue)")
    json.dump(figures, open(os.path.join(args.out, name + ".json"), "w"), indent=1)
    print("FAILED: " + "; ".join(fails) if fails else "stall handled as documented")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
