#include "bouc_wen_inverse.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct bouc_wen_inverse {
    bouc_wen_inverse_config_t cfg;
    double u_V; /* last applied voltage */
    double h_m; /* observer state at u_V */
    bouc_wen_inverse_counters_t counters;
};

void bouc_wen_inverse_config_default(bouc_wen_inverse_config_t *cfg)
{
    bouc_wen_params_apa230l(&cfg->model); /* seed 000 (docs/papers.md), Table 1 */
    cfg->amplification = 10.7;            /* seed 000: 230 um / (d * 150 V) (docs/models.md) */
    cfg->u0_V = 0.0;
    cfg->h0_m = 0.0;
    cfg->min_V = -HUGE_VAL;
    cfg->max_V = HUGE_VAL;
    cfg->max_iterations = 100;
    cfg->tolerance_V = 1e-12;
}

void bouc_wen_inverse_reset(bouc_wen_inverse_t *ff)
{
    ff->u_V = ff->cfg.u0_V;
    ff->h_m = ff->cfg.h0_m;
    memset(&ff->counters, 0, sizeof ff->counters);
}

bouc_wen_inverse_t *bouc_wen_inverse_create(const bouc_wen_inverse_config_t *cfg, char *why, size_t why_bytes)
{
    bouc_wen_inverse_t *ff = NULL;
    char model_why[200];
    if (!why || why_bytes == 0) /* the reasons below then have nowhere to go */
        why = NULL, why_bytes = 0;
    if (!cfg) {
        snprintf(why, why_bytes, "bouc-wen inverse: no configuration");
        goto fail;
    }
    if (bouc_wen_params_why(&cfg->model, model_why, sizeof model_why)) {
        snprintf(why, why_bytes, "bouc-wen inverse: %s", model_why);
        goto fail;
    }
    if (!(cfg->amplification > 0.0 && isfinite(cfg->amplification) && isfinite(cfg->u0_V) && isfinite(cfg->h0_m) &&
          cfg->min_V < cfg->max_V && cfg->max_iterations >= 1 && cfg->tolerance_V > 0.0)) {
        snprintf(why, why_bytes, "bouc-wen inverse: need amplification > 0 (%g), u0_V (%g) and h0_m (%g) finite, "
                 "min_V < max_V (%g, %g), max_iterations >= 1 (%d), tolerance_V > 0 (%g)", cfg->amplification,
                 cfg->u0_V, cfg->h0_m, cfg->min_V, cfg->max_V, cfg->max_iterations, cfg->tolerance_V);
        goto fail;
    }
    ff = calloc(1, sizeof *ff);
    if (!ff) {
        snprintf(why, why_bytes, "bouc-wen inverse: out of memory");
        goto fail;
    }
    ff->cfg = *cfg;
    bouc_wen_inverse_reset(ff);
    return ff;
fail:
    bouc_wen_inverse_destroy(ff);
    return NULL;
}

void bouc_wen_inverse_destroy(bouc_wen_inverse_t *ff)
{
    free(ff);
}

static double clamp(double x, double lo, double hi)
{
    return x < lo ? lo : x > hi ? hi : x;
}

int bouc_wen_inverse_step(bouc_wen_inverse_t *ff, double y_d_m, double *u_ff_V)
{
    const bouc_wen_inverse_config_t *c = &ff->cfg;
    if (!isfinite(y_d_m)) {
        *u_ff_V = ff->u_V;
        return BOUC_WEN_INVERSE_E_INPUT;
    }
    double x_d_m = y_d_m / c->amplification; /* desired stack displacement d u - h */
    double u_V = ff->u_V;                    /* start from the previous voltage */
    double h_m = ff->h_m;
    int it = 0;
    for (; it < c->max_iterations; ++it) {
        h_m = bouc_wen_observe(&c->model, ff->h_m, u_V - ff->u_V);
        double next_V = clamp((x_d_m + h_m) / c->model.d_m_per_V, c->min_V, c->max_V);
        double moved_V = fabs(next_V - u_V);
        u_V = next_V;
        if (moved_V < c->tolerance_V)
            break;
    }
    h_m = bouc_wen_observe(&c->model, ff->h_m, u_V - ff->u_V); /* h at the returned u */
    if (it == c->max_iterations)
        ff->counters.not_converged++;
    if (u_V <= c->min_V || u_V >= c->max_V)
        ff->counters.clamped++;
    ff->counters.steps++;
    ff->u_V = u_V;
    ff->h_m = h_m;
    *u_ff_V = u_V;
    return BOUC_WEN_INVERSE_OK;
}

double bouc_wen_inverse_h_m(const bouc_wen_inverse_t *ff)
{
    return ff->h_m;
}

void bouc_wen_inverse_counters(const bouc_wen_inverse_t *ff, bouc_wen_inverse_counters_t *out)
{
    *out = ff->counters;
}
