"""The seed papers' tables and orderings, for tools/report.py: the paper's numbers
(each with its source), our numbers beside them, in the paper's layout as text and
as Markdown. A number of ours worse than the paper's is marked '*' and listed with
the reason the experiment file gives (worse_because)."""
import configparser

import numpy as np

UM = 1e6

# Seed 000 (docs/papers.md), section V (no table in the paper: its results are in the text).
# error %: "open loop ... error of 3.3 %" (experiment), "feedforward ... 1.8 % at steady
# state" (simulation), "feedforward-feedback ... error of 2.02 %" (experiment);
# max |e|: "maximum tracking error of 7 to 9 um" (feedforward, experiment);
# hysteresis (loop width): "reduced from 6 um to 0.5 um" (simulation, feedforward) and
# "from 8 um to 2 um" (experiment, feedforward).
SEED000 = [  # row, sim error %, exp error %, exp max |e| um (text), sim width, exp width
    ("open loop", None, 3.3, None, 6.0, 8.0),
    ("FF", 1.8, None, (7.0, 9.0), 0.5, 2.0),
    ("FF+PI", None, 2.02, None, None, None),
]
# Seed 001, Table 1: RMS / e_max / e_mean in um, 58 um peak-to-peak sine.
SEED001 = [
    ("Open loop multirate control", 0.376, 1.1, 0.293),
    ("Low gain PID control", 0.574, 1.142, 0.501),
    ("High gain PID control", 0.129, 0.302, 0.112),
    ("Low gain PID +multirate", 0.071, 0.285, 0.0573),
]
# Seed 003, Results: "A factor of ten improvement is achieved in terms of the maximum
# error value" (Figure 13, triangle; no absolute numbers).
# The third row is the same with seed 003's own level-by-level tuning on a staircase;
# the ordering is judged on the second.
SEED003 = [("only feedback", 1.0), ("feedback + M(p) feedforward", 0.1),
           ("feedback + M(p) feedforward, staircase levels", 0.1)]
# Seed 004, Table 7 (MPC, PID) per indicator; IAE and MIAE in um s, RMSE in um, RRMSE %.
SEED004_T7_REFS = ["Triangular 0.1 Hz", "Sinusoidal 0.1 Hz", "Triangular 0.2 Hz", "Step"]
SEED004_T7 = {
    "IAE": [(0.4151, 1.9710), (0.4220, 1.3546), (0.2634, 1.1567), (0.3343, 0.4290)],
    "IAE MEAN": [(1.4847e-5, 7.0218e-5), (1.1682e-5, 3.7308e-5), (1.3546e-5, 6.0525e-5), (8.3727e-5, 1.0743e-4)],
    "RMSE": [(0.0179, 0.0731), (0.0147, 0.0422), (0.0167, 0.0624), (0.8248, 0.8812)],
    "RRMSE": [(0.4009, 1.6500), (0.3692, 1.0778), (0.5073, 1.8869), (17.3952, 18.5835)],
}
T7_KEY = {"IAE": ("iae_m_s", UM), "IAE MEAN": ("miae_m_s", UM), "RMSE": ("rmse_m", UM),
          "RRMSE": ("rrmse_percent", 1.0)}
T7_UNIT = {"IAE": "um s", "IAE MEAN": "um s", "RMSE": "um", "RRMSE": "%"}
# Seed 004, Sec. 4: the trained network's prediction, "the RMSE value remains at 0.0289"
# (after training, Fig. 8; um, as Fig. 10's errors) and "the maximum error in all
# predictions is 0.178 um".
SEED004_NARX_RMSE_UM, SEED004_NARX_MAX_UM = 0.0289, 0.178
# Seed 004, Table 6 (MPC only): max error / RMSE in um.
SEED004_T6 = [("Sinusoidal 0.5 Hz", 0.1277, 0.0888), ("Sinusoidal 1 Hz", 0.2146, 0.1327),
              ("Sinusoidal 2 Hz", 0.3872, 0.2638), ("Sinusoidal 2 Hz, 9 um", 0.1177, 0.0512)]


