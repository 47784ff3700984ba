#include "identify.h"

#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *identify_strerror(int err)
{
    switch (err) {
    case IDENTIFY_OK:
        return "ok";
    case IDENTIFY_E_ARGS:
        return "invalid arguments or configuration";
    case IDENTIFY_E_NONFINITE:
        return "a sample is NaN or infinite";
    case IDENTIFY_E_TOO_FEW:
        return "too few samples";
    case IDENTIFY_E_NOT_EXCITING:
        return "the input does not excite the model";
    case IDENTIFY_E_NOMEM:
        return "out of memory";
    case IDENTIFY_E_OPTIMIZER:
        return "the optimizer failed";
    case IDENTIFY_E_NOT_INVERTIBLE:
        return "the fitted model is not invertible";
    case IDENTIFY_E_UNPHYSICAL:
        return "the fitted Bouc-Wen parameters are not a physical hysteresis loop";
    default:
        return "unknown error";
    }
}

static void options_default(identify_options_t *o)
{
    o->progress = NULL;
    o->progress_ctx = NULL;
    o->progress_every = 100;
    o->max_evaluations = 20000;
    o->relative_tolerance = 1e-10;
    o->min_samples = 50;
}

/* Range of x over n samples. */
static double range_of(const double *x, size_t n, double *min_out)
{
    double lo = x[0], hi = x[0];
    for (size_t i = 1; i < n; ++i) {
        lo = fmin(lo, x[i]);
        hi = fmax(hi, x[i]);
    }
    if (min_out)
        *min_out = lo;
    return hi - lo;
}

static int check_data(const double *u, const double *y, size_t n, const identify_options_t *o,
                      identify_report_t *rep)
{
    memset(rep, 0, sizeof *rep);
    if (!u || !y)
        return IDENTIFY_E_ARGS;
    if (n < o->min_samples || n < 2)
        return IDENTIFY_E_TOO_FEW;
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(u[i]) || !isfinite(y[i])) {
            rep->bad_sample = i;
            return IDENTIFY_E_NONFINITE;
        }
    /* A constant input (or output) carries no information about any of the models. */
    double u_range = range_of(u, n, NULL), y_range = range_of(y, n, NULL);
    if (!(u_range > 1e-12 * fmax(fabs(u[0]), 1.0)) || !(y_range > 0.0))
        return IDENTIFY_E_NOT_EXCITING;
    return IDENTIFY_OK;
}

/* A value counts as at a bound within 1e-6 * scale of it. */
static void report_param(identify_report_t *rep, const char *name, double value, double lo, double hi,
                         double scale)
{
    int i = rep->n_params++;
    snprintf(rep->name[i], sizeof rep->name[i], "%s", name);
    rep->value[i] = value;
    rep->lower[i] = lo;
    rep->upper[i] = hi;
    double tol = 1e-6 * scale;
    rep->bound_hit[i] = value <= lo + tol ? -1 : value >= hi - tol ? 1 : 0;
    rep->n_bounds_hit += rep->bound_hit[i] != 0;
}

static void report_errors(identify_report_t *rep, const double *y_model, const double *y, size_t n)
{
    double sse = 0.0, max_abs = 0.0;
    for (size_t i = 0; i < n; ++i) {
        double e = y_model[i] - y[i];
        sse += e * e;
        max_abs = fmax(max_abs, fabs(e));
    }
    rep->rmse_m = sqrt(sse / (double)n);
    rep->max_error_m = max_abs;
}

/* ---- Bouc-Wen ------------------------------------------------------------------ */

void identify_bouc_wen_config_default(identify_bouc_wen_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    options_default(&cfg->options);
    cfg->amplification = 1.0;
    bouc_wen_params_apa230l(&cfg->initial); /* seed 000 (docs/papers.md), Table 1: a typical stack */
    cfg->initial.d_m_per_V = 0.0;           /* from the data */
    cfg->lower = (bouc_wen_params_t){
        .d_m_per_V = 1e-10, .alpha = 0.0, .beta_per_V = 0.0, .gamma_per_V = -1.0, .n = 1.0};
    cfg->upper =
        (bouc_wen_params_t){.d_m_per_V = 1e-5, .alpha = 1.0, .beta_per_V = 1.0, .gamma_per_V = 1.0, .n = 1.0};
    cfg->fit_offset = 0;
}

