#!/usr/bin/env python3
"""kill -9 each node of the simulated loop in turn, mid-run, and check the reaction
docs/faults.md documents (one LCM network on loopback, real processes, the 1 kHz
real-time loop of kill9.ini):

  controller   plant_sim: command_timeout event after command_timeout_s, status
               bit 4 on the sensor, amplifier to 0 V (zero)
  plant_sim    controller: sensor_silence event, PEA_CONTROLLER_STATUS fault 1
  logger       the log it leaves reads to its last whole event (lcm.EventLog)
  restart      a signing controller killed and started again: plant_sim (with a key)
               accepts its new session (sender_restarted event) and the loop
               resumes (command_resumed), the old session's seqs being no obstacle
The daq_bridge case (watchdog ramp to safe, re-arm needed) runs in the vcan VM:
tests/daq_bridge/vcan_scenario.py.  usage: kill9.py --build DIR --port N --out DIR"""
import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

import lcm
import pea

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
INI = os.path.join(HERE, "kill9.ini")
fails = []
TIMEOUT_SAMPLES = 100  # kill9.ini: command_timeout_s 0.1 at sample_period_s 1e-3


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        fails.append(what)


class Watch:
    """Records events, the amplifier voltage and the controller's status."""

    def __init__(self, url):
        self.lc = lcm.LCM(url)
        self.events, self.truth, self.status, self.sensor_status, self.commands = [], [], [], [], []
        self.lc.subscribe("PEA_EVENT", self._event)
        self.lc.subscribe("PEA_TRUTH", lambda c, d: self.truth.append(
            (time.monotonic(), pea.plant_truth_t.decode(d).amplifier_V[0])))
        self.lc.subscribe("PEA_CONTROLLER_STATUS", lambda c, d: self.status.append(
            (time.monotonic(), pea.controller_status_t.decode(d).fault)))
        self.lc.subscribe("PEA_SENSOR", lambda c, d: self.sensor_status.append(pea.sensor_t.decode(d).status))
        self.lc.subscribe("PEA_COMMAND", self._command)

    def _command(self, channel, data):
        c = pea.command_t.decode(data)
        self.commands.append((c.sample_index, c.utime))

    def _event(self, channel, data):
        e = pea.event_t.decode(data)
        self.events.append((time.monotonic(), e.node, e.code, e.text, e.sample_index, e.utime))

    def run(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.lc.handle_timeout(20)

    def until(self, pred, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not pred():
            self.lc.handle_timeout(20)
        return pred()

    def event(self, node, code, after=None):
        """The first such event, or the first received after monotonic time `after`: a
        stall of the whole shared VM before the kill may cause an earlier one, from
        which the loop resumed; the kill's reaction is the one after it."""
        return next((e for e in self.events if e[1] == node and e[2] == code and (after is None or e[0] >= after)),
                    None)


def start(cmd, **kw):
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)


def node_cmd(build, name, url, *extra):
    paths = {"plant_sim": "plant_sim/plant_sim", "controller": "controller/controller", "logger": "logger/logger"}
    return [os.path.join(build, paths[name]), "--lcm-url", url, *extra]


def loop_then_kill(args, url, victim):
    """Controller and plant_sim in a loop under a Watch; once 1000 samples ran, victim
    ("controller" or "plant_sim") is killed with SIGKILL. Returns (watch, ctl, plant,
    the monotonic time of the kill)."""
    w = Watch(url)
    ctl = start(node_cmd(args.build, "controller", url, "--config", INI))
    plant = start(node_cmd(args.build, "plant_sim", url, "--config", INI, "--insecure", "--wait-for", "controller"))
    w.until(lambda: len(w.truth) > 1000, 10)
    t_kill = time.monotonic()
    killed = ctl if victim == "controller" else plant
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    return w, ctl, plant, t_kill


def case_controller_killed(args, url):
    w, ctl, plant, t_kill = loop_then_kill(args, url, "controller")
    w.until(lambda: w.event("plant_sim", "command_timeout", after=t_kill), 3)
    w.run(0.3)
    plant.send_signal(signal.SIGTERM)
    plant.wait(10)
    ev = w.event("plant_sim", "command_timeout", after=t_kill)
    check(ev is not None, "controller killed: plant_sim reports command_timeout")
    if ev:
        # Judged on the plant's own clocks, not on when this process saw it: the timeout
        # fires command_timeout_s after the last command the plant took, the answer to
        # sample last_k at the latest. In samples (1 ms) at most one more than that (a
        # plant behind its schedule catches up faster, so fewer); on the wall clock of
        # the messages, not before it.
        last_k, last_utime = max(w.commands) if w.commands else (None, None)
        waited = ev[4] - last_k if last_k is not None else None
        waited_s = (ev[5] - last_utime) * 1e-6 if last_k is not None else float("nan")
        print(f"     command_timeout at sample {ev[4]}, {waited} samples and {waited_s:.4f} s after the sample the "
              f"last command answered ({last_k}); seen here {1e3 * (ev[0] - t_kill):.0f} ms after the kill "
              f"(command_timeout_s 100 ms)")
        check(waited is not None and waited <= TIMEOUT_SAMPLES + 1 and waited_s >= 0.1 - 1e-3,
              f"... command_timeout_s (0.1 s = {TIMEOUT_SAMPLES} samples) after the last command: "
              f"{waited} samples (at most one more), {waited_s:.4f} s (not less)")
    after = [v for t, v in w.truth if t > (ev[0] if ev else t_kill) + 0.1]
    check(bool(after) and max(after) < 0.5, f"amplifier driven to 0 V (max {max(after) if after else None} V "
          f"from 100 ms after the timeout)")
    check(4 in [s & 4 for s in w.sensor_status[-50:]], "sensor status bit 4 (command timeout) set")
    return {"timeout_ms": 1e3 * (ev[0] - t_kill) if ev else None}


def case_plant_killed(args, url):
    w, ctl, plant, t_kill = loop_then_kill(args, url, "plant_sim")
    w.until(lambda: w.event("controller", "sensor_silence", after=t_kill), 5)
    ctl.send_signal(signal.SIGTERM)
    ctl.wait(10)
    ev = w.event("controller", "sensor_silence", after=t_kill)
    check(ev is not None, "plant_sim killed: the controller reports sensor_silence")
    if ev:
        print(f"     sensor_silence {1e3 * (ev[0] - t_kill):.0f} ms after the kill (300 periods = 300 ms)")
        check(ev[0] - t_kill >= 0.25, "... not before its timeout")
    return {"silence_ms": 1e3 * (ev[0] - t_kill) if ev else None}


def case_logger_killed(args, url):
    w = Watch(url)
    log = os.path.join(args.out, "killed.lcmlog")
    for f in os.listdir(args.out):
        if f.startswith("killed"):
            os.unlink(os.path.join(args.out, f))
    logger = start(node_cmd(args.build, "logger", url, "-o", log))
    w.until(lambda: w.event("logger", "logger_start") or len(w.events) > 0, 3)
    time.sleep(0.3)
    ctl = start(node_cmd(args.build, "controller", url, "--config", INI))
    plant = start(node_cmd(args.build, "plant_sim", url, "--config", INI, "--insecure",
                           "--wait-for", "controller,logger"))
    w.until(lambda: len(w.truth) > 1500, 10)
    logger.send_signal(signal.SIGKILL)
    logger.wait()
    for p in (plant, ctl):
        p.send_signal(signal.SIGTERM)
        p.wait(10)
    files = sorted(os.path.join(args.out, f) for f in os.listdir(args.out) if f.startswith("killed"))
    n, ok = 0, True
    try:
        for f in files:
            for _ in lcm.EventLog(f, "r"):
                n += 1
    except Exception as e:  # a torn event would raise here
        ok = False
        print(f"     reading the log: {e}")
    check(bool(files) and ok and n > 1000, f"logger killed: its log reads whole ({n} events in {len(files)} file(s))")
    return {"events": n}


def case_restart(args, url):
    keydir = tempfile.mkdtemp()
    key = os.path.join(keydir, "k")
    subprocess.run([os.path.join(ROOT, "tools", "keygen.sh"), key], check=True, stdout=subprocess.DEVNULL)
    w = Watch(url)
    env = dict(os.environ)
    py = sys.executable
    peers = os.path.join(HERE, "auth_peers.py")
    out1 = os.path.join(args.out, "restart1.json")
    legit = lambda out: start([py, peers, "legit", "--lcm-url", url, "--key-file", key, "--voltage", "30",
                               "--out", out, "--timeout-s", "20"], env=env)
    c1 = legit(out1)
    while not os.path.exists(out1 + ".ready"):
        time.sleep(0.05)
    plant = start(node_cmd(args.build, "plant_sim", url, "--config", INI, "--key-file", key, "--wait-for", "",
                           "--on-command-timeout", "zero"))
    w.until(lambda: len(w.truth) > 800, 10)
    t_kill = time.monotonic()
    c1.send_signal(signal.SIGKILL)
    c1.wait()
    w.until(lambda: w.event("plant_sim", "command_timeout", after=t_kill), 3)
    t_restart = time.monotonic()
    c2 = legit(os.path.join(args.out, "restart2.json"))
    w.until(lambda: w.event("plant_sim", "command_resumed", after=t_restart), 5)
    w.run(0.3)
    plant.send_signal(signal.SIGTERM)
    plant.wait(10)
    c2.send_signal(signal.SIGTERM)
    c2.wait(10)
    stderr = plant.stderr.read()
    check(w.event("plant_sim", "command_timeout", after=t_kill) is not None,
          "signing controller killed: command_timeout")
    ev = w.event("plant_sim", "sender_restarted", after=t_restart)
    check(ev is not None, "restarted controller: plant_sim reports sender_restarted (a new signing session)")
    res = w.event("plant_sim", "command_resumed", after=t_restart)
    check(res is not None, "... and the loop resumes (command_resumed)")
    if res:
        print(f"     resumed {1e3 * (res[0] - t_restart):.0f} ms after the restart was launched")
    late = [v for t, v in w.truth if res and t > res[0] + 0.1]
    check(bool(late) and abs(late[-1] - 30.0) < 0.5, f"amplifier back at the controller's 30 V "
          f"({late[-1] if late else None} V)")
    print("     " + (stderr.strip().splitlines() or [""])[-1])
    return {"resume_ms": 1e3 * (res[0] - t_restart) if res else None}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--case", action="append")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    cases = {"controller": case_controller_killed, "plant": case_plant_killed, "logger": case_logger_killed,
             "restart": case_restart}
    measured = {}
    for name in args.case or cases:
        print(f"-- {name}", flush=True)
        measured[name] = cases[name](args, url)
    json.dump(measured, open(os.path.join(args.out, "kill9.json"), "w"), indent=1)
    print("FAILED: " + "; ".join(fails) if fails else "all fault reactions as documented")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
