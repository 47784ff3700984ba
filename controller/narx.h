/* narx: inference of a learned NARX model of the actuator (seed 004, docs/papers.md), a multilayer
 * perceptron whose weights tools/train_narx.py writes.
 *
 * Seed 004, Eq. (1), the one-step NARX in series-parallel form:
 *   y(k) = f[y(k-1) .. y(k-ny), u(k-1) .. u(k-nu)]
 * and Eq. (2), the multi-step form that gives the whole horizon in one evaluation:
 *   [y(k+1) .. y(k+Np)] = f[y(k) .. y(k-ny), u(k+Np-1) .. u(k) .. u(k-nu)]
 * This module evaluates Eq. (2) with Np = the network's horizon (Np = 1 is Eq. (1)):
 *
 *   inputs (in this order; the file fixes n_past_y, n_past_u, horizon, derivative):
 *     future_u[0 .. Np-1] = u(k) .. u(k+Np-1)            [V, actuator voltage]
 *     past_u[0 .. nu-1]   = u(k-1) .. u(k-nu)            [V]
 *     past_y[0 .. ny-1]   = y(k) .. y(k-ny+1)            [m]
 *     and, when the file says derivative_input 1, (y(k) - y(k-1)) / Ts [m/s]: seed 004
 *     feeds the displacement derivative, "which of the two hysteresis curves the
 *     displacement is currently on" (needs ny >= 2)
 *   x = (inputs - input_mean) / input_scale
 *   h_l = tanh(W_l h_{l-1} + b_l) for the hidden layers, z = W_L h_{L-1} + b_L (linear)
 *   y(k+i) = y(k) + output_mean_i + output_scale_i z_i,  i = 1..Np
 * (the network predicts the displacement increments from the measured y(k): a
 * function of the same arguments as Eq. (2), better conditioned than y itself).
 *
 * Weights file (text, '#' comments; doubles printed with 17 significant digits so
 * they round-trip exactly): "narx 1", then key/value lines: sample_period_s,
 * n_past_y, n_past_u, horizon, derivative_input, layers L, sizes n_0 .. n_L, then
 * the vectors input_mean, input_scale (n_0), output_mean, output_scale (n_L), then for
 * each layer l = 1..L "W l" with n_l * n_{l-1} values (row-major, row = output neuron)
 * and "b l" with n_l values. tools/train_narx.py writes it.
 *
 * Allocation only in narx_create (which reads the file); narx_predict does not
 * allocate, print or block. Return codes: 0 ok, negative narx_error_t. */
#ifndef PEA_NARX_H
#define PEA_NARX_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define NARX_MAX_LAYERS 8
#define NARX_MAX_WIDTH 1024  /* neurons per layer (seed 004 uses 200) */
#define NARX_MAX_HORIZON 64  /* Np */
#define NARX_MAX_HISTORY 64  /* ny, nu */

typedef enum {
    NARX_OK = 0,
    NARX_E_CONFIG = -1, /* missing or malformed weights file */
    NARX_E_NOMEM = -2,
    NARX_E_INPUT = -3, /* non-finite input or output: refused */
} narx_error_t;

typedef struct {
    char weights_file[512]; /* written by tools/train_narx.py */
} narx_config_t;

typedef struct {
    double sample_period_s; /* Ts the network was trained at */
    int n_past_y;           /* ny >= 1: y(k) .. y(k-ny+1) */
    int n_past_u;           /* nu >= 0: u(k-1) .. u(k-nu) */
    int horizon;            /* Np >= 1 outputs y(k+1) .. y(k+Np) */
    int derivative_input;   /* 1: (y(k) - y(k-1)) / Ts is an input too */
    int layers;             /* weight layers L (hidden layers + output) */
    int sizes[NARX_MAX_LAYERS + 1];
    long parameters;        /* weights and biases */
} narx_info_t;

typedef struct narx narx_t;

void narx_config_default(narx_config_t *cfg);
/* Reads and checks the weights file. NULL on error with "file: why" in why. */
narx_t *narx_create(const narx_config_t *cfg, char *why, size_t why_bytes);
void narx_destroy(narx_t *narx);
void narx_get_info(const narx_t *narx, narx_info_t *info);

/* Eq. (2): y_out[0 .. Np-1] = y(k+1) .. y(k+Np) [m] from past_y (ny values [m]),
 * past_u (nu values [V], may be NULL when nu = 0) and future_u (Np values [V]).
 * 0 ok, NARX_E_INPUT on a non-finite input or result (y_out then unspecified). */
int narx_predict(narx_t *narx, const double *past_y_m, const double *past_u_V, const double *future_u_V,
                 double *y_out_m);

#ifdef __cplusplus
}
#endif

#endif
