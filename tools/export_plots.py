"""Plots of a logged run (a tools/loop_log.py Run): tracking (reference and measurement),
tracking error, hysteresis loop, loop timing. tools/export_log.py writes each as a PNG
of its own (write_all); tools/plot_run.py puts the first three on one page. Each draw
function returns why it drew nothing when the run lacks the channels it needs; without
PEA_TRUTH (real hardware) the hysteresis loop is the command voltage against the
measured position. A run of several channels draws each channel (r0, y0, r1, y1 ...)."""
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

NO_PAIRS = "no paired SENSOR and REFERENCE samples"


def _channels(n):
    """The channel indices of n and their label suffix: "" for a single channel."""
    return [(i, str(i) if n > 1 else "") for i in range(n)]


def tracking(ax, run, title):
    ks = run.common("ys", "rs")
    if not ks:
        return NO_PAIRS
    t = [run.t[k] for k in ks]
    for i, c in _channels(min(len(run.ys[ks[0]]), len(run.rs[ks[0]]))):
        ax.plot(t, [run.rs[k][i] * 1e6 for k in ks], label=f"reference r{c}")
        ax.plot(t, [run.ys[k][i] * 1e6 for k in ks], "--", label=f"measured y{c}")
    ax.set(xlabel="t [s]", ylabel="displacement [um]", title=title or "tracking")
    ax.legend()


def error(ax, run, title):
    ks = run.common("ys", "rs")
    if not ks:
        return NO_PAIRS
    channels = _channels(min(len(run.ys[ks[0]]), len(run.rs[ks[0]])))
    for i, c in channels:
        ax.plot([run.t[k] for k in ks], [(run.rs[k][i] - run.ys[k][i]) * 1e6 for k in ks], label=f"r{c} - y{c}")
    ax.set(xlabel="t [s]", ylabel="error r - y [um]", title="tracking error")
    if len(channels) > 1:
        ax.legend()


def hysteresis(ax, run, title):
    if run.truth:
        ks = sorted(run.truth)
        first = run.truth[ks[0]]
        for i, c in _channels(min(len(first.amplifier_V), len(first.position_m))):
            ax.plot([run.truth[k].amplifier_V[i] for k in ks], [run.truth[k].position_m[i] * 1e6 for k in ks],
                    label=f"channel {c}" if c else None)
        ax.set(xlabel="amplifier output [V]", ylabel="displacement [um]", title="hysteresis loop (true plant)")
        return None
    ks = run.common("us", "ys")
    if not ks:
        return "neither TRUTH nor paired COMMAND and SENSOR samples"
    for i, c in _channels(min(len(run.us[ks[0]]), len(run.ys[ks[0]]))):
        ax.plot([run.us[k][i] for k in ks], [run.ys[k][i] * 1e6 for k in ks], label=f"channel {c}" if c else None)
    ax.set(xlabel="commanded voltage [V]", ylabel="measured displacement [um]",
           title="hysteresis loop (command against measurement)")


def timing(ax, run, title):
    """Two axes: the controller's step time per sample, the logger's SENSOR inter-arrival."""
    ks = sorted(run.status)
    gaps_us = [b - a for a, b in zip(run.sensor_recv_us, run.sensor_recv_us[1:])]
    if not ks and not gaps_us:
        return "no CONTROLLER_STATUS and fewer than two SENSOR messages"
    ax[0].plot(ks, [run.status[k].step_time_us for k in ks], ",")
    ax[0].set(xlabel="sample k", ylabel="control step [us]",
              title="controller step time" + ("" if ks else ": no CONTROLLER_STATUS"))
    if gaps_us:
        ax[1].hist(gaps_us, bins=100, log=True)
    ax[1].set(xlabel="time between SENSOR receptions at the logger [us]", ylabel="count",
              title="sensor inter-arrival")


def save(fig, path):
    for a in fig.axes:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# name, draw, axes, figure size [in]
PLOTS = (("tracking", tracking, 1, (8, 4)), ("error", error, 1, (8, 4)), ("hysteresis", hysteresis, 1, (6, 5)),
         ("timing", timing, 2, (10, 4)))


def write_all(run, out_dir, title=""):
    """Writes out_dir/NAME.png for each of PLOTS; returns a (path, None) per plot written
    and a (None, reason) per plot skipped."""
    done = []
    for name, draw, n_axes, size in PLOTS:
        fig, ax = plt.subplots(1, n_axes, figsize=size)
        why = draw(ax, run, title)
        if why:
            plt.close(fig)
        done.append((None, f"{name}: {why}") if why else (save(fig, os.path.join(out_dir, name + ".png")), None))
    return done
