#include "reference.h"

#include <math.h>
#include <stddef.h>

const char *const reference_kind_names[] = {"sine", "triangle", "step", NULL};

void reference_config_default(reference_config_t *cfg)
{
    cfg->kind = REFERENCE_SINE;
    /* Seed 000: tracking of a 1 Hz sine of 200 um. It is placed at 20-220 um because the
     * Bouc-Wen actuator keeps ~16 um at 0 V after its first cycle (the remanence seed 004
     * also reports) and reaches ~230 um at 150 V: the whole sine stays reachable. */
    cfg->min_m = 20e-6;
    cfg->max_m = 220e-6;
    cfg->frequency_Hz = 1.0;
    cfg->step_time_s = 0.0;
}

int reference_config_check(const reference_config_t *c)
{
    if (c->kind < REFERENCE_SINE || c->kind > REFERENCE_STEP || !isfinite(c->min_m) ||
        !isfinite(c->max_m) || !isfinite(c->step_time_s))
        return -1;
    if (c->kind != REFERENCE_STEP && !(c->frequency_Hz > 0.0 && isfinite(c->frequency_Hz)))
        return -1;
    return 0;
}

void reference_eval(const reference_config_t *c, double t_s, double *r_m, double *dr_m_per_s)
{
    double span_m = c->max_m - c->min_m;
    switch (c->kind) {
    case REFERENCE_SINE: {
        double w = 2.0 * M_PI * c->frequency_Hz;
        *r_m = c->min_m + span_m * 0.5 * (1.0 - cos(w * t_s));
        *dr_m_per_s = span_m * 0.5 * w * sin(w * t_s);
        return;
    }
    case REFERENCE_TRIANGLE: {
        double phase = t_s * c->frequency_Hz - floor(t_s * c->frequency_Hz); /* [0, 1) */
        double rate_m_per_s = 2.0 * span_m * c->frequency_Hz;
        if (phase < 0.5) {
            *r_m = c->min_m + 2.0 * span_m * phase;
            *dr_m_per_s = rate_m_per_s;
        } else {
            *r_m = c->max_m - 2.0 * span_m * (phase - 0.5);
            *dr_m_per_s = -rate_m_per_s;
        }
        return;
    }
    default:
        *r_m = t_s < c->step_time_s ? c->min_m : c->max_m;
        *dr_m_per_s = 0.0;
        return;
    }
}
