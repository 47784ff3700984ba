/* plant.h over plant_model.h: the integrator (plant_exact.c or plant_cvode.c) is
 * chosen once at create; this file holds what both share: the command's clamp, the
 * sensor, the published state and the statistics. */
#include "plant.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plant_model.h"

const char *const plant_restart_names[] = {"every_sample", "on_change", "never", NULL};
const char *const plant_method_names[] = {"bdf", "adams", NULL};
const char *const plant_mechanics_names[] = {"exact", "cvode", NULL};

static const plant_integrator_t *const integrators[] = {
    [PLANT_MECHANICS_EXACT] = &plant_integrator_exact,
    [PLANT_MECHANICS_CVODE] = &plant_integrator_cvode,
};

struct plant {
    plant_model_t model;
    const plant_integrator_t *integrator;
    void *integrator_state;          /* the integrator's own handle */
    uint64_t rng;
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
    cfg->channels = 1;
}

static int fail_why(char *why, size_t why_bytes, const char *text)
{
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, "%s", text);
    return PLANT_E_CONFIG;
}

int plant_config_check(const plant_config_t *c, char *why, size_t why_bytes)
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
            snprintf(why, why_bytes, "[hysteresis] Bouc-Wen: %s", bw_why);
        return PLANT_E_CONFIG;
    }
    if ((int)c->hysteresis_model < 0 || (int)c->hysteresis_model > PLANT_HYSTERESIS_MPI)
        return fail_why(why, why_bytes, "[hysteresis] model: bouc-wen or mpi");
    if (c->hysteresis_enabled && c->hysteresis_model == PLANT_HYSTERESIS_MPI) {
        char mpi_why[96];
        if (pi_config_check(&c->mpi, mpi_why, sizeof mpi_why) != PI_OK) {
            if (why && why_bytes > 0)
                snprintf(why, why_bytes, "[mpi]: %s", mpi_why);
            return PLANT_E_CONFIG;
        }
        if (c->mpi.dead_zone_first)
            return fail_why(why, why_bytes, "[mpi]: the plant takes the forward model (plays, then dead zones)");
    }
    if (c->channels < 1 || c->channels > PLANT_CHANNELS_MAX)
        return fail_why(why, why_bytes, "[plant] channels must be 1..8");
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

double plant_amplifier_target_V(const plant_config_t *c, double u_V)
{
    return fmin(fmax(c->amplifier_gain * u_V, c->amplifier_min_V), c->amplifier_max_V);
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
    const plant_config_t *c = &p->model.cfg;
    double y = filtered_m + c->sensor_offset_m;
    if (c->sensor_noise_rms_m > 0.0)
        y += c->sensor_noise_rms_m * gaussian(&p->rng);
    if (c->sensor_resolution_m > 0.0)
        y = c->sensor_resolution_m * round(y / c->sensor_resolution_m);
    return y;
}

static void update_state(plant_t *p, int64_t k)
{
    const plant_model_t *m = &p->model;
    const double *s = m->s;
    plant_state_t *st = &p->state;
    st->sample_index = k;
    st->t_s = (double)k * m->cfg.sample_period_s;
    st->amplifier_V = s[S_VA];
    st->stack_m = s[S_X];
    st->stack_velocity_m_per_s = s[S_V];
    st->hysteresis_m = s[S_H];
    st->position_m = m->cfg.amplification * s[S_X];
    st->sensor_filtered_m = m->creep_base > S_YS ? s[S_YS] : st->position_m;
    st->measured_m = sense(p, st->sensor_filtered_m);
}

