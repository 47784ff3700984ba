#!/usr/bin/env python3
"""./hil bench's FMU row: exports config/actuators/apa230l.ini as an FMU (tools/fmu.py)
and runs bench_fmu_plant on it (the FMU against the built-in plant, same run)."""
import argparse
import os
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", default="out/bench")
    a = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    preset = os.path.join(root, "config", "actuators", "apa230l.ini")
    os.makedirs(a.out, exist_ok=True)
    fmu = os.path.join(a.out, "apa230l.fmu")
    p = subprocess.run([sys.executable, os.path.join(root, "tools", "fmu.py"), "--build", a.build, preset, fmu],
                       capture_output=True, text=True)
    if p.returncode != 0:
        print(p.stdout + p.stderr, file=sys.stderr)
        return p.returncode
    return subprocess.run([os.path.join(a.build, "bench", "bench_fmu_plant"), fmu, preset]).returncode


if __name__ == "__main__":
    sys.exit(main())
