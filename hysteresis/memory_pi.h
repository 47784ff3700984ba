/* The Prandtl-Ishlinskii model in memory-element form (seed 003, docs/papers.md):
 *
 *   y' = M(p) u'          model
 *   u_ff' = y_d' / M(p)   feedforward (its exact inverse)
 *
 * The history variable p is kept as the states of the play operators (the model's
 * memory). M(p) is piecewise constant: on a monotone branch, with k plays moving,
 * M = level[k-1] (one level per play operator, seed 003 Fig. 11). Level k is the sum of
 * the PI weights of plays 0..k, so weight_k = level[k] - level[k-1] (level[-1] = 0).
 * Within one level the model is a linear spring y = c_p u, which is why each level
 * can be tuned like a feedforward gain (seed 003; identify_memory_pi does that from
 * logged steps of increasing amplitude).
 *
 * Both steps integrate exactly: the input is advanced piece by piece up to the next
 * play activation, so M is constant on each piece. The model step reproduces the PI
 * with the same thresholds and weights; the feedforward step reproduces its inverse.
 * A handle is used as a model or as a feedforward, not both.
 *
 * Starts at u = 0 with all play states 0. Allocation only in memory_pi_create. */
#ifndef PEA_MEMORY_PI_H
#define PEA_MEMORY_PI_H

#include "prandtl_ishlinskii.h"

typedef struct {
    int n_level;                    /* number of play operators, 1..PI_MAX_PLAYS */
    double threshold[PI_MAX_PLAYS]; /* play thresholds r_k, >= 0, strictly increasing */
    double level[PI_MAX_PLAYS];     /* M with plays 0..k moving [output/input], > 0 */
} memory_pi_config_t;

typedef enum {
    MEMORY_PI_OK = 0,
    MEMORY_PI_E_CONFIG = -1,
    MEMORY_PI_E_INPUT = -3, /* non-finite input: refused, state unchanged */
} memory_pi_error_t;

/* From a plain PI (no dead zones, zero initial states): level k = w_0 + .. + w_k. */
int memory_pi_config_from_pi(const pi_config_t *pi, memory_pi_config_t *out);
/* The equivalent PI: w_k = level[k] - level[k-1]. */
void memory_pi_config_to_pi(const memory_pi_config_t *m, pi_config_t *out);

/* 0 when usable, MEMORY_PI_E_CONFIG otherwise (why, if not NULL, gets a one-line reason). */
int memory_pi_config_check(const memory_pi_config_t *cfg, char *why, size_t why_bytes);

typedef struct memory_pi memory_pi_t;

/* NULL on failure (memory_pi_config_check's reason, or no memory), with a one-line
 * reason in why (may be NULL). */
memory_pi_t *memory_pi_create(const memory_pi_config_t *cfg, char *why, size_t why_bytes);
void memory_pi_destroy(memory_pi_t *m);
/* Back to the virgin state of create (all plays at 0, u = y = 0); no allocation. */
void memory_pi_reset(memory_pi_t *m);

/* Model: input u, returns y. */
int memory_pi_step(memory_pi_t *m, double u, double *y);
/* Feedforward: desired output y_d, returns u_ff. */
int memory_pi_feedforward_step(memory_pi_t *m, double y_d, double *u_ff);

/* M(p) for a move in direction (+1 or -1) from the present state. */
double memory_pi_slope(const memory_pi_t *m, int direction);

#endif
