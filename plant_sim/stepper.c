/* The stepper's configuration, its API and the FAST integrator (docs/models.md, "The walking
 * piezo stepper"). */
#include "stepper_model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pea_ini.h"

const char *const stepper_mechanics_names[] = {"fast", "cvode", NULL};
const char *const stepper_hysteresis_names[] = {"bouc-wen", "pi", NULL};

void stepper_config_default(stepper_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    /* Every number below is assumed (seed 003 gives none); docs/models.md's table says why. */
    cfg->sample_period_s = 1e-4;
    cfg->amplifier_bandwidth_Hz = 10e3;
    cfg->amplifier_min_V = -150.0;
    cfg->amplifier_max_V = 150.0;
    /* Seed 000's loop shape (alpha, beta, gamma of Table 1) on every element, with the
     * element's own stroke per volt. */
    bouc_wen_params_apa230l(&cfg->clamp);
    cfg->clamp.d_m_per_V = 1e-8;
    bouc_wen_params_apa230l(&cfg->shear);
    cfg->shear.d_m_per_V = 1e-8;
    cfg->hysteresis_enabled = true;
    cfg->shear_hysteresis = STEPPER_HYSTERESIS_BOUC_WEN;
    pi_config_default(&cfg->shear_pi);
    cfg->shear_pi.play_weight[0] = cfg->shear.d_m_per_V; /* one play of threshold 0: linear */
    cfg->shear_pi_n_weights = cfg->shear_pi.n_play;
    cfg->normal_stiffness_N_per_m = 2e7;
    cfg->contact_gap_m = 0.5e-6;
    cfg->tangential_stiffness_N_per_m = 1e7;
    cfg->friction_coefficient = 0.2;
    cfg->mover_mass_kg = 0.05;
    cfg->guide_damping_N_s_per_m = 100.0;
    cfg->guide_friction_N = 0.5;
    cfg->guide_stiffness_N_per_m = 1e7;
    cfg->mechanics = STEPPER_MECHANICS_FAST;
    cfg->substeps_per_sample = 10;
    cfg->relative_tolerance = 1e-8;
    cfg->absolute_tolerance_m = 1e-13;
}

static int fail_why(char *why, size_t why_bytes, const char *what)
{
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, "%s", what);
    return STEPPER_E_CONFIG;
}

