#!/usr/bin/env python3
"""Reference MACs for tests/common/test_auth.c, computed independently of pea_auth.c:
the message is encoded by lcm-gen's Python code (not the C encoder) and the MAC by
Python's hashlib BLAKE2b (RFC 7693 keyed mode), not libsodium:

    MAC = BLAKE2b(key, digest_size=16)(channel + b"\\0" + encoded[:-16])

usage: PYTHONPATH=BUILD/python auth_vectors.py   (prints the C arrays)"""
import hashlib

import pea

KEY = bytes(range(32))            # 00 01 .. 1f
CHANNEL = "PEA_COMMAND"


def command():
    m = pea.command_t()
    m.utime = 1234567
    m.seq = 42
    m.source_id = 2
    m.sample_index = 9
    m.n_voltages = 2
    m.voltage_V[:2] = [75.5, -1.25]   # two channels: the arrays' slots are signed too
    m.enable = True
    m.run_nonce = 0x0123456789ABCDEF
    m.auth_epoch = 1700000000000000
    return m


def mac(channel, encoded):
    return hashlib.blake2b(channel.encode() + b"\0" + encoded[:-16], key=KEY, digest_size=16).digest()


def c_array(name, data):
    return f"static const uint8_t {name}[{len(data)}] = {{" + ", ".join(f"0x{b:02x}" for b in data) + "};"


def main():
    enc = command().encode()
    print(c_array("expected_encoding", enc))
    print(c_array("expected_mac", mac(CHANNEL, enc)))
    print(c_array("expected_mac_other_channel", mac("RIG2_COMMAND", enc)))


if __name__ == "__main__":
    main()
