#!/usr/bin/env python3
"""Judges the recordings of vcan_scenario.py (run in the VM or netns) on the host.

  check_vcan.py CHECK --out DIR --dbc config/can/pea.dbc [--bridge-ini ...]

CHECK is one of:
  loop       the loop through the bridge tracked the sine after the first period
             (PEA_SENSOR vs PEA_REFERENCE): rms |r - y| within --max-rms-um and max
             within --max-error-um, on the samples the emulator produced on time (at
             least 30 % of those expected): in a TCG VM the emulator's clock stalls for
             tens of ms, then catches up with a burst of samples (flagged late) the
             controller cannot answer in time (measured idle: rms ~15 um, max ~70 um on
             a 200 um sine; untracked, rms is ~130 um)
  candump    every SAMPLE frame candump captured decodes with cantools and the DBC to
             the position daq_bridge published for it (matched by counter), and the
             SETPOINT frames while this script commanded 10 V and 50 V decode to them
  watchdog   after the controller's last command, the setpoints ramp to the safe
             voltage within N T + V / ramp (+ --slack-s) of the time the VM let the
             bridge run, and within N + V / (ramp T) (+ 2) setpoint frames, never faster
             than the ramp rate, with command_timeout and safe_reached events logged
  limits     no SETPOINT frame outside [min_V, max_V] or steeper than the slew limit;
             1e6 V gives max_V, -20 V gives min_V, NaN faults and nothing after it
             reaches the bus but the ramp to safe
  inject     the SAMPLE frame from cansend reached PEA_SENSOR; the error-passive frame
             (counters 0x88/0x99) and the bus-off frame show in PEA_BRIDGE_STATUS,
             with a bus_off event
  classic    the classic-CAN stage: only classic frames, SAMPLE frames decoded by
             cantools (pea.dbc) reached PEA_SENSOR; the CAN FD stages that follow: only
             FD frames with bit-rate switch, which cantools reads as FD (pea_fd.dbc)
  auth       the bridge required signed commands (auth_required) and the loop ran on
             the controller's; of the forged burst (unsigned, another key, replays)
             every one was counted by kind in PEA_BRIDGE_STATUS and none moved the
             setpoint off the signed 10 V
  bridge_kill  daq_bridge SIGKILLed at 60 V: the emulated amplifier's own watchdog
             brought its output (AMP_STATUS) to 0 V within watchdog_timeout_s + 60 V /
             ramp (+ slack) at a bounded dV/dt; the restarted bridge sent only Enable 0
             at safe_V, the amplifier stayed at 0 V until the signed re-arm, then 60 V
             reached the bus and the amplifier
  second     a second signed commander (its own signing session) joined the armed
             bridge: second_sender event, SETPOINT frames at safe_V after the ramp,
             arming refused from then on

Exit 0 pass, 1 fail, 77 skip (the scenario was skipped: no vcan on this machine).
"""
import argparse
import configparser
import json
import math
import os
import sys

SKIP = 77


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def load_ini(paths):
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",))
    for p in paths:
        cp.read(p)
    return cp


def read_lcm(path):
    import lcm
    from pea import sensor_t, reference_t, command_t, event_t, bridge_status_t, param_t
    types = {"PEA_SENSOR": sensor_t, "PEA_REFERENCE": reference_t, "PEA_COMMAND": command_t,
             "PEA_EVENT": event_t, "PEA_BRIDGE_STATUS": bridge_status_t, "PEA_PARAM": param_t}
    msgs = {k: [] for k in types}
    for ev in lcm.EventLog(path, "r"):
        t = types.get(ev.channel)
        if t:
            msgs[ev.channel].append((ev.timestamp * 1e-6, t.decode(ev.data)))
    return msgs


FD_KINDS = {}   # (t, name) -> flags nibble of a CAN FD frame (candump 'ID##F...'), None: classic


