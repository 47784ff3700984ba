/* mpc_narx: seed 004's MPC with its learned NARX model (narx.h) as the prediction
 * model, control horizon 1, solved by a direct search over the one control move.
 *
 * Seed 004's cost (Eqs. (3)-(5)), in the units of mpc.h (y_ref = output_reference):
 *   J(v) = sum_{i=1..Np} (w_i (r(k+i) - y(k+i)) / y_ref)^2 + rho_eps (eps / y_ref)^2
 *   eps  = max(0, max_i (y(k+i) - y_max), max_i (y_min - y(k+i)))   (soft bounds)
 *   with y(k+1..k+Np) the NARX prediction for u(k) = .. = u(k+Np-1) = gain v
 *   subject to v_min <= v <= v_max (hard; seed 004 (docs/papers.md): 0-10 V of the KPZ101 input)
 * With Nc = 1 and one slack, the smallest feasible eps for a given v is the formula
 * above, so J(v) is exactly the QP's cost minimised over eps: a function of one
 * variable on an interval.
 *
 * Why a direct search and not a linearisation feeding mpc.h's QP: with Nc = 1 the
 * decision is a scalar, so evaluating the nonlinear cost is as cheap as building a
 * linearised QP, and exact where a linearisation is not (the hysteresis makes the
 * NARX's slope change at every reversal of u, exactly where tracking errors peak);
 * mpc.h also factorises its KKT matrix for a fixed (A, B) in mpc_create, so a
 * time-varying linearisation would need a factorisation per step. Search: J on a
 * uniform grid of grid_points values over [v_min, v_max] plus the previous move,
 * then golden-section refinement on the bracket around the best one, to tolerance x
 * (v_max - v_min); with max_move, over [v(k-1) - max_move, v(k-1) + max_move] inside
 * the bounds instead. J is not assumed convex: the grid guards against local minima
 * coarser than its spacing.
 *
 * Prediction: a network with horizon Np_net >= Np gives the horizon in one evaluation
 * (seed 004, Eq. (2); the first Np outputs are used); a one-step network (Np_net = 1,
 * Eq. (1)) is iterated Np times, its predictions fed back as past outputs ("parallel"
 * form). Other horizons are refused.
 *
 * Offset-free correction (the output-disturbance model of offset-free MPC, as mpc.h
 * uses for its linear model; G. Pannocchia and J. B. Rawlings, "Disturbance models
 * for offset-free model-predictive control", AIChE J. 49(2), 2003): at each step the
 * one-step prediction error of the move last applied,
 *   d(k) = y_measured(k) - y_model(k | k-1),
 * taken constant over the horizon, is added to every prediction:
 *   y(k+i) = y_model(k+i) + d(k)                       (disturbance = DISTURBANCE_OUTPUT)
 * The network predicts increments from the measured y(k), so a persistent model error
 * is an error of the increment per sample and grows along the horizon; the integrating
 * variant assumes that and adds i d(k) (DISTURBANCE_INCREMENT):
 *   y(k+i) = y_model(k+i) + i d(k)
 * d(k) is first-order filtered, d_f = d_f + disturbance_filter (d - d_f) (1: no filter),
 * against sensor noise. DISTURBANCE_NONE: the bare model, as before.
 *
 * The model is borrowed (not owned): create it with narx_create, destroy it after this.
 * Allocation only in mpc_narx_create; mpc_narx_step does not allocate, print or block.
 * Return codes: 0 ok, negative mpc_narx_error_t. */
#ifndef PEA_MPC_NARX_H
#define PEA_MPC_NARX_H

#include <stddef.h>

#include "narx.h"

