#include "plant.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

enum { S_VA, S_X, S_V, S_H, S_YS, N_STATES_MAX };

const char *const plant_restart_names[] = {"every_sample", "on_change", "never", NULL};
const char *const plant_method_names[] = {"bdf", "adams", NULL};

struct plant {
    plant_config_t cfg;
    int n_states;                    /* 4, 5 with a sensor bandwidth, + creep_n */
    int creep_base;                  /* index of the first creep state */
    double amplifier_rate_per_s;     /* 2 pi f_a, 0 for an ideal amplifier */
    double sensor_rate_per_s;        /* 2 pi f_s, 0 for an ideal sensor */
    double target_V;                 /* sat(g u): amplifier output the held command asks for */
    bool restart_pending;            /* the next call must CVodeReInit (start, state jump) */
    double first_step_s;             /* first step CVODE took after the last restart */
    long counted[7];                 /* CVODE counters already added to stats */
    SUNContext sun;
    N_Vector y;
    N_Vector abs_tol;
    SUNMatrix jac;
    SUNLinearSolver solver;
    void *cvode;
    uint64_t rng;
    plant_state_t state;
    plant_solver_stats_t stats;
};

void plant_config_default(plant_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->sample_period_s = 1e-4;               /* 10 kHz, the fast rate of ARCHITECTURE.md */
    /* LA75 amplifier, 0-150 V (seed 000). PEA_COMMAND carries the output setpoint, so
     * the gain from command to output is 1 (the LA75's 20 V/V sits between a DAC and
     * the stack in hardware). Its small-signal bandwidth on the APA230L's capacitance
     * is not given in seed 000: 5 kHz is an assumption of this preset. */
    cfg->amplifier_gain = 1.0;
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
    cfg->sensor_bandwidth_Hz = 0.0;            /* seed 000 models an ideal sensor */
    cfg->sensor_offset_m = 0.0;
    cfg->sensor_noise_rms_m = 0.0;
    cfg->sensor_resolution_m = 0.0;
    cfg->noise_seed = 0x9e3779b97f4a7c15ull;
    /* Solver: each choice measured by bench/plant_speed.c (speed, and error against the
     * closed-form ZOH response); see the comment in plant_step. */
    cfg->relative_tolerance = 1e-6;
    cfg->absolute_tolerance_m = 1e-10;         /* 0.1 nm at the output: a tenth of the 1 nm
                                                  resolution of seed 004's strain-gauge reader */
    cfg->solver_method = PLANT_METHOD_BDF;     /* stiff-safe: long steps once the ringing decays */
    cfg->max_order = 5;
    cfg->stability_limit_detection = false;    /* measured: no change in steps or error here */
    cfg->solver_restart = PLANT_RESTART_ON_CHANGE;
    cfg->initial_step_from_previous = false;   /* measured: more steps than CVODE's own estimate */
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
    if (!(c->amplifier_gain > 0.0 && isfinite(c->amplifier_gain)))
        return fail_why(why, why_bytes, "amplifier gain must be > 0");
    if (!(c->amplifier_min_V < c->amplifier_max_V) || !isfinite(c->amplifier_min_V) ||
        !isfinite(c->amplifier_max_V))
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
    if (!isfinite(c->sensor_bandwidth_Hz))
        return fail_why(why, why_bytes, "sensor bandwidth_Hz must be finite");
    if (c->creep_n < 0 || c->creep_n > PLANT_CREEP_MAX || c->creep_n_time_constants != c->creep_n)
        return fail_why(why, why_bytes, "creep: as many gains_m_per_V as time_constants_s, at most 4");
    for (int i = 0; i < c->creep_n; i++)
        if (!(isfinite(c->creep_gain_m_per_V[i]) && c->creep_time_constant_s[i] > 0.0 &&
              isfinite(c->creep_time_constant_s[i])))
            return fail_why(why, why_bytes, "creep: finite gains and time constants > 0");
    if (!(c->sensor_noise_rms_m >= 0.0 && c->sensor_resolution_m >= 0.0 && isfinite(c->sensor_offset_m) &&
          isfinite(c->sensor_noise_rms_m) && isfinite(c->sensor_resolution_m)))
        return fail_why(why, why_bytes, "sensor: noise and resolution must be >= 0");
    if (!(c->relative_tolerance > 0.0 && c->relative_tolerance < 1e-2))
        return fail_why(why, why_bytes, "relative_tolerance must be in (0, 1e-2)");
    if (!isfinite(c->absolute_tolerance_m))
        return fail_why(why, why_bytes, "absolute_tolerance_m must be finite");
    if ((int)c->solver_method < 0 || (int)c->solver_method > PLANT_METHOD_ADAMS)
        return fail_why(why, why_bytes, "solver method: bdf or adams");
    if (c->max_order < 1 || c->max_order > (c->solver_method == PLANT_METHOD_BDF ? 5 : 12))
        return fail_why(why, why_bytes, "max_order must be 1..5 (BDF) or 1..12 (Adams)");
    if ((int)c->solver_restart < 0 || (int)c->solver_restart > PLANT_RESTART_NEVER)
        return fail_why(why, why_bytes, "solver restart: every_sample, on_change or never");
    return PLANT_OK;
}

