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
enum { N_ALL_MAX = N_STATES_MAX + PLANT_CREEP_MAX };
enum { EXACT_LEVELS = 6 };           /* a sample bisected down to T / 32 at most */

/* The exact discretization over one interval of length T / 2^level:
 * s(end) = phi s(start) + g_target r + sum_i g_node[i] h(node i) (row-major phi, n x n;
 * the rows and columns of S_H are those of a constant: h comes from the hysteresis
 * model). check_w: midpoints in w between consecutive nodes, where the interpolant
 * (check_basis: the Lagrange basis there) is compared with the model. */
typedef struct {
    double node_w[PLANT_EXACT_NODES_MAX];   /* w = exp(-a tau) at each node, 1 first */
    double phi[N_ALL_MAX * N_ALL_MAX];
    double g_target[N_ALL_MAX];
    double g_node[PLANT_EXACT_NODES_MAX][N_ALL_MAX];
    double check_w[PLANT_EXACT_NODES_MAX];
    double check_basis[PLANT_EXACT_NODES_MAX][PLANT_EXACT_NODES_MAX];
} exact_level_t;

const char *const plant_restart_names[] = {"every_sample", "on_change", "never", NULL};
const char *const plant_method_names[] = {"bdf", "adams", NULL};
const char *const plant_mechanics_names[] = {"exact", "cvode", NULL};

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
    bool mpi;                        /* hysteresis on, model MPI */
    double play_y[PI_MAX_PLAYS];     /* MPI play states at the last sample instant */
    /* PLANT_MECHANICS_EXACT */
    int n_nodes;
    double h_tolerance_m;            /* allowed interpolation error of h: CVODE's atol on h */
    exact_level_t *level;            /* EXACT_LEVELS of them */
    int64_t exact_steps;             /* intervals advanced (>= 1 per sample) */
    plant_state_t state;
    plant_solver_stats_t stats;
};