enum { BW_D, BW_ALPHA, BW_BETA, BW_GAMMA, BW_OFFSET, BW_N_PARAMS };

typedef struct {
    const double *u, *y;
    size_t n;
    double amplification, exponent, h_scale_m;
    double scale[BW_N_PARAMS]; /* optimizer variable x_i = parameter_i / scale_i */
    double y_scale_m;          /* objective is the MSE in units of y_scale_m^2 */
    double *y_model;
    const identify_options_t *options;
    int evaluations;
} bw_problem_t;

static void bw_params_from(const bw_problem_t *pb, const double *x, bouc_wen_params_t *p, double *offset_m,
                           int n_x)
{
    p->d_m_per_V = x[BW_D] * pb->scale[BW_D];
    p->alpha = x[BW_ALPHA] * pb->scale[BW_ALPHA];
    p->beta_per_V = x[BW_BETA] * pb->scale[BW_BETA];
    p->gamma_per_V = x[BW_GAMMA] * pb->scale[BW_GAMMA];
    p->n = pb->exponent;
    p->h_scale_m = pb->h_scale_m;
    *offset_m = n_x > BW_OFFSET ? x[BW_OFFSET] * pb->scale[BW_OFFSET] : 0.0;
}

/* y = AF (d u - h) + offset, h from the exact observer, starting at h = 0. */
static void bw_simulate(const bw_problem_t *pb, const bouc_wen_params_t *p, double offset_m, double *y_model)
{
    double h_m = 0.0;
    for (size_t i = 0; i < pb->n; ++i) {
        if (i > 0)
            h_m = bouc_wen_observe(p, h_m, pb->u[i] - pb->u[i - 1]);
        y_model[i] = pb->amplification * (p->d_m_per_V * pb->u[i] - h_m) + offset_m;
    }
}

static double bw_objective(unsigned n_x, const double *x, double *grad, void *data)
{
    (void)grad; /* BOBYQA is derivative-free */
    bw_problem_t *pb = data;
    bouc_wen_params_t p;
    double offset_m;
    bw_params_from(pb, x, &p, &offset_m, (int)n_x);
    bw_simulate(pb, &p, offset_m, pb->y_model);
    double sse = 0.0;
    for (size_t i = 0; i < pb->n; ++i) {
        double e = (pb->y_model[i] - pb->y[i]) / pb->y_scale_m;
        sse += e * e;
    }
    double mse = sse / (double)pb->n;
    pb->evaluations++;
    const identify_options_t *o = pb->options;
    if (o->progress && o->progress_every > 0 && pb->evaluations % o->progress_every == 0)
        o->progress(o->progress_ctx, pb->evaluations, sqrt(mse) * pb->y_scale_m);
    /* Bounded: a model that diverges (beta + gamma <= 0 with n > 1 runs off to infinity
     * within the data) counts as an rms error of 10 ranges, not as HUGE_VAL, which made
     * BOBYQA's quadratic model useless and stopped it within 80 evaluations at an rmse
     * of 3 um (n = 2); bounded, it reaches the truth to 3 nm. */
    return isfinite(mse) ? fmin(mse, 1e2) : 1e2;
}

/* A bounded NLopt minimiser with the tolerances of the options; NULL when out of memory. */
static nlopt_opt make_optimizer(nlopt_algorithm algorithm, unsigned n_x, nlopt_func f, void *data,
                                const double *lower, const double *upper, const identify_options_t *o)
{
    nlopt_opt opt = nlopt_create(algorithm, n_x);
    if (!opt)
        return NULL;
    nlopt_set_min_objective(opt, f, data);
    nlopt_set_lower_bounds(opt, lower);
    nlopt_set_upper_bounds(opt, upper);
    nlopt_set_xtol_rel(opt, o->relative_tolerance);
    nlopt_set_ftol_rel(opt, 1e-15);
    nlopt_set_maxeval(opt, o->max_evaluations);
    return opt;
}

