#!/usr/bin/env python3
"""Malformed traffic on a running rig (issue 17.6, 17.7; docs/faults.md), a lockstep
loop (logger, controller, plant_sim: control_trust.Rig) and this process as the
sender, on a raw UDP multicast socket (no LCM library for what it crafts):

  counters   malformed datagrams (bad magic, a short LC03 header, an LC03 fragment
             with an unterminated channel) and messages that do not decode (on
             PEA_HEARTBEAT, PEA_COMMAND, PEA_SENSOR). Each node reports what it got in
             its heartbeat (rx_bad, messages_malformed), the logger also in
             PEA_LOGGER_STATUS; both are in the log.
  fragments  LC03 messages whose fragments do not tile them: one frame claiming to
             complete the message, a duplicated fragment, overlapping fragments, a
             short last fragment, a hole. Each is a plant_sim run_complete event
             whose missing bytes a message sent just before left in the receiver's
             buffer: a receiver counting arrivals would take it (the controller and
             the logger, --exit-after-run, would end mid-run). None may be delivered
             or logged; each is counted (rx_fragments_inconsistent in the heartbeats
             and the logger status); a well-formed fragmented message arrives intact.

usage: garbage.py CASE --build DIR --port N --out DIR"""
import os
import socket
import struct
import sys
import time

import lcm
import pea

import control_trust as ct
from control_trust import check, Rig

GROUP = "239.255.76.67"


class Raw:
    """Datagrams to the rig's group from one UDP socket (so one sender address, as
    liblcm's fragments of one message come from one)."""

    def __init__(self, port):
        self.s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        self.port, self.seqno = port, 1000

    def send(self, data):
        self.s.sendto(data, (GROUP, self.port))

    def short(self, channel, payload):
        """An LC02 message."""
        self.seqno += 1
        self.send(struct.pack(">II", 0x4C433032, self.seqno) + channel.encode() + b"\0" + payload)

    def fragment(self, seqno, size, offset, number, count, data, channel=None):
        """One LC03 fragment; fragment 0 carries the channel before its data."""
        head = struct.pack(">IIIIHH", 0x4C433033, seqno, size, offset, number, count)
        self.send(head + ((channel.encode() + b"\0") if channel is not None else b"") + data)

    def fragmented(self, channel, msg, cuts):
        """msg as LC03 fragments starting at the offsets `cuts` (each to the next), in
        order: a well-formed message. Returns its seqno."""
        self.seqno += 1
        ends = list(cuts[1:]) + [len(msg)]
        for i, (a, b) in enumerate(zip(cuts, ends)):
            self.fragment(self.seqno, len(msg), a, i, len(cuts), msg[a:b], channel if i == 0 else None)
        return self.seqno


class Heartbeats:
    """The newest heartbeat of each node this process hears."""

    def __init__(self, net):
        self.newest = {}
        net.lc.subscribe("PEA_HEARTBEAT", self._on)

    def _on(self, channel, data):
        try:
            h = pea.heartbeat_t.decode(data)
        except ValueError:
            return   # the garbage this test sends
        self.newest[h.node] = h


def log_messages(log, channel, cls):
    out = []
    for ev in lcm.EventLog(log, "r"):
        if ev.channel == channel:
            try:
                out.append((ev.data, cls.decode(ev.data)))
            except ValueError:
                out.append((ev.data, None))
    return out


# ---- counters (17.7) ------------------------------------------------------------

