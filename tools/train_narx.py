#!/usr/bin/env python3
"""Trains a NARX model of the actuator (seed 004, docs/papers.md) on a logged run and writes the
weights file controller/narx.c reads (the format is in controller/narx.h).

Seed 004, Eq. (2): [y(k+1) .. y(k+Np)] = f[y(k) .. y(k-ny), u(k+Np-1) .. u(k) .. u(k-nu)],
series-parallel (measured y in the inputs), with the displacement derivative as an
input ("inputs voltage and displacement derivative"). The network is a multilayer
perceptron (tanh hidden layers, linear output) that predicts the increments
y(k+i) - y(k); --horizon 1 gives the one-step model of Eq. (1), which the MPC adapter
iterates. Seed 004 uses 2 fully connected layers of 200 and an LSTM layer of 100; this
tool starts with a small MLP (no LSTM: numpy only, and see the report in
tools/narx_compare.py for what the MLP reaches).

Data: --log (an LCM event log; PYTHONPATH must hold the generated pea types) or --csv
(tools/identify_from_log.py --csv-only output: t_s,u_V,y_m with u = command(k), y =
sensor(k+1)). Split in time order, 70/20/10 (seed 004, Table 4): training,
validation (keeps the best epoch), test (reported). Training: mini-batch Adam on the
mean squared error of the normalised increments; seed 004 uses SGD with momentum,
learning rate 0.01, mini-batch 1300, 400 epochs (Table 4), the defaults here but
for the optimiser.

Prints the RMSE curve (every --print-every epochs; all of it with --curve CSV) and, on
the test part, RMSE and maximum error of y(k+1) and over the horizon, in um.
numpy only."""
import argparse
import math
import sys

import numpy as np

FORMAT_VERSION = 1


# ---- data -------------------------------------------------------------------------

def series_from_csv(path):
    """(u, y, Ts) aligned by sample: u[k] = command answering sensor k, y[k] = sensor k.
    The CSV rows hold (t(k+1), u(k), y(k+1)) (identify_from_log.py --csv-only), consecutive samples."""
    with open(path) as f:
        lines = [ln for ln in f if ln.strip() and not ln.startswith("#")]
    head = [h.strip() for h in lines[0].split(",")]
    if not {"t_s", "u_V", "y_m"} <= set(head):
        raise SystemExit(f"train_narx: {path} needs a header line t_s,u_V,y_m")
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    t, u, y = (data[:, head.index(c)] for c in ("t_s", "u_V", "y_m"))
    if len(t) < 10:
        raise SystemExit(f"train_narx: only {len(t)} rows in {path}")
    dt = np.diff(t)
    Ts = float(np.median(dt))
    if np.any(np.abs(dt - Ts) > 1e-6 * Ts + 1e-12):
        raise SystemExit(f"train_narx: {path} is not evenly sampled (decimated or with gaps): "
                         "use tools/identify_from_log.py --csv-only on a run without lost samples")
    # y(k) is row k-1's y, u(k) is row k's u.
    return u[1:].copy(), y[:-1].copy(), Ts


def series_from_log(path, prefix="PEA_", accept_torn=False):
    import os
    import pea
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import loop_log
    u, y, t = {}, {}, {}
    try:
        log = list(loop_log.events(path, accept_torn=accept_torn))
    except loop_log.LogError as err:
        raise SystemExit(f"train_narx: {err}") from None
    for ev in log:
        if ev.channel == prefix + "COMMAND":
            m = pea.command_t.decode(ev.data)
            u.setdefault(m.sample_index, m.voltage_V[0] if m.enable else None)
        elif ev.channel == prefix + "SENSOR":
            m = pea.sensor_t.decode(ev.data)
            y[m.sample_index], t[m.sample_index] = m.position_m[0], m.t_s
    ks = [k for k in sorted(y) if u.get(k) is not None]
    if len(ks) < 10:
        raise SystemExit(f"train_narx: only {len(ks)} (sensor, command) pairs in {path}")
    # the longest run of consecutive sample indices
    best, start = (0, 0), 0
    for i in range(1, len(ks) + 1):
        if i == len(ks) or ks[i] != ks[i - 1] + 1:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = i
    ks = ks[best[0]:best[1]]
    Ts = float(np.median(np.diff([t[k] for k in ks])))
    return np.array([u[k] for k in ks]), np.array([y[k] for k in ks]), Ts


