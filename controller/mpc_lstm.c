#include "mpc_lstm.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct mpc_lstm {
    mpc_lstm_config_t cfg;
    lstm_narx_t *model;
    lstm_narx_info_t net;
    int np, nc, grid, batch;
    double w[MPC_NARX_MAX_PREDICTION];
    double *state;   /* the network after the samples up to k-1 */
    double *state_k; /* at the step just taken (mpc_lstm_cost) */
    double *work;    /* batch states */
    double *cand;    /* batch x Nc moves */
    double *pred;    /* batch x Np predictions, disturbance included */
    double *cost, *slack;
    double *u, *yc, *yp, *yn; /* batch inputs and outputs of one network sample */
    double y_prev;            /* y(k-1) */
    double y_k, y_prev_k, d_k; /* of the step just taken */
    double v[MPC_LSTM_MAX_CONTROL];
    double v_prev;
    double best_pred[MPC_NARX_MAX_PREDICTION];
    bool have_prediction;
    double predicted_next; /* y_model(k+1 | k) of the applied move, no disturbance */
    double d;
    int evaluations;
    mpc_narx_info_t info;
};

void mpc_lstm_config_default(mpc_lstm_config_t *c)
{
    memset(c, 0, sizeof *c);
    mpc_narx_config_default(&c->base);
    c->base.grid_points = 11;
    c->control_horizon = 1; /* seed 004 (docs/papers.md), Table 2 */
    c->zoom_levels = 4;
    c->sweeps = 2;
}

void mpc_lstm_destroy(mpc_lstm_t *m)
{
    if (!m)
        return;
    free(m->state);
    free(m->state_k);
    free(m->work);
    free(m->cand);
    free(m->pred);
    free(m->cost);
    free(m->slack);
    free(m->u);
    free(m->yc);
    free(m->yp);
    free(m->yn);
    free(m);
}

static double *alloc_doubles(int n)
{
    return calloc((size_t)n, sizeof(double));
}

