#!/usr/bin/env python3
"""Control-plane trust (issue 17.3-17.5, docs/faults.md), over real processes on one
LCM network (loopback), the attackers Python peers in this process:

  forged   a lockstep loop (logger, controller, plant_sim, with --exit-after-run) and
           an attacker without the key: one PEA_SENSOR with sample_index 2^40 and a
           plant_sim/run_complete PEA_EVENT, unsigned and signed with another key,
           mid-run. Keyed: both rejected (counted, told), the run completes, the
           controller and the logger end at the real run_complete. Unkeyed: the
           sample is outside the controller's window: counted and ignored. And a
           keyed plant waiting for "controller" does not start on forged heartbeats.
  replay   a keyed (and an unkeyed) run recorded by the logger, then replayed by
           lcm-logplayer into a fresh plant_sim: it does not start on the replayed
           heartbeats, and, started alone, accepts none of the replayed commands
           (they answer another run's nonce): the run fails.
  second   two controllers on one rig. Unkeyed, both from the start; keyed, the
           second started mid-run with the same key. plant_sim and the logger detect
           it within a few samples: second_sender event, the run fails (plant exit 3,
           logger exit 6). ./hil doctor --listen-s lists the two senders.
  logger_status  forged logger statuses (unsigned, another key) claiming every sample
           recorded, then the logger stopped 2 s, in a keyed lockstep loop paced by
           its logger: the plant rejects them and waits for the real logger; the
           log's judge (tools/loop_log.py) uses only the signed status.
  second_sensor  a second sender of PEA_SENSOR (a Python peer: unkeyed, then signed
           with the rig's key), mid-run of a lockstep loop: the controller detects
           it (second_sender), answers with enable 0 at the safe voltage and exits 3;
           the plant's run fails (lockstep_timeout, exit 3), the logger exits 6.

usage: control_trust.py CASE --build DIR --port N --out DIR"""
import argparse
import json
import os
import re
import signal
import struct
import subprocess
import sys
import time

import lcm
import pea

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tools"))
from pea_param import load_key, sign  # noqa: E402  (hashlib's BLAKE2b, independent of pea_auth.c)

fails = []
FORGED_INDEX = 2 ** 40


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        fails.append(what)


def start(cmd, **kw):
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)


def finish(proc, timeout_s, sig=None):
    """The exit code and stderr of proc, after sig (if given) and at most timeout_s."""
    if sig is not None and proc.poll() is None:
        proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        return None, err
    return proc.returncode, err


def make_key(out, name):
    path = os.path.join(out, name)
    if os.path.exists(path):
        os.remove(path)
    subprocess.run([os.path.join(ROOT, "tools", "keygen.sh"), path], check=True, stdout=subprocess.DEVNULL)
    return path


def modes(args, name, order, title=None):
    """(keyed, "keyed"/"unkeyed", a fresh key file or None, the log path) for each of
    order's keyed flags, the case's title printed first."""
    for keyed in order:
        mode = "keyed" if keyed else "unkeyed"
        if title:
            print(f"-- {title}, {mode}", flush=True)
        key = make_key(args.out, f"{name}.key") if keyed else None
        yield keyed, mode, key, os.path.join(args.out, f"{name}_{mode}.lcmlog")


def ini(out, name, text):
    path = os.path.join(out, name)
    with open(path, "w") as f:
        f.write(text)
    return path


