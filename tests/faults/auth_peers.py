#!/usr/bin/env python3
"""The LCM peers of the fault tests, signing with an implementation independent of
common/pea_auth.c (hashlib's BLAKE2b, RFC 7693 keyed mode):

  legit     a controller: answers every PEA_SENSOR sample k with a command for k at
            --voltage, signed with --key-file (or unsigned without), and records
            what plant_sim reports (PEA_TRUTH counters, amplifier voltage, events)
            into --out (JSON) when the run completes or --timeout-s passes.
  attacker  another host on the LAN: listens to PEA_SENSOR and PEA_COMMAND and
            sends --count commands at --voltage for the newest sample, in rounds
            of five: unsigned, signed with a key of its own, a captured legit
            command with its voltage altered, the newest captured legit command
            replayed as is, and one captured 50 commands earlier replayed; writes
            what it sent per kind into --out.

usage: auth_peers.py legit|attacker --lcm-url URL --out FILE [options]"""
import argparse
import json
import os
import select
import struct
import sys
import time

import lcm
import pea

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
from pea_param import load_key, sign  # noqa: E402  (hashlib's BLAKE2b, as ./hil param signs)

VOLTAGE_OFFSET = 8 + 8 + 8 + 4 + 8 + 1   # fingerprint, utime, seq, source_id, sample_index, n_voltages: voltage_V[0]


def command(k, utime, seq, source, voltage, epoch, nonce):
    m = pea.command_t()
    m.utime, m.seq, m.source_id = utime, seq, source
    m.sample_index, m.voltage_V[0], m.enable, m.auth_epoch, m.run_nonce = k, voltage, True, epoch, nonce
    m.n_voltages = 1
    return m.encode()


def handle_for(lc, seconds):
    fd = lc.fileno()
    end = time.monotonic() + seconds
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return
        r, _, _ = select.select([fd], [], [], left)
        if r:
            lc.handle()


def legit(args, lc, ch):
    key = load_key(args.key_file) if args.key_file else None
    epoch = time.time_ns() // 1000
    state = {"seq": 0, "sent": 0, "max_amp_V": 0.0, "truth": None, "events": [], "complete": None,
             "last_amp_V": None, "samples": 0}

    def on_sensor(channel, data):
        s = pea.sensor_t.decode(data)
        enc = command(s.sample_index, s.utime, state["seq"], args.source_id, args.voltage, epoch if key else 0,
                      s.run_nonce)
        if key:
            enc = sign(key, ch("COMMAND"), enc)
        lc.publish(ch("COMMAND"), enc)
        state["seq"] += 1
        state["sent"] += 1

    def on_truth(channel, data):
        t = pea.plant_truth_t.decode(data)
        state["samples"] += 1
        state["max_amp_V"] = max(state["max_amp_V"], t.amplifier_V[0])
        state["last_amp_V"] = t.amplifier_V[0]
        state["truth"] = {"auth_required": t.auth_required, "auth_unsigned": t.auth_unsigned,
                          "auth_bad_mac": t.auth_bad_mac, "auth_replayed": t.auth_replayed,
                          "sample_index": t.sample_index}

    def on_event(channel, data):
        e = pea.event_t.decode(data)
        if e.node == "plant_sim":
            state["events"].append({"code": e.code, "text": e.text, "sample_index": e.sample_index})
            if e.code == "run_complete":
                state["complete"] = e.text

    lc.subscribe(ch("SENSOR"), on_sensor)
    lc.subscribe(ch("TRUTH"), on_truth)
    lc.subscribe(ch("EVENT"), on_event)
    end = time.monotonic() + args.timeout_s
    open(args.out + ".ready", "w").close()
    while state["complete"] is None and time.monotonic() < end:
        handle_for(lc, 0.05)
    handle_for(lc, 0.2)
    state["epoch"] = epoch
    json.dump(state, open(args.out, "w"), indent=1)
    return 0 if state["complete"] is not None else 1


def attacker(args, lc, ch):
    own_key = os.urandom(32)
    newest = {"k": 0, "utime": 0, "nonce": 0}
    captured = []
    sent = {"unsigned": 0, "other_key": 0, "altered": 0, "replayed": 0, "replayed_old": 0}

    def on_sensor(channel, data):
        s = pea.sensor_t.decode(data)
        newest["k"], newest["utime"], newest["nonce"] = s.sample_index, s.utime, s.run_nonce

    def on_command(channel, data):
        m = pea.command_t.decode(data)
        if m.source_id == args.source_id and m.voltage_V[0] != args.voltage:
            captured.append(bytes(data))
            del captured[:-100]

    lc.subscribe(ch("SENSOR"), on_sensor)
    lc.subscribe(ch("COMMAND"), on_command)
    # Wait for the loop to run: something to capture.
    end = time.monotonic() + args.timeout_s
    while len(captured) < 60 and time.monotonic() < end:
        handle_for(lc, 0.05)
    if len(captured) < 60:
        print("attacker: no legit commands seen", file=sys.stderr)
        return 1
    seq = 10**9
    period = 5.0 / args.rate_per_s
    next_t = time.monotonic()
    while sum(sent.values()) < args.count and time.monotonic() < end:
        k, utime, nonce = newest["k"], newest["utime"], newest["nonce"]
        # The forged kinds claim the legit sender's id and the run's nonce, with seqs far
        # ahead of its own.
        lc.publish(ch("COMMAND"), command(k, utime, seq, args.source_id, args.voltage, 0, nonce))
        sent["unsigned"] += 1
        lc.publish(ch("COMMAND"), sign(own_key, ch("COMMAND"),
                                       command(k, utime, seq + 1, args.source_id, args.voltage, 2 ** 62, nonce)))
        sent["other_key"] += 1
        altered = bytearray(captured[-1])
        altered[VOLTAGE_OFFSET:VOLTAGE_OFFSET + 8] = struct.pack(">d", args.voltage)
        lc.publish(ch("COMMAND"), bytes(altered))
        sent["altered"] += 1
        lc.publish(ch("COMMAND"), captured[-1])
        sent["replayed"] += 1
        lc.publish(ch("COMMAND"), captured[-50])
        sent["replayed_old"] += 1
        seq += 2
        next_t += period
        handle_for(lc, max(0.0, next_t - time.monotonic()))
    json.dump({"sent": sent, "total": sum(sent.values())}, open(args.out, "w"), indent=1)
    return 0 if sum(sent.values()) >= args.count else 1


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("role", choices=["legit", "attacker"])
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--key-file")
    ap.add_argument("--prefix", default="PEA_")
    ap.add_argument("--source-id", type=int, default=2)
    ap.add_argument("--voltage", type=float, default=20.0)
    ap.add_argument("--count", type=int, default=12000)
    ap.add_argument("--rate-per-s", type=float, default=4000.0)
    ap.add_argument("--timeout-s", type=float, default=30.0)
    args = ap.parse_args()
    lc = lcm.LCM(args.lcm_url)

    def ch(name):
        return args.prefix + name

    return legit(args, lc, ch) if args.role == "legit" else attacker(args, lc, ch)


if __name__ == "__main__":
    sys.exit(main())