void plant_config_default(plant_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->sample_period_s = 1e-4;               /* 10 kHz, the fast rate of docs/architecture.md */
    /* LA75 amplifier, 0-150 V (seed 000, docs/papers.md). PEA_COMMAND carries the output setpoint, so
     * the gain from command to output is 1 (the LA75's 20 V/V sits between a DAC and
     * the stack in hardware). Its small-signal bandwidth on the APA230L's capacitance
     * is not given in seed 000: 5 kHz is an assumption of this preset. */
    cfg->amplifier_gain = 1.0;
    cfg->amplifier_bandwidth_Hz = 5000.0;
    cfg->amplifier_min_V = 0.0;
    cfg->amplifier_max_V = 150.0;
    cfg->hysteresis_enabled = true;
    cfg->hysteresis_model = PLANT_HYSTERESIS_BOUC_WEN;
    bouc_wen_params_apa230l(&cfg->bouc_wen);   /* seed 000, Table 1 */
    cfg->mpi.n_play = 0;                       /* none: a preset gives them (p611_1s.ini) */
    cfg->mass_kg = 0.0150;                     /* seed 000, Table 1 */
    cfg->damping_N_s_per_m = 150.0;            /* seed 000, Table 1 */
    cfg->stiffness_N_per_m = 2.0e8;            /* seed 000, Table 1 */
    /* Seed 000: 150 V gives ~230 um at the output. docs/models.md's 230e-6 / (d 150 V) = 10.7
     * ignores h; with the Bouc-Wen state the 0-150 V 1 Hz loop peaks at 230 um for 11.5. */
    cfg->amplification = 11.5;
    cfg->sensor_bandwidth_Hz = 0.0;            /* seed 000 models an ideal sensor */
    cfg->sensor_offset_m = 0.0;
    cfg->sensor_noise_rms_m = 0.0;
    cfg->sensor_resolution_m = 0.0;
    cfg->noise_seed = 0x9e3779b97f4a7c15ull;
    /* Solver: each choice measured by bench/plant_speed.c (speed, and error against the
     * closed-form ZOH response); see the comment in plant_step. */
    cfg->mechanics = PLANT_MECHANICS_EXACT;    /* measured by bench/plant_speed.c against cvode:
                                                  tests/plant/test_plant_exact.c */
    cfg->exact_nodes = 6;                      /* test_plant_exact: 12 nodes change the output by
                                                  < 1e-3 nm in closed loop */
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
        return fail_why(why, why_bytes, "[plant] sample_period_s must be > 0");
    if (!(c->amplifier_gain > 0.0 && isfinite(c->amplifier_gain)))
        return fail_why(why, why_bytes, "[amplifier] gain must be > 0");
    if (!(c->amplifier_min_V < c->amplifier_max_V) || !isfinite(c->amplifier_min_V) ||
        !isfinite(c->amplifier_max_V))
        return fail_why(why, why_bytes, "[amplifier] min_V must be below max_V");
    if (!isfinite(c->amplifier_bandwidth_Hz))
        return fail_why(why, why_bytes, "[amplifier] bandwidth_Hz must be finite");
    if (c->hysteresis_enabled && !(c->amplifier_bandwidth_Hz > 0.0))
        return fail_why(why, why_bytes,
                        "[hysteresis] needs a continuous amplifier output: [amplifier] bandwidth_Hz > 0");
    char bw_why[200];
    if (bouc_wen_params_why(&c->bouc_wen, bw_why, sizeof bw_why)) {
        if (why && why_bytes > 0)
            snprintf(why, (size_t)why_bytes, "[hysteresis] Bouc-Wen: %s", bw_why);
        return PLANT_E_CONFIG;
    }
    if ((int)c->hysteresis_model < 0 || (int)c->hysteresis_model > PLANT_HYSTERESIS_MPI)
        return fail_why(why, why_bytes, "[hysteresis] model: bouc-wen or mpi");
    if (c->hysteresis_enabled && c->hysteresis_model == PLANT_HYSTERESIS_MPI) {
        char mpi_why[96];
        if (pi_config_check(&c->mpi, mpi_why, sizeof mpi_why) != PI_OK) {
            if (why && why_bytes > 0)
                snprintf(why, (size_t)why_bytes, "[mpi]: %s", mpi_why);
            return PLANT_E_CONFIG;
        }
        if (c->mpi.dead_zone_first)
            return fail_why(why, why_bytes, "[mpi]: the plant takes the forward model (plays, then dead zones)");
    }
    if ((int)c->mechanics < 0 || (int)c->mechanics > PLANT_MECHANICS_CVODE)
        return fail_why(why, why_bytes, "[solver] mechanics: exact or cvode");
    if (c->exact_nodes < 2 || c->exact_nodes > PLANT_EXACT_NODES_MAX)
        return fail_why(why, why_bytes, "[solver] exact_nodes must be 2..12");
    if (!(c->mass_kg > 0.0 && c->stiffness_N_per_m > 0.0 && c->damping_N_s_per_m >= 0.0 &&
          isfinite(c->mass_kg) && isfinite(c->stiffness_N_per_m) && isfinite(c->damping_N_s_per_m)))
        return fail_why(why, why_bytes, "[dynamics] needs mass_kg > 0, stiffness_N_per_m > 0, damping_N_s_per_m >= 0");
    if (!(c->amplification > 0.0 && isfinite(c->amplification)))
        return fail_why(why, why_bytes, "[dynamics] amplification must be > 0");
    if (!isfinite(c->sensor_bandwidth_Hz))
        return fail_why(why, why_bytes, "[sensor] bandwidth_Hz must be finite");
    if (c->creep_n < 0 || c->creep_n > PLANT_CREEP_MAX || c->creep_n_time_constants != c->creep_n)
        return fail_why(why, why_bytes, "[creep] needs as many gains_m_per_V as time_constants_s, at most 4");
    for (int i = 0; i < c->creep_n; i++)
        if (!(isfinite(c->creep_gain_m_per_V[i]) && c->creep_time_constant_s[i] > 0.0 &&
              isfinite(c->creep_time_constant_s[i])))
            return fail_why(why, why_bytes, "[creep] needs finite gains_m_per_V and time_constants_s > 0");
    if (!(c->sensor_noise_rms_m >= 0.0 && c->sensor_resolution_m >= 0.0 && isfinite(c->sensor_offset_m) &&
          isfinite(c->sensor_noise_rms_m) && isfinite(c->sensor_resolution_m)))
        return fail_why(why, why_bytes, "[sensor] noise_rms_m and resolution_m must be >= 0");
    if (!(c->relative_tolerance > 0.0 && c->relative_tolerance < 1e-2))
        return fail_why(why, why_bytes, "[solver] relative_tolerance must be in (0, 1e-2)");
    if (!isfinite(c->absolute_tolerance_m))
        return fail_why(why, why_bytes, "[solver] absolute_tolerance_m must be finite");
    if ((int)c->solver_method < 0 || (int)c->solver_method > PLANT_METHOD_ADAMS)
        return fail_why(why, why_bytes, "[solver] method: bdf or adams");
    if (c->max_order < 1 || c->max_order > (c->solver_method == PLANT_METHOD_BDF ? 5 : 12))
        return fail_why(why, why_bytes, "[solver] max_order must be 1..5 (BDF) or 1..12 (Adams)");
    if ((int)c->solver_restart < 0 || (int)c->solver_restart > PLANT_RESTART_NEVER)
        return fail_why(why, why_bytes, "[solver] restart: every_sample, on_change or never");
    return PLANT_OK;
}

