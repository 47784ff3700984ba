/* Independent reference computations shared by the hysteresis tests: they do not call
 * the code under test. Header-only (static functions), test code only. */
#ifndef PEA_TEST_HYSTERESIS_SUPPORT_H
#define PEA_TEST_HYSTERESIS_SUPPORT_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

/* xorshift64*: reproducible uniform numbers in [0, 1). */
static inline double test_uniform(uint64_t *s)
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return (double)((*s * 0x2545F4914F6CDD1Dull) >> 11) * (1.0 / 9007199254740992.0);
}

/* Standard normal (Box-Muller). */
static inline double test_normal(uint64_t *s)
{
    double a = test_uniform(s), b = test_uniform(s);
    return sqrt(-2.0 * log(1.0 - a)) * cos(2.0 * M_PI * b);
}

/* A piecewise-linear input between random turning points in [lo, hi], 5..60 samples
 * per segment: reversals everywhere inside the range. Starts at lo. */
static inline void test_random_reversals(double *x, size_t n, double lo, double hi, uint64_t *s)
{
    double from = lo, to = lo;
    size_t left = 0, len = 1;
    for (size_t i = 0; i < n; ++i) {
        if (left == 0) {
            from = to;
            to = lo + (hi - lo) * test_uniform(s);
            len = left = 5 + (size_t)(55.0 * test_uniform(s));
        }
        --left;
        x[i] = from + (to - from) * (double)(len - left) / (double)len;
    }
    x[0] = lo;
}

/* The Bouc-Wen rate of seed 000 (docs/papers.md) with exponent n, written out again here:
 * h' = alpha d u' - beta |u'| |h|^(n-1) h - gamma u' |h|^n. */
typedef struct {
    double d, alpha, beta, gamma, n;
} test_bw_t;

static inline double test_bw_rate(const test_bw_t *p, double du, double h)
{
    double a = fabs(h);
    return p->alpha * p->d * du - p->beta * fabs(du) * pow(a, p->n - 1.0) * h - p->gamma * du * pow(a, p->n);
}

/* h after the input moves linearly by du, by classical RK4 with `steps` substeps in
 * time (u' = du per unit time). */
static inline double test_bw_rk4(const test_bw_t *p, double h, double du, int steps)
{
    double dt = 1.0 / steps;
    for (int i = 0; i < steps; ++i) {
        double k1 = test_bw_rate(p, du, h);
        double k2 = test_bw_rate(p, du, h + 0.5 * dt * k1);
        double k3 = test_bw_rate(p, du, h + 0.5 * dt * k2);
        double k4 = test_bw_rate(p, du, h + dt * k3);
        h += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    return h;
}

/* Seed 000, Table 1 (docs/models.md), typed in again so tests do not depend on the preset
 * function under test. */
static const test_bw_t test_bw_seed000 = {
    .d = 1.4310e-7, .alpha = 0.2220, .beta = 0.0150, .gamma = 0.0045, .n = 1.0};

#endif
