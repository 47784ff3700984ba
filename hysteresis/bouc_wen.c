#include "bouc_wen.h"

#include <math.h>
#include <stdio.h>
#include <stdbool.h>

void bouc_wen_params_apa230l(bouc_wen_params_t *p)
{
    /* Seed 000 (docs/papers.md), Table 1: identified Bouc-Wen parameters of the APA230L. */
    p->d_m_per_V = 1.4310e-7;
    p->alpha = 0.2220;
    p->beta_per_V = 0.0150;
    p->gamma_per_V = 0.0045;
    p->n = 1.0;
    p->h_scale_m = BOUC_WEN_H_SCALE_DEFAULT_M;
}

const char *bouc_wen_params_why(const bouc_wen_params_t *p, char *buf, size_t buf_bytes)
{
    if (!(isfinite(p->d_m_per_V) && p->d_m_per_V > 0.0 && isfinite(p->alpha) &&
          isfinite(p->beta_per_V) && isfinite(p->gamma_per_V) && isfinite(p->n) && p->n >= 1.0))
        return snprintf(buf, buf_bytes, "d_m_per_V, alpha, beta_per_V, gamma_per_V, n: need finite values, "
                        "d_m_per_V > 0, n >= 1"), buf;
    if (p->n > 1.0 && !(isfinite(p->h_scale_m) && p->h_scale_m > 0.0))
        return snprintf(buf, buf_bytes, "h_scale_m = %g must be > 0 for n = %g (h is scaled by it in the |h|^(n-1) "
                        "terms)", p->h_scale_m, p->n), buf;
    if (!(p->alpha >= 0.0))
        return snprintf(buf, buf_bytes, "alpha = %g must be >= 0 (alpha < 0 turns the loop inside out)", p->alpha),
               buf;
    if (!(p->beta_per_V + p->gamma_per_V > 0.0))
        return snprintf(buf, buf_bytes, "beta_per_V + gamma_per_V = %g must be > 0: otherwise h grows without "
                        "bound on a monotone input and the loop never closes%s",
                        p->beta_per_V + p->gamma_per_V,
                        p->beta_per_V + p->gamma_per_V < 0.0 ? " (it folds back)" : ""), buf;
    return NULL;
}

int bouc_wen_params_check(const bouc_wen_params_t *p)
{
    char why[8];
    return bouc_wen_params_why(p, why, sizeof why) ? -1 : 0;
}

/* |h/h_s|^(n-1), written so n = 1 costs nothing and 0^0 = 1. */
static double abs_pow_n_minus_1(const bouc_wen_params_t *p, double h_m)
{
    return p->n > 1.0 ? pow(fabs(h_m) / p->h_scale_m, p->n - 1.0) : 1.0; /* checked at create */
}

double bouc_wen_rate(const bouc_wen_params_t *p, double du_V_per_s, double h_m)
{
    double hn1 = abs_pow_n_minus_1(p, h_m);
    return p->alpha * p->d_m_per_V * du_V_per_s
         - p->beta_per_V * fabs(du_V_per_s) * hn1 * h_m
         - p->gamma_per_V * du_V_per_s * hn1 * fabs(h_m);
}

void bouc_wen_partials(const bouc_wen_params_t *p, double du_V_per_s, double h_m,
                       double *dhdot_ddu, double *dhdot_dh)
{
    double hn1 = abs_pow_n_minus_1(p, h_m);
    double sgn_du = (du_V_per_s > 0.0) - (du_V_per_s < 0.0);
    double sgn_h = (h_m > 0.0) - (h_m < 0.0);
    *dhdot_ddu = p->alpha * p->d_m_per_V - p->beta_per_V * sgn_du * hn1 * h_m
               - p->gamma_per_V * hn1 * fabs(h_m);
    /* d/dh of |h/h_s|^(n-1) h is n |h/h_s|^(n-1); of |h/h_s|^(n-1) |h| it is that times sgn(h). */
    *dhdot_dh = -p->n * hn1 * (p->beta_per_V * fabs(du_V_per_s) + p->gamma_per_V * du_V_per_s * sgn_h);
}

double bouc_wen_h_bound_m(const bouc_wen_params_t *p)
{
    double n1_bound_m = p->alpha * p->d_m_per_V / (p->beta_per_V + p->gamma_per_V);
    if (!(p->n > 1.0))
        return n1_bound_m;
    /* alpha d = (beta + gamma) |h/h_s|^(n-1) |h| where dh/du = 0. */
    return pow(fabs(n1_bound_m) * pow(p->h_scale_m, p->n - 1.0), 1.0 / p->n);
}

