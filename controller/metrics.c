#include "metrics.h"

#include <math.h>
#include <string.h>

void metrics_init(metrics_t *m, double sample_period_s)
{
    memset(m, 0, sizeof *m);
    m->sample_period_s = sample_period_s;
    m->min_reference_m = INFINITY;
    m->max_reference_m = -INFINITY;
}

void metrics_add(metrics_t *m, double reference_m, double measured_m)
{
    double e_m = reference_m - measured_m;
    m->n++;
    m->sum_abs_error_m += fabs(e_m);
    m->sum_sq_error_m2 += e_m * e_m;
    m->sum_sq_reference_m2 += reference_m * reference_m;
    m->max_abs_error_m = fmax(m->max_abs_error_m, fabs(e_m));
    m->min_reference_m = fmin(m->min_reference_m, reference_m);
    m->max_reference_m = fmax(m->max_reference_m, reference_m);
}

metrics_result_t metrics_result(const metrics_t *m)
{
    metrics_result_t r;
    memset(&r, 0, sizeof r);
    if (m->n == 0)
        return r;
    r.n = m->n;
    r.iae_m_s = m->sum_abs_error_m * m->sample_period_s;
    r.miae_m_s = r.iae_m_s / (double)m->n;
    r.rmse_m = sqrt(m->sum_sq_error_m2 / (double)m->n);
    r.rrmse_percent = m->sum_sq_reference_m2 > 0.0 ? 100.0 * sqrt(m->sum_sq_error_m2 / m->sum_sq_reference_m2) : 0.0;
    r.max_abs_error_m = m->max_abs_error_m;
    r.range_m = m->max_reference_m - m->min_reference_m;
    if (r.range_m > 0.0) {
        r.rmse_percent_of_range = 100.0 * r.rmse_m / r.range_m;
        r.max_abs_error_percent_of_range = 100.0 * r.max_abs_error_m / r.range_m;
    }
    return r;
}
