#!/usr/bin/env python3
"""plant_sim stepping a co-simulation FMU that is not ours ([fmu] file): the second-order
stage of tests/fmi/second_order (C sources and modelDescription.xml) is built by fmpy
(fmpy.build.build_platform_binary), zipped and validated by fmpy; then a PI loop runs
on it over real processes (tools/run_loop.py: logger, controller, plant_sim in
lockstep over udpm) and the log is checked against two computations that are not
plant_sim's:
  - fmpy's own FMI loader (FMU2Slave) stepping the same FMU with the logged commands,
    one doStep per sample: every logged position equal (the import steps, holds and
    publishes as an FMI master should);
  - scipy's exact zero-order-hold discretisation of the stage's equation with the
    logged commands: every position within --model-tolerance-m (the FMU's RK4);
and the loop tracks the reference (RMSE after --settle-s within --rmse-um). Then the same
loop in real time at 1 kHz (plant_sim --mode realtime stepping the FMU on its
deadlines): run_loop's verdict (no control or data lost) and --rt-rmse-um.
Exit 0 when all hold; prints each figure."""
import argparse
import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np


def build_fmu(source, work):
    """The FMU: modelDescription.xml, sources/, and the binary fmpy compiles."""
    import fmpy.build
    unzipped = os.path.join(work, "second_order")
    shutil.rmtree(unzipped, ignore_errors=True)
    os.makedirs(os.path.join(unzipped, "sources"))
    shutil.copy(os.path.join(source, "modelDescription.xml"), unzipped)
    shutil.copy(os.path.join(source, "second_order.c"), os.path.join(unzipped, "sources"))
    build_dir = os.path.join(work, "second_order_build")
    shutil.rmtree(build_dir, ignore_errors=True)
    os.makedirs(build_dir)
    fmpy.build.build_platform_binary(unzipped, build_dir=build_dir)
    fmu = os.path.join(work, "second_order.fmu")
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for root, _, files in os.walk(unzipped):
            for name in files:
                path = os.path.join(root, name)
                z.write(path, os.path.relpath(path, unzipped))
    return fmu


