#include "plant.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

enum { S_VA, S_X, S_V, S_H, N_STATES };

struct plant {
    plant_config_t cfg;
    double amplifier_rate_per_s;     /* 2 pi f_a, 0 for an ideal amplifier */
    double u_V;                      /* command held over the current sample */
    SUNContext sun;
    N_Vector y;
    N_Vector abs_tol;
    SUNMatrix jac;
    SUNLinearSolver solver;
    void *cvode;
    uint64_t rng;
    plant_state_t state;
};

void plant_config_default(plant_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->sample_period_s = 1e-4;               /* 10 kHz, the fast rate of ARCHITECTURE.md */
    /* LA75 amplifier, 0-150 V (seed 000). Its small-signal bandwidth on the APA230L's
     * capacitance is not given in seed 000: 5 kHz is an assumption of this preset. */
    cfg->amplifier_bandwidth_Hz = 5000.0;
    cfg->amplifier_min_V = 0.0;
    cfg->amplifier_max_V = 150.0;
    cfg->hysteresis_enabled = true;
    bouc_wen_params_apa230l(&cfg->bouc_wen);   /* seed 000, Table 1 */
    cfg->mass_kg = 0.0150;                     /* seed 000, Table 1 */
    cfg->damping_N_s_per_m = 150.0;            /* seed 000, Table 1 */
    cfg->stiffness_N_per_m = 2.0e8;            /* seed 000, Table 1 */
    /* Seed 000: 150 V gives ~230 um at the output. MODELS.md's 230e-6 / (d 150 V) = 10.7
     * ignores h; with the Bouc-Wen state the 0-150 V 1 Hz loop peaks at 230 um for 11.5. */
    cfg->amplification = 11.5;
    cfg->sensor_offset_m = 0.0;
    cfg->sensor_noise_rms_m = 0.0;
    cfg->sensor_resolution_m = 0.0;
    cfg->noise_seed = 0x9e3779b97f4a7c15ull;
    cfg->relative_tolerance = 1e-6;
    cfg->max_order = 5;
}

static int fail_why(char *why, int why_bytes, const char *text)
{
    if (why && why_bytes > 0)
        snprintf(why, (size_t)why_bytes, "%s", text);
    return PLANT_E_CONFIG;
}

int plant_config_check(const plant_config_t *c, char *why, int why_bytes)
{
    if (!(c->sample_period_s > 0.0 && isfinite(c->sample_period_s)))
        return fail_why(why, why_bytes, "sample_period_s must be > 0");
    if (!(c->amplifier_min_V < c->amplifier_max_V))
        return fail_why(why, why_bytes, "amplifier_min_V must be below amplifier_max_V");
    if (!isfinite(c->amplifier_bandwidth_Hz))
        return fail_why(why, why_bytes, "amplifier_bandwidth_Hz must be finite");
    if (c->hysteresis_enabled && !(c->amplifier_bandwidth_Hz > 0.0))
        return fail_why(why, why_bytes,
                        "hysteresis needs a continuous amplifier output: amplifier_bandwidth_Hz > 0");
    if (bouc_wen_params_check(&c->bouc_wen) != 0)
        return fail_why(why, why_bytes, "Bouc-Wen parameters: need finite values, d > 0, n >= 1");
    if (!(c->mass_kg > 0.0 && c->stiffness_N_per_m > 0.0 && c->damping_N_s_per_m >= 0.0 &&
          isfinite(c->mass_kg) && isfinite(c->stiffness_N_per_m) && isfinite(c->damping_N_s_per_m)))
        return fail_why(why, why_bytes, "dynamics: need mass_kg > 0, stiffness_N_per_m > 0, damping >= 0");
    if (!(c->amplification > 0.0 && isfinite(c->amplification)))
        return fail_why(why, why_bytes, "amplification must be > 0");
    if (!(c->sensor_noise_rms_m >= 0.0 && c->sensor_resolution_m >= 0.0 && isfinite(c->sensor_offset_m)))
        return fail_why(why, why_bytes, "sensor: noise and resolution must be >= 0");
    if (!(c->relative_tolerance > 0.0 && c->relative_tolerance < 1e-2))
        return fail_why(why, why_bytes, "relative_tolerance must be in (0, 1e-2)");
    if (c->max_order < 1 || c->max_order > 5)
        return fail_why(why, why_bytes, "max_order must be 1..5 (BDF)");
    return PLANT_OK;
}

