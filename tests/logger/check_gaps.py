#!/usr/bin/env python3
"""Injected seq gaps are counted exactly. A test publisher sends a synthetic
closed-loop run over real udpm (SENSOR and TRUTH from source 1; COMMAND, REFERENCE
and CONTROLLER_STATUS from source 2; a second SENSOR stream from source 7) and
leaves out known seqs. The logger's final PEA_LOGGER_STATUS, read from its own log,
must report for every stream exactly the seqs missing in the log between the first
and last logged, and those must be exactly the ones left out. Also: the metadata
event comes first, the logger's own drop counters are zero, it exits 6 (the
two SENSOR senders: a failed run, all recorded).

The log stays behind (--log) for the replay and export tests."""
import argparse
import collections
import math
import sys
import time

import lcm

import logger_testlib as t

N = 600                       # samples of the synthetic run, at 1 kHz
SKIP = {("PEA_SENSOR", 1): {10, 11, 12, 100, 250},
        ("PEA_COMMAND", 2): {50},
        ("PEA_SENSOR", 7): {3, 40, 41}}


def run_messages(k):
    """The messages of sample k: a 50 Hz sine reference, a lagging measurement."""
    import pea
    T = 1e-4
    r = 100e-6 * math.sin(2 * math.pi * 50 * k * 1e-3)
    y = 100e-6 * math.sin(2 * math.pi * 50 * (k - 3) * 1e-3)
    u = 50.0 + 0.5e6 * r
    utime = 1_000_000 + k * 100
    ref = pea.reference_t(); ref.n_positions, ref.position_m, ref.velocity_m_per_s = 1, [r], [0.1 * k]
    cmd = pea.command_t(); cmd.n_voltages, cmd.voltage_V[0], cmd.enable = 1, u, k % 2 == 0
    tru = pea.plant_truth_t(); tru.t_s, tru.n_voltages, tru.amplifier_V = k * T, 1, [u]
    tru.n_positions, tru.position_m = 1, [y * 1.01]
    tru.stack_m, tru.stack_velocity_m_per_s, tru.hysteresis_m, tru.solver_steps = [y * 0.5], [0.0], [-y * 0.1], 3 * k
    st = pea.controller_status_t(); st.n_voltages, st.u_ff_V, st.u_fb_V, st.u_V = 1, [u * 0.9], [u * 0.1], [u]
    st.n_positions, st.error_m, st.step_time_us, st.mode, st.fault = 1, [r - y], 10.0 + k % 7, 3, 0
    sen = t.sensor(k, 1, utime, k, y)
    out = [("PEA_SENSOR", 1, sen)]
    for ch, src, m in (("PEA_REFERENCE", 2, ref), ("PEA_COMMAND", 2, cmd), ("PEA_TRUTH", 1, tru),
                       ("PEA_CONTROLLER_STATUS", 2, st)):
        m.utime, m.seq, m.source_id, m.sample_index = utime, k, src, k
        out.append((ch, src, m))
    if k < 100:
        out.append(("PEA_SENSOR", 7, t.sensor(k, 7, utime, k, -y)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    check = t.Checks()
    lc = lcm.LCM(t.url(args.port))
    logger = t.Logger(args.build, args.log, args.port, "--status-period-s", "0.2")
    check(logger.wait_ready(lc), "logger ready")
    published = collections.defaultdict(set)
    t0 = time.monotonic()
    for k in range(N):
        for ch, src, m in run_messages(k):
            if m.seq in SKIP.get((ch, src), ()):
                continue
            lc.publish(ch, m.encode())
            published[(ch, src)].add(m.seq)
        delay = t0 + (k + 1) * 1e-3 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    rc = logger.stop()
    # Two PEA_SENSOR senders at once (sources 1 and 7) is a rig out of control: the log
    # is complete, the run it records failed (exit 6, pea_guard.h).
    check(rc == 6 and "two senders at once on PEA_SENSOR" in logger.stderr, f"logger exited {rc} (6: two senders)")
    events, _, torn = t.read_events(args.log)
    check(torn == 0, f"log ends on a whole event ({len(events)} events)")
    check(events and events[0].channel == "PEA_LOG_METADATA", "metadata event first")
    import pea
    meta = pea.event_t.decode(events[0].data)
    check(meta.code == "log_metadata" and "git_revision=" in meta.text and "host=" in meta.text,
          "metadata names git revision and host")
    logged = collections.defaultdict(list)
    for ev in events:
        if len(ev.data) >= 28:
            seq, src = t.seq_of(ev.data)
            logged[(ev.channel, src)].append(seq)
    status = t.last_status(events)
    check(status is not None, "the logger's final status is in its log")
    if status is None:
        return check.result()
    reported = {(c, s): (r, g) for c, s, r, g in
                zip(status.channel, status.stream_source_id, status.received, status.gaps)}
    for key in sorted(published):
        seqs = sorted(logged.get(key, []))
        missing = set(range(seqs[0], seqs[-1] + 1)) - set(seqs) if seqs else set()
        received, gaps = reported.get(key, (None, None))
        check(gaps == len(missing), f"{key[0]} from {key[1]}: status says {gaps} missing, the log "
              f"misses {len(missing)} between seq {seqs[0] if seqs else '-'} and {seqs[-1] if seqs else '-'}")
        check(missing == SKIP.get(key, set()), f"{key[0]} from {key[1]}: missing {sorted(missing)} "
              f"= left out {sorted(SKIP.get(key, set()))}")
        check(received == len(seqs), f"{key[0]} from {key[1]}: {received} received = {len(seqs)} logged")
    for own in ("queue_dropped", "too_large_dropped", "write_lost"):
        check(getattr(status, own) == 0, f"logger_status {own}: {getattr(status, own)} = 0")
    check(status.file_part == 0 and status.queue_high_water_bytes > 0,
          f"logger_status file_part {status.file_part} = 0, queue_high_water_bytes "
          f"{status.queue_high_water_bytes} > 0")
    total = sum(len(v) for v in SKIP.values())
    check(f"{total} messages missing (seq gaps)" in logger.stderr, f"summary reports {total} missing: "
          f"{logger.stderr.strip().splitlines()[-1] if logger.stderr.strip() else 'no output'}")
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