/* Amplifier output the command asks for: gain, then output saturation. */
static double amplifier_target(const plant_config_t *c, double u_V)
{
    return fmin(fmax(c->amplifier_gain * u_V, c->amplifier_min_V), c->amplifier_max_V);
}

/* The MPI's free stack displacement Gamma[va] [m] for an input that went monotonically
 * from the last sample instant's va to va (seed 001 eqs. (1), (4), (6)-(8)): each play
 * moves from its state at that instant, which a monotone input makes exact. slope_m_per_V
 * (may be NULL): dGamma/dva there, for the Jacobian. */
static double mpi_free_m(const plant_t *p, double va_V, double *slope_m_per_V)
{
    const pi_config_t *m = &p->cfg.mpi;
    double v = 0.0, dv = 0.0;
    for (int i = 0; i < m->n_play; i++) {
        const double r = m->play_threshold[i], y0 = p->play_y[i];
        v += m->play_weight[i] * play_step(r, va_V, y0);
        if (va_V - r > y0 || va_V + r < y0)      /* the play is being pushed */
            dv += m->play_weight[i];
    }
    if (m->n_dead_zone == 0) {
        if (slope_m_per_V)
            *slope_m_per_V = dv;
        return v;
    }
    double dz = 0.0;
    for (int j = 0; j < m->n_dead_zone; j++)
        if (!(m->dead_zone_threshold[j] > 0.0) || v > m->dead_zone_threshold[j])
            dz += m->dead_zone_weight[j];
    if (slope_m_per_V)
        *slope_m_per_V = dz * dv;
    return dead_zone_sum(m->n_dead_zone, m->dead_zone_threshold, m->dead_zone_weight, v);
}

