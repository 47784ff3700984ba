#!/usr/bin/env python3
"""A log written before sensor_t, command_t and event_t gained their authentication
and run-binding fields (lcmtypes/legacy/v1, package pea_v1), and before logger_status_t
was signed (legacy/v2, pea_v2), and one written before the loop's messages carried
channels (legacy/v4, pea_v4: one voltage, one position), still read: tools/loop_log.py
decodes them with the old types, the v4 ones in today's shape (channel fields as lists
of one). The logs are made here with lcm.EventLog from pea_v1 / pea_v4 messages (as the
nodes of that time wrote them), beside one message of today's types; every sample,
command and event must come back, none reported undecodable.

usage: check_old_log.py --log FILE   (the v4 log beside it: FILE with -v4 before .lcmlog)"""
import argparse
import os
import sys

import lcm
import pea
import pea_v1
import pea_v2
import pea_v4

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402

N = 200


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--log", required=True)
    args = ap.parse_args()
    log = lcm.EventLog(args.log, "w", overwrite=True)
    for k in range(N):
        s = pea_v1.sensor_t()
        s.utime, s.seq, s.source_id, s.sample_index, s.t_s, s.position_m = 100 * k, k, 1, k, k * 1e-4, 1e-6 * k
        c = pea_v1.command_t()
        c.utime, c.seq, c.source_id, c.sample_index, c.voltage_V, c.enable = 100 * k, k, 2, k, 0.5 * k, True
        log.write_event(100 * k, "PEA_SENSOR", s.encode())
        log.write_event(100 * k + 1, "PEA_COMMAND", c.encode())
    e = pea_v1.event_t()
    e.node, e.code, e.text, e.sample_index = "plant_sim", "run_complete", "old", N
    log.write_event(100 * N, "PEA_EVENT", e.encode())
    ls = pea_v2.logger_status_t()   # before it was signed (lcmtypes/legacy/v2)
    ls.file_name, ls.events_written, ls.queue_dropped = "old.lcmlog", 2 * N + 1, 3
    log.write_event(100 * N, "PEA_LOGGER_STATUS", ls.encode())
    e2 = pea.event_t()
    e2.node, e2.code, e2.text, e2.sample_index = "plant_sim", "run_start", "new", 0
    log.write_event(100 * N + 1, "PEA_EVENT", e2.encode())
    log.close()
    warnings = []
    run = loop_log.read([args.log], on_warning=warnings.append)
    fails = []
    for ok, what in ((sorted(run.y) == list(range(N)), f"{len(run.y)} of {N} old sensor samples read"),
                     (sorted(run.u) == list(range(N)) and run.u[N - 1] == 0.5 * (N - 1),
                      f"{len(run.u)} of {N} old commands read, voltages as written"),
                     ([m.code for m in run.events] == ["run_complete", "run_start"],
                      f"the old and the new event read ({[m.code for m in run.events]})"),
                     (run.logger_status is not None and run.logger_status.queue_dropped == 3,
                      "the logger status of before it was signed read (pea_v2)"),
                     (not warnings and not run.undecodable, f"nothing undecodable ({warnings})")):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            fails.append(what)
    v4_fails = check_v4(os.path.splitext(args.log)[0] + "-v4.lcmlog")
    return 1 if fails or v4_fails else 0


def check_v4(path):
    """A log of the single-channel types (pea_v4) reads with N = M = 1."""
    log = lcm.EventLog(path, "w", overwrite=True)
    for k in range(N):
        s = pea_v4.sensor_t()
        s.utime, s.seq, s.source_id, s.sample_index, s.t_s, s.position_m = 100 * k, k, 1, k, k * 1e-4, 1e-6 * k
        c = pea_v4.command_t()
        c.utime, c.seq, c.source_id, c.sample_index, c.voltage_V, c.enable = 100 * k, k, 2, k, 0.5 * k, True
        r = pea_v4.reference_t()
        r.sample_index, r.position_m = k, 2e-6 * k
        st = pea_v4.controller_status_t()
        st.sample_index, st.u_V, st.u_ff_V, st.error_m, st.mode = k, 0.5 * k, 0.25 * k, 1e-6 * k, 1
        t = pea_v4.plant_truth_t()
        t.sample_index, t.amplifier_V, t.position_m, t.stack_m = k, 0.5 * k, 1e-6 * k, 1e-7 * k
        for ch, m in (("PEA_SENSOR", s), ("PEA_COMMAND", c), ("PEA_REFERENCE", r), ("PEA_CONTROLLER_STATUS", st),
                      ("PEA_TRUTH", t)):
            log.write_event(100 * k, ch, m.encode())
    log.close()
    warnings = []
    run = loop_log.read([path], on_warning=warnings.append)
    last = N - 1
    fails = 0
    for ok, what in ((sorted(run.y) == list(range(N)) and run.ys[last] == (1e-6 * last,) and run.y[last] == 1e-6 * last,
                      f"{len(run.y)} of {N} single-channel samples read, ys[k] one position"),
                     (sorted(run.u) == list(range(N)) and run.us[last] == (0.5 * last,) and run.rs[last] == (2e-6 * last,),
                      f"{len(run.u)} of {N} single-channel commands and references read, one value each"),
                     (run.n_positions == 1 and run.n_voltages == 1, "n_positions, n_voltages 1"),
                     (run.status[last].u_V == [0.5 * last] and run.status[last].error_m == [1e-6 * last]
                      and run.status[last].n_voltages == 1 and run.status[last].mode == 1,
                      "the controller status in today's shape: u_V, error_m lists of one"),
                     (run.truth[last].amplifier_V == [0.5 * last] and run.truth[last].position_m == [1e-6 * last],
                      "the truth in today's shape"),
                     (not warnings and not run.undecodable, f"nothing undecodable ({warnings})")):
        print(("ok   " if ok else "FAIL ") + what)
        fails += not ok
    # ./hil export decodes them in the types they were written with (pea_v4).
    import csv
    import subprocess
    out_dir = os.path.splitext(path)[0] + "-csv"
    tools = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools")
    done = subprocess.run([sys.executable, os.path.join(tools, "export_log.py"), path, "--format", "csv", "-o", out_dir],
                          capture_output=True, text=True)
    rows = list(csv.DictReader(open(os.path.join(out_dir, "PEA_SENSOR.csv")))) if done.returncode == 0 else []
    ok = done.returncode == 0 and len(rows) == N and float(rows[-1]["position_m"]) == 1e-6 * last \
        and "skipped" not in done.stdout
    print(("ok   " if ok else "FAIL ") + f"export of the single-channel log: {len(rows)} of {N} PEA_SENSOR rows, "
          f"nothing skipped (exit {done.returncode}; {done.stdout.strip()[-120:]})")
    return fails + (not ok)


if __name__ == "__main__":
    sys.exit(main())
