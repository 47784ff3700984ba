#!/usr/bin/env python3
"""Inputs that used to give a wrong result with exit 0 make tools/run_loop.py fail the
run, saying why in one line (real processes over LCM, lockstep):

  period      plant_sim at 1 ms, the controller at 0.1 ms: the controller's
              period_mismatch ends the run (exit non-zero, the line names both periods)
  reach       a 20-400 um sine on the APA230L (it reaches ~250 um at 150 V): the
              commands sit at u_max_V for far more than a tenth of the run
  remanence   a 0-60 um sine at 3 Hz: below what the APA230L keeps at 0 V after its first
              loading, so the commands sit at u_min_V (0 V) with the position above
              the reference for far more than a tenth of the run
  amplification  the inverse Bouc-Wen feedforward given amplification 1 where the
              plant's is 11.5: 11.5 times the voltage, clamped at 150 V most of the run

Each checks the exit code, the one FAILED line, and, from the log, the share of
commands at the bound counted here (not by the nodes) against the saturation summary.
usage: check_failed_runs.py CASE --build DIR --log LOG --port N"""
import argparse
import configparser
import os
import re
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import loop_log  # noqa: E402

U_MIN_V, U_MAX_V = 0.0, 150.0  # the embedded controller's u_min_V/u_max_V and the APA230L amplifier's


def preset_hysteresis_file(folder):
    """A params file (pea_identify's layout) holding the APA230L preset's Bouc-Wen values."""
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",))
    ini.optionxform = str  # keys keep their case (d_m_per_V)
    ini.read(os.path.join(ROOT, "config", "actuators", "apa230l.ini"))
    path = os.path.join(folder, "bouc_wen.ini")
    with open(path, "w") as f:
        f.write("[hysteresis]\n" + "".join(f"{k} = {v}\n" for k, v in ini["hysteresis"].items()))
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=("period", "reach", "remanence", "amplification"))
    ap.add_argument("--build", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--port", type=int, required=True)
    args = ap.parse_args()
    folder = tempfile.mkdtemp()
    cfg = os.path.join(folder, "case.ini")
    plant_cfgs = []
    if args.case == "period":
        plant_cfgs = [os.path.join(ROOT, "config", "controllers", "plant_1kHz.ini")]
        text = "[run]\nmode = lockstep\n"
    elif args.case == "reach":
        text = "[reference]\nkind = sine\nmin_m = 20e-6\nmax_m = 400e-6\nfrequency_Hz = 1.0\n"
    elif args.case == "remanence":
        text = "[reference]\nkind = sine\nmin_m = 0\nmax_m = 60e-6\nfrequency_Hz = 3.0\n"
    else:
        text = (f"[controller]\nmode = ff\n\n[feedforward]\nmodel = bouc-wen\n"
                f"params_file = {preset_hysteresis_file(folder)}\namplification = 1\n")
    with open(cfg, "w") as f:
        f.write(text)
    cmd = loop_log.run_loop_command(os.path.join(ROOT, "tools", "run_loop.py"), args.build, args.log, args.port,
                                    1.0, [cfg], plant_cfgs)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    print(p.stdout + p.stderr)
    failures = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            failures.append(what)

    lines = [line for line in p.stderr.splitlines() if "FAILED" in line or "nodes failed" in line]
    check(p.returncode != 0, f"run_loop exits non-zero (got {p.returncode})")
    check(len(lines) == 1, f"one line says why ({len(lines)} lines)")
    line = lines[0] if lines else ""
    if args.case == "period":
        check("period_mismatch" in line and "0.001 s" in line and "0.0001 s" in line,
              "it names the period mismatch and both periods")
    else:
        run = loop_log.read(args.log)
        ks = sorted(run.command)
        low = args.case == "remanence"
        bound_V, key = (U_MIN_V, "u_min_V") if low else (U_MAX_V, "u_max_V")
        at = [k for k in ks if run.command[k].enable and
              (run.command[k].voltage_V[0] <= bound_V if low else run.command[k].voltage_V[0] >= bound_V)]
        share = len(at) / len(ks) if ks else 0.0
        print(f"     counted from the log: {len(at)} of {len(ks)} commands at {bound_V} V ({100 * share:.1f} %)")
        check(share > loop_log.SATURATION_FAIL_SHARE, "the run really sat at the bound beyond the share")
        if low:
            above = sum(1 for k in at if k in run.y and k in run.r and run.y[k] > run.r[k])
            check(above >= 0.9 * len(at), f"... with the position above the reference there ({above} of {len(at)}): "
                                          f"below the remanence, not a slow loop")
        m = re.search(r"controller: ([\d.]+) % of the samples clamped at one bound \(([\d,]+) at u_min_V[^,]*, "
                      r"([\d,]+) at u_max_V", line)
        check(bool(m), "the FAILED line gives the controller's clamped share and counts")
        if m:
            said = int(m[2 if low else 3].replace(",", ""))
            check(abs(said - len(at)) <= 1, f"... and its count at {key} ({said}) is the log's ({len(at)})")
        summary = [s for s in p.stdout.splitlines() if s.startswith("run_loop: saturation:")]
        check(len(summary) == 1 and "controller" in summary[0] and "plant_sim" in summary[0],
              "the saturation summary names both nodes")
    print(f"{len(failures)} failed" if failures else "all checks passed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
