#!/usr/bin/env python3
"""N actuator and sensor channels end to end in lockstep (plant_sim [plant] channels,
the controller's [controller] channels and channel_time_offset_s, the logger, the
Python EventLog of tools/loop_log.py):

- two runs of the N-channel experiment give identical payloads on the loop channels
  (check_determinism.payloads: SENSOR, COMMAND, REFERENCE, TRUTH byte for byte but for
  seq and run_nonce, CONTROLLER_STATUS but for seq and step_time_us)
- every sample, command, reference, truth and status carries N values (sensor_t and
  command_t in their fixed arrays of 8, the slots from N on 0; the others in arrays of
  N), and the Run of loop_log reads N of them (ys, us, rs, n_positions, n_voltages)
- channel 0 of the N-channel run is the single-channel run of the same experiment,
  bit for bit (its positions and commands): channels are independent copies, and
  channel 0 is what the single-channel default computes
- reference channel i is the demo's sine shifted by i channel_time_offset_s, from its
  closed form r(t) = 20 um + 100 um (1 - cos(2 pi 1 Hz t)) here; each channel tracks
  it, max |e| after --settle-s below --max-error-um
- the run is judged complete (loop_log.judge: no failure)
- pea_metrics --sensor-channel i gives channel i's RMSE and max |e| as numpy does from
  the decoded log; ./hil export's CSV holds every channel; plot_run.py draws the run
- a controller of one channel on a plant of N fails the run with channels_mismatch

usage: check_channels.py --build B --out DIR --ports P1 P2 P3 P4 [--channels N]"""
import argparse
import math
import os
import subprocess
import sys

import lcm

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools"))
import loop_log  # noqa: E402
from check_determinism import payloads  # noqa: E402

MAX_CHANNELS = 8  # PEA_CHANNELS_MAX, the .lcm arrays' size


