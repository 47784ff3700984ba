#!/usr/bin/env python3
"""./hil param (tools/param_registry.py) against a running controller and plant_sim
(real processes, real LCM multicast, both keyed; the plant in real time at 1 kHz so the
controller is in a run):

- each node's PEA_PARAM_LIST (decoded here) holds every key of the INI the nodes were
  started with, at the INI's value; `list` prints them with unit and tunability;
- set then get: the new value, acknowledged (exit 0);
- refused sets exit 1 with the node's reason: out of range, a limit loosened during a
  run, a non-tunable key (both nodes), an unknown name; a tightening is applied;
- an unsigned set to a keyed node gets no answer (exit 3, says why);
- save, change two values, load: the saved values come back (a second save equals the
  first); a file whose non-tunable value differs: exit 1, reported with file:line."""
import argparse
import configparser
import os
import re
import select
import signal
import subprocess
import sys
import tempfile
import time

import lcm

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "logger"))
from logger_testlib import Checks  # noqa: E402

INI = """\
; the nodes of check_param_registry.py: one file for both
[controller]
mode = ff+fb
sample_period_s = 1e-3
kp_V_per_m = 1.5e4
ki_V_per_m_s = 2.3e8
u_min_V = 0
u_max_V = 150
sensor_timeout_periods = 100000
[feedforward]
model = linear
gain_m_per_V = 1.5333333333e-6
[reference]
kind = sine
min_m = 2e-5
max_m = 1.2e-4
frequency_Hz = 2
[plant]
sample_period_s = 1e-3
[amplifier]
bandwidth_Hz = 2000
[run]
mode = realtime
duration_s = 600
"""


def ini_values():
    """{(node, section.key): text} of INI, read here with configparser."""
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",), interpolation=None)
    ini.optionxform = str
    ini.read_string(INI)
    plant_sections = {"plant", "amplifier", "run"}
    return {("plant_sim" if s in plant_sections else "controller", f"{s}.{k}"): v
            for s in ini.sections() for k, v in ini[s].items()}


def lists_on_wire(url, nodes, timeout_s=10.0):
    """The param_list_t each node publishes, heard here (a list request of our own)."""
    import pea
    lc = lcm.LCM(url)
    got = {}

    def on_list(ch, data):
        m = pea.param_list_t.decode(data)
        got[m.node] = {f"{m.section[i]}.{m.name[i]}": (m.text[i], m.value[i], m.tunable[i]) for i in range(m.n)}
    lc.subscribe("PEA_PARAM_LIST", on_list)
    req = pea.param_t()
    req.target_node, req.name, req.request_id = "*", "", 7
    end = time.monotonic() + timeout_s
    while not all(n in got for n in nodes) and time.monotonic() < end:
        lc.publish("PEA_PARAM", req.encode())
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline and select.select([lc.fileno()], [], [], 0.05)[0]:
            lc.handle()
    return got


