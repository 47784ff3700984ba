#!/usr/bin/env python3
"""Judges device_loop.py's recording on the host: the closed loop through board_emulator
as CiA 401 modules and daq_bridge as CANopen master.

  device_check_loop.py --out DIR --rig-ini config/canopen/bridge_canopen.ini
                       --max-rms-um R --max-error-um E

The CAN side is decoded here from CiA 301/401 (INT16 PDOs, heartbeats) with python-can's
candump reader, the node ids and gains read from the rig's INI with configparser; the LCM
side with the stock lcm.EventLog. Fails (one line, exit 1) unless:
- every process exited 0 (daq_bridge, board_emulator, controller, logger);
- the bridge armed and raised no warning or fault while the loop ran (a run that lost
  control is a failed run), and the modules stayed operational (heartbeats 0x05);
- nothing was lost: PEA_SENSOR sample indices 0..N, each once; the AI node's TPDOs on the
  bus are, one for one and in order, the positions the bridge published (raw x
  sample_gain_m + offset, to 1e-12 m); board_emulator saw every SYNC candump saw and
  answered each with one TPDO, and the bridge's last PEA_BRIDGE_STATUS counts those SYNCs
  and TPDOs, as many missed as the bus shows late (to 2 %), no EMCY, no node lost; the log holds every PEA_SENSOR and
  PEA_COMMAND seq and the logger dropped none;
- each RPDO the bridge sent while armed is, through setpoint_gain and offset, to half a
  count, the next command the controller sent (in its order, in the half second before),
  or the RPDO before it again, or (at most 15 % of them) a slew-limited step toward a command;
- the tracking error |r(k) - y(k)| after the first reference period is within the bounds
  (rms and max), near what a loaded 2-core host gives (docs/faults.md).
Exit 0 pass, 1 fail, 77 skip (the vcan run was skipped)."""
import argparse
import configparser
import json
import math
import os
import re
import sys

SKIP = 77


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def int16(data):
    return int.from_bytes(data[:2], "little", signed=True)


