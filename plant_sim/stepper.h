/* stepper: the walking piezo stepper of seed 003 (docs/papers.md) as a plant model, the
 * equations in docs/models.md ("The walking piezo stepper").
 *
 * Two groups g = 1, 2 of piezo elements push one mover. Each group has a longitudinal
 * (clamping) element, driven by c_g, and shear elements (lumped into one), driven by
 * s_g. Four drive voltages u = [c1, c2, s1, s2], held over a sample (ZOH):
 *
 *   amplifiers   va_i' = 2 pi f_a (sat(u_i) - va_i)                    i = c1, c2, s1, s2
 *   hysteresis   h_i' = BW(va_i', h_i)        Bouc-Wen per element (seed 000's form, bouc_wen.h);
 *                shear elements optionally h = d_s va - Gamma[va], seed 003's PI (play_step)
 *   normal       zeta_g = d_c va_cg - h_cg + length_mismatch_g         clamp extension [m]
 *                N_g = k_n max(0, zeta_g - gap)                        normal force (lift off at 0)
 *   tangential   xi_g = d_s va_sg - h_sg + tilt_g zeta_g               shear tip free stroke [m]
 *                w_g = xi_g - x,  F_g = k_t (w_g - a_g)                tip force on the mover
 *                a_g = play(w_g; r_g = mu N_g / k_t)                  stick / Coulomb slip / lift off
 *   guide        F_G = k_G (x - a_G), a_G = play(x; F_c / k_G)         presliding + Coulomb
 *   mover        m x'' = F_1 + F_2 - F_G - b x'
 *
 * The contact is elasto-plastic Coulomb friction: a play (backlash) operator whose
 * threshold r_g follows the normal force, so |F_g| <= mu N_g always, stick inside,
 * slip on the bound, F_g = 0 when lifted. No regularisation and no stiff switching term.
 *
 * Two integrators (stepper_mechanics_t): FAST, fixed substeps with the hysteresis and the
 * plays advanced exactly along each substep; CVODE, the reference, with the stick / slip /
 * lift-off transitions located as root events and a mode per contact.
 *
 * Allocation only in stepper_create. stepper_step does not allocate, print or block.
 * Returns: 0 ok, negative stepper_error_t. */
#ifndef PEA_STEPPER_H
#define PEA_STEPPER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "bouc_wen.h"
#include "pea_ini.h"
#include "prandtl_ishlinskii.h"

typedef enum {
    STEPPER_OK = 0,
    STEPPER_E_CONFIG = -1, /* invalid configuration (stepper_config_check) */
    STEPPER_E_SOLVER = -3, /* CVODE failed */
    STEPPER_E_INPUT = -4,  /* a non-finite drive voltage: refused, nothing integrated */
} stepper_error_t;

/* The drive channels, in the order of the step's u_V[] and of a waveform table's columns. */
enum { STEPPER_C1, STEPPER_C2, STEPPER_S1, STEPPER_S2, STEPPER_CHANNELS };

typedef enum {
    STEPPER_MECHANICS_FAST = 0,  /* substeps_per_sample fixed substeps (the default) */
    STEPPER_MECHANICS_CVODE = 1, /* CVODE with event location: the reference */
} stepper_mechanics_t;

/* The shear elements' hysteresis (the clamps' is always Bouc-Wen). */
typedef enum {
    STEPPER_HYSTERESIS_BOUC_WEN = 0, /* seed 000's form (shear) */
    STEPPER_HYSTERESIS_PI = 1,       /* seed 003's Prandtl-Ishlinskii: free stroke Gamma[va] =
                                        sum_i w_i H_ri[va] (shear_pi), h = d va - Gamma with d =
                                        shear.d_m_per_V, so the equations stay the same */
} stepper_hysteresis_t;

/* A contact's state. */
typedef enum {
    STEPPER_CONTACT_LIFTED = 0, /* N = 0: no tangential force */
    STEPPER_CONTACT_STICK = 1,  /* |F| < mu N: the tip moves with the mover */
    STEPPER_CONTACT_SLIP = 2,   /* |F| = mu N, sliding */
} stepper_contact_t;

