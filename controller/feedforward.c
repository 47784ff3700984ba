#include "feedforward.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bouc_wen_inverse.h"
#include "pea_ini.h"

const char *const feedforward_model_names[] = {"none", "linear", "bouc-wen", "pi", "mpi", "memory-pi", NULL};

void feedforward_config_default(feedforward_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->model = FEEDFORWARD_NONE;
    cfg->gain_m_per_V = 230e-6 / 150.0; /* seed 000 (docs/papers.md): ~230 um at 150 V */
    cfg->amplification = 1.0;           /* pea_identify's default AF */
    cfg->u_min_V = 0.0;
    cfg->u_max_V = 150.0;
    cfg->bouc_wen.n = 1.0;
    pi_config_default(&cfg->pi);
}

/* The params file as pea_identify writes it: lists are comma-separated strings. */
typedef struct {
    int hysteresis_model; /* index in hysteresis_models */
    bouc_wen_params_t bw;
    double amplification; /* the AF the fit assumed (pea_identify writes it); 0: not given */
    double offset_m;
    char play_threshold[2048], play_weight[2048], dz_threshold[1024], dz_weight[1024];
    char mpi_play_threshold[2048], mpi_play_weight[2048];
    char level_threshold[2048], level[2048];
} params_file_t;

static const char *const hysteresis_models[] = {"bouc-wen", NULL};

static const pea_ini_key_t params_keys[] = {
    PEA_INI_CHOICE_KEY("hysteresis", "model", params_file_t, hysteresis_model, hysteresis_models),
    PEA_INI_KEY("hysteresis", "d_m_per_V", PEA_INI_DOUBLE, params_file_t, bw.d_m_per_V),
    PEA_INI_KEY("hysteresis", "alpha", PEA_INI_DOUBLE, params_file_t, bw.alpha),
    PEA_INI_KEY("hysteresis", "beta_per_V", PEA_INI_DOUBLE, params_file_t, bw.beta_per_V),
    PEA_INI_KEY("hysteresis", "gamma_per_V", PEA_INI_DOUBLE, params_file_t, bw.gamma_per_V),
    PEA_INI_KEY("hysteresis", "n", PEA_INI_DOUBLE, params_file_t, bw.n),
    PEA_INI_KEY("hysteresis", "h_scale_m", PEA_INI_DOUBLE, params_file_t, bw.h_scale_m),
    PEA_INI_RANGE_KEY("hysteresis", "amplification", PEA_INI_DOUBLE, params_file_t, amplification, 1e-6, 1e6),
    PEA_INI_KEY("sensor", "offset_m", PEA_INI_DOUBLE, params_file_t, offset_m),
    PEA_INI_KEY("pi", "play_threshold_V", PEA_INI_STRING, params_file_t, play_threshold),
    PEA_INI_KEY("pi", "play_weight_m_per_V", PEA_INI_STRING, params_file_t, play_weight),
    PEA_INI_KEY("mpi", "play_threshold_V", PEA_INI_STRING, params_file_t, mpi_play_threshold),
    PEA_INI_KEY("mpi", "play_weight_m_per_V", PEA_INI_STRING, params_file_t, mpi_play_weight),
    PEA_INI_KEY("mpi", "dead_zone_threshold_m", PEA_INI_STRING, params_file_t, dz_threshold),
    PEA_INI_KEY("mpi", "dead_zone_weight", PEA_INI_STRING, params_file_t, dz_weight),
    PEA_INI_KEY("memory_pi", "threshold_V", PEA_INI_STRING, params_file_t, level_threshold),
    PEA_INI_KEY("memory_pi", "level_m_per_V", PEA_INI_STRING, params_file_t, level),
};

static int parse_pair(const char *a, const char *b, double *va, double *vb, int max, const char *what,
                      char *why, size_t why_bytes)
{
    int na = reference_parse_levels(a, va, max), nb = reference_parse_levels(b, vb, max);
    if (na < 1 || na != nb)
        return snprintf(why, why_bytes, "params: [%s] needs two lists of equal length 1..%d", what, max), -1;
    return na;
}