class Layout:
    """Which samples form one network input (controller/narx.h)."""

    def __init__(self, n_past_y, n_past_u, horizon, derivative_input, Ts):
        self.ny, self.nu, self.np, self.deriv, self.Ts = n_past_y, n_past_u, horizon, int(derivative_input), Ts
        if self.deriv and self.ny < 2:
            raise SystemExit("train_narx: --derivative needs --past-y >= 2")

    @property
    def n_inputs(self):
        return self.np + self.nu + self.ny + self.deriv

    def first_k(self):
        return max(self.ny - 1, self.nu)

    def rows(self, u, y):
        """(X raw inputs, Y targets y(k+1..k+Np) absolute, y(k)) for every valid k."""
        k = np.arange(self.first_k(), len(y) - self.np)
        cols = [u[k + i] for i in range(self.np)]             # u(k) .. u(k+Np-1)
        cols += [u[k - 1 - i] for i in range(self.nu)]        # u(k-1) .. u(k-nu)
        cols += [y[k - i] for i in range(self.ny)]            # y(k) .. y(k-ny+1)
        if self.deriv:
            cols.append((y[k] - y[k - 1]) / self.Ts)
        X = np.stack(cols, axis=1)
        Y = np.stack([y[k + 1 + i] for i in range(self.np)], axis=1)
        return X, Y, y[k]


def split_70_20_10(n):
    a, b = int(round(0.7 * n)), int(round(0.9 * n))
    return slice(0, a), slice(a, b), slice(b, n)


# ---- the network ------------------------------------------------------------------

class Narx:
    def __init__(self, layout, sizes, rng):
        self.layout = layout
        self.sizes = sizes
        self.W = [rng.normal(0.0, math.sqrt(1.0 / sizes[i]), (sizes[i + 1], sizes[i])) for i in range(len(sizes) - 1)]
        self.b = [np.zeros(sizes[i + 1]) for i in range(len(sizes) - 1)]
        self.in_mean = np.zeros(sizes[0])
        self.in_scale = np.ones(sizes[0])
        self.out_mean = np.zeros(sizes[-1])
        self.out_scale = np.ones(sizes[-1])

    def normalise_from(self, X, D):
        self.in_mean = X.mean(axis=0)
        s = X.std(axis=0)
        self.in_scale = np.where(s > 0, s, 1.0)
        self.out_mean = D.mean(axis=0)
        s = D.std(axis=0)
        self.out_scale = np.where(s > 0, s, 1.0)

    def forward(self, Z):
        """Normalised inputs (n, n_0) -> normalised outputs, and the activations."""
        acts = [Z]
        h = Z
        for i, (W, b) in enumerate(zip(self.W, self.b)):
            a = h @ W.T + b
            h = np.tanh(a) if i + 1 < len(self.W) else a
            acts.append(h)
        return h, acts

    def predict(self, X):
        """Raw inputs (n, n_0) -> y(k+1..k+Np) [m], as narx_predict computes it."""
        Z = (X - self.in_mean) / self.in_scale
        out, _ = self.forward(Z)
        y_k = X[:, self.layout.np + self.layout.nu]
        return y_k[:, None] + self.out_mean + self.out_scale * out

    def gradients(self, Z, T):
        out, acts = self.forward(Z)
        err = out - T
        g = 2.0 * err / err.size
        gW, gb = [None] * len(self.W), [None] * len(self.W)
        for i in reversed(range(len(self.W))):
            gW[i] = g.T @ acts[i]
            gb[i] = g.sum(axis=0)
            if i > 0:
                g = (g @ self.W[i]) * (1.0 - acts[i] ** 2)
        return float(np.mean(err ** 2)), gW, gb

    def params(self):
        return self.W + self.b

    def copy_params(self):
        return [p.copy() for p in self.params()]

    def set_params(self, ps):
        n = len(self.W)
        self.W = [p.copy() for p in ps[:n]]
        self.b = [p.copy() for p in ps[n:]]


def vec(v):
    """Numbers as a weights file writes them: space-separated, 17 digits (float64 round trip)."""
    return " ".join(f"{x:.17g}" for x in np.ravel(v))


def write_weights(net, path, note):
    L = net.layout

    with open(path, "w") as f:
        f.write(f"# NARX weights for controller/narx.c, written by tools/train_narx.py\n# {note}\n")
        f.write(f"narx {FORMAT_VERSION}\nsample_period_s {L.Ts:.17g}\nn_past_y {L.ny}\nn_past_u {L.nu}\n"
                f"horizon {L.np}\nderivative_input {L.deriv}\nlayers {len(net.W)}\n"
                f"sizes {' '.join(str(s) for s in net.sizes)}\n")
        f.write(f"input_mean {vec(net.in_mean)}\ninput_scale {vec(net.in_scale)}\n")
        f.write(f"output_mean {vec(net.out_mean)}\noutput_scale {vec(net.out_scale)}\n")
        for i, (W, b) in enumerate(zip(net.W, net.b)):
            f.write(f"W {i + 1}\n")
            for row in W:
                f.write(vec(row) + "\n")
            f.write(f"b {i + 1} {vec(b)}\n")