int stepper_config_check(const stepper_config_t *c, char *why, size_t why_bytes)
{
    char buf[200];
    const char *bw = bouc_wen_params_why(&c->clamp, buf, sizeof buf);
    if (bw) {
        char line[240];
        snprintf(line, sizeof line, "[stepper] clamp_*: %s", bw);
        return fail_why(why, why_bytes, line);
    }
    bw = bouc_wen_params_why(&c->shear, buf, sizeof buf);
    if (bw) {
        char line[240];
        snprintf(line, sizeof line, "[stepper] shear_*: %s", bw);
        return fail_why(why, why_bytes, line);
    }
    if (c->shear_hysteresis != STEPPER_HYSTERESIS_BOUC_WEN && c->shear_hysteresis != STEPPER_HYSTERESIS_PI)
        return fail_why(why, why_bytes, "[stepper] shear_hysteresis: not one of bouc-wen pi");
    if (c->shear_hysteresis == STEPPER_HYSTERESIS_PI) {
        if (c->shear_pi_n_weights != c->shear_pi.n_play) {
            snprintf(buf, sizeof buf,
                     "[stepper] shear_play_weight_m_per_V has %d values, shear_play_threshold_V %d: need one "
                     "weight per play",
                     c->shear_pi_n_weights, c->shear_pi.n_play);
            return fail_why(why, why_bytes, buf);
        }
        char pi_why[160] = "";
        if (c->shear_pi.n_dead_zone != 0 || pi_config_check(&c->shear_pi, pi_why, sizeof pi_why) != PI_OK) {
            snprintf(buf, sizeof buf, "[stepper] shear_play_*: %s",
                     c->shear_pi.n_dead_zone != 0 ? "a plain PI, no dead zones" : pi_why);
            return fail_why(why, why_bytes, buf);
        }
    }
    struct {
        const char *name;
        double value;
    } positive[] = {
        {"sample_period_s", c->sample_period_s},
        {"amplifier_bandwidth_Hz", c->amplifier_bandwidth_Hz},
        {"normal_stiffness_N_per_m", c->normal_stiffness_N_per_m},
        {"tangential_stiffness_N_per_m", c->tangential_stiffness_N_per_m},
        {"friction_coefficient", c->friction_coefficient},
        {"mover_mass_kg", c->mover_mass_kg},
        {"guide_stiffness_N_per_m", c->guide_stiffness_N_per_m},
        {"relative_tolerance", c->relative_tolerance},
        {"absolute_tolerance_m", c->absolute_tolerance_m},
    };
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++)
        if (!(isfinite(positive[i].value) && positive[i].value > 0.0)) {
            snprintf(buf, sizeof buf, "[stepper] %s = %g must be finite and > 0", positive[i].name,
                     positive[i].value);
            return fail_why(why, why_bytes, buf);
        }
    struct {
        const char *name;
        double value;
    } nonneg[] = {
        {"contact_gap_m", c->contact_gap_m},
        {"guide_damping_N_s_per_m", c->guide_damping_N_s_per_m},
        {"guide_friction_N", c->guide_friction_N},
    };
    for (size_t i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++)
        if (!(isfinite(nonneg[i].value) && nonneg[i].value >= 0.0)) {
            snprintf(buf, sizeof buf, "[stepper] %s = %g must be finite and >= 0", nonneg[i].name,
                     nonneg[i].value);
            return fail_why(why, why_bytes, buf);
        }
    for (int g = 0; g < 2; g++)
        if (!(isfinite(c->length_mismatch_m[g]) && isfinite(c->tilt_rad[g]) && fabs(c->tilt_rad[g]) < 0.5)) {
            snprintf(buf, sizeof buf,
                     "[stepper] group%d_length_mismatch_m, group%d_tilt_rad = %g, %g: need finite "
                     "values, |tilt| < 0.5 rad",
                     g + 1, g + 1, c->length_mismatch_m[g], c->tilt_rad[g]);
            return fail_why(why, why_bytes, buf);
        }
    if (!(isfinite(c->amplifier_min_V) && isfinite(c->amplifier_max_V) &&
          c->amplifier_min_V < c->amplifier_max_V)) {
        snprintf(buf, sizeof buf,
                 "[stepper] amplifier_min_V = %g, amplifier_max_V = %g: need finite min < max",
                 c->amplifier_min_V, c->amplifier_max_V);
        return fail_why(why, why_bytes, buf);
    }
    if (c->mechanics != STEPPER_MECHANICS_FAST && c->mechanics != STEPPER_MECHANICS_CVODE)
        return fail_why(why, why_bytes, "[stepper] mechanics: not one of fast cvode");
    if (c->substeps_per_sample < 1 || c->substeps_per_sample > 1000) {
        snprintf(buf, sizeof buf, "[stepper] substeps_per_sample = %d must be in [1, 1000]",
                 c->substeps_per_sample);
        return fail_why(why, why_bytes, buf);
    }
    return STEPPER_OK;
}

