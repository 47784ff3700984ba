#!/usr/bin/env python3
"""Judges vcan_canopen.py's recording on the host, one reaction per call:

  check_canopen.py --out DIR CHECK      CHECK: sdo nmt rpdo tpdo jitter emcy nmt_stopped lost
                                        refuse_mapping refuse_silent

The CAN traffic is read from candump -L with python-can's log reader and decoded here
from CiA 301 / 401 (SDO command bytes, NMT, INT16 PDOs), not with the bridge's code; the
peer's own view (python-canopen's object dictionary, its NMT states, the RPDOs it
applied) comes from its dumps. Prints one summary line; exit 0 pass, 1 fail, 77 skip.
"""
import argparse
import bisect
import json
import os
import statistics
import sys

SKIP = 77
GAIN = 218.4          # bridge_canopen.ini setpoint_gain: counts per volt
GAIN_M = 1e-8         # sample_gain_m
RATE_HZ = 10.0        # vcan_canopen.ini
MIN_FRAMES = 100      # vcan_canopen.py waits for 150 armed RPDOs and 112 TPDOs
SLEW_STEP_V = 1.5e4 / RATE_HZ   # [supervisor] slew_V_per_s (the default) over one period
AO, AI = 2, 3


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


class Run:
    def __init__(self, out):
        self.out = out
        self.phases = json.load(open(os.path.join(out, "phases.json")))
        import can
        # By kernel timestamp: candump under a loaded VM writes some frames out of order.
        self.frames = sorted(((m.timestamp, m.arbitration_id, bytes(m.data)) for m in
                              can.io.CanutilsLogReader(os.path.join(out, "can.log")) if not m.is_error_frame),
                             key=lambda f: f[0])
        self._lcm = None

    def between(self, t0, t1, can_id=None):
        return [f for f in self.frames if t0 <= f[0] < t1 and (can_id is None or f[1] == can_id)]

    def peer(self, name):
        path = os.path.join(self.out, name)
        if not os.path.exists(path):
            fail(f"no {name}: the peer did not dump (see vcan_canopen_run's log)")
        return json.load(open(path))

    def lcm(self):
        if self._lcm is None:
            sys.path.insert(0, os.environ.get("PEA_PYTHONPATH", ""))
            import lcm
            from pea import bridge_status_t, command_t, event_t, sensor_t
            d = {"sensor": [], "command": [], "event": [], "status": []}
            for ev in lcm.EventLog(os.path.join(self.out, "run.lcmlog"), "r"):
                t = ev.timestamp * 1e-6
                if ev.channel == "PEA_SENSOR":
                    d["sensor"].append((t, sensor_t.decode(ev.data)))
                elif ev.channel == "PEA_COMMAND":
                    d["command"].append((t, command_t.decode(ev.data)))
                elif ev.channel == "PEA_EVENT":
                    d["event"].append((t, event_t.decode(ev.data)))
                elif ev.channel == "PEA_BRIDGE_STATUS":
                    d["status"].append((t, bridge_status_t.decode(ev.data)))
            self._lcm = d
        return self._lcm

    def events(self, code, t0=0.0, t1=1e30):
        return [(t, e) for t, e in self.lcm()["event"] if e.node == "daq_bridge" and e.code == code and t0 <= t < t1]

    def armed_at(self, t0, t1):
        ev = self.events("armed", t0, t1)
        if not ev:
            fail(f"daq_bridge never armed between {t0:.1f} and {t1:.1f}")
        return ev[0][0]


def int16(data):
    return int.from_bytes(data[:2], "little", signed=True)


