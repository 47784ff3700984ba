#!/usr/bin/env python3
"""./hil param: the parameters of the running nodes (controller, plant_sim, daq_bridge),
listed from the nodes themselves (PEA_PARAM_LIST: every key of their INI tables, with
unit, value, range, and whether it is tunable at run time and, if not, why not).

  ./hil param list [NODE...] [--tunable]      every node's parameters (or these nodes')
  ./hil param get NODE NAME                   one, e.g. get controller kp_V_per_m
  ./hil param set NODE NAME VALUE             change one; waits for the node's answer
  ./hil param save FILE [NODE...]             the rig's whole parameter set as an INI
  ./hil param load FILE                       set each tunable one that differs
  ./hil param NODE NAME VALUE                 the same as set (e.g. daq_bridge arm 1)

NAME is an INI key ("kp_V_per_m") or section.key ("reference.min_m") when several
sections of the node have the key. A set is a PEA_PARAM request signed with the rig's
key when a key file is found (--key-file, else $PEA_KEY_FILE, else
~/.config/pea-hil/command.key; --unsigned: none); the node checks it (tunable, range,
limits only tightened while armed or in a run), applies it bumplessly where that
applies, and answers; a refusal prints the node's reason. The saved INI has one
section per node and section.key = value lines, with the unit and the note in a
comment above each; load compares and sets only what differs, and reports the
non-tunable ones that differ (those need a restart with that configuration).

Exit status: 0 done; 1 a set refused, or a load that left differences (refused or
not tunable); 2 bad usage or file; 3 a node did not answer within --timeout-s."""
import argparse
import configparser
import math
import os
import select
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lcm_url  # noqa: E402
import pea_param  # noqa: E402

TUNE = {0: "fixed", 1: "tunable", 2: "tighten"}


class NoAnswer(Exception):
    pass


class Param:
    """One entry of a node's param_list_t."""

    def __init__(self, m, i):
        self.node, self.section, self.name = m.node, m.section[i], m.name[i]
        self.unit, self.text, self.value = m.unit[i], m.text[i], m.value[i]
        self.min, self.max, self.tunable, self.note = m.min[i], m.max[i], m.tunable[i], m.note[i]

    @property
    def full(self):
        return f"{self.section}.{self.name}"

    def range_text(self):
        lo, hi = self.min, self.max
        if (math.isinf(lo) and math.isinf(hi)) or not numeric(self.text):
            return ""
        return f"[{'-inf' if math.isinf(lo) else f'{lo:g}'}, {'inf' if math.isinf(hi) else f'{hi:g}'}]"

    def same(self, text):
        """The saved text equals this value (numbers compared as numbers)."""
        if not math.isnan(self.value):
            try:
                return float(text) == self.value or text.strip().lower() == self.text.lower()
            except ValueError:
                return text.strip().lower() == self.text.lower()
        return text.strip() == self.text