/* Advances the MPI's play states to the amplifier output at a sample instant. */
static void mpi_commit(plant_t *p, double va_V)
{
    const pi_config_t *m = &p->cfg.mpi;
    for (int i = 0; i < m->n_play; i++)
        p->play_y[i] = play_step(m->play_threshold[i], va_V, p->play_y[i]);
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
    double free_m = p->mpi ? mpi_free_m(p, s[S_VA], NULL) : d * s[S_VA] - s[S_H];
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
    const plant_t *p = user;
    const plant_config_t *c = &p->cfg;
    const double *s = N_VGetArrayPointer(y);
    double wa = p->amplifier_rate_per_s;
    double k_per_m = c->stiffness_N_per_m / c->mass_kg;
    SUNMatZero(J);
    SM_ELEMENT_D(J, S_VA, S_VA) = -wa;
    SM_ELEMENT_D(J, S_X, S_V) = 1.0;
    double dfree_dva = c->bouc_wen.d_m_per_V;
    if (p->mpi)
        mpi_free_m(p, s[S_VA], &dfree_dva);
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

/* ---- PLANT_MECHANICS_EXACT: the exact discretization of the linear part ---- */

enum { N_AUG_MAX = N_ALL_MAX + PLANT_EXACT_NODES_MAX };

/* The linear part s' = A s + b_target r + b_h h (row-major A, n x n): the Jacobian of
 * plant_rhs without the hysteresis row (h is an input here), free displacement d va - h. */
static void linear_model(const plant_t *p, double *A, double *b_target, double *b_h)
{
    const plant_config_t *c = &p->cfg;
    const int n = p->n_states;
    const double k_per_m = c->stiffness_N_per_m / c->mass_kg;
    memset(A, 0, (size_t)(n * n) * sizeof *A);
    memset(b_target, 0, (size_t)n * sizeof *b_target);
    memset(b_h, 0, (size_t)n * sizeof *b_h);
    A[S_VA * n + S_VA] = -p->amplifier_rate_per_s;
    b_target[S_VA] = p->amplifier_rate_per_s;
    A[S_X * n + S_V] = 1.0;
    A[S_V * n + S_VA] = k_per_m * c->bouc_wen.d_m_per_V;
    A[S_V * n + S_X] = -k_per_m;
    A[S_V * n + S_V] = -c->damping_N_s_per_m / c->mass_kg;
    b_h[S_V] = -k_per_m;
    if (p->creep_base > S_YS) {
        A[S_YS * n + S_X] = p->sensor_rate_per_s * c->amplification;
        A[S_YS * n + S_YS] = -p->sensor_rate_per_s;
    }
    for (int i = 0; i < c->creep_n; i++) {
        const int j = p->creep_base + i;
        A[j * n + S_VA] = c->creep_gain_m_per_V[i] / c->creep_time_constant_s[i];
        A[j * n + j] = -1.0 / c->creep_time_constant_s[i];
        A[S_V * n + j] = k_per_m;
    }
}

static void mat_mul(int n, const double *a, const double *b, double *out)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double sum = 0.0;
            for (int k = 0; k < n; k++)
                sum += a[i * n + k] * b[k * n + j];
            out[i * n + j] = sum;
        }
}

/* exp(m), n x n: scaling and squaring, Taylor series of degree 24 on m / 2^s with
 * |m / 2^s|_1 <= 1/2 (truncation below 1e-30 relative). The caller balances m. */
static void expm(int n, const double *m, double *e)
{
    double norm = 0.0;
    for (int j = 0; j < n; j++) {
        double col = 0.0;
        for (int i = 0; i < n; i++)
            col += fabs(m[i * n + j]);
        norm = fmax(norm, col);
    }
    int squarings = 0;
    while (norm > 0.5 && squarings < 60) {
        norm *= 0.5;
        squarings++;
    }
    double x[N_AUG_MAX * N_AUG_MAX], term[N_AUG_MAX * N_AUG_MAX], tmp[N_AUG_MAX * N_AUG_MAX];
    const double scale = ldexp(1.0, -squarings);
    for (int i = 0; i < n * n; i++) {
        x[i] = m[i] * scale;
        term[i] = e[i] = 0.0;
    }
    for (int i = 0; i < n; i++)
        term[i * n + i] = e[i * n + i] = 1.0;
    for (int k = 1; k <= 24; k++) {
        mat_mul(n, term, x, tmp);
        for (int i = 0; i < n * n; i++) {
            term[i] = tmp[i] / k;
            e[i] += term[i];
        }
    }
    for (int s = 0; s < squarings; s++) {
        mat_mul(n, e, e, tmp);
        memcpy(e, tmp, (size_t)(n * n) * sizeof *e);
    }
}

/* exp over an interval T of [[A, b e_j^T], [0, Z]] (Z: nz x nz, the linear ODE z' = Z z
 * of the forcing functions, z(0) = e_0): Phi = e^{AT} and g = the response of the
 * state at T to the forcing b z_j(t), from rest. Computed on the system balanced by each
 * state's range (scale; b_scale for the z), so that the stack's metres and the
 * velocity's metres per second weigh alike in the matrix norm. */
