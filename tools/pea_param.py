#!/usr/bin/env python3
"""Changes a parameter of a running node over PEA_PARAM and waits for its answer:
arm or disarm daq_bridge, change a controller gain at run time.

  ./hil param daq_bridge arm 1                  # arm the bridge (0 disarms)
  ./hil param controller kp_V_per_m 6.6e4       # a bumpless gain change

The request is signed with the rig's key (common/pea_auth.h: BLAKE2b-128 over the
channel and the encoded message) when a key file is found: --key-file, else
$PEA_KEY_FILE, else ~/.config/pea-hil/command.key (tools/keygen.sh). Nodes started
with --key-file accept only signed, fresh requests; --unsigned sends without a MAC
(nodes running without a key accept it).

Exit status: 0 acknowledged and applied, 1 refused (the node's answer and event
say why), 2 bad usage, 3 no acknowledgement within --timeout-s."""
import argparse
import hashlib
import os
import select
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm_url  # noqa: E402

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


def main():
    ap = argparse.ArgumentParser(prog="./hil param", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("target", help="node name: daq_bridge, controller, ...")
    ap.add_argument("name", help="parameter: arm, kp_V_per_m, ki_V_per_m_s, ...")
    ap.add_argument("value", type=float)
    ap.add_argument("--key-file", help="sign with this key (default: $PEA_KEY_FILE, then "
                                       "~/.config/pea-hil/command.key when it exists)")
    ap.add_argument("--unsigned", action="store_true", help="send without a MAC")
    ap.add_argument("--lcm-url", type=lcm_url.argument, default=os.environ.get("LCM_DEFAULT_URL"),
                    help="LCM provider (default $LCM_DEFAULT_URL, then LCM's default)")
    ap.add_argument("--channel-prefix", default="PEA_")
    ap.add_argument("--timeout-s", type=float, default=2.0)
    ap.add_argument("--request-id", type=int, default=None, help="default: from the clock")
    args = ap.parse_args()
    if args.key_file and args.unsigned:
        ap.error("--key-file and --unsigned exclude each other")
    key_file = None if args.unsigned else (args.key_file or default_key_file())
    try:
        key = load_key(key_file) if key_file else None
    except (OSError, ValueError) as e:
        print(f"param: {e}", file=sys.stderr)
        return 2
    import lcm
    import pea
    channel = args.channel_prefix + "PARAM"
    rid = args.request_id if args.request_id is not None else time.time_ns() // 1000 % (1 << 62)
    lc = lcm.LCM(args.lcm_url) if args.lcm_url else lcm.LCM()
    answer = {}

    def on_param(ch, data):
        m = pea.param_t.decode(data)
        if m.is_ack and m.request_id == rid and m.target_node == args.target:
            answer["ack"] = m

    lc.subscribe(channel, on_param)
    lc.publish(channel, request(pea, channel, args.target, args.name, args.value, rid, key))
    end = time.monotonic() + args.timeout_s
    while "ack" not in answer:
        left = end - time.monotonic()
        if left <= 0:
            print(f"param: no acknowledgement from {args.target} within {args.timeout_s:g} s on {channel} "
                  f"({args.lcm_url or 'LCM default URL'}). Is it running on this URL and prefix? "
                  + ("A node run with --key-file ignores requests not signed with its key."
                     if key else "This request was unsigned: a node run with --key-file ignores it "
                                 "(give --key-file)."), file=sys.stderr)
            return 3
        if select.select([lc.fileno()], [], [], left)[0]:
            lc.handle()
    a = answer["ack"]
    how = "signed" if key else "unsigned"
    if a.result == 0:
        print(f"{args.target}: {args.name} = {args.value:g} applied ({how} request {rid})")
        return 0
    print(f"{args.target}: {args.name} = {args.value:g} refused, result {a.result} ({how} request {rid}); "
          f"its PEA_EVENT says why", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