def numeric(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def find(params, name):
    """The entry NAME (section.key, or a key only one section has) names, or a reason."""
    hits = [p for p in params if p.full == name or ("." not in name and p.name == name)]
    if len(hits) == 1:
        return hits[0], None
    if not hits:
        return None, f"no parameter '{name}'"
    return None, f"'{name}' is in sections {', '.join(p.section for p in hits)}: name it section.{name}"


class Client:
    """PEA_PARAM requests and their answers (acks, events, lists) over LCM."""

    def __init__(self, url=None, prefix="PEA_", key=None, timeout_s=2.0):
        import lcm
        import pea
        self.pea, self.key, self.timeout_s, self.prefix = pea, key, timeout_s, prefix
        self.lc = lcm.LCM(url) if url else lcm.LCM()
        self.url = url or "LCM default URL"
        self.ch_param, self.ch_list, self.ch_event = prefix + "PARAM", prefix + "PARAM_LIST", prefix + "EVENT"
        self.lists, self.acks, self.events = {}, {}, []
        self.lc.subscribe(self.ch_param, self._on_param)
        self.lc.subscribe(self.ch_list, self._on_list)
        self.lc.subscribe(self.ch_event, self._on_event)
        self.rid = time.time_ns() // 1000 % (1 << 62)

    def _on_param(self, ch, data):
        m = self.pea.param_t.decode(data)
        if m.is_ack:
            self.acks[(m.target_node, m.request_id)] = m

    def _on_list(self, ch, data):
        m = self.pea.param_list_t.decode(data)
        self.lists[(m.node, m.request_id)] = [Param(m, i) for i in range(m.n)]

    def _on_event(self, ch, data):
        try:
            self.events.append(self.pea.event_t.decode(data))
        except ValueError:
            pass  # another type on the channel: not ours to judge

    def _next_rid(self):
        self.rid += 1
        return self.rid

    def _send(self, target, name, value, rid):
        self.lc.publish(self.ch_param, pea_param.request(self.pea, self.ch_param, target, name, value, rid, self.key))

    def _handle_until(self, done, timeout_s, resend=None, resend_s=0.3):
        end = time.monotonic() + timeout_s
        next_resend = time.monotonic() + resend_s
        while not done():
            now = time.monotonic()
            if now >= end:
                return False
            if resend and now >= next_resend:
                resend()
                next_resend = now + resend_s
            if select.select([self.lc.fileno()], [], [], max(0.0, min(end, next_resend) - now))[0]:
                self.lc.handle()
        return True

    def lists_of(self, nodes=None, wait_s=1.0):
        """{node: [Param]}: the named nodes' lists (NoAnswer naming the silent ones
        after timeout_s), or every node that answers within wait_s."""
        rid = self._next_rid()
        targets = nodes or ["*"]

        def ask():
            for t in targets:
                self._send(t, "", 0.0, rid)

        def got():
            return {n: ps for (n, r), ps in self.lists.items() if r == rid}

        ask()
        if nodes:
            self._handle_until(lambda: all(n in got() for n in nodes), self.timeout_s, ask)
            missing = [n for n in nodes if n not in got()]
            if missing:
                raise NoAnswer(f"no parameter list from {', '.join(missing)} within {self.timeout_s:g} s on "
                               f"{self.ch_list} ({self.url}): is it running on this URL and prefix?")
        else:
            self._handle_until(lambda: False, wait_s, ask)
            if not got():
                raise NoAnswer(f"no node answered on {self.ch_list} within {wait_s:g} s ({self.url}): are the "
                               f"nodes running on this URL and prefix?")
        return dict(sorted(got().items()))

    def set(self, node, name, value):
        """(result, reason): 0 applied, negative refused; the reason from the node's event."""
        rid = self._next_rid()
        self._send(node, name, value, rid)
        if not self._handle_until(lambda: (node, rid) in self.acks, self.timeout_s):
            raise NoAnswer(f"no acknowledgement from {node} within {self.timeout_s:g} s on {self.ch_param} "
                           f"({self.url}). Is it running on this URL and prefix? " +
                           ("A node run with --key-file ignores requests not signed with its key." if self.key
                            else "This request was unsigned: a node run with --key-file ignores it "
                                 "(give --key-file)."))
        tag = f"(request {rid})"

        def reason():
            return next((e.text for e in self.events if e.node == node and tag in e.text), None)

        result = self.acks[(node, rid)].result
        self._handle_until(lambda: reason() is not None, 0.5)  # the event goes out before the ack
        return result, reason() or ("applied" if result == 0 else f"refused with result {result} (see its PEA_EVENT)")


def number(text):
    t = text.strip().lower()
    if t in ("true", "yes", "on"):
        return 1.0
    if t in ("false", "no", "off"):
        return 0.0
    return float(text)


def print_table(params, out=sys.stdout):
    rows = [(p.node, p.full, p.text if len(p.text) <= 40 else p.text[:37] + "...", p.unit, TUNE.get(p.tunable, "?"),
             p.range_text(), p.note) for p in params]
    widths = [max(len(r[i]) for r in rows) for i in range(6)] if rows else [0] * 6
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:6], widths)) + "  " + r[6], file=out)


