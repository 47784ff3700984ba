#!/usr/bin/env python3
"""Serves every pea channel live over the Foxglove WebSocket protocol (the
foxglove-sdk package's server): open ws://HOST:PORT in Foxglove (Open connection >
Foxglove WebSocket), load config/foxglove/layout.json for the plots.

Each LCM channel becomes a Foxglove channel of the same name when its first message
is heard, with the JSON Schema of its pea type made from lcmtypes/
(tools/pea_schema.py): a type added there appears without code. Messages are
forwarded as JSON (non-finite floats: the strings NaN, Infinity, -Infinity), log time
= receive time. Per channel, [decimate] of the config forwards every Nth message; a
message is only decoded when a client is subscribed to its channel.

What it dropped is said, not hidden: the channel pea_live/status (every
status_period_s) and the summary line per channel at exit count per channel the
messages received, forwarded, decimated, not wanted (no client subscribed), lost
before the bridge (seq gaps per sender: the bridge fell behind or the network lost
them) and of no pea type.

Parameters (Foxglove's Parameters panel): node/name for each [parameters] entry and
each tunable parameter a node lists on PEA_PARAM_LIST (./hil param list), with the
listed value; an acknowledgement heard on PEA_PARAM updates it. Read-only by
default: a set is refused with a status message. With --allow-set, a set becomes a
PEA_PARAM request signed with the rig's key (tools/pea_param.py), and the node's
acknowledgement is shown (status message, parameter value); no acknowledgement within
--ack-timeout-s is said too.

Stops on SIGINT/SIGTERM (exit 0, after the summary); exit 2 on a bad config or option."""
import argparse
import configparser
import json
import os
import re
import signal
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm_url  # noqa: E402
import pea_param  # noqa: E402
import pea_schema  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_CONFIG = os.path.join(ROOT, "config", "foxglove", "live.ini")
STATUS_TOPIC = "pea_live/status"
QUEUE_CAPACITY = 100_000   # messages LCM queues for the bridge between two reads
UNKNOWN = "unknown: no acknowledgement heard yet"
COUNTERS = ("received", "forwarded", "decimated", "not_wanted", "lost", "unknown_type")
STATUS_SCHEMA = {
    "title": "pea_live.status", "type": "object",
    "description": "What tools/live.py did with each LCM channel since it started",
    "properties": {
        "utime": {"type": "integer", "description": "[us] wall clock"},
        "channels": {"type": "array", "items": {"type": "object", "properties": dict(
            {"channel": {"type": "string"}, "keep_every": {"type": "integer"}},
            **{c: {"type": "integer"} for c in COUNTERS})}},
        "parameter_requests": {"type": "integer", "description": "[-] PEA_PARAM requests sent"},
        "parameter_acks": {"type": "integer", "description": "[-] acknowledgements of them received"},
    }}


class ConfigError(Exception):
    pass


def load_config(path):
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), interpolation=None)
    cp.optionxform = str   # channel and node names keep their case
    try:
        with open(path) as f:
            cp.read_file(f)
    except (OSError, configparser.Error) as err:
        raise ConfigError(f"{path}: {err}") from None
    known = {"server": {"host", "port", "status_period_s", "message_backlog"}, "decimate": None, "parameters": None}
    for section in cp.sections():
        if section not in known:
            raise ConfigError(f"{path}: unknown section [{section}] (known: {', '.join(known)})")
        for key in cp[section]:
            if known[section] is not None and key not in known[section]:
                raise ConfigError(f"{path}: [{section}] unknown key '{key}' (known: {', '.join(sorted(known[section]))})")
    server = cp["server"] if cp.has_section("server") else {}
    try:
        cfg = {"host": server.get("host", "127.0.0.1"), "port": int(server.get("port", 8765)),
               "status_period_s": float(server.get("status_period_s", 0.5)),
               "message_backlog": int(server.get("message_backlog", 8192)),
               "decimate": {k: int(v) for k, v in (cp["decimate"].items() if cp.has_section("decimate") else ())},
               "parameters": {node: v.split() for node, v in
                              (cp["parameters"].items() if cp.has_section("parameters") else ())}}
    except ValueError as err:
        raise ConfigError(f"{path}: {err}") from None
    bad = [k for k, n in cfg["decimate"].items() if n < 1]
    if bad or cfg["status_period_s"] <= 0:
        raise ConfigError(f"{path}: [decimate] needs N >= 1 ({', '.join(bad)}), status_period_s > 0")
    return cfg