def loop_width(r, y, bins=40):
    """Hysteresis left in the tracking: the largest gap between the rising and the
    falling branch of y against r, over the middle 90 % of r's range (bins of r,
    mean y per branch)."""
    if len(r) < 10:
        return float("nan")
    dr = np.gradient(r)
    lo, hi = np.min(r), np.max(r)
    edges = np.linspace(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo), bins + 1)
    idx = np.digitize(r, edges) - 1
    width = 0.0
    for b in range(bins):
        up = y[(idx == b) & (dr > 0)]
        down = y[(idx == b) & (dr < 0)]
        if len(up) and len(down):
            width = max(width, abs(float(np.mean(up) - np.mean(down))))
    return width


class Table:
    def __init__(self, title, header, note=""):
        self.title, self.header, self.rows, self.note = title, header, [], note

    def add(self, *cells):
        self.rows.append([str(c) for c in cells])

    def text(self):
        w = [max(len(r[i]) for r in [self.header] + self.rows) for i in range(len(self.header))]
        fmt = lambda r: "  ".join(c.ljust(w[0]) if i == 0 else c.rjust(w[i]) for i, c in enumerate(r))
        lines = [self.title, fmt(self.header), "-" * (sum(w) + 2 * (len(w) - 1))]
        lines += [fmt(r) for r in self.rows]
        return "\n".join(lines) + ("\n" + self.note if self.note else "") + "\n"

    def markdown(self):
        h = "| " + " | ".join(self.header) + " |\n|" + "|".join(
            ["---"] + ["---:"] * (len(self.header) - 1)) + "|\n"
        return (f"**{self.title}**\n\n" + h + "".join("| " + " | ".join(r) + " |\n" for r in self.rows)
                + (f"\n{self.note}\n" if self.note else "") + "\n")


def f(v, digits=4):
    if v is None:
        return "-"
    if isinstance(v, tuple):
        return "-".join(f"{x:g}" for x in v)
    if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e4):
        return f"{v:.{digits}e}"
    return f"{v:.{digits}g}" if abs(v) >= 1 else f"{v:.{digits}f}".rstrip("0").rstrip(".") if v else "0"


def pi_gains(path):
    """The [controller] kp and ki of an experiment file, as written there."""
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"))
    cp.read(path)
    c = cp["controller"] if cp.has_section("controller") else {}
    return c.get("kp_V_per_m", "-"), c.get("ki_V_per_m_s", "-")


