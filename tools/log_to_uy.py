#!/usr/bin/env python3
"""Writes the (u, y) pairs of a logged run as CSV for pea_identify: u = the command
answering sample k (held over [k, k+1]), y = the sensor sample k + 1 it produced.
Decimated, because identification wants samples slow against the resonance."""
import argparse
import sys

import lcm


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("log")
    ap.add_argument("-o", "--output", required=True, help="CSV to write: t_s,u_V,y_m")
    ap.add_argument("--prefix", default="PEA_")
    ap.add_argument("--decimate", type=int, default=10, help="keep every Nth sample (default 10)")
    ap.add_argument("--from-s", type=float, default=0.0, help="skip samples before this time")
    args = ap.parse_args()
    import pea
    u, y, t = {}, {}, {}
    for ev in lcm.EventLog(args.log, "r"):
        if ev.channel == args.prefix + "COMMAND":
            m = pea.command_t.decode(ev.data)
            u.setdefault(m.sample_index, m.voltage_V if m.enable else None)
        elif ev.channel == args.prefix + "SENSOR":
            m = pea.sensor_t.decode(ev.data)
            y[m.sample_index], t[m.sample_index] = m.position_m, m.t_s
    ks = [k for k in sorted(u) if u[k] is not None and k + 1 in y and t[k + 1] >= args.from_s]
    ks = ks[::max(1, args.decimate)]
    if len(ks) < 10:
        print(f"log_to_uy: only {len(ks)} (command, sensor) pairs in {args.log}", file=sys.stderr)
        return 1
    with open(args.output, "w") as f:
        f.write(f"# from {args.log}: u = command(k), y = sensor(k+1)\nt_s,u_V,y_m\n")
        for k in ks:
            f.write(f"{t[k + 1]:.9g},{u[k]:.17g},{y[k + 1]:.17g}\n")
    print(f"log_to_uy: {len(ks)} samples -> {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
