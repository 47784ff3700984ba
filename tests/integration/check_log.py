#!/usr/bin/env python3
"""Checks an LCM event log of a closed-loop run, independently of the C code:
decodes it with the stock Python lcm.EventLog and the lcm-gen Python types.

- every channel of the loop present (and heartbeats, events, logger status)
- per (channel, source_id): seq contiguous from 0, no gaps
- sensor sample indices contiguous 0..N, one command answering each of 0..N-1
- the run completed (plant_sim's run_complete event)
- the tracking error |r(k) - y(k)|, after --settle-s, below --max-error-um; with
  --stall-window-s W (real time) the samples of one command-timeout episode (sensor
  status bit 4: no command for command_timeout_s, which on these shared VMs a 100 ms
  stall of the whole machine causes; the plant's reaction is tested in tests/plant),
  from W seconds before it (the commands were already missing) to W seconds after it,
  are judged apart: reported, and at most one such episode is accepted

With --lossy (a network that drops packets): gaps are expected, so instead of "no
gaps" it checks that the logger's own final PEA_LOGGER_STATUS counts, per stream,
exactly the messages missing from the log up to that status, that some were lost,
and that the plant noticed (a sample re-sent in lockstep, or flagged late in real
time); sample
contiguity and the run_complete event are not required of the log (the logger may
have lost them; run_loop checks that plant_sim completed and exited 0).

Exit 0 when every check passes; prints one line per check."""
import argparse
import collections
import math
import sys

import lcm

