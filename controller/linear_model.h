/* linear_model: the linear dynamics of the MPC's prediction model, read from a params
 * file, as a discrete state-space model x(k+1) = A x + B u, y = C x.
 *
 * [model]
 * kind = arx | state-space
 * ; arx:  y(k) = sum_i a_i y(k-i) + sum_j b_j u(k-j), i = 1..na, j = 1..nb
 * a = 0.5, -0.1          (comma-separated; may be empty)
 * b = 1.2e-6             (at least one value)
 * ; state-space: n_state, then A (row-major), B, C
 * n_state = 2
 * A = ...
 * B = ...
 * C = ...
 * sample_period_s = 1e-3 (the period the model was identified at; checked by the node)
 *
 * An ARX model becomes the observer canonical form: n = max(na, nb), A = [a | I; 0],
 * B = b, C = e1 (so y(k+1) = a1 y(k) + x2(k) + b1 u(k), and so on). */
#ifndef PEA_LINEAR_MODEL_H
#define PEA_LINEAR_MODEL_H

#include <stddef.h>

#include "mpc.h"

typedef struct {
    int n_state;
    double A[MPC_MAX_STATES * MPC_MAX_STATES];
    double B[MPC_MAX_STATES];
    double C[MPC_MAX_STATES];
    double sample_period_s;
} linear_model_t;

/* From ARX coefficients (na, nb >= 1, max(na, nb) <= MPC_MAX_STATES). 0 ok, -1 bad. */
int linear_model_from_arx(int na, const double *a, int nb, const double *b, linear_model_t *out);
/* 0 ok, -1 with "file:line: why" or a reason in why. */
int linear_model_load(const char *path, linear_model_t *out, char *why, size_t why_bytes);

#endif
