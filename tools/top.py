#!/usr/bin/env python3
"""A terminal spy for a rig reached over ssh without X (like ZCM's spy-lite): every LCM
channel heard, with its pea type, messages, rate over the last interval, senders
(source_id), messages missing (seq gaps per sender) and the last message's first
fields, redrawn every --interval-s (on a terminal; else one table per interval).

  ./hil top                            until Ctrl-C
  ./hil top --channels 'PEA_(SENSOR|COMMAND)' --interval-s 0.5
  ./hil top --exit-on PEA_EVENT        print the table once a message on it came, exit

Types come from the generated classes of lcmtypes/ (tools/pea_schema.py). Exit 0."""
import argparse
import os
import re
import signal
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm_url  # noqa: E402
import loop_log  # noqa: E402
import pea_schema  # noqa: E402

SKIP_FIELDS = ("utime", "seq", "source_id", "auth_epoch", "mac_0", "mac_1",
               "n_voltages", "n_positions")   # the channel counts: the lists below show them
LAST_FIELDS = 4
QUEUE_CAPACITY = 100_000


class Channel:
    def __init__(self):
        self.count = 0
        self.count_at_tick = 0
        self.rate_Hz = 0.0
        self.senders = set()
        self.seqs = pea_schema.SeqGaps()
        self.type_name = "?"
        self.last = b""
        self.cls = None


class Top:
    def __init__(self, types):
        self.types, self.channels = types, {}

    def on_message(self, channel, data):
        ch = self.channels.get(channel) or self.channels.setdefault(channel, Channel())
        ch.count += 1
        ch.last = data
        ch.cls = self.types.get(data[:8])
        ch.type_name = pea_schema.type_name(ch.cls) if ch.cls else "-"  # no pea type
        if ch.cls:
            ch.senders.add(ch.seqs.add(data))

    def tick(self, dt_s):
        for ch in self.channels.values():
            ch.rate_Hz = (ch.count - ch.count_at_tick) / dt_s if dt_s > 0 else 0.0
            ch.count_at_tick = ch.count

    @staticmethod
    def last_values(ch):
        if ch.cls is None:
            return f"{len(ch.last)} bytes"
        try:
            m = ch.cls.decode(ch.last)
        except Exception:  # noqa: BLE001  (a corrupt payload is shown as such)
            return "does not decode"
        m = loop_log.as_channels(m)   # channel fields: the used values only
        shown = []
        for name in ch.cls.__slots__:
            if name in SKIP_FIELDS:
                continue
            v = getattr(m, name)
            if isinstance(v, list) and len(v) == 1 and isinstance(v[0], float):
                v = v[0]                 # one channel: shown as the value
            if isinstance(v, list) and v and all(isinstance(x, float) for x in v):
                shown.append(f"{name}=[{', '.join(f'{x:.6g}' for x in v)}]"[:60])
            else:
                shown.append(f"{name}={v:.6g}" if isinstance(v, float) else f"{name}={v!r}"[:40])
            if len(shown) == LAST_FIELDS:
                break
        return " ".join(shown)

    def table(self):
        rows = [("channel", "type", "msgs", "rate_Hz", "senders", "seq_gaps", "last")]
        for name, ch in sorted(self.channels.items()):
            senders = ",".join(str(s) for s in sorted(s for s in ch.senders if s is not None)) or "-"
            rows.append((name, ch.type_name, str(ch.count), f"{ch.rate_Hz:.1f}", senders, str(ch.seqs.lost),
                         self.last_values(ch)))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1] for r in rows)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="./hil top", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--channels", default=".*", help="LCM channel regex (default .*)")
    ap.add_argument("--interval-s", type=float, default=1.0)
    ap.add_argument("--exit-on", metavar="CHANNEL", help="print the table and exit once a message on CHANNEL came")
    ap.add_argument("--lcm-url", type=lcm_url.argument, default=os.environ.get("LCM_DEFAULT_URL"),
                    help="LCM provider (default $LCM_DEFAULT_URL, then LCM's default)")
    args = ap.parse_args(argv)
    if args.interval_s <= 0:
        ap.error("--interval-s must be > 0")
    try:
        re.compile(args.channels)
    except re.error as err:
        ap.error(f"--channels: {err}")
    import lcm
    top = Top(pea_schema.pea_types())
    lc = lcm.LCM(lcm_url.with_receive_buffer(args.lcm_url))
    # LCM keeps 30 messages per subscription and drops the rest unseen: room for a 10 kHz
    # loop's channels between two reads.
    lc.subscribe(args.channels, top.on_message).set_queue_capacity(QUEUE_CAPACITY)
    if args.exit_on:
        lc.subscribe(re.escape(args.exit_on), lambda ch, data: stop.append(1))
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    tty = sys.stdout.isatty()
    print(f"top: listening on {args.lcm_url or 'LCM default URL'} for {args.channels}", flush=True)
    tick = time.monotonic()
    while not stop:
        lc.handle_timeout(50)
        now = time.monotonic()
        if now - tick >= args.interval_s:
            top.tick(now - tick)
            tick = now
            print(("\033[H\033[2J" if tty else "\n") + top.table(), flush=True)
    top.tick(time.monotonic() - tick)
    print(("\n" if not tty else "") + top.table(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
