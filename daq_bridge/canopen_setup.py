#!/usr/bin/env python3
"""canopen_setup: the start-up configuration of daq_bridge's CANopen CiA 401 modules.

daq_bridge runs this once at start (daq_bridge/canopen_master.c) when a [canopen]
section names the nodes. python-canopen (a well-kept CANopen stack) reads each
module's EDS/DCF and, with --interface, speaks SDO to the nodes; the periodic path
(SYNC, PDOs, heartbeats, EMCY) stays in C. The contract of the objects is
daq_bridge/README.md ("My board is CANopen").

Usage: canopen_setup.py --config FILE [--config FILE ...] [--interface IF [--probe]]

Without --interface: checks the EDS/DCF files and prints the resolved frame table (no
bus). With it, for each node (the AO node, then the AI node when it is another one):
NMT reset communication, pre-operational; SDO: 0x1000 must say CiA 401 with analog
outputs (AO node) / inputs (AI node); RPDO1 (AO node: COB-ID 0x200+n, transmission type
1, mapping 0x6411:ao_channel INT16), TPDO1 (AI node: COB-ID 0x180+n, type 1, mapping
0x6401:ai_channel INT16), the other PDOs of the EDS disabled, heartbeat producer time
0x1017; every value written is read back. The nodes are left pre-operational: the
bridge starts them (NMT) when its run starts.

Refused, one line naming the node, the object and the values (exit 2): a [canopen]
key missing or bad (INI file:line), an EDS lacking an object or whose PDO mapping
cannot carry the channel (not INT16, not PDO-mappable, no mapping entry), a node that does not answer (SDO timeout), an SDO abort, a read-back
that differs from what was written, a device type that is not CiA 401 with the I/O.
([canopen] with [dbc] is refused before this runs, by daq_bridge/node_config.c.)

Output (stdout): the frame table in dbc_map.py's format (the RPDO is the SETPOINT
message, the TPDO the SAMPLE message), then with --interface one comment line
'# configured node N: OBJECT=VALUE ...' per node (dbc_map.c skips '#' lines).
"""
import argparse
import logging
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dbc_map import Refused, field_line, message_line, read_section  # noqa: E402

KEYS = ("ao_node", "ai_node", "ao_eds", "ai_eds", "ao_channel", "ai_channel", "setpoint_gain", "setpoint_offset",
        "sample_gain_m", "sample_offset_m", "heartbeat_producer_ms", "heartbeat_timeout_ms", "sync_id",
        "sdo_timeout_ms")
CIA401 = 401
DEVICE_AI, DEVICE_AO = 1 << 18, 1 << 19   # 0x1000 bits 16-23 (CiA 401): analog inputs, analog outputs
INT16 = 0x0003
SDO_TIMEOUT_MS = 1000     # [canopen] sdo_timeout_ms: a module answers in ms; a TCG VM stalls for seconds
BOOT_WAIT_S = 1.0          # boot-up after reset communication (CiA 301: the node sends it at once)
TRANSMISSION_SYNC = 1      # every SYNC (TPDO) / applied at the next SYNC (RPDO)


def where(keys, k):
    v, p, n = keys[k]
    return f"{p}:{n}"


def number(keys, k, kind, default=None, lo=None, hi=None):
    if k not in keys:
        if default is None:
            raise Refused(f"[canopen] needs '{k}'")
        return default
    v = keys[k][0]
    try:
        x = int(v, 0) if kind is int else float(v)
    except ValueError:
        raise Refused(f"{where(keys, k)}: [canopen] {k}: expected {'an integer' if kind is int else 'a number'}, "
                      f"got '{v}'")
    if (kind is float and not math.isfinite(x)) or (lo is not None and x < lo) or (hi is not None and x > hi):
        raise Refused(f"{where(keys, k)}: [canopen] {k} = {v}: outside [{lo}, {hi}]")
    return x


class Role:
    """One side of the loop: the AO (RPDO1 -> 0x6411) or the AI (TPDO1 <- 0x6401)."""

    def __init__(self, name, node, eds, channel, ini_where):
        self.name, self.node, self.eds, self.channel, self.ini_where = name, node, eds, channel, ini_where
        ao = name == "AO"
        self.io_index = 0x6411 if ao else 0x6401
        self.comm, self.mapping = (0x1400, 0x1600) if ao else (0x1800, 0x1A00)
        self.cob_id = (0x200 if ao else 0x180) + node
        self.map_entry = self.io_index << 16 | channel << 8 | 16
        self.pdo = "RPDO1" if ao else "TPDO1"
        self.device_bit = DEVICE_AO if ao else DEVICE_AI


