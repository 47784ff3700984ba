#include "mpc_narx.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>
#include <stdio.h>

const char *const mpc_narx_disturbance_names[] = {"none", "output", "increment", NULL};

struct mpc_narx {
    mpc_narx_config_t cfg;
    narx_t *model;
    narx_info_t net;
    bool iterate;                         /* one-step network, iterated Np times */
    double w[MPC_NARX_MAX_PREDICTION];    /* output weights */
    double *past_y, *past_u;              /* y(k) .., u(k-1) .. */
    double *iter_y, *iter_u;              /* work copies for the iterated form */
    double future_u[NARX_MAX_HORIZON];
    double out[NARX_MAX_HORIZON];
    bool pending;                         /* u(k) of the last step not yet in past_u */
    double pending_u;
    double v_prev;
    bool have_prediction;                 /* y_model(k+1 | k) of the applied move is known */
    double predicted_next;                /* y_model(k+1 | k), without the disturbance */
    double d;                             /* d(k), filtered [m] */
    int evaluations;
    mpc_narx_info_t info;
};

void mpc_narx_config_default(mpc_narx_config_t *c)
{
    memset(c, 0, sizeof *c);
    c->prediction_horizon = 6; /* seed 004 (docs/papers.md), Table 2 */
    c->output_weight = 1.0;
    c->slack_weight = 1e4; /* as mpc.h */
    c->output_reference = 1e-6;
    c->input_min = 0.0; /* seed 004, Table 2: output restriction 0-10 V */
    c->input_max = 10.0;
    c->input_gain = 15.0; /* seed 004: KPZ101, 0-10 V -> 0-150 V */
    c->output_min = -HUGE_VAL;
    c->output_max = HUGE_VAL;
    c->max_move = HUGE_VAL;
    c->disturbance = MPC_NARX_DISTURBANCE_OUTPUT;
    c->disturbance_filter = 1.0;
    c->grid_points = 21;
    c->tolerance = 1e-6;
}

void mpc_narx_destroy(mpc_narx_t *m)
{
    if (!m)
        return;
    free(m->past_y);
    free(m->past_u);
    free(m->iter_y);
    free(m->iter_u);
    free(m);
}