def check_sdo(r):
    """Every object written by SDO is read back, and the peer's dictionary holds it."""
    t0, t1 = r.phases["t_run1"], r.phases["t_emcy"]
    size_of = {0x2F: 1, 0x2B: 2, 0x27: 3, 0x23: 4}
    summary = []
    for node in (AO, AI):
        written, read_back = {}, {}
        pending = None
        for t, cid, d in r.between(t0, t1):
            if cid == 0x600 + node and len(d) == 8:
                index, sub = d[1] | d[2] << 8, d[3]
                if d[0] in size_of:
                    written[(index, sub)] = int.from_bytes(d[4:4 + size_of[d[0]]], "little")
                elif d[0] == 0x40:
                    pending = (index, sub)
            elif cid == 0x580 + node and len(d) == 8 and pending and d[0] in (0x4F, 0x4B, 0x47, 0x43):
                n = {0x4F: 1, 0x4B: 2, 0x47: 3, 0x43: 4}[d[0]]
                if (d[1] | d[2] << 8, d[3]) == pending:
                    read_back[pending] = int.from_bytes(d[4:4 + n], "little")
                pending = None
        want = {(0x1017, 0): 100}
        if node == AO:
            want.update({(0x1400, 1): 0x202, (0x1400, 2): 1, (0x1600, 0): 1, (0x1600, 1): 0x64110110,
                         (0x1800, 1): 0x80000182})
        else:
            want.update({(0x1800, 1): 0x183, (0x1800, 2): 1, (0x1A00, 0): 1, (0x1A00, 1): 0x64010110,
                         (0x1400, 1): 0x80000203})
        for key, value in want.items():
            obj = f"node {node} 0x{key[0]:04X}:{key[1]:02X}"
            if written.get(key) != value:
                fail(f"{obj}: the last SDO download was {written.get(key)}, want 0x{value:X}")
            if read_back.get(key) != value:
                fail(f"{obj}: read back {read_back.get(key)} (want 0x{value:X}): the bridge must read every write")
        od = r.peer("peer_run1.json")["od"][str(node)]
        for key, value in want.items():
            got = od.get(f"0x{key[0]:04X}:{key[1]:02X}")
            if got != value:
                fail(f"the peer's node {node} holds 0x{key[0]:04X}:{key[1]:02X} = {got}, want 0x{value:X}")
        summary.append(f"node {node}: {len(written)} objects written, {len(read_back)} read back")
    print(f"sdo: {'; '.join(summary)}; the peer's dictionary holds the PDO mapping, types and 0x1017")


def nmt_frames(r, t0, t1):
    return [(t, d[0], d[1]) for t, cid, d in r.between(t0, t1, 0x000) if len(d) == 2]


def check_nmt(r):
    """Reset communication and pre-operational at set-up, start at the run, pre-operational
    at its end after the AO went to the safe voltage; the peer's states follow."""
    t0, t_stop = r.phases["t_run1"], r.phases["t_run1_stop"]
    seq = [(c, n) for _, c, n in nmt_frames(r, t0, r.phases["t_emcy"])]
    want = [(0x82, AO), (0x80, AO), (0x82, AI), (0x80, AI), (0x01, AO), (0x01, AI)]
    if seq != want:
        fail(f"run1's NMT frames {[(hex(c), n) for c, n in seq]}, want {[(hex(c), n) for c, n in want]}")
    if r.peer("peer_run1.json")["state"] != {str(AO): "OPERATIONAL", str(AI): "OPERATIONAL"}:
        fail(f"the peer's states during the loop: {r.peer('peer_run1.json')['state']}")
    end = [(t, c, n) for t, c, n in nmt_frames(r, t_stop, r.phases["t_refuse_mapping"]) if c == 0x80]
    if [n for _, _, n in end] != [AO, AI]:
        fail(f"at run1's stop: NMT pre-operational frames for {[n for _, _, n in end]}, want [{AO}, {AI}]")
    t_end = end[0][0]
    last_rpdo = [(t, int16(d)) for t, cid, d in r.between(t_stop, t_end, 0x200 + AO)]
    syncs_after = [t for t, cid, d in r.between(last_rpdo[-1][0] if last_rpdo else t_stop, t_end, 0x080)]
    if not last_rpdo or last_rpdo[-1][1] != 0 or not syncs_after:
        fail(f"before the NMT pre-operational: last RPDO {last_rpdo[-1:] or 'none'} (want raw 0 = safe 0 V) "
             f"followed by {len(syncs_after)} SYNC (want >= 1: the AO applies it)")
    if r.peer("peer_run1_end.json")["state"] != {str(AO): "PRE-OPERATIONAL", str(AI): "PRE-OPERATIONAL"}:
        fail(f"the peer's states after run1: {r.peer('peer_run1_end.json')['state']}")
    ramp = [v for t, v in last_rpdo]
    print(f"nmt: set-up {len(want) - 2} frames (reset communication, pre-operational per node), start of both, "
          f"at the stop {len(ramp)} RPDOs ramping {ramp[0] / GAIN if ramp else 0:.1f} -> 0 V, SYNC, then "
          f"pre-operational of both; the peer went PRE-OPERATIONAL -> OPERATIONAL -> PRE-OPERATIONAL")


def loop_window(r):
    t0 = r.armed_at(r.phases["t_run1"], r.phases["t_emcy"])
    return t0, r.phases["t_emcy"]