def read_config(paths):
    keys, header = read_section(paths, "canopen", KEYS)
    if header is None:
        return None
    ao_node = number(keys, "ao_node", int, lo=1, hi=127)
    ai_node = number(keys, "ai_node", int, lo=1, hi=127)
    eds = {}
    for side in ("ao", "ai"):
        k = f"{side}_eds"
        other = "ai_eds" if side == "ao" else "ao_eds"
        src = k if k in keys else other if other in keys else None
        if src is None:
            raise Refused(f"{header[0]}:{header[1]}: [canopen] needs 'ao_eds' (and 'ai_eds' when it differs)")
        v, p, n = keys[src]
        eds[side] = (os.path.join(os.path.dirname(os.path.abspath(p)), v), f"{p}:{n}")
    cfg = {
        "ao": Role("AO", ao_node, eds["ao"][0], number(keys, "ao_channel", int, 1, 1, 254), eds["ao"][1]),
        "ai": Role("AI", ai_node, eds["ai"][0], number(keys, "ai_channel", int, 1, 1, 254), eds["ai"][1]),
        "setpoint_gain": number(keys, "setpoint_gain", float, 1.0),
        "setpoint_offset": number(keys, "setpoint_offset", float, 0.0),
        "sample_gain_m": number(keys, "sample_gain_m", float, 1.0),
        "sample_offset_m": number(keys, "sample_offset_m", float, 0.0),
        "heartbeat_producer_ms": number(keys, "heartbeat_producer_ms", int, 100, 1, 65535),
        "sdo_timeout_s": number(keys, "sdo_timeout_ms", int, SDO_TIMEOUT_MS, 1, 600000) / 1000.0,
        "header": header,
        # Where a value that does not fit the field points: the gain that scales it.
        "setpoint_where": where(keys, "setpoint_gain") if "setpoint_gain" in keys else eds["ao"][1],
        "sample_where": where(keys, "sample_gain_m") if "sample_gain_m" in keys else eds["ai"][1],
    }
    for k in ("setpoint_gain", "sample_gain_m"):
        if cfg[k] == 0:
            raise Refused(f"{where(keys, k)}: [canopen] {k} must be non-zero")
    return cfg


def load_od(role):
    import canopen
    try:
        return canopen.import_od(role.eds, role.node)
    except Exception as e:   # python-canopen raises several types for unreadable files
        raise Refused(f"{role.ini_where}: node {role.node} ({role.name}): cannot read {role.eds}: {e}")


def check_od(role, od):
    """The objects this role needs, as the EDS has them."""
    def need(index, sub=None):
        if index not in od:
            raise Refused(f"{role.eds}: node {role.node} ({role.name}): the EDS has no object 0x{index:04X} "
                          f"({role.pdo} needs it)")
        if sub is None:
            return od[index]
        obj = od[index]
        if sub not in obj:
            raise Refused(f"{role.eds}: node {role.node} ({role.name}): the EDS has no 0x{index:04X}:{sub:02X}")
        return obj[sub]
    for index in (0x1000, 0x1017):
        need(index)
    for sub in (1, 2):
        need(role.comm, sub)
    need(role.mapping, 0)
    need(role.mapping, 1)
    io = need(role.io_index, role.channel)
    if io.data_type != INT16:
        raise Refused(f"{role.eds}: node {role.node} ({role.name}): 0x{role.io_index:04X}:{role.channel:02X} "
                      f"'{io.name}' is data type 0x{io.data_type:04X}, not INT16 (0x0003): {role.pdo} maps 16 bits")
    if not io.pdo_mappable:
        raise Refused(f"{role.eds}: node {role.node} ({role.name}): 0x{role.io_index:04X}:{role.channel:02X} "
                      f"'{io.name}' is not PDO-mappable (PDOMapping=0): {role.pdo} cannot carry the channel")
    entry = od[role.mapping][1]
    if not entry.writable and (entry.default or 0) != role.map_entry:
        raise Refused(f"{role.eds}: node {role.node} ({role.name}): 0x{role.mapping:04X}:01 is read-only with "
                      f"0x{entry.default or 0:08X}, not 0x{role.map_entry:08X} (0x{role.io_index:04X}:"
                      f"{role.channel:02X}, 16 bits)")


