#!/usr/bin/env python3
"""./hil bench --write-doc: the summary table replaces only the block between
docs/performance.md's markers, headed by the date and machine; writing twice gives the
same file; a doc without its markers and a bad command line are refused before any
benchmark runs, leaving the doc as it was."""
import argparse
import datetime
import os
import shutil
import subprocess
import sys

ap = argparse.ArgumentParser()
ap.add_argument("--source", required=True, help="the project's source tree")
ap.add_argument("--out", required=True, help="a scratch directory")
args = ap.parse_args()
sys.path.insert(0, os.path.join(args.source, "bench"))
import run_all  # noqa: E402

failures = []


def check(ok, what):
    print(("ok: " if ok else "FAILED: ") + what)
    if not ok:
        failures.append(what)


os.makedirs(args.out, exist_ok=True)
doc = os.path.join(args.out, "performance.md")
shutil.copy(os.path.join(args.source, "docs", "performance.md"), doc)
before = open(doc).read().split("\n")
rows = [["plant in-process, 10 kHz, closed loop", "123x real time", ">= 50x", "met"],
        ["CAN -> LCM latency p50", "7.5x", "<= 2x", "MISSED"]]
run_all.write_doc(doc, run_all.summary_lines(rows))
after = open(doc).read().split("\n")

begin = next(i for i, line in enumerate(before) if line.startswith("<!-- bench:begin"))
end = next(i for i, line in enumerate(before) if line.startswith("<!-- bench:end -->"))
check(before[begin] == after[begin], "the begin marker is kept")
check(after[:begin + 1] == before[:begin + 1], "the text above the table is unchanged")
tail = len(before) - end
check(after[-tail:] == before[-tail:], "the end marker and the text below the table are unchanged")
block = after[begin + 1:len(after) - tail]
expected = [f"Measured on {datetime.date.today().isoformat()} on {run_all.cpu_model()}, {os.cpu_count()} CPUs, "
            f"kernel {os.uname().release}, by `./hil bench`.", "",
            "| figure | measured | target | |", "|---|---|---|---|",
            "| plant in-process, 10 kHz, closed loop | 123x real time | >= 50x | met |",
            "| CAN -> LCM latency p50 | 7.5x | <= 2x | MISSED |"]
check(block == expected, "the block is the date and machine line and the table: " + repr(block))
first = open(doc).read()
run_all.write_doc(doc, run_all.summary_lines(rows))
check(open(doc).read() == first, "a second write gives the same file")

bare = os.path.join(args.out, "no_markers.md")
with open(bare, "w") as f:
    f.write("# no markers here\n")
cli = [sys.executable, os.path.join(args.source, "bench", "run_all.py")]
p = subprocess.run(cli + [os.path.join(args.out, "no-build"), "--write-doc", bare],
                   capture_output=True, text=True, timeout=30)
check(p.returncode != 0 and "expected one line starting '<!-- bench:begin'" in p.stderr
      and "$ " not in p.stdout, f"a doc without markers is refused before any benchmark (exit {p.returncode}: "
      f"{p.stderr.strip()})")
check(open(bare).read() == "# no markers here\n", "that doc is left as it was")
p = subprocess.run(cli + [args.out, "--write", doc], capture_output=True, text=True, timeout=30)
check(p.returncode == 2 and p.stderr.startswith("usage: run_all.py BUILD_DIR [--write-doc DOC.md]"),
      f"a bad command line gets the usage, exit 2 (exit {p.returncode})")
check(open(doc).read() == first, "and the doc is left as it was")
sys.exit(1 if failures else 0)