/* Runs and destroys opt (NULL: out of memory), x in/out. */
static nlopt_result run_optimizer(nlopt_opt opt, double *x)
{
    if (!opt)
        return NLOPT_OUT_OF_MEMORY;
    double f_min;
    nlopt_result r = nlopt_optimize(opt, x, &f_min);
    nlopt_destroy(opt);
    return r;
}

/* Success, or stopped by round-off: converged as far as doubles allow. */
static int converged(nlopt_result r)
{
    return r > 0 || r == NLOPT_ROUNDOFF_LIMITED;
}

int identify_bouc_wen(const double *u_V, const double *y_m, size_t n, const identify_bouc_wen_config_t *cfg,
                      bouc_wen_params_t *out, double *offset_m, identify_report_t *rep)
{
    if (!cfg || !out || !rep || !(cfg->amplification > 0.0) || !(cfg->initial.n >= 1.0))
        return IDENTIFY_E_ARGS;
    int err = check_data(u_V, y_m, n, &cfg->options, rep);
    if (err)
        return err;

    double y_min, y_range = range_of(y_m, n, &y_min);
    bw_problem_t pb = {.u = u_V,
                       .y = y_m,
                       .n = n,
                       .amplification = cfg->amplification,
                       .exponent = cfg->initial.n,
                       .y_scale_m = y_range,
                       .options = &cfg->options};
    /* Start values and bounds, physical. d from the mean slope of y over u. */
    double suu = 0.0, suy = 0.0;
    for (size_t i = 0; i < n; ++i) {
        suu += u_V[i] * u_V[i];
        suy += u_V[i] * y_m[i];
    }
    double d0 = cfg->initial.d_m_per_V > 0.0 ? cfg->initial.d_m_per_V : suy / suu / cfg->amplification;
    /* Scale-free for any n: h in units of the hysteresis' own size in the data (half the
     * spread of y / AF - d0 u), where the loop's steady state alpha d = (beta + gamma)
     * |h/h_s|^(n-1) |h| makes beta + gamma ~ alpha d / h_s whatever n: the start values
     * and bounds of n = 1 serve every n. */
    pb.h_scale_m = BOUC_WEN_H_SCALE_DEFAULT_M;
    if (pb.exponent > 1.0) {
        double r_min = HUGE_VAL, r_max = -HUGE_VAL;
        for (size_t i = 0; i < n; ++i) {
            double r = y_m[i] / cfg->amplification - d0 * u_V[i];
            r_min = fmin(r_min, r);
            r_max = fmax(r_max, r);
        }
        if (r_max > r_min)
            pb.h_scale_m = 0.5 * (r_max - r_min);
    }
    double y_abs = fmax(fabs(y_min), fabs(y_min + y_range));
    double start[BW_N_PARAMS] = {d0, cfg->initial.alpha, cfg->initial.beta_per_V, cfg->initial.gamma_per_V,
                                 0.0};
    double lo[BW_N_PARAMS] = {cfg->lower.d_m_per_V, cfg->lower.alpha, cfg->lower.beta_per_V,
                              cfg->lower.gamma_per_V, -y_abs};
    double hi[BW_N_PARAMS] = {cfg->upper.d_m_per_V, cfg->upper.alpha, cfg->upper.beta_per_V,
                              cfg->upper.gamma_per_V, y_abs};
    unsigned n_x = cfg->fit_offset ? BW_N_PARAMS : BW_N_PARAMS - 1;
    double x[BW_N_PARAMS], x_lo[BW_N_PARAMS], x_hi[BW_N_PARAMS];
    for (unsigned i = 0; i < n_x; ++i) {
        if (!(lo[i] <= hi[i]) || !isfinite(lo[i]) || !isfinite(hi[i]))
            return IDENTIFY_E_ARGS;
        /* Scale so every optimizer variable is O(1) near the start. */
        pb.scale[i] = fmax(fabs(start[i]), 1e-3 * (hi[i] - lo[i]));
        if (!(pb.scale[i] > 0.0))
            pb.scale[i] = 1.0;
        x[i] = fmin(fmax(start[i], lo[i]), hi[i]) / pb.scale[i];
        x_lo[i] = lo[i] / pb.scale[i];
        x_hi[i] = hi[i] / pb.scale[i];
    }
    pb.y_model = malloc(n * sizeof *pb.y_model);
    if (!pb.y_model)
        return IDENTIFY_E_NOMEM;
    /* BOBYQA (bounded, derivative-free); a restart from its result guards against an
     * early stop on the trust region of the first run. */
    nlopt_result r = NLOPT_SUCCESS;
    for (int run = 0; run < 2 && converged(r); ++run)
        r = run_optimizer(make_optimizer(NLOPT_LN_BOBYQA, n_x, bw_objective, &pb, x_lo, x_hi, &cfg->options),
                          x);
    if (!converged(r)) {
        free(pb.y_model);
        rep->optimizer_status = r;
        return IDENTIFY_E_OPTIMIZER;
    }
    double offset;
    bw_params_from(&pb, x, out, &offset, (int)n_x);
    bw_simulate(&pb, out, offset, pb.y_model);
    report_errors(rep, pb.y_model, y_m, n);
    free(pb.y_model);
    rep->evaluations = pb.evaluations;
    rep->optimizer_status = r;
    double values[BW_N_PARAMS] = {out->d_m_per_V, out->alpha, out->beta_per_V, out->gamma_per_V, offset};
    static const char *const names[BW_N_PARAMS] = {"d_m_per_V", "alpha", "beta_per_V", "gamma_per_V",
                                                   "offset_m"};
    for (unsigned i = 0; i < n_x; ++i)
        report_param(rep, names[i], values[i], lo[i], hi[i], hi[i] - lo[i]);
    if (offset_m)
        *offset_m = offset;
    /* A fit may land where the loop does not close (beta + gamma <= 0): no model to use. */
    return bouc_wen_params_check(out) == 0 ? IDENTIFY_OK : IDENTIFY_E_UNPHYSICAL;
}