static void exp_response(const plant_t *p, double T, const double *A, const double *b, double b_scale, int nz,
                         const double *Z, int j, const double *scale, double *phi, double *g)
{
    const int n = p->n_states, na = n + nz;
    double m[N_AUG_MAX * N_AUG_MAX] = {0}, e[N_AUG_MAX * N_AUG_MAX];
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < n; k++)
            m[i * na + k] = A[i * n + k] * T * scale[k] / scale[i];
        m[i * na + n + j] = b[i] * T * b_scale / scale[i];
    }
    for (int i = 0; i < nz; i++)
        for (int k = 0; k < nz; k++)
            m[(n + i) * na + n + k] = Z[i * nz + k] * T;
    expm(na, m, e);
    for (int i = 0; i < n; i++) {
        if (phi)
            for (int k = 0; k < n; k++)
                phi[i * n + k] = e[i * na + k] * scale[i] / scale[k];
        g[i] = e[i * na + n] * scale[i] / b_scale;
    }
}

/* Inverse of the n x n matrix a (destroyed) by Gauss-Jordan with partial pivoting. */
static int invert(int n, double *a, double *inv)
{
    for (int i = 0; i < n * n; i++)
        inv[i] = 0.0;
    for (int i = 0; i < n; i++)
        inv[i * n + i] = 1.0;
    for (int col = 0; col < n; col++) {
        int piv = col;
        for (int r = col + 1; r < n; r++)
            if (fabs(a[r * n + col]) > fabs(a[piv * n + col]))
                piv = r;
        if (!(fabs(a[piv * n + col]) > 0.0))
            return -1;
        for (int k = 0; k < n; k++) {
            double t = a[col * n + k]; a[col * n + k] = a[piv * n + k]; a[piv * n + k] = t;
            t = inv[col * n + k]; inv[col * n + k] = inv[piv * n + k]; inv[piv * n + k] = t;
        }
        const double d = a[col * n + col];
        for (int k = 0; k < n; k++) {
            a[col * n + k] /= d;
            inv[col * n + k] /= d;
        }
        for (int r = 0; r < n; r++) {
            if (r == col)
                continue;
            const double f = a[r * n + col];
            for (int k = 0; k < n; k++) {
                a[r * n + k] -= f * a[col * n + k];
                inv[r * n + k] -= f * inv[col * n + k];
            }
        }
    }
    return 0;
}

/* One level's tables for intervals of length T. Within an interval va is affine in
 * w = e^{-a t}, so h is a smooth function of z = (1 - w) / (1 - e^{-aT}), which goes
 * from 0 to 1; h is taken as the polynomial sum_j c_j z^j through its values at the
 * nodes. The powers z_j = z^j obey the linear ODE z_j' = j a (z_{j-1} / u - z_j),
 * u = 1 - e^{-aT}, z(0) = e_0, so the response g_j of the state to b_h z_j(t) is one
 * matrix exponential; the state at T gets sum_j c_j g_j = sum_i G_i h_i with
 * G_i = sum_j g_j (V^-1)_{ji}, V_{ij} = z_i^j. The nodes are Chebyshev-Lobatto on
 * [0, 1] in z: the first is the interval's start, the last its end. (Powers of w
 * itself are exact too but make V hopeless on the short intervals of deep levels.)
 * An ideal amplifier (a = 0) only runs without hysteresis: h is constant, one node. */
