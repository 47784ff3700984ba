#!/usr/bin/env python3
"""Writes a swept-sine (chirp) reference as the controller's CSV reference
([reference] kind = csv, csv_path = FILE): rows t_s, r_m of
    r(t) = mid + amp sin(phi(t)) * w(t),   mid = (min + max) / 2, amp = (max - min) / 2,
with phi(t) = 2 pi integral of f, f sweeping from f0 to f1 over the duration,
logarithmically (default) or linearly (scipy.signal.chirp), and w(t) a 10-period
fade-in at f0 so the reference starts at mid at rest. Feed the logged run to
./hil frf LOG for the frequency response.

  tools/chirp.py --out out/chirp.csv --f0-Hz 1 --f1-Hz 500 --duration-s 20 \\
      --min-m 100e-6 --max-m 120e-6 --rate-Hz 10000
  then an experiment with [reference] kind = csv, csv_path = out/chirp.csv"""
import argparse
import sys

import numpy as np


def chirp(t_s, f0_Hz, f1_Hz, duration_s, method="logarithmic"):
    """sin(phi(t)) of the sweep, with the fade-in window (no jump at t = 0)."""
    from scipy.signal import chirp as scipy_chirp
    x = scipy_chirp(t_s, f0=f0_Hz, t1=duration_s, f1=f1_Hz, method=method, phi=-90)
    fade_s = min(10.0 / f0_Hz, duration_s / 4)
    return x * np.clip(t_s / fade_s, 0.0, 1.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--f0-Hz", type=float, required=True)
    ap.add_argument("--f1-Hz", type=float, required=True)
    ap.add_argument("--duration-s", type=float, required=True)
    ap.add_argument("--min-m", type=float, required=True)
    ap.add_argument("--max-m", type=float, required=True)
    ap.add_argument("--rate-Hz", type=float, default=10000.0, help="rows per second (default 10000)")
    ap.add_argument("--linear", action="store_true", help="a linear sweep (default logarithmic)")
    args = ap.parse_args(argv)
    if not (0 < args.f0_Hz < args.f1_Hz <= args.rate_Hz / 2) or args.duration_s <= 0 or args.max_m <= args.min_m:
        ap.error("needs 0 < f0 < f1 <= rate/2, duration > 0, max > min")
    t = np.arange(0.0, args.duration_s, 1.0 / args.rate_Hz)
    x = chirp(t, args.f0_Hz, args.f1_Hz, args.duration_s, "linear" if args.linear else "logarithmic")
    r = (args.min_m + args.max_m) / 2 + (args.max_m - args.min_m) / 2 * x
    np.savetxt(args.out, np.column_stack([t, r]), delimiter=",", header="t_s,r_m", comments="", fmt="%.9g")
    print(f"chirp: {args.out}: {len(t)} rows, {args.f0_Hz:g} to {args.f1_Hz:g} Hz in {args.duration_s:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
