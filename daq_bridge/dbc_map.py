#!/usr/bin/env python3
"""dbc_map: resolves the [dbc] section of daq_bridge's INI files against a DBC.

daq_bridge and board_emulator run this once at start (daq_bridge/dbc_map.c) when a
[dbc] section names a file; cantools parses the DBC, this script checks the mapping
and prints the resolved table, which the C side loads and packs and unpacks from,
allocation-free, for the rest of the run. Parsing here rather than in C: a DBC is a
large grammar (attributes, value tables, multiplexing, Motorola bit numbering, CAN FD
frame formats) that cantools, a well-kept library, already reads; the C side keeps
only the arithmetic it needs on the hot path.

Usage: dbc_map.py --config FILE [--config FILE ...]   (the same files, in order)

Refused, with the INI's file:line and the DBC's own names (exit 2): a DBC that
cantools cannot read, a MESSAGE.SIGNAL not in it, two mapped signals (or a signal
and its message's multiplexer) sharing bits, a multiplexed signal whose message has
no multiplexer, signals of one role set in different multiplexer pages, nested
multiplexing. (Values out of a field's range need the supervisor's limits: the C
side checks those, with the file:line printed here.)

Output, one line each ('-' for none; all numbers in the bridge's units, i.e. the
DBC's factor and offset already combined with the INI's gain and offset):
  message KIND ID EXTENDED FD LENGTH CYCLE_MS NAME MUX_START MUX_LENGTH MUX_BE MUX_VALUE MUX_NAME DBC_LINE
  field KIND SLOT START LENGTH BIG_ENDIAN SIGNED SCALE OFFSET MIN MAX MESSAGE.SIGNAL FILE:LINE
KIND: setpoint sample amplifier_status amplifier_heartbeat sensor_heartbeat; SLOT 0-2
(see ROLES); value = raw * SCALE + OFFSET; MIN/MAX: the DBC's range in those units
(nan when the DBC gives none).
"""
import argparse
import math
import os
import re
import sys

# INI key -> (message kind, slot, gain key, offset key, unit). Slots: setpoint 0
# voltage, 1 counter, 2 enable; sample 0 position, 1 counter, 2 status; amplifier
# status 0 output voltage, 1 counter, 2 faults; heartbeats 0 state, 1 counter, 2 uptime.
ROLES = {
    "setpoint": ("setpoint", 0, "setpoint_gain", "setpoint_offset"),
    "setpoint_counter": ("setpoint", 1, None, None),
    "enable": ("setpoint", 2, None, None),
    "sample": ("sample", 0, "sample_gain_m", "sample_offset_m"),
    "counter": ("sample", 1, None, None),
    "status": ("sample", 2, None, None),
    "amplifier_output": ("amplifier_status", 0, "setpoint_gain", "setpoint_offset"),
    "amplifier_counter": ("amplifier_status", 1, None, None),
    "amplifier_faults": ("amplifier_status", 2, None, None),
    "amplifier_heartbeat_state": ("amplifier_heartbeat", 0, None, None),
    "amplifier_heartbeat": ("amplifier_heartbeat", 1, None, None),
    "amplifier_heartbeat_uptime": ("amplifier_heartbeat", 2, None, None),
    "sensor_heartbeat_state": ("sensor_heartbeat", 0, None, None),
    "sensor_heartbeat": ("sensor_heartbeat", 1, None, None),
    "sensor_heartbeat_uptime": ("sensor_heartbeat", 2, None, None),
}
NUMBERS = {"setpoint_gain": 1.0, "setpoint_offset": 0.0, "sample_gain_m": 1.0, "sample_offset_m": 0.0}
REQUIRED = ("file", "setpoint", "sample")


class Refused(Exception):
    pass


def read_section(paths, section, allowed):
    """The [section] keys of the files in order (the last one wins): key -> (value,
    file, line), and where the section first starts ((file, line), or None). A key
    not in allowed is refused with its file:line (daq_bridge/canopen_setup.py reads
    [canopen] through this too)."""
    keys, header = {}, None
    for path in paths:
        current = None
        with open(path, encoding="utf-8") as f:
            for n, raw in enumerate(f, 1):
                line = re.sub(r"(^|\s)[;#].*$", "", raw).strip()
                if not line:
                    continue
                m = re.fullmatch(r"\[([^\]]+)\]", line)
                if m:
                    current = m.group(1).strip()
                    if current == section and header is None:
                        header = (path, n)
                    continue
                if current != section:
                    continue
                k, sep, v = line.partition("=")
                k, v = k.strip(), v.strip()
                if not sep or k not in allowed:
                    raise Refused(f"{path}:{n}: [{section}] unknown key '{k}' (keys: {', '.join(allowed)})")
                keys[k] = (v, path, n)
    return keys, header


def read_dbc_sections(paths):
    """The [dbc] keys of the files in order (the last one wins): key -> (value, file, line)."""
    return read_section(paths, "dbc", ["file"] + list(ROLES) + list(NUMBERS))[0]


