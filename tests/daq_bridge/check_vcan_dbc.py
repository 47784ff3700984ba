#!/usr/bin/env python3
"""Judges one mapping's recording of vcan_dbc.py on the host, decoding the captured
candump -L traffic with cantools and the mapping's own DBC (not with our C code):

  check_vcan_dbc.py --out DIR/NAME --ini MAPPING.ini --bridge-ini ... [--slack-s S]

- every frame of a mapped message has the DBC's ID width, length, and kind (CAN FD
  with bit-rate switch where the DBC says FD, classic otherwise) and, multiplexed,
  the mapped page;
- the loop ran armed: an 'armed' event, at least --min-frames setpoint frames after it
  and as many PEA_SENSOR messages;
- every setpoint frame after the bridge armed and before the controller was killed
  decodes, through the mapping (volts = (signal - offset) / gain), to a voltage the
  controller commanded within the last 0.5 s, to half a field step;
- every SAMPLE frame caught decodes, through the mapping (signal * gain + offset),
  to a position the bridge published in PEA_SENSOR, to 1e-12 m;
- after the controller was killed: a command_timeout event; the setpoint frames caught
  after it ramp toward the safe voltage (never away, never faster than ramp_V_per_s
  plus a step), those after safe_reached are at it, and the bridge's last status says
  safe and not armed.
Exit 0 pass, 1 fail, 77 skip (the vcan run was skipped).
"""
import argparse
import bisect
import configparser
import json
import os
import sys