#ifdef __cplusplus
extern "C" {
#endif

#define MPC_NARX_MAX_PREDICTION 64
#define MPC_NARX_MAX_GRID 1024

typedef enum {
    MPC_NARX_OK = 0,
    MPC_NARX_E_CONFIG = -1,
    MPC_NARX_E_NOMEM = -2,
    MPC_NARX_E_INPUT = -3, /* non-finite measurement, reference or prediction: refused */
} mpc_narx_error_t;

typedef enum {
    MPC_NARX_DISTURBANCE_NONE = 0,
    MPC_NARX_DISTURBANCE_OUTPUT = 1,    /* y + d(k) (standard offset-free MPC) */
    MPC_NARX_DISTURBANCE_INCREMENT = 2, /* y + i d(k) */
} mpc_narx_disturbance_t;
extern const char *const mpc_narx_disturbance_names[]; /* "none", "output", "increment", NULL */

typedef struct {
    int prediction_horizon;       /* Np, 1..MPC_NARX_MAX_PREDICTION (seed 004: 6) */
    const double *output_weights; /* Np values w_i; NULL: all output_weight (copied) */
    double output_weight;         /* default 1 */
    double slack_weight;          /* rho_eps > 0, default 1e4 */
    double output_reference;      /* y_ref > 0 [m], default 1e-6 (weights per um) */
    double input_min, input_max;  /* decision v, hard bounds (default 0..10 V, seed 004) */
    double input_gain;            /* model input u [V] = gain v (default 15: KPZ101) */
    double output_min, output_max;/* soft bounds [m]; -HUGE_VAL / HUGE_VAL: none (default) */
    double max_move;              /* trust region |v(k) - v(k-1)| <= max_move (decision units);
                                     HUGE_VAL: none (default). A network predicts well only
                                     for moves like those of its training data (a slow
                                     triangle has tiny ones): set it to their range */
    int disturbance;              /* mpc_narx_disturbance_t, default MPC_NARX_DISTURBANCE_OUTPUT */
    double disturbance_filter;    /* 0 < a <= 1, default 1 (no filter) */
    int grid_points;              /* >= 2, default 21 */
    double tolerance;             /* golden-section stop, fraction of the input range, default 1e-6 */
} mpc_narx_config_t;

typedef struct {
    double cost;           /* J at the returned move */
    double slack;          /* eps at the returned move [m] */
    int evaluations;       /* horizon predictions of the last step */
    int input_at_bound;    /* -1 v at input_min, +1 at input_max, 0 inside */
    int move_limited;      /* -1 / +1: v at the trust region's lower / upper edge, 0 not */
    double disturbance_m;  /* d(k) of the last step (filtered), as added at i = 1 [m] */
    double predicted_m[MPC_NARX_MAX_PREDICTION]; /* y(k+1..k+Np) at the returned move,
                                                    disturbance included */
    long long steps;       /* since create */
} mpc_narx_info_t;

typedef struct mpc_narx mpc_narx_t;

void mpc_narx_config_default(mpc_narx_config_t *cfg);
/* NULL on error with a reason in why. */
mpc_narx_t *mpc_narx_create(const mpc_narx_config_t *cfg, narx_t *model, char *why, size_t why_bytes);
void mpc_narx_destroy(mpc_narx_t *mpc);

/* History back to rest: every past y = y_m, every past model input u = gain v_prev,
 * disturbance estimate 0 (the first step after it has no prediction to compare). */
void mpc_narx_reset(mpc_narx_t *mpc, double y_m, double v_prev);

/* One sample: records y(k) = y_measured, minimises J(v) for references r(k+1..k+Np)
 * (Np values), writes v(k) to *v_out and records u(k) = gain v(k) as the model input
 * applied. */
int mpc_narx_step(mpc_narx_t *mpc, double y_measured_m, const double *r_m, double *v_out);

/* J(v) for the current history and disturbance estimate (after mpc_narx_step has
 * recorded y(k) and d(k), i.e. for the step just taken) without changing them: for tests and diagnostics. NaN on a refused
 * prediction. predicted_m (Np values) may be NULL. */
double mpc_narx_cost(mpc_narx_t *mpc, const double *r_m, double v, double *predicted_m);

void mpc_narx_info(const mpc_narx_t *mpc, mpc_narx_info_t *out);

#ifdef __cplusplus
}
#endif

#endif
