/* STEPPER_MECHANICS_CVODE: the stepper's reference integration. The contacts' and the
 * guide's plays become modes (lifted, stick, slip up or down) with a smooth right-hand
 * side in each; CVODE's root finding locates every transition, the mode is switched there
 * and the integration restarted (CVodeReInit), so no step spans a discontinuity. This
 * path shares only the model's definition (stepper_model_kinematics) with the FAST mode:
 * the hysteresis is integrated in its rate form (bouc_wen_rate), the amplifiers as
 * states, the energy terms as integrals of their powers (docs/models.md). */
#include "stepper_model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

enum { R_LIFT1, R_LIFT2, R_MODE1, R_MODE2, R_GUIDE, N_ROOTS };
enum { EVENTS_PER_SAMPLE_MAX = 1000 };

typedef struct {
    SUNContext sun;
    N_Vector y;
    N_Vector abs_tol;
    SUNMatrix jac;
    SUNLinearSolver solver;
    void *cvode;
    stepper_model_t *m;
    double sign[2]; /* slip direction of a slipping contact */
    bool guide_slip;
    double guide_sign;
} stepper_cvode_t;

typedef struct {
    double dva[STEPPER_CHANNELS], dh[STEPPER_CHANNELS];
    double dzeta[2], dxi[2], dw[2], dr[2];
    double r_m[2]; /* mu k_n (zeta - gap) / k_t, unclamped (negative when lifted) */
} stepper_rates_t;

static void rates(const stepper_model_t *m, const double *y, stepper_rates_t *r)
{
    const stepper_config_t *c = &m->cfg;
    for (int i = 0; i < STEPPER_CHANNELS; i++) {
        r->dva[i] = m->amplifier_rate_per_s * (m->target_V[i] - y[Y_VA + i]);
        if (m->shear_pi && (i == STEPPER_S1 || i == STEPPER_S2)) { /* h = d va - Gamma[va] */
            double slope_m_per_V;
            stepper_model_pi_free_m(m, i - STEPPER_S1, y[Y_VA + i], r->dva[i], &slope_m_per_V);
            r->dh[i] = (c->shear.d_m_per_V - slope_m_per_V) * r->dva[i];
        } else {
            r->dh[i] = c->hysteresis_enabled
                           ? bouc_wen_rate(stepper_model_element(m, i), r->dva[i], y[Y_H + i])
                           : 0.0;
        }
    }
    const double r_per_zeta =
        c->friction_coefficient * c->normal_stiffness_N_per_m / c->tangential_stiffness_N_per_m;
    stepper_kinematics_t k;
    stepper_model_kinematics(m, y, &k);
    for (int g = 0; g < 2; g++) {
        const int ci = STEPPER_C1 + g, si = STEPPER_S1 + g;
        r->r_m[g] = r_per_zeta * (k.zeta_m[g] - c->contact_gap_m);
        r->dzeta[g] = c->clamp.d_m_per_V * r->dva[ci] - r->dh[ci];
        r->dxi[g] = c->shear.d_m_per_V * r->dva[si] - r->dh[si] + c->tilt_rad[g] * r->dzeta[g];
        r->dw[g] = r->dxi[g] - y[Y_V];
        r->dr[g] = m->contact[g] == STEPPER_CONTACT_LIFTED ? 0.0 : r_per_zeta * r->dzeta[g];
    }
}

