#!/usr/bin/env python3
"""board_emulator as a CiA 401 module against python-canopen as the master (a CANopen
stack nobody here wrote), over vcan0, INSIDE tests/vcan/run_in_vcan.sh.

Every step waits on a frame (boot-up, heartbeat, SDO answer, TPDO, EMCY), never on a
fixed time; the master sends SYNC itself and waits for each TPDO (lockstep), so a
loaded machine makes the run slower, not different. The positions are judged against
the closed form of the plant's static response (Bouc-Wen, seed 000, docs/models.md):
y = AF (d va - h); for a monotonic va (s = its direction) from a settled state, n = 1,
  dh/dva = alpha d - (beta s + gamma sgn h) h,
linear on each side of h = 0, solved exactly piece by piece, not with the plant's code. Prints one line per check, "ok NAME ..." or
"FAIL NAME: why", and "device_vcan: N checks passed" / "device_vcan: FAILED k of N".
Exit 0 only when all passed."""
import argparse
import math
import os
import queue
import struct
import subprocess
import sys
import time

import canopen
from canopen.sdo.exceptions import SdoAbortedError

NODE = 2
TPDO, RPDO, HB, EMCY_ID, SYNC = 0x180 + NODE, 0x200 + NODE, 0x700 + NODE, 0x80 + NODE, 0x80
WAIT_S = 30.0   # any single frame; a TCG VM on a loaded host stalls for seconds at worst
BOOT_WAIT_S = 300.0   # the first: the process starting in the VM

# The plant of the test (apa230l.ini + vcan_stage.ini): Bouc-Wen and AF; [canopen] scaling.
D, ALPHA, BETA, GAMMA, AF = 1.4310e-7, 0.2220, 0.0150, 0.0045, 11.5
SETPOINT_GAIN, SAMPLE_GAIN_M = 218.45, 1e-8
SETTLE_SYNCS = 80              # 0.4 s at 200 Hz: the 250 Hz, zeta 0.2 stage settles in ~20 ms
TOL_M = SAMPLE_GAIN_M          # one count: half of it quantisation, the plant's solver within ~2 nm

results = []


def check(name, ok, detail):
    results.append(ok)
    print(f"{'ok' if ok else 'FAIL'} {name}{' ' if ok else ': '}{detail}", flush=True)
    return ok


class Frames:
    """One queue per COB-ID, filled by python-canopen's network listener."""

    def __init__(self, network, ids):
        self.q = {i: queue.Queue() for i in ids}
        for i in ids:
            network.subscribe(i, self._on)

    def _on(self, can_id, data, timestamp):
        self.q[can_id].put((bytes(data), timestamp))

    def get(self, can_id, timeout=WAIT_S):
        try:
            return self.q[can_id].get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self, can_id):
        out = []
        while not self.q[can_id].empty():
            out.append(self.q[can_id].get())
        return out


def h_after(h0, v0, v1):
    """h after va went monotonically from v0 to v1 (settled at v0 with h0): on each side
    of h = 0, h(v) = a/c + (h0 - a/c) exp(-c (v - v0)) with a = alpha d, c = beta s + gamma sgn h."""
    a, s = ALPHA * D, 1.0 if v1 > v0 else -1.0
    while v0 != v1:
        sgn = (1.0 if h0 > 0 else -1.0) if h0 != 0 else s   # at h = 0, h moves the way va does
        c = BETA * s + GAMMA * sgn
        h_end = a / c + (h0 - a / c) * math.exp(-c * (v1 - v0))
        if h0 == 0 or (h_end > 0) == (h0 > 0):
            return h_end
        v0 = v0 - math.log((a / c) / (a / c - h0)) / c      # where this piece reaches h = 0
        h0 = 0.0
    return h0


def static_m(v, h):
    return AF * (D * v - h)


def raw_of(volts):
    return int(round(volts * SETPOINT_GAIN))


