#!/usr/bin/env python3
"""Bouc-Wen of any exponent (issue 23.3): for n = 1, 2, 3, plant_sim simulates a
truth (seed 000's APA230L with that n and a loop of seed 000's height: beta + gamma
chosen so (alpha d h_s^(n-1) / (beta + gamma))^(1/n) = alpha d / (beta_0 + gamma_0) of
Table 1, a negative gamma for n = 2), a real logged run (tools/run_loop.py: logger,
controller, plant_sim over LCM) drives it open loop with seed 000's 0-150 V sine, and
`./hil identify --model bouc-wen --exponent n` fits it from the log. The fit must
recover d, alpha and the exponent terms' coefficients as the equation uses them,
beta / h_s^(n-1) and gamma / h_s^(n-1) (the fit picks its own h_s), and the loop bound,
each to its tolerance, and converge (BOBYQA's own stop, not the evaluation limit).
The truths' numbers are computed here from Table 1, not taken from the code."""
import argparse
import configparser
import os
import re
import subprocess
import sys
import time

D, ALPHA, BETA0, GAMMA0 = 1.4310e-7, 0.2220, 0.0150, 0.0045   # seed 000, Table 1 (docs/papers.md)
AF = 11.5                                                      # config/actuators/apa230l.ini
H_S = 1e-6
BOUND = ALPHA * D / (BETA0 + GAMMA0)                           # the n = 1 loop bound, 1.63 um


def truth(n, gamma_share):
    """beta, gamma [1/V] at h_s = 1 um with the n = 1 bound: beta + gamma = alpha d h_s^(n-1) / bound^n."""
    s = ALPHA * D * H_S ** (n - 1) / BOUND ** n
    return {"d_m_per_V": D, "alpha": ALPHA, "beta_per_V": s * (1 - gamma_share), "gamma_per_V": s * gamma_share,
            "n": n, "h_scale_m": H_S}


CASES = {1: truth(1, GAMMA0 / (BETA0 + GAMMA0)), 2: truth(2, -0.25), 3: truth(3, 0.2)}
# Tolerances near what the fits reach on this noise-free run (measured: d 0.00 %, alpha
# <= 0.10 %, beta <= 0.12 %, gamma <= 0.62 %, the bound <= 0.02 %); the exponent terms'
# coefficients as beta / h_s^(n-1).
TOL = {"d_m_per_V": 0.001, "alpha": 0.01, "beta": 0.01, "gamma": 0.03, "bound": 0.005}


def bound_m(p):
    n = p["n"]
    return (p["alpha"] * p["d_m_per_V"] * p["h_scale_m"] ** (n - 1) / (p["beta_per_V"] + p["gamma_per_V"])) ** (1 / n)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--python", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    tools, here = os.path.join(args.source, "tools"), os.path.dirname(os.path.abspath(__file__))
    failures = 0
    for n, p in CASES.items():
        plant_ini = os.path.join(args.out, f"truth_n{n}.ini")
        with open(plant_ini, "w") as f:
            f.write("[hysteresis]\n" + "".join(f"{k} = {v!r}\n" for k, v in p.items()))
        log = os.path.join(args.out, f"exponent_n{n}.lcmlog")
        run = subprocess.run([args.python, os.path.join(tools, "run_loop.py"), "--build", args.build, "--log", log,
                              "--config", os.path.join(here, "exponent_run.ini"), "--plant-config",
                              os.path.join(args.source, "config", "actuators", "apa230l.ini"), "--plant-config",
                              plant_ini, "--lcm-url", args.lcm_url, "--quiet", "--saturation-fail-share", "1"],
                             capture_output=True, text=True)
        if run.returncode != 0:
            print(f"FAIL n = {n}: run_loop exit {run.returncode}: {(run.stdout + run.stderr).strip()[-300:]}")
            failures += 1
            continue
        ini = os.path.join(args.out, f"identified_n{n}.ini")
        t0 = time.monotonic()
        fit = subprocess.run([args.python, os.path.join(tools, "identify_from_log.py"), "--identify",
                              os.path.join(args.build, "hysteresis", "pea_identify"), "--log", log, "--model",
                              "bouc-wen", "--out", ini, "--decimate", "10", "--", "--amplification", str(AF),
                              "--exponent", str(n)], capture_output=True, text=True)
        took_s = time.monotonic() - t0
        # NLopt's status: 1-4 a stop of its own (tolerances reached), 5 the evaluation limit.
        evals = re.search(r"objective evaluations: (\d+) \(optimizer status (-?\d+)\)", fit.stdout + fit.stderr)
        if fit.returncode != 0 or not os.path.exists(ini):
            print(f"FAIL n = {n}: identify exit {fit.returncode}: {(fit.stdout + fit.stderr).strip()[-300:]}")
            failures += 1
            continue
        cfg = configparser.ConfigParser(inline_comment_prefixes=(";", "#"))
        cfg.read(ini)
        got = {k: float(cfg["hysteresis"][k]) for k in p}
        if got["n"] != n:
            print(f"FAIL n = {n}: the INI says n = {got['n']}")
            failures += 1
            continue
        scale = lambda q: q["h_scale_m"] ** (n - 1)
        pairs = {"d_m_per_V": (got["d_m_per_V"], p["d_m_per_V"]), "alpha": (got["alpha"], p["alpha"]),
                 "beta": (got["beta_per_V"] / scale(got), p["beta_per_V"] / scale(p)),
                 "gamma": (got["gamma_per_V"] / scale(got), p["gamma_per_V"] / scale(p)),
                 "bound": (bound_m(got), bound_m(p))}
        for key, (g, w) in pairs.items():
            ok = abs(g - w) <= TOL[key] * abs(w)
            failures += not ok
            print(f"{'ok  ' if ok else 'FAIL'} n = {n} {key}: identified {g:.6g}, simulated {w:.6g} "
                  f"({100 * (g - w) / w:+.2f} %, tolerance {100 * TOL[key]:g} %)")
        converged = evals is not None and 1 <= int(evals.group(2)) <= 4
        failures += not converged
        print(f"{'ok  ' if converged else 'FAIL'} n = {n}: converged, "
              f"{evals.group(1) + ' evaluations, status ' + evals.group(2) if evals else 'no report'} "
              f"({took_s:.1f} s; h_scale_m {got['h_scale_m']:.4g} m)")
    print("1 passed, 0 failed" if not failures else f"0 passed, 1 failed ({failures} checks)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