def case_counters(args, url):
    raw = Raw(args.port)
    log = os.path.join(args.out, "garbage_counters.lcmlog")
    rig = Rig(args, url, log, None, 600.0)   # ended here once the counts are heard
    net = rig.net
    beats = Heartbeats(net)
    check(net.until(lambda: net.newest_k >= 1000, 60), f"the loop runs (sample {net.newest_k})")
    # Malformed datagrams every node reads (its kernel filter passes them: not LC02).
    bad = [b"XX02\0\0\0\1PEA_SENSOR\0abc",
           b"LC03\0\0\0\2\0\0\0\1",
           struct.pack(">IIIIHH", 0x4C433033, 3, 200, 0, 0, 2) + b"A" * 100]
    for d in bad:
        raw.send(d)
    # Messages on a node's channels that do not decode (a wrong fingerprint, too short).
    undecodable = {"PEA_HEARTBEAT": 1, "PEA_COMMAND": 2, "PEA_SENSOR": 3}
    for channel, n in undecodable.items():
        for i in range(n):
            raw.short(channel, b"\x01\x02\x03" * (i + 1))
    want = {"plant_sim": (len(bad), 1 + 2), "controller": (len(bad), 1 + 3), "logger": (len(bad), 1)}

    def reported():
        return all(beats.newest.get(n) is not None and
                   (beats.newest[n].rx_bad, beats.newest[n].messages_malformed) == w for n, w in want.items())
    t0 = time.monotonic()
    heard = net.until(reported, 30)
    print(f"     heard in {time.monotonic() - t0:.2f} s: " + ", ".join(
        f"{n} rx_bad {h.rx_bad}, messages_malformed {h.messages_malformed}" for n, h in sorted(beats.newest.items())))
    check(heard, "each node's heartbeat counts what it got: " + ", ".join(
        f"{n} rx_bad {w[0]}, malformed {w[1]}" for n, w in want.items()))
    (prc, _), (crc, _), (lrc, lerr) = rig.end(plant_timeout_s=0, stop_others=True)
    check(lrc == 0, f"logger exit {lrc} (0)")
    beats_logged = [m for _, m in log_messages(log, "PEA_HEARTBEAT", pea.heartbeat_t) if m]
    for node, w in want.items():
        mine = [(m.rx_bad, m.messages_malformed) for m in beats_logged if m.node == node]
        check(w in mine, f"the log holds {node}'s heartbeat with rx_bad {w[0]}, messages_malformed {w[1]} "
              f"(its last logged: {mine[-1] if mine else None})")
    st = [m for _, m in log_messages(log, "PEA_LOGGER_STATUS", pea.logger_status_t) if m]
    check(bool(st) and st[-1].rx_bad == len(bad), f"the logger's last status: rx_bad {st[-1].rx_bad if st else None}")
    undecoded = sum(1 for ch in undecodable for _, m in log_messages(
        log, ch, {"PEA_HEARTBEAT": pea.heartbeat_t, "PEA_COMMAND": pea.command_t, "PEA_SENSOR": pea.sensor_t}[ch])
        if m is None)
    check(undecoded == sum(undecodable.values()), f"the undecodable messages are in the log as received: {undecoded}")
    return {n: {"rx_bad": h.rx_bad, "messages_malformed": h.messages_malformed} for n, h in beats.newest.items()}


# ---- fragments (17.6) -----------------------------------------------------------

F = 1400   # fragment data bytes


def event(code, sample_index):
    """A plant_sim event of 4,000-character text: three fragments of F bytes."""
    e = pea.event_t()
    e.utime, e.seq, e.source_id = int(time.time() * 1e6), 0, 1
    e.node, e.severity, e.code, e.text, e.sample_index = "plant_sim", 0, code, "x" * 4000, sample_index
    return e.encode()


def forgeries(raw, m1, before):
    """Sends m1 five ways that do not tile it, before() ahead of each; every one leaves
    the bytes it does not carry to what the receiver's buffer held. Their names."""
    n = len(m1)
    assert 2 * F < n < 3 * F

    def new():
        before()
        raw.seqno += 1
        return raw.seqno
    s = new()   # a frame claiming to complete the message with its first F bytes
    raw.fragment(s, n, 0, 0, 1, m1[:F], "PEA_EVENT")
    s = new()   # fragments 0, 1, 1 of 3
    raw.fragment(s, n, 0, 0, 3, m1[:F], "PEA_EVENT")
    raw.fragment(s, n, F, 1, 3, m1[F:2 * F])
    raw.fragment(s, n, F, 1, 3, m1[F:2 * F])
    s = new()   # fragment 1 overlapping fragment 0 by 100 bytes: the last 100 never come
    raw.fragment(s, n, 0, 0, 3, m1[:F], "PEA_EVENT")
    raw.fragment(s, n, F - 100, 1, 3, m1[F - 100:2 * F - 100])
    raw.fragment(s, n, 2 * F - 100, 2, 3, m1[2 * F - 100:n - 100])
    s = new()   # 2 fragments of F: the last leaves the message short
    raw.fragment(s, n, 0, 0, 2, m1[:F], "PEA_EVENT")
    raw.fragment(s, n, F, 1, 2, m1[F:2 * F])
    s = new()   # fragment 1 of 2 starting at 2F: [F, 2F) a hole
    raw.fragment(s, n, 0, 0, 2, m1[:F], "PEA_EVENT")
    raw.fragment(s, n, 2 * F, 1, 2, m1[2 * F:])
    return ["one fragment claiming the message", "a duplicated fragment", "overlapping fragments",
            "a short last fragment", "a hole"]