def run_module(args, frames, network, node):
    def sync_tpdo(rpdo_volts=None):
        """One sample: the RPDO (if any) for the next SYNC, the SYNC, its TPDO's raw."""
        if rpdo_volts is not None:
            network.send_message(RPDO, struct.pack("<h", raw_of(rpdo_volts)))
        network.send_message(SYNC, b"")
        got = frames.get(TPDO)
        if got is None:
            raise RuntimeError("no TPDO within %.0f s of a SYNC" % WAIT_S)
        return struct.unpack("<h", got[0][:2])[0]

    def hold(volts, syncs=SETTLE_SYNCS):
        raws = [sync_tpdo(volts) for _ in range(syncs)]
        return raws

    # Boot-up, then pre-operational heartbeats at the EDS default (1000 ms).
    boot = frames.get(HB, BOOT_WAIT_S)
    check("bootup", boot is not None and boot[0] == b"\x00", f"boot-up frame {boot and boot[0].hex()}")
    hb = frames.get(HB)
    check("preoperational_heartbeat", hb is not None and hb[0] == b"\x7f", f"heartbeat {hb and hb[0].hex()}")

    # SDO: identity and device type as the EDS says (python-canopen decodes them).
    dev_type = node.sdo[0x1000].raw
    vendor = node.sdo[0x1018][1].raw
    product = node.sdo[0x1018][2].raw
    check("sdo_identity", dev_type == 0x000C0191 and vendor == node.object_dictionary.device_information.vendor_number
          and product == 0x401, f"0x1000 = {dev_type:#010x}, 0x1018:1 = {vendor:#x}, 0x1018:2 = {product:#x}")

    # 0x1017 written and read back; the heartbeats then come every 100 ms, not 1000.
    node.sdo[0x1017].raw = 100
    back = node.sdo[0x1017].raw
    frames.drain(HB)
    stamps = [frames.get(HB) for _ in range(6)]
    ok = all(stamps) and back == 100
    gaps_ms = [1e3 * (b[1] - a[1]) for a, b in zip(stamps, stamps[1:])] if ok else []
    mean_ms = sum(gaps_ms) / len(gaps_ms) if gaps_ms else float("nan")
    check("heartbeat_time", ok and 90.0 <= mean_ms <= 250.0,
          f"0x1017 read back {back}; 5 heartbeat gaps mean {mean_ms:.0f} ms (100 ms asked, 1000 before)")

    # PDO configuration by python-canopen's own PDO code (invalidate, map, re-enable),
    # read back by SDO: the TPDO every 2nd SYNC first, to see the type honoured.
    node.tpdo.read()
    node.rpdo.read()
    node.tpdo[1].clear()
    node.tpdo[1].add_variable(0x6401, 1)
    node.tpdo[1].trans_type = 2
    node.tpdo[1].enabled = True
    node.tpdo[1].save()
    node.rpdo[1].clear()
    node.rpdo[1].add_variable(0x6411, 1)
    node.rpdo[1].trans_type = 1
    node.rpdo[1].enabled = True
    node.rpdo[1].save()
    readback = (node.sdo[0x1800][1].raw & 0x7FF, node.sdo[0x1800][2].raw, node.sdo[0x1A00][0].raw,
                node.sdo[0x1A00][1].raw, node.sdo[0x1400][1].raw & 0x800007FF, node.sdo[0x1600][1].raw)
    check("pdo_config_readback", readback == (TPDO, 2, 1, 0x64010110, RPDO, 0x64110110),
          "0x1800:1, 0x1800:2, 0x1A00:0, 0x1A00:1, 0x1400:1, 0x1600:1 = " + ", ".join(f"{v:#x}" for v in readback))

    # NMT start -> the heartbeat says operational.
    node.nmt.state = "OPERATIONAL"
    frames.drain(HB)
    hb = frames.get(HB)
    check("nmt_start", hb is not None and hb[0] == b"\x05", f"heartbeat after NMT start {hb and hb[0].hex()}")

    # Transmission type 2: 10 SYNCs, 5 TPDOs (wait on each; one more would be queued by
    # the time the 5th, the last SYNC's, arrived).
    n_tpdo = 0
    for k in range(10):
        network.send_message(SYNC, b"")
        if k % 2 == 1:
            n_tpdo += frames.get(TPDO) is not None
    extra = len(frames.drain(TPDO))
    check("tpdo_every_2nd_sync", n_tpdo == 5 and extra == 0, f"{n_tpdo} TPDOs for 10 SYNCs (+{extra} extra)")
    node.tpdo[1].trans_type = 1
    node.tpdo[1].save()

    # The plant behind it: three plateaus, each against the closed form. The RPDO sent
    # before a SYNC is applied at that SYNC: its TPDO has already moved.
    h = 0.0
    last = hold(0.0, 20)[-1]
    steps = []
    for v_prev, v in ((0.0, 60.0), (60.0, 120.0), (120.0, 40.0)):
        raws = hold(v)
        h = h_after(h, v_prev, v)
        want_m = static_m(v, h)
        got_m = raws[-1] * SAMPLE_GAIN_M
        steps.append((raws[0] - last) * (v - v_prev) > 0)
        last = raws[-1]
        check(f"plateau_{int(v)}V", abs(got_m - want_m) <= TOL_M and raws[-1] == raws[-2],
              f"{got_m * 1e6:.3f} um, closed form {want_m * 1e6:.3f} um (tol {TOL_M * 1e9:.0f} nm)")
    check("applied_at_next_sync", all(steps), f"the TPDO of the SYNC after each step's RPDO moved its way: {steps}")

    # The newest RPDO since the last SYNC is the one applied: 149 V, then 40 V before one SYNC.
    network.send_message(RPDO, struct.pack("<h", raw_of(149.0)))
    raws = hold(40.0, 20)
    check("newest_rpdo_wins", raws[-1] == last and raws[0] == last,
          f"{raws[0] * SAMPLE_GAIN_M * 1e6:.3f} um after 149 V then 40 V before one SYNC (40 V plateau "
          f"{last * SAMPLE_GAIN_M * 1e6:.3f} um)")

    # Board watchdog: SYNCs without RPDOs -> EMCY 0x8250, the input ramps to 0 V; the
    # position settles where the closed form falling from 40 V to 0 V puts it.
    node.emcy.reset()
    tripped, n_syncs = None, 0
    while tripped is None and n_syncs < 200 * WAIT_S:
        sync_tpdo()
        n_syncs += 1
        tripped = next((e for e in node.emcy.log if e.code == 0x8250), None)
    raws = hold(None)
    h = h_after(h, 40.0, 0.0)
    want_m = static_m(0.0, h)
    check("watchdog_to_safe", tripped is not None and tripped.register & 0x11 == 0x11 and
          abs(raws[-1] * SAMPLE_GAIN_M - want_m) <= TOL_M,
          f"EMCY {tripped and hex(tripped.code)} register {tripped and hex(tripped.register)} after {n_syncs} "
          f"SYNCs without RPDO; {raws[-1] * SAMPLE_GAIN_M * 1e6:.3f} um, closed form {want_m * 1e6:.3f} um")
    # Latched: RPDOs are ignored until an NMT start, which sends the error reset.
    raws = hold(60.0, 20)
    held = abs(raws[-1] * SAMPLE_GAIN_M - want_m) <= TOL_M
    node.nmt.state = "OPERATIONAL"
    reset = wait_emcy_reset(node)
    raws = hold(60.0)
    h = h_after(h, 0.0, 60.0)
    want_m = static_m(60.0, h)
    check("watchdog_latched_until_nmt_start", held and reset and abs(raws[-1] * SAMPLE_GAIN_M - want_m) <= TOL_M,
          f"60 V ignored while tripped: {held}; error reset at NMT start: {reset}; then "
          f"{raws[-1] * SAMPLE_GAIN_M * 1e6:.3f} um, closed form {want_m * 1e6:.3f} um")

    # A setpoint beyond the amplifier's range: EMCY 0x3300 (clamped); the next one clears it.
    node.emcy.reset()
    sync_tpdo(-10.0)
    sync_tpdo(60.0)
    e = next((e for e in node.emcy.log if e.code == 0x3300), None)
    reset = wait_emcy_reset(node)
    check("emcy_out_of_range", e is not None and e.register & 0x05 == 0x05 and reset,
          f"EMCY {e and hex(e.code)} register {e and hex(e.register)}; error reset seen: {reset}")

    # A mapping the module cannot honour is refused by SDO abort, each with its code.
    def abort_of(index, sub, fmt, value):
        try:
            node.sdo.download(index, sub, struct.pack(fmt, value))
            return None
        except SdoAbortedError as e:
            return e.code
    node.nmt.state = "PRE-OPERATIONAL"
    valid_change = abort_of(0x1A00, 0, "<B", 0)              # the PDO is still valid
    node.sdo[0x1800][1].raw = TPDO | 0x80000000
    node.sdo[0x1A00][0].raw = 0
    aborts = (valid_change, abort_of(0x1A00, 1, "<I", 0x64110110), abort_of(0x1A00, 1, "<I", 0x64010108),
              abort_of(0x1A00, 1, "<I", 0x64010210), abort_of(0x1600, 1, "<I", 0x64010110),
              abort_of(0x1800, 2, "<B", 254), abort_of(0x1A00, 0, "<H", 1), abort_of(0x1000, 0, "<I", 0),
              abort_of(0x2000, 0, "<I", 0))
    want = (0x08000022, 0x06040041, 0x06040041, 0x06040041, 0x08000022, 0x06090030, 0x06070012, 0x06010002,
            0x06020000)
    check("sdo_abort_bad_mapping", aborts == want,
          "aborts " + ", ".join("none" if a is None else f"{a:#010x}" for a in aborts) +
          " for: mapping of a valid PDO, AO into TPDO, 8 bits of a 16-bit input, 0x6401:02, RPDO mapping "
          "enabled, TPDO type 254, 2 bytes into a u8, write 0x1000, 0x2000")
    node.sdo[0x1A00][1].raw = 0x64010110
    node.sdo[0x1A00][0].raw = 1
    node.sdo[0x1800][1].raw = TPDO
    node.nmt.state = "OPERATIONAL"
    sync_tpdo(60.0)

    # NMT stop: no TPDO on SYNC, heartbeat 0x04; the bus is ordered by the next heartbeat.
    node.nmt.state = "STOPPED"
    frames.drain(HB)
    for _ in range(5):
        network.send_message(SYNC, b"")
    frames.get(HB)
    hb = frames.get(HB)
    extra = len(frames.drain(TPDO))
    check("nmt_stop", hb is not None and hb[0] == b"\x04" and extra == 0,
          f"heartbeat {hb and hb[0].hex()}, {extra} TPDOs for 5 SYNCs")