def cmd_list(cl, args):
    lists = cl.lists_of(args.nodes, args.wait_s)
    for node, params in lists.items():
        shown = [p for p in params if p.tunable or not args.tunable]
        print(f"{node}: {len(params)} parameters, {sum(1 for p in params if p.tunable)} tunable at run time")
        print_table(shown)
    return 0


def cmd_get(cl, args):
    params = cl.lists_of([args.node])[args.node]
    p, why = find(params, args.name)
    if not p:
        print(f"param: {args.node}: {why} (./hil param list {args.node})", file=sys.stderr)
        return 2
    unit = f" {p.unit}" if p.unit else ""
    print(f"{p.node} {p.full} = {p.text}{unit}  ({TUNE.get(p.tunable, '?')}: {p.note})")
    return 0


def cmd_set(cl, args):
    try:
        value = number(args.value)
    except ValueError:
        print(f"param: value '{args.value}' is not a number (or true/false)", file=sys.stderr)
        return 2
    result, reason = cl.set(args.node, args.name, value)
    how = "signed" if cl.key else "unsigned"
    print(f"{args.node}: {reason}, {how}", file=sys.stdout if result == 0 else sys.stderr)
    return 0 if result == 0 else 1


def cmd_save(cl, args):
    lists = cl.lists_of(args.nodes, args.wait_s)
    lines = [f"; pea-hil parameter set of {', '.join(lists)}: ./hil param save, "
             f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}",
             "; one section per node, section.key = value; ./hil param load FILE sets the tunable ones", ""]
    for node, params in lists.items():
        lines.append(f"[{node}]")
        for p in params:
            rng = p.range_text()
            lines.append(f"; {p.unit or '-'}{' ' + rng if rng else ''}, {TUNE.get(p.tunable, '?')}: {p.note}")
            lines.append(f"{p.full} = {p.text}")
        lines.append("")
    with open(args.file, "w") as f:
        f.write("\n".join(lines))
    print(f"saved {sum(len(v) for v in lists.values())} parameters of {len(lists)} nodes "
          f"({', '.join(lists)}) to {args.file}")
    return 0


def read_set(path):
    """{node: [(section.key, text, line)]} of a saved file; ValueError file:line."""
    ini = configparser.ConfigParser(interpolation=None, comment_prefixes=(";", "#"), inline_comment_prefixes=None,
                                    strict=True, empty_lines_in_values=False)
    ini.optionxform = str
    try:
        with open(path) as f:
            text = f.read()
        ini.read_string(text, source=path)
    except configparser.Error as e:
        raise ValueError(str(e).replace("\n", " "))
    lines = text.splitlines()

    def line_of(section, key):
        in_section = False
        for n, line in enumerate(lines, 1):
            s = line.strip()
            if s.startswith("["):
                in_section = s == f"[{section}]"
            elif in_section and s.split("=", 1)[0].strip() == key:
                return n
        return 0
    return {node: [(k, v, line_of(node, k)) for k, v in ini[node].items()] for node in ini.sections()}