class Stream:
    """Counters of one LCM channel, and its Foxglove channel once a pea type was heard."""

    def __init__(self, keep_every):
        self.keep_every = keep_every
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.seqs = pea_schema.SeqGaps()
        self.channel = None     # foxglove.Channel
        self.type_name = None


class Bridge:
    def __init__(self, args, cfg, lc, server_factory):
        self.args, self.cfg, self.lc = args, cfg, lc
        self.types = pea_schema.pea_types()
        self.streams = {}
        self.prefix = args.channel_prefix
        self.param_channel = self.prefix + "PARAM"
        self.list_channel = self.prefix + "PARAM_LIST"
        self.values = {}        # "node/name" -> last acknowledged or listed value
        self.listed = {}        # "node/name" -> True: a tunable the node listed (PEA_PARAM_LIST)
        self.pending = {}       # request_id -> (parameter name, value, deadline)
        self.answered = {}      # request_id -> Event, set when its acknowledgement is heard
        self.lock = threading.Lock()   # pending and values: the LCM, PEA_PARAM and server threads
        self.param_ready = threading.Event()
        self.requests = self.acks = 0
        self.seq = 0
        self.epoch_us = time.time_ns() // 1000
        self.key = None
        if args.allow_set:
            key_file = None if args.unsigned else (args.key_file or pea_param.default_key_file())
            self.key = pea_param.load_key(key_file) if key_file else None
        self.server = server_factory(self)
        import foxglove
        self.status_channel = foxglove.Channel(STATUS_TOPIC, schema=STATUS_SCHEMA)
        # Advertised from the start: a client subscribed before a set sees its ack.
        import pea
        self.advertise(self.param_channel, self.stream(self.param_channel), pea.param_t)

    # ---- LCM side ----------------------------------------------------------------
    def stream(self, channel):
        st = self.streams.get(channel)
        if st is None:
            name = channel[len(self.prefix):] if channel.startswith(self.prefix) else channel
            st = self.streams[channel] = Stream(self.cfg["decimate"].get(name, 1))
        return st

    def on_lcm(self, channel, data):
        if channel != self.param_channel:   # that one has its own socket (param_thread)
            self.forward(channel, data)

    def param_thread(self, url, stop):
        """PEA_PARAM on a socket of its own, where LCM's C code drops every other channel:
        a node's acknowledgement is heard even when the main socket overflows at 10 kHz."""
        import lcm
        lc = lcm.LCM(lcm_url.with_receive_buffer(url))
        lc.subscribe(re.escape(self.param_channel), self.forward).set_queue_capacity(QUEUE_CAPACITY)
        self.param_ready.set()
        while not stop:
            lc.handle_timeout(100)

    def forward(self, channel, data):
        st = self.streams.get(channel) or self.stream(channel)
        c = st.counts
        c["received"] += 1
        cls = self.types.get(data[:8])
        if cls is None:
            c["unknown_type"] += 1
            return
        st.seqs.add(data)
        c["lost"] = st.seqs.lost
        if channel == self.param_channel:
            with self.lock:
                self.on_param(cls.decode(data))
        elif channel == self.list_channel:
            with self.lock:
                self.on_list(cls.decode(data))
        if (c["received"] - 1) % st.keep_every:
            c["decimated"] += 1
            return
        if st.channel is None:
            self.advertise(channel, st, cls)
        if not st.channel.has_sinks():
            c["not_wanted"] += 1
            return
        msg = cls.decode(data)
        st.channel.log(json.dumps(pea_schema.to_json(msg), allow_nan=False, separators=(",", ":")).encode(),
                       log_time=time.time_ns())
        c["forwarded"] += 1

    def advertise(self, channel, st, cls):
        import foxglove
        st.type_name = pea_schema.type_name(cls)
        schema = foxglove.Schema(name=st.type_name, encoding="jsonschema",
                                 data=json.dumps(pea_schema.json_schema(cls)).encode())
        st.channel = foxglove.Channel(channel, schema=schema, message_encoding="json",
                                      metadata={"lcm_type": st.type_name, "keep_every": str(st.keep_every)})

    def on_param(self, m):
        if not m.is_ack:
            return
        name = f"{m.target_node}/{m.name}"
        if m.result == 0:
            self.values[name] = m.value
        ask = self.pending.pop(m.request_id, None)
        answered = self.answered.pop(m.request_id, None)
        if answered is not None:
            answered.set()   # before publishing: set() returns the acknowledged value
        if ask is None:
            if m.result == 0:
                self.publish_values([name])
            return
        self.acks += 1
        from foxglove import StatusLevel
        if m.result == 0:
            self.server.publish_status(f"{name} = {m.value:.9g} applied: {m.target_node} acknowledged request "
                                       f"{m.request_id} (result 0)", StatusLevel.Info)
        else:
            self.server.publish_status(f"{name} = {m.value:.9g} refused by {m.target_node}: result {m.result} "
                                       f"(request {m.request_id}; its PEA_EVENT says why)", StatusLevel.Error)
        self.publish_values([name])

    def on_list(self, m):
        """A node's parameter list: its tunable ones join [parameters], with their values
        (named by key, or section.key where the node has the key in several sections)."""
        keys = [m.name[i] for i in range(m.n)]
        names = []
        for i in range(m.n):
            if m.tunable[i]:
                key = m.name[i] if keys.count(m.name[i]) == 1 else f"{m.section[i]}.{m.name[i]}"
                name = f"{m.node}/{key}"
                self.listed[name] = True
                self.values[name] = m.value[i]
                names.append(name)
        if names:
            self.publish_values(names)

    # ---- Foxglove side (called on the server's threads) ----------------------------
    def names(self):
        configured = [f"{node}/{p}" for node, params in self.cfg["parameters"].items() for p in params]
        return configured + [n for n in self.listed if n not in configured]

    def parameters(self, names):
        from foxglove import Parameter, ParameterType
        # A value neither listed nor acknowledged is unknown to the bridge (a node not
        # heard yet): said as a string, so the panel still lists the name.
        return [Parameter(n, value=float(self.values[n]), type=ParameterType.Float64) if n in self.values
                else Parameter(n, value=UNKNOWN) for n in names]

    def publish_values(self, names):
        self.server.publish_parameter_values(self.parameters(names))

    def get(self, names):
        return self.parameters([n for n in (names or self.names()) if n in self.names()])

    def set(self, params):
        from foxglove import StatusLevel
        names = [p.name for p in params]
        if not self.args.allow_set:
            self.server.publish_status(f"read-only: not set {', '.join(names)} (start ./hil live --allow-set to "
                                       f"tune)", StatusLevel.Warning)
            return self.parameters(names)
        waits = []
        for p in params:
            node, _, name = p.name.partition("/")
            value = p.get_value()
            if p.name not in self.names() or isinstance(value, bool) or not isinstance(value, (int, float)):
                self.server.publish_status(f"not set {p.name} = {value!r}: not a tunable parameter of "
                                           f"[parameters], or not a number", StatusLevel.Error)
                continue
            with self.lock:
                rid = time.time_ns() // 1000 % (1 << 62)
                while rid in self.pending:
                    rid += 1
                self.pending[rid] = (p.name, float(value), time.monotonic() + self.args.ack_timeout_s)
                self.answered[rid] = threading.Event()
                waits.append(self.answered[rid])
                self.seq += 1
            self.lc.publish(self.param_channel, pea_param.request(
                __import__("pea"), self.param_channel, node, name, value, rid, self.key, self.epoch_us, self.seq))
            self.requests += 1
            self.server.publish_status(f"{p.name} = {float(value):.9g}: sent ({'signed' if self.key else 'unsigned'}"
                                       f" request {rid}), waiting for {node}", StatusLevel.Info)
        # The server sends what this returns after it returns, to the client and to every
        # subscriber: the values as of now would overwrite an acknowledgement published in
        # between. So the answer waits for the acknowledgements (at most --ack-timeout-s).
        deadline = time.monotonic() + self.args.ack_timeout_s
        for ev in waits:
            ev.wait(max(0.0, deadline - time.monotonic()))
        with self.lock:
            return self.parameters(names)

    # ---- the loop ---------------------------------------------------------------
    def expire(self):
        from foxglove import StatusLevel
        now = time.monotonic()
        with self.lock:
            late = [(rid, self.pending.pop(rid)) for rid, (_, _, deadline) in list(self.pending.items()) if now > deadline]
            for rid, _ in late:
                self.answered.pop(rid, None)
        for rid, (name, value, _) in late:
            self.server.publish_status(f"{name} = {value:.9g}: no acknowledgement within "
                                       f"{self.args.ack_timeout_s:g} s (request {rid}): is the node running, "
                                       f"with this key?", StatusLevel.Error)

    def status(self):
        self.status_channel.log({
            "utime": time.time_ns() // 1000,
            "channels": [dict({"channel": ch, "keep_every": st.keep_every}, **st.counts)
                         for ch, st in sorted(self.streams.items())],
            "parameter_requests": self.requests, "parameter_acks": self.acks})

    def summary(self):
        for ch, st in sorted(self.streams.items()):
            c = st.counts
            print(f"live: {ch}: {c['received']} received, {c['forwarded']} forwarded, {c['decimated']} decimated "
                  f"(every {st.keep_every}), {c['not_wanted']} not wanted (no client), {c['lost']} lost before "
                  f"the bridge (seq gaps), {c['unknown_type']} of no pea type", flush=True)