def message_line(kind, frame_id, extended, fd, length, cycle_ms, name, where, mux_txt="0 0 0 0 -"):
    """One 'message' line of the resolved table (the format in this file's docstring)."""
    return f"message {kind} {frame_id} {int(extended)} {int(fd)} {length} {cycle_ms} {name} {mux_txt} {where}"


def field_line(kind, slot, start, length, big_endian, signed, scale, offset, lo, hi, name, where):
    """One 'field' line of the resolved table; lo, hi None when there is no range."""
    return (f"field {kind} {slot} {start} {length} {int(big_endian)} {int(signed)} {scale!r} {offset!r} "
            f"{'nan' if lo is None else repr(float(lo))} {'nan' if hi is None else repr(float(hi))} {name} {where}")


def dbc_lines(path):
    """Line numbers of the DBC's messages and signals, and each signal's multiplex
    marker as written (cantools drops a marker whose message has no multiplexer)."""
    msg_line, sig_line, marker = {}, {}, {}
    current = None
    with open(path, encoding="utf-8", errors="replace") as f:
        for n, line in enumerate(f, 1):
            m = re.match(r"\s*BO_\s+(\d+)\s+(\w+)\s*:", line)
            if m:
                current = m.group(2)
                msg_line[current] = n
                continue
            m = re.match(r"\s*SG_\s+(\w+)\s*(\S*)\s*:", line)
            if m and current:
                sig_line[(current, m.group(1))] = n
                marker[(current, m.group(1))] = m.group(2)
            elif not line.strip():
                current = None
    return msg_line, sig_line, marker


def bits_of(sig):
    """The set of (byte, bit) a signal occupies, in the DBC's numbering."""
    out = set()
    pos = sig.start
    if sig.byte_order == "little_endian":
        for i in range(sig.length):
            out.add(pos + i)
        return out
    for _ in range(sig.length):   # Motorola: MSB first, then down the byte, then the next byte's bit 7
        out.add(pos)
        pos = pos + 15 if pos % 8 == 0 else pos - 1
    return out


