#!/usr/bin/env python3
"""./hil bench: runs every benchmark of bench/, shows each one's own table, then one
summary table of the figures against their targets (lines "summary: figure | value |
target | met/MISSED" that each benchmark prints). A missed target stays missed."""
import os
import platform
import subprocess
import sys


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def main():
    build = sys.argv[1]
    benches = [
        [f"{build}/bench/bench_plant_speed"],
        [f"{build}/bench/bench_loop_latency", f"{build}/controller/controller", "20000"],
        [f"{build}/bench/bench_rt_jitter", "10"],
    ]
    # Benchmarks of the other components, when built: bench_<component>_*.
    known = {os.path.basename(b[0]) for b in benches}
    for name in sorted(os.listdir(f"{build}/bench")):
        path = f"{build}/bench/{name}"
        if name.startswith("bench_") and name not in known and os.access(path, os.X_OK) and os.path.isfile(path):
            benches.append([path])
    summary = []
    for cmd in benches:
        if not os.path.exists(cmd[0]):
            print(f"(missing {cmd[0]})")
            continue
        print(f"\n$ {' '.join(os.path.basename(c) if i == 0 else c for i, c in enumerate(cmd))}")
        proc = subprocess.run(cmd, capture_output=True, text=True)
        for line in proc.stdout.splitlines():
            if line.startswith("summary:"):
                summary.append([f.strip() for f in line[len("summary:"):].split("|")])
            else:
                print(line)
        if proc.returncode != 0:
            print(proc.stderr)
            summary.append([os.path.basename(cmd[0]), f"failed ({proc.returncode})", "", "MISSED"])
    print(f"\nSummary on {cpu_model()}, {os.cpu_count()} CPUs, kernel {platform.release()}")
    print("| figure | measured | target | |")
    print("|---|---|---|---|")
    for row in summary:
        print("| " + " | ".join(row + [""] * (4 - len(row))) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
