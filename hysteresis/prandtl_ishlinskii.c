#include "prandtl_ishlinskii.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct pi {
    pi_config_t cfg;
    double state[PI_MAX_PLAYS]; /* play outputs y_i(k-1) */
};

void pi_config_default(pi_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->n_play = 1;
    cfg->play_weight[0] = 1.0;
}

void pi_thresholds_equal(int n, double range, double *threshold)
{
    for (int i = 0; i < n; ++i)
        threshold[i] = range * i / n;
}

static int fail_why(char *why, size_t why_bytes, const char *text, int index)
{
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, text, index);
    return PI_E_CONFIG;
}

/* thresholds: t_0 >= 0 (== 0 when first_zero), strictly increasing, all finite. */
static int check_thresholds(int n, const double *t, const double *w, bool first_zero, const char *what,
                            char *why, size_t why_bytes)
{
    char text[96];
    for (int i = 0; i < n; ++i) {
        bool ok = isfinite(t[i]) && isfinite(w[i]) && t[i] >= 0.0 && (i == 0 || t[i] > t[i - 1]) &&
                  (i > 0 || !first_zero || !(t[0] > 0.0));
        if (!ok) {
            snprintf(text, sizeof text,
                     "%s %%d: thresholds must start at 0 (dead zones) or >= 0 "
                     "and increase strictly; values finite",
                     what);
            return fail_why(why, why_bytes, text, i);
        }
    }
    return PI_OK;
}

int pi_config_check(const pi_config_t *c, char *why, size_t why_bytes)
{
    if (!c)
        return fail_why(why, why_bytes, "no configuration%.0d", 0);
    if (c->n_play < 1 || c->n_play > PI_MAX_PLAYS)
        return fail_why(why, why_bytes, "n_play must be 1..%d", PI_MAX_PLAYS);
    if (c->n_dead_zone < 0 || c->n_dead_zone > PI_MAX_DEAD_ZONES)
        return fail_why(why, why_bytes, "n_dead_zone must be 0..%d", PI_MAX_DEAD_ZONES);
    for (int i = 0; i < c->n_play; ++i)
        if (!isfinite(c->play_initial[i]))
            return fail_why(why, why_bytes, "play_initial %d is not finite", i);
    if (check_thresholds(c->n_play, c->play_threshold, c->play_weight, false, "play", why, why_bytes))
        return PI_E_CONFIG;
    return check_thresholds(c->n_dead_zone, c->dead_zone_threshold, c->dead_zone_weight, true, "dead zone",
                            why, why_bytes);
}

double play_step(double threshold, double x, double y_prev)
{
    return fmax(x - threshold, fmin(x + threshold, y_prev)); /* seed 001 (docs/papers.md), eq. (1) */
}

double dead_zone(double threshold, double x)
{
    return threshold > 0.0 ? fmax(x - threshold, 0.0) : x; /* seed 001, eq. (6) */
}

double dead_zone_sum(int n, const double *threshold, const double *weight, double v)
{
    double z = 0.0;
    for (int j = 0; j < n; ++j)
        z += weight[j] * dead_zone(threshold[j], v); /* seed 001, eq. (7) */
    return z;
}

/* Thresholds and weights of the inverse of sum_i w_i Op_{t_i} where Op is the play or
 * the one-sided dead zone: the same formulas serve both (Krejci & Kuhnen 2001 for the
 * play, Kuhnen 2003 for the dead zone; full references in the header). */
static int invert_superposition(int n, const double *t, const double *w, double *t_inv, double *w_inv)
{
    double sum_prev = 0.0;
    for (int i = 0; i < n; ++i) {
        double sum = sum_prev + w[i];
        if (!(sum > 0.0))
            return PI_E_NOT_INVERTIBLE;
        double r = 0.0;
        for (int j = 0; j <= i; ++j)
            r += w[j] * (t[i] - t[j]);
        t_inv[i] = r;
        w_inv[i] = i == 0 ? 1.0 / w[0] : -w[i] / (sum * sum_prev);
        sum_prev = sum;
    }
    return PI_OK;
}

int pi_inverse_config(const pi_config_t *fwd, pi_config_t *inv)
{
    if (pi_config_check(fwd, NULL, 0) != PI_OK)
        return PI_E_CONFIG;
    pi_config_t out;
    memset(&out, 0, sizeof out);
    out.n_play = fwd->n_play;
    out.n_dead_zone = fwd->n_dead_zone;
    out.dead_zone_first = fwd->n_dead_zone > 0 ? !fwd->dead_zone_first : false;
    if (invert_superposition(fwd->n_play, fwd->play_threshold, fwd->play_weight, out.play_threshold,
                             out.play_weight) != PI_OK ||
        invert_superposition(fwd->n_dead_zone, fwd->dead_zone_threshold, fwd->dead_zone_weight,
                             out.dead_zone_threshold, out.dead_zone_weight) != PI_OK)
        return PI_E_NOT_INVERTIBLE;
    /* Initial states of the inverse plays (Kuhnen 2003). */
    for (int i = 0; i < fwd->n_play; ++i) {
        double y0 = 0.0;
        for (int j = 0; j < fwd->n_play; ++j)
            y0 += fwd->play_weight[j] * (j <= i ? fwd->play_initial[i] : fwd->play_initial[j]);
        out.play_initial[i] = y0;
    }
    *inv = out;
    return PI_OK;
}

pi_t *pi_create(const pi_config_t *cfg, char *why, size_t why_bytes)
{
    pi_t *pi = NULL;
    if (pi_config_check(cfg, why, why_bytes) != PI_OK)
        goto fail;
    pi = calloc(1, sizeof *pi);
    if (!pi) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "pi: out of memory");
        goto fail;
    }
    pi->cfg = *cfg;
    pi_reset(pi);
    return pi;
fail:
    pi_destroy(pi);
    return NULL;
}

void pi_destroy(pi_t *pi)
{
    free(pi);
}

void pi_reset(pi_t *pi)
{
    memcpy(pi->state, pi->cfg.play_initial, sizeof pi->state);
}

void pi_play_states(const pi_t *pi, double *states)
{
    memcpy(states, pi->state, (size_t)pi->cfg.n_play * sizeof *states);
}

static double dead_zone_stage(const pi_config_t *c, double v)
{
    return c->n_dead_zone > 0 ? dead_zone_sum(c->n_dead_zone, c->dead_zone_threshold, c->dead_zone_weight, v)
                              : v;
}

double pi_step(pi_t *pi, double x)
{
    const pi_config_t *c = &pi->cfg;
    if (c->dead_zone_first)
        x = dead_zone_stage(c, x);
    double v = 0.0;
    for (int i = 0; i < c->n_play; ++i) {
        pi->state[i] = play_step(c->play_threshold[i], x, pi->state[i]);
        v += c->play_weight[i] * pi->state[i]; /* seed 001, eq. (4) */
    }
    return c->dead_zone_first ? v : dead_zone_stage(c, v);
}
