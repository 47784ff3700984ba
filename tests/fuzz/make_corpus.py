#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets (tests/fuzz/corpus/), from messages
encoded by the lcm-gen Python types: valid inputs the fuzzer then mutates.
  PYTHONPATH=build/python .venv/bin/python tests/fuzz/make_corpus.py"""
import os
import struct
import sys

import lcm
import pea

here = os.path.dirname(os.path.abspath(__file__))


def write(target, name, data):
    os.makedirs(os.path.join(here, "corpus", target), exist_ok=True)
    with open(os.path.join(here, "corpus", target, name), "wb") as f:
        f.write(data)


def messages():
    s = pea.sensor_t(); s.seq, s.source_id, s.sample_index, s.t_s, s.n_positions, s.position_m[0] = 3, 1, 3, 3e-4, 1, 2.1e-5
    c = pea.command_t(); c.seq, c.source_id, c.sample_index, c.n_voltages, c.voltage_V[0], c.enable = 3, 2, 3, 1, 42.0, True
    r = pea.reference_t(); r.sample_index, r.n_positions, r.position_m, r.velocity_m_per_s = 3, 1, [2e-5], [0.0]
    t = pea.plant_truth_t(); t.sample_index, t.n_voltages, t.amplifier_V, t.n_positions, t.position_m = 3, 1, [41.9], 1, [2e-5]
    t.stack_m, t.stack_velocity_m_per_s, t.hysteresis_m = [1e-6], [0.0], [0.0]
    cs = pea.controller_status_t(); cs.n_voltages, cs.u_ff_V, cs.u_fb_V, cs.u_V, cs.mode = 1, [0.0], [42.0], [42.0], 1
    cs.n_positions, cs.error_m = 1, [1e-7]
    b = pea.bridge_status_t(); b.can_state, b.setpoint_V = 2, 10.0
    h = pea.heartbeat_t(); h.node, h.state = "plant_sim", 2
    p = pea.param_t(); p.target_node, p.name, p.value = "controller", "kp_V_per_m", 3.3e4
    e = pea.event_t(); e.node, e.code, e.text, e.sample_index = "plant_sim", "run_complete", "50000 samples", 50000
    ls = pea.logger_status_t(); ls.file_name = "run.lcmlog"; ls.n_streams = 2
    ls.channel = ["PEA_SENSOR", "PEA_COMMAND"]; ls.stream_source_id = [1, 2]; ls.received = [10, 10]; ls.gaps = [0, 1]
    return [s, c, r, t, cs, b, h, p, e, ls]


def main():
    msgs = messages()
    for i, m in enumerate(msgs):  # fuzz_lcm_decode: selector byte, then the payload
        write("fuzz_lcm_decode", f"{type(m).__name__}.bin", bytes([i]) + m.encode())
    stream = b""
    for seq in (0, 1, 2, 5):  # fuzz_streams: length-prefixed payloads
        s = msgs[0]; s.seq = seq
        data = s.encode()
        stream += bytes([len(data)]) + data
    write("fuzz_streams", "sensor_seqs.bin", stream)
    write("fuzz_ini", "plant.ini", open(os.path.join(here, "..", "..", "config", "actuators", "apa230l.ini"), "rb").read())
    write("fuzz_ini", "types.ini", b"[a]\nd = 1e-3\ni = 7\nb = yes\n[b]\nu = 0x10\ns = hello\nc = mpi\nl = 1, 2.5e-6 ,3\n")
    # fuzz_can_frames: records id(4, little-endian) dlc(1) data(8) action(1): a sample
    # frame (id 0x110), an error frame (bus-off), a setpoint echo, with commands and ticks.
    frames = [(0x110, 8, bytes.fromhex("15CD5B07D2040000"), 0x31), (0x20000040, 8, bytes(8), 0x01),
              (0x100, 8, bytes.fromhex("0000000001000000"), 0x51), (0x111, 8, bytes(8), 0xC1)]
    write("fuzz_can_frames", "frames.bin", b"".join(struct.pack("<IB", i, d) + p + bytes([a]) for i, d, p, a in frames))
    # The same frames on a CAN FD bus (14 n + 1 bytes; dlc byte: len | 0x80 FDF | 0x40 BRS).
    write("fuzz_can_frames", "frames_fd.bin", b"\x01" + b"".join(
        struct.pack("<IB", i, d | (0xC0 if i < 0x20000000 else 0)) + p + bytes([a]) for i, d, p, a in frames))
    # fuzz_auth: records selector (bit 0 param; bits 1-7 clock step, ms), length, bytes:
    # commands signed with the target's fixed key (0x00..0x1f), one replayed, one
    # altered, and a signed param; stamped at the target's clock.
    sys.path.insert(0, os.path.join(here, "..", "..", "tools"))
    import pea_param
    key, t0 = bytes(range(32)), 1700000000000000
    recs = []
    for seq in range(3):
        c = pea.command_t(); c.utime, c.seq, c.source_id, c.n_voltages, c.voltage_V[0], c.auth_epoch = t0, seq, 2, 1, 10.0 + seq, 7
        recs.append((2, pea_param.sign(key, "PEA_COMMAND", c.encode())))
    recs.append((0, recs[1][1]))
    recs.append((0, recs[2][1][:40] + bytes([recs[2][1][40] ^ 1]) + recs[2][1][41:]))
    recs.append((1, pea_param.request(pea, "PEA_PARAM", "daq_bridge", "arm", 1, 9, key, epoch_us=7, utime_us=t0)))
    write("fuzz_auth", "signed.bin", b"".join(bytes([s, len(m)]) + m for s, m in recs))
    path = os.path.join(here, "corpus", "fuzz_eventlog", "small.lcmlog")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    log = lcm.EventLog(path, "w", overwrite=True)
    for i, m in enumerate(msgs[:4]):
        log.write_event(1000 + i, "PEA_" + ["SENSOR", "COMMAND", "REFERENCE", "TRUTH"][i], m.encode())
    log.close()
    print("corpora written under", os.path.join(here, "corpus"))


if __name__ == "__main__":
    main()
