/* mpc_lstm: seed 004's MPC (docs/papers.md, Sec. 4.1) over its LSTM NARX network
 * (lstm_narx.h) as the prediction model, prediction horizon Np, control horizon Nc.
 *
 * Cost: mpc_narx.h's (seed 004, Eqs. (3)-(5)), y_ref = output_reference:
 *   J(v) = sum_{i=1..Np} (w_i (r(k+i) - y(k+i)) / y_ref)^2 + rho_eps (eps / y_ref)^2
 *   eps  = max(0, max_i (y(k+i) - y_max), max_i (y_min - y(k+i)))   (soft bounds)
 * over the moves v = (v(k) .. v(k+Nc-1)), u(k+i) = gain v(k+min(i, Nc-1)), subject to
 * v_min <= v <= v_max and, with max_move, |v(k+j) - v(k+j-1)| <= max_move.
 *
 * Prediction: the network's state (h, c) after the samples up to k-1 (measured y, applied
 * u: series-parallel) is copied, then rolled over the horizon on its own predictions
 * (parallel form, seed 004 Fig. 3), y(k) and y(k-1) measured for the first sample. The
 * offset-free correction of mpc_narx.h: d(k) = y(k) - y_model(k | k-1), filtered, added
 * to the predictions (output: y + d; increment: y + i d; none).
 *
 * Search (J is not convex: the hysteresis turns at every reversal): for each move j in
 * turn (coordinate descent, `sweeps` passes when Nc > 1), a grid of grid_points values
 * over its feasible interval, all rolled out in one batch of the network, then the grid
 * shrunk around the best point zoom_levels times, then a parabola through the best point
 * and its neighbours. The start, the previous solution shifted by one sample, is
 * evaluated first and a move only replaced by a better one, so J never increases.
 * Rollouts per step: at most 1 + Nc sweeps (zoom_levels grid_points + 1), each of Np
 * network samples (sweeps = 1 when Nc = 1).
 *
 * The model is borrowed: create it with lstm_narx_create (max_batch >= grid_points),
 * destroy it after this. Allocation only in mpc_lstm_create; mpc_lstm_step does not
 * allocate, print or block. Return codes: 0 ok, negative mpc_narx_error_t (shared with
 * mpc_narx.h, as are its config and info structs). */
#ifndef PEA_MPC_LSTM_H
#define PEA_MPC_LSTM_H

#include <stddef.h>

#include "lstm_narx.h"
#include "mpc_narx.h"

#ifdef __cplusplus
extern "C" {
#endif

#define MPC_LSTM_MAX_CONTROL 16

typedef struct {
    mpc_narx_config_t base; /* Np, weights, bounds, gain, max_move, disturbance, grid_points
                               (default here 11); tolerance is not used */
    int control_horizon;    /* Nc, 1..MPC_LSTM_MAX_CONTROL, <= Np (seed 004: 1) */
    int zoom_levels;        /* grid refinements per move, >= 1 (default 4) */
    int sweeps;             /* coordinate passes when Nc > 1, >= 1 (default 2) */
} mpc_lstm_config_t;

typedef struct mpc_lstm mpc_lstm_t;

void mpc_lstm_config_default(mpc_lstm_config_t *cfg);
/* NULL on error with a reason in why. */
mpc_lstm_t *mpc_lstm_create(const mpc_lstm_config_t *cfg, lstm_narx_t *model, char *why, size_t why_bytes);
void mpc_lstm_destroy(mpc_lstm_t *mpc);

/* Back to rest: the network state at rest, y(k-1) = y_m, every move v_prev, d = 0. */
void mpc_lstm_reset(mpc_lstm_t *mpc, double y_m, double v_prev);

/* One sample: records y(k), minimises J for r(k+1..k+Np) (Np values), writes v(k) to
 * *v_out and advances the network by the sample (u(k) = gain v(k), y(k), y(k-1)). */
int mpc_lstm_step(mpc_lstm_t *mpc, double y_measured_m, const double *r_m, double *v_out);

/* J of the moves v (Nc values) for the step just taken (its state, y and d), without
 * changing anything: for tests. NaN on a refused prediction; predicted_m (Np) may be NULL. */
double mpc_lstm_cost(mpc_lstm_t *mpc, const double *r_m, const double *v, double *predicted_m);

/* The last step; evaluations = rollouts. */
void mpc_lstm_info(const mpc_lstm_t *mpc, mpc_narx_info_t *out);
/* The moves of the last step's solution (Nc values). */
void mpc_lstm_moves(const mpc_lstm_t *mpc, double *v_out);

#ifdef __cplusplus
}
#endif

#endif
