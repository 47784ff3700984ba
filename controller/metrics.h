/* metrics: tracking indicators of seed 004 (docs/papers.md; Table 5), accumulated sample by sample.
 *
 *   IAE   = sum |e_i| T           [m s]
 *   MIAE  = IAE / N               [m s]
 *   RMSE  = sqrt(mean e_i^2)      [m]
 *   RRMSE = sqrt(sum e^2 / sum r^2) 100 %
 *   max |e|                       [m]
 * and errors as % of the reference range (max r - min r).
 * metrics_add does not allocate. */
#ifndef PEA_METRICS_H
#define PEA_METRICS_H

#include <stdint.h>

typedef struct {
    double sample_period_s;
    int64_t n;
    double sum_abs_error_m;
    double sum_sq_error_m2;
    double sum_sq_reference_m2;
    double max_abs_error_m;
    double min_reference_m;
    double max_reference_m;
} metrics_t;

typedef struct {
    int64_t n;
    double iae_m_s;
    double miae_m_s;
    double rmse_m;
    double rrmse_percent;
    double max_abs_error_m;
    double range_m;
    double rmse_percent_of_range;
    double max_abs_error_percent_of_range;
} metrics_result_t;

void metrics_init(metrics_t *m, double sample_period_s);
void metrics_add(metrics_t *m, double reference_m, double measured_m);
/* Zeros when no sample was added; percent of range is 0 for a zero range. */
metrics_result_t metrics_result(const metrics_t *m);

#endif