/* Right-hand side of the state equations in plant.h. */
static int plant_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *user)
{
    (void)t;
    const plant_t *p = user;
    const plant_config_t *c = &p->cfg;
    const double *s = N_VGetArrayPointer(y);
    double *ds = N_VGetArrayPointer(ydot);
    double dva = p->amplifier_rate_per_s * (p->u_V - s[S_VA]);
    double d = c->bouc_wen.d_m_per_V;
    ds[S_VA] = dva;
    ds[S_X] = s[S_V];
    ds[S_V] = (c->stiffness_N_per_m * (d * s[S_VA] - s[S_H] - s[S_X]) - c->damping_N_s_per_m * s[S_V]) / c->mass_kg;
    ds[S_H] = c->hysteresis_enabled ? bouc_wen_rate(&c->bouc_wen, dva, s[S_H]) : 0.0;
    return 0;
}

static int plant_jacobian(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *user,
                          N_Vector tmp1, N_Vector tmp2, N_Vector tmp3)
{
    (void)t; (void)fy; (void)tmp1; (void)tmp2; (void)tmp3;
    const plant_t *p = user;
    const plant_config_t *c = &p->cfg;
    const double *s = N_VGetArrayPointer(y);
    double wa = p->amplifier_rate_per_s;
    double k_per_m = c->stiffness_N_per_m / c->mass_kg;
    SUNMatZero(J);
    SM_ELEMENT_D(J, S_VA, S_VA) = -wa;
    SM_ELEMENT_D(J, S_X, S_V) = 1.0;
    SM_ELEMENT_D(J, S_V, S_VA) = k_per_m * c->bouc_wen.d_m_per_V;
    SM_ELEMENT_D(J, S_V, S_X) = -k_per_m;
    SM_ELEMENT_D(J, S_V, S_V) = -c->damping_N_s_per_m / c->mass_kg;
    SM_ELEMENT_D(J, S_V, S_H) = -k_per_m;
    if (c->hysteresis_enabled) {
        double dhdot_ddu, dhdot_dh;
        bouc_wen_partials(&c->bouc_wen, wa * (p->u_V - s[S_VA]), s[S_H], &dhdot_ddu, &dhdot_dh);
        SM_ELEMENT_D(J, S_H, S_VA) = -wa * dhdot_ddu;  /* va' = wa (u - va) */
        SM_ELEMENT_D(J, S_H, S_H) = dhdot_dh;
    }
    return 0;
}

/* xorshift64* and Box-Muller: a reproducible Gaussian stream without allocation. */
static double uniform_open(uint64_t *state)
{
    uint64_t x = *state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    *state = x;
    return ((double)((x * 0x2545F4914F6CDD1Dull) >> 11) + 0.5) * 0x1.0p-53;
}

