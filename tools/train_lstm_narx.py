#!/usr/bin/env python3
"""Trains seed 004's NARX network (docs/papers.md, Sec. 3, Fig. 4) with JAX and optax on a logged
run and writes the weights file controller/lstm_narx.cpp reads (format: controller/lstm_narx.h).

The network: inputs voltage u(k) [V] and displacement derivative (y(k) - y(k-1)) / Ts
[m/s] ("the voltage applied to the PEA and the derivative of the displacement signal",
seed 004 Sec. 3), --dense fully connected tanh layers (seed 004: 2 x 200), one LSTM layer
of --lstm units (seed 004: 100), a linear output: the increment y(k+1) - y(k), added to
the measured y(k) (series-parallel, seed 004 Fig. 3).

Data: --log or --csv as tools/train_narx.py reads them (its readers are used). Split in
time order 70/20/10 (seed 004, Table 4): training, validation (early stopping: the best
validation epoch is kept, training stops after --patience evaluations without a better
one), test (reported). Training: truncated back-propagation through time on windows of
--window samples of the training part (the first --warmup of each only set the state),
mini-batches of --batch windows, Adam (optax) with a cosine-decayed learning rate, in
float32; seeds fixed (--seed: initial weights, window order). Evaluation runs the whole
series from rest in float64, as the controller does, and reports the one-step RMSE and
maximum error on each part (seed 004: test RMSE 0.0289 um, max 0.178 um).

--predictions writes, for every sample, the inputs and the float64 forward pass of JAX on
the exported weights (the reference of tests/narx/test_lstm_narx.c); --curve the loss
curve; --summary a JSON for tools/report.py."""
import argparse
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import train_narx  # noqa: E402  (series_from_log, series_from_csv, split_70_20_10)

FORMAT_VERSION = 1


def import_jax():
    import jax
    jax.config.update("jax_enable_x64", True)  # float64 for the reference forward pass
    jax.config.update("jax_platforms", "cpu")
    import jax.numpy as jnp
    import optax
    return jax, jnp, optax


# ---- data -------------------------------------------------------------------------

INPUTS = {"u,dy": 2, "u,dy,y": 3}


def rows(u, y, Ts, n_inputs=2):
    """Raw inputs X (n, n_inputs) = [u(k), (y(k) - y(k-1)) / Ts (, y(k))], y(k), y(k-1) and
    the target y(k+1), for k = 1 .. len(y) - 2."""
    k = np.arange(1, len(y) - 1)
    cols = [u[k], (y[k] - y[k - 1]) / Ts] + ([y[k]] if n_inputs == 3 else [])
    return np.stack(cols, axis=1), y[k], y[k - 1], y[k + 1]


# ---- the network ------------------------------------------------------------------

def init_params(sizes, units, rng, n_inputs=2):
    """Dense: normal(0, 1/fan_in); LSTM: uniform(+-1/sqrt(H)), forget-gate bias 1."""
    p = {"dense": []}
    prev = n_inputs
    for n in sizes:
        p["dense"].append((rng.normal(0.0, math.sqrt(1.0 / prev), (n, prev)), np.zeros(n)))
        prev = n
    s = 1.0 / math.sqrt(units)
    b = np.zeros(4 * units)
    b[units:2 * units] = 1.0
    p["lstm_W"] = rng.uniform(-s, s, (4 * units, prev))
    p["lstm_U"] = rng.uniform(-s, s, (4 * units, units))
    p["lstm_b"] = b
    p["out_W"] = rng.normal(0.0, 0.1 / math.sqrt(units), units)
    p["out_b"] = np.zeros(())
    return p


def make_model(jax, jnp):
    def cell(p, carry, z):
        """One sample for a batch: z (B, n_inputs) normalised inputs -> normalised increment (B,)."""
        h, c = carry
        a = z
        for W, b in p["dense"]:
            a = jnp.tanh(a @ W.T + b)
        g = a @ p["lstm_W"].T + h @ p["lstm_U"].T + p["lstm_b"]
        i, f, gg, o = jnp.split(g, 4, axis=-1)
        c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(gg)
        h = jax.nn.sigmoid(o) * jnp.tanh(c)
        return (h, c), h @ p["out_W"] + p["out_b"]

    def run(p, Z):
        """Z (T, B, n_inputs) from rest -> outputs (T, B)."""
        B = Z.shape[1]
        H = p["lstm_U"].shape[1]
        zero = jnp.zeros((B, H), dtype=Z.dtype)
        _, out = jax.lax.scan(lambda carry, z: cell(p, carry, z), (zero, zero), Z)
        return out

    return run


class Normaliser:
    def __init__(self, X, D):
        self.in_mean, self.in_scale = X.mean(axis=0), X.std(axis=0)
        self.in_scale = np.where(self.in_scale > 0, self.in_scale, 1.0)
        self.out_mean, self.out_scale = float(D.mean()), float(D.std()) or 1.0