def table(cfg):
    """The frame table: RPDO1 as SETPOINT, TPDO1 as SAMPLE, values through the gains."""
    ao, ai = cfg["ao"], cfg["ai"]
    g, o = cfg["setpoint_gain"], cfg["setpoint_offset"]
    gx, ox = cfg["sample_gain_m"], cfg["sample_offset_m"]
    return [
        message_line("setpoint", ao.cob_id, False, False, 2, 0, f"RPDO1_node{ao.node}", ao.eds),
        message_line("sample", ai.cob_id, False, False, 2, 0, f"TPDO1_node{ai.node}", ai.eds),
        # volts = (raw - offset) / gain; metres = raw * gain + offset (INT16 raw).
        field_line("setpoint", 0, 0, 16, False, True, 1.0 / g, -o / g if o else 0.0, None, None,
                   f"RPDO1_node{ao.node}.0x6411sub{ao.channel}", cfg["setpoint_where"]),
        field_line("sample", 0, 0, 16, False, True, gx, ox, None, None,
                   f"TPDO1_node{ai.node}.0x6401sub{ai.channel}", cfg["sample_where"]),
    ]


class Bus:
    """SDO and NMT to the nodes, through python-canopen's RemoteNode."""

    def __init__(self, interface, sdo_timeout_s):
        self.sdo_timeout_s = sdo_timeout_s
        import canopen
        self.canopen = canopen
        self.network = canopen.Network()
        try:
            self.network.connect(interface="socketcan", channel=interface)
        except Exception as e:
            raise Refused(f"cannot open CAN interface {interface}: {e}")
        self.nodes = {}

    def node(self, role, od):
        if role.node not in self.nodes:
            n = self.canopen.RemoteNode(role.node, od)
            n.sdo.RESPONSE_TIMEOUT = self.sdo_timeout_s
            self.network.add_node(n)
            self.nodes[role.node] = n
        return self.nodes[role.node]

    def close(self):
        self.network.disconnect()


def configure(bus, roles, od, cfg):
    """One node and its roles (AO, AI or both); returns the objects written, read back."""
    from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError
    first = roles[0]
    node = bus.node(first, od)
    label = f"node {first.node} ({'+'.join(r.name for r in roles)})"

    def sdo(what, index, sub, value=None, size=4):
        obj = f"0x{index:04X}:{sub:02X}"
        try:
            if value is None:
                return int.from_bytes(node.sdo.upload(index, sub), "little")
            node.sdo.download(index, sub, value.to_bytes(size, "little"))
        except SdoCommunicationError as e:
            raise Refused(f"{label} does not answer: SDO {what} of {obj} timed out ({e}; "
                          f"{bus.sdo_timeout_s:g} s): is the node on the bus, at this id and bit rate?")
        except SdoAbortedError as e:
            raise Refused(f"{label}: SDO {what} of {obj}" + (f" = 0x{value:X}" if value is not None else "") +
                          f" aborted by the node: {e}")
        return None

    final = {}   # (index, sub) -> (value, size): the last value written is what the node must hold

    def write(index, sub, value, size):
        sdo("write", index, sub, value, size)
        final[(index, sub)] = (value, size)

    node.nmt.send_command(0x82)   # reset communication: the node boots into pre-operational
    try:
        node.nmt.wait_for_bootup(BOOT_WAIT_S)
    except Exception:
        pass                       # a node that sends no boot-up is caught by the SDOs below
    node.nmt.send_command(0x80)
    device = sdo("read", 0x1000, 0)
    if device & 0xFFFF != CIA401:
        raise Refused(f"{label}: 0x1000:00 device type is 0x{device:08X}, profile {device & 0xFFFF}, "
                      f"not CiA 401 (0x....0191)")
    for role in roles:
        if not device & role.device_bit:
            raise Refused(f"{label}: 0x1000:00 device type 0x{device:08X} has no analog "
                          f"{'outputs (bit 19)' if role.name == 'AO' else 'inputs (bit 18)'}")
    write(0x1017, 0, cfg["heartbeat_producer_ms"], 2)
    for role in roles:
        # CiA 301's order: the PDO invalid (COB-ID bit 31) while its mapping changes.
        write(role.comm, 1, 0x80000000 | role.cob_id, 4)
        write(role.comm, 2, TRANSMISSION_SYNC, 1)
        write(role.mapping, 0, 0, 1)
        write(role.mapping, 1, role.map_entry, 4)
        write(role.mapping, 0, 1, 1)
        write(role.comm, 1, role.cob_id, 4)
    # Every other PDO of the node (an AO module's TPDO, an AI module's RPDO, PDO2-512)
    # would load the bus unaccounted for: invalid.
    used = {r.comm for r in roles}
    for index in list(range(0x1400, 0x1600)) + list(range(0x1800, 0x1A00)):
        if index in od and index not in used and 1 in od[index]:
            cob = sdo("read", index, 1)
            if not cob & 0x80000000:
                write(index, 1, cob | 0x80000000, 4)
    for (index, sub), (value, size) in final.items():
        got = sdo("read", index, sub)
        if got != value:
            raise Refused(f"{label}: 0x{index:04X}:{sub:02X} read back 0x{got:0{2 * size}X} after writing "
                          f"0x{value:0{2 * size}X}" + (" (the PDO mapping differs from the one asked for)"
                                                       if index in (0x1600, 0x1A00) else ""))
    return [f"0x{i:04X}:{s:02X}=0x{v:X}" for (i, s), (v, _) in final.items()]


