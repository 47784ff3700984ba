/* bouc_wen_observe against an independent RK4 integration of the rate form, and the
 * steady loop height against the analytic bound alpha d / (beta + gamma). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h> /* after the headers it needs */

#include "bouc_wen.h"
#include "test_support.h"

static bouc_wen_params_t params_of(const test_bw_t *t)
{
    return (bouc_wen_params_t){
        .d_m_per_V = t->d, .alpha = t->alpha, .beta_per_V = t->beta, .gamma_per_V = t->gamma, .n = t->n,
        .h_scale_m = 1.0}; /* test_bw_rate's h is in metres */
}

/* Random increments of either sign, large enough that h changes sign inside many of
 * them: the exact n = 1 solution must match a fine RK4 to 5e-9 of the bound. (RK4 drops
 * to second order across the kink of |h| at h = 0: with 4000 substeps it is good to
 * ~1e-9; its error falls 16x per 4x substeps towards the exact value.) */
static void test_exact_n1_matches_rk4(void **state)
{
    (void)state;
    bouc_wen_params_t p = params_of(&test_bw_seed000);
    double bound_m =
        test_bw_seed000.alpha * test_bw_seed000.d / (test_bw_seed000.beta + test_bw_seed000.gamma);
    uint64_t s = 42;
    double h_exact = 0.0, h_rk4 = 0.0;
    int sign_changes = 0;
    for (int i = 0; i < 400; ++i) {
        double du = (test_uniform(&s) - 0.5) * 120.0;
        double before = h_exact;
        h_exact = bouc_wen_observe(&p, h_exact, du);
        h_rk4 = test_bw_rk4(&test_bw_seed000, h_rk4, du, 4000);
        sign_changes += (before > 0.0) != (h_exact > 0.0);
        assert_true(fabs(h_exact - h_rk4) < 5e-9 * bound_m);
    }
    assert_true(sign_changes > 20); /* the split at h = 0 was exercised */
}

/* gamma > beta (a softening loop) takes the other branches of the exact solution. */
static void test_exact_n1_gamma_above_beta(void **state)
{
    (void)state;
    test_bw_t t = {.d = 2e-7, .alpha = 0.3, .beta = 0.004, .gamma = 0.010, .n = 1.0};
    bouc_wen_params_t p = params_of(&t);
    uint64_t s = 7;
    double h_exact = 0.0, h_rk4 = 0.0;
    for (int i = 0; i < 200; ++i) {
        double du = (test_uniform(&s) - 0.5) * 100.0;
        h_exact = bouc_wen_observe(&p, h_exact, du);
        h_rk4 = test_bw_rk4(&t, h_rk4, du, 4000);
        assert_true(fabs(h_exact - h_rk4) < 5e-9 * t.alpha * t.d / (t.beta + t.gamma));
    }
}

/* n = 2 uses substeps: within 1e-6 of the bound of a fine RK4. */
static void test_substeps_n2_match_rk4(void **state)
{
    (void)state;
    /* beta, gamma in 1/(V m) here so that |h|^2 terms are comparable to seed 000's. */
    test_bw_t t = {.d = 1.4e-7, .alpha = 0.25, .beta = 0.015 / 2e-6, .gamma = 0.005 / 2e-6, .n = 2.0};
    bouc_wen_params_t p = params_of(&t);
    double bound_m = sqrt(t.alpha * t.d / (t.beta + t.gamma));
    uint64_t s = 11;
    double h_obs = 0.0, h_rk4 = 0.0;
    for (int i = 0; i < 200; ++i) {
        double du = (test_uniform(&s) - 0.5) * 60.0;
        h_obs = bouc_wen_observe(&p, h_obs, du);
        h_rk4 = test_bw_rk4(&t, h_rk4, du, 4000);
        assert_true(fabs(h_obs - h_rk4) < 1e-6 * bound_m);
    }
}

/* Seed 000 (docs/papers.md) parameters, cycling 0 <-> 2000 V: far beyond (beta + gamma)^-1 = 51 V, so the
 * steady loop spans h from -bound to +bound with bound = alpha d / (beta + gamma)
 * = 0.2220 * 1.4310e-7 / 0.0195 = 1.62912e-6 m, computed here from Table 1. */
static void test_steady_loop_height_is_the_bound(void **state)
{
    (void)state;
    bouc_wen_params_t p = params_of(&test_bw_seed000);
    const double bound_m = 0.2220 * 1.4310e-7 / (0.0150 + 0.0045);
    double h = 0.0, h_max = -1.0, h_min = 1.0;
    for (int cycle = 0; cycle < 5; ++cycle)
        for (int k = 0; k < 2000; ++k) {
            double du = (k < 1000 ? 1.0 : -1.0) * 2.0; /* 2 V steps up to 2000 V and back */
            h = bouc_wen_observe(&p, h, du);
            if (cycle == 4) {
                h_max = fmax(h_max, h);
                h_min = fmin(h_min, h);
            }
        }
    assert_true(fabs((h_max - h_min) - 2.0 * bound_m) < 1e-9 * bound_m);
    assert_true(fabs(h_max - bound_m) < 1e-9 * bound_m);
    /* And the library's own bound function agrees with the hand value. */
    assert_true(fabs(bouc_wen_h_bound_m(&p) - bound_m) < 1e-15 * bound_m);
}

/* For 0-150 V (the real range) the loop stays inside the bound and, on the first
 * loading, follows h = bound (1 - exp(-(beta + gamma) u)) (the n = 1 solution from
 * h = 0, solved by hand). */
static void test_first_loading_closed_form(void **state)
{
    (void)state;
    bouc_wen_params_t p = params_of(&test_bw_seed000);
    const double bound_m = 0.2220 * 1.4310e-7 / 0.0195;
    double h = 0.0;
    for (int k = 1; k <= 150; ++k) {
        h = bouc_wen_observe(&p, h, 1.0);
        double expected = bound_m * (1.0 - exp(-0.0195 * k));
        assert_true(fabs(h - expected) < 1e-12 * bound_m);
    }
    assert_true(h < bound_m);
}

static void test_zero_increment_keeps_state(void **state)
{
    (void)state;
    bouc_wen_params_t p = params_of(&test_bw_seed000);
    assert_true(fabs(bouc_wen_observe(&p, 1.234e-7, 0.0) - 1.234e-7) <= 0.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_exact_n1_matches_rk4),
        cmocka_unit_test(test_exact_n1_gamma_above_beta),
        cmocka_unit_test(test_substeps_n2_match_rk4),
        cmocka_unit_test(test_steady_loop_height_is_the_bound),
        cmocka_unit_test(test_first_loading_closed_form),
        cmocka_unit_test(test_zero_increment_keeps_state),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
