#!/usr/bin/env python3
"""The linear MPC's weights and bounds tuned while it runs (./hil param against a real
controller, plant_sim in real time at 1 kHz and the logger, tools/run_loop.py over
udpm): seed 004's MPC on the ARX model identified from a logged run.

- move_weight 0 -> --move-weight mid-run: applied (ack result 0); the moves it now
  penalises make the loop lag: the RMS tracking error over the reference period after
  the acknowledgement exceeds --move-ratio times the period's before;
- move_weight back to 0 after a period; then input_max (the driver's 10 V, 150 V at
  the stack) loosened to 12 V: refused (a run only tightens); lowered to 8 V: applied,
  and the commands logged after its acknowledgement reach 8 V x driver_gain 15 = 120 V
  and never exceed it, where before they exceeded 125 V;
- prediction_horizon: refused (fixed, with the reason);
- the run completes (run_loop's verdict: no control lost).
Exit 0 when all hold; prints each figure."""
import argparse
import os
import subprocess
import sys
import time

import lcm


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--python", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--build", required=True)
    ap.add_argument("--model-config", required=True, help="INI with [mpc] model_file = the identified ARX")
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--move-weight", type=float, required=True)
    ap.add_argument("--move-ratio", type=float, required=True, help="RMS error after / before must exceed this")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    tools = os.path.join(args.source, "tools")
    cfg = os.path.join(args.source, "config", "controllers")
    rt = os.path.join(args.out, "realtime.ini")
    with open(rt, "w") as f:
        f.write("[run]\nmode = realtime\nduration_s = 12\n[controller]\nsensor_timeout_periods = 2000\n")
    log = os.path.join(args.out, "mpc_tuning.lcmlog")
    loop = subprocess.Popen([args.python, os.path.join(tools, "run_loop.py"), "--build", args.build, "--log", log,
                             "--config", os.path.join(cfg, "seed004_mpc.ini"), "--config", args.model_config,
                             "--config", rt, "--plant-config", os.path.join(cfg, "plant_1kHz.ini"),
                             "--lcm-url", args.lcm_url, "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sys.path.insert(0, tools)
    import loop_log
    check = loop_log.Checks()

    def tool(*argv):
        p = subprocess.run([args.python, os.path.join(tools, "param_registry.py"), "--lcm-url", args.lcm_url,
                            "--unsigned", "--timeout-s", "5", *argv], capture_output=True, text=True, timeout=60)
        return p.returncode, (p.stdout + p.stderr).strip()

    # Wait for the run: the controller's status on the wire, then a reference period.
    lc = lcm.LCM(args.lcm_url)
    seen = []
    lc.subscribe("PEA_CONTROLLER_STATUS", lambda ch, data: seen.append(1))
    deadline = time.monotonic() + 120
    while len(seen) < 3000 and time.monotonic() < deadline and loop.poll() is None:
        lc.handle_timeout(100)
    check(len(seen) >= 3000, f"the MPC loop runs: {len(seen)} controller statuses heard")
    rc, out = tool("set", "controller", "move_weight", str(args.move_weight))
    check(rc == 0 and "applied" in out, f"set move_weight {args.move_weight:g}: exit {rc}: {out}")
    n0 = len(seen)
    while len(seen) < n0 + 1500 and time.monotonic() < deadline and loop.poll() is None:
        lc.handle_timeout(100)
    rc, out = tool("set", "controller", "move_weight", "0")
    check(rc == 0 and "applied" in out, f"set move_weight 0: exit {rc}: {out}")
    n0 = len(seen)
    while len(seen) < n0 + 1000 and time.monotonic() < deadline and loop.poll() is None:
        lc.handle_timeout(100)
    rc, out = tool("set", "controller", "input_max", "12")
    check(rc == 1 and "would loosen the limit" in out, f"input_max 10 -> 12 V in a run refused: exit {rc}: {out}")
    rc, out = tool("set", "controller", "input_max", "8")
    check(rc == 0 and "applied" in out, f"input_max 10 -> 8 V applied: exit {rc}: {out}")
    rc, out = tool("set", "controller", "prediction_horizon", "7")
    check(rc == 1 and "condensed and factored at start" in out, f"prediction_horizon refused: exit {rc}: {out}")
    try:
        loop_out, _ = loop.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        loop.kill()
        loop_out, _ = loop.communicate()
    check(loop.returncode == 0, f"run_loop: exit {loop.returncode} {loop_out.strip()[-300:] if loop.returncode else ''}")
    if not os.path.exists(log):
        print("some checks FAILED")
        return 1

    import pea
    # In arrival order at the logger: the commands, and where each acknowledgement fell.
    u, index, acks = [], [], {}
    for ev in lcm.EventLog(log, "r"):
        if ev.channel == "PEA_COMMAND":
            m = pea.command_t.decode(ev.data)
            u.append(m.voltage_V[0])
            index.append(m.sample_index)
        elif ev.channel == "PEA_PARAM":
            m = pea.param_t.decode(ev.data)
            if m.is_ack and m.result == 0:
                acks.setdefault((m.name, m.value), len(u))
    i_move, i_max = acks.get(("move_weight", args.move_weight)), acks.get(("input_max", 8.0))
    check(i_move is not None and i_max is not None and i_move < i_max,
          f"both acknowledgements in the log (after commands {i_move} and {i_max} of {len(u)})")
    if i_move is None or i_max is None:
        print("some checks FAILED")
        return 1
    lr = loop_log.read(log)
    period = 1000  # 1 Hz reference at 1 kHz

    def rms_error(first, last):
        e = [lr.y[k] - lr.r[k] for k in range(first, last) if k in lr.y and k in lr.r]
        return (sum(x * x for x in e) / len(e)) ** 0.5 if len(e) > period // 2 else float("nan")
    k_move = index[i_move - 1] + 1
    before, after = rms_error(k_move - period, k_move), rms_error(k_move, k_move + period)
    check(after > args.move_ratio * before, f"RMS error over a period: {before * 1e6:.3f} um before move_weight "
          f"{args.move_weight:g}, {after * 1e6:.3f} um after (ratio {after / before:.2f} > {args.move_ratio:g})")
    peak_before, peak_after = max(u[:i_max]), max(u[i_max:]) if u[i_max:] else float("nan")
    check(peak_before > 125.0 and 120.0 - 1e-6 <= peak_after <= 120.0 + 1e-9 and len(u) - i_max > period,
          f"commands peak at {peak_before:.2f} V before input_max 8 V, {peak_after:.6f} V in the "
          f"{len(u) - i_max} after (<= 8 V x 15 = 120 V)")
    print("all checks passed" if check.ok else "some checks FAILED")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
