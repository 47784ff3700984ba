#!/usr/bin/env python3
"""A CiA 401 device emulated by python-canopen, the conformance peer of daq_bridge's
CANopen master (nobody here wrote its SDO server, NMT slave or heartbeat producer:
canopen.LocalNode does them, from the EDS). This script adds what LocalNode leaves to
the application: the boot-up after a reset, the synchronous PDOs (on each SYNC: apply
the RPDO received since the last one, then send the TPDO), and a plant behind them
(AI raw = the AO raw applied last, on whichever node, x --plant-gain: a static actuator).

  peer.py --interface vcan0 --eds FILE --node 2 [--node 3] [--plant-gain 0.7555]

Commands on stdin, one a line (the vcan scenario drives it):
  fixed_mapping N    node N's 0x1A00:01 reads back 0x64010208 whatever was written
                     (a device whose DCF mapping differs from the one the master asks for)
  normal             undo fixed_mapping
  emcy N CODE        node N sends EMCY CODE (0 = error reset)
  dump PATH          write what it saw (JSON): OD values, NMT states, RPDOs applied
Prints 'peer ready' once its nodes are on the bus, 'ok CMD' after each command.
"""
import argparse
import json
import logging
import os
import struct
import sys
import threading
import time

import canopen

COMM_IDS = [(0x1400, 1), (0x1400, 2), (0x1600, 0), (0x1600, 1), (0x1800, 1), (0x1800, 2), (0x1A00, 0),
            (0x1A00, 1), (0x1017, 0)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--interface", default="vcan0")
    ap.add_argument("--eds", required=True)
    ap.add_argument("--node", type=int, action="append", required=True)
    ap.add_argument("--plant-gain", type=float, default=0.7555)
    args = ap.parse_args()
    logging.getLogger().addHandler(logging.NullHandler())
    network = canopen.Network()
    # Kernel filters: only NMT, SYNC, the RPDOs and SDO requests reach Python (in a TCG VM
    # every frame read costs ~1 ms; the bridge's heartbeat traffic and the TPDOs of the
    # other node would crowd out the SYNCs).
    ids = [0x000, 0x080] + [base + n for n in args.node for base in (0x200, 0x600)]
    network.connect(interface="socketcan", channel=args.interface,
                    can_filters=[{"can_id": i, "can_mask": 0x7FF} for i in ids])
    lock = threading.Lock()
    seen = {"nmt": [], "rpdo": {}, "tpdo": {}, "syncs": 0}
    nodes, pending, fixed = {}, {}, set()
    plant = {"ao_raw": 0}   # the AO applied last (on whichever node has it): the plant's input

    def u32(node, index, sub):
        return int.from_bytes(node.get_data(index, sub), "little")

    def on_nmt(can_id, data, timestamp):
        cmd, target = struct.unpack_from("BB", data)
        for n, node in nodes.items():
            if target not in (0, n):
                continue
            if cmd in (0x81, 0x82):   # reset: communication objects back to the EDS's, boot-up, pre-operational
                with lock:
                    for index in [i for i in node.data_store if 0x1000 <= i < 0x2000 or cmd == 0x81]:
                        del node.data_store[index]
                node.nmt.send_command(0x82)
                node.nmt.send_command(0x80)
            with lock:
                seen["nmt"].append([time.time(), n, cmd, node.nmt.state])

    def on_sync(can_id, data, timestamp):
        with lock:
            seen["syncs"] += 1
            for n, node in nodes.items():
                if node.nmt.state != "OPERATIONAL":
                    continue
                if n in pending:   # synchronous RPDO: applied at this SYNC
                    raw = pending.pop(n)
                    node.data_store.setdefault(0x6411, {})[1] = struct.pack("<h", raw)
                    seen["rpdo"].setdefault(n, []).append(raw)
                    plant["ao_raw"] = raw
                cob, kind = u32(node, 0x1800, 1), u32(node, 0x1800, 2)
                if cob & 0x80000000 or kind != 1 or u32(node, 0x1A00, 0) != 1:
                    continue
                entry = u32(node, 0x1A00, 1)
                index, sub = entry >> 16, (entry >> 8) & 0xFF
                ai = max(-32768, min(32767, round(plant["ao_raw"] * args.plant_gain)))
                node.data_store.setdefault(index, {})[sub] = struct.pack("<h", ai)
                network.send_message(cob & 0x7FF, node.get_data(index, sub))
                seen["tpdo"].setdefault(n, []).append(ai)

    def on_rpdo(can_id, data, timestamp):
        n = can_id - 0x200
        node = nodes[n]
        with lock:
            cob = u32(node, 0x1400, 1)
            if cob & 0x80000000 or cob & 0x7FF != can_id or node.nmt.state != "OPERATIONAL" or len(data) < 2:
                return
            pending[n] = struct.unpack_from("<h", data)[0]

    for n in args.node:
        node = canopen.LocalNode(n, args.eds)
        network.add_node(node)
        nodes[n] = node

        def reader(index, subindex, od, n=n):
            return 0x64010208 if n in fixed and index == 0x1A00 and subindex == 1 else None
        node.add_read_callback(reader)
        network.subscribe(0x200 + n, on_rpdo)
    network.subscribe(0, on_nmt)
    network.subscribe(0x80, on_sync)
    for n, node in nodes.items():   # power-on: boot-up, then pre-operational with the EDS's heartbeat
        node.nmt.send_command(0x82)
        node.nmt.send_command(0x80)
    print("peer ready", flush=True)
    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        if words[0] == "fixed_mapping":
            fixed.add(int(words[1]))
        elif words[0] == "normal":
            fixed.clear()
        elif words[0] == "emcy":
            nodes[int(words[1])].emcy.send(int(words[2], 0), 0x01 if int(words[2], 0) else 0, b"\x00" * 5)
        elif words[0] == "dump":
            with lock:
                od = {str(n): {f"0x{i:04X}:{s:02X}": u32(node, i, s) for i, s in COMM_IDS}
                      for n, node in nodes.items()}
                state = {str(n): node.nmt.state for n, node in nodes.items()}
                out = dict(seen, od=od, state=state)
                with open(words[1] + ".tmp", "w") as f:
                    json.dump(out, f)
            os.replace(words[1] + ".tmp", words[1])
        print(f"ok {line.strip()}", flush=True)
    network.disconnect()
    return 0


if __name__ == "__main__":
    sys.exit(main())
