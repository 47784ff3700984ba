/* reference: the trajectories the controller tracks, as functions of time.
 *
 *   sine:      r(t) = min + (max - min) (1 - cos(2 pi f t)) / 2   (starts at min, at rest)
 *   triangle:  r(t) from min up to max and back, period 1/f, starting at min
 *   step:      r(t) = min for t < t_step, max after
 *   staircase: multi-amplitude piecewise-constant reference for the seed-003 (docs/papers.md) tuning of
 *              the M(p) levels ("a piecewise-constant reference of low amplitude tunes
 *              level 1; raise the amplitude for each next level"): for each amplitude
 *              A_j of levels_m in turn, `repeats` cycles of min for dwell_s then
 *              min + A_j for dwell_s; after the last level, min.
 *   chirp:     a swept sine for frequency-response runs (./hil frf): for 0 <= t <= sweep_s,
 *              r(t) = mid + amp sin(phi(t)) w(t), mid = (min + max) / 2, amp = (max - min) / 2,
 *              phi = 2 pi integral of f, f sweeping from frequency_Hz to end_frequency_Hz
 *              logarithmically (sweep = logarithmic, the default) or linearly, w a fade-in
 *              over min(10 / frequency_Hz, sweep_s / 4) so it starts at mid at rest (as
 *              tools/chirp.py, scipy.signal.chirp with phi = -90); after sweep_s, r(sweep_s)
 *   csv:       r(t) linearly interpolated in a file of (t_s, r_m) rows (a header line
 *              is skipped; comma or white space separated; t strictly increasing),
 *              held at the first / last value outside it.
 *
 * reference_eval is a pure function for sine, triangle, step, staircase and chirp. CSV needs
 * the table: reference_create loads it (and parses levels_m); reference_sample then
 * evaluates every kind without allocating. */
#ifndef PEA_REFERENCE_H
#define PEA_REFERENCE_H

#include <stddef.h>

#include "pea_ini.h"

typedef enum {
    REFERENCE_SINE,
    REFERENCE_TRIANGLE,
    REFERENCE_STEP,
    REFERENCE_STAIRCASE,
    REFERENCE_CSV,
    REFERENCE_CHIRP
} reference_kind_t;

#define REFERENCE_MAX_LEVELS 32

typedef struct {
    int kind; /* reference_kind_t */
    double min_m;
    double max_m;
    double frequency_Hz; /* sine, triangle; chirp: the start frequency */
    double end_frequency_Hz; /* chirp */
    double sweep_s;      /* chirp: duration of the sweep */
    int sweep_linear;    /* chirp: 0 logarithmic, 1 linear (sweep = logarithmic | linear) */
    double step_time_s;  /* step */
    char levels_m[512];  /* staircase: amplitudes above min_m [m], e.g. "2e-6, 5e-6, 10e-6" */
    double dwell_s;      /* staircase: duration of each plateau */
    int repeats;         /* staircase: cycles per amplitude, >= 1 */
    char csv_path[512];  /* csv */
} reference_config_t;

extern const char *const reference_kind_names[]; /* "sine", "triangle", "step", "staircase", "csv", "chirp", NULL */

void reference_config_default(reference_config_t *cfg); /* seed 000: 1 Hz sine, 20-220 um */
/* 0 ok, -1 invalid. The CSV file itself is checked by reference_create. */
int reference_config_check(const reference_config_t *cfg);

/* Parses levels_m into at most max values; returns the count, -1 when malformed. */
int reference_parse_levels(const char *text, double *levels, int max);

/* r(t) [m] and r'(t) [m/s] of the analytic kinds (csv gives min_m and 0). */
void reference_eval(const reference_config_t *cfg, double t_s, double *r_m, double *dr_m_per_s);

typedef struct {
    double r_m;
    double dr_m_per_s;
    double ddr_m_per_s2; /* r''(t): exact for the sine, 0 on the pieces of the others */
} reference_point_t;

typedef struct reference reference_t;

/* Loads the CSV / parses the levels. NULL on error with a reason in why. */
reference_t *reference_create(const reference_config_t *cfg, char *why, size_t why_bytes);
void reference_destroy(reference_t *ref);
/* No allocation. */
reference_point_t reference_sample(const reference_t *ref, double t_s);
/* Staircase: index of the amplitude active at t (0-based), -1 outside the staircase
 * or for other kinds. For per-level error reports. */
int reference_level_index(const reference_t *ref, double t_s);
/* Staircase: as reference_level_index, plus whether t is on a high plateau (min + A_j)
 * and how long that plateau has lasted at t [s]. */
int reference_staircase_at(const reference_t *ref, double t_s, int *high, double *in_plateau_s);
/* Amplitude A_j of level j [m] (0 outside). */
double reference_level_amplitude_m(const reference_t *ref, int level);

/* Changes min_m or max_m of a running reference (the kinds that use them move at
 * once). 0 ok, -1 unknown name or an invalid result (min_m, max_m finite). No allocation. */
int reference_set_parameter(reference_t *ref, const char *name, double value);
/* The [reference] key table (pea_ini.h), for the parameter registry. */
const pea_ini_key_t *reference_config_keys(size_t *n_keys);

/* Reads the [reference] section of an INI file into cfg (other sections skipped,
 * unknown keys in [reference] refused). 0 ok, -1 with "file:line: why". */
int reference_config_load(const char *path, reference_config_t *cfg, char *why, size_t why_bytes);

#endif
