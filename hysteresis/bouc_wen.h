/* Bouc-Wen hysteresis in the form of seed 000 (docs/papers.md; docs/models.md), with the general
 * exponent n of the classical model, the state scaled by h_s in the exponent terms:
 *
 *   h' = alpha d u' - beta |u'| |h/h_s|^(n-1) h - gamma u' |h/h_s|^(n-1) |h|
 *
 * u: voltage across the stack [V], h: hysteresis state [m] (same unit as d u), h_s [m]
 * (h_scale_m). beta and gamma are per volt for every n, and of the same order as seed
 * 000's (n = 1, where h_s plays no part: seed 000's equation exactly); with h_s = 1 m
 * it is the classical form in metres. Pure functions: no allocation, no state. */
#ifndef PEA_BOUC_WEN_H
#define PEA_BOUC_WEN_H

#include <stddef.h>

/* The default h_s: h in micrometres, the order of a stack's hysteresis. */
#define BOUC_WEN_H_SCALE_DEFAULT_M 1e-6

typedef struct {
    double d_m_per_V;     /* piezoelectric coefficient d */
    double alpha;         /* [-] */
    double beta_per_V;    /* [1/V] */
    double gamma_per_V;   /* [1/V] */
    double n;             /* [-] exponent, >= 1 */
    double h_scale_m;     /* [m] h_s, > 0; no part for n = 1 (default 1e-6: h in micrometres) */
} bouc_wen_params_t;

/* Seed 000, Table 1 (APA230L identified parameters). */
void bouc_wen_params_apa230l(bouc_wen_params_t *p);

/* 0 when the parameters describe a physical loop, -1 otherwise: finite, d > 0, n >= 1,
 * alpha >= 0, and beta + gamma > 0 (else h grows without bound on a monotone input:
 * the loop does not close, and for beta + gamma < 0 it folds back). */
int bouc_wen_params_check(const bouc_wen_params_t *p);
/* The same, saying why in terms of the INI keys (d_m_per_V, alpha, beta_per_V,
 * gamma_per_V, n, h_scale_m): NULL when usable, else a sentence in buf. */
const char *bouc_wen_params_why(const bouc_wen_params_t *p, char *buf, size_t buf_bytes);

/* h' [m/s] for input rate du_V_per_s and state h_m. */
double bouc_wen_rate(const bouc_wen_params_t *p, double du_V_per_s, double h_m);

/* Partial derivatives of h' with respect to u' and to h (for an analytic Jacobian). */
void bouc_wen_partials(const bouc_wen_params_t *p, double du_V_per_s, double h_m,
                       double *dhdot_ddu, double *dhdot_dh);

/* The bound of |h| reached on a long monotone input [m]: alpha d / (beta + gamma) for
 * n = 1 (seed 000), (alpha d h_s^(n-1) / (beta + gamma))^(1/n) for any n. */
double bouc_wen_h_bound_m(const bouc_wen_params_t *p);

/* Discrete observer for feedforward (seed 000): the state h after an input increment
 * du_V, from the rate-independent form of the same equation,
 *
 *   dh/du = alpha d - beta sgn(du) |h/h_s|^(n-1) h - gamma |h/h_s|^(n-1) |h|,
 *
 * integrated over u from u to u + du_V. For n = 1 this is a linear ODE on each side
 * of h = 0 and is solved exactly (piecewise exponential, splitting at the sign change
 * of h); for n > 1 it takes fixed RK4 substeps sized so that the local decay rate
 * times the substep stays below 0.05 (at most BOUC_WEN_MAX_SUBSTEPS).
 * Pure function: no allocation, no state. Returns the new h [m]. */
#define BOUC_WEN_MAX_SUBSTEPS 1000
double bouc_wen_observe(const bouc_wen_params_t *p, double h_m, double du_V);

#endif