static int stepper_rhs(sunrealtype t, N_Vector yv, N_Vector ydot, void *user)
{
    (void)t;
    const stepper_cvode_t *cv = user;
    const stepper_model_t *m = cv->m;
    const stepper_config_t *c = &m->cfg;
    const double *y = N_VGetArrayPointer(yv);
    double *dy = N_VGetArrayPointer(ydot);
    stepper_rates_t r;
    rates(m, y, &r);
    for (int i = 0; i < STEPPER_CHANNELS; i++) {
        dy[Y_VA + i] = r.dva[i];
        /* a shear PI's h is algebraic (stepper_model_kinematics), its copy set at the sample's end */
        dy[Y_H + i] = m->shear_pi && (i == STEPPER_S1 || i == STEPPER_S2) ? 0.0 : r.dh[i];
    }
    stepper_kinematics_t k;
    stepper_model_kinematics(m, y, &k);
    double force_N[2], work_W = 0.0, slip_W = 0.0;
    for (int g = 0; g < 2; g++) {
        double da;
        switch (m->contact[g]) {
        case STEPPER_CONTACT_LIFTED:
            force_N[g] = 0.0, da = r.dw[g];
            break;
        case STEPPER_CONTACT_STICK:
            force_N[g] = k.force_N[g], da = 0.0;
            break;
        default:
            force_N[g] = k.force_N[g], da = r.dw[g] - cv->sign[g] * r.dr[g];
        }
        dy[Y_A1 + g] = da;
        work_W += force_N[g] * r.dxi[g];
        slip_W += force_N[g] * da;
    }
    const double guide_N = k.guide_N;
    dy[Y_AG] = cv->guide_slip ? y[Y_V] : 0.0;
    dy[Y_X] = y[Y_V];
    dy[Y_V] = (force_N[0] + force_N[1] - guide_N - c->guide_damping_N_s_per_m * y[Y_V]) / c->mover_mass_kg;
    dy[Y_WORK] = work_W;
    dy[Y_SLIP] = slip_W;
    dy[Y_GUIDE] = guide_N * dy[Y_AG] + c->guide_damping_N_s_per_m * y[Y_V] * y[Y_V];
    return 0;
}

/* Each root function is positive while its mode holds and crosses zero downwards where it
 * ends (CVodeSetRootDirection -1). */
static int stepper_roots(sunrealtype t, N_Vector yv, sunrealtype *gout, void *user)
{
    (void)t;
    const stepper_cvode_t *cv = user;
    const stepper_model_t *m = cv->m;
    const stepper_config_t *c = &m->cfg;
    const double *y = N_VGetArrayPointer(yv);
    stepper_rates_t r;
    rates(m, y, &r);
    stepper_kinematics_t k;
    stepper_model_kinematics(m, y, &k);
    for (int g = 0; g < 2; g++) {
        const double above_m = k.zeta_m[g] - c->contact_gap_m;
        gout[R_LIFT1 + g] = m->contact[g] == STEPPER_CONTACT_LIFTED ? -above_m : above_m;
        switch (m->contact[g]) {
        case STEPPER_CONTACT_LIFTED:
            gout[R_MODE1 + g] = 1.0;
            break;
        case STEPPER_CONTACT_STICK:
            gout[R_MODE1 + g] = r.r_m[g] - fabs(k.w_m[g] - y[Y_A1 + g]);
            break;
        default:
            gout[R_MODE1 + g] = cv->sign[g] * (r.dw[g] - cv->sign[g] * r.dr[g]); /* slip rate */
        }
    }
    const double r_guide_m = c->guide_friction_N / c->guide_stiffness_N_per_m;
    gout[R_GUIDE] = cv->guide_slip ? cv->guide_sign * y[Y_V] : r_guide_m - fabs(y[Y_X] - y[Y_AG]);
    return 0;
}

static double sign_of(double v)
{
    return v < 0.0 ? -1.0 : 1.0;
}

/* A contact that is (or just came) in contact: stick unless the free relative motion
 * outruns the growth of the friction bound, then slip that way. */
static void enter_contact(stepper_cvode_t *cv, int g, const stepper_rates_t *r)
{
    stepper_model_t *m = cv->m;
    if (fabs(r->dw[g]) > r->dr[g]) {
        m->contact[g] = STEPPER_CONTACT_SLIP;
        cv->sign[g] = sign_of(r->dw[g]);
    } else {
        m->contact[g] = STEPPER_CONTACT_STICK;
    }
}

/* After an event or a change of the held drive: the modes made consistent with y and the
 * rates, and the slipping plays put exactly on their bounds (no drift). */
