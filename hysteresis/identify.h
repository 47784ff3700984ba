/* Identification of the hysteresis models from sampled (u, y) data, with NLopt.
 *
 * Data: u [V] the voltage at the actuator, y [m] the measured output, n samples in time
 * order, taken slowly enough that the dynamics do not matter (seed 000 (docs/papers.md) uses a 1 Hz
 * sine against an 18 kHz resonance). The models start in the virgin state at u[0]:
 * h = 0 (Bouc-Wen), all play states 0 (PI), so y should be measured from the rest
 * position (subtract the rest reading, or fit the offset where offered).
 *
 *   identify_bouc_wen:  bounded least squares (NLopt BOBYQA) of d, alpha, beta, gamma
 *                       (and an optional output offset) in y = AF (d u - h) + offset,
 *                       h from the exact observer. n is fixed; AF must be given: only
 *                       the product AF d is identifiable from (u, y).
 *   identify_pi:        PI (n_dead_zone = 0) or MPI weights by least squares (NLopt
 *                       SLSQP): play weights >= 0; dead-zone weights with every partial
 *                       sum >= 1e-6, the condition for the MPI to be invertible
 *                       (non-negative dead-zone weights could only bend the curve one
 *                       way). Thresholds as seed 001 places them.
 *   identify_memory_pi: the levels of M(p) by the seed-003 procedure, in closed form.
 *
 * These functions allocate (they are not for the real-time path) and never print:
 * progress goes through the optional callback. Return 0 or a negative identify_error_t. */
#ifndef PEA_IDENTIFY_H
#define PEA_IDENTIFY_H

#include <stddef.h>

#include "bouc_wen.h"
#include "memory_pi.h"
#include "prandtl_ishlinskii.h"

typedef enum {
    IDENTIFY_OK = 0,
    IDENTIFY_E_ARGS = -1,         /* NULL pointer or invalid configuration */
    IDENTIFY_E_NONFINITE = -2,    /* a NaN or infinite sample (index in report.bad_sample) */
    IDENTIFY_E_TOO_FEW = -3,      /* fewer samples than min_samples */
    IDENTIFY_E_NOT_EXCITING = -4, /* constant input or output, or a level never reached */
    IDENTIFY_E_NOMEM = -5,
    IDENTIFY_E_OPTIMIZER = -6,     /* NLopt failed (status in report.optimizer_status) */
    IDENTIFY_E_NOT_INVERTIBLE = -7, /* fitted M(p) level <= 0 */
    IDENTIFY_E_UNPHYSICAL = -8      /* the fitted Bouc-Wen loop is not a physical one
                                       (bouc_wen_params_why; the parameters are still filled) */
} identify_error_t;

const char *identify_strerror(int err);

#define IDENTIFY_MAX_PARAMS (PI_MAX_PLAYS + PI_MAX_DEAD_ZONES)

/* Fit report, filled on success (and bad_sample / level on data errors). */
typedef struct {
    int n_params;
    char name[IDENTIFY_MAX_PARAMS][24];
    double value[IDENTIFY_MAX_PARAMS]; /* identified values, SI units */
    double lower[IDENTIFY_MAX_PARAMS]; /* bounds used (-+HUGE_VAL: none) */
    double upper[IDENTIFY_MAX_PARAMS];
    int bound_hit[IDENTIFY_MAX_PARAMS]; /* -1 at lower bound, +1 at upper, 0 inside */
    int n_bounds_hit;
    double rmse_m; /* of the fitted model's output over all samples */
    double max_error_m;
    int evaluations;      /* objective evaluations */
    int optimizer_status; /* nlopt_result of the last run (0 if none) */
    size_t bad_sample;    /* first non-finite sample (IDENTIFY_E_NONFINITE) */
    int bad_level;        /* level not excited (identify_memory_pi) */
} identify_report_t;

/* Called every progress_every objective evaluations (not at all when NULL). */
typedef void (*identify_progress_fn)(void *ctx, int evaluations, double rmse_m);