mpc_lstm_t *mpc_lstm_create(const mpc_lstm_config_t *cfg, lstm_narx_t *model, char *why, size_t why_bytes)
{
    mpc_lstm_t *m = calloc(1, sizeof *m);
    if (!m) {
        snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    m->cfg = *cfg;
    const mpc_narx_config_t *c = &m->cfg.base;
    m->model = model;
    if (!model) {
        snprintf(why, why_bytes, "mpc_lstm: needs an LSTM NARX model");
        goto fail;
    }
    lstm_narx_get_info(model, &m->net);
    m->np = c->prediction_horizon;
    m->nc = cfg->control_horizon;
    m->grid = c->grid_points;
    m->batch = m->grid;
    if (m->np < 1 || m->np > MPC_NARX_MAX_PREDICTION) {
        snprintf(why, why_bytes, "mpc_lstm: prediction_horizon must be in 1..%d", MPC_NARX_MAX_PREDICTION);
        goto fail;
    }
    if (m->nc < 1 || m->nc > MPC_LSTM_MAX_CONTROL || m->nc > m->np) {
        snprintf(why, why_bytes, "mpc_lstm: control_horizon must be in 1..min(%d, prediction_horizon)",
                 MPC_LSTM_MAX_CONTROL);
        goto fail;
    }
    if (m->grid < 3 || cfg->zoom_levels < 1 || cfg->sweeps < 1) {
        snprintf(why, why_bytes, "mpc_lstm: grid_points must be >= 3, zoom_levels and sweeps >= 1");
        goto fail;
    }
    if (m->batch > m->net.max_batch) {
        snprintf(why, why_bytes, "mpc_lstm: the model's max_batch %d is below grid_points = %d",
                 m->net.max_batch, m->batch);
        goto fail;
    }
    if (!(c->input_min < c->input_max) || !(fabs(c->input_gain) > 0.0 && isfinite(c->input_gain)) ||
        !(c->slack_weight > 0.0) || !(c->output_reference > 0.0) || !(c->max_move > 0.0) ||
        !(c->disturbance_filter > 0.0 && c->disturbance_filter <= 1.0) || c->disturbance < 0 ||
        c->disturbance > MPC_NARX_DISTURBANCE_INCREMENT || !(c->output_min <= c->output_max)) {
        snprintf(why, why_bytes, "mpc_lstm: needs input_min < input_max, a finite non-zero input_gain, "
                                 "slack_weight, output_reference, max_move > 0, 0 < disturbance_filter <= 1, "
                                 "output_min <= output_max and a known disturbance model");
        goto fail;
    }
    for (int i = 0; i < m->np; i++) {
        m->w[i] = c->output_weights ? c->output_weights[i] : c->output_weight;
        if (!(m->w[i] >= 0.0) || !isfinite(m->w[i])) {
            snprintf(why, why_bytes, "mpc_lstm: output weights must be finite and >= 0");
            goto fail;
        }
    }
    m->cfg.base.output_weights = NULL; /* copied into w */
    const int S = m->net.state_size, B = m->batch;
    if (!(m->state = alloc_doubles(S)) || !(m->state_k = alloc_doubles(S)) || !(m->work = alloc_doubles(S * B)) ||
        !(m->cand = alloc_doubles(m->nc * B)) || !(m->pred = alloc_doubles(m->np * B)) ||
        !(m->cost = alloc_doubles(B)) || !(m->slack = alloc_doubles(B)) || !(m->u = alloc_doubles(B)) ||
        !(m->yc = alloc_doubles(B)) || !(m->yp = alloc_doubles(B)) || !(m->yn = alloc_doubles(B))) {
        snprintf(why, why_bytes, "out of memory");
        goto fail;
    }
    mpc_lstm_reset(m, 0.0, c->input_min);
    return m;
fail:
    mpc_lstm_destroy(m);
    return NULL;
}

void mpc_lstm_reset(mpc_lstm_t *m, double y_m, double v_prev)
{
    lstm_narx_state_reset(m->model, m->state);
    memcpy(m->state_k, m->state, sizeof(double) * (size_t)m->net.state_size);
    m->y_prev = m->y_k = m->y_prev_k = y_m;
    m->v_prev = v_prev;
    for (int j = 0; j < m->nc; j++)
        m->v[j] = v_prev;
    m->have_prediction = false;
    m->d = m->d_k = 0.0;
    memset(&m->info, 0, sizeof m->info);
}

/* Seed 004's J of one prediction (Np values, disturbance included); the slack in *eps. */
static double cost_of(const mpc_lstm_t *m, const double *y, const double *r, double *eps)
{
    const mpc_narx_config_t *c = &m->cfg.base;
    double J = 0.0, e = 0.0;
    for (int i = 0; i < m->np; i++) {
        const double err = m->w[i] * (r[i] - y[i]) / c->output_reference;
        J += err * err;
        e = fmax(e, fmax(y[i] - c->output_max, c->output_min - y[i]));
    }
    *eps = e;
    return J + c->slack_weight * (e / c->output_reference) * (e / c->output_reference);
}

/* Rolls K candidates (m->cand) from `state` over the horizon: m->pred, m->cost, m->slack. */
static int rollout(mpc_lstm_t *m, int K, const double *state, double y_k, double y_prev, double d,
                   const double *r)
{
    const int S = m->net.state_size;
    const mpc_narx_config_t *c = &m->cfg.base;
    for (int j = 0; j < K; j++) {
        memcpy(m->work + j * S, state, sizeof(double) * (size_t)S);
        m->yc[j] = y_k;
        m->yp[j] = y_prev;
    }
    for (int i = 0; i < m->np; i++) {
        const int move = i < m->nc ? i : m->nc - 1;
        for (int j = 0; j < K; j++)
            m->u[j] = c->input_gain * m->cand[j * m->nc + move];
        if (lstm_narx_step(m->model, m->work, K, m->u, m->yc, m->yp, m->yn) != LSTM_NARX_OK)
            return MPC_NARX_E_INPUT;
        const double offset = c->disturbance == MPC_NARX_DISTURBANCE_OUTPUT      ? d
                              : c->disturbance == MPC_NARX_DISTURBANCE_INCREMENT ? (double)(i + 1) * d
                                                                                 : 0.0;
        for (int j = 0; j < K; j++) {
            m->pred[j * m->np + i] = m->yn[j] + offset;
            m->yp[j] = m->yc[j];
            m->yc[j] = m->yn[j];
        }
    }
    for (int j = 0; j < K; j++)
        m->cost[j] = cost_of(m, m->pred + j * m->np, r, &m->slack[j]);
    m->evaluations += K;
    return MPC_NARX_OK;
}

/* Candidates: the current moves with move j replaced by x[0 .. K-1]. */
static void set_candidates(mpc_lstm_t *m, int j, const double *x, int K)
{
    for (int k = 0; k < K; k++) {
        memcpy(m->cand + k * m->nc, m->v, sizeof(double) * (size_t)m->nc);
        m->cand[k * m->nc + j] = x[k];
    }
}

typedef struct {
    double J, eps;
} best_t;

static void take(mpc_lstm_t *m, int j, int k, double x, best_t *best)
{
    if (m->cost[k] < best->J) {
        best->J = m->cost[k];
        best->eps = m->slack[k];
        m->v[j] = x;
        memcpy(m->best_pred, m->pred + k * m->np, sizeof(double) * (size_t)m->np);
    }
}

/* Move j by the zoomed grid and the parabola (mpc_lstm.h), J never above best->J. */
static int search_move(mpc_lstm_t *m, int j, const double *r, best_t *best)
{
    const mpc_narx_config_t *c = &m->cfg.base;
    double lo = c->input_min, hi = c->input_max;
    if (isfinite(c->max_move)) {
        const double before = j == 0 ? m->v_prev : m->v[j - 1];
        lo = fmax(lo, before - c->max_move);
        hi = fmin(hi, before + c->max_move);
        if (j + 1 < m->nc) {
            lo = fmax(lo, m->v[j + 1] - c->max_move);
            hi = fmin(hi, m->v[j + 1] + c->max_move);
        }
    }
    double x[MPC_NARX_MAX_GRID + 1];
    const int G = m->grid;
    double a = lo, b = hi, h = 0.0;
    int last_best = -1;
    for (int level = 0; level < m->cfg.zoom_levels && b > a; level++) {
        h = (b - a) / (double)(G - 1);
        for (int k = 0; k < G; k++)
            x[k] = k == G - 1 ? b : a + h * (double)k;
        set_candidates(m, j, x, G);
        int rc = rollout(m, G, m->state, m->y_k, m->y_prev_k, m->d_k, r);
        if (rc != MPC_NARX_OK)
            return rc;
        last_best = -1;
        for (int k = 0; k < G; k++) {
            const double before = best->J;
            take(m, j, k, x[k], best);
            if (best->J < before)
                last_best = k;
        }
        a = fmax(lo, m->v[j] - h);
        b = fmin(hi, m->v[j] + h);
    }
    /* the parabola through the last grid's best point and its neighbours */
    if (last_best > 0 && last_best < G - 1) {
        const double Jl = m->cost[last_best - 1], J0 = m->cost[last_best], Jr = m->cost[last_best + 1];
        const double curv = Jl - 2.0 * J0 + Jr;
        if (curv > 0.0) {
            const double vertex = x[last_best] + 0.5 * h * (Jl - Jr) / curv;
            if (vertex > lo && vertex < hi) {
                set_candidates(m, j, &vertex, 1);
                int rc = rollout(m, 1, m->state, m->y_k, m->y_prev_k, m->d_k, r);
                if (rc != MPC_NARX_OK)
                    return rc;
                take(m, j, 0, vertex, best);
            }
        }
    }
    return MPC_NARX_OK;
}

int mpc_lstm_step(mpc_lstm_t *m, double y, const double *r, double *v_out)
{
    if (!isfinite(y))
        return MPC_NARX_E_INPUT;
    for (int i = 0; i < m->np; i++)
        if (!isfinite(r[i]))
            return MPC_NARX_E_INPUT;
    const mpc_narx_config_t *c = &m->cfg.base;
    if (m->have_prediction)
        m->d += c->disturbance_filter * ((y - m->predicted_next) - m->d);
    m->y_k = y;
    m->y_prev_k = m->y_prev;
    m->d_k = m->d;
    memcpy(m->state_k, m->state, sizeof(double) * (size_t)m->net.state_size);
    m->evaluations = 0;

    /* the previous solution shifted by a sample, evaluated first: the search only improves on it */
    for (int j = 0; j + 1 < m->nc; j++)
        m->v[j] = m->v[j + 1];
    set_candidates(m, 0, m->v, 1);
    int rc = rollout(m, 1, m->state, y, m->y_prev, m->d, r);
    if (rc != MPC_NARX_OK)
        return rc;
    best_t best = {m->cost[0], m->slack[0]};
    memcpy(m->best_pred, m->pred, sizeof(double) * (size_t)m->np);
    const int sweeps = m->nc > 1 ? m->cfg.sweeps : 1;
    for (int s = 0; s < sweeps; s++)
        for (int j = 0; j < m->nc; j++)
            if ((rc = search_move(m, j, r, &best)) != MPC_NARX_OK)
                return rc;

    /* the network advanced by the sample with the move applied */
    const double u0 = c->input_gain * m->v[0];
    double next = 0.0;
    if (lstm_narx_step(m->model, m->state, 1, &u0, &y, &m->y_prev, &next) != LSTM_NARX_OK)
        return MPC_NARX_E_INPUT;
    m->predicted_next = next;
    m->have_prediction = true;
    m->y_prev = y;

    mpc_narx_info_t *o = &m->info;
    const double range = c->input_max - c->input_min;
    o->cost = best.J;
    o->slack = best.eps;
    o->evaluations = m->evaluations;
    o->input_at_bound = m->v[0] <= c->input_min + 1e-12 * range ? -1 : m->v[0] >= c->input_max - 1e-12 * range ? 1 : 0;
    o->move_limited = 0;
    if (isfinite(c->max_move)) {
        const double dv = m->v[0] - m->v_prev;
        o->move_limited = dv >= c->max_move * (1.0 - 1e-12) ? 1 : dv <= -c->max_move * (1.0 - 1e-12) ? -1 : 0;
    }
    o->disturbance_m = c->disturbance == MPC_NARX_DISTURBANCE_NONE ? 0.0 : m->d;
    memcpy(o->predicted_m, m->best_pred, sizeof(double) * (size_t)m->np);
    o->steps++;
    m->v_prev = m->v[0];
    *v_out = m->v[0];
    return MPC_NARX_OK;
}

double mpc_lstm_cost(mpc_lstm_t *m, const double *r, const double *v, double *predicted_m)
{
    memcpy(m->cand, v, sizeof(double) * (size_t)m->nc);
    const int evaluations = m->evaluations;
    const int rc = rollout(m, 1, m->state_k, m->y_k, m->y_prev_k, m->d_k, r);
    m->evaluations = evaluations;
    if (rc != MPC_NARX_OK)
        return NAN;
    if (predicted_m)
        memcpy(predicted_m, m->pred, sizeof(double) * (size_t)m->np);
    return m->cost[0];
}

void mpc_lstm_info(const mpc_lstm_t *m, mpc_narx_info_t *out)
{
    *out = m->info;
}

void mpc_lstm_moves(const mpc_lstm_t *m, double *v_out)
{
    memcpy(v_out, m->v, sizeof(double) * (size_t)m->nc);
}