/* ---- PI and MPI ----------------------------------------------------------------- */

void identify_pi_config_default(identify_pi_config_t *cfg)
{
    options_default(&cfg->options);
    cfg->n_play = 10;
    cfg->n_dead_zone = 0;
    cfg->dead_zone_thresholds_given = 0;
    memset(cfg->dead_zone_threshold_m, 0, sizeof cfg->dead_zone_threshold_m);
}

/* In normalised units (u / U, y / Y), so every weight is O(1): plays are positively
 * homogeneous, H_r[u] = U H_{r/U}[u/U], and so are the dead zones. */
typedef struct {
    size_t n;
    int n_play, n_dead_zone;
    const double *plays; /* n x n_play, row-major: play outputs of u / U */
    const double *y;     /* y / Y */
    double dead_zone_threshold[PI_MAX_DEAD_ZONES];
    const identify_options_t *options;
    double y_scale_m;
    int evaluations;
} pi_problem_t;

/* MSE of z = w_s^T S_d[w_h^T H_r[u]] (w_s = [1] when there are no dead zones), and its
 * gradient: dz/dw_s,j = S_dj[v], dz/dw_h,i = (sum_j w_s,j S_dj'[v]) H_ri[u]. */
static double pi_objective(unsigned n_x, const double *x, double *grad, void *data)
{
    pi_problem_t *pb = data;
    const double *w_h = x, *w_s = x + pb->n_play;
    if (grad)
        memset(grad, 0, n_x * sizeof *grad);
    double sse = 0.0;
    for (size_t t = 0; t < pb->n; ++t) {
        const double *row = pb->plays + t * (size_t)pb->n_play;
        double v = 0.0;
        for (int i = 0; i < pb->n_play; ++i)
            v += w_h[i] * row[i];
        double z = v, dz_dv = 1.0;
        if (pb->n_dead_zone > 0) {
            z = dead_zone_sum(pb->n_dead_zone, pb->dead_zone_threshold, w_s, v);
            dz_dv = 0.0;
            for (int j = 0; j < pb->n_dead_zone; ++j)
                dz_dv += (j == 0 || v > pb->dead_zone_threshold[j]) ? w_s[j] : 0.0;
        }
        double e = z - pb->y[t];
        sse += e * e;
        if (grad) {
            for (int i = 0; i < pb->n_play; ++i)
                grad[i] += 2.0 * e * dz_dv * row[i];
            for (int j = 0; j < pb->n_dead_zone; ++j)
                grad[pb->n_play + j] += 2.0 * e * dead_zone(pb->dead_zone_threshold[j], v);
        }
    }
    double inv_n = 1.0 / (double)pb->n;
    if (grad)
        for (unsigned i = 0; i < n_x; ++i)
            grad[i] *= inv_n;
    pb->evaluations++;
    const identify_options_t *o = pb->options;
    if (o->progress && o->progress_every > 0 && pb->evaluations % o->progress_every == 0)
        o->progress(o->progress_ctx, pb->evaluations, sqrt(sse * inv_n) * pb->y_scale_m);
    return sse * inv_n;
}

