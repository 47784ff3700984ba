#!/usr/bin/env python3
"""./hil bench: runs the benchmarks of bench/, shows each one's own output, then one
summary table of the figures against their targets (issue 11): the lines "summary:
figure | value | target | met/MISSED" a benchmark prints, and the figures read here
from the others' output. A missed target stays missed."""
import datetime
import os
import platform
import re
import subprocess
import sys


def verdict(ok):
    return "met" if ok else "MISSED"


def parse_plant_speed(out):
    """The default (exact) mode against the target, the CVODE reference beside it."""
    exact = re.search(r"mechanics = exact \(default\), PI tracking .*?real-time factor ([\d.]+)x \(wall\) "
                      r"([\d.]+)x \(CPU\).*?([\d.]+) us CPU per sample", out)
    cvode = re.search(r"mechanics = cvode, PI tracking .*?real-time factor ([\d.]+)x \(wall\) ([\d.]+)x \(CPU\); "
                      r"([\d.]+) CVODE steps", out)
    if exact:
        rtf = float(exact.group(1))
        ref = f"; CVODE reference, same run: {float(cvode.group(1)):.1f}x, {cvode.group(3)} steps/sample" if cvode else ""
        yield ["plant in-process, 10 kHz, closed loop",
               f"{rtf:.0f}x real time (exact mechanics, {exact.group(3)} us/sample{ref})", ">= 50x", verdict(rtf >= 50)]
    held = re.search(r"mechanics = exact \(default\), 100 V step then held: real-time factor ([\d.]+)x", out)
    held_cv = re.search(r"mechanics = cvode, 100 V step then held: real-time factor ([\d.]+)x", out)
    if held:
        yield ["plant in-process, 10 kHz, command held", f"{float(held.group(1)):.0f}x real time"
               + (f" (CVODE: {float(held_cv.group(1)):.0f}x)" if held_cv else ""), "", ""]


def parse_plant_lockstep(out):
    m = re.search(r"real-time factor ([\d.]+)x; ([\d.]+) us per loop sample", out)
    lost = re.search(r"logged: (\d+) sensor and command messages missing in 3 runs of (\d+) samples", out)
    if m and lost:
        rtf, n_lost = float(m.group(1)), int(lost.group(1))
        yield ["plant + controller + logger, LCM lockstep, 10 kHz, nothing lost",
               f"{rtf:.2f}x real time ({m.group(2)} us/sample); {n_lost} sensor/command messages missing "
               f"from the logs of 3 runs x {lost.group(2)} samples", ">= 2x, 0 missing",
               verdict(rtf >= 2 and n_lost == 0)]
    m = re.search(r"liblcm receive .*?real-time factor ([\d.]+)x \(([\d.]+) us per loop sample\)", out)
    if m:
        yield ["same, every node receiving through liblcm (pea_direct=0)",
               f"{float(m.group(1)):.2f}x real time ({m.group(2)} us/sample)", "", ""]


def parse_controller_step(out):
    for line in out.splitlines():
        m = re.search(r"^\s*(MPC \(\d+,\d+\)[^|]*?)\s+median\s+([\d.]+) us\s+p99\s+([\d.]+) us.*target (median|p99) <= ([\d.]+) us: (met|MISSED)", line)
        if m:
            value = m.group(2) if m.group(4) == "median" else m.group(3)
            yield [m.group(1).strip() + f" step, {m.group(4)}", f"{value} us", f"<= {m.group(5)} us", m.group(6)]


def parse_logger_rate(out):
    m = re.search(r"max zero-drop rate: ours (\d+) msg/s, lcm-logger (\d+) msg/s, ratio (\S+)", out)
    tried = re.search(r"rates tried: (\d+)\.\.(\d+) msg/s", out)
    if m and tried:
        ours, theirs = int(m.group(1)), int(m.group(2))
        if theirs == 0:  # lcm-logger lost messages at every rate tried
            yield ["logger zero-drop rate / lcm-logger", f"{ours} msg/s; lcm-logger lost messages at every rate "
                   f"tried (from {int(tried.group(1)):,} msg/s)", ">= 1.0x", verdict(ours > 0)]
        else:
            yield ["logger zero-drop rate / lcm-logger", f"{ours} / {theirs} msg/s = {ours / theirs:.2f}x",
                   ">= 1.0x", verdict(ours >= theirs)]


def parse_auth(out):
    m = re.search(r"sender \+ receiver ([\d.]+) ns per command", out)
    if m:
        yield ["command MAC, sign + check", f"{m.group(1)} ns per command", "", ""]


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


DOC_BEGIN = "<!-- bench:begin"
DOC_END = "<!-- bench:end -->"


def summary_lines(summary):
    """The summary table, headed by the date and the machine it was measured on."""
    yield (f"Measured on {datetime.date.today().isoformat()} on {cpu_model()}, {os.cpu_count()} CPUs, "
           f"kernel {platform.release()}, by `./hil bench`.")
    yield ""
    yield "| figure | measured | target | |"
    yield "|---|---|---|---|"
    for row in summary:
        yield "| " + " | ".join(row + [""] * (4 - len(row))) + " |"