def reference_m(t_s):
    """The demo's reference (controller default, seed 000): a 1 Hz sine from 20 to 220 um."""
    return 20e-6 + 100e-6 * (1.0 - math.cos(2.0 * math.pi * 1.0 * t_s))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--ports", type=int, nargs=4, required=True)
    ap.add_argument("--channels", type=int, default=3)
    ap.add_argument("--offset-s", type=float, default=0.25, help="[controller] channel_time_offset_s")
    ap.add_argument("--duration-s", type=float, default=2.0)
    ap.add_argument("--settle-s", type=float, default=1.0)
    ap.add_argument("--max-error-um", type=float, default=1.0)
    args = ap.parse_args()
    n = args.channels
    run_loop = os.path.join(HERE, "..", "..", "tools", "run_loop.py")
    ini = os.path.join(args.out, f"channels_{n}.ini")
    with open(ini, "w") as f:
        f.write(f"[plant]\nchannels = {n}\n\n[controller]\nchannels = {n}\nchannel_time_offset_s = {args.offset_s!r}\n")
    plant_only = os.path.join(args.out, f"plant_channels_{n}.ini")
    with open(plant_only, "w") as f:
        f.write(f"[plant]\nchannels = {n}\n")
    check = loop_log.Checks()

    def run(name, port, configs=(), plant_configs=()):
        log = os.path.join(args.out, f"channels-{name}.lcmlog")
        cmd = loop_log.run_loop_command(run_loop, args.build, log, port, args.duration_s, configs, plant_configs)
        return subprocess.run(cmd).returncode, log

    rc1, single = run("single", args.ports[0])
    rca, log_a = run(f"{n}-a", args.ports[1], [ini])
    rcb, log_b = run(f"{n}-b", args.ports[2], [ini])
    check(rc1 == 0 and rca == 0 and rcb == 0, f"run_loop exit codes: single {rc1}, {n} channels {rca} and {rcb}")

    a, bad_a = payloads(log_a, "PEA_")
    b, bad_b = payloads(log_b, "PEA_")
    check(not bad_a and not bad_b, f"re-sent samples equal their first copy ({bad_a[:3]} {bad_b[:3]})")
    for name in ("SENSOR", "COMMAND", "REFERENCE", "TRUTH", "CONTROLLER_STATUS"):
        check(len(a[name]) > 0 and a[name] == b[name],
              f"{n} channels, {name}: the two runs identical ({len(a[name])} vs {len(b[name])} samples)")

    import pea
    counts = {"SENSOR": (pea.sensor_t, {"position_m": "n_positions"}),
              "COMMAND": (pea.command_t, {"voltage_V": "n_voltages"}),
              "REFERENCE": (pea.reference_t, {"position_m": "n_positions", "velocity_m_per_s": "n_positions"}),
              "TRUTH": (pea.plant_truth_t, {"amplifier_V": "n_voltages", "stack_m": "n_voltages",
                                            "hysteresis_m": "n_voltages", "position_m": "n_positions"}),
              "CONTROLLER_STATUS": (pea.controller_status_t, {"u_V": "n_voltages", "u_ff_V": "n_voltages",
                                                              "u_fb_V": "n_voltages", "error_m": "n_positions"})}
    decoded = {name: [] for name in counts}
    for ev in lcm.EventLog(log_a, "r"):
        name = ev.channel[4:]
        if name in counts:
            decoded[name].append(counts[name][0].decode(ev.data))
    for name, (_, fields) in counts.items():
        msgs = decoded[name]
        size = MAX_CHANNELS if name in ("SENSOR", "COMMAND") else n
        wrong = [m.sample_index for m in msgs
                 if any(getattr(m, c) != n or len(getattr(m, f)) != size or any(getattr(m, f)[n:])
                        for f, c in fields.items())]
        check(msgs and not wrong, f"{name}: all {len(msgs)} messages carry {n} channels in arrays of {size}"
              f"{f', the slots from {n} on 0' if size > n else ''} (wrong: {wrong[:3]})")

    run_n = loop_log.read(log_a)
    run_1 = loop_log.read(single)
    check(run_n.n_positions == n and run_n.n_voltages == n and run_1.n_positions == 1 and run_1.n_voltages == 1,
          f"EventLog: n_positions, n_voltages {run_n.n_positions}, {run_n.n_voltages} (single {run_1.n_positions}, "
          f"{run_1.n_voltages})")
    sensors = {m.sample_index: m for m in decoded["SENSOR"]}
    check(all(run_n.ys[k] == tuple(m.position_m[:n]) and run_n.y[k] == m.position_m[0] for k, m in sensors.items()),
          f"EventLog: ys[k] the {n} positions of every sample, y[k] channel 0's")
    check(all(len(run_n.us[k]) == n and len(run_n.rs[k]) == n for k in run_n.us),
          f"EventLog: us[k], rs[k] {n} values each")

    ks = run_1.common("y", "u")
    same_y = [k for k in ks if k in run_n.y and run_n.y[k] == run_1.y[k]]
    same_u = [k for k in ks if k in run_n.u and run_n.u[k] == run_1.u[k]]
    check(len(ks) > 0 and len(same_y) == len(ks) and len(same_u) == len(ks),
          f"channel 0 = the single-channel run bit for bit: {len(same_y)} positions, {len(same_u)} commands of "
          f"{len(ks)} samples")

    for i in range(n):
        ref_err = max(abs(run_n.rs[k][i] - reference_m(run_n.t[k] + i * args.offset_s)) for k in run_n.rs)
        check(ref_err <= 1e-15, f"reference channel {i}: the sine {i} x {args.offset_s} s ahead, "
              f"max deviation {ref_err:.2g} m <= 1e-15 m")
        judged = [k for k in run_n.common("ys", "rs") if run_n.t[k] >= args.settle_s]
        max_e_um = max(abs(run_n.rs[k][i] - run_n.ys[k][i]) for k in judged) * 1e6
        check(judged and max_e_um <= args.max_error_um,
              f"channel {i}: max |e| {max_e_um:.4f} um <= {args.max_error_um} um after {args.settle_s} s "
              f"({len(judged)} samples)")
    if n > 1:
        spread_um = max(abs(run_n.ys[k][1] - run_n.ys[k][0]) for k in run_n.ys) * 1e6
        check(spread_um > 100.0, f"channels move apart as their references do: max |y1 - y0| {spread_um:.1f} um > 100 um")
    v = loop_log.judge(run_n)
    check(not v.failures, f"judged complete ({v.failures[:2]})")

    import json
    import numpy as np
    refs = {m.sample_index: m for m in decoded["REFERENCE"]}
    paired = sorted(k for k in sensors if k in refs)
    for i in range(n):
        e = np.array([refs[k].position_m[i] - sensors[k].position_m[i] for k in paired])
        out = subprocess.run([os.path.join(args.build, "controller", "pea_metrics"), "--json", "--sensor-channel",
                              str(i), log_a], capture_output=True, text=True)
        got = json.loads(out.stdout) if out.returncode == 0 else {}
        rmse, max_e = float(np.sqrt(np.mean(e * e))), float(np.max(np.abs(e)))
        check(out.returncode == 0 and got.get("samples") == len(paired)
              and abs(got["rmse_m"] - rmse) <= 1e-8 * rmse and abs(got["max_abs_error_m"] - max_e) <= 1e-8 * max_e,
              f"pea_metrics --sensor-channel {i}: RMSE {got.get('rmse_m', float('nan')) * 1e6:.6f} um, max |e| "
              f"{got.get('max_abs_error_m', float('nan')) * 1e6:.6f} um = numpy's {rmse * 1e6:.6f}, {max_e * 1e6:.6f} um "
              f"(exit {out.returncode})")
    tools = os.path.join(HERE, "..", "..", "tools")
    csv_dir = os.path.join(args.out, f"channels-{n}-csv")
    out = subprocess.run([sys.executable, os.path.join(tools, "export_log.py"), log_a, "--format", "csv", "-o", csv_dir],
                         capture_output=True, text=True)
    import csv
    rows = list(csv.DictReader(open(os.path.join(csv_dir, "PEA_SENSOR.csv")))) if out.returncode == 0 else []
    exported = {int(r["sample_index"]): json.loads(r["position_m"]) for r in rows}
    check(out.returncode == 0 and len(exported) == len(sensors)
          and all(exported[k] == list(m.position_m) for k, m in sensors.items()),
          f"export CSV: {len(exported)} PEA_SENSOR rows, every channel's position as logged (exit {out.returncode})")
    png = os.path.join(args.out, f"channels-{n}.png")
    if os.path.exists(png):
        os.remove(png)
    out = subprocess.run([sys.executable, os.path.join(tools, "plot_run.py"), log_a, "-o", png],
                         capture_output=True, text=True)
    check(out.returncode == 0 and os.path.getsize(png) > 10000 if os.path.exists(png) else False,
          f"plot_run.py: exit {out.returncode}, {png} written {out.stderr.strip()[-200:]}")

    rcm, log_m = run("mismatch", args.ports[3], (), [plant_only])
    codes = [e.code for e in loop_log.read(log_m, channels=("EVENT",)).events if e.severity >= 3]
    check(rcm != 0 and "channels_mismatch" in codes,
          f"controller of 1 channel, plant of {n}: run_loop exit {rcm} (non-zero), fatal events {codes}")
    print("1 passed, 0 failed" if check.ok else "0 passed, 1 failed")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