#define PARTIAL_SUM_MIN 1e-6

/* c_k = 1e-6 - (w_s,0 + .. + w_s,k) <= 0: the dead-zone stage stays invertible. */
static void partial_sum_constraints(unsigned m, double *c, unsigned n_x, const double *x, double *grad,
                                    void *data)
{
    const pi_problem_t *pb = data;
    const double *w_s = x + pb->n_play;
    double sum = 0.0;
    for (unsigned k = 0; k < m; ++k) {
        sum += w_s[k];
        c[k] = PARTIAL_SUM_MIN - sum;
        if (grad)
            for (unsigned i = 0; i < n_x; ++i)
                grad[k * n_x + i] = (i >= (unsigned)pb->n_play && i - (unsigned)pb->n_play <= k) ? -1.0 : 0.0;
    }
}

static nlopt_result pi_minimise(pi_problem_t *pb, double *x, const identify_options_t *o)
{
    unsigned n_x = (unsigned)(pb->n_play + pb->n_dead_zone);
    double lo[IDENTIFY_MAX_PARAMS], hi[IDENTIFY_MAX_PARAMS], tol[PI_MAX_DEAD_ZONES];
    for (unsigned i = 0; i < n_x; ++i) {
        lo[i] = i < (unsigned)pb->n_play ? 0.0 : -HUGE_VAL; /* play weights >= 0 */
        hi[i] = HUGE_VAL;
    }
    nlopt_opt opt = make_optimizer(NLOPT_LD_SLSQP, n_x, pi_objective, pb, lo, hi, o);
    for (int j = 0; j < pb->n_dead_zone; ++j)
        tol[j] = 1e-12;
    if (opt && pb->n_dead_zone > 0)
        nlopt_add_inequality_mconstraint(opt, (unsigned)pb->n_dead_zone, partial_sum_constraints, pb, tol);
    return run_optimizer(opt, x);
}

