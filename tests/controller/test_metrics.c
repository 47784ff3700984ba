/* Tracking indicators against values computed by hand. */
#include "pea_test.h"

#include "metrics.h"

static void hand_computed_indicators(void **state)
{
    (void)state;
    metrics_t m;
    metrics_init(&m, 0.5);
    /* r: 1, 2, 3, 4 ; y: 1, 1, 4, 4 ; e = r - y: 0, 1, -1, 0
     * sum|e| = 2 -> IAE = 2 * 0.5 = 1, MIAE = 1 / 4 = 0.25
     * sum e^2 = 2 -> RMSE = sqrt(2 / 4) = 0.70710678
     * sum r^2 = 30 -> RRMSE = 100 sqrt(2 / 30) = 25.819889 %
     * max|e| = 1, range = 4 - 1 = 3 */
    const double r[] = {1, 2, 3, 4}, y[] = {1, 1, 4, 4};
    for (int i = 0; i < 4; i++)
        metrics_add(&m, r[i], y[i]);
    metrics_result_t res = metrics_result(&m);
    assert_int_equal(res.n, 4);
    assert_near(res.iae_m_s, 1.0, 1e-12);
    assert_near(res.miae_m_s, 0.25, 1e-12);
    assert_near(res.rmse_m, 0.70710678118654752, 1e-12);
    assert_near(res.rrmse_percent, 25.819888974716112, 1e-9);
    assert_near(res.max_abs_error_m, 1.0, 1e-12);
    assert_near(res.range_m, 3.0, 1e-12);
    assert_near(res.rmse_percent_of_range, 100.0 * 0.70710678118654752 / 3.0, 1e-9);
    assert_near(res.max_abs_error_percent_of_range, 100.0 / 3.0, 1e-9);
}

static void empty_and_flat(void **state)
{
    (void)state;
    metrics_t m;
    metrics_init(&m, 1e-3);
    metrics_result_t res = metrics_result(&m);
    assert_int_equal(res.n, 0);
    assert_near(res.rmse_m, 0.0, 0.0);
    metrics_add(&m, 0.0, 0.5); /* zero reference: no RRMSE, zero range */
    res = metrics_result(&m);
    assert_near(res.rmse_m, 0.5, 1e-15);
    assert_near(res.rrmse_percent, 0.0, 0.0);
    assert_near(res.rmse_percent_of_range, 0.0, 0.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(hand_computed_indicators),
        cmocka_unit_test(empty_and_flat),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
