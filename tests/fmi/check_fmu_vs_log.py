#!/usr/bin/env python3
"""The exported FMU against plant_sim: fmpy validates the FMU, then steps it (its own
FMI 2.0 loader, FMU2Slave) with the commands of a logged plant_sim lockstep run, one
doStep of one sample per command, and compares every output with that run's PEA_TRUTH
sample by sample (the reference is the real plant_sim process's, not this FMU's).
Exit 0 when the FMU validates, every sample is there and the largest deviation of each
state is within its tolerance; prints the deviations."""
import argparse
import sys

import fmpy
import lcm
import pea
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

# PEA_TRUTH fields and the FMU outputs that carry the same state.
STATES = ["position_m", "amplifier_V", "stack_m", "stack_velocity_m_per_s", "hysteresis_m"]


def read_log(path, prefix):
    commands, truth = {}, {}
    for ev in lcm.EventLog(path, "r"):
        if ev.channel == prefix + "COMMAND":
            m = pea.command_t.decode(ev.data)
            commands[m.sample_index] = m
        elif ev.channel == prefix + "TRUTH":
            m = pea.plant_truth_t.decode(ev.data)
            truth[m.sample_index] = m
    return commands, truth


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmu", required=True)
    ap.add_argument("--log", required=True, help="a plant_sim lockstep run's log (tools/run_loop.py)")
    ap.add_argument("--prefix", default="PEA_")
    ap.add_argument("--tolerance-m", type=float, required=True, help="on position_m, stack_m, hysteresis_m")
    ap.add_argument("--tolerance-V", type=float, required=True, help="on amplifier_V")
    ap.add_argument("--tolerance-m-per-s", type=float, required=True, help="on stack_velocity_m_per_s")
    ap.add_argument("--min-samples", type=int, default=1000)
    a = ap.parse_args()

    problems = validate_fmu(a.fmu)
    if problems:
        print("FAIL: fmpy finds the FMU invalid:\n  " + "\n  ".join(problems))
        return 1
    print("ok: fmpy validates the FMU")

    commands, truth = read_log(a.log, a.prefix)
    n = 0
    while n in commands and n + 1 in truth:
        n += 1
    if n < a.min_samples:
        print(f"FAIL: the log has {n} contiguous commanded samples, fewer than {a.min_samples}")
        return 1
    if any(not commands[k].enable for k in range(n)):
        print("FAIL: the log has disabled commands (the plant drove its safe voltage): not a reference")
        return 1

    md = fmpy.read_model_description(a.fmu, validate=True)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    T = float(md.defaultExperiment.stepSize)
    unzipped = fmpy.extract(a.fmu)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="check")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    tol = {"position_m": a.tolerance_m, "stack_m": a.tolerance_m, "hysteresis_m": a.tolerance_m,
           "amplifier_V": a.tolerance_V, "stack_velocity_m_per_s": a.tolerance_m_per_s}
    worst = {s: (0.0, 0) for s in STATES}
    refs = [vr[s] for s in STATES]
    for k in range(n + 1):
        got = fmu.getReal(refs)
        for s, g in zip(STATES, got):
            d = abs(g - getattr(truth[k], s)[0])
            if d > worst[s][0] or d != d:
                worst[s] = (d, k)
        if k == n:
            break
        fmu.setReal([vr["u_V"]], [commands[k].voltage_V[0]])
        fmu.doStep(currentCommunicationPoint=k * T, communicationStepSize=T)
    fmu.terminate()
    fmu.freeInstance()

    failed = False
    span = max(truth[k].position_m[0] for k in range(n + 1)) - min(truth[k].position_m[0] for k in range(n + 1))
    print(f"{n} samples of {T:g} s, position span {span * 1e6:.1f} um")
    for s in STATES:
        d, k = worst[s]
        ok = d <= tol[s]
        failed |= not ok
        print(f"{'ok' if ok else 'FAIL'}: max |FMU - plant_sim| {s} = {d:.3g} at sample {k} (tolerance {tol[s]:g})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