int identify_pi(const double *u_V, const double *y_m, size_t n, const identify_pi_config_t *cfg,
                pi_config_t *out, identify_report_t *rep)
{
    if (!cfg || !out || !rep || cfg->n_play < 1 || cfg->n_play > PI_MAX_PLAYS || cfg->n_dead_zone < 0 ||
        cfg->n_dead_zone > PI_MAX_DEAD_ZONES)
        return IDENTIFY_E_ARGS;
    for (int j = 0; cfg->dead_zone_thresholds_given && j < cfg->n_dead_zone; ++j) {
        double d = cfg->dead_zone_threshold_m[j];
        if (!isfinite(d) || (j == 0 ? (d > 0.0 || d < 0.0) : !(d > cfg->dead_zone_threshold_m[j - 1])))
            return IDENTIFY_E_ARGS; /* 0 = d_0 < d_1 < ... (seed 001) */
    }
    int err = check_data(u_V, y_m, n, &cfg->options, rep);
    if (err)
        return err;
    double u_scale = range_of(u_V, n, NULL), y_scale = range_of(y_m, n, NULL);
    pi_config_t model;
    pi_config_default(&model);
    model.n_play = cfg->n_play;
    pi_thresholds_equal(cfg->n_play, u_scale, model.play_threshold); /* seed 001 */

    double *plays = malloc(n * (size_t)cfg->n_play * sizeof *plays);
    double *y_norm = malloc(n * sizeof *y_norm);
    double *y_model = malloc(n * sizeof *y_model);
    pi_t *pi = NULL;
    err = IDENTIFY_E_NOMEM;
    if (!plays || !y_norm || !y_model)
        goto done;
    double state[PI_MAX_PLAYS] = {0};
    for (size_t t = 0; t < n; ++t) {
        y_norm[t] = y_m[t] / y_scale;
        for (int i = 0; i < cfg->n_play; ++i) {
            state[i] = play_step(model.play_threshold[i] / u_scale, u_V[t] / u_scale, state[i]);
            plays[t * (size_t)cfg->n_play + (size_t)i] = state[i];
        }
    }
    pi_problem_t pb = {.n = n,
                       .n_play = cfg->n_play,
                       .plays = plays,
                       .y = y_norm,
                       .options = &cfg->options,
                       .y_scale_m = y_scale};
    /* Stage 1, the PI: start with equal weights summing to 1 (unit slope, normalised). */
    double x[IDENTIFY_MAX_PARAMS] = {0};
    for (int i = 0; i < cfg->n_play; ++i)
        x[i] = 1.0 / cfg->n_play;
    nlopt_result r = pi_minimise(&pb, x, &cfg->options);
    /* Stage 2, the MPI: dead-zone thresholds at equal intervals over the range of the
     * PI stage's output (seed 001), starting from w_s = [1, 0, ..] (the PI just fitted). */
    if (converged(r) && cfg->n_dead_zone > 0) {
        double v_max = 0.0;
        for (size_t t = 0; t < n; ++t) {
            double v = 0.0;
            for (int i = 0; i < cfg->n_play; ++i)
                v += x[i] * plays[t * (size_t)cfg->n_play + (size_t)i];
            v_max = fmax(v_max, v);
        }
        pb.n_dead_zone = cfg->n_dead_zone;
        pi_thresholds_equal(cfg->n_dead_zone, v_max, pb.dead_zone_threshold);
        for (int j = 0; cfg->dead_zone_thresholds_given && j < cfg->n_dead_zone; ++j)
            pb.dead_zone_threshold[j] = cfg->dead_zone_threshold_m[j] / y_scale;
        x[cfg->n_play] = 1.0;
        r = pi_minimise(&pb, x, &cfg->options);
    }
    rep->optimizer_status = r;
    rep->evaluations = pb.evaluations;
    err = IDENTIFY_E_OPTIMIZER;
    if (!converged(r))
        goto done;
    /* Back to physical units: w_h = w~ Y / U, d = d~ Y (w_s is dimensionless). */
    for (int i = 0; i < cfg->n_play; ++i)
        model.play_weight[i] = x[i] * y_scale / u_scale;
    model.n_dead_zone = cfg->n_dead_zone;
    for (int j = 0; j < cfg->n_dead_zone; ++j) {
        model.dead_zone_threshold[j] = pb.dead_zone_threshold[j] * y_scale;
        model.dead_zone_weight[j] = x[cfg->n_play + j];
    }
    err = IDENTIFY_E_ARGS;
    pi = pi_create(&model, NULL, 0);
    if (!pi)
        goto done;
    for (size_t t = 0; t < n; ++t)
        y_model[t] = pi_step(pi, u_V[t]);
    report_errors(rep, y_model, y_m, n);
    double w_max = 0.0;
    for (int i = 0; i < cfg->n_play; ++i)
        w_max = fmax(w_max, model.play_weight[i]);
    for (int i = 0; i < cfg->n_play; ++i) {
        char name[24];
        snprintf(name, sizeof name, "w_h[%d]", i);
        report_param(rep, name, model.play_weight[i], 0.0, HUGE_VAL, w_max);
    }
    for (int j = 0; j < cfg->n_dead_zone; ++j) {
        char name[24];
        snprintf(name, sizeof name, "w_s[%d]", j);
        report_param(rep, name, model.dead_zone_weight[j], -HUGE_VAL, HUGE_VAL, 1.0);
    }
    *out = model;
    err = IDENTIFY_OK;
done:
    pi_destroy(pi);
    free(plays);
    free(y_norm);
    free(y_model);
    return err;
}