class Report:
    def __init__(self, results):
        self.by = {}
        for name, r in results.items():
            e = r["exp"]
            self.by[(e.seed, e.table, e.row, e.column)] = r
        self.worse, self.orderings, self.tables, self.fits = [], [], [], {}

    def get(self, seed, row, table="", column=""):
        return self.by.get((seed, table, row, column))

    def ours(self, seed, row, ours_value, paper_value, what, r, fmt_digits=4):
        """Our number as a cell; '*' and a note when it is worse (larger) than the paper's."""
        if ours_value is None:
            return "(not run)"
        cell = f(ours_value, fmt_digits)
        pv = paper_value[1] if isinstance(paper_value, tuple) else paper_value
        if pv is not None and ours_value > pv:
            self.worse.append((f"seed {seed}, {row}, {what}: ours {f(ours_value, fmt_digits)} vs paper "
                               f"{f(paper_value, fmt_digits)}",
                               # a preset's reason: not said of another actuator (--actuator)
                               r["exp"].worse_because if r and not r.get("actuator") else ""))
            cell += " *"
        return cell

    def runs_of(self, seed):
        return [r for (sd, _, _, _), r in sorted(self.by.items()) if sd == seed]

    def actuator(self, seed, preset):
        """The actuator a seed's runs ran on: the preset's name, or --actuator's file."""
        return next((r["actuator"] for r in self.runs_of(seed) if r.get("actuator")), preset)

    def reference_um(self, seed, row=None, column="", table=""):
        """(min, max) of the reference a seed's run (row, or its first) followed, in um, from its log."""
        runs = [self.get(seed, row, table, column)] if row else self.runs_of(seed)
        r = next((x for x in runs if x), None)
        if r is None:
            return None
        sel = r["data"]["t"] >= r["exp"].metrics_from_s - 1e-9
        ref = r["data"]["r"][sel] if sel.any() else r["data"]["r"]
        return float(np.min(ref)) * UM, float(np.max(ref)) * UM

    def span_text(self, seed, preset_text, row=None):
        lo_hi = self.reference_um(seed, row)
        return preset_text if lo_hi is None else f(lo_hi[1] - lo_hi[0], 3)

    def order(self, text, ok):
        self.orderings.append((text, bool(ok)))

    def fit(self, r):
        if r and r["fit"]:
            self.fits[(r["exp"].identification, r["exp"].identify)] = r["fit"]

    # ---- seed 000 ----------------------------------------------------------------
    def seed000(self):
        span = self.span_text("000", "200", "FF+PI")
        t = Table(f"Seed 000 - {self.actuator('000', 'APA230L')}, inverse Bouc-Wen FF + PI; 1 Hz sine of {span} um, "
                  f"steady state (error: max abs(e) in % of the {span} um range)",
                  ["controller", "paper sim %", "paper exp %", "ours %", "ours RMSE %", "paper max abs(e) um",
                   "ours max abs(e) um", "paper loop um (sim/exp)", "ours loop um"])
        err = {}
        for row, sim, exp, pmax, wsim, wexp in SEED000:
            r = self.get("000", row)
            if not r:
                t.add(row, f(sim), f(exp), "(not run)", "", f(pmax), "", "", "")
                continue
            self.fit(r)
            m = r["m"]
            pct = m["max_abs_error_percent_of_range"]
            err[row] = pct
            paper_pct = sim if sim is not None else exp
            width = m["loop_width_m"] * UM
            t.add(row, f(sim), f(exp), self.ours("000", row, pct, paper_pct, "error %", r, 3),
                  f(m["rmse_percent_of_range"], 3), f(pmax),
                  self.ours("000", row, m["max_abs_error_m"] * UM, pmax, "max |e| um", r, 3),
                  f"{f(wsim)} / {f(wexp)}" if wsim is not None else "-",
                  self.ours("000", row, width, wsim, "loop width um", r, 3))
        self.tables.append(t)
        if len(err) == 3:
            self.order(f"seed 000: FF+PI < FF < open loop (max |e| {f(err['FF+PI'], 3)} % < {f(err['FF'], 3)} % "
                       f"< {f(err['open loop'], 3)} %)", err["FF+PI"] < err["FF"] < err["open loop"])

    # ---- seed 001 ----------------------------------------------------------------
    def seed001(self):
        t = Table(f"Seed 001, Table 1 - measured performance of PID and multirate controllers in tracking "
                  f"{self.span_text('001', '58')}-um P-P sinusoidal input ({self.actuator('001', 'P-611.1S-like stage')}"
                  f", inverse MPI at 0.1 ms, PID at 1 ms)",
                  ["Control method", "RMS paper", "RMS ours", "e_max paper", "e_max ours", "e_mean paper",
                   "e_mean ours"], "(um; e_mean = mean |e|)")
        vals = {}
        for row, rms, emax, emean in SEED001:
            r = self.get("001", row)
            if not r:
                t.add(row, f(rms), "(not run)", f(emax), "", f(emean), "")
                continue
            self.fit(r)
            m = r["m"]
            v = (m["rmse_m"] * UM, m["max_abs_error_m"] * UM, m["mean_abs_error_m"] * UM)
            vals[row] = v
            t.add(row, f(rms), self.ours("001", row, v[0], rms, "RMS um", r, 3), f(emax),
                  self.ours("001", row, v[1], emax, "e_max um", r, 3), f(emean),
                  self.ours("001", row, v[2], emean, "e_mean um", r, 3))
        self.tables.append(t)
        best = "Low gain PID +multirate"
        if len(vals) == 4:
            for i, what in enumerate(("RMS", "e_max", "e_mean")):
                others = [k for k in vals if k != best]
                ok = all(vals[best][i] < vals[k][i] for k in others)
                self.order(f"seed 001: low-gain PID + multirate has the lowest {what} ({f(vals[best][i], 3)} um; "
                           f"next {f(min(vals[k][i] for k in others), 3)} um)", ok)

    # ---- seed 003 ----------------------------------------------------------------
    def seed003(self):
        lo_hi = self.reference_um("003", SEED003[0][0])
        t = Table(f"Seed 003, Figure 13 - closed loop on a triangular reference ({self.actuator('003', 'APA230L')}, "
                  f"{f(lo_hi[0], 3) + '-' + f(lo_hi[1], 3) if lo_hi else '20-170'} um, 1 Hz), "
                  "M(p) levels tuned on a feedback-alone run of it (8, joint) or seed 003's staircase (4); "
                  "at the PI designed for it and at the demo's ten times higher gains",
                  ["case", "kp V/m", "ki V/(m s)", "max abs(e) um", "RMSE um",
                   "max abs(e) / feedback alone, same gains", "paper"])
        ratios = {}
        for column in ("", "demo gains"):
            fb = self.get("003", SEED003[0][0], column=column)
            for row, paper_ratio in SEED003:
                r = self.get("003", row, column=column)
                if not r:
                    if not column:
                        t.add(row, "", "", "(not run)", "", "", f(paper_ratio))
                    continue
                self.fit(r)
                kp, ki = pi_gains(r["exp"].path)
                ratio = r["m"]["max_abs_error_m"] / fb["m"]["max_abs_error_m"] if fb else None
                if row == SEED003[1][0] and ratio is not None:
                    ratios[column] = (ratio, kp, ki)
                label = row + (f" ({column})" if column else "")
                t.add(label, kp, ki, f(r["m"]["max_abs_error_m"] * UM, 3), f(r["m"]["rmse_m"] * UM, 3),
                      self.ours("003", label, ratio, paper_ratio, "max |e| ratio", r, 3) if ratio is not None else "-",
                      f(paper_ratio))
        self.tables.append(t)
        if "" in ratios:
            ratio, kp, ki = ratios[""]
            demo = ratios.get("demo gains")
            self.order(f"seed 003: FF+FB max error <= 1/10 of feedback alone at kp {kp}, ki {ki} (ratio "
                       f"{f(ratio, 3)}" + (f"; at kp {demo[1]}, ki {demo[2]}: {f(demo[0], 3)}, shown, not judged"
                                           if demo else "") + ")", ratio <= 0.1)

    # ---- seed 004 ----------------------------------------------------------------
    def seed004(self):
        t = Table("Seed 004, Table 7 - error comparison between MPC and PID with different source signals "
                  f"({self.actuator('004', 'PK4FYC2')}, 1 kHz)",
                  ["Reference", "MPC paper", "MPC ours (ARX)", "NARX MPC ours", "LSTM MPC ours", "LSTM / ARX",
                   "LSTM MPC Nc 3 ours", "PID paper", "PID ours", "Difference paper", "Difference ours (ARX)"],
                  "(the paper's MPC predicts with its NARX/LSTM network; ours three times: a linear ARX model, "
                  "the NARX MLP trained here (tools/train_narx.py), and seed 004's dense + LSTM network trained "
                  "with JAX (tools/train_lstm_narx.py), at seed 004's Nc 1 and at Nc 3; LSTM / ARX = ratio of the two "
                  "MPCs' indicators at Nc 1, <= 1: the LSTM MPC is at least as good; Difference = (PID - MPC) / MPC, as the "
                  "paper's; IAE, IAE MEAN in um s, RMSE in um, RRMSE in %)")
        narx_runs, lstm_runs = [], []
        for ind, rows in SEED004_T7.items():
            t.add(f"[{ind}, {T7_UNIT[ind]}]", "", "", "", "", "", "", "", "", "", "")
            key, scale = T7_KEY[ind]
            for ref, (p_mpc, p_pid) in zip(SEED004_T7_REFS, rows):
                rm = self.get("004", ref, "7", "MPC")
                rn = self.get("004", ref, "7", "NARX MPC")
                rl = self.get("004", ref, "7", "LSTM MPC")
                r3 = self.get("004", ref, "7", "LSTM MPC Nc 3")
                rp = self.get("004", ref, "7", "PID")
                self.fit(rm)
                self.fit(rn)
                self.fit(rl)
                self.fit(r3)
                om = rm["m"][key] * scale if rm else None
                on = rn["m"][key] * scale if rn else None
                ol = rl["m"][key] * scale if rl else None
                o3 = r3["m"][key] * scale if r3 else None
                op = rp["m"][key] * scale if rp else None
                dp = (p_pid - p_mpc) / p_mpc * 100
                do = f"{(op - om) / om * 100:.1f}%" if om and op else "-"
                t.add(ref, f(p_mpc), self.ours("004", f"{ref} MPC", om, p_mpc, ind, rm),
                      self.ours("004", f"{ref} NARX MPC", on, p_mpc, ind, rn) if rn else "(not run)",
                      self.ours("004", f"{ref} LSTM MPC", ol, p_mpc, ind, rl) if rl else "(not run)",
                      f"{ol / om:.2f}" if ol is not None and om else "-",
                      self.ours("004", f"{ref} LSTM MPC Nc 3", o3, p_mpc, ind, r3) if r3 else "(not run)", f(p_pid),
                      self.ours("004", f"{ref} PID", op, p_pid, ind, rp), f"{dp:.1f}%", do)
                if om is not None and op is not None:
                    self.order(f"seed 004, Table 7, {ref}, {ind}: MPC {f(om)} < PID {f(op)}", om < op)
                if rn and ind == "IAE":
                    narx_runs.append((ref, rm, rn))
                if rl and ind == "IAE":
                    lstm_runs.append((ref, rm, rl))
        self.tables.append(t)
        if narx_runs:
            self.seed004_narx(narx_runs)
        if lstm_runs:
            self.seed004_lstm(lstm_runs)
        t6 = Table("Seed 004, Table 6 - MPC tracking sinusoids away from the training frequency "
                   "(PID: ours only, the paper has none)",
                   ["Reference", "max err paper", "max err MPC ours", "max err PID ours", "RMSE paper",
                    "RMSE MPC ours", "RMSE PID ours"], "(um)")
        for ref, pmax, prmse in SEED004_T6:
            rm = self.get("004", ref, "6", "MPC")
            rp = self.get("004", ref, "6", "PID")
            mm = rm["m"] if rm else None
            mp = rp["m"] if rp else None
            t6.add(ref, f(pmax), self.ours("004", f"{ref} MPC", mm and mm["max_abs_error_m"] * UM, pmax,
                                           "max error", rm),
                   f(mp["max_abs_error_m"] * UM) if mp else "-", f(prmse),
                   self.ours("004", f"{ref} MPC", mm and mm["rmse_m"] * UM, prmse, "RMSE", rm),
                   f(mp["rmse_m"] * UM) if mp else "-")
            if mm and mp:
                self.order(f"seed 004, Table 6, {ref}: MPC beats PID on max error and RMSE "
                           f"({f(mm['max_abs_error_m'] * UM)} < {f(mp['max_abs_error_m'] * UM)}, "
                           f"{f(mm['rmse_m'] * UM)} < {f(mp['rmse_m'] * UM)} um)",
                           mm["max_abs_error_m"] < mp["max_abs_error_m"] and mm["rmse_m"] < mp["rmse_m"])
        self.tables.append(t6)
        self.seed004_floor()

    def seed004_floor(self):
        """Tables 7 and 6's RMSE against the noise floor: the same loops holding a constant
        reference (seed004_*_noise_floor.ini), measured in the same report."""
        fm, fp = self.get("004", "Noise floor", "7", "MPC"), self.get("004", "Noise floor", "7", "PID")
        if not fm and not fp:
            return
        floor = {c: r["m"]["rmse_m"] * UM if r else None for c, r in (("MPC", fm), ("PID", fp))}
        held = self.reference_um("004", "Noise floor", "MPC", "7") if fm else None
        t = Table(f"Seed 004 - tracking against the noise floor (the same loops holding "
                  f"{f(held[1], 3) if held else '19.7'} um, same run)",
                  ["Reference", "RMSE MPC ours (ARX)", "MPC / floor", "RMSE PID ours", "PID / floor"],
                  "(um; the floor is what the 1 nm sensor noise leaves of a constant reference; the goal "
                  "is RMSE within 3x the floor)")
        t.add("noise floor", f(floor["MPC"]) if floor["MPC"] is not None else "-", "1",
              f(floor["PID"]) if floor["PID"] is not None else "-", "1")
        for table, refs in (("7", SEED004_T7_REFS), ("6", [r for r, _, _ in SEED004_T6])):
            for ref in refs:
                cells = []
                for column in ("MPC", "PID"):
                    r = self.get("004", ref, table, column)
                    v = r["m"]["rmse_m"] * UM if r else None
                    cells += [f(v) if v is not None else "-",
                              f"{v / floor[column]:.1f}x" if v is not None and floor[column] else "-"]
                t.add(f"Table {table}, {ref}", *cells)
        self.tables.append(t)