class WeightTokens:
    """The whitespace-separated tokens of a weights file ('#' comments dropped), read in
    order: key(k) takes one that must be k, nums(n) the next n as numbers (an array)."""

    def __init__(self, path):
        self.path, toks = path, []
        with open(path) as f:
            for line in f:
                toks += line.split("#", 1)[0].split()
        self.it = iter(toks)

    def key(self, k):
        t = next(self.it)
        if t != k:
            raise ValueError(f"{self.path}: expected {k}, found {t}")

    def nums(self, n):
        return np.array([float(next(self.it)) for _ in range(n)])

    def num(self):
        return float(next(self.it))


def read_weights(path):
    """The network a weights file holds (for tools/narx_compare.py and the tests)."""
    tok = WeightTokens(path)
    key, num = tok.key, tok.num

    key("narx")
    if int(num()) != FORMAT_VERSION:
        raise ValueError(f"{path}: unknown version")
    key("sample_period_s"); Ts = num()
    key("n_past_y"); ny = int(num())
    key("n_past_u"); nu = int(num())
    key("horizon"); hp = int(num())
    key("derivative_input"); deriv = int(num())
    key("layers"); nl = int(num())
    key("sizes"); sizes = [int(num()) for _ in range(nl + 1)]
    net = Narx(Layout(ny, nu, hp, deriv, Ts), sizes, np.random.default_rng(0))
    key("input_mean"); net.in_mean = np.array([num() for _ in range(sizes[0])])
    key("input_scale"); net.in_scale = np.array([num() for _ in range(sizes[0])])
    key("output_mean"); net.out_mean = np.array([num() for _ in range(sizes[-1])])
    key("output_scale"); net.out_scale = np.array([num() for _ in range(sizes[-1])])
    for i in range(nl):
        key("W"); key(str(i + 1))
        net.W[i] = np.array([num() for _ in range(sizes[i + 1] * sizes[i])]).reshape(sizes[i + 1], sizes[i])
        key("b"); key(str(i + 1))
        net.b[i] = np.array([num() for _ in range(sizes[i + 1])])
    return net


def errors_um(net, X, Y):
    """RMSE and max |error| of y(k+1) and over the whole horizon, um."""
    E = (net.predict(X) - Y) * 1e6
    return (float(np.sqrt(np.mean(E[:, 0] ** 2))), float(np.max(np.abs(E[:, 0]))),
            float(np.sqrt(np.mean(E ** 2))), float(np.max(np.abs(E))))


