/* reference: the trajectories the controller tracks, as functions of time.
 *
 *   sine:     r(t) = min + (max - min) (1 - cos(2 pi f t)) / 2   (starts at min, at rest)
 *   triangle: r(t) from min up to max and back, period 1/f, starting at min
 *   step:     r(t) = min for t < t_step, max after
 *
 * Pure functions of t: no state, no allocation. */
#ifndef PEA_REFERENCE_H
#define PEA_REFERENCE_H

typedef enum { REFERENCE_SINE, REFERENCE_TRIANGLE, REFERENCE_STEP } reference_kind_t;

typedef struct {
    int kind;                  /* reference_kind_t */
    double min_m;
    double max_m;
    double frequency_Hz;       /* sine, triangle */
    double step_time_s;        /* step */
} reference_config_t;

extern const char *const reference_kind_names[]; /* "sine", "triangle", "step", NULL */

void reference_config_default(reference_config_t *cfg); /* seed 000: 1 Hz sine, 20-220 um */
int reference_config_check(const reference_config_t *cfg); /* 0 ok, -1 invalid */

/* r(t) [m] and r'(t) [m/s]. */
void reference_eval(const reference_config_t *cfg, double t_s, double *r_m, double *dr_m_per_s);

#endif