static void settle_modes(stepper_cvode_t *cv, const int *fired)
{
    stepper_model_t *m = cv->m;
    const stepper_config_t *c = &m->cfg;
    double *y = m->y;
    stepper_kinematics_t k;
    stepper_model_kinematics(m, y, &k);
    stepper_rates_t r;
    for (int g = 0; g < 2; g++) {
        rates(m, y, &r);
        if (fired[R_LIFT1 + g]) {
            if (m->contact[g] == STEPPER_CONTACT_LIFTED) {
                m->contact[g] = STEPPER_CONTACT_STICK; /* touchdown: F = 0 */
                y[Y_A1 + g] = k.w_m[g];
                rates(m, y, &r);
                enter_contact(cv, g, &r);
            } else {
                m->contact[g] = STEPPER_CONTACT_LIFTED; /* lift off */
                y[Y_A1 + g] = k.w_m[g];
            }
        } else if (fired[R_MODE1 + g]) {
            if (m->contact[g] == STEPPER_CONTACT_STICK) {
                m->contact[g] = STEPPER_CONTACT_SLIP;
                cv->sign[g] = sign_of(k.w_m[g] - y[Y_A1 + g]);
            } else if (m->contact[g] == STEPPER_CONTACT_SLIP) {
                m->contact[g] = STEPPER_CONTACT_STICK;
            }
        } else if (m->contact[g] == STEPPER_CONTACT_SLIP &&
                   cv->sign[g] * (r.dw[g] - cv->sign[g] * r.dr[g]) < 0.0) {
            m->contact[g] = STEPPER_CONTACT_STICK; /* the drive changed: the slip stops */
        }
        if (m->contact[g] == STEPPER_CONTACT_SLIP)
            y[Y_A1 + g] = k.w_m[g] - cv->sign[g] * fmax(r.r_m[g], 0.0);
        else if (m->contact[g] == STEPPER_CONTACT_LIFTED)
            y[Y_A1 + g] = k.w_m[g];
    }
    const double r_guide_m = c->guide_friction_N / c->guide_stiffness_N_per_m;
    if (fired[R_GUIDE]) {
        if (cv->guide_slip) {
            cv->guide_slip = false;
        } else {
            cv->guide_slip = true;
            cv->guide_sign = sign_of(y[Y_X] - y[Y_AG]);
        }
    }
    if (cv->guide_slip)
        y[Y_AG] = y[Y_X] - cv->guide_sign * r_guide_m;
}