def same(a, b):
    try:
        return abs(float(a) - float(b)) <= 1e-12 * max(abs(float(a)), abs(float(b)))
    except ValueError:
        return a.strip() == b.strip()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--python", required=True)
    ap.add_argument("--tool", required=True, help="tools/param_registry.py")
    ap.add_argument("--keygen", required=True)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    key = os.path.join(args.out, "param.key")
    if os.path.exists(key):
        os.remove(key)
    subprocess.run([args.keygen, key], check=True, stdout=subprocess.DEVNULL)
    cfg = os.path.join(args.out, "rig.ini")
    with open(cfg, "w") as f:
        f.write(INI)
    check = Checks()
    common = ["--lcm-url", url]
    nodes = [subprocess.Popen([os.path.join(args.build, "controller", "controller"), "--config", cfg,
                               "--key-file", key] + common, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE),
             subprocess.Popen([os.path.join(args.build, "plant_sim", "plant_sim"), "--config", cfg,
                               "--key-file", key] + common, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)]

    def tool(*argv, keyed=True, timeout_s=4.0):
        extra = ["--key-file", key] if keyed else ["--unsigned"]
        p = subprocess.run([args.python, args.tool, "--lcm-url", url, "--timeout-s", str(timeout_s)] + extra +
                           list(argv), capture_output=True, text=True, timeout=120)
        return p.returncode, p.stdout + p.stderr

    try:
        # The lists as published, against the INI read here.
        wire = lists_on_wire(url, ["controller", "plant_sim"])
        check(set(wire) == {"controller", "plant_sim"}, f"both nodes publish PEA_PARAM_LIST: {sorted(wire)}")
        want = ini_values()
        bad = [(n, k, v, wire.get(n, {}).get(k)) for (n, k), v in want.items()
               if k not in wire.get(n, {}) or not same(wire[n][k][0], v)]
        check(not bad, f"every one of the {len(want)} INI keys is listed at the INI's value" +
              (f"; differ: {bad}" if bad else ""))
        check(len(wire.get("controller", {})) > 30 and len(wire.get("plant_sim", {})) > 30,
              f"the lists hold every key of the tables, not only the INI's: controller "
              f"{len(wire.get('controller', {}))}, plant_sim {len(wire.get('plant_sim', {}))}")
        tunable = sorted(k for k, v in wire.get("controller", {}).items() if v[2])
        check({"controller.kp_V_per_m", "controller.ki_V_per_m_s", "feedforward.gain_m_per_V", "reference.min_m",
               "reference.max_m", "controller.u_max_V"} <= set(tunable) and "controller.mode" not in tunable,
              f"controller tunables: {tunable}")
        check(not any(v[2] for v in wire.get("plant_sim", {}).values()), "plant_sim: nothing tunable")

        rc, out = tool("list", "controller", "plant_sim")
        rows = [r"^controller\s+controller\.kp_V_per_m\s+15000\s+V/m\s+tunable\s",
                r"^controller\s+controller\.ki_V_per_m_s\s+230000000\s+V/\(m s\)\s+tunable\s",
                r"^controller\s+controller\.u_max_V\s+150\s+V\s+tighten\s",
                r"^controller\s+controller\.mode\s+ff\+fb\s+fixed\s+the law's parts",
                r"^plant_sim\s+run\.duration_s\s+600\s+s\s+fixed\s",
                r"^plant_sim\s+amplifier\.bandwidth_Hz\s+2000\s+Hz\s+fixed\s"]
        missing = [r for r in rows if not re.search(r, out, re.M)]
        check(rc == 0 and not missing, f"list exits 0 ({rc}) with unit, value and tunability per row"
              + (f"; no row like {missing}\n{out[:3000]}" if missing else ""))

        # Set, then get.
        rc, out = tool("set", "controller", "kp_V_per_m", "2.5e4")
        check(rc == 0 and "kp_V_per_m = 25000 applied" in out, f"set kp_V_per_m 2.5e4: exit {rc}: {out.strip()}")
        rc, out = tool("get", "controller", "kp_V_per_m")
        check(rc == 0 and "controller.kp_V_per_m = 25000 V/m" in out, f"get after set: exit {rc}: {out.strip()}")
        # The earlier form (NODE NAME VALUE), options after it.
        p = subprocess.run([args.python, args.tool, "controller", "ki_V_per_m_s", "2.4e8", "--lcm-url", url,
                            "--key-file", key], capture_output=True, text=True, timeout=120)
        check(p.returncode == 0 and "ki_V_per_m_s = 240000000 applied" in p.stdout,
              f"./hil param NODE NAME VALUE --options still sets: exit {p.returncode}: {(p.stdout + p.stderr).strip()}")
        rc, out = tool("set", "controller", "gain_m_per_V", "1.6e-6")
        check(rc == 0 and "applied" in out, f"feedforward gain tunable in ff+fb: exit {rc}: {out.strip()}")
        rc, out = tool("set", "controller", "reference.max_m", "1.4e-4")
        check(rc == 0 and "applied" in out, f"reference amplitude tunable: exit {rc}: {out.strip()}")
        rc, out = tool("set", "controller", "u_max_V", "140")
        check(rc == 0 and "applied" in out, f"a limit tightened during the run: exit {rc}: {out.strip()}")

        # Refusals: exit 1 and the node's reason.
        for argv, reason in [
                (("controller", "kp_V_per_m", "-1"), "out of range: must be in [0, 1e+10] V/m"),
                (("controller", "u_max_V", "145"), "would loosen the limit (now 140) while armed"),
                (("controller", "u_min_V", "-1"), "would loosen the limit (now 0) while armed"),
                (("controller", "mode", "1"), "not tunable at run time: the law's parts"),
                (("controller", "reference.frequency_Hz", "3"), "would jump its phase"),
                (("plant_sim", "duration_s", "1"), "not tunable at run time"),
                (("controller", "no_such_key", "1"), "has no parameter 'no_such_key'")]:
            rc, out = tool("set", *argv)
            check(rc == 1 and reason in out, f"set {' '.join(argv)} refused: exit {rc}, says '{reason}': "
                                            f"{out.strip()}")
        rc, out = tool("get", "controller", "u_max_V")
        check(rc == 0 and "= 140 V" in out, f"a refused set changed nothing: {out.strip()}")
        rc, out = tool("set", "controller", "kp_V_per_m", "3e4", keyed=False, timeout_s=1.0)
        check(rc == 3 and "unsigned" in out, f"an unsigned set to a keyed node: no answer, exit {rc}: {out.strip()}")
        rc, out = tool("get", "controller", "kp_V_per_m")
        check(rc == 0 and "= 25000 V/m" in out, f"the unsigned set was not applied: {out.strip()}")

        # Save, change, load.
        saved, again = os.path.join(args.out, "saved.ini"), os.path.join(args.out, "again.ini")
        rc, out = tool("save", saved, "controller", "plant_sim")
        check(rc == 0 and os.path.exists(saved), f"save: exit {rc}: {out.strip()}")
        for argv in (("kp_V_per_m", "3.5e4"), ("reference.min_m", "3e-5"), ("u_max_V", "130")):
            tool("set", "controller", *argv)
        rc, out = tool("load", saved)
        check(rc == 1 and "kp_V_per_m = 25000 applied" in out and "reference.min_m = 2.0000000000000002e-05 applied"
              in out and "would loosen the limit (now 130)" in out,
              f"load while running: the gains and the reference back, the looser u_max_V refused (exit {rc}): "
              f"{out.strip()}")
        rc, out = tool("get", "controller", "kp_V_per_m")
        check(rc == 0 and "= 25000 V/m" in out, f"get after load: {out.strip()}")
        tool("set", "controller", "u_max_V", "140")  # refused as well (loosening): the file now differs in it
        rc, out = tool("save", again, "controller", "plant_sim")
        body = [open(p).read().split("\n", 1)[1] for p in (saved, again)]
        diff = [a for a, b in zip(body[0].splitlines(), body[1].splitlines()) if a != b]
        check(rc == 0 and diff == ["controller.u_max_V = 140"] and body[1].count("u_max_V = 130") == 1,
              f"save after load equals the first save but for the refused loosening: {diff}")
        with tempfile.NamedTemporaryFile("w", suffix=".ini", dir=args.out, delete=False) as f:
            f.write("[plant_sim]\n; duration differs, kp is equal\nrun.duration_s = 5\n[controller]\n"
                    "controller.kp_V_per_m = 25000\n")
        rc, out = tool("load", f.name)
        check(rc == 1 and f"{f.name}:3: plant_sim run.duration_s is 600 here, 5 in the file: not tunable" in out
              and "0 set, 1 already equal, 1 left different" in out,
              f"a non-tunable difference is reported with file:line, exit {rc}: {out.strip()}")
        rc, out = tool("--help")
        check(rc == 0 and all(w in out for w in ("list", "get", "set", "save", "load", "Exit status")),
              f"--help names the commands and exit codes ({rc})")
        rc, out = tool("get", "nobody", "x", timeout_s=0.5)
        check(rc == 3 and "no parameter list from nobody" in out, f"a node that is not there: exit {rc}: "
                                                                  f"{out.strip()}")
    finally:
        for p in nodes:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in nodes:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    alive = [p.args[0] for p in nodes if p.returncode not in (0, 1)]
    check(not alive, f"the nodes ended on SIGTERM: {[p.returncode for p in nodes]}"
          + "".join(f"\n{p.stderr.read().decode()[-800:]}" for p in nodes if p.returncode not in (0, 1)))
    return check.result()


if __name__ == "__main__":
    sys.exit(main())