mpc_narx_t *mpc_narx_create(const mpc_narx_config_t *cfg, narx_t *model, char *why, size_t why_bytes)
{
    mpc_narx_t *m = calloc(1, sizeof *m);
    if (!m) {
        snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    m->cfg = *cfg;
    const mpc_narx_config_t *c = &m->cfg;
    m->model = model;
    if (!model) {
        snprintf(why, why_bytes, "mpc_narx: needs a NARX model");
        goto fail;
    }
    narx_get_info(model, &m->net);
    const int np = c->prediction_horizon;
    if (np < 1 || np > MPC_NARX_MAX_PREDICTION) {
        snprintf(why, why_bytes, "mpc_narx: prediction_horizon must be in 1..%d", MPC_NARX_MAX_PREDICTION);
        goto fail;
    }
    m->iterate = m->net.horizon == 1 && np > 1;
    if (!m->iterate && m->net.horizon < np) {
        snprintf(why, why_bytes,
                 "mpc_narx: the network predicts %d samples; the MPC needs %d (train it with "
                 "--horizon %d, or --horizon 1 to iterate the one-step model)",
                 m->net.horizon, np, np);
        goto fail;
    }
    bool bounds_ok = isfinite(c->input_min) && isfinite(c->input_max) && c->input_min < c->input_max;
    if (!bounds_ok || !(c->input_gain > 0.0 && isfinite(c->input_gain)) || !(c->slack_weight > 0.0) ||
        !(c->output_reference > 0.0) || c->grid_points < 2 || c->grid_points > MPC_NARX_MAX_GRID ||
        !(c->tolerance > 0.0 && c->tolerance < 1.0) || isnan(c->output_min) || isnan(c->output_max) ||
        !(c->output_min <= c->output_max) || !(c->max_move > 0.0) ||
        c->disturbance < MPC_NARX_DISTURBANCE_NONE || c->disturbance > MPC_NARX_DISTURBANCE_INCREMENT ||
        !(c->disturbance_filter > 0.0 && c->disturbance_filter <= 1.0)) {
        snprintf(why, why_bytes,
                 "mpc_narx: needs finite input_min < input_max, input_gain > 0, slack_weight > 0, "
                 "output_reference > 0, 2 <= grid_points <= %d, 0 < tolerance < 1, output_min <= output_max, "
                 "max_move > 0, disturbance none|output|increment, 0 < disturbance_filter <= 1",
                 MPC_NARX_MAX_GRID);
        goto fail;
    }
    for (int i = 0; i < np; i++) {
        m->w[i] = c->output_weights ? c->output_weights[i] : c->output_weight;
        if (!(m->w[i] >= 0.0 && isfinite(m->w[i]))) {
            snprintf(why, why_bytes, "mpc_narx: output weights must be finite and >= 0");
            goto fail;
        }
    }
    m->cfg.output_weights = NULL; /* copied into w */
    const size_t ny = (size_t)m->net.n_past_y, nu = (size_t)m->net.n_past_u + 1; /* nu may be 0 */
    if (!(m->past_y = calloc(ny, sizeof(double))) || !(m->past_u = calloc(nu, sizeof(double))) ||
        !(m->iter_y = calloc(ny, sizeof(double))) || !(m->iter_u = calloc(nu, sizeof(double)))) {
        snprintf(why, why_bytes, "out of memory");
        goto fail;
    }
    mpc_narx_reset(m, 0.0, c->input_min);
    return m;
fail:
    mpc_narx_destroy(m);
    return NULL;
}

void mpc_narx_reset(mpc_narx_t *m, double y_m, double v_prev)
{
    for (int i = 0; i < m->net.n_past_y; i++)
        m->past_y[i] = y_m;
    for (int i = 0; i < m->net.n_past_u; i++)
        m->past_u[i] = m->cfg.input_gain * v_prev;
    m->pending = false;
    m->v_prev = fmin(fmax(v_prev, m->cfg.input_min), m->cfg.input_max);
    m->have_prediction = false;
    m->predicted_next = 0.0;
    m->d = 0.0;
    m->info.disturbance_m = 0.0;
}

static void shift_in(double *v, int n, double x)
{
    if (n <= 0)
        return;
    memmove(v + 1, v, (size_t)(n - 1) * sizeof *v);
    v[0] = x;
}

/* The model's y(k+1..k+Np) into m->out for u held at gain v, without the disturbance.
 * 0 ok, negative on a refused value. */
static int predict_model(mpc_narx_t *m, double v)
{
    const double u = m->cfg.input_gain * v;
    const int np = m->cfg.prediction_horizon;
    m->evaluations++;
    if (!m->iterate) {
        for (int i = 0; i < m->net.horizon; i++)
            m->future_u[i] = u;
        return narx_predict(m->model, m->past_y, m->past_u, m->future_u, m->out);
    }
    /* Eq. (1) iterated: y(k+i+1) from y(k+i) .. (predicted) and u(k+i-1) .. */
    const int ny = m->net.n_past_y, nu = m->net.n_past_u;
    memcpy(m->iter_y, m->past_y, (size_t)ny * sizeof(double));
    memcpy(m->iter_u, m->past_u, (size_t)nu * sizeof(double));
    for (int i = 0; i < np; i++) {
        double y_next = 0.0;
        int rc = narx_predict(m->model, m->iter_y, m->iter_u, &u, &y_next);
        if (rc != NARX_OK)
            return rc;
        m->out[i] = y_next;
        shift_in(m->iter_y, ny, y_next);
        shift_in(m->iter_u, nu, u);
    }
    return 0;
}

/* The prediction y(k+1..k+Np) of the header (model + disturbance) into m->out;
 * *model_next = the model's y(k+1) alone. */
static int predict_held(mpc_narx_t *m, double v, double *model_next)
{
    int rc = predict_model(m, v);
    if (rc != 0)
        return rc;
    *model_next = m->out[0];
    const int np = m->cfg.prediction_horizon;
    switch (m->cfg.disturbance) {
    case MPC_NARX_DISTURBANCE_OUTPUT:
        for (int i = 0; i < np; i++)
            m->out[i] += m->d;
        break;
    case MPC_NARX_DISTURBANCE_INCREMENT:
        for (int i = 0; i < np; i++)
            m->out[i] += (double)(i + 1) * m->d;
        break;
    default:
        break;
    }
    return 0;
}

static double cost_of_next(mpc_narx_t *m, const double *r, double v, double *slack, double *model_next)
{
    if (predict_held(m, v, model_next) != 0)
        return NAN;
    const mpc_narx_config_t *c = &m->cfg;
    double J = 0.0, eps = 0.0;
    for (int i = 0; i < c->prediction_horizon; i++) {
        const double e = m->w[i] * (r[i] - m->out[i]) / c->output_reference;
        J += e * e;
        eps = fmax(eps, fmax(m->out[i] - c->output_max, c->output_min - m->out[i]));
    }
    const double s = eps / c->output_reference;
    *slack = eps;
    return J + c->slack_weight * s * s;
}

static double cost_of(mpc_narx_t *m, const double *r, double v, double *slack)
{
    double model_next = 0.0;
    return cost_of_next(m, r, v, slack, &model_next);
}

double mpc_narx_cost(mpc_narx_t *m, const double *r, double v, double *predicted_m)
{
    double slack = 0.0;
    double J = cost_of(m, r, v, &slack);
    if (predicted_m)
        memcpy(predicted_m, m->out, (size_t)m->cfg.prediction_horizon * sizeof(double));
    return J;
}

int mpc_narx_step(mpc_narx_t *m, double y, const double *r, double *v_out)
{
    const mpc_narx_config_t *c = &m->cfg;
    const int np = c->prediction_horizon;
    if (!isfinite(y))
        return MPC_NARX_E_INPUT;
    for (int i = 0; i < np; i++)
        if (!isfinite(r[i]))
            return MPC_NARX_E_INPUT;
    if (m->pending)
        shift_in(m->past_u, m->net.n_past_u, m->pending_u);
    shift_in(m->past_y, m->net.n_past_y, y);
    m->pending = false;
    m->evaluations = 0;
    /* d(k) = y(k) - y_model(k | k-1), filtered (the header) */
    if (m->have_prediction && c->disturbance != MPC_NARX_DISTURBANCE_NONE)
        m->d += c->disturbance_filter * ((y - m->predicted_next) - m->d);

    /* The grid, and the previous move (often the best start when r is smooth). */
    const double lo = fmax(c->input_min, m->v_prev - c->max_move);
    const double hi = fmin(c->input_max, m->v_prev + c->max_move), range = hi - lo;
    const double h = range / (c->grid_points - 1);
    double best_v = m->v_prev, slack = 0.0;
    double best_J = cost_of(m, r, best_v, &slack);
    if (isnan(best_J))
        return MPC_NARX_E_INPUT;
    for (int i = 0; i < c->grid_points; i++) {
        const double v = i + 1 == c->grid_points ? hi : lo + i * h;
        const double J = cost_of(m, r, v, &slack);
        if (isnan(J))
            return MPC_NARX_E_INPUT;
        if (J < best_J) {
            best_J = J;
            best_v = v;
        }
    }
    /* Golden section on the bracket around the best point (derivative-free; J is
     * unimodal there when the grid is fine enough). */
    /* a grid point or the previous move: bracketed by the grid spacing alike */
    double a = fmax(lo, best_v - h), b = fmin(hi, best_v + h);
    const double g = 0.5 * (sqrt(5.0) - 1.0); /* 1 / golden ratio */
    double x1 = b - g * (b - a), x2 = a + g * (b - a);
    double J1 = cost_of(m, r, x1, &slack), J2 = cost_of(m, r, x2, &slack);
    while (b - a > c->tolerance * range) {
        if (isnan(J1) || isnan(J2))
            return MPC_NARX_E_INPUT;
        if (J1 <= J2) {
            b = x2;
            x2 = x1;
            J2 = J1;
            x1 = b - g * (b - a);
            J1 = cost_of(m, r, x1, &slack);
        } else {
            a = x1;
            x1 = x2;
            J1 = J2;
            x2 = a + g * (b - a);
            J2 = cost_of(m, r, x2, &slack);
        }
    }
    if (J1 < best_J) {
        best_J = J1;
        best_v = x1;
    }
    if (J2 < best_J) {
        best_J = J2;
        best_v = x2;
    }
    /* The returned move's prediction, cost and slack, for the status; its bare
     * one-step prediction for the next step's d. */
    double model_next = 0.0;
    best_J = cost_of_next(m, r, best_v, &slack, &model_next);
    if (isnan(best_J))
        return MPC_NARX_E_INPUT;
    m->predicted_next = model_next;
    m->have_prediction = true;
    m->info.disturbance_m = m->d;
    m->info.cost = best_J;
    m->info.slack = slack;
    m->info.evaluations = m->evaluations;
    m->info.input_at_bound = best_v <= c->input_min ? -1 : (best_v >= c->input_max ? 1 : 0);
    m->info.move_limited = best_v <= lo && lo > c->input_min ? -1 : (best_v >= hi && hi < c->input_max ? 1 : 0);
    memcpy(m->info.predicted_m, m->out, (size_t)np * sizeof(double));
    m->info.steps++;
    m->v_prev = best_v;
    m->pending = true;
    m->pending_u = c->input_gain * best_v;
    *v_out = best_v;
    return MPC_NARX_OK;
}

void mpc_narx_info(const mpc_narx_t *m, mpc_narx_info_t *out)
{
    *out = m->info;
}