def train(net, X, Y, yk, parts, epochs, batch, lr, rng, print_every, curve):
    tr, va, _ = parts
    D = Y - yk[:, None]
    net.normalise_from(X[tr], D[tr])
    Z = (X - net.in_mean) / net.in_scale
    T = (D - net.out_mean) / net.out_scale
    ps = net.params()
    m = [np.zeros_like(p) for p in ps]
    v = [np.zeros_like(p) for p in ps]
    b1, b2, step = 0.9, 0.999, 0
    best = (math.inf, net.copy_params(), 0)
    idx = np.arange(tr.start, tr.stop)
    rows = []
    for epoch in range(1, epochs + 1):
        rng.shuffle(idx)
        rate = lr * 0.5 * (1.0 + math.cos(math.pi * (epoch - 1) / epochs))  # cosine decay
        for s in range(0, len(idx), batch):
            j = idx[s:s + batch]
            _, gW, gb = net.gradients(Z[j], T[j])
            step += 1
            ps = net.params()
            for i, (p, g) in enumerate(zip(ps, gW + gb)):
                m[i] = b1 * m[i] + (1 - b1) * g
                v[i] = b2 * v[i] + (1 - b2) * g * g
                p -= rate * (m[i] / (1 - b1 ** step)) / (np.sqrt(v[i] / (1 - b2 ** step)) + 1e-8)
        r_tr = errors_um(net, X[tr], Y[tr])
        r_va = errors_um(net, X[va], Y[va])
        rows.append((epoch, r_tr[0], r_va[0], r_va[2]))
        if r_va[2] < best[0]:
            best = (r_va[2], net.copy_params(), epoch)
        if print_every and (epoch % print_every == 0 or epoch == 1):
            print(f"epoch {epoch:5d}  RMSE y(k+1) um: train {r_tr[0]:.4g}  validation {r_va[0]:.4g}"
                  f"  (horizon {r_va[2]:.4g})")
    net.set_params(best[1])
    if curve:
        with open(curve, "w") as f:
            f.write("epoch,train_rmse_um,validation_rmse_um,validation_horizon_rmse_um\n")
            for r in rows:
                f.write(f"{r[0]},{r[1]:.9g},{r[2]:.9g},{r[3]:.9g}\n")
    return best[2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--log", help="LCM event log of the excitation run")
    src.add_argument("--csv", help="t_s,u_V,y_m CSV (tools/identify_from_log.py --csv-only)")
    ap.add_argument("--prefix", default="PEA_", help="channel prefix of --log")
    ap.add_argument("--accept-torn", action="store_true",
                    help="use a --log that LCM's reader stops in before its end, up to the tear (default: refuse)")
    ap.add_argument("--from-s", type=float, default=0.0, help="drop samples before this time")
    ap.add_argument("-o", "--out", required=True, help="weights file to write")
    ap.add_argument("--past-y", type=int, default=2, help="ny: y(k) .. y(k-ny+1) (default 2)")
    ap.add_argument("--past-u", type=int, default=2, help="nu: u(k-1) .. u(k-nu) (default 2)")
    ap.add_argument("--horizon", type=int, default=6, help="Np outputs (seed 004's MPC: 6; 1: Eq. (1))")
    ap.add_argument("--no-derivative", action="store_true", help="leave out the displacement derivative input")
    ap.add_argument("--hidden", default="32,32", help="hidden layer widths (seed 004: 200,200 + LSTM 100)")
    ap.add_argument("--epochs", type=int, default=400, help="seed 004: 400")
    ap.add_argument("--batch", type=int, default=1300, help="mini-batch size (seed 004: 1300)")
    ap.add_argument("--learning-rate", type=float, default=0.01, help="initial (seed 004: 0.01)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--print-every", type=int, default=50)
    ap.add_argument("--curve", help="CSV of the RMSE per epoch")
    ap.add_argument("--predictions", help="CSV of the test part: inputs and predicted y(k+1..k+Np) [m]")
    ap.add_argument("--summary", help="JSON of the split, the network and the test errors (for tools/report.py)")
    args = ap.parse_args(argv)

    if args.log:
        u, y, Ts = series_from_log(args.log, args.prefix, args.accept_torn)
    else:
        u, y, Ts = series_from_csv(args.csv)
    first = int(round(args.from_s / Ts))
    u, y = u[first:], y[first:]
    layout = Layout(args.past_y, args.past_u, args.horizon, not args.no_derivative, Ts)
    X, Y, yk = layout.rows(u, y)
    parts = split_70_20_10(len(X))
    hidden = [int(h) for h in args.hidden.split(",") if h.strip()]
    rng = np.random.default_rng(args.seed)
    net = Narx(layout, [layout.n_inputs] + hidden + [layout.np], rng)
    n_par = sum(p.size for p in net.params())
    print(f"train_narx: {len(u)} samples at {1 / Ts:g} Hz ({len(u) * Ts:g} s), {len(X)} rows "
          f"split 70/20/10; MLP {'-'.join(str(s) for s in net.sizes)} ({n_par} parameters)")
    best_epoch = train(net, X, Y, yk, parts, args.epochs, args.batch, args.learning_rate, rng,
                       args.print_every, args.curve)
    te = parts[2]
    r1, m1, rh, mh = errors_um(net, X[te], Y[te])
    print(f"train_narx: best validation at epoch {best_epoch}; test ({te.stop - te.start} rows): "
          f"y(k+1) RMSE {r1:.4g} um, max {m1:.4g} um; horizon 1..{layout.np} RMSE {rh:.4g} um, max {mh:.4g} um "
          f"(seed 004: RMSE 0.0289, max 0.178 um)")
    if args.summary:
        import json
        with open(args.summary, "w") as f:
            json.dump({"samples": len(u), "sample_period_s": Ts, "rows": len(X),
                       "split": [parts[0].stop - parts[0].start, parts[1].stop - parts[1].start, te.stop - te.start],
                       "sizes": net.sizes, "parameters": int(n_par), "epochs": args.epochs, "best_epoch": best_epoch,
                       "horizon": layout.np, "test_rmse_um": r1, "test_max_um": m1,
                       "test_horizon_rmse_um": rh, "test_horizon_max_um": mh}, f, indent=1)
    write_weights(net, args.out, f"{'-'.join(str(s) for s in net.sizes)} MLP, test RMSE y(k+1) {r1:.4g} um, "
                  f"max {m1:.4g} um; from {args.log or args.csv}")
    if args.predictions:
        P = net.predict(X[te])
        with open(args.predictions, "w") as f:
            f.write(f"# test rows: {layout.np} future u, {layout.nu} past u [V], {layout.ny} past y [m], "
                    f"then {layout.np} predicted y [m]\n")
            for x, p in zip(X[te], P):
                vals = list(x[:layout.np + layout.nu + layout.ny]) + list(p)
                f.write(",".join(f"{val:.17g}" for val in vals) + "\n")
    print(f"train_narx: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