def _seed004_narx(self, runs):
    """The NARX network on held-out data beside the paper's, and the step time of both
    MPC variants on Table 7's runs."""
    s = runs[0][2]["m"].get("narx")
    t = Table("Seed 004 - the NARX model: prediction on held-out data (the last tenth of its identification "
              "log, 70/20/10 split) and the MPC step time",
              ["", "paper", "ours"],
              "(um; step time: the controller's status step_time_us, the control law plus publishing the command, "
              "median / p99 over each run, wall time on a shared machine)")
    if s:
        t.add(f"network", "2 x 200 FC + LSTM 100", f"MLP {'-'.join(str(n) for n in s['sizes'])} "
              f"({s['parameters']} parameters)")
        t.add("rows train / validation / test", "70/20/10 of 20 s", "/".join(str(n) for n in s["split"]))
        t.add("prediction RMSE y(k+1)", f(SEED004_NARX_RMSE_UM),
              self.ours("004", "NARX prediction", s["test_rmse_um"], SEED004_NARX_RMSE_UM, "RMSE um", runs[0][2]))
        t.add("prediction max abs(e) y(k+1)", f(SEED004_NARX_MAX_UM),
              self.ours("004", "NARX prediction", s["test_max_um"], SEED004_NARX_MAX_UM, "max um", runs[0][2]))
        t.add(f"prediction RMSE / max y(k+1..k+{s['horizon']})", "-",
              f"{f(s['test_horizon_rmse_um'])} / {f(s['test_horizon_max_um'])}")
    for ref, rm, rn in runs:
        cells = []
        for r in (rm, rn):
            cells.append(f"{r['m']['step_median_us']:.1f} / {r['m']['step_p99_us']:.1f} us" if r else "-")
        t.add(f"step time {ref}: ARX MPC | NARX MPC", "-", f"{cells[0]} | {cells[1]}")
    self.tables.append(t)


