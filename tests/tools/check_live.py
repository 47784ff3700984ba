#!/usr/bin/env python3
"""./hil live (tools/live.py) over real processes, watched by a WebSocket client that
is not Foxglove's code (the websockets package, speaking foxglove.websocket.v1 from
the protocol's spec): the bridge serves while run_loop.py closes a signed lockstep
loop (logger, controller, plant_sim). The client

- gets serverInfo with the parameters capability, an advertisement per pea channel
  with its JSON Schema (pea.<type>, every field of the generated class, in order);
- subscribes to SENSOR, CONTROLLER_STATUS, EVENT and PARAM and the bridge's status;
  every message it receives equals, field by field and in type, the message of the
  same channel, sender and seq in the logger's log (decoded here with lcm.EventLog);
- sees the decimation of the test config: SENSOR every 7th message (seq steps of 7),
  the bridge's status counting received = forwarded + decimated + not wanted, and
  the client received exactly what the status says was forwarded;
- sets controller/kp_V_per_m while the loop runs: a read-only bridge refuses it (a
  status warning, and no request on PEA_PARAM); with --allow-set the request is in the
  log, signed, with the controller's acknowledgement (result 0), and the client gets
  the "applied" status and the parameter value;
- on SIGTERM the bridge exits 0 and prints its per-channel summary."""
import argparse
import asyncio
import contextlib
import json
import os
import re
import signal
import struct
import subprocess
import sys

import lcm

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from check_export_formats import NON_FINITE, same, t  # noqa: E402  (t: tests/logger/logger_testlib)

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
SUBSCRIBE = ("PEA_SENSOR", "PEA_CONTROLLER_STATUS", "PEA_EVENT", "PEA_PARAM", "pea_live/status")
KEEP_SENSOR = 7
KP = 5.5e4
# The protocol (foxglove.websocket.v1), as foxglove-sdk 0.30 names it: foxglove.sdk.v1.
PROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]