LOOP_CHANNELS = ["SENSOR", "COMMAND", "REFERENCE", "TRUTH", "CONTROLLER_STATUS"]
OTHER_CHANNELS = ["HEARTBEAT", "EVENT", "LOGGER_STATUS"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log")
    ap.add_argument("--prefix", default="PEA_")
    ap.add_argument("--max-error-um", type=float, required=True)
    ap.add_argument("--settle-s", type=float, default=0.0)
    ap.add_argument("--stall-window-s", type=float, default=None,
                    help="leave command-timeout episodes and this long after each out of the error bound")
    ap.add_argument("--samples", type=int, help="expected number of answered samples")
    ap.add_argument("--lossy", action="store_true", help="the network dropped packets on purpose")
    ap.add_argument("--tolerate-loss-percent", type=float, default=0.0,
                    help="a real network (veth, bridge) under load may drop a few datagrams: accept up to "
                         "this share of messages missing, if the logger accounts for each one")
    args = ap.parse_args()

    import pea  # the generated package, on PYTHONPATH

    types = {
        "SENSOR": pea.sensor_t, "COMMAND": pea.command_t, "REFERENCE": pea.reference_t,
        "TRUTH": pea.plant_truth_t, "CONTROLLER_STATUS": pea.controller_status_t,
        "HEARTBEAT": pea.heartbeat_t, "EVENT": pea.event_t, "LOGGER_STATUS": pea.logger_status_t,
    }
    seqs = collections.defaultdict(list)
    sensor, command, reference, events = {}, {}, {}, []
    logger_status = None   # the last one, and the seqs seen before it
    resent_samples = 0     # sensor samples logged twice: re-sent by the plant (lockstep)
    late_samples = 0       # sensor samples flagged late: no command in time (real time)
    seqs_at_status = {}
    for ev in lcm.EventLog(args.log, "r"):
        if not ev.channel.startswith(args.prefix):
            continue
        name = ev.channel[len(args.prefix):]
        if name not in types:
            continue
        msg = types[name].decode(ev.data)
        seqs[(name, msg.source_id)].append(msg.seq)
        if name == "SENSOR":
            resent_samples += msg.sample_index in sensor
            late_samples += bool(msg.status & 2)
            sensor[msg.sample_index] = msg
        elif name == "COMMAND":
            command.setdefault(msg.sample_index, msg)
        elif name == "REFERENCE":
            reference[msg.sample_index] = msg
        elif name == "EVENT":
            events.append(msg)
        elif name == "LOGGER_STATUS":
            logger_status = msg
            seqs_at_status = {key: list(v) for key, v in seqs.items()}

    failures = []

    def check(ok, text):
        print(("ok   " if ok else "FAIL ") + text)
        if not ok:
            failures.append(text)

    present = {name for name, _ in seqs}
    for name in LOOP_CHANNELS + OTHER_CHANNELS:
        check(name in present, f"channel {args.prefix}{name} present")
    def gaps_of(s):
        return sum(b - a - 1 for a, b in zip(s, s[1:]) if b > a + 1)

    for (name, source), s in sorted(seqs.items()):
        gaps = gaps_of(s)
        ordered = all(b > a for a, b in zip(s, s[1:]))
        # On a lossy network even a stream's first message may be lost.
        lossy = args.lossy or args.tolerate_loss_percent > 0
        check((s[0] == 0 or lossy) and (gaps == 0 or lossy) and ordered,
              f"{name} from source {source}: {len(s)} messages, seq from {s[0]}, {gaps} missing, "
              f"{'in order' if ordered else 'OUT OF ORDER'}")
    n = max(sensor) if sensor else -1
    if (args.lossy or args.tolerate_loss_percent > 0) and logger_status is None:
        check(False, "a PEA_LOGGER_STATUS in the log")
    elif args.lossy or args.tolerate_loss_percent > 0:
        counted = {(c[len(args.prefix):], sid): g for c, sid, g in
                   zip(logger_status.channel, logger_status.stream_source_id, logger_status.gaps)}
        for key, s in sorted(seqs_at_status.items()):
            check(counted.get(key, 0) == gaps_of(s),
                  f"logger counted {counted.get(key, 0)} missing on {key[0]} from {key[1]}; "
                  f"the log lacks {gaps_of(s)}")
        total = sum(counted.values())
        share = 100.0 * total / max(1, total + sum(len(s) for s in seqs_at_status.values()))
        if args.lossy:
            check(total > 0, f"the lossy network lost messages at the logger ({total}, {share:.2f} %)")
            check(resent_samples + late_samples > 0,
                  f"the plant noticed the losses: {resent_samples} samples re-sent (lockstep), "
                  f"{late_samples} flagged late (real time)")
        else:
            check(share <= args.tolerate_loss_percent,
                  f"{total} messages ({share:.3f} %) lost on the way to the logger, "
                  f"tolerated {args.tolerate_loss_percent} %")
    else:
        check(sorted(sensor) == list(range(n + 1)), f"sensor sample indices contiguous 0..{n}")
        check(all(k in command for k in range(n)), f"a command answers every sample 0..{n - 1}")
    if args.samples is not None:
        check(n == args.samples, f"{args.samples} samples answered (got {n})")
    complete = [e for e in events if e.node == "plant_sim" and e.code == "run_complete"]
    if not args.lossy:  # on a lossy network the event itself may be lost (run_loop saw plant_sim exit 0)
        check(len(complete) == 1, "plant_sim reported run_complete once")
    faults = [f"{e.node}:{e.code}" for e in events if e.severity >= 2]
    check(not faults, f"no error events ({', '.join(faults) or 'none'})")
    judged = [k for k in range(n) if k in reference and k in sensor and sensor[k].t_s >= args.settle_s]
    if args.stall_window_s is not None:
        flagged = [k for k in sorted(sensor) if sensor[k].status & 4]
        episodes = [[flagged[0], flagged[0]]] if flagged else []
        for k in flagged[1:]:
            if k == episodes[-1][1] + 1:
                episodes[-1][1] = k
            else:
                episodes.append([k, k])
        w = args.stall_window_s
        spans = [(sensor[a].t_s - w, sensor[b].t_s + w) for a, b in episodes]
        stalled = {k for k in judged if any(lo <= sensor[k].t_s <= hi for lo, hi in spans)}
        print(f"     {len(episodes)} command-timeout episode(s) "
              + ", ".join(f"samples {a}-{b}" for a, b in episodes)
              + f"; {len(stalled)} of {len(judged)} samples within {w} s of them judged apart")
        check(len(episodes) <= 1, f"at most one command-timeout episode (a machine stall), got {len(episodes)}")
        judged = [k for k in judged if k not in stalled]
    errors = [abs(reference[k].position_m[0] - sensor[k].position_m[0]) for k in judged]
    worst_um = max(errors) * 1e6 if errors else math.inf
    check(worst_um <= args.max_error_um,
          f"max |r - y| after {args.settle_s} s = {worst_um:.3f} um (bound {args.max_error_um} um)")
    print(f"{len(failures)} failed" if failures else "all checks passed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