int feedforward_params_load(const char *path, feedforward_config_t *cfg, char *why, size_t why_bytes)
{
    params_file_t *p = calloc(1, sizeof *p);
    if (!p)
        return snprintf(why, why_bytes, "out of memory"), -1;
    p->hysteresis_model = -1;
    p->bw.n = 1.0;
    p->bw.h_scale_m = BOUC_WEN_H_SCALE_DEFAULT_M;
    int rc = pea_ini_load(path, params_keys, sizeof params_keys / sizeof params_keys[0], p, why, why_bytes);
    int n;
    if (rc != 0)
        goto done;
    if (path != cfg->params_file) /* snprintf onto its own argument would clear it */
        snprintf(cfg->params_file, sizeof cfg->params_file, "%s", path);
    cfg->offset_m = p->offset_m;
    switch (cfg->model) {
    case FEEDFORWARD_BOUC_WEN: {
        char bw_why[200];
        if (p->hysteresis_model != 0) {
            rc = (snprintf(why, why_bytes, "%s: needs [hysteresis] model = bouc-wen", path), -1);
            goto done;
        }
        if (bouc_wen_params_why(&p->bw, bw_why, sizeof bw_why)) {
            rc = (snprintf(why, why_bytes, "%s: [hysteresis] %s", path, bw_why), -1);
            goto done;
        }
        /* Only AF * d is identifiable: a d fitted for one AF and inverted with another
         * gives voltages off by their ratio (a run clamped at a bound all along). */
        if (p->amplification > 0.0 && fabs(p->amplification - cfg->amplification) > 1e-9 * p->amplification) {
            double ratio = p->amplification / cfg->amplification;
            rc = (snprintf(why, why_bytes,
                           "%s:%d: the fit assumed amplification %.9g but [feedforward] amplification is %.9g: "
                           "the inverse's voltages would be %.3g times too %s; set [feedforward] "
                           "amplification = %.9g",
                           path, pea_ini_line_of(path, "hysteresis", "amplification"), p->amplification,
                           cfg->amplification, ratio > 1.0 ? ratio : 1.0 / ratio, ratio > 1.0 ? "large" : "small",
                           p->amplification),
                  -1);
            goto done;
        }
        cfg->bouc_wen = p->bw;
        break;
    }
    case FEEDFORWARD_PI:
    case FEEDFORWARD_MPI: {
        bool mpi = cfg->model == FEEDFORWARD_MPI;
        pi_config_default(&cfg->pi);
        n = parse_pair(mpi ? p->mpi_play_threshold : p->play_threshold,
                       mpi ? p->mpi_play_weight : p->play_weight, cfg->pi.play_threshold, cfg->pi.play_weight,
                       PI_MAX_PLAYS, mpi ? "mpi" : "pi", why, why_bytes);
        if (n < 0) {
            rc = -1;
            goto done;
        }
        cfg->pi.n_play = n;
        if (mpi) {
            n = parse_pair(p->dz_threshold, p->dz_weight, cfg->pi.dead_zone_threshold,
                           cfg->pi.dead_zone_weight, PI_MAX_DEAD_ZONES, "mpi", why, why_bytes);
            if (n < 0) {
                rc = -1;
                goto done;
            }
            cfg->pi.n_dead_zone = n;
        }
        break;
    }
    case FEEDFORWARD_MEMORY_PI:
        n = parse_pair(p->level_threshold, p->level, cfg->memory_pi.threshold, cfg->memory_pi.level,
                       PI_MAX_PLAYS, "memory_pi", why, why_bytes);
        if (n < 0) {
            rc = -1;
            goto done;
        }
        cfg->memory_pi.n_level = n;
        break;
    default:
        break;
    }
done:
    free(p);
    return rc;
}

struct feedforward {
    feedforward_config_t cfg;
    bouc_wen_inverse_t *bw;
    pi_t *pi_inverse;
    memory_pi_t *memory;
    double last_u_V;
    feedforward_counters_t counters;
};

void feedforward_destroy(feedforward_t *ff)
{
    if (!ff)
        return;
    bouc_wen_inverse_destroy(ff->bw);
    pi_destroy(ff->pi_inverse);
    memory_pi_destroy(ff->memory);
    free(ff);
}

void feedforward_reset(feedforward_t *ff)
{
    if (ff->bw)
        bouc_wen_inverse_reset(ff->bw);
    if (ff->pi_inverse)
        pi_reset(ff->pi_inverse);
    if (ff->memory)
        memory_pi_reset(ff->memory);
    ff->last_u_V = ff->cfg.u_min_V;
    memset(&ff->counters, 0, sizeof ff->counters);
}