def probe(bus, roles, od):
    """Read-only: the node answers SDO and says CiA 401 with the I/O its roles need."""
    from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError
    node = bus.node(roles[0], od)
    label = f"node {roles[0].node} ({'+'.join(r.name for r in roles)})"
    try:
        device = int.from_bytes(node.sdo.upload(0x1000, 0), "little")
        vendor = int.from_bytes(node.sdo.upload(0x1018, 1), "little") if 0x1018 in od else None
    except SdoCommunicationError as e:
        raise Refused(f"{label} does not answer: SDO read of 0x1000:00 timed out ({e}; {bus.sdo_timeout_s:g} s)")
    except SdoAbortedError as e:
        raise Refused(f"{label}: SDO read aborted by the node: {e}")
    if device & 0xFFFF != CIA401 or any(not device & r.device_bit for r in roles):
        raise Refused(f"{label}: 0x1000:00 device type 0x{device:08X} is not CiA 401 with the analog I/O asked for")
    return f"# {label} answers SDO: device type 0x{device:08X}" + (
        f", vendor id 0x{vendor:08X}" if vendor is not None else "")


def resolve(paths, interface, probe_only=False):
    cfg = read_config(paths)
    if cfg is None:
        return []
    ods = {}
    for key in ("ao", "ai"):
        role = cfg[key]
        od = ods.get((role.node, role.eds)) or load_od(role)
        ods[(role.node, role.eds)] = od
        check_od(role, od)
    if cfg["ao"].node == cfg["ai"].node and cfg["ao"].eds != cfg["ai"].eds:
        raise Refused(f"{cfg['ai'].ini_where}: node {cfg['ai'].node} is both AO and AI but ao_eds and ai_eds differ")
    out = table(cfg)
    if interface:
        bus = Bus(interface, cfg["sdo_timeout_s"])
        try:
            by_node = {}
            for key in ("ao", "ai"):
                by_node.setdefault(cfg[key].node, []).append(cfg[key])
            for n, roles in by_node.items():
                od = ods[(roles[0].node, roles[0].eds)]
                if probe_only:
                    out.append(probe(bus, roles, od))
                    continue
                done = configure(bus, roles, od, cfg)
                out.append(f"# configured node {n}: {' '.join(done)}")
        finally:
            bus.close()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", action="append", required=True, help="daq_bridge INI file (repeatable, in order)")
    ap.add_argument("--interface", help="configure the nodes over this SocketCAN interface (else: EDS only)")
    ap.add_argument("--probe", action="store_true", help="with --interface: only read 0x1000 and 0x1018:01")
    args = ap.parse_args()
    t0 = time.monotonic()
    # python-canopen logs through logging; its warnings must not land in the table.
    logging.getLogger().addHandler(logging.NullHandler())
    try:
        lines = resolve(args.config, args.interface, args.probe)
    except (Refused, OSError) as e:
        print(f"canopen_setup: {e}", file=sys.stderr)
        return 2
    for line in lines:
        print(line)
    if args.interface:
        print(f"# {'probed' if args.probe else 'configured'} in {time.monotonic() - t0:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
