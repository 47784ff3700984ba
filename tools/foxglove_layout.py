#!/usr/bin/env python3
"""Writes config/foxglove/layout.json, the Foxglove layout of ./hil live and of an
exported MCAP (./hil export LOG --format mcap), with the foxglove-sdk's own layout
types: reference vs position, tracking error, u_ff / u_fb / u, the hysteresis loop
(amplifier voltage vs true position, PEA_TRUTH: a simulation's), the control step time,
the parameters and the bridge's status (pea_live/status).

  tools/foxglove_layout.py            write it
  tools/foxglove_layout.py --check    exit 1 when the committed file is not what this writes"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAYOUT = os.path.join(ROOT, "config", "foxglove", "layout.json")


def plot(title, series, x=None, y_label=None):
    import foxglove.layouts as fl
    cfg = fl.PlotConfig(paths=[fl.PlotSeries(value=path, label=label) for path, label in series],
                        show_legend=True, y_axis_label=y_label)
    if x:
        cfg.x_axis_val, cfg.x_axis_path, cfg.x_axis_label = "custom", fl.PlotXAxisPath(value=x[0]), x[1]
    return fl.PlotPanel(title=title, config=cfg)


def layout():
    import foxglove.layouts as fl

    def column(*panels):
        return fl.SplitContainer(direction="column", items=[fl.SplitItem(content=p) for p in panels])

    left = column(
        plot("reference vs position", [("PEA_REFERENCE.position_m[0]", "r [m]"), ("PEA_SENSOR.position_m[0]", "y [m]")],
             y_label="m"),
        plot("tracking error", [("PEA_CONTROLLER_STATUS.error_m[0]", "r - y [m]")], y_label="m"),
        plot("command", [("PEA_CONTROLLER_STATUS.u_ff_V[0]", "u_ff [V]"), ("PEA_CONTROLLER_STATUS.u_fb_V[0]", "u_fb [V]"),
                         ("PEA_CONTROLLER_STATUS.u_V[0]", "u [V]")], y_label="V"))
    right = column(
        plot("hysteresis loop", [("PEA_TRUTH.position_m[0]", "position [m]")],
             x=("PEA_TRUTH.amplifier_V[0]", "amplifier [V]"), y_label="m"),
        plot("control step time", [("PEA_CONTROLLER_STATUS.step_time_us", "step [us]")], y_label="us"),
        fl.SplitContainer(direction="row", items=[
            fl.SplitItem(content=fl.ParametersPanel(title="parameters")),
            fl.SplitItem(content=fl.RawMessagesPanel(title="bridge status",
                                                     config=fl.RawMessagesConfig(topic_path="pea_live/status")))]))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=left), fl.SplitItem(proportion=2, content=right)]))


def text():
    import json
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    if args.check:
        with open(LAYOUT) as f:
            same = f.read() == text()
        print(f"{LAYOUT}: {'as tools/foxglove_layout.py writes it' if same else 'differs: run tools/foxglove_layout.py'}")
        return 0 if same else 1
    with open(LAYOUT, "w") as f:
        f.write(text())
    print(LAYOUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
