/* plant_model: what both integrators of plant.h share (internal to pea_plant): the
 * state layout, the held inputs and the MPI's play states. The model's equations are in
 * docs/models.md; plant_exact.c advances them by the exact discretisation,
 * plant_cvode.c by CVODE. Nothing here allocates. */
#ifndef PEA_PLANT_MODEL_H
#define PEA_PLANT_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "plant.h"

enum { S_VA, S_X, S_V, S_H, S_YS, N_STATES_MAX };
enum { N_ALL_MAX = N_STATES_MAX + PLANT_CREEP_MAX };

typedef struct {
    plant_config_t cfg;
    int n_states;                    /* 4, 5 with a sensor bandwidth, + creep_n */
    int creep_base;                  /* index of the first creep state */
    double amplifier_rate_per_s;     /* 2 pi f_a, 0 for an ideal amplifier */
    double sensor_rate_per_s;        /* 2 pi f_s, 0 for an ideal sensor */
    double target_V;                 /* sat(g u): amplifier output the held command asks for */
    bool mpi;                        /* hysteresis on, model MPI */
    double play_y[PI_MAX_PLAYS];     /* MPI play states at the last sample instant */
    double s[N_ALL_MAX];             /* [va, x, x', h (, ys), creep...] at the last sample */
} plant_model_t;

/* The MPI's free stack displacement Gamma[va] [m] for an input that went monotonically
 * from the last sample instant's va to va_V. slope_m_per_V (may be NULL): dGamma/dva. */
double plant_model_mpi_free_m(const plant_model_t *m, double va_V, double *slope_m_per_V);

/* Advances the MPI's play states to the amplifier output at a sample instant. */
void plant_model_mpi_commit(plant_model_t *m, double va_V);

/* Error allowed per state (n_states values), from relative_tolerance and
 * absolute_tolerance_m: CVODE's absolute tolerances, and the exact mode's bound on its
 * interpolation of h. */
void plant_model_tolerances(const plant_model_t *m, double *tol);

/* One integrator behind plant_step, chosen once at plant_create by cfg.mechanics.
 * create allocates (NULL on failure, a one-line reason in why); step advances m->s over
 * sample k (from t = k T) with m->target_V held (target_changed: it differs from the
 * last sample's), adds to stats and returns 0 or PLANT_E_SOLVER, without allocating. */
typedef struct {
    void *(*create)(const plant_model_t *m, char *why, size_t why_bytes);
    int (*step)(void *self, plant_model_t *m, int64_t k, bool target_changed, plant_solver_stats_t *stats,
                int64_t *steps);
    void (*destroy)(void *self);
} plant_integrator_t;

extern const plant_integrator_t plant_integrator_exact;
extern const plant_integrator_t plant_integrator_cvode;

#endif