def rig(path):
    """The [canopen] keys the check needs, as the INI gives them (';' comments)."""
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",))
    if not ini.read(path):
        fail(f"cannot read {path}")
    co = ini["canopen"]
    return (int(co["ao_node"]), int(co["ai_node"]), float(co["setpoint_gain"]), float(co["setpoint_offset"]),
            float(co["sample_gain_m"]), float(co["sample_offset_m"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--rig-ini", required=True, help="config/canopen/bridge_canopen.ini: nodes and gains")
    ap.add_argument("--settle-s", type=float, default=10.0, help="the first reference period (0.1 Hz)")
    ap.add_argument("--rate-Hz", type=float, default=10.0, help="the SYNC rate (vcan_canopen.ini)")
    ap.add_argument("--max-rms-um", type=float, required=True)
    ap.add_argument("--max-error-um", type=float, required=True)
    args = ap.parse_args()
    ao, ai, sp_gain, sp_offset, x_gain_m, x_offset_m = rig(args.rig_ini)
    if not os.path.exists(os.path.join(args.out, "phases.json")):
        if os.path.exists(os.path.join(args.out, "skipped")):
            print("SKIP: the vcan run was skipped (no vcan0 here)")
            return SKIP
        fail(f"no {args.out}/phases.json: the run did not happen (see canopen_device_loop_run's log)")
    ph = json.load(open(os.path.join(args.out, "phases.json")))
    if ph.get("timed_out"):
        fail(f"the run timed out waiting for {ph['timed_out']}")
    bad_exit = {k: v for k, v in ph["exit_codes"].items() if k != "candump" and v != 0}
    if bad_exit:
        fail(f"exit codes {bad_exit}, want 0 (stderr in {args.out})")

    import can
    # By kernel timestamp: candump in a loaded VM may write frames out of order.
    frames = sorted(((m.timestamp, m.arbitration_id, bytes(m.data)) for m in
                     can.io.CanutilsLogReader(os.path.join(args.out, "can.log")) if not m.is_error_frame),
                    key=lambda f: f[0])
    sys.path.insert(0, os.environ.get("PEA_PYTHONPATH", ""))
    import lcm
    from pea import bridge_status_t, command_t, event_t, reference_t, sensor_t
    sensors, commands, events, ref, status = [], [], [], {}, None
    for ev in lcm.EventLog(os.path.join(args.out, "run.lcmlog"), "r"):
        t = ev.timestamp * 1e-6
        if ev.channel == "PEA_SENSOR":
            sensors.append(sensor_t.decode(ev.data))
        elif ev.channel == "PEA_COMMAND":
            commands.append((t, command_t.decode(ev.data)))
        elif ev.channel == "PEA_REFERENCE":
            r = reference_t.decode(ev.data)
            ref[r.sample_index] = r.position_m[0]
        elif ev.channel == "PEA_EVENT":
            events.append((t, event_t.decode(ev.data)))
        elif ev.channel == "PEA_BRIDGE_STATUS":
            status = bridge_status_t.decode(ev.data)   # the last: published as the bridge stops

    armed = [t for t, e in events if e.node == "daq_bridge" and e.code == "armed"]
    if not armed:
        fail(f"daq_bridge never armed (events: {sorted({e.code for _, e in events})})")
    t_armed, t_stop = armed[0], ph["stop"]
    trouble = [(round(t - t_armed, 2), e.node, e.code) for t, e in events
               if t_armed <= t < t_stop and e.severity >= 1]
    if trouble:
        fail(f"warnings or faults while the loop ran (s after arming, node, code): {trouble}")
    hb = [d for t, i, d in frames if i in (0x700 + ao, 0x700 + ai) and t_armed <= t < t_stop]
    if not hb or any(d != b"\x05" for d in hb):
        fail(f"heartbeats while armed: {sorted({d.hex() for d in hb})}, want all 05 (operational)")

    # Nothing lost. (The log is in the logger's order, which under VM load may swap two
    # messages that arrived within a millisecond: the bridge's order is sample_index.)
    sensors.sort(key=lambda s: s.sample_index)
    idx = [s.sample_index for s in sensors]
    if not idx or idx != list(range(len(idx))):
        gaps = [(a, b) for a, b in zip(idx, idx[1:]) if b != a + 1]
        fail(f"PEA_SENSOR sample indices not contiguous from 0: {len(gaps)} gaps, e.g. {gaps[:3]}")
    tpdo = [int16(d) * x_gain_m + x_offset_m for t, i, d in frames if i == 0x180 + ai]
    published = [s.position_m[0] for s in sensors]
    # The bridge stops after its last SYNC: that one's TPDO may be on the wire, unpublished.
    off = [k for k, (x, y) in enumerate(zip(tpdo, published)) if abs(x - y) > 1e-12]
    if off or not 0 <= len(tpdo) - len(published) <= 1:
        fail(f"node {ai}'s {len(tpdo)} TPDOs on the bus against {len(published)} PEA_SENSOR positions: "
             f"{len(off)} differ (first at sample {off[0] if off else '-'}), want each published, in order")
    emu = open(os.path.join(args.out, "board_emulator.stderr")).read()
    m = re.search(r"CANopen: (\d+) samples \(SYNCs\); (\d+) setpoints applied \((\d+) RPDOs.*?(\d+) out of range; "
                  r"(\d+) TPDOs.*?(\d+) EMCY.*?tripped (\d+) times", emu)
    if not m:
        fail(f"board_emulator's summary is missing: {emu.strip()[-300:]}")
    syncs, applied, rpdos, out_of_range, tpdos, emcys, trips = map(int, m.groups())
    syncs_bus = sum(1 for f in frames if f[1] == 0x080)
    if syncs != syncs_bus or tpdos != syncs or tpdos != len(tpdo) or out_of_range or emcys or trips:
        fail(f"board_emulator: {syncs} SYNCs ({syncs_bus} on the bus), {tpdos} TPDOs ({len(tpdo)} on the bus), "
             f"{out_of_range} setpoints out of range, {emcys} EMCY, watchdog tripped {trips} times; want every "
             f"SYNC answered by one TPDO and none of the rest")
    # The bridge's own counters (its last PEA_BRIDGE_STATUS) say the same as the bus. A
    # TPDO "missed" came after the next SYNC (board_emulator held up in the loaded VM; it
    # answers each SYNC still): on the bus, a SYNC with no TPDO before the next. The two
    # views differ by a TPDO that reached the bridge within microseconds of its SYNC
    # (4 of 32 seen under the full suite's load).
    late_bus, answered = 0, None
    for t, i, d in frames:
        if i == 0x080:
            late_bus += answered is False
            answered = False
        elif i == 0x180 + ai:
            answered = True
    if (status is None or status.canopen_syncs != syncs_bus or not 0 <= len(tpdo) - status.canopen_tpdos <= 1 or
            abs(status.canopen_tpdos_missed - late_bus) > max(2, 0.02 * syncs_bus) or status.canopen_emcys or
            status.canopen_nodes_lost):
        fail("PEA_BRIDGE_STATUS: " + ("none" if status is None else
             f"{status.canopen_syncs} SYNCs ({syncs_bus} on the bus), {status.canopen_tpdos} TPDOs ({len(tpdo)} on "
             f"the bus), {status.canopen_tpdos_missed} missed ({late_bus} SYNCs on the bus without a TPDO before the "
             f"next), {status.canopen_emcys} EMCY, {status.canopen_nodes_lost} nodes lost; want the bus's counts"))
    # Every message of the loop's streams is in the log (each seq once, from the first);
    # the logger dropped none. (Its own gap count is not used: under VM load it counted
    # a PEA_SENSOR it wrote one place late as missing, though the message is there.)
    for name, seq in (("PEA_SENSOR", [s.seq for s in sensors]), ("PEA_COMMAND", [c.seq for _, c in commands])):
        seq = sorted(seq)
        if not seq or seq != list(range(seq[0], seq[0] + len(seq))):
            fail(f"{name}: the log misses seqs: {len(seq)} messages from {seq[:1]} to {seq[-1:]}")
    logger = open(os.path.join(args.out, "logger.stderr")).read()
    if " 0 dropped by the logger" not in logger:
        fail(f"the logger dropped messages: {logger.strip()[-300:]}")

    # Every RPDO while armed carries a command through the gain: the next one in the
    # controller's order (sent within the half second before it), or the value of the RPDO
    # before (the bridge sends the period's value again before each SYNC; before the first
    # command that is the safe 0 V), or a slew-limited step from that value toward the next
    # command (two commands a VM stall brought within a millisecond of each other: the
    # supervisor moved 15 kV/s over the 0.2 ms between them). A wrong gain is steps or
    # strays throughout, so the steps must be few.
    rpdo_armed = [(t, int16(d)) for t, i, d in frames if i == 0x200 + ao and t_armed <= t < t_stop]
    commands.sort(key=lambda c: c[1].seq)
    j, prev, exact, repeats, steps, strays = 0, sp_offset, 0, 0, 0, []
    for t, r in rpdo_armed:
        volts = (r - sp_offset) / sp_gain
        near = [k for k in range(j, len(commands)) if t - 0.5 <= commands[k][0] <= t + 0.05]
        k = next((k for k in near if abs(commands[k][1].voltage_V[0] - volts) * sp_gain <= 0.5), None)
        if k is not None:
            j, exact = k + 1, exact + 1
        elif r == prev:
            repeats += 1
        elif any(min(prev, c) < r < max(prev, c) for c in (commands[k][1].voltage_V[0] * sp_gain + sp_offset
                                                          for k in near)):
            steps += 1
        else:
            strays.append((round(t - t_armed, 2), r, round(volts, 3)))
        prev = r
    if (len(rpdo_armed) < 0.9 * args.rate_Hz * (t_stop - t_armed) or strays or
            steps > max(3, 0.15 * len(rpdo_armed)) or exact < 0.9 * args.rate_Hz * (t_stop - t_armed)):
        fail(f"{len(rpdo_armed)} RPDOs of node {ao} in {t_stop - t_armed:.1f} s armed at {args.rate_Hz} Hz, through "
             f"gain {sp_gain}, offset {sp_offset}: {exact} a command, {repeats} the one before, {steps} a step toward "
             f"a command (at most 15 %), {len(strays)} none of these, e.g. (s after arming, raw, V) {strays[:4]}")

    errs = [abs(ref[s.sample_index] - s.position_m[0]) for s in sensors
            if s.sample_index in ref and s.t_s >= args.settle_s]
    # Commands logged more than a period after their sample: the controller's process
    # held up in the VM (a 1 s stall costs the 0.1 Hz sine's 63 um/s over that second).
    t_sensor = {s.sample_index: s.utime * 1e-6 for s in sensors}
    late = sum(1 for t, c in commands if c.sample_index in t_sensor and t - t_sensor[c.sample_index] > 1 / args.rate_Hz)
    if len(errs) < 0.8 * (len(sensors) - args.settle_s * args.rate_Hz):
        fail(f"only {len(errs)} samples after {args.settle_s} s have a reference")
    rms_um = 1e6 * math.sqrt(sum(e * e for e in errs) / len(errs))
    max_um = 1e6 * max(errs)
    print(f"loop: {len(sensors)} samples ({len(errs)} after {args.settle_s} s), rms |e| {rms_um:.1f} um (bound "
          f"{args.max_rms_um}), max {max_um:.1f} um (bound {args.max_error_um}) on a 200 um sine; {syncs} SYNCs, "
          f"{tpdos} TPDOs, {rpdos} RPDOs of which {applied} applied at a SYNC; armed {len(rpdo_armed)} RPDOs: "
          f"{exact} a command, {repeats} the one before, {steps} a slew step; {late} commands later than a period "
          f"after their sample, {late_bus} TPDOs after the next SYNC ({status.canopen_tpdos_missed} by the bridge's "
          f"count); 0 lost; all exits 0")
    if rms_um > args.max_rms_um or max_um > args.max_error_um:
        fail(f"tracking error rms {rms_um:.1f} um / max {max_um:.1f} um above {args.max_rms_um} / "
             f"{args.max_error_um} um")
    return 0


if __name__ == "__main__":
    sys.exit(main())
