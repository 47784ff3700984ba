#include "memory_pi.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct memory_pi {
    memory_pi_config_t cfg;
    double weight[PI_MAX_PLAYS]; /* level differences */
    double state[PI_MAX_PLAYS];  /* play outputs: the history p */
    double u;
    double y;
};

int memory_pi_config_from_pi(const pi_config_t *pi, memory_pi_config_t *out)
{
    if (pi_config_check(pi, NULL, 0) != PI_OK || pi->n_dead_zone != 0)
        return MEMORY_PI_E_CONFIG;
    double sum = 0.0;
    out->n_level = pi->n_play;
    for (int k = 0; k < pi->n_play; ++k) {
        if (pi->play_initial[k] > 0.0 || pi->play_initial[k] < 0.0)
            return MEMORY_PI_E_CONFIG;
        sum += pi->play_weight[k];
        out->threshold[k] = pi->play_threshold[k];
        out->level[k] = sum;
    }
    return memory_pi_config_check(out, NULL, 0);
}

void memory_pi_config_to_pi(const memory_pi_config_t *m, pi_config_t *out)
{
    pi_config_default(out);
    out->n_play = m->n_level;
    for (int k = 0; k < m->n_level; ++k) {
        out->play_threshold[k] = m->threshold[k];
        out->play_weight[k] = m->level[k] - (k > 0 ? m->level[k - 1] : 0.0);
    }
}

int memory_pi_config_check(const memory_pi_config_t *c, char *why, size_t why_bytes)
{
    if (!c || c->n_level < 1 || c->n_level > PI_MAX_PLAYS) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "memory-pi: %d levels, must be 1..%d", c ? c->n_level : 0, PI_MAX_PLAYS);
        return MEMORY_PI_E_CONFIG;
    }
    for (int k = 0; k < c->n_level; ++k)
        if (!(isfinite(c->threshold[k]) && c->threshold[k] >= 0.0 && isfinite(c->level[k]) &&
              c->level[k] > 0.0 && (k == 0 || c->threshold[k] > c->threshold[k - 1]))) {
            if (why && why_bytes > 0)
                snprintf(why, why_bytes, "memory-pi: level %d (threshold %g, level %g): thresholds must be >= 0 "
                         "and increase strictly, levels > 0, values finite", k, c->threshold[k], c->level[k]);
            return MEMORY_PI_E_CONFIG;
        }
    return MEMORY_PI_OK;
}

void memory_pi_reset(memory_pi_t *m)
{
    memset(m->state, 0, sizeof m->state);
    m->u = 0.0;
    m->y = 0.0;
}

memory_pi_t *memory_pi_create(const memory_pi_config_t *cfg, char *why, size_t why_bytes)
{
    memory_pi_t *m = NULL;
    if (memory_pi_config_check(cfg, why, why_bytes) != MEMORY_PI_OK)
        goto fail;
    m = calloc(1, sizeof *m);
    if (!m) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "memory-pi: out of memory");
        goto fail;
    }
    m->cfg = *cfg;
    for (int k = 0; k < cfg->n_level; ++k)
        m->weight[k] = cfg->level[k] - (k > 0 ? cfg->level[k - 1] : 0.0);
    return m;
fail:
    memory_pi_destroy(m);
    return NULL;
}

void memory_pi_destroy(memory_pi_t *m)
{
    free(m);
}

/* A play is moving in direction s when it sits on that edge of its band:
 * s (u - y_k) = r_k. Rounding is absorbed by a tolerance relative to the scale. */
static double activation_tolerance(const memory_pi_t *m)
{
    return 1e-12 * (m->cfg.threshold[m->cfg.n_level - 1] + fabs(m->u)) + DBL_MIN;
}

/* M(p) in direction s, and the input distance to the next play activation. */
static double slope_and_gap(const memory_pi_t *m, double s, double *gap_to_next)
{
    double tol = activation_tolerance(m);
    double slope = 0.0;
    *gap_to_next = HUGE_VAL;
    for (int k = 0; k < m->cfg.n_level; ++k) {
        double gap = m->cfg.threshold[k] - s * (m->u - m->state[k]);
        if (gap <= tol)
            slope += m->weight[k];
        else if (gap < *gap_to_next)
            *gap_to_next = gap;
    }
    return slope;
}

/* Moves along the branch in direction s until the input has moved by du_max or the
 * output by dy_max, whichever comes first, integrating y' = M(p) u' piece by piece. */
static void advance(memory_pi_t *m, double s, double du_max, double dy_max)
{
    for (int piece = 0; piece <= m->cfg.n_level; ++piece) {
        double gap;
        double slope = slope_and_gap(m, s, &gap);
        double du = fmin(fmin(du_max, gap), slope > 0.0 ? dy_max / slope : HUGE_VAL);
        m->u += s * du;
        m->y += s * slope * du;
        du_max -= du;
        dy_max -= slope * du;
        for (int k = 0; k < m->cfg.n_level; ++k)
            m->state[k] = play_step(m->cfg.threshold[k], m->u, m->state[k]);
        if (du < gap) /* stopped by a budget, not by a new activation */
            return;
    }
}

static double sign(double x)
{
    return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 0.0;
}

int memory_pi_step(memory_pi_t *m, double u, double *y)
{
    if (!isfinite(u)) {
        *y = m->y;
        return MEMORY_PI_E_INPUT;
    }
    double du = u - m->u;
    if (du > 0.0 || du < 0.0)
        advance(m, sign(du), fabs(du), HUGE_VAL);
    m->u = u; /* exact end point (the pieces sum to it up to rounding) */
    *y = m->y;
    return MEMORY_PI_OK;
}

int memory_pi_feedforward_step(memory_pi_t *m, double y_d, double *u_ff)
{
    if (!isfinite(y_d)) {
        *u_ff = m->u;
        return MEMORY_PI_E_INPUT;
    }
    double dy = y_d - m->y;
    if (dy > 0.0 || dy < 0.0)
        advance(m, sign(dy), HUGE_VAL, fabs(dy)); /* M > 0, so u moves the way y_d does */
    m->y = y_d;
    *u_ff = m->u;
    return MEMORY_PI_OK;
}

double memory_pi_slope(const memory_pi_t *m, int direction)
{
    double gap;
    return slope_and_gap(m, direction >= 0 ? 1.0 : -1.0, &gap);
}