plant_t *plant_create(const plant_config_t *cfg, char *why, size_t why_bytes)
{
    plant_t *p = NULL;
    if (plant_config_check(cfg, why, why_bytes) != PLANT_OK)
        goto fail;
    p = calloc(1, sizeof *p);
    if (!p) {
        fail_why(why, why_bytes, "plant: out of memory");
        goto fail;
    }
    plant_model_t *m = &p->model;
    m->cfg = *cfg;
    m->creep_base = cfg->sensor_bandwidth_Hz > 0.0 ? N_STATES_MAX : S_YS;
    m->n_states = m->creep_base + cfg->creep_n;
    m->amplifier_rate_per_s = cfg->amplifier_bandwidth_Hz > 0.0 ? 2.0 * M_PI * cfg->amplifier_bandwidth_Hz : 0.0;
    m->sensor_rate_per_s = cfg->sensor_bandwidth_Hz > 0.0 ? 2.0 * M_PI * cfg->sensor_bandwidth_Hz : 0.0;
    p->rng = cfg->noise_seed ? cfg->noise_seed : 1;
    /* Start at rest at the amplifier output nearest 0 V (an ideal amplifier too). */
    double *s = m->s;
    double v0 = plant_amplifier_target_V(cfg, 0.0);
    m->mpi = cfg->hysteresis_enabled && cfg->hysteresis_model == PLANT_HYSTERESIS_MPI;
    memcpy(m->play_y, cfg->mpi.play_initial, sizeof m->play_y);
    s[S_VA] = v0;
    s[S_X] = cfg->bouc_wen.d_m_per_V * v0;
    if (m->mpi) {                    /* seed 001 eq. (2): the plays take v0 */
        plant_model_mpi_commit(m, v0);
        s[S_X] = plant_model_mpi_free_m(m, v0, NULL);
        s[S_H] = cfg->bouc_wen.d_m_per_V * v0 - s[S_X];
    }
    for (int i = 0; i < cfg->creep_n; i++) { /* at rest: settled at v0 */
        s[m->creep_base + i] = cfg->creep_gain_m_per_V[i] * v0;
        s[S_X] += s[m->creep_base + i];
    }
    if (m->creep_base > S_YS)
        s[S_YS] = cfg->amplification * s[S_X];
    m->target_V = v0;
    p->integrator = integrators[cfg->mechanics];
    p->integrator_state = p->integrator->create(m, why, why_bytes);
    if (!p->integrator_state)
        goto fail;
    update_state(p, 0);
    p->state.command_V = v0 / cfg->amplifier_gain;
    return p;
fail:
    plant_destroy(p);
    return NULL;
}

void plant_destroy(plant_t *p)
{
    if (!p)
        return;
    if (p->integrator)
        p->integrator->destroy(p->integrator_state);
    free(p);
}

int plant_step(plant_t *p, double u_V)
{
    if (!isfinite(u_V))
        return PLANT_E_INPUT;
    plant_model_t *m = &p->model;
    const plant_config_t *c = &m->cfg;
    double target_V = plant_amplifier_target_V(c, u_V);
    double asked_V = c->amplifier_gain * u_V;
    if (target_V < asked_V || target_V > asked_V)
        p->state.clamped_commands++;
    int64_t k = p->state.sample_index;
    bool changed = target_V < m->target_V || target_V > m->target_V;
    m->target_V = target_V;
    if (m->amplifier_rate_per_s <= 0.0 && changed)
        m->s[S_VA] = target_V;       /* ideal amplifier: the state itself jumps */
    int64_t steps = 0;
    int rc = p->integrator->step(p->integrator_state, m, k, changed, &p->stats, &steps);
    if (rc != PLANT_OK)
        return rc;
    p->stats.samples++;
    p->state.solver_steps += steps;
    if (steps > p->stats.max_steps_in_a_sample)
        p->stats.max_steps_in_a_sample = (int)steps;
    p->state.command_V = target_V / c->amplifier_gain;
    update_state(p, k + 1);
    return PLANT_OK;
}

const plant_state_t *plant_state(const plant_t *p) { return &p->state; }

void plant_solver_stats(const plant_t *p, plant_solver_stats_t *stats) { *stats = p->stats; }