static int exact_setup_level(plant_t *p, double T, exact_level_t *lv)
{
    const plant_config_t *c = &p->cfg;
    const int n = p->n_states;
    double A[N_ALL_MAX * N_ALL_MAX], b_target[N_ALL_MAX], b_h[N_ALL_MAX], scale[N_ALL_MAX];
    linear_model(p, A, b_target, b_h);
    const double range_V = fmax(fmax(fabs(c->amplifier_min_V), fabs(c->amplifier_max_V)), 1e-300);
    const double range_m = c->bouc_wen.d_m_per_V * range_V;
    for (int i = 0; i < n; i++)
        scale[i] = range_m;
    scale[S_VA] = range_V;
    scale[S_V] = range_m * sqrt(c->stiffness_N_per_m / c->mass_kg);
    if (p->creep_base > S_YS)
        scale[S_YS] = range_m * c->amplification;
    const double zero = 0.0;
    exp_response(p, T, A, b_target, range_V, 1, &zero, 0, scale, lv->phi, lv->g_target);
    const double a = p->amplifier_rate_per_s;
    const int nn = p->n_nodes;
    double g[PLANT_EXACT_NODES_MAX][N_ALL_MAX];
    if (nn == 1) {
        exp_response(p, T, A, b_h, range_m, 1, &zero, 0, scale, NULL, g[0]);
        lv->node_w[0] = 1.0;
        memcpy(lv->g_node[0], g[0], (size_t)n * sizeof g[0][0]);
        return 0;
    }
    const double u_end = -expm1(-a * T);
    double Z[PLANT_EXACT_NODES_MAX * PLANT_EXACT_NODES_MAX] = {0};
    for (int j = 1; j < nn; j++) {
        Z[j * nn + j - 1] = j * a / u_end;
        Z[j * nn + j] = -j * a;
    }
    for (int j = 0; j < nn; j++)
        exp_response(p, T, A, b_h, range_m, nn, Z, j, scale, NULL, g[j]);
    double v[PLANT_EXACT_NODES_MAX * PLANT_EXACT_NODES_MAX], v_inv[PLANT_EXACT_NODES_MAX * PLANT_EXACT_NODES_MAX];
    double node_z[PLANT_EXACT_NODES_MAX];
    for (int i = 0; i < nn; i++) {
        node_z[i] = i == 0 ? 0.0 : i == nn - 1 ? 1.0 : 0.5 * (1.0 - cos(M_PI * i / (nn - 1)));
        lv->node_w[i] = 1.0 - u_end * node_z[i];
        double pw = 1.0;
        for (int j = 0; j < nn; j++, pw *= node_z[i])
            v[i * nn + j] = pw;
    }
    if (invert(nn, v, v_inv) != 0)
        return -1;
    for (int i = 0; i < nn; i++)
        for (int r = 0; r < n; r++) {
            double sum = 0.0;
            for (int j = 0; j < nn; j++)
                sum += g[j][r] * v_inv[j * nn + i];
            lv->g_node[i][r] = sum;
        }
    for (int m = 0; m + 1 < nn; m++) {   /* Lagrange basis at the midpoints */
        const double z = 0.5 * (node_z[m] + node_z[m + 1]);
        lv->check_w[m] = 1.0 - u_end * z;
        for (int i = 0; i < nn; i++) {
            double l = 1.0;
            for (int j = 0; j < nn; j++)
                if (j != i)
                    l *= (z - node_z[j]) / (node_z[i] - node_z[j]);
            lv->check_basis[m][i] = l;
        }
    }
    return 0;
}

static int exact_setup(plant_t *p)
{
    p->n_nodes = p->amplifier_rate_per_s > 0.0 ? p->cfg.exact_nodes : 1;
    p->level = calloc(EXACT_LEVELS, sizeof *p->level);
    if (!p->level)
        return -1;
    for (int l = 0; l < EXACT_LEVELS; l++)
        if (exact_setup_level(p, ldexp(p->cfg.sample_period_s, -l), &p->level[l]) != 0)
            return -1;
    p->h_tolerance_m = N_VGetArrayPointer(p->abs_tol)[S_H];
    return 0;
}

/* h [m] after the amplifier output went monotonically from va_prev to va (h_prev there). */
static double hysteresis_at(const plant_t *p, double h_prev_m, double va_prev_V, double va_V)
{
    const plant_config_t *c = &p->cfg;
    if (!c->hysteresis_enabled)
        return h_prev_m;
    if (p->mpi)
        return c->bouc_wen.d_m_per_V * va_V - mpi_free_m(p, va_V, NULL);
    return bouc_wen_observe(&c->bouc_wen, h_prev_m, va_V - va_prev_V);
}