#define K(name, type, field) PEA_INI_KEY("stepper", name, type, stepper_config_t, field)
static const pea_ini_key_t stepper_keys[] = {
    PEA_INI_RANGE_KEY("stepper", "sample_period_s", PEA_INI_DOUBLE, stepper_config_t, sample_period_s,
                      PEA_SAMPLE_PERIOD_MIN_S, PEA_SAMPLE_PERIOD_MAX_S),
    K("amplifier_bandwidth_Hz", PEA_INI_DOUBLE, amplifier_bandwidth_Hz),
    K("amplifier_min_V", PEA_INI_DOUBLE, amplifier_min_V),
    K("amplifier_max_V", PEA_INI_DOUBLE, amplifier_max_V),
    K("hysteresis_enabled", PEA_INI_BOOL, hysteresis_enabled),
    K("clamp_d_m_per_V", PEA_INI_DOUBLE, clamp.d_m_per_V),
    K("clamp_alpha", PEA_INI_DOUBLE, clamp.alpha),
    K("clamp_beta_per_V", PEA_INI_DOUBLE, clamp.beta_per_V),
    K("clamp_gamma_per_V", PEA_INI_DOUBLE, clamp.gamma_per_V),
    K("clamp_n", PEA_INI_DOUBLE, clamp.n),
    K("clamp_h_scale_m", PEA_INI_DOUBLE, clamp.h_scale_m),
    K("shear_d_m_per_V", PEA_INI_DOUBLE, shear.d_m_per_V),
    K("shear_alpha", PEA_INI_DOUBLE, shear.alpha),
    K("shear_beta_per_V", PEA_INI_DOUBLE, shear.beta_per_V),
    K("shear_gamma_per_V", PEA_INI_DOUBLE, shear.gamma_per_V),
    K("shear_n", PEA_INI_DOUBLE, shear.n),
    K("shear_h_scale_m", PEA_INI_DOUBLE, shear.h_scale_m),
    PEA_INI_CHOICE_KEY("stepper", "shear_hysteresis", stepper_config_t, shear_hysteresis,
                       stepper_hysteresis_names),
    PEA_INI_LIST_KEY("stepper", "shear_play_threshold_V", stepper_config_t, shear_pi.play_threshold,
                     shear_pi.n_play),
    PEA_INI_LIST_KEY("stepper", "shear_play_weight_m_per_V", stepper_config_t, shear_pi.play_weight,
                     shear_pi_n_weights),
    K("normal_stiffness_N_per_m", PEA_INI_DOUBLE, normal_stiffness_N_per_m),
    K("contact_gap_m", PEA_INI_DOUBLE, contact_gap_m),
    K("tangential_stiffness_N_per_m", PEA_INI_DOUBLE, tangential_stiffness_N_per_m),
    K("friction_coefficient", PEA_INI_DOUBLE, friction_coefficient),
    K("mover_mass_kg", PEA_INI_DOUBLE, mover_mass_kg),
    K("guide_damping_N_s_per_m", PEA_INI_DOUBLE, guide_damping_N_s_per_m),
    K("guide_friction_N", PEA_INI_DOUBLE, guide_friction_N),
    K("guide_stiffness_N_per_m", PEA_INI_DOUBLE, guide_stiffness_N_per_m),
    K("group1_length_mismatch_m", PEA_INI_DOUBLE, length_mismatch_m[0]),
    K("group2_length_mismatch_m", PEA_INI_DOUBLE, length_mismatch_m[1]),
    K("group1_tilt_rad", PEA_INI_DOUBLE, tilt_rad[0]),
    K("group2_tilt_rad", PEA_INI_DOUBLE, tilt_rad[1]),
    PEA_INI_CHOICE_KEY("stepper", "mechanics", stepper_config_t, mechanics, stepper_mechanics_names),
    PEA_INI_RANGE_KEY("stepper", "substeps_per_sample", PEA_INI_INT, stepper_config_t, substeps_per_sample, 1,
                      1000),
    K("relative_tolerance", PEA_INI_DOUBLE, relative_tolerance),
    K("absolute_tolerance_m", PEA_INI_DOUBLE, absolute_tolerance_m),
};
#undef K

const pea_ini_key_t *stepper_config_keys(size_t *n_keys)
{
    *n_keys = sizeof stepper_keys / sizeof stepper_keys[0];
    return stepper_keys;
}

void stepper_config_print(FILE *out, const stepper_config_t *cfg)
{
    const char *base = (const char *)cfg;
    fprintf(out, "[stepper]\n");
    for (size_t i = 0; i < sizeof stepper_keys / sizeof stepper_keys[0]; i++) {
        const pea_ini_key_t *k = &stepper_keys[i];
        const char *field = base + k->offset;
        switch (k->type) {
        case PEA_INI_DOUBLE:
            fprintf(out, "%s = %.17g\n", k->key, *(const double *)(const void *)field);
            break;
        case PEA_INI_INT:
            fprintf(out, "%s = %d\n", k->key, *(const int *)(const void *)field);
            break;
        case PEA_INI_BOOL:
            fprintf(out, "%s = %s\n", k->key, *(const bool *)(const void *)field ? "true" : "false");
            break;
        case PEA_INI_CHOICE:
            fprintf(out, "%s = %s\n", k->key, k->choices[*(const int *)(const void *)field]);
            break;
        case PEA_INI_DOUBLE_LIST: {
            const double *v = (const double *)(const void *)field;
            const int n = *(const int *)(const void *)(base + k->count_offset);
            fprintf(out, "%s =", k->key);
            for (int j = 0; j < n; j++)
                fprintf(out, "%s %.17g", j ? "," : "", v[j]);
            fprintf(out, "\n");
            break;
        }
        default:
            break; /* the table has no other types */
        }
    }
}

int stepper_config_load(const char *path, stepper_config_t *cfg, char *why, size_t why_bytes)
{
    if (pea_ini_load(path, stepper_keys, sizeof stepper_keys / sizeof stepper_keys[0], cfg, why, why_bytes) !=
        0)
        return -1;
    if (stepper_config_check(cfg, why, why_bytes) != STEPPER_OK) {
        char line[300];
        snprintf(line, sizeof line, "%s: %s", path, why ? why : "invalid [stepper]");
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "%s", line);
        return -1;
    }
    return 0;
}