def fmpy_outputs(fmu, u, T):
    """x_m at samples 0..len(u), stepped by fmpy's FMU2Slave with u held per sample."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    md = fmpy.read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="reference")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    x = [s.getReal([vr["x_m"]])[0]]
    for k, uk in enumerate(u):
        s.setReal([vr["u_V"]], [uk])
        s.doStep(currentCommunicationPoint=k * T, communicationStepSize=T)
        x.append(s.getReal([vr["x_m"]])[0])
    s.terminate()
    s.freeInstance()
    return np.array(x)


def zoh_outputs(u, T, gain_m_per_V, f_n_Hz, zeta):
    """The stage's exact ZOH response (scipy.signal.cont2discrete), from rest."""
    from scipy.signal import cont2discrete
    w = 2 * np.pi * f_n_Hz
    A = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    B = np.array([[0.0], [w * w * gain_m_per_V]])
    Ad, Bd, _, _, _ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), T, method="zoh")
    s = np.zeros(2)
    x = [0.0]
    for uk in u:
        s = Ad @ s + Bd[:, 0] * uk
        x.append(s[0])
    return np.array(x)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True, help="the project's source folder")
    ap.add_argument("--python", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--duration-s", type=float, default=1.0)
    ap.add_argument("--settle-s", type=float, default=0.2)
    ap.add_argument("--model-tolerance-m", type=float, required=True)
    ap.add_argument("--rmse-um", type=float, required=True)
    ap.add_argument("--rt-rmse-um", type=float, required=True, help="the 1 kHz real-time loop's RMSE bound")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    sys.path.insert(0, os.path.join(args.source, "tools"))
    import loop_log
    check = loop_log.Checks()

    fmu = build_fmu(os.path.join(args.source, "tests", "fmi", "second_order"), args.out)
    from fmpy.validation import validate_fmu
    problems = validate_fmu(fmu)
    check(not problems, "fmpy builds and validates second_order.fmu" + (": " + "; ".join(problems) if problems else ""))

    T = 1e-4
    plant_ini = os.path.join(args.out, "stage.ini")
    with open(plant_ini, "w") as f:
        f.write(f"[plant]\nsample_period_s = {T}\n[fmu]\nfile = second_order.fmu\ninput = u_V\noutput = x_m\n")
    loop_ini = os.path.join(args.out, "stage_loop.ini")
    # PI on the stage (1 um/V, 300 Hz, zeta 0.2): kp g = 0.1, integral crossover ki g / 2 pi = 30 Hz.
    with open(loop_ini, "w") as f:
        f.write(f"[run]\nduration_s = {args.duration_s}\n"
                f"[controller]\nsample_period_s = {T}\nkp_V_per_m = 1e5\nki_V_per_m_s = 1.9e8\nu_min_V = 0\n"
                "u_max_V = 150\n[reference]\nkind = sine\nmin_m = 20e-6\nmax_m = 120e-6\nfrequency_Hz = 5\n")
    log = os.path.join(args.out, "stage.lcmlog")
    run = subprocess.run([args.python, os.path.join(args.source, "tools", "run_loop.py"), "--build", args.build,
                          "--log", log, "--config", loop_ini, "--plant-config", plant_ini, "--lcm-url", args.lcm_url,
                          "--quiet"], capture_output=True, text=True)
    check(run.returncode == 0, f"run_loop on the FMU plant: exit {run.returncode} "
          f"{(run.stdout + run.stderr).strip()[-300:] if run.returncode else ''}")
    if run.returncode != 0:
        print("some checks FAILED")
        return 1

    lr = loop_log.read(log)
    n = 0
    while n in lr.u and n + 1 in lr.y:
        n += 1
    expected = round(args.duration_s / T)
    check(n == expected, f"{n} contiguous commanded samples (expected {expected})")
    u = np.array([lr.u[k] for k in range(n)])
    y = np.array([lr.y[k] for k in range(n + 1)])
    ref = fmpy_outputs(fmu, u, T)
    d = np.abs(y - ref)
    check(d.max() == 0.0, f"plant_sim's positions equal fmpy's FMU2Slave stepping the same FMU with the logged "
          f"commands: max |dy| {d.max():.3g} m (exactly 0)")
    zoh = zoh_outputs(u, T, 1e-6, 300.0, 0.2)
    dz = np.abs(y - zoh)
    check(dz.max() <= args.model_tolerance_m, f"and the stage's exact ZOH response (scipy) to "
          f"{dz.max():.3g} m (<= {args.model_tolerance_m:g}), span {np.ptp(y) * 1e6:.1f} um")
    ks = [k for k in lr.common("y", "r") if k * T >= args.settle_s]
    e = np.array([lr.y[k] - lr.r[k] for k in ks])
    rmse_um = float(np.sqrt(np.mean(e ** 2)) * 1e6) if len(e) else float("inf")
    check(len(e) > 0 and rmse_um <= args.rmse_um, f"PI tracks the 5 Hz 20-120 um sine on the FMU: RMSE "
          f"{rmse_um:.3f} um after {args.settle_s:g} s (<= {args.rmse_um:g}), max |e| "
          f"{np.abs(e).max() * 1e6 if len(e) else float('nan'):.3f} um")

    # Real time, 1 kHz: the FMU stepped on plant_sim's deadlines (ki T g = 0.19 per sample).
    rt_ini = os.path.join(args.out, "stage_rt.ini")
    with open(rt_ini, "w") as f:
        f.write("[plant]\nsample_period_s = 1e-3\n[run]\nmode = realtime\nduration_s = 1\n"
                "[controller]\nsample_period_s = 1e-3\n")
    rt_log = os.path.join(args.out, "stage_rt.lcmlog")
    run = subprocess.run([args.python, os.path.join(args.source, "tools", "run_loop.py"), "--build", args.build,
                          "--log", rt_log, "--config", loop_ini, "--config", rt_ini, "--plant-config", plant_ini,
                          "--lcm-url", args.lcm_url, "--quiet"], capture_output=True, text=True)
    check(run.returncode == 0, f"run_loop in real time at 1 kHz on the FMU plant: exit {run.returncode} "
          f"{(run.stdout + run.stderr).strip()[-300:] if run.returncode else ''}")
    if run.returncode == 0:
        rt = loop_log.read(rt_log)
        ks = [k for k in rt.common("y", "r") if k * 1e-3 >= args.settle_s]
        e = np.array([rt.y[k] - rt.r[k] for k in ks])
        rmse_um = float(np.sqrt(np.mean(e ** 2)) * 1e6) if len(e) else float("inf")
        check(len(rt.y) >= 1000 and rmse_um <= args.rt_rmse_um,
              f"{len(rt.y)} samples in real time; RMSE {rmse_um:.3f} um after {args.settle_s:g} s "
              f"(<= {args.rt_rmse_um:g})")
    print("all checks passed" if check.ok else "some checks FAILED")
    return 0 if check.ok else 1


if __name__ == "__main__":
    sys.exit(main())
