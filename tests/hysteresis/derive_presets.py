#!/usr/bin/env python3
"""Derives the Bouc-Wen numbers of config/actuators/p611_1s.ini and pk4fyc2.ini from
what the seed papers (and the stated assumptions) give, with an RK4 integration of the
seed-000 (docs/papers.md) rate form written here; with --check, also asserts the INI files hold them.

  P-611.1S-like stage (seed 001 gives no stage data): 0-100 V, 100 um travel. Loop
  shape of seed 000's APA230L moved to 100 V: same alpha, beta * U and gamma * U
  (U = voltage range), so the same relative hysteresis; d so that the first loading
  reaches 100 um at 100 V (AF = 1: the stage output itself).
  PK4FYC2 (seed 004): 38.5 um at 150 V, hysteresis up to 15 %, and after the first
  cycle the output never returns below ~1.4 um (remanence at 0 V). An n = 1 Bouc-Wen
  loop cannot have both 1.4 um remanence and 15 % width: its remanence per percent of
  loop width is at least ~0.18 um here (smallest near gamma = beta). The remanence is
  kept, because seed 004's references start at 1.4 um, and the width is set to half
  of seed 004's "up to 15 %": 7.5 %. With gamma = beta, alpha and beta solve these
  two; d then gives 38.5 um at 150 V on the first loading.

usage: derive_presets.py [--check p611_1s.ini pk4fyc2.ini]
"""
import configparser
import sys

import numpy as np

SUBSTEPS = 20


def rate(p, du, h):
    d, alpha, beta, gamma = p
    return alpha * d * du - beta * abs(du) * h - gamma * du * abs(h)


def simulate(p, u):
    """h along the input samples u (RK4, u linear between samples), starting at h = 0."""
    h, out = 0.0, np.empty(len(u))
    out[0] = 0.0
    for i in range(1, len(u)):
        du, dt = u[i] - u[i - 1], 1.0 / SUBSTEPS
        for _ in range(SUBSTEPS):
            k1 = rate(p, du, h)
            k2 = rate(p, du, h + 0.5 * dt * k1)
            k3 = rate(p, du, h + 0.5 * dt * k2)
            k4 = rate(p, du, h + dt * k3)
            h += dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[i] = h
    return out


def cycles(u_max, n=2, step=0.5):
    up = np.arange(0.0, u_max + step / 2, step)
    one = np.concatenate([up, up[-2::-1]])
    return np.concatenate([one] + [one[1:]] * (n - 1)), len(up)


def features(p, u_max):
    """First-loading output at u_max, remanence at 0 V after the first cycle, and the
    steady (second-cycle) loop width as a fraction of the output range. AF = 1."""
    u, m = cycles(u_max)
    y = p[0] * u - simulate(p, u)
    first_top = y[m - 1]
    remanence = y[2 * m - 2]
    second = y[2 * m - 2:]
    up, down = second[:m], second[m - 1:][::-1]
    width = np.max(down - up) / (np.max(second) - np.min(second))
    return first_top, remanence, width


def scale_d(p, u_max, travel_m):
    """y is linear in d for fixed alpha, beta, gamma: rescale d to hit the travel."""
    top = features(p, u_max)[0]
    return (p[0] * travel_m / top,) + tuple(p[1:])


def p611():
    alpha, beta_u, gamma_u, u_max = 0.2220, 0.0150 * 150, 0.0045 * 150, 100.0  # seed 000 shape
    p = scale_d((1e-6, alpha, beta_u / u_max, gamma_u / u_max), u_max, 100e-6)
    return p, features(p, u_max)


def pk4fyc2():
    u_max, travel, remanence_target, width_target = 150.0, 38.5e-6, 1.4e-6, 0.075

    def residual(x):  # x = (alpha, beta), gamma = beta
        p = scale_d((2.6e-7, x[0], x[1], x[1]), u_max, travel)
        _, rem, width = features(p, u_max)
        return np.array([rem / remanence_target - 1.0, width / width_target - 1.0]), p

    x = np.array([0.33, 0.03])
    for _ in range(20):  # Newton, finite-difference Jacobian
        r, p = residual(x)
        if np.max(np.abs(r)) < 1e-9:
            break
        jac = np.column_stack([(residual(x + dx)[0] - r) / dx[j]
                               for j, dx in enumerate(np.diag(1e-4 * x))])
        x = x - np.linalg.solve(jac, r)
    return p, features(p, u_max)


def check(path, p):
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",))
    ini.read(path)
    ok = True
    for key, want in zip(("d_m_per_V", "alpha", "beta_per_V", "gamma_per_V"), p):
        got = ini.getfloat("hysteresis", key)
        good = abs(got / want - 1.0) < 1e-3
        ok &= good
        print(f"{'ok  ' if good else 'FAIL'} {path} {key} = {got:.6g} (derived {want:.6g})")
    return ok


def main():
    results = {"p611_1s": p611(), "pk4fyc2": pk4fyc2()}
    for name, (p, (top, rem, width)) in results.items():
        print(f"{name}: d {p[0]:.5g} m/V alpha {p[1]:.5g} beta {p[2]:.5g} 1/V gamma {p[3]:.5g} 1/V; "
              f"first loading {top * 1e6:.4g} um, remanence {rem * 1e6:.4g} um, loop width {width * 100:.3g} %")
    if len(sys.argv) > 1 and sys.argv[1] == "--check":
        ok = all(check(path, results["p611_1s" if "p611" in path else "pk4fyc2"][0]) for path in sys.argv[2:])
        return 0 if ok else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