/* ---- the model both integrators share (stepper_model.h) ---- */

const bouc_wen_params_t *stepper_model_element(const stepper_model_t *m, int channel)
{
    return channel == STEPPER_C1 || channel == STEPPER_C2 ? &m->cfg.clamp : &m->cfg.shear;
}

double stepper_model_pi_free_m(const stepper_model_t *m, int g, double va_V, double rate_V_per_s,
                               double *slope_m_per_V)
{
    /* One play per threshold from its state at the last commit (seed 001 eq. (1)): exact for
     * an input that moved monotonically since. A play moves with the input once dragged,
     * or when it sits on its bound on the side the input is heading to. */
    const pi_config_t *pi = &m->cfg.shear_pi;
    double gamma_m = 0.0, slope = 0.0;
    for (int i = 0; i < pi->n_play; i++) {
        const double y0 = m->play_y[g][i], r = pi->play_threshold[i];
        const double y = play_step(r, va_V, y0);
        gamma_m += pi->play_weight[i] * y;
        if (y < y0 || y > y0 || (rate_V_per_s > 0.0 && va_V - y >= r) ||
            (rate_V_per_s < 0.0 && y - va_V >= r))
            slope += pi->play_weight[i];
    }
    if (slope_m_per_V)
        *slope_m_per_V = slope;
    return gamma_m;
}

void stepper_model_pi_commit(stepper_model_t *m, int g, double va_V)
{
    const pi_config_t *pi = &m->cfg.shear_pi;
    for (int i = 0; i < pi->n_play; i++)
        m->play_y[g][i] = play_step(pi->play_threshold[i], va_V, m->play_y[g][i]);
}

void stepper_model_kinematics(const stepper_model_t *m, const double *y, stepper_kinematics_t *k)
{
    const stepper_config_t *c = &m->cfg;
    for (int g = 0; g < 2; g++) {
        const int ci = STEPPER_C1 + g, si = STEPPER_S1 + g;
        k->zeta_m[g] = c->clamp.d_m_per_V * y[Y_VA + ci] - y[Y_H + ci] + c->length_mismatch_m[g];
        /* A PI's free stroke is algebraic in va within a sample: taken from the plays, so
         * both integrators see the same h whatever the state's copy holds. */
        const double free_m = m->shear_pi ? stepper_model_pi_free_m(m, g, y[Y_VA + si], 0.0, NULL)
                                          : c->shear.d_m_per_V * y[Y_VA + si] - y[Y_H + si];
        k->xi_m[g] = free_m + c->tilt_rad[g] * k->zeta_m[g];
        k->normal_N[g] = c->normal_stiffness_N_per_m * fmax(0.0, k->zeta_m[g] - c->contact_gap_m);
        k->threshold_m[g] = c->friction_coefficient * k->normal_N[g] / c->tangential_stiffness_N_per_m;
        k->w_m[g] = k->xi_m[g] - y[Y_X];
        k->force_N[g] = c->tangential_stiffness_N_per_m * (k->w_m[g] - y[Y_A1 + g]);
        k->slack_m[g] = k->threshold_m[g] - fabs(k->w_m[g] - y[Y_A1 + g]);
    }
    k->guide_N = c->guide_stiffness_N_per_m * (y[Y_X] - y[Y_AG]);
}

double stepper_model_kinetic_J(const stepper_model_t *m, const double *y)
{
    return 0.5 * m->cfg.mover_mass_kg * y[Y_V] * y[Y_V];
}

double stepper_model_stored_J(const stepper_model_t *m, const double *y)
{
    stepper_kinematics_t k;
    stepper_model_kinematics(m, y, &k);
    const stepper_config_t *c = &m->cfg;
    return 0.5 * (k.force_N[0] * k.force_N[0] + k.force_N[1] * k.force_N[1]) /
               c->tangential_stiffness_N_per_m +
           0.5 * k.guide_N * k.guide_N / c->guide_stiffness_N_per_m;
}

stepper_contact_t stepper_model_contact_of(const stepper_kinematics_t *k, int g, double tol_m)
{
    if (!(k->normal_N[g] > 0.0))
        return STEPPER_CONTACT_LIFTED;
    return k->slack_m[g] <= tol_m ? STEPPER_CONTACT_SLIP : STEPPER_CONTACT_STICK;
}