typedef struct {
    double sample_period_s;
    /* amplifiers, one per channel, the same for all four */
    double amplifier_bandwidth_Hz; /* first order, > 0 */
    double amplifier_min_V;        /* u_i clamped to [min, max] */
    double amplifier_max_V;
    /* elements (Bouc-Wen, seed 000's form; d_m_per_V: stroke per volt of the element) */
    bouc_wen_params_t clamp; /* longitudinal elements, normal direction */
    bouc_wen_params_t shear; /* shear elements, tangential direction */
    bool hysteresis_enabled; /* false: h = 0 (linear elements) */
    stepper_hysteresis_t shear_hysteresis;
    pi_config_t shear_pi;   /* PI: play thresholds [V], weights [m/V], no dead zones; the
                               plays act on the continuous amplifier output */
    int shear_pi_n_weights; /* read with the weights; must equal shear_pi.n_play */
    /* contact between the shear tips and the mover */
    double normal_stiffness_N_per_m;     /* k_n: clamp element and contact in series */
    double contact_gap_m;                /* clamp extension at which the tips touch the mover */
    double tangential_stiffness_N_per_m; /* k_t: shear element and tip in series, per group */
    double friction_coefficient;         /* mu [-], tip on mover */
    /* mover and guide */
    double mover_mass_kg;
    double guide_damping_N_s_per_m; /* b, viscous */
    double guide_friction_N;        /* F_c, Coulomb */
    double guide_stiffness_N_per_m; /* k_G: presliding stiffness of the guide */
    /* walking disturbances reproducible in alpha (seed 003): per group */
    double length_mismatch_m[2]; /* added to zeta_g: one group clamps earlier and harder */
    double tilt_rad[2];          /* misalignment: the tip moves tangentially by tilt zeta */
    /* solver */
    stepper_mechanics_t mechanics;
    int substeps_per_sample;     /* FAST: 1..1000 */
    double relative_tolerance;   /* CVODE rtol */
    double absolute_tolerance_m; /* CVODE: on the displacements; other states scaled from it */
} stepper_config_t;

/* The true state after the last step. */
typedef struct {
    int64_t sample_index;
    double t_s;
    double mover_m; /* x: the output */
    double mover_velocity_m_per_s;
    double amplifier_V[STEPPER_CHANNELS];
    double hysteresis_m[STEPPER_CHANNELS];
    double clamp_extension_m[2];  /* zeta_g */
    double shear_stroke_m[2];     /* xi_g */
    double normal_force_N[2];     /* N_g */
    double tangential_force_N[2]; /* F_g, on the mover */
    double guide_force_N;         /* F_G + b x', against the mover */
    stepper_contact_t contact[2];
    /* energy since create [J]: work_in = kinetic + stored + dissipated (docs/models.md) */
    double work_in_J; /* sum of int F_g dxi_g: the shear elements' work */
    double kinetic_J;
    double stored_J;           /* contact and guide springs */
    double dissipated_slip_J;  /* sum of int F_g da_g */
    double dissipated_guide_J; /* int F_G da_G + int b x'^2 dt */
    int64_t solver_steps;      /* substeps (FAST) or CVODE steps since create */
    int64_t events;            /* contact transitions located (CVODE) */
    int64_t clamped_commands;  /* drive voltages outside the amplifier limits */
} stepper_state_t;

/* Assumed parameters (docs/models.md says why each): a stepper walking ~3.4 um a cycle,
 * sampled at 10 kHz, with seed 000's Bouc-Wen loop shape on every element. */
void stepper_config_default(stepper_config_t *cfg);

/* 0 when usable; otherwise STEPPER_E_CONFIG, with a one-line reason in why (may be NULL). */
int stepper_config_check(const stepper_config_t *cfg, char *why, size_t why_bytes);

/* Loads the [stepper] section of path over cfg (keys as the fields; docs/models.md) and
 * checks the result. 0 ok; -1 with "file:line: why" (a bad line) or "file: why"
 * (stepper_config_check's reason) in why. */
