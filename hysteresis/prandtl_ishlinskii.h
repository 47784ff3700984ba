/* Prandtl-Ishlinskii (PI) and modified PI (MPI) hysteresis operators (seed 001, docs/papers.md) and
 * their analytic inverses.
 *
 *   play (backlash), threshold r >= 0, seed 001 eq. (1)-(2):
 *       y(k) = max( x(k) - r, min( x(k) + r, y(k-1) ) ),  y(-1) = y0
 *   PI, seed 001 eq. (4)-(5):     v = w_h^T H_r[x],       0 = r_0 < ... < r_n
 *   one-sided dead zone, eq. (6): S_d[v] = max(v - d, 0) for d > 0, v for d = 0
 *   MPI, eq. (8):                 z = w_s^T S_d[ w_h^T H_r[x] ],   0 = d_0 < ... < d_m
 *
 * One operator type covers all of them: with n_dead_zone = 0 it is a plain PI; with
 * dead_zone_first set, the memoryless dead-zone stage comes before the play stage,
 * which is the shape of the MPI's inverse: x = H'[S'[z]] (Kuhnen 2003, see below).
 *
 * Units are the caller's: thresholds of the play stage in input units (e.g. V), play
 * weights in output per input (m/V), dead-zone thresholds in units of the play-stage
 * output, dead-zone weights dimensionless.
 *
 * Allocation only in pi_create; pi_step does not allocate, print or block. */
#ifndef PEA_PRANDTL_ISHLINSKII_H
#define PEA_PRANDTL_ISHLINSKII_H

#include <stdbool.h>
#include <stddef.h>

#define PI_MAX_PLAYS 64
#define PI_MAX_DEAD_ZONES 16

typedef enum {
    PI_OK = 0,
    PI_E_CONFIG = -1, /* invalid configuration (pi_config_check says why) */
    PI_E_NOT_INVERTIBLE = -3 /* a partial sum of weights is <= 0 (see pi_inverse_config) */
} pi_error_t;

typedef struct {
    int n_play;                                    /* 1..PI_MAX_PLAYS */
    double play_threshold[PI_MAX_PLAYS];           /* r_i >= 0, strictly increasing */
    double play_weight[PI_MAX_PLAYS];              /* w_h,i */
    double play_initial[PI_MAX_PLAYS];             /* y0_i of eq. (2) (usually 0) */
    int n_dead_zone;                               /* 0 (plain PI) .. PI_MAX_DEAD_ZONES */
    double dead_zone_threshold[PI_MAX_DEAD_ZONES]; /* d_j: d_0 = 0, then strictly increasing */
    double dead_zone_weight[PI_MAX_DEAD_ZONES];    /* w_s,j */
    bool dead_zone_first;                          /* false: z = S[H[x]]; true: H[S[x]] */
} pi_config_t;

/* A plain PI with one play of threshold 0 and weight 1 (the identity), no dead zones. */
void pi_config_default(pi_config_t *cfg);

/* Seed 001: thresholds at equal intervals over the input range,
 * r_i = i * range / n, i = 0..n-1 (r_n = range is dropped: that play never moves).
 * Plays with r_i >= range/2 move only on the first loading from the initial state. */
void pi_thresholds_equal(int n, double range, double *threshold);

/* 0 when usable, PI_E_CONFIG otherwise (why, if not NULL, gets a one-line reason). */
int pi_config_check(const pi_config_t *cfg, char *why, size_t why_bytes);

/* The analytic inverse as an operator of the same kind (pi_config_t with the stage
 * order flipped). For the play stage (P. Krejci, K. Kuhnen, "Inverse control of systems
 * with hysteresis and creep", IEE Proc. Control Theory Appl. 148(3), 2001):
 *   r'_i  = sum_{j<=i} w_j (r_i - r_j)
 *   w'_0  = 1 / w_0,   w'_i = -w_i / ((w_0 + .. + w_i)(w_0 + .. + w_{i-1}))
 *   y0'_i = sum_{j<=i} w_j y0_i + sum_{j>i} w_j y0_j
 * and the same formulas with (d, w_s) for the dead-zone stage (K. Kuhnen, "Modeling,
 * identification and compensation of complex hysteretic nonlinearities: a modified
 * Prandtl-Ishlinskii approach", European Journal of Control 9(4), 2003).
 * Requires every partial sum w_0 + .. + w_i > 0 (and likewise for w_s), which is
 * exactly the condition for the forward operator to be strictly increasing.
 * The inverse of the inverse is the forward operator again.
 * Returns 0, PI_E_CONFIG or PI_E_NOT_INVERTIBLE. */
int pi_inverse_config(const pi_config_t *fwd, pi_config_t *inv);

/* The elementary operators, pure functions. */
double play_step(double threshold, double x, double y_prev);
double dead_zone(double threshold, double x);

/* sum_j w_j S_dj[v]: the memoryless dead-zone (saturation) stage. */
double dead_zone_sum(int n, const double *threshold, const double *weight, double v);

typedef struct pi pi_t;

/* NULL on failure (pi_config_check's reason, or no memory), with a one-line reason in
 * why (may be NULL). */
pi_t *pi_create(const pi_config_t *cfg, char *why, size_t why_bytes);
void pi_destroy(pi_t *pi);

/* One sample: input x, returns the operator output. */
double pi_step(pi_t *pi, double x);

/* Back to the initial play states of the configuration. */
void pi_reset(pi_t *pi);

/* Current play states (n_play values), e.g. to build an inverse that continues from
 * the present memory (copy them into play_initial). */
void pi_play_states(const pi_t *pi, double *states);

#endif
