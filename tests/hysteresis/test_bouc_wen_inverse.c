/* Inverse Bouc-Wen feedforward (seed 000, docs/papers.md) through an independently integrated
 * Bouc-Wen model: a 1 Hz full-range reference is followed to rounding (10 fm). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h> /* after the headers it needs */

#include "bouc_wen_inverse.h"
#include "test_support.h"

#define AF 10.7 /* seed 000: 230 um / (d * 150 V) */

static bouc_wen_inverse_t *make_ff(double min_V, double max_V)
{
    bouc_wen_inverse_config_t cfg;
    bouc_wen_inverse_config_default(&cfg);
    cfg.model = (bouc_wen_params_t){.d_m_per_V = test_bw_seed000.d,
                                    .alpha = test_bw_seed000.alpha,
                                    .beta_per_V = test_bw_seed000.beta,
                                    .gamma_per_V = test_bw_seed000.gamma,
                                    .n = 1.0};
    cfg.amplification = AF;
    cfg.min_V = min_V;
    cfg.max_V = max_V;
    char why[200] = "";
    bouc_wen_inverse_t *ff = bouc_wen_inverse_create(&cfg, why, sizeof why);
    assert_string_equal(why, "");
    assert_non_null(ff);
    return ff;
}

/* Reference 0 -> 210 um -> 0 at 1 Hz (the seed-000 actuator reaches ~213 um at 150 V
 * on its first loading), sampled at 10 kHz for 3 s. The model y = AF (d u - h) is
 * integrated by RK4 in the test (8 substeps per sample, u linear in between). */
static void test_tracks_1hz_full_range(void **state)
{
    (void)state;
    bouc_wen_inverse_t *ff = make_ff(-HUGE_VAL, HUGE_VAL);
    const double range_m = 210e-6, fs_Hz = 10000.0;
    double u_prev = 0.0, h = 0.0, max_err = 0.0, u_max = 0.0;
    for (int k = 0; k < 30000; ++k) {
        double t = k / fs_Hz;
        double y_d = 0.5 * range_m * (1.0 - cos(2.0 * M_PI * 1.0 * t));
        double u;
        assert_int_equal(bouc_wen_inverse_step(ff, y_d, &u), 0);
        h = test_bw_rk4(&test_bw_seed000, h, u - u_prev, 8);
        u_prev = u;
        double y = AF * (test_bw_seed000.d * u - h);
        if (t >= 1.0) /* steady: after the first (virgin) period */
            max_err = fmax(max_err, fabs(y - y_d));
        u_max = fmax(u_max, u);
    }
    print_message("max error %.3g um = %.2g %% of range, u_max %.2f V\n", max_err * 1e6,
                  100.0 * max_err / range_m, u_max);
    assert_true(max_err < 1e-14); /* measured 1.1e-15 m: a one-sample lag is ~66 nm */
    assert_true(u_max > 140.0 && u_max <= 150.0); /* it really used the full 0-150 V range */
    bouc_wen_inverse_counters_t c;
    bouc_wen_inverse_counters(ff, &c);
    assert_int_equal(c.steps, 30000);
    assert_int_equal(c.not_converged, 0);
    assert_int_equal(c.clamped, 0);
    bouc_wen_inverse_destroy(ff);
}

/* Without hysteresis compensation (u = y_d / (AF d)) the same reference misses by
 * several percent: the test above would fail for a feedforward that ignores h. */
static void test_uncompensated_misses(void **state)
{
    (void)state;
    const double range_m = 210e-6;
    double u_prev = 0.0, h = 0.0, max_err = 0.0;
    for (int k = 0; k < 20000; ++k) {
        double y_d = 0.5 * range_m * (1.0 - cos(2.0 * M_PI * k / 10000.0));
        double u = y_d / (AF * test_bw_seed000.d);
        h = test_bw_rk4(&test_bw_seed000, h, u - u_prev, 8);
        u_prev = u;
        max_err = fmax(max_err, fabs(AF * (test_bw_seed000.d * u - h) - y_d));
    }
    assert_true(max_err > 2e-2 * range_m);
}

static void test_clamps_and_refuses_nan(void **state)
{
    (void)state;
    bouc_wen_inverse_t *ff = make_ff(0.0, 150.0);
    double u = -1.0;
    assert_int_equal(bouc_wen_inverse_step(ff, 400e-6, &u), 0); /* beyond reach */
    assert_true(fabs(u - 150.0) <= 0.0);
    assert_int_equal(bouc_wen_inverse_step(ff, NAN, &u), BOUC_WEN_INVERSE_E_INPUT);
    assert_true(fabs(u - 150.0) <= 0.0);
    bouc_wen_inverse_counters_t c;
    bouc_wen_inverse_counters(ff, &c);
    assert_int_equal(c.clamped, 1);
    /* The observer followed the applied 150 V: h is the first-loading value there. */
    double bound = test_bw_seed000.alpha * test_bw_seed000.d / (test_bw_seed000.beta + test_bw_seed000.gamma);
    assert_true(fabs(bouc_wen_inverse_h_m(ff) - bound * (1.0 - exp(-0.0195 * 150.0))) < 1e-12 * bound);
    bouc_wen_inverse_destroy(ff);
}

/* A reset run gives exactly the outputs of a fresh instance. */
static void test_reset_equals_fresh(void **state)
{
    (void)state;
    bouc_wen_inverse_t *used = make_ff(0.0, 150.0), *fresh = make_ff(0.0, 150.0);
    double u;
    for (int k = 0; k < 500; k++)
        bouc_wen_inverse_step(used, 100e-6 * sin(0.01 * k) + 100e-6, &u);
    bouc_wen_inverse_reset(used);
    for (int k = 0; k < 500; k++) {
        double u_used, u_fresh;
        double y_d = 100e-6 * (1.0 - cos(0.02 * k));
        bouc_wen_inverse_step(used, y_d, &u_used);
        bouc_wen_inverse_step(fresh, y_d, &u_fresh);
        assert_true(fabs(u_used - u_fresh) < 1e-15);
    }
    bouc_wen_inverse_destroy(used);
    bouc_wen_inverse_destroy(fresh);
}

static void test_rejects_bad_config(void **state)
{
    (void)state;
    bouc_wen_inverse_config_t cfg;
    bouc_wen_inverse_config_default(&cfg);
    cfg.amplification = 0.0;
    char why[300];
    assert_null(bouc_wen_inverse_create(&cfg, why, sizeof why));
    assert_string_equal(why, "bouc-wen inverse: need amplification > 0 (0), u0_V (0) and h0_m (0) finite, "
                             "min_V < max_V (-inf, inf), max_iterations >= 1 (100), tolerance_V > 0 (1e-12)");
    cfg.amplification = 1.0;
    cfg.model.alpha = -0.1;
    assert_null(bouc_wen_inverse_create(&cfg, why, sizeof why));
    assert_string_equal(why, "bouc-wen inverse: alpha = -0.1 must be >= 0 (alpha < 0 turns the loop inside out)");
    bouc_wen_inverse_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_tracks_1hz_full_range),
        cmocka_unit_test(test_uncompensated_misses),
        cmocka_unit_test(test_clamps_and_refuses_nan),
        cmocka_unit_test(test_reset_equals_fresh),
        cmocka_unit_test(test_rejects_bad_config),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