def wait_emcy_reset(node):
    """True once python-canopen's EMCY consumer saw an error reset (it empties active)."""
    t_end = time.monotonic() + WAIT_S
    while time.monotonic() < t_end:
        if any(e.code == 0 for e in node.emcy.log):
            return True
        node.emcy.wait(None, 1.0)
    return False


def run_injection(args, network, node):
    """A second run: --inject-emcy-after-syncs 5 --inject-emcy-code 0x5000 --inject-emcy-for-syncs 5."""
    frames = Frames(network, [HB, TPDO])
    emu = start_emulator(args, ["--inject-emcy-after-syncs", "5", "--inject-emcy-code", "0x5000",
                                "--inject-emcy-for-syncs", "5"], "inject")
    try:
        frames.get(HB, BOOT_WAIT_S)
        node.emcy.reset()
        node.nmt.state = "OPERATIONAL"
        seen_at, reset_at = None, None
        for k in range(1, 16):
            network.send_message(SYNC, b"")
            frames.get(TPDO)
            if seen_at is None and any(e.code == 0x5000 for e in node.emcy.log):
                seen_at = k
            if reset_at is None and seen_at and any(e.code == 0 for e in node.emcy.log):
                reset_at = k
        # The EMCY frames are sent before the TPDO of their SYNC: seen by then, in order.
        e = next((e for e in node.emcy.log if e.code == 0x5000), None)
        check("emcy_injected", seen_at == 5 and reset_at == 10 and e is not None and e.register == 0x81,
              f"EMCY 0x5000 at SYNC {seen_at} register {e and hex(e.register)}, error reset at SYNC {reset_at} "
              "(asked: 5, 0x81, 10), by python-canopen's EMCY consumer")
    finally:
        stop(emu)