def to_numpy64(p):
    return {"dense": [(np.asarray(W, np.float64), np.asarray(b, np.float64)) for W, b in p["dense"]],
            **{k: np.asarray(v, np.float64) for k, v in p.items() if k != "dense"}}


def write_weights(path, p, norm, Ts, note):
    vec = train_narx.vec

    with open(path, "w") as f:
        f.write(f"# LSTM NARX weights for controller/lstm_narx.cpp, written by tools/train_lstm_narx.py\n# {note}\n")
        f.write(f"lstm_narx {FORMAT_VERSION}\nsample_period_s {Ts:.17g}\ninputs {len(norm.in_mean)}\ndense_layers {len(p['dense'])}\n"
                f"dense_sizes {' '.join(str(W.shape[0]) for W, _ in p['dense'])}\n"
                f"lstm_units {p['lstm_U'].shape[1]}\n")
        f.write(f"input_mean {vec(norm.in_mean)}\ninput_scale {vec(norm.in_scale)}\n"
                f"output_mean {norm.out_mean:.17g}\noutput_scale {norm.out_scale:.17g}\n")
        for i, (W, b) in enumerate(p["dense"]):
            f.write(f"W {i + 1}\n" + "\n".join(vec(r) for r in W) + f"\nb {i + 1} {vec(b)}\n")
        for name in ("lstm_W", "lstm_U"):
            f.write(f"{name}\n" + "\n".join(vec(r) for r in p[name]) + "\n")
        f.write(f"lstm_b {vec(p['lstm_b'])}\nout_W {vec(p['out_W'])}\nout_b {float(p['out_b']):.17g}\n")


def read_weights(path):
    """(params in float64, Normaliser-like, Ts) from a weights file (for the tests' numpy checks)."""
    tok = train_narx.WeightTokens(path)
    key, nums = tok.key, tok.nums

    key("lstm_narx")
    if int(nums(1)[0]) != FORMAT_VERSION:
        raise ValueError(f"{path}: unknown version")
    key("sample_period_s"); Ts = float(nums(1)[0])
    key("inputs"); n_in = int(nums(1)[0])
    key("dense_layers"); D = int(nums(1)[0])
    key("dense_sizes"); sizes = [int(v) for v in nums(D)]
    key("lstm_units"); H = int(nums(1)[0])
    norm = Normaliser.__new__(Normaliser)
    key("input_mean"); norm.in_mean = nums(n_in)
    key("input_scale"); norm.in_scale = nums(n_in)
    key("output_mean"); norm.out_mean = float(nums(1)[0])
    key("output_scale"); norm.out_scale = float(nums(1)[0])
    p, prev = {"dense": []}, n_in
    for i, n in enumerate(sizes):
        key("W"); key(str(i + 1)); W = nums(n * prev).reshape(n, prev)
        key("b"); key(str(i + 1)); p["dense"].append((W, nums(n)))
        prev = n
    key("lstm_W"); p["lstm_W"] = nums(4 * H * prev).reshape(4 * H, prev)
    key("lstm_U"); p["lstm_U"] = nums(4 * H * H).reshape(4 * H, H)
    key("lstm_b"); p["lstm_b"] = nums(4 * H)
    key("out_W"); p["out_W"] = nums(H)
    key("out_b"); p["out_b"] = float(nums(1)[0])
    return p, norm, Ts


def numpy_step(p, norm, Ts, h, c, u_V, y_m, y_prev_m):
    """One sample in numpy for a batch (h, c: (B, H); u, y, y_prev: (B,)) -> (h, c, y(k+1))."""
    cols = [u_V, (y_m - y_prev_m) / Ts] + ([y_m] if len(norm.in_mean) == 3 else [])
    X = np.stack(cols, axis=-1)
    a = (X - norm.in_mean) / norm.in_scale
    for W, b in p["dense"]:
        a = np.tanh(a @ W.T + b)
    g = a @ p["lstm_W"].T + h @ p["lstm_U"].T + p["lstm_b"]
    i, f, gg, o = np.split(g, 4, axis=-1)
    sig = lambda z: 1.0 / (1.0 + np.exp(-z))  # noqa: E731
    c = sig(f) * c + sig(i) * np.tanh(gg)
    h = sig(o) * np.tanh(c)
    return h, c, y_m + norm.out_mean + norm.out_scale * (h @ p["out_W"] + p["out_b"])


def n_parameters(p):
    return int(sum(np.size(W) + np.size(b) for W, b in p["dense"]) +
               sum(np.size(p[k]) for k in ("lstm_W", "lstm_U", "lstm_b", "out_W", "out_b")))


