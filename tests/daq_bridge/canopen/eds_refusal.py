#!/usr/bin/env python3
"""daq_bridge --check-config on a [canopen] rig whose EDS is config/canopen/pea_cia401.eds
with one change (no bus needed: the EDS is checked before any SDO). Prints daq_bridge's
output and exits with its exit code, for pea_expect_test.

  eds_refusal.py DAQ_BRIDGE BRIDGE_INI CANOPEN_INI EDS VARIANT
VARIANT: ok (unchanged) | no_tpdo_mapping (no 0x1A00) | ao_int8 (0x6411:01 INTEGER8) |
         ai_not_mappable (0x6401:01 PDOMapping=0) | dbc_too (a [dbc] section as well)
"""
import os
import re
import subprocess
import sys
import tempfile


def edit(text, variant):
    if variant == "no_tpdo_mapping":   # the [1A00] and [1A00subN] sections, and its entry in the list
        text = re.sub(r"\[1A00(sub\d+)?\][^\[]*", "", text)

        def renumber(m):
            objs = [o for o in re.findall(r"^\d+=(0x[0-9A-Fa-f]+)$", m.group(2), re.M) if o.upper() != "0X1A00"]
            return m.group(1) + f"SupportedObjects={len(objs)}\n" + "".join(
                f"{i}={o}\n" for i, o in enumerate(objs, 1))
        return re.sub(r"(\[OptionalObjects\]\n)SupportedObjects=\d+\n((?:\d+=0x[0-9A-Fa-f]+\n)*)", renumber, text)
    if variant == "ao_int8":
        return re.sub(r"(\[6411sub1\][^\[]*?DataType=)0x0003", r"\g<1>0x0002", text)
    if variant == "ai_not_mappable":
        return re.sub(r"(\[6401sub1\][^\[]*?PDOMapping=)1", r"\g<1>0", text)
    return text


def main():
    bridge, bridge_ini, canopen_ini, eds, variant = sys.argv[1:6]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "module.eds")
        open(path, "w").write(edit(open(eds).read(), variant))
        rig = os.path.join(tmp, "rig.ini")
        with open(rig, "w") as f:
            f.write("[canopen]\nao_eds = module.eds\nai_eds = module.eds\n")
        extra = []
        if variant == "dbc_too":
            dbc = os.path.join(tmp, "dbc.ini")
            open(dbc, "w").write("; a DBC mapping as well\n[dbc]\nfile = x.dbc\n")
            extra = ["--config", dbc]
        p = subprocess.run([bridge, "--config", bridge_ini, "--config", canopen_ini, "--config", rig, *extra,
                            "--check-config"], capture_output=True, text=True)
        sys.stdout.write(p.stdout.replace(tmp, "TMP") + p.stderr.replace(tmp, "TMP"))
        return p.returncode


if __name__ == "__main__":
    sys.exit(main())