async def start_bridge(args, cfg, *extra):
    proc = await asyncio.create_subprocess_exec(
        args.python, args.tool, "--config", cfg, "--port", "0", "--lcm-url", args.url, "--key-file", args.key,
        *extra, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    line = (await asyncio.wait_for(proc.stdout.readline(), 60)).decode()
    uri = line.split("serving ")[1].split(" ")[0] if "serving ws://" in line else None
    return proc, uri, line


class Client:
    """foxglove.websocket.v1 from its spec: JSON text ops, binary messageData
    (opcode 1, uint32 subscription id, uint64 time, payload), both little-endian."""

    def __init__(self, ws):
        self.ws, self.channels, self.subs, self.got, self.statuses, self.values = ws, {}, {}, {}, [], {}
        self.server_info, self.bridge_status, self.next_sub, self.resubscribed = None, None, 1, 0
        self.events = asyncio.Queue()

    async def pump(self):
        async for frame in self.ws:
            if isinstance(frame, bytes):
                if frame[0] == 1:
                    sub, _ = struct.unpack_from("<IQ", frame, 1)
                    topic = self.subs[sub]
                    msg = json.loads(frame[13:], parse_constant=lambda c: ("strict", c))
                    if topic == "pea_live/status":
                        self.bridge_status = msg
                    else:
                        self.got.setdefault(topic, []).append(msg)
                    await self.events.put(("message", topic))
                continue
            m = json.loads(frame)
            if m["op"] == "serverInfo":
                self.server_info = m
            elif m["op"] == "advertise":
                for ch in m["channels"]:
                    self.channels[ch["topic"]] = ch
                    if ch["topic"] in SUBSCRIBE:
                        await self.subscribe(ch)
            elif m["op"] == "status":
                self.statuses.append(m)
                unknown = re.fullmatch(r"Unknown channel ID: (\d+)", m["message"])
                if unknown:   # foxglove-sdk 0.30.3 can advertise a channel before it takes subscriptions to it
                    self.resubscribed += 1
                    await self.subscribe(next(ch for ch in self.channels.values() if ch["id"] == int(unknown[1])))
            elif m["op"] == "parameterValues":
                for p in m["parameters"]:
                    self.values[p["name"]] = p.get("value")
            await self.events.put((m["op"], m))

    async def subscribe(self, ch):
        self.subs[self.next_sub] = ch["topic"]
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": self.next_sub, "channelId": ch["id"]}]}))
        self.next_sub += 1

    async def until(self, cond, timeout_s, what):
        """Waits on the client's events (never on a fixed time) until cond(); the
        timeout only ends a hung run."""
        async def wait():
            while not cond():
                await self.events.get()
        try:
            await asyncio.wait_for(wait(), timeout_s)
            return True
        except asyncio.TimeoutError:
            print(f"timed out waiting for {what}", flush=True)
            return False


@contextlib.asynccontextmanager
async def connected(uri):
    """A Client connected to uri, its frames pumped, once serverInfo came."""
    import websockets
    async with websockets.connect(uri, subprotocols=PROTOCOLS, max_size=None) as ws:
        c = Client(ws)
        pump = asyncio.create_task(c.pump())
        await c.until(lambda: c.server_info is not None, 30, "serverInfo")
        try:
            yield c
        finally:
            pump.cancel()


def layout_paths(node):
    """Every message path and topic a layout's panels name."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "value" and isinstance(v, str) or k == "topicPath":
                out.append(v)
            else:
                out += layout_paths(v)
    elif isinstance(node, list):
        for v in node:
            out += layout_paths(v)
    return out


def path_known(path, advertised):
    topic, _, field = path.partition(".")
    field, index = re.fullmatch(r"(\w*)(\[\d+\])?", field).groups()   # position_m[0]: channel 0 of an array
    ch = advertised.get(topic)
    prop = json.loads(ch["schema"]).get("properties", {}).get(field) if ch is not None else None
    return ch is not None and (not field or (prop is not None and (index is None or prop.get("type") == "array")))


def logged(parts):
    import pea
    types = {getattr(pea, n)._get_packed_fingerprint(): getattr(pea, n) for n in dir(pea)
             if hasattr(getattr(pea, n), "_get_packed_fingerprint")}
    out = {}
    for ev in lcm.EventLog(parts, "r"):
        cls = types.get(ev.data[:8])
        if cls is not None:
            m = cls.decode(ev.data)
            out[(ev.channel, m.source_id, m.seq)] = m
    return out


def equal(msg, want):
    for f, tn, dims in zip(want.__slots__, want.__typenames__, want.__dimensions__):
        got, w = msg.get(f), getattr(want, f)
        if tn in ("double", "float"):
            got = [NON_FINITE.get(x, x) for x in got] if dims else NON_FINITE.get(got, got)
        ok = (isinstance(got, list) and len(got) == len(w) and all(same(g, x, tn) for g, x in zip(got, w))) if dims \
            else same(got, w, tn)
        if not ok:
            return f"{f}: {got!r} != {w!r}"
    return None


async def main_async(args):
    import pea
    check = t.Checks()
    cfg = os.path.join(args.out, "live_test.ini")
    with open(cfg, "w") as f:
        f.write(f"[server]\nstatus_period_s = 0.2\n[decimate]\nSENSOR = {KEEP_SENSOR}\nCONTROLLER_STATUS = 3\n"
                "[parameters]\ncontroller = kp_V_per_m ki_V_per_m_s\ndaq_bridge = arm\n")
    log = os.path.join(args.out, "live.lcmlog")
    loop_cmd = [args.python, args.run_loop, "--build", args.build, "--log", log, "--duration-s", str(args.duration_s),
                "--lcm-url", args.url, "--key-file", args.key, "--quiet", "--timeout-s", "300"]

    # Read-only first: a set is refused, nothing goes out on PEA_PARAM.
    ro, uri, line = await start_bridge(args, cfg)
    check(uri is not None and "read-only" in line, f"read-only bridge up: {line.strip()}")
    if uri is None:
        return 1
    async with connected(uri) as c:
        ws = c.ws
        check("parameters" in c.server_info.get("capabilities", []),
              f"serverInfo capabilities {c.server_info.get('capabilities')} include parameters")
        await ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": "all"}))
        await c.until(lambda: "controller/kp_V_per_m" in c.values or len(c.values) >= 3, 30, "parameterValues")
        listed = set(c.values) - {"controller/kp_V_per_m", "controller/ki_V_per_m_s", "daq_bridge/arm"}
        check({"controller/kp_V_per_m", "controller/ki_V_per_m_s", "daq_bridge/arm"} <= set(c.values) and
              all(n.split("/")[0] in ("controller", "plant_sim", "daq_bridge") for n in listed),
              f"getParameters lists the config's parameters, and the nodes' listed tunables once heard: "
              f"{sorted(c.values)}")
        await ws.send(json.dumps({"op": "setParameters", "parameters": [{"name": "controller/kp_V_per_m", "value": KP}],
                                  "id": "ro"}))
        await c.until(lambda: any("read-only" in s["message"] for s in c.statuses), 30, "read-only status")
        check(any("read-only" in s["message"] and s["level"] == 1 for s in c.statuses),
              "read-only: the set is refused with a warning status")
        await c.until(lambda: c.bridge_status is not None or "pea_live/status" in c.channels, 30, "status channel")
    ro.send_signal(signal.SIGTERM)
    out = (await ro.stdout.read()).decode()
    check(await ro.wait() == 0 and "live: PEA_PARAM: 0 received" in out, f"read-only bridge exits 0, no PEA_PARAM heard "
          f"(its own request would be): {out.strip()[-200:]!r}")

    # Settable, during a signed loop.
    bridge, uri, line = await start_bridge(args, cfg, "--allow-set")
    check(uri is not None and "settable (signed)" in line, f"bridge up: {line.strip()}")
    if uri is None:
        return 1
    async with connected(uri) as c:
        ws = c.ws
        await ws.send(json.dumps({"op": "subscribeParameterUpdates", "parameterNames": ["controller/kp_V_per_m"]}))
        loop = await asyncio.create_subprocess_exec(*loop_cmd)
        await c.until(lambda: len(c.got.get("PEA_CONTROLLER_STATUS", [])) >= 10, 120, "controller status messages")
        # The controller's tunables from its PEA_PARAM_LIST, at the values it runs with
        # (run_loop's embedded default: a 20-220 um sine); fixed ones are not offered.
        await ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": "listed"}))
        await c.until(lambda: "controller/min_m" in c.values, 30, "the listed parameters")
        check(c.values.get("controller/min_m") == 2e-5 and c.values.get("controller/max_m") == 2.2e-4 and
              "controller/gain_m_per_V" in c.values and "controller/mode" not in c.values,
              f"the controller's listed tunables are parameters, at its values: "
              f"{ {k: v for k, v in c.values.items() if k.startswith('controller/')} }")
        await ws.send(json.dumps({"op": "setParameters", "parameters": [{"name": "controller/kp_V_per_m", "value": KP}],
                                  "id": "set"}))
        applied = await c.until(lambda: any("applied" in s["message"] for s in c.statuses), 60, "the ack")
        check(applied, "the controller's acknowledgement shown: "
              + "; ".join(s["message"] for s in c.statuses))
        await c.until(lambda: c.values.get("controller/kp_V_per_m") == KP, 30, "parameter value")
        check(c.values.get("controller/kp_V_per_m") == KP, f"parameter value after the ack: "
              f"{c.values.get('controller/kp_V_per_m')} ({KP})")
        rc = await loop.wait()
        check(rc == 0, f"run_loop exit {rc} (0)")

        def settled():
            st = c.bridge_status
            if not st:
                return False
            fwd = {x["channel"]: x["forwarded"] for x in st["channels"]}
            return all(fwd.get(t, 0) == len(c.got.get(t, [])) for t in SUBSCRIBE if t != "pea_live/status") \
                and fwd.get("PEA_SENSOR", 0) > 0 and st["parameter_acks"] >= 1 and \
                any(x["channel"] == "PEA_LOGGER_STATUS" and x["received"] > 0 for x in st["channels"]) and \
                st["utime"] > finished_us
        finished_us = __import__("time").time_ns() // 1000
        check(await c.until(settled, 60, "a status after the run that accounts for every message received"),
              "a bridge status after the run: forwarded = received by the client, per subscribed channel")
        status = c.bridge_status
        print(f"statuses from the bridge: {' | '.join(x['message'] for x in c.statuses)}; subscriptions the "
              f"server did not take at once, sent again: {c.resubscribed}", flush=True)
        advertised = dict(c.channels)
    bridge.send_signal(signal.SIGTERM)
    summary = (await bridge.stdout.read()).decode()
    brc = await bridge.wait()
    check(brc == 0 and "live: PEA_SENSOR: " in summary, f"bridge exits 0 with its summary "
          f"({[ln for ln in summary.splitlines() if 'PEA_SENSOR' in ln]})")

    for topic in ("PEA_SENSOR", "PEA_CONTROLLER_STATUS", "PEA_COMMAND", "PEA_TRUTH", "PEA_LOGGER_STATUS"):
        ch = advertised.get(topic)
        cls = getattr(pea, {"PEA_SENSOR": "sensor_t", "PEA_CONTROLLER_STATUS": "controller_status_t",
                            "PEA_COMMAND": "command_t", "PEA_TRUTH": "plant_truth_t",
                            "PEA_LOGGER_STATUS": "logger_status_t"}[topic])
        ok = ch is not None and ch["schemaEncoding"] == "jsonschema" and ch["encoding"] == "json" \
            and ch["schemaName"] == f"pea.{cls.__name__}" and list(json.loads(ch["schema"])["properties"]) == list(cls.__slots__)
        check(ok, f"{topic} advertised with the JSON Schema of pea.{cls.__name__}")
    with open(os.path.join(ROOT, "config", "foxglove", "layout.json")) as f:
        paths = layout_paths(json.load(f))
    unknown = [p for p in paths if not path_known(p, advertised)]
    check(len(paths) >= 8 and not unknown, f"config/foxglove/layout.json: its {len(paths)} message paths name advertised "
          f"channels and fields of their schemas" + (f"; unknown: {unknown}" if unknown else ""))
    want = logged(log)
    for topic in SUBSCRIBE[:4]:
        msgs = c.got.get(topic, [])
        diffs = []
        for m in msgs:
            ref = want.get((topic, m.get("source_id"), m.get("seq")))
            why = "not in the log" if ref is None else equal(m, ref)
            if why:
                diffs.append(why)
        check(msgs and not diffs, f"{topic}: {len(msgs)} messages received, each equal to the log's "
              f"(same sender and seq), every field" + (f"; {len(diffs)} differ, first: {diffs[0]}" if diffs else ""))
    seqs = [m["seq"] for m in c.got.get("PEA_SENSOR", [])]
    steps = [b - a for a, b in zip(seqs, seqs[1:])]
    counts = {x["channel"]: x for x in status["channels"]}
    sensor = counts.get("PEA_SENSOR", {})
    n_log = sum(1 for (ch, _, _) in want if ch == "PEA_SENSOR")
    # Every 7th message the bridge received: a step of 7, plus what was lost between.
    check(len(seqs) > 10 and min(steps) >= KEEP_SENSOR and sum(s - KEEP_SENSOR for s in steps) <= sensor.get("lost", 0),
          f"PEA_SENSOR decimated to every {KEEP_SENSOR}th received: {steps.count(KEEP_SENSOR)} of {len(steps)} "
          f"steps exactly {KEEP_SENSOR}, the others {KEEP_SENSOR} + messages counted lost")
    span = seqs[-1] - seqs[0] + 1 if seqs else 0
    check(sensor and sensor["received"] == sensor["forwarded"] + sensor["decimated"] + sensor["not_wanted"]
          and span <= sensor["received"] + sensor["lost"] <= n_log and sensor["keep_every"] == KEEP_SENSOR,
          f"status PEA_SENSOR {sensor}: received = forwarded + decimated + not wanted; received + lost between "
          f"the {span} from the first to the last forwarded and the {n_log} in the log")
    reqs = [m for (ch, _, _), m in want.items() if ch == "PEA_PARAM" and not m.is_ack and m.name == "kp_V_per_m"]
    acks = [m for (ch, _, _), m in want.items() if ch == "PEA_PARAM" and m.is_ack and m.name == "kp_V_per_m"]
    check(len(reqs) == 1 and reqs[0].value == KP and reqs[0].auth_epoch != 0 and (reqs[0].mac_0 or reqs[0].mac_1)
          and any(a.request_id == reqs[0].request_id and a.result == 0 for a in acks),
          f"the log: one signed request kp_V_per_m = {KP:g} and the controller's ack, result 0")
    return check.result()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python", required=True)
    ap.add_argument("--tool", required=True, help="tools/live.py")
    ap.add_argument("--run-loop", required=True)
    ap.add_argument("--keygen", required=True)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True, help="LCM multicast port")
    ap.add_argument("--duration-s", type=float, default=4.0)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    args.url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    args.key = os.path.join(args.out, "live.key")
    if os.path.exists(args.key):
        os.remove(args.key)
    subprocess.run([args.keygen, args.key], check=True, stdout=subprocess.DEVNULL)
    return asyncio.run(main_async(args))


if __name__ == "__main__":
    sys.exit(main())