def doc_block(path):
    """The doc's lines and the index range between its bench:begin and bench:end lines."""
    try:
        with open(path) as f:
            text = f.read().split("\n")
    except OSError as e:
        raise SystemExit(f"run_all.py: --write-doc: {e}")
    begin = [i for i, line in enumerate(text) if line.startswith(DOC_BEGIN)]
    end = [i for i, line in enumerate(text) if line.startswith(DOC_END)]
    if len(begin) != 1 or len(end) != 1 or end[0] < begin[0]:
        raise SystemExit(f"run_all.py: {path}: expected one line starting '{DOC_BEGIN}', then one '{DOC_END}'")
    return text, begin[0] + 1, end[0]


def write_doc(path, lines):
    """Replaces the block between the doc's markers (kept) with lines; the rest stays as it is."""
    text, first, last = doc_block(path)
    text[first:last] = list(lines)
    with open(path + ".tmp", "w") as f:
        f.write("\n".join(text))
    os.replace(path + ".tmp", path)


USAGE = """usage: run_all.py BUILD_DIR [--write-doc DOC.md]
  runs every benchmark built in BUILD_DIR and prints a summary table; with --write-doc,
  also writes that table into DOC.md between its bench:begin and bench:end lines
  (docs/performance.md), only when every benchmark ran"""


def main():
    args = sys.argv[1:]
    if len(args) not in (1, 3) or args[0].startswith("-") or (len(args) == 3 and args[1] != "--write-doc"):
        print(USAGE, file=sys.stderr)
        return 2
    build = args[0]
    doc = args[2] if len(args) == 3 else None
    if doc:
        doc_block(doc)  # a doc without its markers fails now, not after the benchmarks
    here = os.path.dirname(os.path.abspath(__file__))
    benches = [  # (command, parser of its output or None)
        ([f"{build}/bench/bench_plant_speed"], parse_plant_speed),
        # Multicast ports: lockstep 27230-27231, loop latency 27210-27221, bridge 27250-27251.
        ([f"{build}/bench/bench_plant_lockstep", "27230"], parse_plant_lockstep),
        ([f"{build}/bench/bench_loop_latency", f"{build}/controller/controller", "20000", "27210"], None),
        ([f"{build}/bench/bench_rt_jitter", "10"], None),
        ([f"{build}/bench/bench_controller_step"], parse_controller_step),
        # Seed 004's LSTM NARX MPC against Ts = 1 ms: its size and smaller ones, Nc 1 and 3.
        ([f"{build}/bench/bench_lstm_mpc", "--plant", os.path.join(here, "..", "config", "actuators", "pk4fyc2.ini"),
          "--samples", "500"], None),
        ([sys.executable, f"{here}/logger_rate.py", "--build", build], parse_logger_rate),
        ([f"{build}/bench/bench_auth_overhead"], parse_auth),
        ([f"{build}/bench/bench_bridge_emulator_speed"], None),
        ([sys.executable, f"{here}/fmu_plant.py", "--build", build], None),
        # ./hil live at 10 kHz real time with a WebSocket client (issue 21.1): port 27270.
        ([sys.executable, f"{here}/live_rate.py", "--build", build, "--lcm-url",
          "udpm://239.255.76.67:27270?ttl=0"], None),
        # The CAN bridge against candump on vcan: boots the qemu VM where the kernel has no CAN.
        # Many rigs on one network, one logger and two (issue 24.3): ports 27260-27261.
        ([sys.executable, f"{here}/many_rigs.py", "--build", build, "--lcm-url",
          "udpm://239.255.76.67:27260?ttl=0", "--plot", "out/bench/many_rigs.png"], None),
        ([sys.executable, f"{here}/bridge_vcan.py", "--build", build, "--lcm-url",
          "udpm://239.255.76.67:27250?ttl=0"], None),
    ]
    # Not run here: bench_logger_publisher (logger_rate.py drives it) and bench_narx_mpc
    # (tools/narx_compare.py --bench runs it with a trained network).
    summary, missing = [], []
    for cmd, parse in benches:
        if not os.path.exists(cmd[0]):
            print(f"(missing {cmd[0]}: not built)")
            missing.append(cmd[0])
            continue
        print(f"\n$ {' '.join(os.path.basename(c) if i < 2 else c for i, c in enumerate(cmd))}")
        env = dict(os.environ, PYTHONPATH=os.path.join(build, "python"))
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        for line in proc.stdout.splitlines():
            if line.startswith("summary:"):
                summary.append([f.strip() for f in line[len("summary:"):].split("|")])
            else:
                print(line)
        if parse:
            summary.extend(parse(proc.stdout))
        if proc.returncode == 77:
            print(proc.stderr)
            summary.append([os.path.basename(cmd[1] if cmd[0] == sys.executable else cmd[0]),
                            "SKIPPED (see its output above)", "", ""])
        elif proc.returncode != 0:
            print(proc.stderr)
            summary.append([os.path.basename(cmd[-1] if cmd[0] == sys.executable else cmd[0]),
                            f"failed ({proc.returncode})", "", "MISSED"])
    lines = list(summary_lines(summary))
    print("\n" + "\n".join(lines))
    if doc and missing:
        print(f"run_all.py: {doc} not written: {len(missing)} benchmark(s) not built ({', '.join(missing)})",
              file=sys.stderr)
        return 1
    if doc:
        write_doc(doc, lines)
        print(f"wrote the table into {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
