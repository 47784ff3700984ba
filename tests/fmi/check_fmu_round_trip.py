#!/usr/bin/env python3
"""Our exported FMU as plant_sim's actuator ([fmu] file): the same loop run twice over
real processes (tools/run_loop.py), on the built-in model and on the FMU ./hil fmu
made of the same preset; every logged sensor sample and command must be equal, sample
by sample, and every sample there. Exit 0 when they are; prints the figures."""
import argparse
import os
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run-loop", required=True)
    ap.add_argument("--build", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--config", action="append", default=[])
    ap.add_argument("--plant-config", required=True)
    ap.add_argument("--fmu-config", required=True, help="an INI with [fmu] file = the preset's FMU")
    ap.add_argument("--duration-s", type=float, required=True)
    ap.add_argument("--url-builtin", required=True)
    ap.add_argument("--url-fmu", required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    sys.path.insert(0, os.path.dirname(os.path.abspath(args.run_loop)))
    import loop_log
    runs = {}
    for name, url, extra in (("builtin", args.url_builtin, []), ("fmu", args.url_fmu, ["--plant-config", args.fmu_config])):
        log = os.path.join(args.out, name + ".lcmlog")
        cmd = [sys.executable, args.run_loop, "--build", args.build, "--log", log, "--duration-s", str(args.duration_s),
               "--lcm-url", url, "--quiet", "--plant-config", args.plant_config] + extra
        for c in args.config:
            cmd += ["--config", c]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            print(f"FAIL: the {name} run exited {p.returncode}: {(p.stdout + p.stderr).strip()[-400:]}")
            return 1
        runs[name] = loop_log.read(log)
    a, b = runs["builtin"], runs["fmu"]
    ok = True
    for field in ("y", "u"):
        ka, kb = sorted(getattr(a, field)), sorted(getattr(b, field))
        worst = max((abs(getattr(a, field)[k] - getattr(b, field)[k]) for k in ka if k in getattr(b, field)),
                    default=float("inf"))
        good = ka == kb and len(ka) >= round(args.duration_s / 1e-4) and worst == 0.0
        ok &= good
        what = "sensor positions" if field == "y" else "commands"
        print(f"{'ok' if good else 'FAIL'}: {len(ka)} / {len(kb)} {what} (built-in / FMU), max difference "
              f"{worst:.3g} (exactly 0)")
    print("all checks passed" if ok else "some checks FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