/* ---- FAST: fixed substeps ----
 * Within a substep the amplifier outputs follow their exact exponential, the hysteresis
 * is the rate-independent Bouc-Wen along that monotone path (bouc_wen_observe: exact for
 * n = 1), the plays are updated exactly at the substep's end, and the mover by
 * semi-implicit Euler (velocity first, damping implicit). */
typedef struct {
    double decay; /* exp(-2 pi f_a dt) over one substep */
    double dt_s;
} stepper_fast_t;

static void *fast_create(stepper_model_t *m, char *why, size_t why_bytes)
{
    stepper_fast_t *f = calloc(1, sizeof *f);
    if (!f) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    f->dt_s = m->cfg.sample_period_s / m->cfg.substeps_per_sample;
    f->decay = exp(-m->amplifier_rate_per_s * f->dt_s);
    return f;
}

static void fast_destroy(void *self)
{
    free(self);
}

static double clamp_to(double v, double lo, double hi)
{
    return v < lo ? lo : v > hi ? hi : v;
}

static int fast_step(void *self, stepper_model_t *m, int64_t k, int64_t *steps, int64_t *events)
{
    (void)k;
    (void)events;
    const stepper_fast_t *f = self;
    const stepper_config_t *c = &m->cfg;
    double *y = m->y;
    const double dt = f->dt_s;
    const double r_guide_m = c->guide_friction_N / c->guide_stiffness_N_per_m;
    stepper_kinematics_t kin;
    stepper_model_kinematics(m, y, &kin);
    for (int j = 0; j < c->substeps_per_sample; j++) {
        for (int i = 0; i < STEPPER_CHANNELS; i++) {
            double va = m->target_V[i] + (y[Y_VA + i] - m->target_V[i]) * f->decay;
            if (m->shear_pi && (i == STEPPER_S1 || i == STEPPER_S2)) {
                const int g = i - STEPPER_S1;
                y[Y_H + i] = c->shear.d_m_per_V * va - stepper_model_pi_free_m(m, g, va, 0.0, NULL);
                stepper_model_pi_commit(m, g, va);
            } else if (c->hysteresis_enabled) {
                y[Y_H + i] = bouc_wen_observe(stepper_model_element(m, i), y[Y_H + i], va - y[Y_VA + i]);
            }
            y[Y_VA + i] = va;
        }
        const double f_old[2] = {kin.force_N[0], kin.force_N[1]};
        const double xi_old[2] = {kin.xi_m[0], kin.xi_m[1]};
        const double f_total_N = kin.force_N[0] + kin.force_N[1] - kin.guide_N;
        y[Y_V] = (y[Y_V] + dt * f_total_N / c->mover_mass_kg) /
                 (1.0 + dt * c->guide_damping_N_s_per_m / c->mover_mass_kg);
        y[Y_X] += dt * y[Y_V];
        stepper_model_kinematics(m, y, &kin);
        /* The plays at the substep's end: the slip a moves only as far as the bound needs. */
        for (int g = 0; g < 2; g++) {
            double a =
                clamp_to(y[Y_A1 + g], kin.w_m[g] - kin.threshold_m[g], kin.w_m[g] + kin.threshold_m[g]);
            double da = a - y[Y_A1 + g];
            y[Y_A1 + g] = a;
            kin.force_N[g] = c->tangential_stiffness_N_per_m * (kin.w_m[g] - a);
            y[Y_WORK] += 0.5 * (f_old[g] + kin.force_N[g]) * (kin.xi_m[g] - xi_old[g]);
            y[Y_SLIP] += kin.force_N[g] * da;
        }
        double a_guide = clamp_to(y[Y_AG], y[Y_X] - r_guide_m, y[Y_X] + r_guide_m);
        double da_guide = a_guide - y[Y_AG];
        y[Y_AG] = a_guide;
        kin.guide_N = c->guide_stiffness_N_per_m * (y[Y_X] - a_guide);
        y[Y_GUIDE] += kin.guide_N * da_guide + c->guide_damping_N_s_per_m * y[Y_V] * y[Y_V] * dt;
    }
    stepper_model_kinematics(m, y, &kin);
    for (int g = 0; g < 2; g++) /* on the bound after this substep's update: slipping */
        m->contact[g] = stepper_model_contact_of(&kin, g, 1e-6 * kin.threshold_m[g]);
    *steps += c->substeps_per_sample;
    return STEPPER_OK;
}