def read_candump(path, db, fd_db=None):
    """(t_s, name, signals) for each frame; error frames as ('ERROR', can_id). Classic
    frames decode with db, CAN FD frames ('ID##F<hex>') with fd_db; FD_KINDS records
    which each frame was."""
    frames = []
    for line in open(path):
        parts = line.split()
        if len(parts) != 3:
            continue
        t = float(parts[0].strip("()"))
        ident, rest = parts[2].split("#", 1)
        flags = None
        if rest.startswith("#"):
            flags, rest = int(rest[1], 16), rest[2:]
        can_id = int(ident, 16)
        payload = bytes.fromhex(rest)
        if len(ident) == 8 and can_id & 0x20000000:
            frames.append((t, "ERROR", {"id": can_id, "data": payload}))
            continue
        msg = (fd_db if flags is not None and fd_db is not None else db).get_message_by_frame_id(can_id)
        FD_KINDS[(t, msg.name)] = flags
        frames.append((t, msg.name, msg.decode(payload, decode_choices=False)))
    return frames


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("check", choices=["loop", "candump", "watchdog", "limits", "inject", "classic", "auth",
                                      "bridge_kill", "second", "params"])
    ap.add_argument("--out", required=True)
    ap.add_argument("--dbc", required=True)
    ap.add_argument("--fd-dbc", help="the CAN FD DBC (config/can/pea_fd.dbc) for the FD stages")
    ap.add_argument("--bridge-ini", action="append", default=[])
    ap.add_argument("--max-error-um", type=float, default=80.0)
    ap.add_argument("--max-rms-um", type=float, default=20.0)
    ap.add_argument("--slack-s", type=float, default=0.3)
    ap.add_argument("--settle-s", type=float, default=2.0, help="loop: skip the first reference period")
    args = ap.parse_args()

    sj = os.path.join(args.out, "scenario.json")
    if not os.path.exists(sj):
        if os.path.exists(os.path.join(args.out, "skipped")):
            print("SKIP: the vcan scenario was skipped (no vcan0 here: see its log)")
            return SKIP
        fail(f"no {sj}: the scenario did not run or crashed (see vcan_bridge_scenario's log)")
    sc = json.load(open(sj))
    print(f"scenario ran in {sc['mode']} mode")
    ini = load_ini(args.bridge_ini)
    sup = ini["supervisor"]
    can = ini["can"]
    T = 1.0 / float(can["setpoint_rate_Hz"])
    min_V, max_V, safe_V = float(sup["min_V"]), float(sup["max_V"]), float(sup["safe_V"])
    slew, ramp = float(sup["slew_V_per_s"]), float(sup["ramp_V_per_s"])
    n_timeout = int(sup["command_timeout_periods"])

    import cantools
    db = cantools.database.load_file(args.dbc)
    fd_db = cantools.database.load_file(args.fd_dbc) if args.fd_dbc else None
    msgs = read_lcm(os.path.join(args.out, "run.lcmlog"))
    frames = read_candump(os.path.join(args.out, "can.log"), db, fd_db)
    setpoints = [(t, s) for t, n, s in frames if n == "SETPOINT"]
    ph = sc["phases"]
    events = [(t, e.node, e.code) for t, e in msgs["PEA_EVENT"]]

    def hold_tail(v):
        """The setpoints of the last third (at least 5 frames) of the scenario's hold of v
        after arming: the hold lasts its time and at least 90 % of its setpoint periods in
        frames, so a stalled VM stretches it rather than leaving it without frames."""
        c = next(c for c in sc["commands"] if c["V"] == v and c["t"] > ph["armed"])
        vals = [s["Voltage"] for t, s in setpoints if c["t"] <= t <= c["t_end"]]
        return vals[-max(5, len(vals) // 3):] if len(vals) >= 5 else []

    if args.check == "loop":
        ref = {m.sample_index: m.position_m[0] for _, m in msgs["PEA_REFERENCE"]}
        loop = [m for t, m in msgs["PEA_SENSOR"] if ph["loop_start"] <= t < ph["kill"]]
        answered = [m for m in loop if m.sample_index in ref and m.t_s >= args.settle_s]
        expected = (ph["kill"] - ph["loop_start"] - args.settle_s) / T
        print(f"loop: {len(answered)} samples answered after t = {args.settle_s} s, of about {expected:.0f} sampled")
        if len(answered) < 0.3 * expected:
            fail(f"only {len(answered)} answered samples after the settling time in the loop phase (need 30 %)")
        # A VM the host stalls makes the emulator catch up with a burst of samples (flagged
        # late) the controller cannot answer in time: the bounds are judged on the samples
        # the emulator produced on time; their share is required, not excused.
        on_time = [abs(ref[m.sample_index] - m.position_m[0]) for m in answered if not m.status & 2]
        late_k = [m for m in loop if m.status & 2]
        errs = [abs(ref[m.sample_index] - m.position_m[0]) for m in answered]
        rms = lambda e: 1e6 * math.sqrt(sum(x * x for x in e) / len(e)) if e else math.nan
        print(f"loop: all answered samples rms |e| {rms(errs):.2f} um, max {1e6 * max(errs):.2f} um; "
              f"{len(late_k)} samples flagged late by the emulator; {len(on_time)} on time: rms |e| "
              f"{rms(on_time):.2f} um (bound {args.max_rms_um}), "
              f"max {1e6 * max(on_time or [math.nan]):.2f} um (bound {args.max_error_um}) on a 200 um sine")
        if len(on_time) < 0.3 * expected:
            fail(f"only {len(on_time)} of about {expected:.0f} samples on time: the emulated boards did not keep "
                 f"real time for the bounds to be judged (need 30 %)")
        if not rms(on_time) <= args.max_rms_um:
            fail(f"rms tracking error {rms(on_time):.2f} um on on-time samples above {args.max_rms_um} um")
        if not 1e6 * max(on_time) <= args.max_error_um:
            fail(f"max tracking error {1e6 * max(on_time):.2f} um on on-time samples above {args.max_error_um} um")
        if not any(c == "armed" for _, n, c in events if n == "daq_bridge"):
            fail("daq_bridge never armed in the loop")

    elif args.check == "candump":
        # SAMPLE frames vs PEA_SENSOR: the bridge's sample_index mod 65536 is the Counter
        # only if no frame was lost before the first; match by (counter, position) order.
        # The FD loop's bridge and emulator processes (the classic stage has its own).
        win = (ph["loop_start"], ph["bridge_kill"])
        sensor = [m for t, m in msgs["PEA_SENSOR"] if win[0] <= t < win[1]]
        samples = [s for t, n, s in frames if n == "SAMPLE" and win[0] <= t < win[1]]
        if len(samples) < 500:
            fail(f"only {len(samples)} SAMPLE frames in candump")
        first = samples[0]["Counter"]
        by_counter = {}
        for m in sensor:
            by_counter.setdefault((m.sample_index + first) & 0xFFFF, []).append(m.position_m[0])
        checked = 0
        for s in samples[:-1]:
            got = by_counter.get(s["Counter"])
            if got is None:
                continue
            if not any(abs(g - s["Displacement"]) <= 1e-12 for g in got):
                fail(f"SAMPLE counter {s['Counter']}: cantools decodes {s['Displacement']!r} m, "
                     f"daq_bridge published {got}")
            checked += 1
        if checked < 0.9 * len(samples):
            fail(f"only {checked} of {len(samples)} SAMPLE frames have a PEA_SENSOR message")
        print(f"candump: {checked} SAMPLE frames decode (cantools) to the published positions")
        for v in (10.0, 50.0, 120.0, 30.0):
            vals = hold_tail(v)
            if not vals or any(abs(x - v) > 1e-4 for x in vals):
                fail(f"SETPOINT frames at the end of the {v} V command decode to {sorted(set(vals))[:5]}")
            print(f"candump: {len(vals)} SETPOINT frames decode to {v} V as commanded")

    elif args.check == "watchdog":
        cmds = [(t, m) for t, m in msgs["PEA_COMMAND"] if m.source_id == 2 and t < ph["kill"] + 1.0]
        if not cmds:
            fail("no controller command in the log")
        t_last, sampled_last = cmds[-1][0], 1e-6 * cmds[-1][1].utime   # the sample it answered: before it was sent
        after = [(t, s) for t, s in setpoints if t_last <= t <= ph["safe_reached"] + 0.5]
        v0 = after[0][1]["Voltage"]
        safe = [t for t, s in after if abs(s["Voltage"] - safe_V) < 1e-9 and s["Enable"] == 0]
        if not safe:
            fail("the setpoint never reached the safe voltage with Enable 0 after the controller died")
        t_safe = safe[0] - t_last
        budget = n_timeout * T + abs(v0 - safe_V) / ramp
        # The bridge's own pace: the setpoint frames it sent from the last command to the
        # safe voltage (one a period; a stalled VM sends fewer, never more), and the time
        # it did not run at all (frame intervals beyond two periods), which a loaded
        # machine takes from the VM: the wall-clock bound is judged on the time it had.
        span = [t for t, s in setpoints if t_last < t <= safe[0]]
        budget_frames = n_timeout + math.ceil(abs(v0 - safe_V) / (ramp * T)) + 2
        stalled_s = sum(max(0.0, b - a - 2 * T) for a, b in zip([t_last] + span, span))
        print(f"watchdog: last command at {v0:.2f} V; safe {safe_V} V reached {t_safe:.3f} s later "
              f"(configured {n_timeout} x {T * 1e3:.0f} ms + {abs(v0 - safe_V):.1f} V / {ramp} V/s = "
              f"{budget:.3f} s, slack {args.slack_s} s), after {len(span)} setpoint frames (budget "
              f"{budget_frames}); the VM stalled the bridge for {stalled_s:.3f} s of it")
        if len(span) > budget_frames:
            fail(f"ramp to safe took {len(span)} setpoint frames, configured {budget_frames}")
        if t_safe - stalled_s > budget + args.slack_s:
            fail(f"ramp to safe took {t_safe:.3f} s ({t_safe - stalled_s:.3f} s without the VM's stalls), "
                 f"configured {budget:.3f} s")
        # The bridge holds the last command it tracked until it trips, then ramps: the
        # ramp is read from the bus, from the last frame at the held voltage to the first
        # at safe (the logger's times of the events come late when the VM stalls it).
        # Each step is within the ramp rate over the time the bridge had, so a jump
        # straight to safe passes only across a stall long enough to have ramped it.
        # The value held is the last command's (clamped), which a frame sent just after it
        # was logged may not carry yet (a loaded VM: the bridge read it after that tick).
        v_cmd = min(max(cmds[-1][1].voltage_V[0], min_V), max_V)
        quantum = max(d.get_message_by_name("SETPOINT").get_signal_by_name("Voltage").scale
                      for d in (db, fd_db) if d is not None)  # the frame carries it to the DBC's scale
        held = [i for i, (t, s) in enumerate(after) if t < safe[0] and abs(s["Voltage"] - v_cmd) <= quantum / 2 + 1e-9]
        if not held:
            fail(f"the setpoint did not hold the last command's {v_cmd:.2f} V before the ramp "
                 f"(the first frame after it: {v0:.2f} V)")
        ramp_frames = [(t, s) for t, s in after[held[-1]:] if t <= safe[0]]
        # No trip before the timeout: the bridge got the last command after its sample.
        t_ramp = ramp_frames[1][0]
        if t_ramp < sampled_last + (n_timeout - 1) * T:
            fail(f"the ramp began {t_ramp - sampled_last:.3f} s after the last command's sample, before the "
                 f"{n_timeout} x {T * 1e3:.0f} ms timeout")
        # The safety property is a bounded dV/dt: a frame's step may use the time since
        # the supervisor's previous update (at most one period before the previous frame)
        # when the VM stalled the loop, so the bound is ramp x max(frames x T, dt + T).
        for (t1, a), (t2, b) in zip(ramp_frames, ramp_frames[1:]):
            frames = (b["Counter"] - a["Counter"]) % 256 or 256
            allowed_V = ramp * max(frames * T, (t2 - t1) + T) + 1e-4
            if abs(b["Voltage"] - a["Voltage"]) > allowed_V:
                fail(f"setpoint step {a['Voltage']:.4f} -> {b['Voltage']:.4f} V in {1e3 * (t2 - t1):.1f} ms "
                     f"exceeds the ramp of {ramp} V/s ({allowed_V:.3f} V)")
        codes = [c for t, n, c in events if n == "daq_bridge" and t >= t_last]
        for need in ("command_timeout", "safe_reached"):
            if need not in codes:
                fail(f"no '{need}' event from daq_bridge after the controller died (got {codes})")
        print("watchdog: events command_timeout and safe_reached logged")

    elif args.check == "limits":
        if not setpoints:
            fail("no SETPOINT frames")
        for t, s in setpoints:
            if not (min_V - 1e-9 <= s["Voltage"] <= max_V + 1e-9) or not math.isfinite(s["Voltage"]):
                fail(f"SETPOINT {s['Voltage']} V outside [{min_V}, {max_V}] reached the bus")
        steps = 0
        for (t1, a), (t2, b) in zip(setpoints, setpoints[1:]):
            frames = (b["Counter"] - a["Counter"]) % 256 or 256  # frames candump missed count too
            # Bounded dV/dt, as for the ramp: a stalled loop's step covers dt + T at most.
            if abs(b["Voltage"] - a["Voltage"]) > slew * max(frames * T, (t2 - t1) + T) + 1e-4:
                fail(f"SETPOINT step {a['Voltage']} -> {b['Voltage']} V in {1e3 * (t2 - t1):.1f} ms "
                     f"above the slew limit of {slew} V/s")
            steps += 1
        hi, lo = hold_tail(1.0e6), hold_tail(-20.0)
        if not hi or any(abs(x - max_V) > 1e-9 for x in hi):
            fail(f"a 1e6 V command gave setpoints {sorted(set(hi))[:5]}, not {max_V} V")
        if not lo or any(abs(x - min_V) > 1e-9 for x in lo):
            fail(f"a -20 V command gave setpoints {sorted(set(lo))[:5]}, not {min_V} V")
        after_nan = [s for t, s in setpoints if ph["nan"] <= t <= ph["commands_end"]]
        rising = [(a["Voltage"], b["Voltage"]) for a, b in zip(after_nan, after_nan[1:])
                  if b["Voltage"] > a["Voltage"] + 1e-9]
        if rising:
            fail(f"after the NaN command the setpoint rose: {rising[:3]}")
        if not any(c == "non_finite_command" for t, n, c in events if n == "daq_bridge"):
            fail("no non_finite_command event")
        clamps = max(m.clamps for _, m in msgs["PEA_BRIDGE_STATUS"])
        print(f"limits: {len(setpoints)} SETPOINT frames within [{min_V}, {max_V}] V, {steps} steps within "
              f"{slew * T:g} V; 1e6 V -> {max_V} V, -20 V -> {min_V} V; NaN -> fault, only the ramp after "
              f"it; bridge_status.clamps = {clamps}")

    elif args.check == "params":
        runs = sc.get("params", [])
        if len(runs) != 4:
            fail(f"the params phase ran {len(runs)} of 4 ./hil param commands: {runs}")
        listed, got, loosen, tighten = runs
        if listed["rc"] != 0 or "supervisor.max_V" not in listed["out"] or "tighten" not in listed["out"]:
            fail(f"./hil param list daq_bridge: exit {listed['rc']}, no tighten-only supervisor.max_V: {listed['out'][:400]}")
        if got["rc"] != 0 or f"= {max_V:g} V" not in got["out"]:
            fail(f"./hil param get daq_bridge max_V: exit {got['rc']}: {got['out']} (the INI says {max_V:g} V)")
        if loosen["rc"] != 1 or "would loosen" not in loosen["out"]:
            fail(f"max_V 1000 while armed: exit {loosen['rc']}, not refused as a loosening: {loosen['out']}")
        if tighten["rc"] != 0 or "applied" not in tighten["out"]:
            fail(f"max_V 25 while armed: exit {tighten['rc']}, not applied: {tighten['out']}")
        tail = hold_tail(40.0)  # the 40 V hold after the restart's re-arm
        if not tail or any(abs(x - 25.0) > 1e-9 for x in tail):
            fail(f"a 40 V command after max_V 25 gave setpoints {sorted(set(tail))[:5]}, not 25 V")
        print(f"params: ./hil param listed supervisor.max_V tighten-only, refused 1000 V armed, applied 25 V "
              f"(40 V commands reached the bus at 25 V, {len(tail)} frames)")

    elif args.check == "inject":
        if not any(abs(m.position_m[0] - 0.123456789) < 1e-12 for t, m in msgs["PEA_SENSOR"] if t >= ph["inject_sample"]):
            fail("the SAMPLE frame 110#15CD5B07D2040000 from cansend did not reach PEA_SENSOR as 0.123456789 m")
        print("inject: cansend 110#15CD5B07D2040000 reached PEA_SENSOR as 0.123456789 m")
        st = [m for t, m in msgs["PEA_BRIDGE_STATUS"] if t >= ph["inject_errors"]]
        passive = [m for m in st if m.can_state == 2]
        if not passive or passive[0].tx_error_count != 0x88 or passive[0].rx_error_count != 0x99:
            fail("no bridge_status with can_state 2 (error-passive) and counters 136/153 after the error frame")
        off = [m for m in st if m.can_state == 3]
        if not off or off[0].error_frames < 2:
            fail("no bridge_status with can_state 3 (bus-off) after the bus-off error frame")
        codes = [c for t, n, c in events if n == "daq_bridge" and t >= ph["inject_errors"]]
        for need in ("can_error_passive", "bus_off"):
            if need not in codes:
                fail(f"no '{need}' event (got {codes})")
        if st[-1].can_state != 0:
            fail("CAN_ERR_RESTARTED did not bring can_state back to 0")
        print(f"inject: error-passive (tec {passive[0].tx_error_count}, rec {passive[0].rx_error_count}), "
              f"bus-off (error_frames {off[0].error_frames}) and restart shown in bridge_status; events {codes}")

    elif args.check == "classic":
        if fd_db is None:
            fail("--fd-dbc is needed")
        c0, c1 = ph["classic_start"], ph["classic_end"]
        data = [(t, n, s) for t, n, s in frames if n != "ERROR"]
        classic = [(t, n, s) for t, n, s in data if c0 <= t <= c1 + 0.2]
        fd_stage = [(t, n, s) for t, n, s in data if t >= ph["loop_start"]]
        if any(FD_KINDS[(t, n)] is not None for t, n, _ in classic):
            fail("a CAN FD frame in the classic stage")
        # candump's flags nibble: 1 BRS, 2 ESI, 4 FDF (kernels >= 6.0 set it on FD frames).
        wrong = [(t, n, FD_KINDS[(t, n)]) for t, n, _ in fd_stage
                 if FD_KINDS[(t, n)] is None or not FD_KINDS[(t, n)] & 1]
        # The cansend-injected SAMPLE frame is FD too; nothing classic after the stage.
        if wrong:
            fail(f"{len(wrong)} frames of the CAN FD stages are not FD with BRS, e.g. {wrong[:3]}")
        if not all(m.is_fd for m in fd_db.messages) or any(m.is_fd for m in db.messages):
            fail("cantools does not read pea_fd.dbc as CAN FD (VFrameFormat) and pea.dbc as classic")
        expected = (c1 - c0) * float(can["sample_rate_Hz"])
        samples = [s for t, n, s in classic if n == "SAMPLE"]
        if len(samples) < 0.5 * expected:
            fail(f"only {len(samples)} classic SAMPLE frames in {c1 - c0:.1f} s (about {expected:.0f} expected)")
        published = {round(m.position_m[0], 12) for t, m in msgs["PEA_SENSOR"] if c0 <= t <= c1 + 0.3}
        matched = sum(1 for s in samples if round(s["Displacement"], 12) in published)
        if matched < 0.9 * len(samples):
            fail(f"only {matched} of {len(samples)} classic SAMPLE frames reached PEA_SENSOR with cantools' value")
        setpoints_c = [s for t, n, s in classic if n == "SETPOINT"]
        if not setpoints_c or any(s["Enable"] != 0 for s in setpoints_c):
            fail("the classic stage's bridge (never armed) sent no SETPOINT frames, or armed ones")
        print(f"classic: {len(classic)} classic frames in the classic stage ({len(samples)} SAMPLE, {matched} "
              f"reached PEA_SENSOR as cantools decodes them, {len(setpoints_c)} SETPOINT with Enable 0); "
              f"{len(fd_stage)} CAN FD frames with BRS after it, all read with pea_fd.dbc (is_fd)")

    elif args.check == "auth":
        st = msgs["PEA_BRIDGE_STATUS"]
        in_loop = [m for t, m in st if ph["loop_start"] <= t < ph["kill"]]
        if not in_loop or not all(m.auth_required == 1 for m in in_loop):
            fail("daq_bridge did not require signed commands in the loop (auth_required)")
        signed = [m for t, m in msgs["PEA_COMMAND"] if ph["loop_start"] <= t < ph["kill"] and m.source_id == 2]
        if not signed or not all(m.mac_0 != 0 or m.mac_1 != 0 for m in signed):
            fail("the controller's commands in the loop were not signed")
        before = [m for t, m in st if t < ph["auth_start"]]
        after = [m for t, m in st if ph["auth_end"] <= t < ph["bridge_kill"]]
        if not before or not after:
            fail("no bridge_status around the forged burst")
        b0, b1 = before[-1], after[-1]
        got = {"unsigned": b1.auth_unsigned - b0.auth_unsigned, "other_key": b1.auth_bad_mac - b0.auth_bad_mac,
               "replayed": b1.auth_replayed - b0.auth_replayed}
        sent = sc["forged"]
        print(f"auth: forged commands sent {sent}; rejected and counted in bridge_status {got}")
        # Nobody else sends unsigned or foreign-key commands: those counts are exact. A
        # signed command of this script that a VM stall made older than the bridge's 2 s
        # freshness bound is counted as replayed too, so replays are at least those sent.
        if got["unsigned"] != sent["unsigned"] or got["other_key"] != sent["other_key"] or \
                got["replayed"] < sent["replayed"]:
            fail(f"rejections counted {got} differ from the forged commands sent {sent}")
        burst = [(t, s) for t, s in setpoints if ph["auth_start"] <= t <= ph["auth_end"]]
        off = [(t, s["Voltage"], s["Enable"]) for t, s in burst if abs(s["Voltage"] - 10.0) > 1e-4 or s["Enable"] != 1]
        if len(burst) < 10 or off:
            fail(f"during the forged burst {len(burst)} SETPOINT frames, not all the signed 10 V: {off[:3]}")
        print(f"auth: {len(burst)} SETPOINT frames during the burst, all the signed 10 V (none at the forged 100 V); "
              f"the loop ran on {len(signed)} signed controller commands")

    elif args.check == "second":
        t0, t1 = ph["second_start"], ph["second_end"]
        det = [t for t, n, c in events if n == "daq_bridge" and c == "second_sender" and t0 <= t <= t1]
        if not det:
            fail("daq_bridge did not report the second signed commander (second_sender event)")
        t_det = det[0]
        # From the detection on the setpoint only falls (the ramp: its pace is the VM's),
        # reaches safe (safe_reached) and stays there until the stage ends.
        ramp_down = [(t, s["Voltage"]) for t, s in setpoints if t_det <= t <= t1]
        rises = [(round(t2 - t_det, 3), a, b) for (_, a), (t2, b) in zip(ramp_down, ramp_down[1:]) if b > a + 1e-6]
        if rises:
            fail(f"after second_sender the setpoint rose: {rises[:3]}")
        safe_at = [t for t, n, c in events if n == "daq_bridge" and c == "safe_reached" and t_det <= t <= t1]
        if not safe_at:
            fail("after second_sender the bridge did not reach safe (safe_reached) within the stage")
        after = [(t, s) for t, s in setpoints if safe_at[0] <= t <= t1]
        bad = [(round(t - t_det, 3), s["Voltage"], s["Enable"]) for t, s in after if abs(s["Voltage"] - safe_V) > 1e-6]
        if len(after) < 10 or bad:
            fail(f"after safe_reached: {len(after)} SETPOINT frames, not all at safe {safe_V} V: {bad[:3]}")
        acks = [m.result for t, m in msgs["PEA_PARAM"] if m.is_ack and m.name == "arm" and m.request_id >= 90]
        if not acks or any(r == 0 for r in acks):
            fail(f"arming after the second commander was not refused: acknowledgements {acks}")
        print(f"second: second_sender {1e3 * (t_det - t0):.0f} ms after the second commander began; safe "
              f"{1e3 * (safe_at[0] - t_det):.0f} ms later, then {len(after)} SETPOINT frames at {safe_V} V; "
              f"arming refused {acks}")

    elif args.check == "bridge_kill":
        emu = ini["emulator"]
        wd_s, wd_ramp = float(emu["watchdog_timeout_s"]), float(emu["watchdog_ramp_V_per_s"])
        tk, tr = ph["bridge_kill"], ph["bridge_restart"]
        amp = [(t, s) for t, n, s in frames if n == "AMP_STATUS" and t >= ph["commands_end"]]
        # The amplifier's last report before the kill (the scenario kills once the bridge
        # has seen it above 55 V; a VM stall may leave a gap before the kill).
        at_kill = [s["OutputVoltage"] for t, s in amp if t <= tk]
        if not at_kill or not at_kill[-1] > 50.0:
            fail(f"the amplifier was not near 60 V when daq_bridge was killed: last reports {at_kill[-3:]} V "
                 f"(the scenario saw it above 55 V: {sc['seen'].get('amp_60V_before_kill')})")
        v_kill = at_kill[-1]
        if any(t for t, n, _ in frames if n == "SETPOINT" and tk + 0.05 < t < tr):
            fail("SETPOINT frames while daq_bridge was dead")
        safe = [t for t, s in amp if tk < t < tr + 0.5 and s["OutputVoltage"] <= 0.5]
        if not safe:
            fail("the emulated amplifier's watchdog never brought its output to 0 V after daq_bridge died")
        t_safe = safe[0] - tk
        budget = wd_s + v_kill / wd_ramp
        print(f"bridge_kill: amplifier at {v_kill:.2f} V when daq_bridge was killed; its own watchdog reached "
              f"<= 0.5 V {t_safe:.3f} s later (configured {wd_s} s + {v_kill:.1f} V / {wd_ramp} V/s = {budget:.3f} s, "
              f"slack {args.slack_s} s)")
        if t_safe > budget + args.slack_s:
            fail(f"the board watchdog took {t_safe:.3f} s, configured {budget:.3f} s")
        if t_safe < wd_s - 0.05:
            fail(f"the amplifier dropped {t_safe:.3f} s after the kill, before its watchdog timeout {wd_s} s")
        down = [(t, s) for t, s in amp if tk <= t <= safe[0]]
        a_T = 1.0 / float(can["amplifier_status_rate_Hz"])
        for (t1, a), (t2, b) in zip(down, down[1:]):
            if a["OutputVoltage"] - b["OutputVoltage"] > wd_ramp * (t2 - t1 + a_T) + 0.5:
                fail(f"amplifier output fell {a['OutputVoltage']:.2f} -> {b['OutputVoltage']:.2f} V in "
                     f"{1e3 * (t2 - t1):.1f} ms, faster than the watchdog ramp {wd_ramp} V/s")
        if not any(s["Faults"] & 4 for t, s in amp if safe[0] <= t < tr):
            fail("AMP_STATUS did not flag the setpoint timeout (Faults bit 4) while the watchdog held the output")
        acks = [t for t, m in msgs["PEA_PARAM"] if m.is_ack and m.name == "arm" and m.result == 0
                and m.request_id >= 80 and t > tr]
        if not acks:
            fail("the restarted daq_bridge never acknowledged the signed re-arm")
        t_arm = acks[0]
        if t_arm < ph["rearm_request"]:
            fail("the restarted daq_bridge armed before it was asked to")
        # Until the arm request (the ack may reach the logger after the first armed frame).
        cmds = [t for t, m in msgs["PEA_COMMAND"] if tr < t < ph["rearm_request"] and abs(m.voltage_V[0] - 60.0) < 1e-9]
        disarmed = [(t, s) for t, s in setpoints if tr < t < ph["rearm_request"]]
        if len(cmds) < 50 or len(disarmed) < 10:
            fail(f"between restart and re-arm: {len(cmds)} 60 V commands, {len(disarmed)} SETPOINT frames (too few)")
        bad = [(t - tr, s["Voltage"], s["Enable"]) for t, s in disarmed
               if s["Enable"] != 0 or abs(s["Voltage"] - safe_V) > 1e-9]
        if bad:
            fail(f"a setpoint reached the bus before the re-arm: {bad[:3]}")
        amp_dis = [s["OutputVoltage"] for t, s in amp if tr < t < ph["rearm_request"]]
        if not amp_dis or max(amp_dis) > 0.5:
            fail(f"the amplifier left 0 V before the re-arm (max {max(amp_dis or [float('nan')]):.2f} V)")
        starts = [t for t, n, c in events if n == "daq_bridge" and c == "bridge_start" and t > tr]
        st_after = [m for t, m in msgs["PEA_BRIDGE_STATUS"] if tr < t < ph["rearm_request"]]
        if not starts or not st_after or any(m.safety_state != 0 for m in st_after):
            fail("the restarted daq_bridge did not come up and stay disarmed (bridge_start, safety_state 0)")
        armed_sp = [(t, s) for t, s in setpoints if t_arm <= t <= ph["bridge_kill_end"] and s["Enable"] == 1
                    and abs(s["Voltage"] - 60.0) < 1e-4]
        amp_back = [t for t, s in amp if t_arm <= t <= ph["bridge_kill_end"] + 0.1 and s["OutputVoltage"] > 55.0]
        if not armed_sp or not amp_back:
            fail("after the signed re-arm 60 V did not reach the bus and the amplifier")
        print(f"bridge_kill: restarted disarmed; {len(cmds)} signed 60 V commands in {ph['rearm_request'] - tr:.1f} s "
              f"and {len(disarmed)} SETPOINT frames, all Enable 0 at {safe_V} V, amplifier max {max(amp_dis):.3f} V; "
              f"re-armed (signed PEA_PARAM) {t_arm - ph['rearm_request']:.3f} s after the request, 60 V on the bus "
              f"{armed_sp[0][0] - t_arm:.3f} s and the amplifier above 55 V {amp_back[0] - t_arm:.3f} s after it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