/* Advances s (p->n_states values) over one interval of the given level with the target
 * r held. The model's h at the midpoints between nodes is compared with the
 * interpolant; where they differ by more than h_tolerance_m (h crosses 0 and Bouc-Wen's
 * h'' jumps, an MPI play starts or stops moving) the interval is bisected. */
static void exact_advance(plant_t *p, int level, double *s, double r_V)
{
    const exact_level_t *lv = &p->level[level];
    const int n = p->n_states, nn = p->n_nodes;
    const bool check = p->cfg.hysteresis_enabled && level + 1 < EXACT_LEVELS;
    const double va0 = s[S_VA];
    double h[PLANT_EXACT_NODES_MAX], h_check[PLANT_EXACT_NODES_MAX];
    double h_m = s[S_H], va_prev = va0;
    for (int i = 0; i < nn; i++) {
        const double va_V = r_V + (va0 - r_V) * lv->node_w[i]; /* exact amplifier output */
        h[i] = h_m = hysteresis_at(p, h_m, va_prev, va_V);
        va_prev = va_V;
        if (check && i + 1 < nn) {
            const double vc_V = r_V + (va0 - r_V) * lv->check_w[i];
            h_m = h_check[i] = hysteresis_at(p, h_m, va_prev, vc_V);
            va_prev = vc_V;
        }
    }
    if (check) {
        double worst = 0.0;
        for (int m = 0; m + 1 < nn; m++) {
            double interp = 0.0;
            for (int i = 0; i < nn; i++)
                interp += lv->check_basis[m][i] * h[i];
            worst = fmax(worst, fabs(interp - h_check[m]));
        }
        if (worst > p->h_tolerance_m) {
            exact_advance(p, level + 1, s, r_V);
            exact_advance(p, level + 1, s, r_V);
            return;
        }
    }
    double next[N_ALL_MAX];
    for (int i = 0; i < n; i++) {
        double sum = lv->g_target[i] * r_V;
        for (int j = 0; j < n; j++)
            sum += lv->phi[i * n + j] * s[j];
        for (int k = 0; k < nn; k++)
            sum += lv->g_node[k][i] * h[k];
        next[i] = sum;
    }
    memcpy(s, next, (size_t)n * sizeof *s);
    s[S_H] = h[nn - 1];
    p->exact_steps++;
}

/* One sample of PLANT_MECHANICS_EXACT from the state in p->y. */
static void exact_step(plant_t *p, double r_V)
{
    double *s = N_VGetArrayPointer(p->y);
    exact_advance(p, 0, s, r_V);
    if (p->mpi)
        mpi_commit(p, s[S_VA]);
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
    p->mpi = cfg->hysteresis_enabled && cfg->hysteresis_model == PLANT_HYSTERESIS_MPI;
    memcpy(p->play_y, cfg->mpi.play_initial, sizeof p->play_y);
    s[S_VA] = v0;
    s[S_X] = cfg->bouc_wen.d_m_per_V * v0;
    if (p->mpi) {                    /* seed 001 eq. (2): the plays take v0 */
        mpi_commit(p, v0);
        s[S_X] = mpi_free_m(p, v0, NULL);
        s[S_H] = cfg->bouc_wen.d_m_per_V * v0 - s[S_X];
    }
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
    if (cfg->mechanics == PLANT_MECHANICS_EXACT && exact_setup(p) != 0)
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
    free(p->level);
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
    if (c->mechanics == PLANT_MECHANICS_EXACT) {
        int64_t before = p->exact_steps;
        exact_step(p, target_V);
        const int64_t steps = p->exact_steps - before;
        p->stats.samples++;
        p->stats.steps += steps;
        p->state.solver_steps += steps;
        if (steps > p->stats.max_steps_in_a_sample)
            p->stats.max_steps_in_a_sample = (int)steps;
        p->state.command_V = target_V / c->amplifier_gain;
        update_state(p, k + 1);
        return PLANT_OK;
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
    if (p->mpi) {                    /* the plays move to va at the sample instant */
        mpi_commit(p, s[S_VA]);
        s[S_H] = c->bouc_wen.d_m_per_V * s[S_VA] - mpi_free_m(p, s[S_VA], NULL);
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
