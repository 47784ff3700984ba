#!/usr/bin/env python3
"""fmpy's simulate_fmu (validate=True) on the exported FMU: the preset's keys are
parameters with their INI values as start values (read here with configparser) and
their units, and a parameter set through FMI acts: the output is AF x, so doubling
amplification doubles position_m sample by sample while stack_m stays as it was.
The input is a command sequence of steps and a sine. Exit 0 when all holds."""
import argparse
import configparser
import sys

import fmpy
import numpy as np

# FMU parameter -> (INI section, key) of the preset.
KEYS = {"amplifier_bandwidth_Hz": ("amplifier", "bandwidth_Hz"), "amplifier_max_V": ("amplifier", "max_V"),
        "hysteresis_d_m_per_V": ("hysteresis", "d_m_per_V"), "hysteresis_alpha": ("hysteresis", "alpha"),
        "mass_kg": ("dynamics", "mass_kg"), "stiffness_N_per_m": ("dynamics", "stiffness_N_per_m"),
        "amplification": ("dynamics", "amplification"), "sample_period_s": ("plant", "sample_period_s")}
UNITS = {"mass_kg": "kg", "stiffness_N_per_m": "N/m", "hysteresis_d_m_per_V": "m/V", "u_V": "V",
         "position_m": "m", "sample_period_s": "s"}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmu", required=True)
    ap.add_argument("--preset", required=True, help="the actuator INI the FMU was built from")
    a = ap.parse_args()
    ini = configparser.ConfigParser(inline_comment_prefixes=(";", "#"))
    ini.read(a.preset)
    md = fmpy.read_model_description(a.fmu, validate=True)
    var = {v.name: v for v in md.modelVariables}
    failed = False
    for name, (sec, key) in KEYS.items():
        want = float(ini[sec][key])
        got = float(var[name].start)
        ok = var[name].causality == "parameter" and got == want
        failed |= not ok
        print(f"{'ok' if ok else 'FAIL'}: parameter {name} start {got!r} (preset [{sec}] {key} = {want!r})")
    for name, unit in UNITS.items():
        ok = var[name].unit == unit
        failed |= not ok
        print(f"{'ok' if ok else 'FAIL'}: {name} unit {var[name].unit!r} (want {unit!r})")

    T = float(md.defaultExperiment.stepSize)
    stop = 0.2
    t = np.arange(0.0, stop + T / 2, T)
    u = np.where(t < 0.05, 30.0, np.where(t < 0.1, 90.0, 60.0 + 40.0 * np.sin(2 * np.pi * 20.0 * (t - 0.1))))
    sig = np.array(list(zip(t, u)), dtype=[("time", float), ("u_V", float)])
    out = ["position_m", "stack_m"]
    af = float(var["amplification"].start)
    runs = [fmpy.simulate_fmu(a.fmu, validate=True, step_size=T, output_interval=T, stop_time=stop, input=sig, output=out,
                              start_values=s) for s in ({}, {"amplification": 2 * af})]
    base, doubled = runs
    ok = len(base) == len(t) and np.all(np.isfinite(base["position_m"])) and np.ptp(base["position_m"]) > 1e-6
    failed |= not ok
    print(f"{'ok' if ok else 'FAIL'}: simulate_fmu: {len(base)} samples, position span "
          f"{np.ptp(base['position_m']) * 1e6:.2f} um")
    dev_x = np.max(np.abs(doubled["stack_m"] - base["stack_m"]))
    dev_y = np.max(np.abs(doubled["position_m"] - 2 * base["position_m"]))
    ok = dev_x == 0.0 and dev_y <= 1e-18
    failed |= not ok
    print(f"{'ok' if ok else 'FAIL'}: amplification x2 through FMI: stack_m unchanged (max dev {dev_x:.3g} m), "
          f"position_m doubled (max dev {dev_y:.3g} m)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