def make_server(args, cfg):
    import foxglove
    from foxglove.websocket import Capability, ServerListener

    def factory(bridge):
        class Listener(ServerListener):
            def on_get_parameters(self, client, param_names, request_id=None):
                return bridge.get(param_names)

            def on_set_parameters(self, client, parameters, request_id=None):
                return bridge.set(parameters)

        return foxglove.start_server(name="pea-hil live", host=args.host or cfg["host"],
                                     port=cfg["port"] if args.port is None else args.port,
                                     capabilities=[Capability.Parameters], server_listener=Listener(),
                                     supported_encodings=["json"], message_backlog_size=cfg["message_backlog"])
    return factory


def main(argv=None):
    ap = argparse.ArgumentParser(prog="./hil live", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=DEFAULT_CONFIG, help="INI file (default config/foxglove/live.ini)")
    ap.add_argument("--host", help="address to serve on (default: the config's)")
    ap.add_argument("--port", type=int, help="TCP port (default: the config's; 0 picks a free one)")
    ap.add_argument("--allow-set", action="store_true", help="let clients set parameters (signed PEA_PARAM)")
    ap.add_argument("--key-file", help="sign requests with this key (default: $PEA_KEY_FILE, then "
                                       "~/.config/pea-hil/command.key when it exists)")
    ap.add_argument("--unsigned", action="store_true", help="send requests without a MAC")
    ap.add_argument("--ack-timeout-s", type=float, default=2.0)
    ap.add_argument("--lcm-url", type=lcm_url.argument, default=os.environ.get("LCM_DEFAULT_URL"),
                    help="LCM provider (default $LCM_DEFAULT_URL, then LCM's default)")
    ap.add_argument("--channel-prefix", default="PEA_")
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config)
        if args.key_file and args.unsigned:
            raise ConfigError("--key-file and --unsigned exclude each other")
    except ConfigError as err:
        print(f"live: {err}", file=sys.stderr)
        return 2
    import lcm
    import foxglove
    foxglove.set_log_level("WARN")
    lc = lcm.LCM(lcm_url.with_receive_buffer(args.lcm_url))
    try:
        bridge = Bridge(args, cfg, lc, make_server(args, cfg))
    except (OSError, ValueError, RuntimeError) as err:
        print(f"live: {err}", file=sys.stderr)
        return 2
    # LCM keeps 30 messages per subscription and drops the rest unseen (not a seq gap a
    # sender made, but one the bridge counts as lost): room for bursts of a 10 kHz loop.
    lc.subscribe(".*", bridge.on_lcm).set_queue_capacity(QUEUE_CAPACITY)
    stop = []
    param = threading.Thread(target=bridge.param_thread, args=(args.lcm_url, stop), daemon=True)
    param.start()
    bridge.param_ready.wait(10)
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    host = args.host or cfg["host"]
    print(f"live: serving ws://{host}:{bridge.server.port} (Foxglove WebSocket), "
          f"{'parameters settable (signed)' if args.allow_set and bridge.key else 'parameters settable (unsigned)' if args.allow_set else 'read-only'}; "
          f"layout config/foxglove/layout.json", flush=True)
    next_status = time.monotonic()
    while not stop:
        try:
            lc.handle_timeout(50)
        except (InterruptedError, OSError):
            pass
        now = time.monotonic()
        if now >= next_status:
            bridge.expire()
            bridge.status()
            next_status = now + cfg["status_period_s"]
    bridge.summary()
    bridge.server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
