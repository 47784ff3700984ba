/* plant: the simulated piezoelectric actuator, integrated with SUNDIALS CVODE.
 *
 *   command u (held over one sample, ZOH)
 *     -> amplifier: first-order, bandwidth f_a, output limits   va' = 2 pi f_a (u - va)
 *     -> hysteresis: Bouc-Wen (seed 000)                          h' = BW(va', h)
 *     -> stack: m x'' + b x' + k x = k (d va - h)                 (seed 000, eq. of motion)
 *     -> output y = AF x -> sensor: offset, white noise, quantisation
 *
 * State [va, x, x', h] in SI units. The command changes only at sample instants, and
 * the solver is re-initialised there, so it never integrates across a discontinuity.
 *
 * Allocation only in plant_create. plant_step does not allocate, print or block.
 * Returns: 0 ok, negative plant_error_t. */
#ifndef PEA_PLANT_H
#define PEA_PLANT_H

#include <stdbool.h>
#include <stdint.h>

#include "bouc_wen.h"

typedef enum {
    PLANT_OK = 0,
    PLANT_E_CONFIG = -1,   /* invalid configuration (see plant_config_check) */
    PLANT_E_NOMEM = -2,
    PLANT_E_SOLVER = -3,   /* CVODE failed */
    PLANT_E_INPUT = -4,    /* non-finite command: refused, not integrated */
} plant_error_t;

typedef struct {
    double sample_period_s;          /* command and sensor period T */
    /* amplifier */
    double amplifier_bandwidth_Hz;   /* first-order; <= 0: ideal (only without hysteresis) */
    double amplifier_min_V;          /* output limits; commands outside are clamped */
    double amplifier_max_V;
    /* hysteresis */
    bool hysteresis_enabled;
    bouc_wen_params_t bouc_wen;
    /* stack or stage dynamics */
    double mass_kg;
    double damping_N_s_per_m;
    double stiffness_N_per_m;
    double amplification;            /* [m/m] output displacement per stack displacement */
    /* sensor */
    double sensor_offset_m;
    double sensor_noise_rms_m;       /* white, Gaussian; 0: none */
    double sensor_resolution_m;      /* quantisation step; 0: none */
    uint64_t noise_seed;             /* same seed, same noise: runs are reproducible */
    /* solver */
    double relative_tolerance;       /* CVODE rtol; absolute tolerances scale with it */
    int max_order;                   /* BDF order limit 1..5 */
} plant_config_t;

/* The true state after the last step. */
typedef struct {
    int64_t sample_index;            /* k: the state is at t = k T */
    double t_s;
    double amplifier_V;
    double stack_m;
    double stack_velocity_m_per_s;
    double hysteresis_m;
    double position_m;               /* AF x, before the sensor */
    double measured_m;               /* sensor output at t */
    double command_V;                /* command held over the last sample, after clamping */
    int64_t solver_steps;            /* CVODE internal steps since create */
    int64_t clamped_commands;        /* commands outside the amplifier limits */
} plant_state_t;

/* Defaults: the APA230L of seed 000 with its LA75 amplifier, sampled at 10 kHz. */
void plant_config_default(plant_config_t *cfg);

/* 0 when usable; otherwise negative, with a one-line reason in why (may be NULL). */
int plant_config_check(const plant_config_t *cfg, char *why, int why_bytes);

typedef struct plant plant_t;

plant_t *plant_create(const plant_config_t *cfg, int *err);
void plant_destroy(plant_t *plant);

/* Integrates one sample period with the command u_V held, clamped to the amplifier
 * limits. A NaN or infinite u_V returns PLANT_E_INPUT and integrates nothing. */
int plant_step(plant_t *plant, double u_V);

const plant_state_t *plant_state(const plant_t *plant);

#endif
