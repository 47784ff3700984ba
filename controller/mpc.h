/* mpc: linear model predictive control (seed 004's MPC with a linear prediction
 * model), a QP over Eigen kept behind this C API.
 *
 * Prediction model (discrete, sample period Ts, strictly proper):
 *   x(k+1) = A x(k) + B u(k),   y(k) = C x(k) + d(k)
 * with d an output disturbance taken constant over the horizon (offset-free tracking:
 * mpc_step sets d(k) = y_measured(k) - C x_hat(k), x_hat propagated by the model).
 *
 * Decision: U = [u(k) .. u(k+Nc-1)], u(k+i) = u(k+Nc-1) for i >= Nc (move blocking),
 * plus one slack eps >= 0 when output bounds are set. Cost (seed 004, docs/papers.md, with a move
 * penalty added; lambda = 0 gives the paper's cost exactly):
 *
 *   J = sum_{i=1..Np} (w_i (r(k+i) - y(k+i)) / y_ref)^2
 *     + lambda sum_{j=0..Nc-1} ((u(k+j) - u(k+j-1)) / u_ref)^2 + rho_eps (eps / y_ref)^2
 *
 *   subject to  u_min <= u(k+j) <= u_max                      (hard)
 *               y_min - eps <= y(k+i) <= y_max + eps, eps >= 0 (soft)
 *
 * y_ref and u_ref only fix the units of the weights (default 1 um and 1 V: w = 1 costs
 * 1 per um^2 of error). Units of u and y are the caller's (V and m in this project).
 *
 * Solver: the unconstrained minimiser first (precomputed gains); when it violates a
 * bound, ADMM in the form of OSQP (B. Stellato et al., "OSQP: an operator splitting
 * solver for quadratic programs", Math. Prog. Comp. 12, 2020, Algorithm 1) with the
 * KKT matrix P + sigma I + rho A^T A factorised in mpc_create (and again, in place,
 * when OSQP's rho adaptation moves rho by more than 5x), warm-started from the previous
 * solution (shifted by one sample) and its dual; then polished (OSQP, Sec. 5.4): the
 * equality-constrained QP on the active set ADMM found is solved exactly and kept when
 * it is feasible with multipliers of the right signs. The returned inputs are always
 * inside [u_min, u_max].
 *
 * Allocation only in mpc_create (fixed maximal sizes inside, so the step cannot
 * allocate: proved by the tests built with EIGEN_RUNTIME_NO_MALLOC). mpc_solve and
 * mpc_step do not allocate, print or block. Return codes: 0 ok, negative mpc_error_t. */
#ifndef PEA_MPC_H
#define PEA_MPC_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define MPC_MAX_STATES 8
#define MPC_MAX_PREDICTION 64
#define MPC_MAX_CONTROL 16

typedef enum {
    MPC_OK = 0,
    MPC_E_CONFIG = -1, /* mpc_set_*: a value the MPC cannot take (nothing changed) */
    MPC_E_INPUT = -3, /* non-finite state, reference or measurement: refused */
} mpc_error_t;

/* Algorithm status of the last solve (mpc_info), not an error. */
typedef enum {
    MPC_SOLVED_UNCONSTRAINED = 0, /* unconstrained minimiser was feasible: exact */
    MPC_SOLVED = 1,               /* ADMM met its tolerances */
    MPC_MAX_ITERATIONS = 2,       /* ADMM stopped at max_iterations (inputs still in bounds) */
    MPC_SOLVED_POLISHED = 3,      /* ADMM's active set, then solved exactly on it */
} mpc_status_t;

typedef struct {
    int n_state;                             /* nx, 1..MPC_MAX_STATES */
    const double *A;                         /* nx * nx, row-major; copied by mpc_create */
    const double *B;                         /* nx */
    const double *C;                         /* nx */
    int prediction_horizon;                  /* Np, 1..MPC_MAX_PREDICTION (seed 004: 6) */
    int control_horizon;                     /* Nc, 1..min(Np, MPC_MAX_CONTROL) (seed 004: 1) */
    const double *output_weights;            /* Np values w_i; NULL: all output_weight */
    double output_weight;                    /* default 1 */
    double move_weight;                      /* lambda >= 0, default 0 (seed 004) */
    double slack_weight;                     /* rho_eps > 0, default 1e4 */
    double output_reference;                 /* y_ref > 0, default 1e-6 */
    double input_reference;                  /* u_ref > 0, default 1 */
    double input_min, input_max;             /* hard bounds, finite, min < max (default 0..10, seed 004) */
    double output_min, output_max;           /* soft bounds; -HUGE_VAL / HUGE_VAL: none (default) */
    int max_iterations;                      /* ADMM, default 200 */
    double tolerance;                        /* ADMM absolute and relative, scaled units, default 1e-4
                                                (the polish makes the answer exact) */
    double admm_rho, admm_sigma, admm_alpha; /* default 0.1, 1e-6, 1.6 (OSQP's) */
} mpc_config_t;

typedef struct {
    int status;         /* mpc_status_t */
    int iterations;     /* ADMM iterations of the last solve (0: unconstrained) */
    double slack;       /* eps of the last solve, output units */
    int input_at_bound; /* -1 u(k) at input_min, +1 at input_max, 0 inside */
    long long solves, admm_solves, polished_solves, max_iteration_solves; /* since create */
} mpc_info_t;

typedef struct mpc mpc_t;

void mpc_config_default(mpc_config_t *cfg);
/* NULL on failure (invalid configuration, no memory, a cost that does not determine the
 * inputs), with a one-line reason in why (may be NULL). */
mpc_t *mpc_create(const mpc_config_t *cfg, char *why, size_t why_bytes);
void mpc_destroy(mpc_t *mpc);

/* Between steps, without allocating (the cost is rebuilt in place, the KKT matrix
 * refactorised): "output_weight" (every w_i), "move_weight" (>= 0) or "slack_weight"
 * (> 0). MPC_E_CONFIG for another name, a bad value or weights that leave the inputs
 * undetermined; then nothing changed. The next solve starts cold (no warm start). */
int mpc_set_weight(mpc_t *mpc, const char *name, double value);
/* The hard input bounds and the soft output bounds (-HUGE_VAL / HUGE_VAL: none; finite
 * ones only when the MPC was created with output bounds). MPC_E_CONFIG, nothing changed,
 * when they are not min < max. */
int mpc_set_bounds(mpc_t *mpc, double input_min, double input_max, double output_min, double output_max);

int mpc_prediction_horizon(const mpc_t *mpc);
int mpc_control_horizon(const mpc_t *mpc);

/* One QP: state x (nx), disturbance d, previous input u_prev, references
 * r(k+1..k+Np) (Np values). Writes the optimal U (Nc values) to u_out. */
int mpc_solve(mpc_t *mpc, const double *x, double d, double u_prev, const double *r, double *u_out);

/* Offset-free tracking with the model as observer: d = y_measured - C x_hat, solve,
 * apply u(k) = U[0] (written to *u_out), x_hat <- A x_hat + B u(k). */
int mpc_step(mpc_t *mpc, double y_measured, const double *r, double *u_out);
/* Observer state x_hat (nx values, NULL: zero) and previous input. */
void mpc_reset(mpc_t *mpc, const double *x_hat, double u_prev);

void mpc_info(const mpc_t *mpc, mpc_info_t *out);

/* Static gain C (I - A)^-1 B of a model (nx, row-major A): 0 ok, -1 singular. For
 * configuration checks and tests; allocates nothing. */
int mpc_static_gain(int n_state, const double *A, const double *B, const double *C, double *gain);

#ifdef __cplusplus
}
#endif

#endif
