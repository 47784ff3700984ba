"""Plots of a logged run for tools/export_log.py: tracking (reference and
measurement), tracking error, hysteresis loop, loop timing. Each takes the decoded
messages of the run (RunData) and writes one PNG; each says what it skipped when
the run lacks the channels it needs (e.g. no PEA_TRUTH from real hardware).

The tracking, error and hysteresis plots are those of tools/plot_run.py, one figure
each, with a fallback for the hysteresis loop (command voltage against measured
position) when the true plant state is not logged."""
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


class RunData:
    """The loop channels of a run, by sample index, and log receive times."""

    def __init__(self):
        self.sensor, self.reference, self.truth, self.command, self.status = {}, {}, {}, {}, {}
        self.sensor_recv_us = []

    def add(self, suffix, msg, recv_us):
        table = {"SENSOR": self.sensor, "REFERENCE": self.reference, "TRUTH": self.truth,
                 "COMMAND": self.command, "CONTROLLER_STATUS": self.status}.get(suffix)
        if table is None:
            return
        table.setdefault(msg.sample_index, msg)
        if suffix == "SENSOR":
            self.sensor_recv_us.append(recv_us)


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _time_s(run, k):
    return run.sensor[k].t_s


def tracking(run, out_dir, title):
    ks = sorted(k for k in run.sensor if k in run.reference)
    if not ks:
        return None, "tracking: no paired SENSOR and REFERENCE samples"
    fig, ax = plt.subplots(figsize=(8, 4))
    t = [_time_s(run, k) for k in ks]
    ax.plot(t, [run.reference[k].position_m * 1e6 for k in ks], label="reference r")
    ax.plot(t, [run.sensor[k].position_m * 1e6 for k in ks], "--", label="measured y")
    ax.set(xlabel="t [s]", ylabel="displacement [um]", title=title or "tracking")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return _save(fig, os.path.join(out_dir, "tracking.png")), None


def error(run, out_dir, title):
    ks = sorted(k for k in run.sensor if k in run.reference)
    if not ks:
        return None, "error: no paired SENSOR and REFERENCE samples"
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot([_time_s(run, k) for k in ks],
            [(run.reference[k].position_m - run.sensor[k].position_m) * 1e6 for k in ks])
    ax.set(xlabel="t [s]", ylabel="error r - y [um]", title=(title + ": " if title else "") + "tracking error")
    ax.grid(True, alpha=0.3)
    return _save(fig, os.path.join(out_dir, "error.png")), None


def hysteresis(run, out_dir, title):
    fig, ax = plt.subplots(figsize=(6, 5))
    if run.truth:
        ks = sorted(run.truth)
        ax.plot([run.truth[k].amplifier_V for k in ks], [run.truth[k].position_m * 1e6 for k in ks])
        ax.set(xlabel="amplifier output [V]", ylabel="displacement [um]", title="hysteresis loop (true plant)")
    else:
        ks = sorted(k for k in run.command if k in run.sensor)
        if not ks:
            plt.close(fig)
            return None, "hysteresis: neither PEA_TRUTH nor paired COMMAND and SENSOR samples"
        ax.plot([run.command[k].voltage_V for k in ks], [run.sensor[k].position_m * 1e6 for k in ks])
        ax.set(xlabel="commanded voltage [V]", ylabel="measured displacement [um]",
               title="hysteresis loop (command against measurement)")
    ax.grid(True, alpha=0.3)
    return _save(fig, os.path.join(out_dir, "hysteresis.png")), None


def timing(run, out_dir, title):
    ks = sorted(run.status)
    gaps_us = [b - a for a, b in zip(run.sensor_recv_us, run.sensor_recv_us[1:])]
    if not ks and not gaps_us:
        return None, "timing: no CONTROLLER_STATUS and fewer than two SENSOR messages"
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    if ks:
        ax[0].plot([run.status[k].sample_index for k in ks], [run.status[k].step_time_us for k in ks], ",")
        ax[0].set(xlabel="sample k", ylabel="control step [us]", title="controller step time")
    else:
        ax[0].set(title="controller step time: no CONTROLLER_STATUS")
    if gaps_us:
        ax[1].hist(gaps_us, bins=100, log=True)
    ax[1].set(xlabel="time between SENSOR receptions at the logger [us]", ylabel="count",
              title="sensor inter-arrival")
    for a in ax:
        a.grid(True, alpha=0.3)
    return _save(fig, os.path.join(out_dir, "timing.png")), None


ALL = (tracking, error, hysteresis, timing)