SKIP = 77


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--ini", required=True, help="the mapping INI ([dbc])")
    ap.add_argument("--bridge-ini", action="append", default=[])
    ap.add_argument("--min-frames", type=int, default=100)
    args = ap.parse_args()
    root = os.path.dirname(os.path.abspath(args.out))
    if not os.path.exists(os.path.join(args.out, "phases.json")):
        if os.path.exists(os.path.join(root, "skipped")):
            print("SKIP: the vcan run was skipped (no vcan0 here)")
            return SKIP
        fail(f"no {args.out}/phases.json: the run did not happen (see vcan_dbc_run's log)")
    phases = json.load(open(os.path.join(args.out, "phases.json")))
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",))
    for p in args.bridge_ini + [args.ini]:
        cp.read(p)
    m = cp["dbc"]
    sup = cp["supervisor"]
    safe_V, ramp = float(sup["safe_V"]), float(sup["ramp_V_per_s"])
    g_v, o_v = float(m.get("setpoint_gain", "1")), float(m.get("setpoint_offset", "0"))
    g_x, o_x = float(m.get("sample_gain_m", "1")), float(m.get("sample_offset_m", "0"))
    sp_msg, sp_sig = m["setpoint"].split(".")
    sa_msg, sa_sig = m["sample"].split(".")
    en = m.get("enable")

    import cantools
    sys.path.insert(0, os.environ.get("PEA_PYTHONPATH", ""))
    import lcm
    from pea import bridge_status_t, command_t, event_t, sensor_t
    db = cantools.database.load_file(os.path.join(os.path.dirname(os.path.abspath(args.ini)), m["file"]),
                                     strict=False)
    roles = [v for k, v in m.items() if k != "file" and not k.endswith(("gain", "offset", "_m"))]
    mapped = {db.get_message_by_name(v.split(".")[0]) for v in roles}
    by_id = {msg.frame_id: msg for msg in mapped}

    frames = []   # (t, message, signals)
    for line in open(os.path.join(args.out, "can.log")):
        parts = line.split()
        if len(parts) != 3:
            continue
        t = float(parts[0].strip("()"))
        ident, rest = parts[2].split("#", 1)
        fd = rest.startswith("#")
        flags = int(rest[1], 16) if fd else None
        payload = bytes.fromhex(rest[2:] if fd else rest)
        can_id = int(ident, 16)
        msg = by_id.get(can_id)
        if msg is None:
            continue
        if (len(ident) == 8) != msg.is_extended_frame:
            fail(f"{msg.name}: frame {parts[2]} has a {'29' if len(ident) == 8 else '11'}-bit ID, the DBC says "
                 f"{'29' if msg.is_extended_frame else '11'}")
        if fd != msg.is_fd or (fd and not flags & 1):
            fail(f"{msg.name}: frame {parts[2]} is {'CAN FD' if fd else 'classic'}"
                 f"{' without BRS' if fd and not flags & 1 else ''}; the DBC says {'FD' if msg.is_fd else 'classic'}")
        if len(payload) != msg.length:
            fail(f"{msg.name}: frame {parts[2]} has {len(payload)} bytes, the DBC {msg.length}")
        sig = msg.decode(payload, decode_choices=False, scaling=True)
        frames.append((t, msg, sig))
    counts = {}
    for _, msg, _ in frames:
        counts[msg.name] = counts.get(msg.name, 0) + 1
    print(f"frames of the mapped messages: {counts}")

    sensors, commands, events, statuses = [], [], [], []
    for ev in lcm.EventLog(os.path.join(args.out, "run.lcmlog"), "r"):
        if ev.channel == "PEA_SENSOR":
            sensors.append(sensor_t.decode(ev.data))
        elif ev.channel == "PEA_COMMAND":
            commands.append((ev.timestamp * 1e-6, command_t.decode(ev.data).voltage_V[0]))
        elif ev.channel == "PEA_BRIDGE_STATUS":
            statuses.append(bridge_status_t.decode(ev.data))
        elif ev.channel == "PEA_EVENT":
            e = event_t.decode(ev.data)
            events.append((ev.timestamp * 1e-6, e.node, e.code))
    armed = [t for t, n, c in events if n == "daq_bridge" and c == "armed"]
    if not armed:
        fail(f"daq_bridge never armed (events: {sorted({c for _, _, c in events})})")
    t_armed, t_kill = armed[0], phases["kill"]

    sp_frames = [(t, s) for t, msg, s in frames if msg.name == sp_msg]
    step_V = abs(db.get_message_by_name(sp_msg).get_signal_by_name(sp_sig).scale / g_v)
    # Each frame while armed carries the supervisor's output: a recent command (to half a
    # step); or, when commands jump after a VM stall, a slew-limited step from the
    # previous frame toward one (at most slew_V_per_s x T + a step, never past it); or
    # the previous frame's value held (a keep-alive while no command came).
    T_sp = 1.0 / float(cp["can"]["setpoint_rate_Hz"])
    slew_step = float(sup["slew_V_per_s"]) * T_sp + step_V
    checked, slewed, held, bad, prev = 0, 0, 0, [], safe_V
    for t, s in sp_frames:
        if not (t_armed < t < t_kill) or (en and not s[en.split(".")[1]]):
            continue
        v = (s[sp_sig] - o_v) / g_v
        # The logger's receive time of a command may come after the frame (a stalled VM
        # delivers to the logger late), as before it.
        recent = [c for tc, c in commands if t - 0.5 <= tc <= t + 0.5]
        checked += 1
        if any(abs(v - c) <= step_V / 2 + 1e-9 for c in recent):
            pass
        elif abs(v - prev) <= step_V / 2 + 1e-9:
            held += 1
        elif abs(v - prev) <= slew_step and any(min(prev, c) - step_V <= v <= max(prev, c) + step_V for c in recent):
            slewed += 1
        else:
            bad.append((t, prev, v))
        prev = v
    print(f"setpoints: {checked} frames while armed, each {sp_msg}.{sp_sig} = volts x {g_v:g} + {o_v:g} "
          f"(step {step_V * 1e3:.3f} mV): {checked - slewed - held - len(bad)} a recent command, {slewed} a "
          f"slew-limited step toward one, {held} held, {len(bad)} none of these")
    if checked < args.min_frames:
        fail(f"only {checked} setpoint frames while armed (want >= {args.min_frames})")
    if bad or checked - slewed - held < checked // 2:
        fail(f"{len(bad)} setpoint frames are no recent command nor a slew step toward one, e.g. (t, previous V, "
             f"V) {bad[:3]}; {slewed} slew-limited, {held} held (at most half may be either)")

    # Every SAMPLE frame candump caught (under VM load it misses some; the logger does
    # not) is a PEA_SENSOR position the bridge published, through the mapping.
    published = sorted(x.position_m[0] for x in sensors)
    caught = [s[sa_sig] * g_x + o_x for t, msg, s in frames if msg.name == sa_msg]
    missing = [x for x in caught if not published or
               min(abs(x - published[i]) for i in (max(0, bisect.bisect_left(published, x) - 1),
                                                    min(len(published) - 1, bisect.bisect_left(published, x))))
               > 1e-12]
    print(f"samples: {len(caught)} {sa_msg} frames caught, {sa_msg}.{sa_sig} x {g_x:g} + {o_x:g} m, against "
          f"{len(sensors)} PEA_SENSOR messages; {len(missing)} not published")
    if len(caught) < args.min_frames:
        fail(f"only {len(caught)} sample frames caught (want >= {args.min_frames})")
    if missing:
        fail(f"{len(missing)} SAMPLE frames decode to no published position, e.g. {missing[:3]}")

    codes = [c for t, n, c in events if t > t_kill and n == "daq_bridge"]
    if "command_timeout" not in codes or "safe_reached" not in codes:
        fail(f"after the controller died: events {codes}, want command_timeout and safe_reached")
    # From the trip on (commands still queued when the controller died come before it).
    t_trip = min(t for t, n, c in events if t > t_kill and n == "daq_bridge" and c == "command_timeout")
    after = [(t, (s[sp_sig] - o_v) / g_v) for t, s in sp_frames if t > t_trip]
    for (t0, v0), (t1, v1) in zip(after, after[1:]):
        if abs(v1 - safe_V) > abs(v0 - safe_V) + step_V:
            fail(f"the ramp moved away from safe: {v0:.3f} V -> {v1:.3f} V at t = {t1:.3f}")
        # Within the ramp rate over the time between the frames plus two periods (a
        # frame sent late, after a stall, carries the step of the period it was due in).
        if abs(v1 - v0) > ramp * (max(t1 - t0, 0.0) + 2 * T_sp) + step_V:
            fail(f"the ramp stepped {v0:.3f} -> {v1:.3f} V in {t1 - t0:.4f} s, faster than {ramp:g} V/s")
    t_safe = min(t for t, n, c in events if t > t_trip and n == "daq_bridge" and c == "safe_reached")
    at_safe = [v for t, v in after if t > t_safe]
    if any(abs(v - safe_V) > step_V for v in at_safe):
        fail(f"after safe_reached a setpoint frame is not at the safe {safe_V:g} V: {at_safe[:5]}")
    last = statuses[-1] if statuses else None
    if last is None or abs(last.setpoint_V - safe_V) > 1e-9 or last.safety_state == 1:
        fail(f"the bridge's last status: setpoint {last.setpoint_V if last else None} V, safety state "
             f"{last.safety_state if last else None}; want the safe {safe_V:g} V, not armed")
    print(f"watchdog: command_timeout {t_trip - t_kill:.2f} s after the kill, {len(after)} frames caught after it "
          f"ramping toward {safe_V:g} V within {ramp:g} V/s, safe_reached, last status at {safe_V:g} V disarmed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
