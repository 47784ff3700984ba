/* feedforward: the inverse-model feedforward of the papers, from a reference sample
 * to a voltage, with the hysteresis models of hysteresis/:
 *
 *   linear:     u = (r - offset) / gain                     (no hysteresis model; e.g.
 *               the excitation run that identification needs, seed 000 (docs/papers.md): 0-150 V sine)
 *   bouc-wen:   inverse Bouc-Wen, u = ((r - offset)/AF + h_hat)/d   (seed 000)
 *   pi, mpi:    the analytic inverse operator of the identified PI / MPI   (seed 001)
 *   memory-pi:  u_ff' = r' / M(p)                                        (seed 003)
 * plus, for every model, acceleration feedforward k_fa r''  (seed 003: u_ff = k_fa y_d'',
 * tuned so the error is uncorrelated with the acceleration).
 *
 * The models come from a params file as pea_identify writes it ([hysteresis] with
 * model = bouc-wen, [pi], [mpi] or [memory_pi], optionally [sensor] offset_m), never
 * from the plant's preset (whose [sensor] keys this reader refuses).
 *
 * Allocation only in feedforward_create; feedforward_step does not allocate, print
 * or block. Return codes: 0 ok, negative feedforward_error_t. */
#ifndef PEA_FEEDFORWARD_H
#define PEA_FEEDFORWARD_H

#include <stddef.h>
#include <stdint.h>

#include "bouc_wen.h"
#include "memory_pi.h"
#include "prandtl_ishlinskii.h"
#include "reference.h"

typedef enum {
    FEEDFORWARD_NONE,
    FEEDFORWARD_LINEAR,
    FEEDFORWARD_BOUC_WEN,
    FEEDFORWARD_PI,
    FEEDFORWARD_MPI,
    FEEDFORWARD_MEMORY_PI
} feedforward_model_t;

extern const char
    *const feedforward_model_names[]; /* "none", "linear", "bouc-wen", "pi", "mpi", "memory-pi" */

typedef enum {
    FEEDFORWARD_OK = 0,
    FEEDFORWARD_E_CONFIG = -1,
    FEEDFORWARD_E_NOMEM = -2,
    FEEDFORWARD_E_INPUT = -3, /* non-finite reference: refused, previous u kept */
} feedforward_error_t;

typedef struct {
    int model;                           /* feedforward_model_t */
    double gain_m_per_V;                 /* linear: static gain (> 0) */
    double amplification;                /* bouc-wen: AF the identification assumed (> 0) */
    double acceleration_gain_V_s2_per_m; /* k_fa; 0: no acceleration feedforward */
    double offset_m;                     /* output at rest, subtracted from r ([sensor] offset_m) */
    double u_min_V, u_max_V;             /* limits of u_ff */
    /* the identified model (feedforward_params_load fills these) */
    bouc_wen_params_t bouc_wen;
    pi_config_t pi; /* pi and mpi: the forward operator */
    memory_pi_config_t memory_pi;
    char params_file[512]; /* where they came from ("" none) */
} feedforward_config_t;

void feedforward_config_default(feedforward_config_t *cfg);

/* Reads the model of cfg->model from a params file written by pea_identify. 0 ok, -1
 * with "file:line: why" or a reason in why. */
int feedforward_params_load(const char *path, feedforward_config_t *cfg, char *why, size_t why_bytes);

typedef struct feedforward feedforward_t;

feedforward_t *feedforward_create(const feedforward_config_t *cfg, char *why, size_t why_bytes);
void feedforward_destroy(feedforward_t *ff);
/* A new run: the inverse back to its virgin state, counters zeroed; no allocation. */
void feedforward_reset(feedforward_t *ff);

/* u_ff [V] for the reference sample r (r, r', r''), clamped to the limits. */
int feedforward_step(feedforward_t *ff, const reference_point_t *r, double *u_ff_V);
/* The hysteresis inverse alone: the voltage whose model output is y_m (no offset,
 * no acceleration term, clamped). For an MPC whose decision is that output. */
int feedforward_invert(feedforward_t *ff, double y_m, double *u_V);

/* The limits of u_ff (the controller's u_min_V, u_max_V). */
void feedforward_set_limits(feedforward_t *ff, double u_min_V, double u_max_V);
/* Changes gain_m_per_V (model linear only) or acceleration_gain_V_s2_per_m at run
 * time. *delta_u_V: how much u_ff changes at the reference point at (before the
 * limits), for a caller that makes the change bumpless. 0 ok, FEEDFORWARD_E_CONFIG
 * (unknown name, not the linear model, gain <= 0 or not finite). No allocation. */
int feedforward_set_parameter(feedforward_t *ff, const char *name, double value, const reference_point_t *at,
                              double *delta_u_V);

typedef struct {
    int64_t steps;
    int64_t clamped; /* steps whose u_ff hit a limit */
} feedforward_counters_t;

void feedforward_counters(const feedforward_t *ff, feedforward_counters_t *out);

#endif
