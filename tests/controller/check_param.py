#!/usr/bin/env python3
"""Run-time gain change over PEA_PARAM during a closed loop (tools/run_loop.py):
at simulated t = --at-s a tool publishes param_t {target_node controller, kp_V_per_m
doubled}, and one with an unknown name. Then, from the log (stock lcm.EventLog):

- each request is acknowledged (is_ack, same request_id): result 0 and < 0;
- a param_applied and a param_refused event were logged;
- bumpless: around the change the command's second difference (the loop is smooth:
  a 1 Hz sine at 10 kHz) stays within 2x its largest value over the 50 samples before,
  while a kp step without rescaling would add a jump (kp_new - kp_old) e(k) that the
  test requires to be at least 10x larger than that bound (so it can fail);
- tracking stays within --max-error-um after --settle-s.

With --key-file the loop runs keyed (the controller signs its commands and takes
only signed requests): an unsigned request (kp x 100, request 40) sent first must be
neither applied nor answered, and logged as a param_rejected event; the two requests
above are signed by tools/pea_param.py (the tool users run)."""
import argparse
import os
import subprocess
import sys
import threading
import time

import lcm
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402
import pea_param  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    loop_log.add_run_arguments(ap, duration_default=2.0)
    ap.add_argument("--at-s", type=float, default=1.2)
    ap.add_argument("--kp", type=float, default=6.6e4)
    ap.add_argument("--settle-s", type=float, default=1.0)
    ap.add_argument("--max-error-um", type=float, required=True)
    ap.add_argument("--key-file", help="run keyed; requests signed with this key")
    args = ap.parse_args()
    if args.no_run:
        ap.error("--no-run: the requests are sent during the run, so this check always closes the loop")
    import pea
    url = f"udpm://239.255.76.67:{args.port}?ttl=0"
    key = pea_param.load_key(args.key_file) if args.key_file else None
    lc = lcm.LCM(url)
    sent = {"done": False}

    def on_status(channel, data):
        m = pea.controller_status_t.decode(data)
        if not sent["done"] and m.sample_index * 1e-4 >= args.at_s:
            sent["done"] = True
            if key:  # forged: unsigned, an absurd gain
                lc.publish("PEA_PARAM", pea_param.request(pea, "PEA_PARAM", "controller", "kp_V_per_m",
                                                          100 * args.kp, 40))
            epoch = time.time_ns() // 1000
            for seq, (rid, name, value) in enumerate(((41, "kp_V_per_m", args.kp), (42, "no_such_gain", 1.0))):
                lc.publish("PEA_PARAM", pea_param.request(pea, "PEA_PARAM", "controller", name, value, rid,
                                                          key, epoch_us=epoch, seq=seq))

    lc.subscribe("PEA_CONTROLLER_STATUS", on_status)
    stop = threading.Event()

    def pump():
        while not stop.is_set():
            lc.handle_timeout(50)

    th = threading.Thread(target=pump, daemon=True)
    th.start()
    rc = subprocess.run(loop_log.run_loop_command(args.run_loop, args.build, args.log, args.port, args.duration_s,
                                                  args.config, args.plant_config,
                                                  extra=["--key-file", args.key_file] if key else [])).returncode
    stop.set()
    th.join(2)
    check = loop_log.Checks()
    check(rc == 0 and sent["done"], f"run completed, requests sent: {sent['done']}")
    run = loop_log.read(args.log)
    acks, events, u, r, y, t = run.acks, run.events, run.u, run.r, run.y, run.t
    first_ack_sample = next((e.sample_index for e in events if e.code == "param_applied"), None)

    check(41 in acks and acks[41].result == 0 and acks[41].name == "kp_V_per_m", "kp change acknowledged, result 0")
    check(42 in acks and acks[42].result < 0, "unknown parameter acknowledged with a negative result")
    codes = [e.code for e in events]
    check("param_applied" in codes and "param_refused" in codes, "param_applied and param_refused events logged")
    if key:
        check(40 not in acks, "the unsigned request was not answered")
        check("param_rejected" in codes, "a param_rejected event logged")
        check(codes.count("param_applied") == 1, "only the signed kp change was applied")
    if first_ack_sample is not None and first_ack_sample > 60:
        k0 = first_ack_sample
        d2u = np.abs(np.diff([u[k] for k in range(k0 - 50, k0 + 10)], 2))
        before, around = float(np.max(d2u[:44])), float(np.max(d2u[44:]))
        jump = (args.kp - 3.3e4) * abs(r[k0] - y[k0])
        check(jump >= 10.0 * 2.0 * before, f"an unscaled kp step would jump {jump:.3g} V, >= 10 x the bound")
        check(around <= 2.0 * before, f"bumpless: |d2u| around the change {around:.3g} V <= 2 x {before:.3g} V")
    else:
        check(False, "the change was applied during the run")
    e = [abs(r[k] - y[k]) * 1e6 for k in r if k in y and t[k] >= args.settle_s]
    check(max(e) <= args.max_error_um, f"tracking after the change: max |e| {max(e):.4f} <= {args.max_error_um} um")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