def errors_um(pred, target):
    e = (pred - target) * 1e6
    return float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--log", help="LCM event log of the excitation run")
    src.add_argument("--csv", help="t_s,u_V,y_m CSV (tools/identify_from_log.py --csv-only)")
    ap.add_argument("--prefix", default="PEA_", help="channel prefix of --log")
    ap.add_argument("--accept-torn", action="store_true", help="use a torn --log up to the tear")
    ap.add_argument("--from-s", type=float, default=0.0, help="drop samples before this time")
    ap.add_argument("-o", "--out", help="weights file to write (required unless --evaluate)")
    ap.add_argument("--evaluate", metavar="WEIGHTS", help="no training: the errors (and --predictions) of this "
                                                          "weights file on the log, by JAX's forward pass")
    ap.add_argument("--dense", default="200,200", help="fully connected widths (seed 004: 200,200)")
    ap.add_argument("--inputs", choices=sorted(INPUTS), default="u,dy",
                    help="u,dy: seed 004's voltage and displacement derivative (default); u,dy,y: and y(k), "
                         "the measured displacement the increment is added to")
    ap.add_argument("--lstm", type=int, default=100, help="LSTM units (seed 004: 100)")
    ap.add_argument("--epochs", type=int, default=200, help="at most (early stopping ends sooner)")
    ap.add_argument("--window", type=int, default=250, help="samples per training window, after the warm-up")
    ap.add_argument("--warmup", type=int, default=50, help="samples that only set a window's state")
    ap.add_argument("--batch", type=int, default=16, help="windows per mini-batch")
    ap.add_argument("--learning-rate", type=float, default=2e-3, help="initial (cosine decay to 0)")
    ap.add_argument("--eval-every", type=int, default=5, help="epochs between validation runs")
    ap.add_argument("--patience", type=int, default=8, help="validation runs without a better one before stopping")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--curve", help="CSV: epoch, training loss, validation RMSE [um]")
    ap.add_argument("--predictions", help="CSV of every sample: part, inputs, JAX float64 prediction")
    ap.add_argument("--summary", help="JSON of the split, network, timing and errors (tools/report.py)")
    args = ap.parse_args(argv)
    if not args.out and not args.evaluate:
        ap.error("-o/--out is required (unless --evaluate)")

    t_import = time.perf_counter()
    jax, jnp, optax = import_jax()
    t_import = time.perf_counter() - t_import
    if args.log:
        u, y, Ts = train_narx.series_from_log(args.log, args.prefix, args.accept_torn)
    else:
        u, y, Ts = train_narx.series_from_csv(args.csv)
    first = int(round(args.from_s / Ts))
    u, y = u[first:], y[first:]
    n_in = INPUTS[args.inputs]
    if args.evaluate:
        p_eval, norm_eval, _ = read_weights(args.evaluate)
        n_in = len(norm_eval.in_mean)
        args.inputs = next(k for k, v in INPUTS.items() if v == n_in)
    X, yk, yprev, ynext = rows(u, y, Ts, n_in)
    tr, va, te = train_narx.split_70_20_10(len(X))
    sizes = [int(s) for s in args.dense.split(",") if s.strip()]
    if args.evaluate:
        sizes, args.lstm = [W.shape[0] for W, _ in p_eval["dense"]], p_eval["lstm_U"].shape[1]
        args.dense = ",".join(str(n) for n in sizes)
    if args.window < 1 or args.warmup < 0 or args.batch < 1 or args.lstm < 1 or any(s < 1 for s in sizes):
        raise SystemExit("train_lstm_narx: --window, --batch, --lstm and --dense sizes must be >= 1")
    span = args.warmup + args.window
    if tr.stop - tr.start < span + args.window:
        raise SystemExit(f"train_lstm_narx: {tr.stop} training samples, fewer than two windows of {span}")
    norm = norm_eval if args.evaluate else Normaliser(X[tr], (ynext - yk)[tr])
    Z = ((X - norm.in_mean) / norm.in_scale)
    T = ((ynext - yk) - norm.out_mean) / norm.out_scale
    rng = np.random.default_rng(args.seed)
    p64 = p_eval if args.evaluate else init_params(sizes, args.lstm, rng, n_in)
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32), p64)
    n_par = n_parameters(p64)
    run = make_model(jax, jnp)

    def loss_fn(p, Zb, Tb):
        out = run(p, Zb)
        return jnp.mean((out[args.warmup:] - Tb[args.warmup:]) ** 2)

    starts_per_epoch = len(range(0, tr.stop - span - args.window + 1, args.window))
    batches_per_epoch = max(1, math.ceil(starts_per_epoch / args.batch))
    schedule = optax.cosine_decay_schedule(args.learning_rate, args.epochs * batches_per_epoch)
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(schedule))
    opt_state = opt.init(params)

    @jax.jit
    def update(p, s, Zb, Tb):
        loss, g = jax.value_and_grad(loss_fn)(p, Zb, Tb)
        upd, s = opt.update(g, s, p)
        return optax.apply_updates(p, upd), s, loss

    run_all = jax.jit(lambda p, Zs: run(p, Zs[:, None, :])[:, 0])
    Z64 = jnp.asarray(Z, jnp.float64)

    def predict(p):
        """The float64 forward pass over the whole series from rest -> y(k+1) [m]."""
        out = np.asarray(run_all(jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), p), Z64))
        return yk + norm.out_mean + norm.out_scale * out

    Z32, T32 = Z.astype(np.float32), T.astype(np.float32)
    print(f"train_lstm_narx: {len(u)} samples at {1 / Ts:g} Hz ({len(u) * Ts:g} s), {len(X)} rows split "
          f"70/20/10; inputs {args.inputs}, dense {args.dense} + LSTM {args.lstm} ({n_par} parameters); JAX {jax.__version__} "
          f"(import {t_import:.2f} s)", flush=True)
    best = (math.inf, params, 0)
    curve, waited = [], 0
    t0 = time.perf_counter()
    epoch = 0
    for epoch in range(1, 0 if args.evaluate else args.epochs + 1):
        shift = int(rng.integers(0, args.window))
        starts = np.arange(tr.start + shift, tr.stop - span + 1, args.window)
        rng.shuffle(starts)
        losses = []
        for s in range(0, len(starts), args.batch):
            idx = starts[s:s + args.batch, None] + np.arange(span)[None, :]  # (B, span)
            params, opt_state, loss = update(params, opt_state, jnp.asarray(Z32[idx].transpose(1, 0, 2)),
                                             jnp.asarray(T32[idx].T))
            losses.append(float(loss))
        row = [epoch, float(np.mean(losses)), None]
        if epoch % args.eval_every == 0 or epoch == args.epochs:
            P = predict(params)
            row[2] = errors_um(P[va], ynext[va])[0]
            if row[2] < best[0]:
                best, waited = (row[2], params, epoch), 0
            else:
                waited += 1
            print(f"epoch {epoch:4d}  training loss {row[1]:.4g}  validation RMSE y(k+1) {row[2]:.4g} um "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
        curve.append(row)
        if waited >= args.patience:
            print(f"train_lstm_narx: early stop at epoch {epoch} ({args.patience} validation runs without a better one)")
            break
    train_s = time.perf_counter() - t0
    params = to_numpy64(best[1])
    P = predict(params)
    res = {name: errors_um(P[part], ynext[part]) for name, part in (("train", tr), ("validation", va), ("test", te))}
    r1, m1 = res["test"]
    print(f"train_lstm_narx: {epoch} epochs in {train_s:.1f} s, best validation at epoch {best[2]}; "
          f"test ({te.stop - te.start} rows): y(k+1) RMSE {r1:.4g} um, max {m1:.4g} um "
          f"(seed 004: RMSE 0.0289, max 0.178 um)")
    if args.out:
        write_weights(args.out, params, norm, Ts,
                      f"dense {args.dense} + LSTM {args.lstm}, test RMSE y(k+1) {r1:.4g} um, max {m1:.4g} um; "
                      f"from {args.log or args.csv}")
    if args.curve:
        with open(args.curve, "w") as f:
            f.write("epoch,training_loss,validation_rmse_um\n")
            for e, loss, v in curve:
                f.write(f"{e},{loss:.9g},{'' if v is None else f'{v:.9g}'}\n")
    if args.predictions:
        part = np.zeros(len(X), int)
        part[va], part[te] = 1, 2
        with open(args.predictions, "w") as f:
            f.write("# tools/train_lstm_narx.py: every sample from rest; part 0 training, 1 validation, 2 test;"
                    " predicted = JAX float64 forward pass of the written weights\n"
                    "part,u_V,y_m,y_prev_m,predicted_next_m,measured_next_m\n")
            for i in range(len(X)):
                f.write(f"{part[i]},{X[i, 0]:.17g},{yk[i]:.17g},{yprev[i]:.17g},{P[i]:.17g},{ynext[i]:.17g}\n")
    if args.summary:
        with open(args.summary, "w") as f:
            json.dump({"samples": len(u), "sample_period_s": Ts, "rows": len(X),
                       "split": [tr.stop - tr.start, va.stop - va.start, te.stop - te.start],
                       "inputs": args.inputs, "dense": sizes, "lstm_units": args.lstm, "parameters": n_par,
                       "epochs": epoch, "best_epoch": best[2], "train_s": train_s, "jax_import_s": t_import,
                       "jax_version": jax.__version__,
                       "test_rmse_um": r1, "test_max_um": m1,
                       "validation_rmse_um": res["validation"][0], "train_rmse_um": res["train"][0]}, f, indent=1)
    if args.out:
        print(f"train_lstm_narx: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