def start_emulator(args, extra, name):
    b, s = args.build, args.source
    cmd = [f"{b}/board_emulator/board_emulator", "--config", f"{s}/config/can/bridge.ini",
           "--config", f"{s}/tests/daq_bridge/canopen/device_vcan.ini",
           "--plant-config", f"{s}/config/actuators/apa230l.ini",
           "--plant-config", f"{s}/tests/daq_bridge/vcan_stage.ini", *extra]
    return subprocess.Popen(cmd, stderr=open(os.path.join(args.out, f"board_emulator_{name}.stderr"), "w"))


def stop(p):
    if p.poll() is None:
        p.terminate()
        p.wait(timeout=30)
    return p.returncode


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    network = canopen.Network()
    network.connect(interface="socketcan", channel="vcan0")
    node = network.add_node(NODE, f"{args.source}/config/canopen/pea_cia401.eds")
    node.sdo.RESPONSE_TIMEOUT = WAIT_S
    frames = Frames(network, [HB, TPDO])
    emu = start_emulator(args, [], "module")
    try:
        run_module(args, frames, network, node)
    except Exception as e:  # a missing frame or an unexpected abort ends the run, said in one line
        check("run", False, f"{type(e).__name__}: {e}")
    rc = stop(emu)
    summary = open(os.path.join(args.out, "board_emulator_module.stderr")).read().strip().splitlines()
    check("emulator_exit", rc == 0, f"board_emulator exit {rc}: {summary[-1] if summary else ''}")
    try:
        run_injection(args, network, node)
    except Exception as e:
        check("inject_run", False, f"{type(e).__name__}: {e}")
    network.disconnect()
    failed = results.count(False)
    print(f"device_vcan: {len(results)} checks passed" if not failed else
          f"device_vcan: FAILED {failed} of {len(results)}")
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
