#!/usr/bin/env python3
"""pea_identify end to end: a CSV of (u, y) simulated here (an independent RK4 of the
seed-000 (docs/papers.md) Bouc-Wen rate form, with parameters that are not a preset, 1 nm noise), the
tool's INI output checked against the true parameters (5 % each), then bad input
files, each of which must give a clear error and a nonzero exit, and no INI.

usage: test_pea_identify.py PATH/TO/pea_identify WORK_DIR
"""
import configparser
import math
import os
import subprocess
import sys

import numpy as np

TRUTH = dict(d_m_per_V=1.6e-7, alpha=0.25, beta_per_V=0.018, gamma_per_V=0.005)
AF = 5.0
NOISE_M = 1e-9


def bouc_wen_rate(du, h):
    """Seed 000: h' = alpha d u' - beta |u'| h - gamma u' |h| (n = 1)."""
    t = TRUTH
    return t["alpha"] * t["d_m_per_V"] * du - t["beta_per_V"] * abs(du) * h - t["gamma_per_V"] * du * abs(h)


def simulate(u, substeps=40):
    h, out = 0.0, []
    for i, ui in enumerate(u):
        if i:
            du, dt = ui - u[i - 1], 1.0 / substeps
            for _ in range(substeps):
                k1 = bouc_wen_rate(du, h)
                k2 = bouc_wen_rate(du, h + 0.5 * dt * k1)
                k3 = bouc_wen_rate(du, h + 0.5 * dt * k2)
                k4 = bouc_wen_rate(du, h + dt * k3)
                h += dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(AF * (TRUTH["d_m_per_V"] * ui - h))
    return np.array(out)


def write_csv(path, rows, header="t_s,u_V,y_m"):
    with open(path, "w") as f:
        f.write("# made by test_pea_identify.py\n" + header + "\n")
        for r in rows:
            f.write(",".join(str(v) for v in r) + "\n")


def run(tool, *args):
    return subprocess.run([tool, *args], capture_output=True, text=True, timeout=60)


def main():
    tool, work = sys.argv[1], sys.argv[2]
    os.makedirs(work, exist_ok=True)
    failures = []

    def check(cond, what):
        print(("ok   " if cond else "FAIL ") + what)
        if not cond:
            failures.append(what)

    # 0-150 V, 1 Hz sine, two periods at 1 kHz (seed 000's identification input).
    t = np.arange(2000) / 1000.0
    u = 75.0 * (1.0 - np.cos(2.0 * math.pi * t))
    rng = np.random.default_rng(3)
    y = simulate(u) + NOISE_M * rng.standard_normal(len(u))
    good = os.path.join(work, "good.csv")
    write_csv(good, zip(t, u, y))
    out = os.path.join(work, "params.ini")
    if os.path.exists(out):
        os.remove(out)
    r = run(tool, "--model", "bouc-wen", "--csv", good, "--out", out, "--amplification", str(AF))
    check(r.returncode == 0, f"bouc-wen fit exits 0 (stderr: {r.stderr.strip()[-200:]})")
    check("RMSE" in r.stdout and "bounds hit: 0" in r.stdout, "fit report on stdout")
    check("evaluations" in r.stderr, "progress on stderr")
    ini = configparser.ConfigParser()
    ini.read(out)
    check(ini.get("hysteresis", "model", fallback="") == "bouc-wen", "INI [hysteresis] model = bouc-wen")
    for key, true in TRUTH.items():
        got = ini.getfloat("hysteresis", key, fallback=float("nan"))
        check(abs(got / true - 1.0) < 0.05, f"{key} = {got:.6g} within 5 % of {true:.6g}")
    check(abs(ini.getfloat("hysteresis", "n", fallback=0.0) - 1.0) < 1e-12, "n = 1 written")
    check(ini.getfloat("hysteresis", "amplification", fallback=0.0) == AF,
          f"the assumed amplification {AF} written (the controller checks its own against it)")

    # The PI path writes its lists.
    out_pi = os.path.join(work, "pi.ini")
    r = run(tool, "--model", "pi", "--plays", "6", "--csv", good, "--out", out_pi)
    ini = configparser.ConfigParser()
    ini.read(out_pi)
    weights = ini.get("pi", "play_weight_m_per_V", fallback="").split(",")
    check(r.returncode == 0 and len(weights) == 6, "pi fit writes 6 weights")

    # Bad inputs: (name, file content, extra args, expected exit, message fragment).
    rows = "\n".join(f"{a},{b},{c}" for a, b, c in zip(t, u, y))
    cases = [
        ("missing column", "t_s,volts,y_m\n" + rows, [], 2, "no column named 'u_V'"),
        ("NaN sample", "t_s,u_V,y_m\n0,0,0\n0.001,nan,0\n" + rows, [], 2, "not a finite number"),
        ("empty file", "", [], 2, "empty file"),
        ("truncated row", "t_s,u_V,y_m\n" + rows + "\n2.0,3.0", [], 2, "truncated"),
        ("too few samples", "t_s,u_V,y_m\n0,0,0\n0.001,1,1e-7\n", [], 1, "too few samples"),
        ("constant input", "t_s,u_V,y_m\n" + "\n".join(f"{i},5,{i}e-9" for i in range(100)), [], 1,
         "does not excite"),
        ("unknown model", "t_s,u_V,y_m\n" + rows, ["--model", "preisach"], 2, "unknown model"),
    ]
    for name, content, extra, code, fragment in cases:
        path = os.path.join(work, name.replace(" ", "_") + ".csv")
        with open(path, "w") as f:
            f.write(content)
        bad_out = os.path.join(work, "bad.ini")
        if os.path.exists(bad_out):
            os.remove(bad_out)
        args = ["--model", "bouc-wen", "--csv", path, "--out", bad_out] + extra
        r = run(tool, *args)
        check(r.returncode == code and fragment in r.stderr and not os.path.exists(bad_out),
              f"{name}: exit {r.returncode} (want {code}), stderr '{r.stderr.strip()}'")
    r = run(tool, "--help")
    check(r.returncode == 0 and "FORMAT" in r.stdout, "--help documents the CSV format")

    print(f"{len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