feedforward_t *feedforward_create(const feedforward_config_t *cfg, char *why, size_t why_bytes)
{
    if (!(cfg->model >= FEEDFORWARD_NONE && cfg->model <= FEEDFORWARD_MEMORY_PI && isfinite(cfg->u_min_V) &&
          isfinite(cfg->u_max_V) && cfg->u_min_V < cfg->u_max_V &&
          isfinite(cfg->acceleration_gain_V_s2_per_m) && isfinite(cfg->offset_m))) {
        snprintf(why, why_bytes, "[feedforward]: needs u_min_V < u_max_V and finite gains");
        return NULL;
    }
    feedforward_t *ff = calloc(1, sizeof *ff);
    if (!ff) {
        snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    ff->cfg = *cfg;
    ff->last_u_V = cfg->u_min_V;
    char reason[200] = "";
    switch (cfg->model) {
    case FEEDFORWARD_LINEAR:
        if (!(cfg->gain_m_per_V > 0.0 && isfinite(cfg->gain_m_per_V))) {
            snprintf(why, why_bytes, "[feedforward] gain_m_per_V must be > 0");
            goto fail;
        }
        break;
    case FEEDFORWARD_BOUC_WEN: {
        bouc_wen_inverse_config_t c;
        bouc_wen_inverse_config_default(&c);
        c.model = cfg->bouc_wen;
        c.amplification = cfg->amplification;
        c.min_V = cfg->u_min_V;
        c.max_V = cfg->u_max_V;
        c.u0_V = cfg->u_min_V;
        ff->bw = bouc_wen_inverse_create(&c, reason, sizeof reason);
        if (!ff->bw) {
            snprintf(why, why_bytes,
                     "[feedforward] bouc-wen: invalid model (params_file '%s', amplification %g): %s",
                     cfg->params_file, cfg->amplification, reason);
            goto fail;
        }
        break;
    }
    case FEEDFORWARD_PI:
    case FEEDFORWARD_MPI: {
        pi_config_t inv;
        if (pi_config_check(&cfg->pi, reason, sizeof reason) != 0 ||
            pi_inverse_config(&cfg->pi, &inv) != 0 ||
            !(ff->pi_inverse = pi_create(&inv, reason, sizeof reason))) {
            snprintf(why, why_bytes, "[feedforward] %s: the model of '%s' is not invertible or invalid %s",
                     feedforward_model_names[cfg->model], cfg->params_file, reason);
            goto fail;
        }
        break;
    }
    case FEEDFORWARD_MEMORY_PI:
        if (!(ff->memory = memory_pi_create(&cfg->memory_pi, reason, sizeof reason))) {
            snprintf(why, why_bytes, "[feedforward] memory-pi: invalid levels in '%s': %s", cfg->params_file,
                     reason);
            goto fail;
        }
        break;
    default:
        break;
    }
    return ff;
fail:
    feedforward_destroy(ff);
    return NULL;
}

int feedforward_invert(feedforward_t *ff, double y_m, double *u_V)
{
    if (!isfinite(y_m)) {
        *u_V = ff->last_u_V;
        return FEEDFORWARD_E_INPUT;
    }
    double u = 0.0;
    switch (ff->cfg.model) {
    case FEEDFORWARD_LINEAR:
        u = y_m / ff->cfg.gain_m_per_V;
        break;
    case FEEDFORWARD_BOUC_WEN:
        /* clamps itself and lets its observer follow the clamped voltage */
        if (bouc_wen_inverse_step(ff->bw, y_m, &u) != 0)
            u = ff->last_u_V;
        break;
    case FEEDFORWARD_PI:
    case FEEDFORWARD_MPI:
        u = pi_step(ff->pi_inverse, y_m);
        break;
    case FEEDFORWARD_MEMORY_PI:
        if (memory_pi_feedforward_step(ff->memory, y_m, &u) != 0)
            u = ff->last_u_V;
        break;
    default:
        u = 0.0;
        break;
    }
    *u_V = u;
    return FEEDFORWARD_OK;
}

int feedforward_step(feedforward_t *ff, const reference_point_t *r, double *u_ff_V)
{
    if (!isfinite(r->r_m) || !isfinite(r->ddr_m_per_s2)) {
        *u_ff_V = ff->last_u_V;
        return FEEDFORWARD_E_INPUT;
    }
    double u = 0.0;
    if (ff->cfg.model != FEEDFORWARD_NONE)
        feedforward_invert(ff, r->r_m - ff->cfg.offset_m, &u);
    u += ff->cfg.acceleration_gain_V_s2_per_m * r->ddr_m_per_s2;
    ff->counters.steps++;
    if (ff->cfg.model != FEEDFORWARD_NONE) { /* acceleration alone is an additive term */
        if (u > ff->cfg.u_max_V || u < ff->cfg.u_min_V)
            ff->counters.clamped++;
        u = fmin(fmax(u, ff->cfg.u_min_V), ff->cfg.u_max_V);
    }
    ff->last_u_V = u;
    *u_ff_V = u;
    return FEEDFORWARD_OK;
}

void feedforward_counters(const feedforward_t *ff, feedforward_counters_t *out)
{
    *out = ff->counters;
}

int feedforward_set_parameter(feedforward_t *ff, const char *name, double value, const reference_point_t *at,
                              double *delta_u_V)
{
    feedforward_config_t *c = &ff->cfg;
    *delta_u_V = 0.0;
    if (!isfinite(value))
        return FEEDFORWARD_E_CONFIG;
    if (strcmp(name, "gain_m_per_V") == 0) {
        if (c->model != FEEDFORWARD_LINEAR || !(value > 0.0))
            return FEEDFORWARD_E_CONFIG;
        *delta_u_V = (at->r_m - c->offset_m) * (1.0 / value - 1.0 / c->gain_m_per_V);
        c->gain_m_per_V = value;
        return FEEDFORWARD_OK;
    }
    if (strcmp(name, "acceleration_gain_V_s2_per_m") == 0) {
        *delta_u_V = (value - c->acceleration_gain_V_s2_per_m) * at->ddr_m_per_s2;
        c->acceleration_gain_V_s2_per_m = value;
        return FEEDFORWARD_OK;
    }
    return FEEDFORWARD_E_CONFIG;
}

void feedforward_set_limits(feedforward_t *ff, double u_min_V, double u_max_V)
{
    ff->cfg.u_min_V = u_min_V;
    ff->cfg.u_max_V = u_max_V;
}
