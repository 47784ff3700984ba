/* PLANT_MECHANICS_CVODE: the whole state vector of plant_model_t integrated by SUNDIALS
 * CVODE (BDF or Adams, Newton with the dense analytic Jacobian), the reference the exact
 * mode is measured against (tests/plant/test_plant_exact.c). */
#include "plant_model.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

typedef struct {
    SUNContext sun;
    N_Vector y;                      /* over plant_model_t.s: CVODE reads and writes it in place */
    N_Vector abs_tol;
    SUNMatrix jac;
    SUNLinearSolver solver;
    void *cvode;
    bool restart_pending;            /* the next call must CVodeReInit (after a failure) */
    double first_step_s;             /* first step CVODE took after the last restart */
    long counted[7];                 /* CVODE counters already added to stats */
} plant_cvode_t;

/* Right-hand side of the state equations in plant.h. */
static int plant_rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *user)
{
    (void)t;
    const plant_model_t *p = user;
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
    double free_m = p->mpi ? plant_model_mpi_free_m(p, s[S_VA], NULL) : d * s[S_VA] - s[S_H];
    ds[S_V] = (c->stiffness_N_per_m * (free_m + creep_m - s[S_X]) - c->damping_N_s_per_m * s[S_V]) / c->mass_kg;
    ds[S_H] = c->hysteresis_enabled && !p->mpi ? bouc_wen_rate(&c->bouc_wen, dva, s[S_H]) : 0.0;
    if (p->creep_base > S_YS)
        ds[S_YS] = p->sensor_rate_per_s * (c->amplification * s[S_X] - s[S_YS]);
    return 0;
}

