#!/usr/bin/env python3
"""`./hil report --actuator FILE --only seed000` on an actuator that is no preset (issue
23.4), judged from the run's own logs, not from tools/report.py's scaling:
- the identification run drove FILE's amplifier range (seed 000's 0-150 V program on a
  0-100 V amplifier: 0 .. 100 V);
- the FF+PI reference lies in what FILE reaches: above the remanence this script reads
  off the identification log (the displacement where the voltage is back at its minimum
  after the first loading) and below the largest displacement of that log;
- the loop tracked it: max |e| under --max-error-percent of its span, commands at a bound
  in under 1 % of the samples (a loop clamped beyond its share is a failed run);
- the Markdown's seed 000 table names FILE and the span its log shows (to 0.5 %), and
  does not print the preset's explanations as if they were FILE's.
Usage: check_actuator.py REPORT_OUT ACTUATOR.ini --max-error-percent P"""
import argparse
import configparser
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
import loop_log  # noqa: E402


def series(path):
    run = loop_log.read(path)
    ks = run.common("y", "r", "u")
    return (np.array([run.t[k] for k in ks]), np.array([run.r[k] for k in ks]), np.array([run.y[k] for k in ks]),
            np.array([run.u[k] for k in ks]))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out")
    ap.add_argument("actuator")
    ap.add_argument("--max-error-percent", type=float, required=True)
    a = ap.parse_args()
    check = loop_log.Checks()
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",))
    cp.read(a.actuator)
    lo_V, hi_V = float(cp["amplifier"]["min_V"]), float(cp["amplifier"]["max_V"])
    name = os.path.splitext(os.path.basename(a.actuator))[0]
    logs = os.path.join(a.out, "logs")

    t, _, y, u = series(os.path.join(logs, "seed000_identification.lcmlog"))
    check(lo_V - 1e-6 <= u.min() and u.max() <= hi_V + 1e-6 and u.max() >= hi_V - 0.01 * (hi_V - lo_V),
          f"identification on {name}: u in {u.min():.3f} .. {u.max():.3f} V, its amplifier {lo_V:g} .. {hi_V:g} V")
    loaded = np.argmax(u >= u.max() - 1e-9)
    back = np.nonzero((np.arange(len(u)) > loaded) & (u <= lo_V + 0.005 * (hi_V - lo_V)))[0]
    check(len(back) > 0, f"the identification voltage returns to its minimum after the first loading ({len(back)} samples)")
    remanence_m = float(np.min(y[back])) if len(back) else float("nan")
    reach_m = float(np.max(y))

    t, r, y, u = series(os.path.join(logs, "seed000_ff_pi.lcmlog"))
    sel = t >= 1.0 - 1e-9  # seed000_ff_pi.ini: metrics_from_s = 1
    r, y, u = r[sel], y[sel], u[sel]
    check(r.min() > remanence_m and r.max() <= reach_m,
          f"FF+PI reference {r.min() * 1e6:.3f} .. {r.max() * 1e6:.3f} um within what {name} reaches: above "
          f"its remanence {remanence_m * 1e6:.3f} um, below {reach_m * 1e6:.3f} um")
    span = r.max() - r.min()
    err = float(np.max(np.abs(r - y)))
    check(err <= a.max_error_percent / 100 * span,
          f"FF+PI max |e| {err * 1e6:.4f} um = {100 * err / span:.3f} % of the {span * 1e6:.2f} um span "
          f"(<= {a.max_error_percent:g} %)")
    at_bound = float(np.mean((u <= lo_V + 1e-9) | (u >= hi_V - 1e-9)))
    check(at_bound < 0.01, f"FF+PI commands at a bound: {100 * at_bound:.2f} % of samples (< 1 %)")

    md = open(os.path.join(a.out, "README.md")).read()
    m = re.search(rf"Seed 000 - {re.escape(name)}, .*?1 Hz sine of ([0-9.]+) um", md)
    check(m is not None and abs(float(m.group(1)) - span * 1e6) <= 0.005 * span * 1e6,
          f"the seed 000 table names {name} and the span run ({m.group(1) if m else 'no such title'} um, "
          f"log {span * 1e6:.2f} um)")
    check(f"## On {name}" in md, f"README.md says how the experiments were moved onto {name}")
    check("the simulated plant is seed 000's Table 1" not in md,
          "the preset's explanation of its worse numbers is not printed for another actuator")
    print("all checks passed" if check.ok else "some checks FAILED")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