Report.seed004_narx = _seed004_narx


def _seed004_lstm(self, runs):
    """Seed 004's dense + LSTM network (JAX) on held-out data beside the paper's, and the
    LSTM MPC's step time on Table 7's runs."""
    s = runs[0][2]["m"].get("lstm")
    t = Table("Seed 004 - the LSTM NARX model (tools/train_lstm_narx.py, JAX): one-step prediction on held-out "
              "data (the last tenth of its identification log, 70/20/10 split) and the MPC step time",
              ["", "paper", "ours"],
              "(um; series-parallel from rest over the whole log; step time: the controller's status "
              "step_time_us, median / p99 over each lockstep run on a shared machine, against Ts = 1 ms)")
    if s:
        t.add("network", "2 x 200 FC + LSTM 100", f"{' + '.join(str(n) for n in s['dense'])} FC + LSTM "
              f"{s['lstm_units']} ({s['parameters']} parameters), inputs {s['inputs']}")
        t.add("rows train / validation / test", "70/20/10 of 20 s", "/".join(str(n) for n in s["split"]))
        t.add("training", "SGDM, 400 epochs", f"JAX {s['jax_version']}, Adam, {s['epochs']} epochs "
              f"(best {s['best_epoch']}, early stopping on validation), {s['train_s']:.0f} s")
        t.add("prediction RMSE y(k+1)", f(SEED004_NARX_RMSE_UM),
              self.ours("004", "LSTM prediction", s["test_rmse_um"], SEED004_NARX_RMSE_UM, "RMSE um", runs[0][2]))
        t.add("prediction max abs(e) y(k+1)", f(SEED004_NARX_MAX_UM),
              self.ours("004", "LSTM prediction", s["test_max_um"], SEED004_NARX_MAX_UM, "max um", runs[0][2]))
    for ref, _, rl in runs:
        t.add(f"step time {ref}: LSTM MPC", "-",
              f"{rl['m']['step_median_us']:.0f} / {rl['m']['step_p99_us']:.0f} us")
    self.tables.append(t)