const stepper_integrator_t stepper_integrator_fast = {fast_create, fast_step, fast_destroy};

/* ---- the API ---- */

struct stepper {
    stepper_model_t model;
    const stepper_integrator_t *integrator;
    void *integrator_state;
    stepper_state_t state;
};

static void fill_state(stepper_t *s)
{
    const stepper_model_t *m = &s->model;
    const double *y = m->y;
    stepper_state_t *st = &s->state;
    stepper_kinematics_t k;
    stepper_model_kinematics(m, y, &k);
    st->t_s = (double)st->sample_index * m->cfg.sample_period_s;
    st->mover_m = y[Y_X];
    st->mover_velocity_m_per_s = y[Y_V];
    for (int i = 0; i < STEPPER_CHANNELS; i++) {
        st->amplifier_V[i] = y[Y_VA + i];
        st->hysteresis_m[i] = y[Y_H + i];
    }
    for (int g = 0; g < 2; g++) {
        st->clamp_extension_m[g] = k.zeta_m[g];
        st->shear_stroke_m[g] = k.xi_m[g];
        st->normal_force_N[g] = k.normal_N[g];
        st->tangential_force_N[g] = k.force_N[g];
        st->contact[g] = m->contact[g];
    }
    st->guide_force_N = k.guide_N + m->cfg.guide_damping_N_s_per_m * y[Y_V];
    st->work_in_J = y[Y_WORK];
    st->kinetic_J = stepper_model_kinetic_J(m, y);
    st->stored_J = stepper_model_stored_J(m, y);
    st->dissipated_slip_J = y[Y_SLIP];
    st->dissipated_guide_J = y[Y_GUIDE];
}

stepper_t *stepper_create(const stepper_config_t *cfg, char *why, size_t why_bytes)
{
    if (stepper_config_check(cfg, why, why_bytes) != STEPPER_OK)
        return NULL;
    stepper_t *s = calloc(1, sizeof *s);
    if (!s) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    s->model.cfg = *cfg;
    s->model.amplifier_rate_per_s = 2.0 * M_PI * cfg->amplifier_bandwidth_Hz;
    for (int g = 0; g < 2; g++)
        s->model.contact[g] = STEPPER_CONTACT_LIFTED;
    s->model.shear_pi = cfg->hysteresis_enabled && cfg->shear_hysteresis == STEPPER_HYSTERESIS_PI;
    if (s->model.shear_pi)
        for (int g = 0; g < 2; g++) { /* h = d va - Gamma at va = 0 */
            for (int i = 0; i < cfg->shear_pi.n_play; i++)
                s->model.play_y[g][i] = cfg->shear_pi.play_initial[i];
            s->model.y[Y_H + STEPPER_S1 + g] = -stepper_model_pi_free_m(&s->model, g, 0.0, 0.0, NULL);
            stepper_model_pi_commit(&s->model, g, 0.0);
        }
    s->integrator =
        cfg->mechanics == STEPPER_MECHANICS_CVODE ? &stepper_integrator_cvode : &stepper_integrator_fast;
    s->integrator_state = s->integrator->create(&s->model, why, why_bytes);
    if (!s->integrator_state) {
        free(s);
        return NULL;
    }
    fill_state(s);
    return s;
}

void stepper_destroy(stepper_t *s)
{
    if (!s)
        return;
    if (s->integrator && s->integrator_state)
        s->integrator->destroy(s->integrator_state);
    free(s);
}

int stepper_step(stepper_t *s, const double *u_V)
{
    const stepper_config_t *c = &s->model.cfg;
    for (int i = 0; i < STEPPER_CHANNELS; i++)
        if (!isfinite(u_V[i]))
            return STEPPER_E_INPUT;
    for (int i = 0; i < STEPPER_CHANNELS; i++) {
        double target = clamp_to(u_V[i], c->amplifier_min_V, c->amplifier_max_V);
        if (target < u_V[i] || target > u_V[i])
            s->state.clamped_commands++;
        s->model.target_V[i] = target;
    }
    int rc = s->integrator->step(s->integrator_state, &s->model, s->state.sample_index,
                                 &s->state.solver_steps, &s->state.events);
    if (rc != STEPPER_OK)
        return rc;
    s->state.sample_index++;
    fill_state(s);
    return STEPPER_OK;
}

const stepper_state_t *stepper_state(const stepper_t *s)
{
    return &s->state;
}