def case_fragments(args, url):
    raw = Raw(args.port)
    log = os.path.join(args.out, "garbage_fragments.lcmlog")
    rig = Rig(args, url, log, None, args.duration_s)
    net = rig.net
    beats = Heartbeats(net)
    n = int(round(args.duration_s / 1e-4))
    check(net.until(lambda: net.newest_k >= 1000, 60), f"the loop runs (sample {net.newest_k})")
    at_k = net.newest_k
    # m0: a harmless event of m1's size and shape (its code differs in one word), sent
    # whole before each forgery: what the receivers' reassembly buffer holds.
    m0, m1 = event("fragment_ok_", 7), event("run_complete", 7)
    assert len(m0) == len(m1)
    sent = []
    kinds = forgeries(raw, m1, lambda: sent.append(raw.fragmented("PEA_EVENT", m0, [0, F, 2 * F])))
    sent_m0 = len(sent)
    m2 = event("fragments_done", 8)
    raw.fragmented("PEA_EVENT", m2, [0, F, 2 * F])
    print(f"     at sample {at_k}: {len(kinds)} forged run_complete events ({', '.join(kinds)}), "
          f"{sent_m0} well-formed events before them, one after", flush=True)

    def counted():
        return all(beats.newest.get(x) is not None and beats.newest[x].rx_fragments_inconsistent == len(kinds)
                   for x in ("controller", "logger"))
    (prc, perr), (crc, cerr), (lrc, lerr) = rig.end()
    net.until(counted, 5)   # the final heartbeats, if the run ended before the next tick
    check(prc == 0, f"plant_sim completed the run (exit {prc})")
    check(crc == 0 and lrc == 0, f"controller and logger exited 0 at the real run_complete (exits {crc}, {lrc})")
    # This process's own listener is stock liblcm, which counts arrivals.
    liblcm = [e for e in net.events if e[1] == "plant_sim" and e[2] == "run_complete" and e[4] != n]
    print(f"     for comparison: stock liblcm, this test's listener, delivered {len(liblcm)} forged run_complete "
          f"events (their holes filled from its own buffer)")
    events = log_messages(log, "PEA_EVENT", pea.event_t)
    forged = [m for _, m in events if m and m.code == "run_complete" and m.text == "x" * 4000]
    check(not forged, f"no forged run_complete in the log ({len(forged)})")
    ends = [m.sample_index for _, m in events if m and m.node == "plant_sim" and m.code == "run_complete"]
    check(ends == [n], f"the log's run_complete events: the real one, at sample {n} ({ends})")
    fragmented = [d for d, m in events if m and m.text == "x" * 4000]
    check(fragmented == [m0] * sent_m0 + [m2], f"the log's fragmented events: the {sent_m0} + 1 well-formed ones, "
          f"byte-exact ({len(fragmented)} of that size)")
    samples = {m.sample_index for _, m in log_messages(log, "PEA_SENSOR", pea.sensor_t) if m}
    check(samples == set(range(n + 1)), f"every sample 0..{n} in the log ({len(samples)})")
    st = [m for _, m in log_messages(log, "PEA_LOGGER_STATUS", pea.logger_status_t) if m]
    want = len(kinds)   # each forgery one message dropped, by every socket that reassembles PEA_EVENT
    check(bool(st) and st[-1].rx_fragments_inconsistent == want,
          f"logger status: rx_fragments_inconsistent {st[-1].rx_fragments_inconsistent if st else None} = {want}")
    for node in ("controller", "logger"):
        h = beats.newest.get(node)
        got = h.rx_fragments_inconsistent if h else None
        check(got == want, f"{node}'s heartbeat: rx_fragments_inconsistent {got} = {want}")
    return {"forged": len(kinds), "delivered": len(forged), "well_formed_logged": len(fragmented),
            "counted": {x: (beats.newest[x].rx_fragments_inconsistent if x in beats.newest else None)
                        for x in ("controller", "logger")}}


def main():
    return ct.run_cases(__doc__, "garbage", {"counters": case_counters, "fragments": case_fragments}, 3.0)


if __name__ == "__main__":
    sys.exit(main())
