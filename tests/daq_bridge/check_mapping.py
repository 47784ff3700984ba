#!/usr/bin/env python3
"""pea.dbc is one mapping among others: `daq_bridge --print-config` of the built-in
layout and of config/can/pea_mapped.ini (pea.dbc through the [dbc] path, cantools)
give the same frame table, line for line, but for the header and where each signal
was mapped. Usage: check_mapping.py DAQ_BRIDGE BRIDGE_INI MAPPING_INI"""
import re
import subprocess
import sys


def table(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        print(f"FAIL: {' '.join(cmd)} exited {r.returncode}: {r.stderr.strip()}")
        sys.exit(1)
    lines = r.stdout.splitlines()
    return [re.sub(r"  from \S+$", "", ln) for ln in lines[1:]], lines[0]


def main():
    bridge, ini, mapping = sys.argv[1:4]
    builtin, h1 = table([bridge, "--config", ini, "--print-config"])
    mapped, h2 = table([bridge, "--config", ini, "--config", mapping, "--print-config"])
    print(h1)
    print(h2)
    if "DBC mapping" not in h2 or "built-in" not in h1:
        print("FAIL: the mapping was not used")
        return 1
    if len(builtin) < 15 or builtin != mapped:
        for a, b in zip(builtin, mapped):
            if a != b:
                print(f"FAIL: built-in  {a}\n      mapped    {b}")
        return 1
    print(f"the {len(builtin)} lines of the frame table are the same")
    return 0


if __name__ == "__main__":
    sys.exit(main())