Report.seed004_lstm = _seed004_lstm


def render(results, ident_data):
    """(text, markdown, orderings) for the results present."""
    rep = Report(results)
    seeds = {r["exp"].seed for r in results.values()}
    for s in ("000", "001", "003", "004"):
        if s in seeds:
            getattr(rep, f"seed{s}")()
    text = "\n".join(t.text() for t in rep.tables)
    md = "## Tables\n\nOurs beside the paper's; a number of ours worse than the paper's is marked *.\n\n"
    md += "".join(t.markdown() for t in rep.tables)
    lines = ["Orderings the papers claim:"] + [f"  {'ok     ' if ok else 'NOT MET'} {s}" for s, ok in rep.orderings]
    text += "\n" + "\n".join(lines) + "\n"
    md += "## Orderings\n\n" + "".join(f"- {'ok' if ok else '**NOT MET**'}: {s}\n" for s, ok in rep.orderings)
    if rep.fits:
        text += "\nIdentified from the logged identification runs:\n" + "".join(
            f"  {p[0].split('/')[-1]} -> {p[1]}: {v}\n" for p, v in sorted(rep.fits.items()))
        md += "\n## Identified models\n\n" + "".join(f"- `{p[0].split('/')[-1]}` -> {p[1]}: {v}\n" for p, v in
                                                     sorted(rep.fits.items()))
    if rep.worse:
        groups = {}
        for w, why in rep.worse:
            groups.setdefault(why or "no reason recorded (worse_because in the experiment file)", []).append(w)
        text += "\nWhere ours is worse than the paper's (*):\n" + "".join(
            "".join(f"  {w}\n" for w in ws) + f"    why: {why}\n" for why, ws in groups.items())
        md += "\n## Where ours is worse than the paper's\n\n" + "".join(
            "".join(f"- {w}\n" for w in ws) + f"\n  Why: {why}\n\n" for why, ws in groups.items())
    return text, md, rep.orderings