def resolve(paths):
    keys = read_dbc_sections(paths)
    if "file" not in keys:
        return []
    for k in REQUIRED:
        if k not in keys:
            v, p, n = keys["file"]
            raise Refused(f"{p}:{n}: [dbc] needs '{k} = MESSAGE.SIGNAL' too")
    dbc_value, dbc_ini, dbc_n = keys["file"]
    dbc_path = os.path.join(os.path.dirname(os.path.abspath(dbc_ini)), dbc_value)
    try:
        import cantools
        # Not strict: vendor DBCs often give one set of bits two names (a word and its
        # bytes); only the mapped signals must not overlap, checked below.
        db = cantools.database.load_file(dbc_path, database_format="dbc", strict=False)
    except Exception as e:   # cantools raises several types for unreadable files
        raise Refused(f"{dbc_ini}:{dbc_n}: [dbc] file {dbc_path}: cantools cannot read it: {e}")
    msg_line, sig_line, marker = dbc_lines(dbc_path)
    numbers = dict(NUMBERS)
    for k in NUMBERS:
        if k in keys:
            v, p, n = keys[k]
            try:
                numbers[k] = float(v)
            except ValueError:
                raise Refused(f"{p}:{n}: [dbc] {k}: expected a number, got '{v}'")
            if not math.isfinite(numbers[k]) or (k.endswith("gain") or k.endswith("gain_m")) and numbers[k] == 0:
                raise Refused(f"{p}:{n}: [dbc] {k} must be finite{' and non-zero' if 'gain' in k else ''}")

    dbc_ref = f"{dbc_path}"
    messages, fields = {}, []
    for role, (kind, slot, gain_key, offset_key) in ROLES.items():
        if role not in keys:
            continue
        value, p, n = keys[role]
        where = f"{p}:{n}"
        mname, dot, sname = value.partition(".")
        if not dot or not mname or not sname:
            raise Refused(f"{where}: [dbc] {role}: expected MESSAGE.SIGNAL, got '{value}'")
        try:
            msg = db.get_message_by_name(mname)
        except KeyError:
            names = ", ".join(m.name for m in db.messages)
            raise Refused(f"{where}: [dbc] {role} = {value}: no message '{mname}' in {dbc_ref} (it has: {names})")
        sig = next((s for s in msg.signals if s.name == sname), None)
        if sig is None:
            names = ", ".join(s.name for s in msg.signals)
            raise Refused(f"{where}: [dbc] {role} = {value}: message {mname} ({dbc_ref}:{msg_line.get(mname, '?')}) "
                          f"has no signal '{sname}' (it has: {names})")
        mk = marker.get((mname, sname), "")
        if re.fullmatch(r"m\d+", mk) and not msg.is_multiplexed():
            raise Refused(f"{where}: [dbc] {role} = {value}: {sname} is multiplexed ({mk}, "
                          f"{dbc_ref}:{sig_line.get((mname, sname), '?')}) but message {mname} has no "
                          f"multiplexer signal (M)")
        if re.fullmatch(r"m\d+M", mk) or (sig.multiplexer_signal and next(
                s for s in msg.signals if s.name == sig.multiplexer_signal).multiplexer_ids):
            raise Refused(f"{where}: [dbc] {role} = {value}: nested (extended) multiplexing is not supported")
        if sig.is_multiplexer:
            raise Refused(f"{where}: [dbc] {role} = {value}: {sname} is {mname}'s multiplexer, not a data signal")
        if sig.is_float:
            raise Refused(f"{where}: [dbc] {role} = {value}: float signals are not supported")
        mux_value = None
        if sig.multiplexer_ids:
            if len(sig.multiplexer_ids) != 1:
                raise Refused(f"{where}: [dbc] {role} = {value}: {sname} stands in several multiplexer pages")
            mux_value = sig.multiplexer_ids[0]
        entry = messages.setdefault(kind, {"msg": msg, "mux": None, "signals": [], "where": where})
        if entry["msg"] is not msg:
            other = entry["signals"][0]
            raise Refused(f"{where}: [dbc] {role} = {value}: the {kind} signals must be in one message; "
                          f"{other[0]} ({other[2]}) is in {entry['msg'].name}")
        if mux_value is not None:   # unmultiplexed signals stand in every page
            paged = next((o for o in entry["signals"] if o[1].multiplexer_ids), None)
            if paged and entry["mux"] != mux_value:
                raise Refused(f"{where}: [dbc] {role} = {value}: {mname} page {mux_value} but {paged[0]} "
                              f"({paged[2]}) is in page {entry['mux']}: one frame carries one page")
            entry["mux"] = mux_value
        for other_role, other_sig, other_where in entry["signals"]:
            if bits_of(sig) & bits_of(other_sig):
                raise Refused(f"{where}: [dbc] {role} = {value} and {other_role} = {mname}.{other_sig.name} "
                              f"({other_where}) overlap in {mname}: bits {sig.start}|{sig.length} and "
                              f"{other_sig.start}|{other_sig.length} ({dbc_ref}:{sig_line.get((mname, sname), '?')})")
        if mux_value is not None:
            mux = next(s for s in msg.signals if s.name == sig.multiplexer_signal)
            if bits_of(sig) & bits_of(mux):
                raise Refused(f"{where}: [dbc] {role} = {value} overlaps {mname}'s multiplexer {mux.name}")
        entry["signals"].append((role, sig, where))
        # value = (raw * factor + offset_dbc) * g + o  (sample: metres), or
        # (raw * factor + offset_dbc - o) / g       (voltages: signal = volts * gain + offset)
        factor, off = float(sig.scale), float(sig.offset)
        lo, hi = sig.minimum, sig.maximum
        if gain_key is None:
            scale, offset = 1.0, 0.0      # counters, states, flags: raw integers
            lo = hi = None
        elif kind == "sample":
            g, o = numbers[gain_key], numbers[offset_key]
            scale, offset = factor * g, off * g + o
            lo, hi = (None, None) if lo is None or hi is None or lo >= hi else sorted((lo * g + o, hi * g + o))
        else:
            g, o = numbers[gain_key], numbers[offset_key]
            scale, offset = factor / g, (off - o) / g
            lo, hi = (None, None) if lo is None or hi is None or lo >= hi else sorted(((lo - o) / g, (hi - o) / g))
        fields.append((kind, slot, sig, scale, offset, lo, hi, f"{mname}.{sname}", where))

    out = []
    for kind, e in messages.items():
        msg = e["msg"]
        if e["mux"] is not None:
            mux = next(s for s in msg.signals if s.is_multiplexer)
            mux_txt = (f"{mux.start} {mux.length} {int(mux.byte_order == 'big_endian')} {e['mux']} {mux.name}")
        else:
            mux_txt = "0 0 0 0 -"
        cycle = msg.cycle_time if msg.cycle_time else 0
        out.append(message_line(kind, msg.frame_id, msg.is_extended_frame, msg.is_fd, msg.length, cycle, msg.name,
                                f"{dbc_ref}:{msg_line.get(msg.name, '?')}", mux_txt))
    for kind, slot, sig, scale, offset, lo, hi, name, where in fields:
        out.append(field_line(kind, slot, sig.start, sig.length, sig.byte_order == "big_endian", sig.is_signed,
                              scale, offset, lo, hi, name, where))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", action="append", required=True, help="daq_bridge INI file (repeatable, in order)")
    args = ap.parse_args()
    try:
        lines = resolve(args.config)
    except (Refused, OSError) as e:
        print(f"dbc_map: {e}", file=sys.stderr)
        return 2
    for line in lines:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
