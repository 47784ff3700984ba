"""Figures like the seed papers', for tools/report.py: tracking, tracking error, and
the hysteresis loop before and after compensation. Returns the PNG paths written."""
import os

import numpy as np

UM = 1e6


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _window(r, points=20000):
    d, e = r["data"], r["exp"]
    sel = d["t"] >= e.metrics_from_s - 1e-9
    step = max(1, int(np.sum(sel)) // points)
    return {k: v[sel][::step] for k, v in d.items()}


def _find(results, seed, row, column=""):
    for r in results.values():
        if r["exp"].seed == seed and r["exp"].row == row and r["exp"].column == column:
            return r
    return None


def seed000(results, ident, out, plt):
    rows = [("open loop", "tab:red"), ("FF", "tab:orange"), ("FF+PI", "tab:blue")]
    have = [(row, c, _find(results, "000", row)) for row, c in rows if _find(results, "000", row)]
    if not have:
        return []
    paths = []
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    w = _window(have[0][2])
    ax[0].plot(w["t"], w["r"] * UM, "k--", lw=1, label="reference")
    for row, c, r in have:
        w = _window(r)
        ax[0].plot(w["t"], w["y"] * UM, color=c, lw=1, label=row)
        ax[1].plot(w["t"], (w["r"] - w["y"]) * UM, color=c, lw=1, label=row)
    ax[0].set_ylabel("displacement [um]")
    ax[1].set_ylabel("error r - y [um]")
    ax[1].set_xlabel("t [s]")
    ax[0].legend(fontsize=8)
    ax[1].legend(fontsize=8)
    ax[0].set_title("Seed 000 (Figs. 6, 12, 14): APA230L tracking a 1 Hz sine of 200 um")
    fig.tight_layout()
    paths.append(os.path.join(out, "seed000_tracking.png"))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    if "000" in ident:
        d = ident["000"]
        ax[0].plot(d["u"], d["y"] * UM, lw=0.8)
        ax[0].set_xlabel("u [V]")
        ax[0].set_ylabel("y [um]")
        ax[0].set_title("Fig. 11: hysteresis, 0-150 V 1 Hz (identification run)", fontsize=9)
    for row, c, r in have:
        w = _window(r)
        ax[1].plot(w["r"] * UM, w["y"] * UM, color=c, lw=0.8, label=row)
    ax[1].set_xlabel("reference [um]")
    ax[1].set_ylabel("y [um]")
    ax[1].set_title("Fig. 13: before (open loop) and after compensation", fontsize=9)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, "seed000_hysteresis.png"))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths


def seed001(results, ident, out, plt):
    rows = [("Open loop multirate control", "tab:orange"), ("Low gain PID control", "tab:red"),
            ("High gain PID control", "tab:purple"), ("Low gain PID +multirate", "tab:blue")]
    have = [(row, c, _find(results, "001", row)) for row, c in rows if _find(results, "001", row)]
    if not have:
        return []
    fig, ax = plt.subplots(3, 1, figsize=(9, 8))
    for row, c, r in have:
        w = _window(r)
        ax[0].plot(w["t"], (w["r"] - w["y"]) * UM, color=c, lw=0.8, label=row)
        ax[1].plot(w["t"], w["u"], color=c, lw=0.8, label=row)
        ax[2].plot(w["r"] * UM, w["y"] * UM, color=c, lw=0.8, label=row)
    ax[0].set_ylabel("error [um]")
    ax[0].set_title("Seed 001 (Figs. 4-8): 58 um P-P sine, error signals and control input")
    ax[1].set_ylabel("u [V]")
    ax[1].set_xlabel("t [s]")
    ax[2].set_xlabel("reference [um]")
    ax[2].set_ylabel("y [um]")
    ax[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    p = os.path.join(out, "seed001_table1.png")
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return [p]


def seed003(results, ident, out, plt):
    fb = _find(results, "003", "only feedback")
    ff = _find(results, "003", "feedback + M(p) feedforward")
    if not (fb or ff):
        return []
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    tuning = ff["exp"].identification if ff else None  # the run the M(p) levels were fitted to
    if tuning in ident:
        d = ident[tuning]
        ax[0].plot(d["t"], d["r"] * UM, "k--", lw=0.8, label="reference")
        ax[0].plot(d["t"], d["y"] * UM, lw=0.8, label="y")
        ax[0].set_xlabel("t [s]")
        ax[0].set_ylabel("um")
        ax[0].set_title(f"Fig. 12: the M(p) tuning run ({os.path.basename(tuning)})", fontsize=9)
        ax[0].legend(fontsize=8)
    for r, c, label in ((fb, "tab:red", "only feedback"), (ff, "tab:blue", "with M(p) feedforward")):
        if r:
            w = _window(r)
            ax[1].plot(w["t"], (w["r"] - w["y"]) * UM, color=c, lw=0.8, label=label)
    ax[1].set_xlabel("t [s]")
    ax[1].set_ylabel("error [um]")
    ax[1].set_title("Fig. 13: triangle, feedback alone vs with feedforward", fontsize=9)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    p = os.path.join(out, "seed003_triangle.png")
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return [p]


def seed004(results, ident, out, plt):
    import report_tables as rt
    paths = []
    for table, refs, name in (("7", rt.SEED004_T7_REFS, "seed004_table7.png"),
                              ("6", [x[0] for x in rt.SEED004_T6], "seed004_table6.png")):
        have = [ref for ref in refs if _find(results, "004", ref, "MPC") or _find(results, "004", ref, "PID")]
        if not have:
            continue
        fig, ax = plt.subplots(len(have), 2, figsize=(11, 2.6 * len(have)), squeeze=False)
        for i, ref in enumerate(have):
            for col, c in (("PID", "tab:red"), ("MPC", "tab:blue")):
                r = _find(results, "004", ref, col)
                if not r:
                    continue
                w = _window(r)
                if col == "MPC" or not _find(results, "004", ref, "MPC"):
                    ax[i][0].plot(w["t"], w["r"] * UM, "k--", lw=0.8, label="reference")
                ax[i][0].plot(w["t"], w["y"] * UM, color=c, lw=0.8, label=col)
                ax[i][1].plot(w["t"], (w["r"] - w["y"]) * UM, color=c, lw=0.8, label=col)
            ax[i][0].set_ylabel(f"{ref}\n[um]", fontsize=8)
            ax[i][1].set_ylabel("error [um]", fontsize=8)
            ax[i][1].legend(fontsize=7)
        ax[-1][0].set_xlabel("t [s]")
        ax[-1][1].set_xlabel("t [s]")
        ax[0][0].set_title(f"Seed 004, Table {table}: tracking", fontsize=9)
        ax[0][1].set_title(f"Seed 004, Table {table}: tracking error", fontsize=9)
        fig.tight_layout()
        paths.append(os.path.join(out, name))
        fig.savefig(paths[-1], dpi=80)
        plt.close(fig)
    return paths


def plot_all(results, ident, out):
    plt = _plt()
    paths = []
    for fn in (seed000, seed001, seed003, seed004):
        paths += fn(results, ident, out, plt)
    return paths
