#!/usr/bin/env python3
"""A rotated log of every pea type with the values that break exporters: the logger
node (a real process, --max-file-mb 0.25) records what this script publishes over real
udpm: on channel TEST_<type>, messages of each type of package pea whose fields cycle
through edge values of their LCM type (int64 extremes, NaN, +-inf, -0.0, the smallest
subnormal, empty and non-ASCII strings, arrays of 0..5 elements), seq +1 per channel;
TEST_MIXED carries two types; TEST_RAW bytes of no pea type. Fails unless the logger
exits 0 and wrote at least 3 parts. Prints the parts, in part order.

The fields are found from the generated classes (every type of lcmtypes/ is covered
without naming one here); the values are this file's."""
import argparse
import glob
import os
import random
import sys
import time

import lcm

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "logger"))
import logger_testlib as t  # noqa: E402

EDGE = {
    "int8_t": [-128, 127, 0, -1],
    "int16_t": [-32768, 32767, 0],
    "int32_t": [-2**31, 2**31 - 1, 0, 7],
    "int64_t": [-2**63, 2**63 - 1, 0, 2**53 + 1, -12345678901234567],
    "byte": [0, 255, 17],
    "double": [float("nan"), float("inf"), float("-inf"), -0.0, 5e-324, 1.7976931348623157e308, 0.1, 1.0, -2.5e-7],
    "boolean": [False, True],
    "string": ["", "d\u00e9j\u00e0 vu \u2713 \u00b5m", "x" * 300, "comma, \"quote\"\nnewline"],
}
EDGE["float"] = [float("nan"), float("inf"), -0.0, 0.5, 1.5e-45, 3.4028234663852886e38]
TARGET_BYTES = 900_000   # > 3 parts of 0.25 MiB


def message(cls, i, rng):
    """Message i of cls: scalar fields cycle through EDGE (shifted per field), a
    random value every third message; array lengths 0..5 (their size field set), fixed-size
    arrays (the channel arrays of sensor_t and command_t) of their size."""
    m = cls()
    slots = list(zip(cls.__slots__, cls.__typenames__, cls.__dimensions__))
    sizes = {dims[0]: rng.randrange(0, 6) for _, _, dims in slots if dims and isinstance(dims[0], str)}
    for j, (name, typename, dims) in enumerate(slots):
        edge = EDGE[typename]

        def value(n):
            if i % 3 == 2 and typename == "double":
                return rng.uniform(-1e3, 1e3)
            if i % 3 == 2 and typename in ("int32_t", "int64_t"):
                return rng.randrange(-2**31, 2**31)
            return edge[(i + j + n) % len(edge)]
        if name in sizes:
            setattr(m, name, sizes[name])
        elif dims:
            setattr(m, name, [value(n) for n in range(dims[0] if isinstance(dims[0], int) else sizes[dims[0]])])
        else:
            setattr(m, name, value(0))
    if "seq" in cls.__slots__:
        m.seq = i
    if "source_id" in cls.__slots__:
        m.source_id = 21
    return m


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True, help="folder of the log parts (emptied first)")
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    import pea
    os.makedirs(args.out, exist_ok=True)
    for old in glob.glob(os.path.join(args.out, "run*.lcmlog")):
        os.remove(old)
    check = t.Checks()
    lc = lcm.LCM(t.url(args.port))
    logger = t.Logger(args.build, os.path.join(args.out, "run.lcmlog"), args.port, "--max-file-mb", "0.25",
                      "--channels", "TEST_.*")
    check(logger.wait_ready(lc), "logger ready")
    classes = [getattr(pea, n) for n in sorted(dir(pea)) if hasattr(getattr(pea, n), "_get_packed_fingerprint")]
    rng = random.Random(21)
    sent, i = 0, 0
    while sent < TARGET_BYTES:
        for cls in classes:
            data = message(cls, i, rng).encode()
            lc.publish("TEST_" + cls.__name__, data)
            sent += len(data)
        if i % 5 == 0:
            lc.publish("TEST_MIXED", message(classes[i % len(classes)], i, rng).encode())
            lc.publish("TEST_RAW", bytes(rng.randrange(256) for _ in range(40)))
        i += 1
        if i % 200 == 0:
            time.sleep(0.01)   # the logger's socket buffer, not the test, sets the pace
    rc = logger.stop()
    parts = sorted(glob.glob(os.path.join(args.out, "run*.lcmlog")))
    check(rc == 0, f"logger exit {rc} (0); {logger.stderr.strip().splitlines()[-1] if logger.stderr.strip() else ''}")
    check(len(parts) >= 3, f"{len(parts)} parts (at least 3) for {sent:,} bytes published")
    for p in parts:
        print(p)
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