static int plant_jacobian(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *user,
                          N_Vector tmp1, N_Vector tmp2, N_Vector tmp3)
{
    (void)t; (void)fy; (void)tmp1; (void)tmp2; (void)tmp3;
    const plant_model_t *p = user;
    const plant_config_t *c = &p->cfg;
    const double *s = N_VGetArrayPointer(y);
    double wa = p->amplifier_rate_per_s;
    double k_per_m = c->stiffness_N_per_m / c->mass_kg;
    SUNMatZero(J);
    SM_ELEMENT_D(J, S_VA, S_VA) = -wa;
    SM_ELEMENT_D(J, S_X, S_V) = 1.0;
    double dfree_dva = c->bouc_wen.d_m_per_V;
    if (p->mpi)
        plant_model_mpi_free_m(p, s[S_VA], &dfree_dva);
    SM_ELEMENT_D(J, S_V, S_VA) = k_per_m * dfree_dva;
    SM_ELEMENT_D(J, S_V, S_X) = -k_per_m;
    SM_ELEMENT_D(J, S_V, S_V) = -c->damping_N_s_per_m / c->mass_kg;
    if (!p->mpi)
        SM_ELEMENT_D(J, S_V, S_H) = -k_per_m;
    if (c->hysteresis_enabled && !p->mpi) {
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

static void cvode_destroy(void *self)
{
    plant_cvode_t *cv = self;
    if (!cv)
        return;
    CVodeFree(&cv->cvode);
    SUNLinSolFree(cv->solver);
    SUNMatDestroy(cv->jac);
    N_VDestroy(cv->abs_tol);
    N_VDestroy(cv->y);
    SUNContext_Free(&cv->sun);
    free(cv);
}

/* The model is CVODE's user data: plant_rhs reads the held target and play states
 * there, and y is m->s itself, so the model outlives and never moves under CVODE. */
static void *cvode_create(const plant_model_t *m, char *why, size_t why_bytes)
{
    const plant_config_t *cfg = &m->cfg;
    const char *failed = "out of memory";
    plant_cvode_t *cv = calloc(1, sizeof *cv);
    if (!cv)
        goto fail;
    failed = "SUNDIALS context, vectors or dense matrix";
    if (SUNContext_Create(NULL, &cv->sun) != 0)
        goto fail;
    cv->y = N_VMake_Serial(m->n_states, (double *)m->s, cv->sun);
    cv->abs_tol = N_VNew_Serial(m->n_states, cv->sun);
    if (!cv->y || !cv->abs_tol)
        goto fail;
    plant_model_tolerances(m, N_VGetArrayPointer(cv->abs_tol));
    failed = "CVODE set-up";
    cv->cvode = CVodeCreate(cfg->solver_method == PLANT_METHOD_BDF ? CV_BDF : CV_ADAMS, cv->sun);
    if (!cv->cvode || CVodeInit(cv->cvode, plant_rhs, 0.0, cv->y) != CV_SUCCESS ||
        CVodeSVtolerances(cv->cvode, cfg->relative_tolerance, cv->abs_tol) != CV_SUCCESS ||
        CVodeSetUserData(cv->cvode, (void *)m) != CV_SUCCESS ||
        CVodeSetMaxOrd(cv->cvode, cfg->max_order) != CV_SUCCESS ||
        (cfg->solver_method == PLANT_METHOD_BDF &&
         CVodeSetStabLimDet(cv->cvode, cfg->stability_limit_detection ? SUNTRUE : SUNFALSE) != CV_SUCCESS) ||
        CVodeSetMaxNumSteps(cv->cvode, 100000) != CV_SUCCESS)
        goto fail;
    cv->jac = SUNDenseMatrix(m->n_states, m->n_states, cv->sun);
    cv->solver = cv->jac ? SUNLinSol_Dense(cv->y, cv->jac, cv->sun) : NULL;
    if (!cv->solver || CVodeSetLinearSolver(cv->cvode, cv->solver, cv->jac) != CV_SUCCESS ||
        CVodeSetJacFn(cv->cvode, plant_jacobian) != CV_SUCCESS)
        goto fail;
    cv->restart_pending = false;     /* CVodeInit just started a fresh history */
    return cv;
fail:
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, "mechanics = cvode: %s failed", failed);
    cvode_destroy(cv);
    return NULL;
}

/* Adds CVODE's counters since the last call (or restart) to the statistics. */
static void collect_stats(plant_cvode_t *cv, const plant_config_t *c, plant_solver_stats_t *st,
                          int64_t *steps_this_call)
{
    long now[7] = {0};
    CVodeGetNumSteps(cv->cvode, &now[0]);
    CVodeGetNumRhsEvals(cv->cvode, &now[1]);
    CVodeGetNumJacEvals(cv->cvode, &now[2]);
    CVodeGetNumLinSolvSetups(cv->cvode, &now[3]);
    CVodeGetNumErrTestFails(cv->cvode, &now[4]);
    CVodeGetNumNonlinSolvConvFails(cv->cvode, &now[5]);
    if (c->stability_limit_detection && c->solver_method == PLANT_METHOD_BDF)
        CVodeGetNumStabLimOrderReds(cv->cvode, &now[6]);
    long d[7];
    for (int i = 0; i < 7; i++) {
        d[i] = now[i] - cv->counted[i];
        cv->counted[i] = now[i];
    }
    st->steps += d[0];
    st->rhs_evals += d[1];
    st->jacobian_evals += d[2];
    st->linear_setups += d[3];
    st->error_test_failures += d[4];
    st->nonlinear_failures += d[5];
    st->order_reductions += d[6];
    sunrealtype h_last = 0.0;
    int q_last = 0;
    CVodeGetLastStep(cv->cvode, &h_last);
    CVodeGetLastOrder(cv->cvode, &q_last);
    st->last_step_s = h_last;
    st->last_order = q_last;
    *steps_this_call = d[0];
}

/* The held command jumps at t0, so the right-hand side (va', and h' through it) is
 * discontinuous there. Restarting the BDF history at t0 (order 1) means no step and no
 * interpolating polynomial spans the jump; every call stops exactly at t1.
 *
 * Why a sample costs ~30 steps in closed loop: each jump of the command puts a kink in
 * va (slope change 2 pi f_a du), which rings the 18 kHz, zeta = 0.04 stack resonance
 * with an amplitude of about d 2 pi f_a du / w_n (du = 0.05 V per sample on seed 000's
 * 1 Hz full-range sine: ~20 nm at the output), decaying over ~2 samples and re-excited
 * every sample. That intra-sample ringing is real and moves the sample values, so the
 * solver must resolve it. Keeping the history across the jump (PLANT_RESTART_NEVER)
 * lets CVODE take one step per sample: the sample values it sees look smooth, its error
 * estimate is blind to the ringing, and the result is off by 36 nm against the
 * closed-form response (bench/plant_speed.c). A constant command does not restart, so
 * holds and steps run at ~1 step per sample. */
static int cvode_step(void *self, plant_model_t *m, int64_t k, bool target_changed, plant_solver_stats_t *stats,
                      int64_t *steps)
{
    plant_cvode_t *cv = self;
    const plant_config_t *c = &m->cfg;
    const double t0_s = (double)k * c->sample_period_s;
    const double t1_s = (double)(k + 1) * c->sample_period_s;
    const bool state_jumped = m->amplifier_rate_per_s <= 0.0 && target_changed; /* ideal amplifier */
    bool restart = cv->restart_pending || state_jumped || c->solver_restart == PLANT_RESTART_EVERY_SAMPLE ||
                   (c->solver_restart == PLANT_RESTART_ON_CHANGE && target_changed);
    if (restart) {
        if (CVodeReInit(cv->cvode, t0_s, cv->y) != CV_SUCCESS)
            return cv->restart_pending = true, PLANT_E_SOLVER;
        if (c->initial_step_from_previous && cv->first_step_s > 0.0 &&
            CVodeSetInitStep(cv->cvode, cv->first_step_s) != CV_SUCCESS)
            return cv->restart_pending = true, PLANT_E_SOLVER;
        memset(cv->counted, 0, sizeof cv->counted);
        stats->restarts++;
        cv->restart_pending = false;
    }
    sunrealtype t_reached = t0_s;
    if (CVodeSetStopTime(cv->cvode, t1_s) != CV_SUCCESS ||
        CVode(cv->cvode, t1_s, cv->y, &t_reached, CV_NORMAL) < 0) {
        cv->restart_pending = true;  /* the history is unusable after a failure */
        return PLANT_E_SOLVER;
    }
    if (restart) {
        sunrealtype h0 = 0.0;
        if (CVodeGetActualInitStep(cv->cvode, &h0) == CV_SUCCESS && h0 > 0.0)
            cv->first_step_s = h0;
    }
    if (m->mpi) {                    /* the plays move to va at the sample instant */
        plant_model_mpi_commit(m, m->s[S_VA]);
        m->s[S_H] = c->bouc_wen.d_m_per_V * m->s[S_VA] - plant_model_mpi_free_m(m, m->s[S_VA], NULL);
    }
    collect_stats(cv, c, stats, steps);
    return PLANT_OK;
}

const plant_integrator_t plant_integrator_cvode = {cvode_create, cvode_step, cvode_destroy};