class Net:
    """This process on the rig's LCM: what it hears (events, newest sample), and a
    sender of forgeries."""

    def __init__(self, url):
        self.lc = lcm.LCM(url)
        self.events, self.newest_k, self.heartbeats = [], -1, set()
        self.lc.subscribe("PEA_EVENT", self._event)
        self.lc.subscribe("PEA_SENSOR", self._sensor)
        self.lc.subscribe("PEA_HEARTBEAT", self._heartbeat)

    def _event(self, channel, data):
        try:
            e = pea.event_t.decode(data)
        except ValueError:
            return
        self.events.append((time.monotonic(), e.node, e.code, e.text, e.sample_index))

    def _sensor(self, channel, data):
        if len(data) < 36:
            return   # not a sample (garbage.py sends such)
        k = struct.unpack(">q", data[28:36])[0]  # sample_index, without decoding every sample
        if k < FORGED_INDEX:
            self.newest_k = max(self.newest_k, k)

    def _heartbeat(self, channel, data):
        try:
            self.heartbeats.add(pea.heartbeat_t.decode(data).node)
        except ValueError:
            pass   # not a heartbeat (garbage.py sends such)

    def until(self, pred, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not pred():
            self.lc.handle_timeout(20)
        return pred()

    def event(self, node, code):
        return next((e for e in self.events if e[1] == node and e[2] == code), None)


def read_log(path):
    """(channel, decoded) of every event of a log whose channel has a pea type."""
    types = {"PEA_SENSOR": pea.sensor_t, "PEA_COMMAND": pea.command_t, "PEA_EVENT": pea.event_t}
    out = []
    for ev in lcm.EventLog(path, "r"):
        t = types.get(ev.channel)
        if t:
            try:
                out.append((ev.channel, t.decode(ev.data)))
            except ValueError:
                pass
    return out


def forged_sensor(seq, utime):
    s = pea.sensor_t()
    s.utime, s.seq, s.source_id = utime, seq, 1
    s.sample_index, s.t_s, s.position_m[0], s.n_positions = FORGED_INDEX, FORGED_INDEX * 1e-4, 1e-3, 1
    return s.encode()


def forged_event(seq, code="run_complete"):
    e = pea.event_t()
    e.utime, e.seq, e.source_id = int(time.time() * 1e6), seq, 1
    e.node, e.severity, e.code, e.text, e.sample_index = "plant_sim", 0, code, "forged", 1
    return e.encode()


def forged_heartbeat(seq, node="controller"):
    h = pea.heartbeat_t()
    h.utime, h.seq, h.source_id = int(time.time() * 1e6), seq, 2
    h.node, h.state, h.uptime_us = node, 2, 1000000
    return h.encode()


class Rig:
    """logger, controller and plant_sim in lockstep with --exit-after-run."""

    def __init__(self, args, url, log, key, duration_s, plant_extra=()):
        self.args, self.url = args, url
        keyed = ["--key-file", key] if key else []
        b = args.build
        common = ["--lcm-url", url]
        if os.path.exists(log):
            os.remove(log)
        self.net = Net(url)
        self.logger = start([f"{b}/logger/logger", "-o", log, "--exit-after-run", *common, *keyed])
        check(self.net.until(lambda: "logger" in self.net.heartbeats, 15), "logger up")
        self.ctl = start([f"{b}/controller/controller", "--exit-after-run", *common, *keyed])
        self.plant = start([f"{b}/plant_sim/plant_sim", "--duration-s", str(duration_s), "--wait-for",
                            "controller,logger", *common, *(keyed or ["--insecure"]), *plant_extra])

    def end(self, plant_timeout_s=120, stop_others=False):
        """(exit code, stderr) of plant, controller, logger: the last two end at the
        plant's run_complete within 10 s (None: they did not), or, stop_others, are
        stopped by SIGTERM when the plant has ended."""
        deadline = time.monotonic() + plant_timeout_s
        while self.plant.poll() is None and time.monotonic() < deadline:
            self.net.lc.handle_timeout(50)
        plant = finish(self.plant, 5, signal.SIGTERM)
        self.net.until(lambda: False, 0.3)  # the last events
        sig = signal.SIGTERM if stop_others else None
        return plant, finish(self.ctl, 10, sig), finish(self.logger, 10, sig)


def first_line(err, word):
    return next((ln for ln in err.splitlines() if word in ln), "")


# ---- 17.3 ---------------------------------------------------------------------

def case_forged(args, url):
    measured = {}
    for keyed, mode, key, log in modes(args, "forged", (True, False), "forged sensor sample and run_complete"):
        n = int(round(args.duration_s / 1e-4))
        rig = Rig(args, url, log, key, args.duration_s)
        net = rig.net
        check(net.until(lambda: net.newest_k >= n // 4, 60), f"the loop runs ({mode}; sample {net.newest_k})")
        other_key = os.urandom(32)
        at_k = net.newest_k
        net.lc.publish("PEA_SENSOR", forged_sensor(10 ** 9, 0))
        if keyed:
            net.lc.publish("PEA_SENSOR", sign(other_key, "PEA_SENSOR", forged_sensor(10 ** 9 + 1, 0)))
            net.lc.publish("PEA_EVENT", forged_event(10 ** 9))
            net.lc.publish("PEA_EVENT", sign(other_key, "PEA_EVENT", forged_event(10 ** 9 + 1)))
        (prc, perr), (crc, cerr), (lrc, lerr) = rig.end()
        print("     plant_sim: " + first_line(perr, "signed commands") + first_line(perr, "fault"))
        check(prc == 0, f"plant_sim completed its run (exit {prc}) after the forgeries at sample {at_k}")
        check(crc == 0, f"controller exited {crc} (0: at the run's end)")
        check(lrc == 0, f"logger exited {lrc}")
        msgs = read_log(log)
        ends = [m for c, m in msgs if c == "PEA_EVENT" and m.node == "plant_sim" and m.code == "run_complete"
                and m.text != "forged"]
        check(len(ends) == 1, "the log holds the plant's real run_complete (the logger did not stop at the forged one)")
        samples = {m.sample_index for c, m in msgs if c == "PEA_SENSOR" and m.sample_index < FORGED_INDEX}
        check(samples == set(range(n + 1)), f"the log has every sample 0..{n} ({len(samples)})")
        answered = {m.sample_index for c, m in msgs if c == "PEA_COMMAND"}
        forged_answers = sum(1 for c, m in msgs if c == "PEA_COMMAND" and m.sample_index >= FORGED_INDEX)
        check(forged_answers == 0, f"no command answers the forged sample ({forged_answers}): accepted forgeries 0")
        check(set(range(n)) <= answered, "the controller answered every real sample")
        rejected = [e for e in net.events if e[1] == "controller" and e[2] == "sensor_rejected"]
        want = "rejected (unsigned)" if keyed else "out of window"  # the first told (one event a second)
        check(any(want in e[3] for e in rejected), f"controller: sensor_rejected event ({want}): "
              f"{rejected[0][3] if rejected else None}")
        if keyed:
            for node in ("controller", "logger"):
                ev = [e for e in net.events if e[1] == node and e[2] == "event_rejected"]
                check(bool(ev), f"{node}: event_rejected event for the forged run_complete "
                      f"({ev[0][3] if ev else None})")
        measured[mode] = {"forged_at_sample": at_k, "accepted_forgeries": forged_answers, "plant_exit": prc,
                          "samples_logged": len(samples)}

    print("-- forged heartbeats: a keyed plant waiting for the controller", flush=True)
    key = make_key(args.out, "forged.key")
    short = ini(args.out, "start_timeout.ini", "[run]\nstart_timeout_s = 2.0\n")
    net = Net(url)
    plant = start([f"{args.build}/plant_sim/plant_sim", "--lcm-url", url, "--key-file", key, "--config", short,
                   "--wait-for", "controller", "--duration-s", "0.1"])
    other_key = os.urandom(32)
    end = time.monotonic() + 3.0
    seq = 0
    while plant.poll() is None and time.monotonic() < end:
        net.lc.publish("PEA_HEARTBEAT", forged_heartbeat(seq))
        net.lc.publish("PEA_HEARTBEAT", sign(other_key, "PEA_HEARTBEAT", forged_heartbeat(seq + 1)))
        seq += 2
        net.lc.handle_timeout(100)
    rc, err = finish(plant, 10, signal.SIGTERM)
    net.until(lambda: False, 0.2)
    check(net.event("plant_sim", "run_start") is None, f"the plant did not start on {seq} forged heartbeats")
    check(rc == 3 and net.event("plant_sim", "start_timeout") is not None,
          f"... it timed out waiting for a real controller (exit {rc}, start_timeout)")
    hb = net.event("plant_sim", "heartbeat_rejected")
    check(hb is not None, f"... and told the rejections ({hb[3] if hb else None})")
    measured["heartbeats"] = {"forged": seq, "plant_started": net.event("plant_sim", "run_start") is not None}
    return measured


# ---- 17.4 ---------------------------------------------------------------------

def case_replay(args, url):
    measured = {}
    player = os.path.join(ROOT, ".venv", "bin", "lcm-logplayer")
    patience = ini(args.out, "replay_patience.ini",
                   "[run]\nstart_timeout_s = 3.0\nlockstep_timeout_s = 0.1\nlockstep_max_retries = 40\n")
    for keyed, mode, key, log in modes(args, "replay", (True, False)):
        auth = ["--key-file", key] if keyed else ["--insecure"]
        print(f"-- record a {mode} run", flush=True)
        rig = Rig(args, url, log, key, args.duration_s)
        (prc, _), (crc, _), (lrc, _) = rig.end()
        check(prc == 0 and crc == 0 and lrc == 0, f"recorded run: exits {prc}, {crc}, {lrc}")
        recorded = sum(1 for c, _ in read_log(log) if c == "PEA_COMMAND")

        if keyed:
            print("-- replay into a fresh keyed plant_sim waiting for the controller", flush=True)
            net = Net(url)
            plant = start([f"{args.build}/plant_sim/plant_sim", "--lcm-url", url, *auth, "--config", patience,
                           "--wait-for", "controller", "--duration-s", str(args.duration_s)])
            net.until(lambda: "plant_sim" in net.heartbeats, 10)
            play = start([player, "-l", url, "-e", "PEA_HEARTBEAT", log])
            rc, err = finish(plant, 30)
            finish(play, 10, signal.SIGTERM)
            net.until(lambda: False, 0.2)
            started = net.event("plant_sim", "run_start") is not None
            check(not started and rc == 3, f"the plant did not start on the replayed heartbeats (exit {rc}, "
                  f"start_timeout {net.event('plant_sim', 'start_timeout') is not None})")
            measured["heartbeats_started_plant"] = started

        print(f"-- replay {recorded} recorded commands into a fresh {mode} plant_sim started alone", flush=True)
        net = Net(url)
        plant = start([f"{args.build}/plant_sim/plant_sim", "--lcm-url", url, *auth, "--config", patience,
                       "--wait-for", "", "--duration-s", str(args.duration_s)])
        net.until(lambda: net.newest_k >= 0, 10)
        play = start([player, "-l", url, "-e", "PEA_COMMAND", log])
        rc, err = finish(plant, 60)
        finish(play, 10, signal.SIGTERM)
        net.until(lambda: False, 0.2)
        steps = [e for e in net.events if e[1] == "plant_sim" and e[2] == "lockstep_timeout"]
        rej = [e for e in net.events if e[1] == "plant_sim" and e[2] == "command_rejected"]
        print("     plant_sim: " + (first_line(err, "signed commands") or (rej[-1][3] if rej else "")))
        check(rc == 3 and steps and steps[0][4] == 0,
              f"the run failed at sample 0: no replayed command was taken (exit {rc}, lockstep_timeout at "
              f"{steps[0][4] if steps else None})")
        check(bool(rej) and "another run" in rej[0][3], f"the plant told the rejections "
              f"({rej[0][3] if rej else None})")
        accepted = None
        if keyed:
            line = first_line(err, "signed commands accepted")
            accepted = int(line.split("plant_sim: ")[1].split()[0]) if line else None
            check(accepted == 0, f"0 replayed commands accepted ({accepted} of {recorded})")
        measured[mode] = {"recorded_commands": recorded, "accepted": accepted, "plant_exit": rc}
    return measured


# ---- 17.5 ---------------------------------------------------------------------

def log_events(log):
    """(node, code, text, sample_index) of every PEA_EVENT in a log: the logger loses
    none (this process's own listener may, under a lockstep flood)."""
    return [(m.node, m.code, m.text, m.sample_index) for c, m in read_log(log) if c == "PEA_EVENT"]


def second_commander(log):
    """In the log's order (the network's, as the logger heard it): the newest sample
    when the second controller's first command came (keyed: a second signing session;
    unkeyed: a second answer to a sample), how many of its commands for the sample the
    plant awaited (not a backlog a starting controller answers late) came before
    plant_sim's second_sender event, how many of its commands came before that event,
    and the event."""
    newest, epochs, answered = -1, [], set()
    began, seconds, messages, event = None, 0, 0, None
    for c, m in read_log(log):
        if c == "PEA_SENSOR":
            newest = max(newest, m.sample_index)
        elif c == "PEA_COMMAND" and event is None:
            if m.auth_epoch and m.auth_epoch not in epochs:
                epochs.append(m.auth_epoch)
            second = m.auth_epoch == epochs[1] if len(epochs) > 1 else (not m.auth_epoch and m.sample_index in answered)
            answered.add(m.sample_index)
            if second:
                began = newest if began is None else began
                seconds += m.sample_index >= newest
                messages += 1
        elif c == "PEA_EVENT" and m.node == "plant_sim" and m.code == "second_sender" and event is None:
            event = (m.node, m.code, m.text, m.sample_index)
    return began, seconds, messages, event


def case_second(args, url):
    measured = {}
    b = args.build
    for keyed, mode, key, log in modes(args, "second", (False, True), "a second controller"):
        rig = Rig(args, url, log, key, 2.0)
        net = rig.net
        if keyed:  # the later one, mid-run, with the key
            net.until(lambda: net.newest_k >= 2000 or rig.plant.poll() is not None, 60)
        # (unkeyed: at once, before the plant has seen the first one's heartbeat, so
        # both answer from the first samples on)
        other = start([f"{b}/controller/controller", "--lcm-url", url, *(["--key-file", key] if key else [])])
        (prc, perr), _, (lrc, lerr) = rig.end(plant_timeout_s=60, stop_others=True)
        finish(other, 10, signal.SIGTERM)
        began, before, messages, ev = second_commander(log)
        lev = next((e for e in log_events(log) if e[0] == "logger" and e[1] == "second_sender"), None)
        check(prc == 3 and ev is not None, f"plant_sim: second_sender event, the run failed (exit {prc}): "
              f"{ev[2] if ev else perr[-600:]}")
        # What bounds the harm: the second controller's commands for the sample the plant
        # awaited before the event (from the log), the most it could have driven the plant
        # with. How many samples and messages that takes is measured, not bounded: a
        # second controller that is slow to send (a loaded machine), or a first one that
        # stalls while a keyed second answers (a newer signing session looks like its
        # restart until both send), moves the detection in samples, not the harm.
        lanes = [int(n) for n in re.findall(r"(\d+) messages", ev[2])] if ev else []
        later = min(lanes) if len(lanes) == 2 else None
        after = (ev[3] - began) if ev and began is not None else None
        check(after is not None and after >= 0 and before <= 3,
              f"{before} of the second controller's commands for the awaited sample before the event (<= 3); "
              f"detected {after} samples after its first came (at sample {began}), at its lane's message "
              f"{later} (plant_sim's count)")
        check(lev is not None, f"logger: second_sender event ({lev[2] if lev else None})")
        measured[mode] = {"second_from_sample": began, "detected_at_sample": ev[3] if ev else None,
                          "samples_until_detection": after, "second_commands_before": before,
                          "second_messages_before": messages, "plant_exit": prc}
        check(lrc == 6 and "two senders" in lerr, f"logger: exit {lrc} (6: the recorded run failed): "
              f"{first_line(lerr, 'two senders')}")

    print("-- ./hil doctor --listen-s: one, then two senders of PEA_COMMAND (Python peers)", flush=True)
    lc = lcm.LCM(url)

    def publish_for(seconds, series):
        proc = subprocess.Popen([sys.executable, os.path.join(ROOT, "tools", "doctor.py"), "--listen-s",
                                 str(seconds - 0.5), "--lcm-url", url], stdout=subprocess.PIPE, text=True)
        time.sleep(0.3)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for s in series:
                m = pea.command_t()
                m.utime, m.seq, m.source_id, m.sample_index = int(time.time() * 1e6), s[0], 2, s[0]
                lc.publish("PEA_COMMAND", m.encode())
                s[0] += 1
            time.sleep(0.002)
        out, _ = proc.communicate(timeout=30)
        return proc.returncode, out

    rc1, out1 = publish_for(2.0, [[0]])
    print("     " + "\n     ".join(ln for ln in out1.splitlines() if "PEA_COMMAND" in ln or "source" in ln))
    check(rc1 == 0 and "PEA_COMMAND: 1 sender" in out1, f"doctor: one sender on PEA_COMMAND (exit {rc1})")
    rc2, out2 = publish_for(2.0, [[0], [50000]])
    print("     " + "\n     ".join(ln for ln in out2.splitlines() if "PEA_COMMAND" in ln or "source" in ln))
    check(rc2 == 1 and "PEA_COMMAND: 2 senders" in out2 and "at once" in out2,
          f"doctor: two senders on PEA_COMMAND at once, a failure (exit {rc2})")
    measured["doctor"] = {"one": rc1, "two": rc2}
    return measured

ROGUE_SEQ0 = 500000   # the rogue's seq series, far from the plant's (its lane is its own)


def rogue_sample(k, seq, key, epoch):
    """A sample k as a second plant would send it: paced, at the loop's period; signed
    (key) in one session begun at epoch."""
    s = pea.sensor_t()
    s.utime, s.seq, s.source_id = int(k * 100), seq, 1
    s.sample_index, s.t_s, s.position_m[0], s.n_positions, s.status = k, k * 1e-4, 50e-6, 1, 8
    if key is None:
        return s.encode()
    s.auth_epoch = epoch
    return sign(key, "PEA_SENSOR", s.encode())


def case_second_sensor(args, url):
    measured = {}
    for keyed, mode, key_path, log in modes(args, "second_sensor", (False, True), "a second sender of PEA_SENSOR"):
        key = load_key(key_path) if keyed else None
        rig = Rig(args, url, log, key_path, 2.0)
        net = rig.net
        check(net.until(lambda: net.newest_k >= 2000, 60), f"the loop runs ({mode}; sample {net.newest_k})")
        # The rogue sends the sample the plant is about to send, every 2 ms, until the
        # controller has ended (or 5 s): the plant sends many between two of them.
        sent, seq, end, epoch = 0, ROGUE_SEQ0, time.monotonic() + 5, int(time.time() * 1e6)
        while rig.ctl.poll() is None and time.monotonic() < end:
            net.lc.publish("PEA_SENSOR", rogue_sample(net.newest_k + 1, seq, key, epoch))
            seq, sent = seq + 1, sent + 1
            net.until(lambda: False, 0.002)
        crc, cerr = finish(rig.ctl, 10)
        (prc, perr), _, (lrc, lerr) = rig.end(plant_timeout_s=60, stop_others=True)
        # In the log's order: the rogue's samples before the controller's event, and
        # the controller's commands from that event on.
        rogue_before, ev, after = 0, None, []
        for c, m in read_log(log):
            if c == "PEA_SENSOR" and m.seq >= ROGUE_SEQ0 and ev is None:
                rogue_before += 1
            elif c == "PEA_EVENT" and m.node == "controller" and m.code == "second_sender" and ev is None:
                ev = m
            elif c == "PEA_COMMAND" and ev is not None:
                after.append(m)
        check(ev is not None and ev.severity == 3 and "PEA_SENSOR" in ev.text,
              f"controller: fatal second_sender event ({ev.text if ev else None})")
        check(ev is not None and 2 <= rogue_before <= 3,
              f"detected at the rogue's sample {rogue_before} of {sent} sent (sample {ev.sample_index if ev else None})")
        check(len(after) >= 1 and all(not m.enable and m.voltage_V[0] == 0.0 for m in after),
              f"the controller's commands from the detection on: {len(after)}, all enable 0 at 0 V "
              f"({[(m.sample_index, m.enable, m.voltage_V[0]) for m in after][:4]})")
        check(crc == 3, f"controller: exit {crc} (3: the run failed)")
        check(prc == 3 and "lockstep_timeout" in perr, f"plant_sim: exit {prc}, the run failed: "
              f"{first_line(perr, 'lockstep_timeout') or perr[-300:]}")
        check(lrc == 6 and "two senders" in lerr, f"logger: exit {lrc} (6): {first_line(lerr, 'two senders')}")
        measured[mode] = {"rogue_samples_sent": sent, "detected_at_rogue_sample": rogue_before,
                          "detected_at_sample": ev.sample_index if ev else None, "safe_commands_after": len(after),
                          "controller_exit": crc, "plant_exit": prc, "logger_exit": lrc}
    return measured

def forged_logger_status(key=None):
    """A logger status claiming plant_sim's PEA_SENSOR all received (10^12): a plant
    paced by it would stop waiting for the logger. Unsigned, or signed with key."""
    st = pea.logger_status_t()
    st.utime, st.seq, st.source_id = int(time.time() * 1e6), 0, 6
    st.n_streams, st.channel, st.stream_source_id, st.received, st.gaps = 1, ["PEA_SENSOR"], [1], [10 ** 12], [0]
    if key is None:
        return st.encode()
    st.auth_epoch = int(time.time() * 1e6)
    return sign(key, "PEA_LOGGER_STATUS", st.encode())


def case_logger_status(args, url):
    """A keyed lockstep loop paced by its logger: two forged logger statuses (unsigned,
    another key), then the logger stopped. The plant must go on waiting for the real
    logger; the log's judge (tools/loop_log.py, as run_loop) uses only the signed status."""
    import loop_log
    ((_, _, key_path, log),) = modes(args, "logger_status", (True,), "forged logger status, then the logger stopped")
    key = load_key(key_path)
    rig = Rig(args, url, log, key_path, 3.0)
    net = rig.net
    check(net.until(lambda: net.newest_k >= 2000, 60), f"the loop runs (sample {net.newest_k})")
    net.lc.publish("PEA_LOGGER_STATUS", forged_logger_status())
    net.lc.publish("PEA_LOGGER_STATUS", forged_logger_status(os.urandom(32)))
    # The logger stopped at once: the plant may run at most its window ahead of what
    # the logger counted (PLANT_LOGGER_WINDOW_SAMPLES 1,000, and a status period); a
    # plant that believed the forgery runs on (stop looking once it is past twice that).
    at_k = net.newest_k
    rig.logger.send_signal(signal.SIGSTOP)
    net.until(lambda: net.newest_k - at_k > 2000 or rig.plant.poll() is not None, 2.0)
    ahead, running = net.newest_k - at_k, rig.plant.poll() is None
    rig.logger.send_signal(signal.SIGCONT)
    check(running and ahead <= 2000, f"with the logger stopped 2 s the plant ran {ahead} samples, from sample "
          f"{at_k} (at most its window of 1,000 and a status period; plant still running: {running})")
    net.until(lambda: net.event("plant_sim", "logger_status_rejected"), 10)
    rej = net.event("plant_sim", "logger_status_rejected")
    check(rej is not None, f"plant_sim: logger_status_rejected ({rej[3] if rej else None})")
    (prc, _), (crc, _), (lrc, lerr) = rig.end()
    check(prc == 0 and crc == 0 and lrc == 0, f"the run completed: exits plant {prc}, controller {crc}, logger {lrc} "
          f"{first_line(lerr, 'FAILED')}")
    statuses = [ev for ev in lcm.EventLog(log, "r") if ev.channel == "PEA_LOGGER_STATUS"]
    own = [ev for ev in statuses if struct.unpack(">i", ev.data[24:28])[0] == 4]
    check(own and all(loop_log.signed(key, ev.channel, ev.data) for ev in own),
          f"the logger's {len(own)} statuses in the log are signed with the key (checked with hashlib)")
    run = loop_log.read([log], channels=loop_log.JUDGED, key=key)
    verdict = loop_log.judge(run)
    n = int(round(3.0 / 1e-4))
    check(sorted(run.y) == list(range(n + 1)), f"every sample 0..{n} in the log ({len(run.y)})")
    check(run.logger_status_unsigned == 2 and run.logger_status is not None and run.logger_status.source_id == 4,
          f"judged with the key: {run.logger_status_unsigned} forged statuses set aside, the logger's own used")
    check(verdict.failures and "not signed with the rig's key" in verdict.failures[0] and len(verdict.failures) == 1,
          f"the run is judged failed for the forgeries alone: {verdict.failures}")
    return {"plant_ahead_while_logger_stopped": ahead, "forged_set_aside": run.logger_status_unsigned,
            "logger_statuses_signed": len(own), "exits": [prc, crc, lrc]}


def run_cases(doc, name, cases, duration_s):
    """The command line of a script of cases (CASE --build --port --out): runs one,
    writes what it measured to OUT/<name>_<case>.json; the exit code."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=list(cases))
    ap.add_argument("--build", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--duration-s", type=float, default=duration_s, help="simulated time of the lockstep runs")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    measured = cases[args.case](args, url)
    json.dump(measured, open(os.path.join(args.out, f"{name}_{args.case}.json"), "w"), indent=1)
    print(json.dumps(measured))
    print("FAILED: " + "; ".join(fails) if fails else "all as documented")
    return 1 if fails else 0


def main():
    return run_cases(__doc__, "control_trust", {"forged": case_forged, "replay": case_replay, "second": case_second,
                                                "second_sensor": case_second_sensor,
                                                "logger_status": case_logger_status}, 0.3)


if __name__ == "__main__":
    sys.exit(main())
