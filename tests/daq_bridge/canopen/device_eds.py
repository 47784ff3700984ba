#!/usr/bin/env python3
"""config/canopen/pea_cia401.eds as python-canopen (a CANopen stack nobody here wrote)
reads it: every object the CANopen contract needs, with its CiA 301/401 data type,
access and default, and the PDOs as canopen's own PDO code decodes them.

The expected values are written out from CiA 301 / CiA 401 and the contract, not
read from the EDS. Exit 0 and "EDS ok" when all hold; 1 with one line per mismatch."""
import argparse
import sys

import canopen
from canopen.objectdictionary import datatypes as dt

# CiA 401 device type: profile 401 (0x191), bits 16..23 the I/O functions present
# (bit 0 digital in, 1 digital out, 2 analog in, 3 analog out).
DEVICE_TYPE = 0x191 | ((1 << 2) | (1 << 3)) << 16


def mapping(index, sub, bits):
    """A PDO mapping entry: index << 16 | sub-index << 8 | bit length (CiA 301 7.4.2)."""
    return index << 16 | sub << 8 | bits


def expected(node_id):
    """(index, sub) -> (data type, access types allowed, default); None: any default."""
    return {
        (0x1000, 0): (dt.UNSIGNED32, {"ro", "const"}, DEVICE_TYPE),
        (0x1001, 0): (dt.UNSIGNED8, {"ro"}, 0),
        (0x1005, 0): (dt.UNSIGNED32, {"rw"}, 0x80),
        (0x1014, 0): (dt.UNSIGNED32, {"rw", "ro"}, 0x80 + node_id),
        (0x1017, 0): (dt.UNSIGNED16, {"rw"}, None),
        (0x1018, 0): (dt.UNSIGNED8, {"ro", "const"}, 4),
        (0x1018, 1): (dt.UNSIGNED32, {"ro", "const"}, None),
        (0x1018, 2): (dt.UNSIGNED32, {"ro", "const"}, None),
        (0x1018, 3): (dt.UNSIGNED32, {"ro", "const"}, None),
        (0x1018, 4): (dt.UNSIGNED32, {"ro", "const"}, None),
        (0x1400, 1): (dt.UNSIGNED32, {"rw"}, 0x200 + node_id),
        (0x1400, 2): (dt.UNSIGNED8, {"rw"}, 1),
        (0x1600, 0): (dt.UNSIGNED8, {"rw"}, 1),
        (0x1600, 1): (dt.UNSIGNED32, {"rw"}, mapping(0x6411, 1, 16)),
        (0x1800, 1): (dt.UNSIGNED32, {"rw"}, 0x180 + node_id),
        (0x1800, 2): (dt.UNSIGNED8, {"rw"}, 1),
        (0x1A00, 0): (dt.UNSIGNED8, {"rw"}, 1),
        (0x1A00, 1): (dt.UNSIGNED32, {"rw"}, mapping(0x6401, 1, 16)),
        (0x6401, 0): (dt.UNSIGNED8, {"ro", "const"}, 1),
        (0x6401, 1): (dt.INTEGER16, {"ro"}, None),
        (0x6411, 0): (dt.UNSIGNED8, {"ro", "const"}, 1),
        (0x6411, 1): (dt.INTEGER16, {"rww", "rw"}, None),
    }


def check_node(path, node_id):
    errors = []
    od = canopen.import_od(path, node_id=node_id)
    for (index, sub), (data_type, access, default) in expected(node_id).items():
        where = f"node {node_id} 0x{index:04X}:{sub:02X}"
        try:
            var = od[index] if (sub == 0 and isinstance(od[index], canopen.objectdictionary.ODVariable)) \
                else od[index][sub]
        except KeyError:
            errors.append(f"{where}: missing")
            continue
        if var.data_type != data_type:
            errors.append(f"{where}: data type 0x{var.data_type:04X}, expected 0x{data_type:04X}")
        if var.access_type not in access:
            errors.append(f"{where}: access {var.access_type}, expected one of {sorted(access)}")
        if default is not None and var.default != default:
            errors.append(f"{where}: default {var.default!r}, expected 0x{default:X}")
    for index in (0x6401, 0x6411):
        if not od[index][1].pdo_mappable:
            errors.append(f"node {node_id} 0x{index:04X}:01 is not PDO-mappable")
    # The PDOs as python-canopen's PDO code reads them from the dictionary.
    network = canopen.Network()
    node = network.add_node(canopen.RemoteNode(node_id, od))
    node.tpdo.read(from_od=True)
    node.rpdo.read(from_od=True)
    for name, pdo, cob_id, obj in (("TPDO1", node.tpdo[1], 0x180 + node_id, 0x6401),
                                   ("RPDO1", node.rpdo[1], 0x200 + node_id, 0x6411)):
        got = (pdo.cob_id, pdo.trans_type, pdo.enabled, [(v.index, v.subindex, v.length) for v in pdo.map])
        want = (cob_id, 1, True, [(obj, 1, 16)])
        if got != want:
            errors.append(f"node {node_id} {name}: (cob_id, trans_type, enabled, map) {got}, expected {want}")
    info = od.device_information
    if od[0x1018][1].default != info.vendor_number or od[0x1018][2].default != info.product_number:
        errors.append(f"0x1018 vendor/product {od[0x1018][1].default:#x}/{od[0x1018][2].default:#x} differ from "
                      f"[DeviceInfo] {info.vendor_number:#x}/{info.product_number:#x}")
    if (info.nr_of_RXPDO, info.nr_of_TXPDO) != (1, 1):
        errors.append(f"[DeviceInfo] NrOfRXPDO/NrOfTXPDO {info.nr_of_RXPDO}/{info.nr_of_TXPDO}, expected 1/1")
    return errors


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eds")
    args = ap.parse_args()
    errors = check_node(args.eds, 2) + check_node(args.eds, 3)
    for e in errors:
        print(f"{args.eds}: {e}")
    if errors:
        print(f"EDS FAILED: {len(errors)} mismatches")
        return 1
    print(f"EDS ok: {len(expected(2))} objects of the contract, PDOs as python-canopen {canopen.__version__} reads them")
    return 0


if __name__ == "__main__":
    sys.exit(main())
