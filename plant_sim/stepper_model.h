/* stepper_model: what the stepper's two integrators share (internal to pea_plant): the
 * state layout, the held inputs and the forces of docs/models.md ("The walking piezo
 * stepper"). stepper.c advances it in fixed substeps, stepper_cvode.c by CVODE with event
 * location. Nothing here allocates. */
#ifndef PEA_STEPPER_MODEL_H
#define PEA_STEPPER_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "stepper.h"

/* y: amplifier outputs (4), element hysteresis (4), mover x, x', the plays' outputs
 * a_1, a_2 (contacts) and a_G (guide), then the energy integrals. */
enum {
    Y_VA = 0,
    Y_H = Y_VA + STEPPER_CHANNELS,
    Y_X = Y_H + STEPPER_CHANNELS,
    Y_V,
    Y_A1,
    Y_A2,
    Y_AG,
    Y_WORK,  /* sum int F_g dxi_g */
    Y_SLIP,  /* sum int F_g da_g */
    Y_GUIDE, /* int F_G da_G + int b x'^2 dt */
    Y_N
};

typedef struct {
    stepper_config_t cfg;
    double amplifier_rate_per_s;       /* 2 pi f_a */
    double target_V[STEPPER_CHANNELS]; /* sat(u): what the held drive asks for */
    double y[Y_N];                     /* at the last sample instant */
    stepper_contact_t contact[2];      /* the contacts' modes (set by both integrators) */
    bool shear_pi;                     /* hysteresis on, shear model PI */
    double play_y[2][PI_MAX_PLAYS];    /* the shear PI's play states (group 1, 2) at the last
                                          commit: within a sample va is monotone, so Gamma is
                                          algebraic in va from these */
} stepper_model_t;

/* The shear PI's free stroke Gamma[va] [m] of group g for an input that went monotonically
 * from the last commit to va_V, heading on at rate_V_per_s (its sign decides whether a play
 * on its bound moves); slope_m_per_V (may be NULL): dGamma/dva there. */
double stepper_model_pi_free_m(const stepper_model_t *m, int g, double va_V, double rate_V_per_s,
                               double *slope_m_per_V);

/* Advances group g's plays to va_V (a sample instant, or a FAST substep's end). */
void stepper_model_pi_commit(stepper_model_t *m, int g, double va_V);

/* What follows from the state (no rates). */
typedef struct {
    double zeta_m[2]; /* clamp extension */
    double xi_m[2];   /* shear tip free stroke */
    double normal_N[2];
    double threshold_m[2]; /* r_g = mu N_g / k_t */
    double w_m[2];         /* xi_g - x */
    double force_N[2];     /* F_g = k_t (w_g - a_g) */
    double slack_m[2];     /* r_g - |w_g - a_g|: > 0 stick, 0 on the slip bound */
    double guide_N;        /* F_G = k_G (x - a_G), presliding spring only */
} stepper_kinematics_t;

void stepper_model_kinematics(const stepper_model_t *m, const double *y, stepper_kinematics_t *k);

/* The element's Bouc-Wen parameters: channels c1, c2 the clamp's, s1, s2 the shear's. */
const bouc_wen_params_t *stepper_model_element(const stepper_model_t *m, int channel);

/* Kinetic and spring energy of y [J]. */
double stepper_model_kinetic_J(const stepper_model_t *m, const double *y);
double stepper_model_stored_J(const stepper_model_t *m, const double *y);

/* The contact's mode from positions alone: lifted when N = 0, slip when |F| has reached
 * mu N (within tol_m of the bound), else stick. */
stepper_contact_t stepper_model_contact_of(const stepper_kinematics_t *k, int g, double tol_m);

/* One integrator behind stepper_step, chosen at stepper_create by cfg.mechanics. create
 * allocates (NULL with why); step advances m->y over sample k with m->target_V held and
 * returns 0 or STEPPER_E_SOLVER, adding its steps and located events, without allocating. */
typedef struct {
    void *(*create)(stepper_model_t *m, char *why, size_t why_bytes);
    int (*step)(void *self, stepper_model_t *m, int64_t k, int64_t *steps, int64_t *events);
    void (*destroy)(void *self);
} stepper_integrator_t;

extern const stepper_integrator_t stepper_integrator_fast;
extern const stepper_integrator_t stepper_integrator_cvode;

#endif
