/* Inverse Bouc-Wen feedforward (seed 000, docs/papers.md):
 *
 *   u_ff = (y_d / AF + h_hat) / d,   h_hat = Bouc-Wen observer driven by u_ff,
 *
 * i.e. the voltage whose static response AF (d u - h) equals the desired output y_d.
 * The loop is implicit (h_hat depends on the u_ff being computed). Each step solves
 * it by fixed-point iteration u <- (y_d/AF + h(u))/d with h(u) the exact observer
 * (bouc_wen_observe) from the previous sample. The map is a contraction because
 * |dh/du| < d: for n = 1 and |h| <= alpha d/(beta+gamma) the largest slope is
 * 2 alpha beta d/(beta+gamma) (0.34 d for the seed-000 parameters), so the error
 * shrinks by that factor per iteration.
 *
 * If limits are set, u_ff is clamped to them and the observer follows the clamped
 * (applied) voltage; clamps are counted.
 *
 * Allocation only in bouc_wen_inverse_create; step does not allocate, print or block. */
#ifndef PEA_BOUC_WEN_INVERSE_H
#define PEA_BOUC_WEN_INVERSE_H

#include <stddef.h>
#include <stdint.h>

#include "bouc_wen.h"

typedef enum {
    BOUC_WEN_INVERSE_OK = 0,
    BOUC_WEN_INVERSE_E_CONFIG = -1, /* invalid configuration */
    BOUC_WEN_INVERSE_E_INPUT = -3, /* non-finite y_d: refused, state unchanged */
} bouc_wen_inverse_error_t;

typedef struct {
    bouc_wen_params_t model; /* the (identified) Bouc-Wen model of the actuator */
    double amplification;    /* AF [m/m]: output = AF * stack displacement (> 0) */
    double u0_V;             /* voltage and hysteresis state at start */
    double h0_m;
    double min_V, max_V; /* output limits; default +-HUGE_VAL (none) */
    int max_iterations;  /* fixed-point iterations per step (default 100) */
    double tolerance_V;  /* stop when an iteration moves u by less (default 1e-12) */
} bouc_wen_inverse_config_t;

/* Defaults: seed-000 APA230L model, AF = 10.7 (docs/models.md), start at 0 V, h = 0. */
void bouc_wen_inverse_config_default(bouc_wen_inverse_config_t *cfg);

typedef struct bouc_wen_inverse bouc_wen_inverse_t;

/* NULL on failure (an invalid configuration, or no memory), with a one-line reason in
 * why (may be NULL). */
bouc_wen_inverse_t *bouc_wen_inverse_create(const bouc_wen_inverse_config_t *cfg, char *why, size_t why_bytes);
void bouc_wen_inverse_destroy(bouc_wen_inverse_t *ff);
/* Back to the initial state of create (u0_V, h0_m) and zero counters; no allocation. */
void bouc_wen_inverse_reset(bouc_wen_inverse_t *ff);

/* The feedforward voltage for the desired output y_d_m; advances h_hat to it.
 * Returns 0, or BOUC_WEN_INVERSE_E_INPUT (then *u_ff_V holds the previous voltage). */
int bouc_wen_inverse_step(bouc_wen_inverse_t *ff, double y_d_m, double *u_ff_V);

/* Observer state h_hat [m] after the last step. */
double bouc_wen_inverse_h_m(const bouc_wen_inverse_t *ff);

typedef struct {
    int64_t steps;
    int64_t clamped;       /* steps whose u_ff hit min_V or max_V */
    int64_t not_converged; /* steps that used max_iterations without meeting tolerance */
} bouc_wen_inverse_counters_t;

void bouc_wen_inverse_counters(const bouc_wen_inverse_t *ff, bouc_wen_inverse_counters_t *out);

#endif