static double gaussian(uint64_t *state)
{
    double u1 = uniform_open(state), u2 = uniform_open(state);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

static double sense(plant_t *p, double position_m)
{
    const plant_config_t *c = &p->cfg;
    double y = position_m + c->sensor_offset_m;
    if (c->sensor_noise_rms_m > 0.0)
        y += c->sensor_noise_rms_m * gaussian(&p->rng);
    if (c->sensor_resolution_m > 0.0)
        y = c->sensor_resolution_m * round(y / c->sensor_resolution_m);
    return y;
}

static void update_state(plant_t *p, int64_t k)
{
    const double *s = N_VGetArrayPointer(p->y);
    plant_state_t *st = &p->state;
    st->sample_index = k;
    st->t_s = (double)k * p->cfg.sample_period_s;
    st->amplifier_V = s[S_VA];
    st->stack_m = s[S_X];
    st->stack_velocity_m_per_s = s[S_V];
    st->hysteresis_m = s[S_H];
    st->position_m = p->cfg.amplification * s[S_X];
    st->measured_m = sense(p, st->position_m);
}

plant_t *plant_create(const plant_config_t *cfg, int *err)
{
    int rc = plant_config_check(cfg, NULL, 0);
    plant_t *p = NULL;
    if (rc != PLANT_OK)
        goto fail;
    rc = PLANT_E_NOMEM;
    p = calloc(1, sizeof *p);
    if (!p)
        goto fail;
    p->cfg = *cfg;
    p->amplifier_rate_per_s = cfg->amplifier_bandwidth_Hz > 0.0 ? 2.0 * M_PI * cfg->amplifier_bandwidth_Hz : 0.0;
    p->rng = cfg->noise_seed ? cfg->noise_seed : 1;
    if (SUNContext_Create(NULL, &p->sun) != 0)
        goto fail;
    p->y = N_VNew_Serial(N_STATES, p->sun);
    p->abs_tol = N_VNew_Serial(N_STATES, p->sun);
    if (!p->y || !p->abs_tol)
        goto fail;
    N_VConst(0.0, p->y);
    /* Start at rest at the lowest amplifier output (an ideal amplifier starts there too). */
    double *s = N_VGetArrayPointer(p->y);
    double v0 = cfg->amplifier_min_V > 0.0 ? cfg->amplifier_min_V : (cfg->amplifier_max_V < 0.0 ? cfg->amplifier_max_V : 0.0);
    s[S_VA] = v0;
    s[S_X] = cfg->bouc_wen.d_m_per_V * v0;
    p->u_V = v0;
    /* Absolute tolerances: rtol times the size of each state over the full range. */
    double range_V = fmax(fabs(cfg->amplifier_min_V), fabs(cfg->amplifier_max_V));
    double range_m = cfg->bouc_wen.d_m_per_V * range_V;
    double omega_n = sqrt(cfg->stiffness_N_per_m / cfg->mass_kg);
    double *tol = N_VGetArrayPointer(p->abs_tol);
    tol[S_VA] = cfg->relative_tolerance * range_V;
    tol[S_X] = cfg->relative_tolerance * range_m;
    tol[S_V] = cfg->relative_tolerance * range_m * omega_n;
    tol[S_H] = cfg->relative_tolerance * range_m * 0.1;
    rc = PLANT_E_SOLVER;
    p->cvode = CVodeCreate(CV_BDF, p->sun);
    if (!p->cvode || CVodeInit(p->cvode, plant_rhs, 0.0, p->y) != CV_SUCCESS ||
        CVodeSVtolerances(p->cvode, cfg->relative_tolerance, p->abs_tol) != CV_SUCCESS ||
        CVodeSetUserData(p->cvode, p) != CV_SUCCESS ||
        CVodeSetMaxOrd(p->cvode, cfg->max_order) != CV_SUCCESS ||
        CVodeSetMaxNumSteps(p->cvode, 100000) != CV_SUCCESS)
        goto fail;
    p->jac = SUNDenseMatrix(N_STATES, N_STATES, p->sun);
    p->solver = p->jac ? SUNLinSol_Dense(p->y, p->jac, p->sun) : NULL;
    if (!p->solver || CVodeSetLinearSolver(p->cvode, p->solver, p->jac) != CV_SUCCESS ||
        CVodeSetJacFn(p->cvode, plant_jacobian) != CV_SUCCESS)
        goto fail;
    update_state(p, 0);
    p->state.command_V = v0;
    if (err)
        *err = PLANT_OK;
    return p;
fail:
    plant_destroy(p);
    if (err)
        *err = rc;
    return NULL;
}

void plant_destroy(plant_t *p)
{
    if (!p)
        return;
    CVodeFree(&p->cvode);
    SUNLinSolFree(p->solver);
    SUNMatDestroy(p->jac);
    N_VDestroy(p->abs_tol);
    N_VDestroy(p->y);
    SUNContext_Free(&p->sun);
    free(p);
}

int plant_step(plant_t *p, double u_V)
{
    if (!isfinite(u_V))
        return PLANT_E_INPUT;
    double u_clamped = fmin(fmax(u_V, p->cfg.amplifier_min_V), p->cfg.amplifier_max_V);
    if (u_clamped < u_V || u_clamped > u_V)
        p->state.clamped_commands++;
    int64_t k = p->state.sample_index;
    double t0_s = (double)k * p->cfg.sample_period_s;
    double t1_s = (double)(k + 1) * p->cfg.sample_period_s;
    p->u_V = u_clamped;
    if (p->amplifier_rate_per_s <= 0.0)
        N_VGetArrayPointer(p->y)[S_VA] = u_clamped; /* ideal amplifier: follows at once */
    /* The command jumps at t0: restart the multistep history there (order 1), so no
     * step straddles the discontinuity; stop exactly at t1. */
    sunrealtype t_reached = t0_s;
    if (CVodeReInit(p->cvode, t0_s, p->y) != CV_SUCCESS ||
        CVodeSetStopTime(p->cvode, t1_s) != CV_SUCCESS ||
        CVode(p->cvode, t1_s, p->y, &t_reached, CV_NORMAL) < 0)
        return PLANT_E_SOLVER;
    long steps = 0;
    CVodeGetNumSteps(p->cvode, &steps);
    p->state.solver_steps += steps;
    p->state.command_V = u_clamped;
    update_state(p, k + 1);
    return PLANT_OK;
}

const plant_state_t *plant_state(const plant_t *p) { return &p->state; }
