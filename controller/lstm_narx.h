/* lstm_narx: inference of seed 004's NARX network (docs/papers.md, Sec. 3, Fig. 4): fully
 * connected layers, one LSTM layer and a linear output, on the inputs voltage and
 * displacement derivative; weights written by tools/train_lstm_narx.py (JAX).
 *
 * One sample k (series-parallel, seed 004 Fig. 3, when y are measurements; parallel when
 * they are the network's own predictions, as the MPC's horizon uses them):
 *   x    = ([u(k), (y(k) - y(k-1)) / Ts] - input_mean) / input_scale   [V], [m/s]
 *          (inputs 3: [u(k), (y(k) - y(k-1)) / Ts, y(k)], y(k) [m] too: the measured
 *          displacement the increment is added to, which seed 004's two inputs leave out)
 *   a_1  = tanh(W_1 x + b_1), .. a_D = tanh(W_D a_{D-1} + b_D)          (D dense layers)
 *   [i; f; g; o] = W a_D + U h + b                                      (4 H rows)
 *   c'   = sigmoid(f) c + sigmoid(i) tanh(g),  h' = sigmoid(o) tanh(c')
 *   y(k+1) = y(k) + output_mean + output_scale (w_out . h' + b_out)     [m]
 * The network predicts the increment y(k+1) - y(k); its memory (h, c) carries the
 * hysteresis branch. Seed 004: D = 2 layers of 200, H = 100.
 *
 * State: the caller owns it, lstm_narx_state_size() doubles per sequence ([h; c]), so an
 * MPC can copy it and roll candidates forward. Several sequences step at once (batch:
 * column j of each array is sequence j), which an MPC uses to evaluate candidate moves
 * in one call.
 *
 * Weights file (text, '#' comments, doubles with 17 significant digits): "lstm_narx 1",
 * then sample_period_s, inputs N (2 or 3), dense_layers D, dense_sizes n_1 .. n_D,
 * lstm_units H, input_mean (N), input_scale (N), output_mean, output_scale, then for
 * l = 1..D "W l" (n_l x n_{l-1} values, row-major, n_0 = N) and "b l" (n_l), then "lstm_W"
 * (4H x n_D), "lstm_U" (4H x H), "lstm_b" (4H), gate order i, f, g, o, then "out_W" (H)
 * and "out_b" (1).
 *
 * Eigen behind this C API. Allocation only in lstm_narx_create; lstm_narx_step does not
 * allocate, print or block. Return codes: 0 ok, negative lstm_narx_error_t. */
#ifndef PEA_LSTM_NARX_H
#define PEA_LSTM_NARX_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define LSTM_NARX_MAX_DENSE 4    /* dense layers */
#define LSTM_NARX_MAX_WIDTH 1024 /* neurons per layer, LSTM units (seed 004: 200, 100) */

typedef enum {
    LSTM_NARX_OK = 0,
    LSTM_NARX_E_CONFIG = -1, /* missing or malformed weights file, bad batch */
    LSTM_NARX_E_NOMEM = -2,
    LSTM_NARX_E_INPUT = -3, /* non-finite input or output: refused */
} lstm_narx_error_t;

typedef struct {
    char weights_file[512]; /* written by tools/train_lstm_narx.py */
    int max_batch;          /* sequences per lstm_narx_step call, >= 1 (default 32) */
} lstm_narx_config_t;

typedef struct {
    double sample_period_s; /* Ts the network was trained at */
    int inputs;             /* 2: u, dy/dt (seed 004); 3: and y */
    int dense_layers;       /* D */
    int dense_sizes[LSTM_NARX_MAX_DENSE];
    int lstm_units;         /* H */
    int state_size;         /* doubles per sequence: 2 H */
    int max_batch;
    long parameters;        /* weights and biases */
} lstm_narx_info_t;

typedef struct lstm_narx lstm_narx_t;

void lstm_narx_config_default(lstm_narx_config_t *cfg);
/* Reads and checks the weights file. NULL on error with "file: why" in why. */
lstm_narx_t *lstm_narx_create(const lstm_narx_config_t *cfg, char *why, size_t why_bytes);
void lstm_narx_destroy(lstm_narx_t *net);
void lstm_narx_get_info(const lstm_narx_t *net, lstm_narx_info_t *info);

/* The state of a sequence at rest (h = c = 0, as the trainer starts) into state (2 H doubles). */
void lstm_narx_state_reset(const lstm_narx_t *net, double *state);

/* One sample for `batch` sequences (1 .. max_batch): state (batch x 2 H, sequence j at
 * state + j 2 H) advanced in place; u_V, y_m = y(k), y_prev_m = y(k-1) and y_next_m =
 * y(k+1) hold batch values. 0 ok; LSTM_NARX_E_CONFIG for a bad batch; LSTM_NARX_E_INPUT
 * on a non-finite input or result (state and y_next_m then unspecified). */
int lstm_narx_step(lstm_narx_t *net, double *state, int batch, const double *u_V, const double *y_m,
                   const double *y_prev_m, double *y_next_m);

#ifdef __cplusplus
}
#endif

#endif