/* ---- M(p) levels (seed 003) ----------------------------------------------------- */

void identify_memory_pi_config_default(identify_memory_pi_config_t *cfg)
{
    options_default(&cfg->options);
    cfg->n_level = 4; /* seed 003: four play operators on the piezo stepper */
    cfg->settle_samples = 10;
    cfg->joint = 0;
    cfg->skip_samples = 0;
}

/* Solves the symmetric positive definite system a x = b (n x n, row-major; a is
 * overwritten by its Cholesky factor). 0 ok, -1 not positive definite. */
static int cholesky_solve(double *a, double *b, int n)
{
    for (int j = 0; j < n; ++j) {
        double d = a[j * n + j];
        for (int k = 0; k < j; ++k)
            d -= a[j * n + k] * a[j * n + k];
        if (!(d > 0.0))
            return -1;
        a[j * n + j] = sqrt(d);
        for (int i = j + 1; i < n; ++i) {
            double v = a[i * n + j];
            for (int k = 0; k < j; ++k)
                v -= a[i * n + k] * a[j * n + k];
            a[i * n + j] = v / a[j * n + j];
        }
    }
    for (int i = 0; i < n; ++i) { /* L z = b */
        for (int k = 0; k < i; ++k)
            b[i] -= a[i * n + k] * b[k];
        b[i] /= a[i * n + i];
    }
    for (int i = n - 1; i >= 0; --i) { /* L^T x = z */
        for (int k = i + 1; k < n; ++k)
            b[i] -= a[k * n + i] * b[k];
        b[i] /= a[i * n + i];
    }
    return 0;
}

/* The joint fit: normal equations of y = sum_k w_k H_k over the used samples; the
 * levels are the running sums of w. -1: a level is not excited (rep->bad_level). */
static int memory_pi_joint(const double *plays, const double *u_V, const double *y_m, size_t n,
                           const identify_memory_pi_config_t *cfg, memory_pi_config_t *m, identify_report_t *rep)
{
    const int nl = m->n_level;
    double ata[PI_MAX_PLAYS * PI_MAX_PLAYS] = {0}, aty[PI_MAX_PLAYS] = {0};
    size_t steady = 0;
    for (size_t t = 0; t < n; ++t) {
        steady = t > 0 && !(u_V[t] > u_V[t - 1] || u_V[t] < u_V[t - 1]) ? steady + 1 : 0;
        if (t < cfg->skip_samples || steady < (size_t)cfg->settle_samples)
            continue;
        const double *row = plays + t * (size_t)nl;
        for (int i = 0; i < nl; ++i) {
            aty[i] += row[i] * y_m[t];
            for (int j = 0; j <= i; ++j)
                ata[i * nl + j] += row[i] * row[j];
        }
    }
    for (int i = 0; i < nl; ++i) {
        if (!(ata[i * nl + i] > 0.0)) {
            rep->bad_level = i;
            return -1;
        }
        for (int j = 0; j < i; ++j)
            ata[j * nl + i] = ata[i * nl + j];
    }
    if (cholesky_solve(ata, aty, nl) != 0) {
        rep->bad_level = nl - 1;
        return -1;
    }
    double level = 0.0;
    for (int k = 0; k < nl; ++k)
        m->level[k] = level += aty[k];
    return 0;
}