int stepper_config_load(const char *path, stepper_config_t *cfg, char *why, size_t why_bytes);

/* The [stepper] key table (for a node's --help and parameter registry); the keys are the
 * fields' names, the Bouc-Wen ones prefixed clamp_ and shear_, the per-group ones
 * group1_ and group2_. */
const pea_ini_key_t *stepper_config_keys(size_t *n_keys);

/* Writes cfg as a [stepper] section that stepper_config_load reads back to the same values. */
void stepper_config_print(FILE *out, const stepper_config_t *cfg);

typedef struct stepper stepper_t;

/* NULL on failure (stepper_config_check's reason, no memory, CVODE set-up), with a
 * one-line reason in why (may be NULL). The elements start at rest: va = 0, h = 0. */
stepper_t *stepper_create(const stepper_config_t *cfg, char *why, size_t why_bytes);
void stepper_destroy(stepper_t *stepper);

/* Integrates one sample with the drive voltages u_V[STEPPER_C1 .. STEPPER_S2] held, each
 * clamped to the amplifier limits (counted in clamped_commands). A NaN or infinite voltage
 * returns STEPPER_E_INPUT and integrates nothing; STEPPER_E_SOLVER: CVODE failed (or more
 * than 1000 contact transitions in one sample), the sample is not counted and the state
 * is where the integration stopped. */
int stepper_step(stepper_t *stepper, const double *u_V);

const stepper_state_t *stepper_state(const stepper_t *stepper);

/* Waveforms: c1, c2, s1, s2 as functions of the commutation angle alpha on [0, 2 pi),
 * a table linearly interpolated, periodic. */
#define STEPPER_WAVEFORM_POINTS_MAX 4096
typedef struct {
    int n_points;                                  /* 2 .. STEPPER_WAVEFORM_POINTS_MAX */
    double alpha_rad[STEPPER_WAVEFORM_POINTS_MAX]; /* strictly increasing in [0, 2 pi) */
    double u_V[STEPPER_CHANNELS][STEPPER_WAVEFORM_POINTS_MAX];
} stepper_waveform_t;

/* The shape of seed 003's Figure 5, phases A-D (docs/models.md): with h_R(t) =
 * (1 - cos pi t) / 2 a raised-cosine ramp and tau = transition_rad,
 *   A [0, pi - tau):        group 1 clamped, s1 drives -S -> +S; group 2 lifted, s2 +S -> -S
 *   B [pi - tau, pi):       c2 rises (first half), then c1 falls; shears held
 *   C [pi, 2 pi - tau):     A with the groups swapped;  D: B with the groups swapped.
 * Clamp voltages between clamp_low_V and clamp_high_V, shear between -S and +S. */
typedef struct {
    double clamp_low_V, clamp_high_V;
    double shear_amplitude_V; /* S */
    double transition_rad;    /* tau: the width of B and of D, in (0, pi) */
    int n_points;
} stepper_waveform_shape_t;

void stepper_waveform_shape_default(stepper_waveform_shape_t *shape);
/* Fills wf from shape. 0 ok, STEPPER_E_CONFIG (why) on a bad shape. */
int stepper_waveform_seed003(const stepper_waveform_shape_t *shape, stepper_waveform_t *wf, char *why,
                             size_t why_bytes);
/* Reads a CSV table with columns alpha_rad, c1_V, c2_V, s1_V, s2_V (csv_columns.h syntax).
 * 0 ok; -1 with "path[:line]: why" in why. */
int stepper_waveform_load(const char *path, stepper_waveform_t *wf, char *why, size_t why_bytes);
/* 0 when usable, STEPPER_E_CONFIG with why otherwise. */
int stepper_waveform_check(const stepper_waveform_t *wf, char *why, size_t why_bytes);
/* u_V[4] at alpha (any real: taken modulo 2 pi). Pure, no allocation. */
void stepper_waveform_eval(const stepper_waveform_t *wf, double alpha_rad, double *u_V);

extern const char *const stepper_mechanics_names[];
extern const char *const stepper_hysteresis_names[];

#endif