static void cvode_destroy(void *self)
{
    stepper_cvode_t *cv = self;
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

static void *cvode_create(stepper_model_t *m, char *why, size_t why_bytes)
{
    const stepper_config_t *c = &m->cfg;
    const char *failed = "out of memory";
    stepper_cvode_t *cv = calloc(1, sizeof *cv);
    if (!cv)
        goto fail;
    cv->m = m;
    failed = "SUNDIALS context, vectors or dense matrix";
    if (SUNContext_Create(NULL, &cv->sun) != 0)
        goto fail;
    cv->y = N_VMake_Serial(Y_N, m->y, cv->sun);
    cv->abs_tol = N_VNew_Serial(Y_N, cv->sun);
    if (!cv->y || !cv->abs_tol)
        goto fail;
    double *tol = N_VGetArrayPointer(cv->abs_tol);
    const double atol_m = c->absolute_tolerance_m;
    for (int i = 0; i < STEPPER_CHANNELS; i++) {
        tol[Y_VA + i] = atol_m / stepper_model_element(m, i)->d_m_per_V;
        tol[Y_H + i] = atol_m;
    }
    tol[Y_X] = tol[Y_A1] = tol[Y_A2] = tol[Y_AG] = atol_m;
    tol[Y_V] = atol_m * m->amplifier_rate_per_s;
    tol[Y_WORK] = tol[Y_SLIP] = tol[Y_GUIDE] = atol_m * 1.0; /* J: the tolerance times a 1 N force */
    /* At rest: a contact already closed at t = 0 (a length mismatch beyond the gap) sticks. */
    stepper_kinematics_t k;
    stepper_model_kinematics(m, m->y, &k);
    for (int g = 0; g < 2; g++)
        m->contact[g] = k.normal_N[g] > 0.0 ? STEPPER_CONTACT_STICK : STEPPER_CONTACT_LIFTED;
    failed = "CVODE set-up";
    int dir[N_ROOTS];
    for (int i = 0; i < N_ROOTS; i++)
        dir[i] = -1;
    cv->cvode = CVodeCreate(CV_BDF, cv->sun);
    if (!cv->cvode || CVodeInit(cv->cvode, stepper_rhs, 0.0, cv->y) != CV_SUCCESS ||
        CVodeSVtolerances(cv->cvode, c->relative_tolerance, cv->abs_tol) != CV_SUCCESS ||
        CVodeSetUserData(cv->cvode, cv) != CV_SUCCESS ||
        CVodeSetMaxNumSteps(cv->cvode, 100000) != CV_SUCCESS ||
        CVodeRootInit(cv->cvode, N_ROOTS, stepper_roots) != CV_SUCCESS ||
        CVodeSetRootDirection(cv->cvode, dir) != CV_SUCCESS)
        goto fail;
    cv->jac = SUNDenseMatrix(Y_N, Y_N, cv->sun);
    cv->solver = cv->jac ? SUNLinSol_Dense(cv->y, cv->jac, cv->sun) : NULL;
    if (!cv->solver || CVodeSetLinearSolver(cv->cvode, cv->solver, cv->jac) != CV_SUCCESS)
        goto fail;
    return cv;
fail:
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, "mechanics = cvode: %s failed", failed);
    cvode_destroy(cv);
    return NULL;
}

static int cvode_step(void *self, stepper_model_t *m, int64_t k, int64_t *steps, int64_t *events)
{
    stepper_cvode_t *cv = self;
    const double t0_s = (double)k * m->cfg.sample_period_s;
    const double t1_s = (double)(k + 1) * m->cfg.sample_period_s;
    int none[N_ROOTS] = {0};
    settle_modes(cv, none); /* the new drive may stop a slip */
    double t_s = t0_s;
    for (int n_events = 0;; n_events++) {
        if (n_events > EVENTS_PER_SAMPLE_MAX || CVodeReInit(cv->cvode, t_s, cv->y) != CV_SUCCESS ||
            CVodeSetStopTime(cv->cvode, t1_s) != CV_SUCCESS)
            return STEPPER_E_SOLVER;
        sunrealtype t_reached = t_s;
        int rc = CVode(cv->cvode, t1_s, cv->y, &t_reached, CV_NORMAL);
        long n = 0;
        CVodeGetNumSteps(cv->cvode, &n);
        *steps += n;
        if (rc < 0)
            return STEPPER_E_SOLVER;
        t_s = t_reached;
        if (rc != CV_ROOT_RETURN)
            break;
        int fired[N_ROOTS];
        if (CVodeGetRootInfo(cv->cvode, fired) != CV_SUCCESS)
            return STEPPER_E_SOLVER;
        settle_modes(cv, fired);
        ++*events;
        if (!(t_s < t1_s))
            break;
    }
    for (int g = 0; m->shear_pi && g < 2; g++) { /* the plays move to va at the sample instant */
        const double va = m->y[Y_VA + STEPPER_S1 + g];
        m->y[Y_H + STEPPER_S1 + g] =
            m->cfg.shear.d_m_per_V * va - stepper_model_pi_free_m(m, g, va, 0.0, NULL);
        stepper_model_pi_commit(m, g, va);
    }
    settle_modes(cv, none); /* a lifted or slipping play exactly where its mode puts it */
    return STEPPER_OK;
}

const stepper_integrator_t stepper_integrator_cvode = {cvode_create, cvode_step, cvode_destroy};