typedef struct {
    identify_progress_fn progress;
    void *progress_ctx;
    int progress_every;        /* default 100 */
    int max_evaluations;       /* per optimizer run, default 20000 */
    double relative_tolerance; /* on parameters, default 1e-10 */
    size_t min_samples;        /* default 50 */
} identify_options_t;

typedef struct {
    identify_options_t options;
    double amplification;      /* AF [m/m], > 0; default 1 (y is the stack displacement) */
    bouc_wen_params_t initial; /* start point; d_m_per_V = 0: from the data's mean slope.
                                  initial.n is used and not fitted. */
    bouc_wen_params_t lower;   /* bounds (the n fields are ignored) */
    bouc_wen_params_t upper;
    int fit_offset; /* nonzero: also fit an output offset [m] */
} identify_bouc_wen_config_t;

/* Defaults: start from seed-000's alpha, beta, gamma (a typical stack), d from the
 * data; bounds d in [1e-10, 1e-5] m/V, alpha in [0, 1], beta in [0, 1] 1/V,
 * gamma in [-1, 1] 1/V; n = 1; no offset. For n > 1 the fit sets h_scale_m to the
 * hysteresis' size in the data (half the spread of y / AF - d u), so the same start
 * and bounds hold for every n (bouc_wen.h). */
void identify_bouc_wen_config_default(identify_bouc_wen_config_t *cfg);

/* Parameters in report order: d_m_per_V, alpha, beta_per_V, gamma_per_V[, offset_m].
 * offset_m (may be NULL) gets the offset, 0 when not fitted. */
int identify_bouc_wen(const double *u_V, const double *y_m, size_t n, const identify_bouc_wen_config_t *cfg,
                      bouc_wen_params_t *out, double *offset_m, identify_report_t *report);

typedef struct {
    identify_options_t options;
    int n_play;                     /* thresholds i * (u range) / n_play (seed 001) */
    int n_dead_zone;                /* 0: PI; > 0: MPI, thresholds j * (PI output range) / n */
    int dead_zone_thresholds_given; /* nonzero: use dead_zone_threshold_m instead */
    double dead_zone_threshold_m[PI_MAX_DEAD_ZONES]; /* 0 = d_0 < d_1 < ... */
} identify_pi_config_t;

/* Defaults: 10 plays, no dead zones. */
void identify_pi_config_default(identify_pi_config_t *cfg);

/* Report order: w_h[0..n_play-1] [m/V], then w_s[0..n_dead_zone-1] [-]. */
int identify_pi(const double *u_V, const double *y_m, size_t n, const identify_pi_config_t *cfg,
                pi_config_t *out, identify_report_t *report);

typedef struct {
    identify_options_t options;
    int n_level;        /* play thresholds i * (u range) / n_level; joint: half that */
    int settle_samples; /* use a sample only when u has been constant for this many
                           samples before it (the plateaus of the reference) */
    int joint;          /* nonzero: all levels at once, by least squares over every used
                           sample from skip_samples on (any input: a triangle, a stepped
                           one), instead of seed 003's level-by-level procedure */
    size_t skip_samples; /* joint: samples the fit leaves out at the start (the first
                            loading from rest, which the tracking never repeats); the
                            plays still run over them */
} identify_memory_pi_config_t;

/* Defaults: 4 levels (seed 003's stepper), settle 10 samples, level by level. */
void identify_memory_pi_config_default(identify_memory_pi_config_t *cfg);

/* Seed 003: a piecewise-constant input of increasing amplitude. Level k is tuned on
 * the data before play k+1 first moves, with levels 0..k-1 already fixed; there the
 * model output is affine in level k (seed 003: "the error is affine in the tuned
 * constant"), so its least-squares value is closed-form. With joint: the model
 * y = sum_k (M_k - M_{k-1}) H_k(u) is linear in the level steps, solved at once from
 * the normal equations (Cholesky). Report order: M[0..n-1]. */
int identify_memory_pi(const double *u_V, const double *y_m, size_t n, const identify_memory_pi_config_t *cfg,
                       memory_pi_config_t *out, identify_report_t *report);

#endif