/* Amplifier output the command asks for: gain, then output saturation. */
static double amplifier_target(const plant_config_t *c, double u_V)
{
    return fmin(fmax(c->amplifier_gain * u_V, c->amplifier_min_V), c->amplifier_max_V);
}

/* Right-hand side of the state equations in plant.h. */
static int plant_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *user)
{
    (void)t;
    const plant_t *p = user;
    const plant_config_t *c = &p->cfg;
    const double *s = N_VGetArrayPointer(y);
    double *ds = N_VGetArrayPointer(ydot);
    double dva = p->amplifier_rate_per_s * (p->target_V - s[S_VA]);
    double d = c->bouc_wen.d_m_per_V;
    ds[S_VA] = dva;
    ds[S_X] = s[S_V];
    double creep_m = 0.0;
    for (int i = 0; i < c->creep_n; i++) {
        const int j = p->creep_base + i;
        creep_m += s[j];
        ds[j] = (c->creep_gain_m_per_V[i] * s[S_VA] - s[j]) / c->creep_time_constant_s[i];
    }
    ds[S_V] = (c->stiffness_N_per_m * (d * s[S_VA] - s[S_H] + creep_m - s[S_X]) - c->damping_N_s_per_m * s[S_V]) / c->mass_kg;
    ds[S_H] = c->hysteresis_enabled ? bouc_wen_rate(&c->bouc_wen, dva, s[S_H]) : 0.0;
    if (p->creep_base > S_YS)
        ds[S_YS] = p->sensor_rate_per_s * (c->amplification * s[S_X] - s[S_YS]);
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
        bouc_wen_partials(&c->bouc_wen, wa * (p->target_V - s[S_VA]), s[S_H], &dhdot_ddu, &dhdot_dh);
        SM_ELEMENT_D(J, S_H, S_VA) = -wa * dhdot_ddu;  /* va' = wa (u - va) */
        SM_ELEMENT_D(J, S_H, S_H) = dhdot_dh;
    }
    if (p->creep_base > S_YS) {
        SM_ELEMENT_D(J, S_YS, S_X) = p->sensor_rate_per_s * c->amplification;
        SM_ELEMENT_D(J, S_YS, S_YS) = -p->sensor_rate_per_s;
    }
    for (int i = 0; i < c->creep_n; i++) {
        const int j = p->creep_base + i;
        SM_ELEMENT_D(J, j, S_VA) = c->creep_gain_m_per_V[i] / c->creep_time_constant_s[i];
        SM_ELEMENT_D(J, j, j) = -1.0 / c->creep_time_constant_s[i];
        SM_ELEMENT_D(J, S_V, j) = k_per_m;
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

static double sense(plant_t *p, double filtered_m)
{
    const plant_config_t *c = &p->cfg;
    double y = filtered_m + c->sensor_offset_m;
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
    st->sensor_filtered_m = p->creep_base > S_YS ? s[S_YS] : st->position_m;
    st->measured_m = sense(p, st->sensor_filtered_m);
}

/* Absolute tolerances per state: the tighter of two rules.
 * (1) rtol times each state's full range (the skeleton's rule, so a smaller rtol
 *     tightens everything). (2) With absolute_tolerance_m = e at the output, the stack
 *     may be off by e / AF; a velocity error of w_n e / AF is that of a ringing of that
 *     amplitude at the resonance; va and h move x by d per volt and 1:1 (quasi-
 *     statically, x = d va - h), so their shares are e / (AF d) and e / AF. */
static void set_abs_tolerances(const plant_config_t *c, int creep_base, double *tol)
{
    double omega_n = sqrt(c->stiffness_N_per_m / c->mass_kg);
    double d = c->bouc_wen.d_m_per_V;
    double range_V = fmax(fabs(c->amplifier_min_V), fabs(c->amplifier_max_V));
    double range_m = d * range_V;
    tol[S_VA] = c->relative_tolerance * range_V;
    tol[S_X] = c->relative_tolerance * range_m;
    tol[S_V] = c->relative_tolerance * range_m * omega_n;
    tol[S_H] = c->relative_tolerance * range_m * 0.1;
    if (c->absolute_tolerance_m > 0.0) {
        double e_x = c->absolute_tolerance_m / c->amplification;
        tol[S_VA] = fmin(tol[S_VA], e_x / d);
        tol[S_X] = fmin(tol[S_X], e_x);
        tol[S_V] = fmin(tol[S_V], e_x * omega_n);
        tol[S_H] = fmin(tol[S_H], e_x);
    }
    if (creep_base > S_YS)
        tol[S_YS] = tol[S_X] * c->amplification;
    for (int i = 0; i < c->creep_n; i++) /* a creep state moves x 1:1 */
        tol[creep_base + i] = tol[S_X];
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
    p->creep_base = cfg->sensor_bandwidth_Hz > 0.0 ? N_STATES_MAX : S_YS;
    p->n_states = p->creep_base + cfg->creep_n;
    p->amplifier_rate_per_s = cfg->amplifier_bandwidth_Hz > 0.0 ? 2.0 * M_PI * cfg->amplifier_bandwidth_Hz : 0.0;
    p->sensor_rate_per_s = cfg->sensor_bandwidth_Hz > 0.0 ? 2.0 * M_PI * cfg->sensor_bandwidth_Hz : 0.0;
    p->rng = cfg->noise_seed ? cfg->noise_seed : 1;
    if (SUNContext_Create(NULL, &p->sun) != 0)
        goto fail;
    p->y = N_VNew_Serial(p->n_states, p->sun);
    p->abs_tol = N_VNew_Serial(p->n_states, p->sun);
    if (!p->y || !p->abs_tol)
        goto fail;
    N_VConst(0.0, p->y);
    /* Start at rest at the amplifier output nearest 0 V (an ideal amplifier too). */
    double *s = N_VGetArrayPointer(p->y);
    double v0 = amplifier_target(cfg, 0.0);
    s[S_VA] = v0;
    s[S_X] = cfg->bouc_wen.d_m_per_V * v0;
    for (int i = 0; i < cfg->creep_n; i++) { /* at rest: settled at v0 */
        s[p->creep_base + i] = cfg->creep_gain_m_per_V[i] * v0;
        s[S_X] += s[p->creep_base + i];
    }
    if (p->creep_base > S_YS)
        s[S_YS] = cfg->amplification * s[S_X];
    p->target_V = v0;
    set_abs_tolerances(cfg, p->creep_base, N_VGetArrayPointer(p->abs_tol));
    rc = PLANT_E_SOLVER;
    p->cvode = CVodeCreate(cfg->solver_method == PLANT_METHOD_BDF ? CV_BDF : CV_ADAMS, p->sun);
    if (!p->cvode || CVodeInit(p->cvode, plant_rhs, 0.0, p->y) != CV_SUCCESS ||
        CVodeSVtolerances(p->cvode, cfg->relative_tolerance, p->abs_tol) != CV_SUCCESS ||
        CVodeSetUserData(p->cvode, p) != CV_SUCCESS ||
        CVodeSetMaxOrd(p->cvode, cfg->max_order) != CV_SUCCESS ||
        (cfg->solver_method == PLANT_METHOD_BDF &&
         CVodeSetStabLimDet(p->cvode, cfg->stability_limit_detection ? SUNTRUE : SUNFALSE) != CV_SUCCESS) ||
        CVodeSetMaxNumSteps(p->cvode, 100000) != CV_SUCCESS)
        goto fail;
    p->jac = SUNDenseMatrix(p->n_states, p->n_states, p->sun);
    p->solver = p->jac ? SUNLinSol_Dense(p->y, p->jac, p->sun) : NULL;
    if (!p->solver || CVodeSetLinearSolver(p->cvode, p->solver, p->jac) != CV_SUCCESS ||
        CVodeSetJacFn(p->cvode, plant_jacobian) != CV_SUCCESS)
        goto fail;
    p->restart_pending = false;      /* CVodeInit just started a fresh history */
    update_state(p, 0);
    p->state.command_V = v0 / cfg->amplifier_gain;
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

/* Adds CVODE's counters since the last call (or restart) to the statistics. */
static void collect_stats(plant_t *p, long *steps_this_call)
{
    long now[7] = {0};
    CVodeGetNumSteps(p->cvode, &now[0]);
    CVodeGetNumRhsEvals(p->cvode, &now[1]);
    CVodeGetNumJacEvals(p->cvode, &now[2]);
    CVodeGetNumLinSolvSetups(p->cvode, &now[3]);
    CVodeGetNumErrTestFails(p->cvode, &now[4]);
    CVodeGetNumNonlinSolvConvFails(p->cvode, &now[5]);
    if (p->cfg.stability_limit_detection && p->cfg.solver_method == PLANT_METHOD_BDF)
        CVodeGetNumStabLimOrderReds(p->cvode, &now[6]);
    long d[7];
    for (int i = 0; i < 7; i++) {
        d[i] = now[i] - p->counted[i];
        p->counted[i] = now[i];
    }
    plant_solver_stats_t *st = &p->stats;
    st->steps += d[0];
    st->rhs_evals += d[1];
    st->jacobian_evals += d[2];
    st->linear_setups += d[3];
    st->error_test_failures += d[4];
    st->nonlinear_failures += d[5];
    st->order_reductions += d[6];
    sunrealtype h_last = 0.0;
    int q_last = 0;
    CVodeGetLastStep(p->cvode, &h_last);
    CVodeGetLastOrder(p->cvode, &q_last);
    st->last_step_s = h_last;
    st->last_order = q_last;
    if (d[0] > st->max_steps_in_a_sample)
        st->max_steps_in_a_sample = (int)d[0];
    *steps_this_call = d[0];
}

int plant_step(plant_t *p, double u_V)
{
    if (!isfinite(u_V))
        return PLANT_E_INPUT;
    const plant_config_t *c = &p->cfg;
    double target_V = amplifier_target(c, u_V);
    double asked_V = c->amplifier_gain * u_V;
    if (target_V < asked_V || target_V > asked_V)
        p->state.clamped_commands++;
    int64_t k = p->state.sample_index;
    double t0_s = (double)k * c->sample_period_s;
    double t1_s = (double)(k + 1) * c->sample_period_s;
    bool changed = target_V < p->target_V || target_V > p->target_V;
    p->target_V = target_V;
    double *s = N_VGetArrayPointer(p->y);
    if (p->amplifier_rate_per_s <= 0.0 && changed) {
        s[S_VA] = target_V;          /* ideal amplifier: the state itself jumps */
        p->restart_pending = true;
    }
    /* The held command jumps at t0, so the right-hand side (va', and h' through it) is
     * discontinuous there. Restarting the BDF history at t0 (order 1) means no step and
     * no interpolating polynomial spans the jump; every call stops exactly at t1.
     *
     * Why a sample costs ~30 steps in closed loop: each jump of the command puts a kink
     * in va (slope change 2 pi f_a du), which rings the 18 kHz, zeta = 0.04 stack
     * resonance with an amplitude of about d 2 pi f_a du / w_n (du = 0.05 V per sample
     * on seed 000's 1 Hz full-range sine: ~20 nm at the output), decaying over ~2
     * samples and re-excited every sample. That intra-sample ringing is real and moves
     * the sample values, so the solver must resolve it. Keeping the history across the
     * jump (PLANT_RESTART_NEVER) lets CVODE take one step per sample: the sample values
     * it sees look smooth, its error estimate is blind to the ringing, and the result is
     * off by 36 nm against the closed-form response (bench/plant_speed.c). A constant
     * command does not restart, so holds and steps run at ~1 step per sample. */
    bool restart = p->restart_pending || c->solver_restart == PLANT_RESTART_EVERY_SAMPLE ||
                   (c->solver_restart == PLANT_RESTART_ON_CHANGE && changed);
    if (restart) {
        if (CVodeReInit(p->cvode, t0_s, p->y) != CV_SUCCESS)
            return PLANT_E_SOLVER;
        if (c->initial_step_from_previous && p->first_step_s > 0.0 &&
            CVodeSetInitStep(p->cvode, p->first_step_s) != CV_SUCCESS)
            return PLANT_E_SOLVER;
        memset(p->counted, 0, sizeof p->counted);
        p->stats.restarts++;
        p->restart_pending = false;
    }
    sunrealtype t_reached = t0_s;
    if (CVodeSetStopTime(p->cvode, t1_s) != CV_SUCCESS ||
        CVode(p->cvode, t1_s, p->y, &t_reached, CV_NORMAL) < 0) {
        p->restart_pending = true;   /* the history is unusable after a failure */
        return PLANT_E_SOLVER;
    }
    if (restart) {
        sunrealtype h0 = 0.0;
        if (CVodeGetActualInitStep(p->cvode, &h0) == CV_SUCCESS && h0 > 0.0)
            p->first_step_s = h0;
    }
    long steps = 0;
    collect_stats(p, &steps);
    p->stats.samples++;
    p->state.solver_steps += steps;
    p->state.command_V = target_V / c->amplifier_gain;
    update_state(p, k + 1);
    return PLANT_OK;
}

const plant_state_t *plant_state(const plant_t *p) { return &p->state; }

void plant_solver_stats(const plant_t *p, plant_solver_stats_t *stats) { *stats = p->stats; }