def check_rpdo(r):
    """Every RPDO while armed is a voltage the controller commanded, through the gain; the
    peer applied what was on the bus."""
    t0, t1 = loop_window(r)
    commands = [(t, c.voltage_V[0]) for t, c in r.lcm()["command"]]
    step = 1.0 / GAIN
    rpdos = [(t, int16(d) / GAIN) for t, cid, d in r.between(t0, t1, 0x200 + AO)]
    matched, held, slewed, bad, prev = 0, 0, 0, [], 0.0   # armed at the safe 0 V
    for t, v in rpdos:
        # The logger's receive time of a command may come after the frame in a loaded VM.
        recent = [c for tc, c in commands if t - 0.5 <= tc <= t + 0.5]
        if any(abs(v - c) <= step / 2 + 1e-9 for c in recent):
            matched += 1
        elif abs(v - prev) <= step / 2:
            held += 1   # a keep-alive: the period's command had not come
        elif abs(v - prev) <= SLEW_STEP_V + step and any(min(prev, c) - step <= v <= max(prev, c) + step
                                                          for c in recent):
            slewed += 1  # commands bunched by a VM stall: the supervisor's slew limit between them
        else:
            bad.append((round(t, 3), v))
        prev = v
    if len(rpdos) < MIN_FRAMES:
        fail(f"only {len(rpdos)} RPDOs while armed (want >= {MIN_FRAMES})")
    if bad or held + slewed > len(rpdos) // 4:
        fail(f"{len(bad)} RPDOs are no commanded voltage nor a slew step toward one, e.g. {bad[:3]}; {held} "
             f"keep-alives, {slewed} slew-limited (at most a quarter may be either)")
    bus = {int16(d) for t, cid, d in r.between(r.phases["t_run1"], t1, 0x200 + AO)}
    applied = r.peer("peer_run1.json")["rpdo"][str(AO)]
    strange = [v for v in applied if v not in bus]
    if len(applied) < MIN_FRAMES // 2 or strange:
        fail(f"the peer applied {len(applied)} RPDOs, {len(strange)} not on the bus: {strange[:3]}")
    print(f"rpdo: {len(rpdos)} RPDOs while armed, raw / {GAIN:g} = a commanded voltage for {matched} (to half a "
          f"count), {slewed} a slew-limited step toward one, {held} keep-alives; the peer applied {len(applied)}, each one on the bus")


def check_tpdo(r):
    """Every TPDO is a PEA_SENSOR position (raw x gain); each SYNC got its TPDO."""
    t0, t1 = loop_window(r)
    published = sorted(s.position_m[0] for t, s in r.lcm()["sensor"])
    tpdos = [int16(d) * GAIN_M for t, cid, d in r.between(t0, t1, 0x180 + AI)]
    missing = [x for x in tpdos if not published or min(
        abs(x - published[i]) for i in (max(0, bisect.bisect_left(published, x) - 1),
                                        min(len(published) - 1, bisect.bisect_left(published, x)))) > 1e-12]
    syncs = len(r.between(t0, t1, 0x080))
    if len(tpdos) < MIN_FRAMES or missing:
        fail(f"{len(tpdos)} TPDOs while armed, {len(missing)} not published as PEA_SENSOR: {missing[:3]}")
    # The peer is Python in a TCG VM: it answers most SYNCs, not all (the bridge's part,
    # each TPDO published, is checked above).
    if len(tpdos) < 0.5 * syncs:
        fail(f"{len(tpdos)} TPDOs for {syncs} SYNCs: the peer answered fewer than half")
    print(f"tpdo: {len(tpdos)} TPDOs for {syncs} SYNCs while armed ({100.0 * len(tpdos) / syncs:.0f} %), each raw x {GAIN_M:g} m a PEA_SENSOR position "
          f"(to 1e-12 m)")


def check_jitter(r, bound_ms):
    """SYNC periods from candump's kernel timestamps. The bridge schedules ticks on
    absolute deadlines and, after a stall of more than 10 periods, re-anchors instead of
    bursting (bridge_node.c): those stalls' ticks are lost, so the rate is held to 10 %."""
    t0, t1 = loop_window(r)
    ts = [t for t, cid, d in r.between(t0, t1, 0x080)]
    periods = [1e3 * (b - a) for a, b in zip(ts, ts[1:])]
    if len(periods) < MIN_FRAMES:
        fail(f"only {len(periods)} SYNC periods")
    T = 1e3 / RATE_HZ
    dev = sorted(abs(p - T) for p in periods)
    mean, sd = statistics.fmean(periods), statistics.pstdev(periods)
    q = lambda f: dev[int(f * (len(dev) - 1))]
    rate = 1e3 * len(periods) / sum(periods)
    stalls = len([p for p in periods if p > 10 * T])
    print(f"jitter: {len(periods)} SYNC periods (T {T:g} ms): mean {mean:.1f} ms, sd {sd:.1f} ms, |dev| p50 "
          f"{q(0.5):.1f} p90 {q(0.9):.1f} p99 {q(0.99):.1f} max {dev[-1]:.1f} ms; {stalls} stalls over 10 T; "
          f"{rate:.2f} SYNC/s (bounds: the rate within 10 %, p99 within {bound_ms:g} ms: the TCG VM's "
          f"stalls on a loaded host)")
    if abs(rate - RATE_HZ) > 0.1 * RATE_HZ:
        fail(f"the SYNC rate {rate:.2f}/s is not {RATE_HZ:g}/s within 10 %")
    if q(0.99) > bound_ms:
        fail(f"SYNC jitter p99 {q(0.99):.1f} ms above {bound_ms:g} ms")