int identify_memory_pi(const double *u_V, const double *y_m, size_t n, const identify_memory_pi_config_t *cfg,
                       memory_pi_config_t *out, identify_report_t *rep)
{
    if (!cfg || !out || !rep || cfg->n_level < 1 || cfg->n_level > PI_MAX_PLAYS || cfg->settle_samples < 0)
        return IDENTIFY_E_ARGS;
    int err = check_data(u_V, y_m, n, &cfg->options, rep);
    if (err)
        return err;
    int n_level = cfg->n_level;
    memory_pi_config_t m = {.n_level = n_level};
    /* A play of threshold r moves again only after a reversal of more than 2 r: the
     * joint fit spreads its levels over half the input's range, where every one of
     * them keeps moving (above it a play is a constant after the first loading). */
    pi_thresholds_equal(n_level, range_of(u_V, n, NULL) * (cfg->joint ? 0.5 : 1.0), m.threshold);

    double *plays = malloc(n * (size_t)n_level * sizeof *plays);
    double *y_model = calloc(n, sizeof *y_model);
    size_t *first_moved = malloc((size_t)n_level * sizeof *first_moved);
    err = IDENTIFY_E_NOMEM;
    if (!plays || !y_model || !first_moved)
        goto done;
    /* Play outputs, and the first sample at which each play has left 0 (from then on
     * its level influences the output). */
    double state[PI_MAX_PLAYS] = {0};
    for (int k = 0; k < n_level; ++k)
        first_moved[k] = n;
    for (size_t t = 0; t < n; ++t)
        for (int k = 0; k < n_level; ++k) {
            state[k] = play_step(m.threshold[k], u_V[t], state[k]);
            plays[t * (size_t)n_level + (size_t)k] = state[k];
            if (first_moved[k] == n && (state[k] > 0.0 || state[k] < 0.0))
                first_moved[k] = t;
        }
    /* Before play k+1 moves, y = sum_{i<k} w_i H_i + (M_k - M_{k-1}) H_k: affine in M_k. */
    double weight_sum = 0.0; /* M_{k-1} */
    err = IDENTIFY_E_NOT_EXCITING;
    if (cfg->joint && memory_pi_joint(plays, u_V, y_m, n, cfg, &m, rep) != 0)
        goto done;
    for (int k = 0; k < n_level && !cfg->joint; ++k) {
        size_t end = k + 1 < n_level ? first_moved[k + 1] : n;
        double sbb = 0.0, sby = 0.0;
        size_t steady = 0;
        for (size_t t = 0; t < end; ++t) {
            steady = t > 0 && !(u_V[t] > u_V[t - 1] || u_V[t] < u_V[t - 1]) ? steady + 1 : 0;
            if (steady < (size_t)cfg->settle_samples)
                continue; /* only settled plateau samples, as when tuning on steps */
            const double *row = plays + t * (size_t)n_level;
            double a = -weight_sum * row[k];
            for (int i = 0; i < k; ++i)
                a += (m.level[i] - (i > 0 ? m.level[i - 1] : 0.0)) * row[i];
            sbb += row[k] * row[k];
            sby += row[k] * (y_m[t] - a);
        }
        if (!(sbb > 0.0)) {
            rep->bad_level = k;
            goto done;
        }
        m.level[k] = sby / sbb;
        weight_sum = m.level[k];
    }
    err = IDENTIFY_E_NOT_INVERTIBLE;
    for (int k = 0; k < n_level; ++k)
        if (!(m.level[k] > 0.0)) {
            rep->bad_level = k;
            goto done;
        }
    for (size_t t = 0; t < n; ++t) {
        double y = 0.0;
        for (int k = 0; k < n_level; ++k)
            y += (m.level[k] - (k > 0 ? m.level[k - 1] : 0.0)) * plays[t * (size_t)n_level + (size_t)k];
        y_model[t] = y;
    }
    const size_t from = cfg->joint && cfg->skip_samples < n ? cfg->skip_samples : 0; /* the fitted samples */
    report_errors(rep, y_model + from, y_m + from, n - from);
    for (int k = 0; k < n_level; ++k) {
        char name[24];
        snprintf(name, sizeof name, "M[%d]", k);
        report_param(rep, name, m.level[k], -HUGE_VAL, HUGE_VAL, 1.0);
    }
    *out = m;
    err = IDENTIFY_OK;
done:
    free(plays);
    free(y_model);
    free(first_moved);
    return err;
}