def cmd_load(cl, args):
    try:
        wanted = read_set(args.file)
    except (OSError, ValueError) as e:
        print(f"param: {e}", file=sys.stderr)
        return 2
    if not wanted:
        print(f"param: {args.file}: no [node] section", file=sys.stderr)
        return 2
    lists = cl.lists_of(list(wanted))
    applied = unchanged = 0
    left = []
    for node, entries in wanted.items():
        for name, text, line in entries:
            p, why = find(lists[node], name)
            where = f"{args.file}:{line}"
            if not p:
                left.append(f"{where}: {node}: {why}")
                continue
            if p.same(text):
                unchanged += 1
                continue
            if not p.tunable:
                left.append(f"{where}: {node} {p.full} is {p.text} here, {text} in the file: not tunable at run "
                            f"time ({p.note})")
                continue
            try:
                value = number(text)
            except ValueError:
                left.append(f"{where}: {node} {p.full}: '{text}' is not a number")
                continue
            result, reason = cl.set(node, p.full, value)
            if result == 0:
                applied += 1
                print(f"{node}: {p.full} = {text} applied (was {p.text})")
            else:
                left.append(f"{where}: {node}: {reason}")
    for line in left:
        print(line, file=sys.stderr)
    print(f"load {args.file}: {applied} set, {unchanged} already equal, {len(left)} left different")
    return 1 if left else 0


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    commands = ("list", "get", "set", "save", "load")
    valued = ("--key-file", "--lcm-url", "--channel-prefix", "--timeout-s")
    i = 0
    while i < len(argv) and argv[i].startswith("-"):
        i += 2 if argv[i] in valued else 1
    if len(argv) - i >= 3 and argv[i] not in commands:
        argv = argv[:i] + ["set"] + argv[i:]  # the earlier form: ./hil param NODE NAME VALUE
    def common(parser, defaults):
        """The options every command takes, before or after it (after it: only when given)."""
        def d(value):
            return value if defaults else argparse.SUPPRESS
        parser.add_argument("--key-file", default=d(None), help="sign sets with this key (default: $PEA_KEY_FILE, "
                                                                 "then ~/.config/pea-hil/command.key when it exists)")
        parser.add_argument("--unsigned", action="store_true", default=d(False), help="send without a MAC")
        parser.add_argument("--lcm-url", type=lcm_url.argument, default=d(os.environ.get("LCM_DEFAULT_URL")),
                            help="LCM provider (default $LCM_DEFAULT_URL, then LCM's default)")
        parser.add_argument("--channel-prefix", default=d("PEA_"))
        parser.add_argument("--timeout-s", type=float, default=d(2.0), help="wait this long for a named node's answer")

    ap = argparse.ArgumentParser(prog="./hil param", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    common(ap, True)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_parser = sub.add_parser

    def add(name, **kw):
        parser = add_parser(name, **kw)
        common(parser, False)
        return parser
    sub.add_parser = add
    p = sub.add_parser("list", help="every node's parameters (or these nodes')")
    p.add_argument("nodes", nargs="*", metavar="NODE")
    p.add_argument("--tunable", action="store_true", help="only those tunable at run time")
    p.add_argument("--wait-s", type=float, default=1.0, help="without NODE: listen this long for answers")
    p = sub.add_parser("get", help="one parameter")
    p.add_argument("node", metavar="NODE")
    p.add_argument("name", metavar="NAME")
    p = sub.add_parser("set", help="change one parameter, wait for the node's answer")
    p.add_argument("node", metavar="NODE")
    p.add_argument("name", metavar="NAME")
    p.add_argument("value", metavar="VALUE", help="a number, or true/false")
    p = sub.add_parser("save", help="the rig's parameter set to an INI file")
    p.add_argument("file", metavar="FILE")
    p.add_argument("nodes", nargs="*", metavar="NODE")
    p.add_argument("--wait-s", type=float, default=1.0, help="without NODE: listen this long for answers")
    p = sub.add_parser("load", help="set what differs from an INI file of param save")
    p.add_argument("file", metavar="FILE")
    args = ap.parse_args(argv)
    if args.key_file and args.unsigned:
        ap.error("--key-file and --unsigned exclude each other")
    key_file = None if args.unsigned else (args.key_file or pea_param.default_key_file())
    try:
        key = pea_param.load_key(key_file) if key_file else None
    except (OSError, ValueError) as e:
        print(f"param: {e}", file=sys.stderr)
        return 2
    cl = Client(args.lcm_url, args.channel_prefix, key, args.timeout_s)
    try:
        return {"list": cmd_list, "get": cmd_get, "set": cmd_set, "save": cmd_save, "load": cmd_load}[args.command](
            cl, args)
    except NoAnswer as e:
        print(f"param: {e}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