def faulted_after(r, t, within_s=5.0):
    st = [s.safety_state for ts, s in r.lcm()["status"] if t <= ts < t + within_s]
    return 3 in st


def check_emcy(r):
    t = r.phases["t_emcy"]
    ev = r.events("canopen_emcy", t, t + 60)
    if not ev or "node 2" not in ev[0][1].text or "0x8110" not in ev[0][1].text or ev[0][1].severity < 2:
        fail(f"no error event canopen_emcy naming node 2 and 0x8110 after the EMCY: {[e.text for _, e in ev]}")
    if not faulted_after(r, ev[0][0]):
        fail("the supervisor did not go to FAULT (bridge status safety_state 3) after the EMCY")
    reset = r.events("canopen_emcy_reset", t, t + 60)
    if not reset or "0x0000" not in reset[0][1].text:
        fail("the EMCY error reset (0x0000) was not logged (event canopen_emcy_reset)")
    print(f"emcy: '{ev[0][1].text}' {1e3 * (ev[0][0] - t):.0f} ms after it was asked for, FAULT; "
          f"the reset logged: '{reset[0][1].text}'")


def check_nmt_stopped(r):
    t_arm, t = r.phases["t_rearm"], r.phases["t_nmt_stop"]
    r.armed_at(t_arm, t)
    ev = r.events("canopen_node_state", t, t + 60)
    if not ev or "node 3 (AI)" not in ev[0][1].text or "stopped" not in ev[0][1].text:
        fail(f"no canopen_node_state event naming node 3 stopped: {[e.text for _, e in ev]}")
    if not faulted_after(r, ev[0][0]):
        fail("the supervisor did not go to FAULT after node 3 was stopped")
    print(f"nmt_stopped: re-armed, then a third party's NMT stop of node 3: '{ev[0][1].text}' "
          f"{1e3 * (ev[0][0] - t):.0f} ms later, FAULT")


def check_exit(r, name, code, pattern):
    import re
    rc = r.phases["exit_codes"].get(name)
    err = r.phases["stderr"].get(name, "")
    last = [ln for ln in err.splitlines() if ln.strip()][-1:] or [""]
    if rc != code or not re.search(pattern, last[0]):
        fail(f"{name}: exit {rc}, last line '{last[0]}'; want exit {code} and /{pattern}/")
    return last[0]


def check_lost(r):
    t = r.phases["t_kill_peer"]
    ev = r.events("canopen_node_lost", t, t + 60)
    if not ev or "node 2 (AO+AI)" not in ev[0][1].text:
        fail(f"no canopen_node_lost event naming node 2 after the peer was killed: {[e.text for _, e in ev]}")
    if not faulted_after(r, ev[0][0]):
        fail("the supervisor did not go to FAULT after the node was lost")
    line = check_exit(r, "run2", 5, r"the run failed: CANopen node 2 \(AO\+AI\) lost")
    print(f"lost: '{ev[0][1].text}' {1e3 * (ev[0][0] - t):.0f} ms after the kill, FAULT; exit 5: {line}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("check")
    ap.add_argument("--jitter-bound-ms", type=float, default=1500.0)
    args = ap.parse_args()
    if not os.path.exists(os.path.join(args.out, "phases.json")):
        if os.path.exists(os.path.join(args.out, "skipped")):
            print("SKIP: the vcan run was skipped (no vcan0 here)")
            return SKIP
        fail(f"no {args.out}/phases.json: the run did not happen (see vcan_canopen_run's log)")
    r = Run(args.out)
    if args.check == "refuse_mapping":
        line = check_exit(r, "refuse_mapping", 2, r"node 3 \(AI\): 0x1A00:01 read back 0x64010208 after writing "
                                                  r"0x64010110")
        print(f"refuse_mapping: exit 2: {line}")
    elif args.check == "refuse_silent":
        line = check_exit(r, "refuse_silent", 2, r"node 9 \(AI\) does not answer: SDO")
        print(f"refuse_silent: exit 2: {line}")
    elif args.check == "jitter":
        check_jitter(r, args.jitter_bound_ms)
    else:
        {"sdo": check_sdo, "nmt": check_nmt, "rpdo": check_rpdo, "tpdo": check_tpdo, "emcy": check_emcy,
         "nmt_stopped": check_nmt_stopped, "lost": check_lost}[args.check](r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
