#!/usr/bin/env python3
"""PEA_PARAM requests signed as the nodes check them (common/pea_auth.h: BLAKE2b-128 over
the channel and the encoded message), and the rig's key: the library of ./hil param
(tools/param_registry.py) and of the tests that play a requester.

The key file is --key-file, else $PEA_KEY_FILE, else ~/.config/pea-hil/command.key
(tools/keygen.sh); nodes started with --key-file accept only signed, fresh requests."""
import hashlib
import os
import time

MAC_BYTES = 16
SOURCE_TOOL = 5  # common/pea_node.h PEA_SOURCE_TOOL


def default_key_file():
    path = os.environ.get("PEA_KEY_FILE") or os.path.expanduser("~/.config/pea-hil/command.key")
    return path if os.path.isfile(path) else None


def load_key(path):
    """The key file of tools/keygen.sh: 64 hex digits."""
    text = open(path).read().strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ValueError(f"{path}: expected 64 hex digits (tools/keygen.sh writes one)")
    return key


def sign(key, channel, encoded):
    """The MAC of pea_auth.h, written into the last 16 bytes of an encoded message
    whose auth_epoch is already set."""
    mac = hashlib.blake2b(channel.encode() + b"\0" + encoded[:-MAC_BYTES], key=key,
                          digest_size=MAC_BYTES).digest()
    return encoded[:-MAC_BYTES] + mac


def request(pea, channel, target, name, value, request_id, key=None, epoch_us=None, seq=0, utime_us=None):
    """An encoded param_t request, signed when key is given. A new epoch (the wall
    clock now) makes a one-shot sender newer than any earlier run of it."""
    now_us = time.time_ns() // 1000
    m = pea.param_t()
    m.utime = now_us if utime_us is None else utime_us
    m.seq, m.source_id = seq, SOURCE_TOOL
    m.target_node, m.name, m.value, m.request_id = target, name, float(value), request_id
    m.is_ack, m.result = False, 0
    m.auth_epoch = (now_us if epoch_us is None else epoch_us) if key else 0
    enc = m.encode()
    return sign(key, channel, enc) if key else enc