/* (1 - exp(-k s)) / k, continuous at k = 0 (where it is s). */
static double relax_factor(double k_per_V, double s_V)
{
    double ks = k_per_V * s_V;
    return fabs(ks) < 1e-300 ? s_V : -expm1(-ks) / k_per_V;
}

/* n = 1, input increasing by s_V > 0: dh/du = A - k h on each side of h = 0, with
 * k = beta + gamma sgn(h). Each side is solved exactly,
 *   h(s) = h0 + (A - k h0) (1 - exp(-k s)) / k,
 * and when h heads for zero the input increment where it gets there is found first,
 * so at most two pieces are joined (from h = 0 the rate A moves h away from zero). */
static double observe_increasing_n1(double a_m_per_V, double beta_per_V, double gamma_per_V,
                                    double h_m, double s_V)
{
    for (int piece = 0; piece < 2; ++piece) {
        double side = h_m > 0.0 ? 1.0 : h_m < 0.0 ? -1.0 : (a_m_per_V >= 0.0 ? 1.0 : -1.0);
        double k_per_V = beta_per_V + side * gamma_per_V;
        double slope = a_m_per_V - k_per_V * h_m; /* dh/du at the start of the piece */
        bool heads_for_zero = (h_m > 0.0 || h_m < 0.0) && slope * side < 0.0;
        if (heads_for_zero) {
            double f_zero = -h_m / slope; /* relax_factor value at which h = 0 */
            if (k_per_V * f_zero < 1.0) {
                double s_zero_V = fabs(k_per_V * f_zero) < 1e-300 ? f_zero
                                                                : -log1p(-k_per_V * f_zero) / k_per_V;
                if (s_zero_V < s_V) {
                    h_m = 0.0;
                    s_V -= s_zero_V;
                    continue;
                }
            }
        }
        return h_m + slope * relax_factor(k_per_V, s_V);
    }
    return h_m;
}

/* n > 1: RK4 in the path parameter s in [0, 1] along the increment, dh/ds is
 * bouc_wen_rate with u' = du (the rate form is homogeneous of degree 1 in u'). */
static double observe_substeps(const bouc_wen_params_t *p, double h_m, double du_V)
{
    /* Local decay rate of the exponent terms, at the larger of |h| and the bound
     * (alpha d h_s^(n-1) / (beta + gamma))^(1/n) that |h| approaches. */
    double bound_m = pow(fabs(p->alpha * p->d_m_per_V) * pow(p->h_scale_m, p->n - 1.0) /
                         fmax(p->beta_per_V + p->gamma_per_V, 1e-300), 1.0 / p->n);
    double rate_per_V = p->n * (fabs(p->beta_per_V) + fabs(p->gamma_per_V)) *
                        pow(fmax(fabs(h_m), bound_m) / p->h_scale_m, p->n - 1.0);
    double steps = fmin(ceil(rate_per_V * fabs(du_V) / 0.05), (double)BOUC_WEN_MAX_SUBSTEPS);
    int n_steps = steps > 1.0 ? (int)steps : 1;
    double ds = 1.0 / n_steps;
    for (int i = 0; i < n_steps; ++i) {
        double k1 = bouc_wen_rate(p, du_V, h_m);
        double k2 = bouc_wen_rate(p, du_V, h_m + 0.5 * ds * k1);
        double k3 = bouc_wen_rate(p, du_V, h_m + 0.5 * ds * k2);
        double k4 = bouc_wen_rate(p, du_V, h_m + ds * k3);
        h_m += ds / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    return h_m;
}

double bouc_wen_observe(const bouc_wen_params_t *p, double h_m, double du_V)
{
    if (!(du_V > 0.0 || du_V < 0.0))
        return h_m;
    if (p->n > 1.0)
        return observe_substeps(p, h_m, du_V);
    double a_m_per_V = p->alpha * p->d_m_per_V;
    if (du_V > 0.0)
        return observe_increasing_n1(a_m_per_V, p->beta_per_V, p->gamma_per_V, h_m, du_V);
    /* A decreasing input is the increasing case mirrored: with v = -u and g = -h the
     * equation dg/dv = A - beta g - gamma |g| is the same as for du > 0. */
    return -observe_increasing_n1(a_m_per_V, p->beta_per_V, p->gamma_per_V, -h_m, -du_V);
}
