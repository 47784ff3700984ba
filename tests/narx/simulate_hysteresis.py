#!/usr/bin/env python3
"""Simulated training data for the NARX tests, independent of plant_sim: a KPZ101-like
first-order amplifier (1 kHz, seed 004 (docs/papers.md)) driving a static Bouc-Wen stack with the
PK4FYC2 preset's numbers (config/actuators/pk4fyc2.ini; the stack's 34 kHz resonance
is far above the 1 kHz sample rate, so the stack is taken as static), excited by seed
004's 150 V, 10 s-period triangle, plus (--steps-V) a random piecewise-constant
perturbation: a slow triangle alone shows the network only u(k) ~ u(k-1), so an MPC
asking "what if u jumps" would get an extrapolation. Integrated with RK4 at 20
substeps per sample (the amplifier's time constant is 0.16 ms: 20 substeps resolve it).
Writes the CSV of tools/identify_from_log.py --csv-only: rows (t(k+1), u(k), y(k+1)).

  Bouc-Wen (seed 000's form, n = 1): y = d v - h, h' = alpha d v' - beta |v'| h - gamma v' |h|
  amplifier: v' = 2 pi f_a (u - v)"""
import argparse
import math

import numpy as np

D_M_PER_V = 2.6600e-7      # pk4fyc2.ini
ALPHA = 0.42618            # pk4fyc2.ini
BETA_PER_V = 0.040486      # pk4fyc2.ini
GAMMA_PER_V = 0.040486     # pk4fyc2.ini
AMPLIFIER_HZ = 1000.0      # seed 004: KPZ101 bandwidth


def triangle(t, period_s, amplitude_V):
    p = (t / period_s) % 1.0
    return amplitude_V * (2 * p if p < 0.5 else 2 - 2 * p)


def simulate(duration_s, Ts, period_s, amplitude_V, steps_V=0.0, step_hold_s=0.05, seed=1, substeps=20):
    n = int(round(duration_s / Ts))
    wa = 2 * math.pi * AMPLIFIER_HZ

    def f(s, u):
        v, h = s
        dv = wa * (u - v)
        dh = ALPHA * D_M_PER_V * dv - BETA_PER_V * abs(dv) * h - GAMMA_PER_V * dv * abs(h)
        return np.array([dv, dh])

    s = np.zeros(2)
    dt = Ts / substeps
    u = np.array([triangle(k * Ts, period_s, amplitude_V) for k in range(n)])
    if steps_V > 0:
        # levels held for 1 .. 2 step_hold_s / Ts samples (uniform): consecutive moves
        # too, as an MPC makes them
        rng = np.random.default_rng(seed)
        hold = max(1, int(round(step_hold_s / Ts)))
        pert = np.zeros(n)
        k = 0
        while k < n:
            length = int(rng.integers(1, 2 * hold + 1))
            pert[k:k + length] = rng.uniform(-steps_V, steps_V)
            k += length
        u = np.clip(u + pert, 0.0, amplitude_V)
    y = np.zeros(n + 1)
    for k in range(n):
        for _ in range(substeps):
            k1 = f(s, u[k]); k2 = f(s + dt / 2 * k1, u[k]); k3 = f(s + dt / 2 * k2, u[k]); k4 = f(s + dt * k3, u[k])
            s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        y[k + 1] = D_M_PER_V * s[0] - s[1]
    return u, y


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--duration-s", type=float, default=20.0, help="seed 004: 20 s")
    ap.add_argument("--sample-period-s", type=float, default=1e-3, help="seed 004: 1 kHz")
    ap.add_argument("--period-s", type=float, default=10.0, help="seed 004: 10 s")
    ap.add_argument("--amplitude-V", type=float, default=150.0, help="seed 004: 150 V")
    ap.add_argument("--steps-V", type=float, default=0.0, help="random steps of +-this added (default none)")
    ap.add_argument("--step-hold-s", type=float, default=0.05, help="random levels held 1 sample .. twice this (uniform; default 0.05)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    u, y = simulate(a.duration_s, a.sample_period_s, a.period_s, a.amplitude_V, a.steps_V, a.step_hold_s, a.seed)
    with open(a.output, "w") as f:
        f.write("# tests/narx/simulate_hysteresis.py: u = command(k), y = sensor(k+1)\nt_s,u_V,y_m\n")
        for k in range(len(u)):
            f.write(f"{(k + 1) * a.sample_period_s:.9g},{u[k]:.17g},{y[k + 1]:.17g}\n")


if __name__ == "__main__":
    main()
