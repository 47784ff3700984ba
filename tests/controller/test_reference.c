/* References against their closed forms at chosen instants. */
#include "pea_test.h"

#include "reference.h"

static void sine_starts_at_min_at_rest(void **state)
{
    (void)state;
    reference_config_t c;
    reference_config_default(&c); /* 20..220 um, 1 Hz */
    double r, dr;
    reference_eval(&c, 0.0, &r, &dr);
    assert_near(r, 20e-6, 1e-18);
    assert_near(dr, 0.0, 1e-18);
    reference_eval(&c, 0.5, &r, &dr);  /* half period: the top */
    assert_near(r, 220e-6, 1e-15);
    reference_eval(&c, 0.25, &r, &dr); /* quarter: middle, fastest: 100e-6 * 2 pi */
    assert_near(r, 120e-6, 1e-15);
    assert_near(dr, 100e-6 * 2.0 * M_PI, 1e-12);
}

static void triangle_and_step(void **state)
{
    (void)state;
    reference_config_t c = {.kind = REFERENCE_TRIANGLE, .min_m = 1.4e-6, .max_m = 38e-6, .frequency_Hz = 0.1};
    double r, dr;
    reference_eval(&c, 2.5, &r, &dr);  /* a quarter of 10 s: halfway up */
    assert_near(r, 1.4e-6 + 0.5 * 36.6e-6, 1e-15);
    assert_near(dr, 2.0 * 36.6e-6 * 0.1, 1e-15);
    reference_eval(&c, 7.5, &r, &dr);  /* three quarters: halfway down */
    assert_near(r, 1.4e-6 + 0.5 * 36.6e-6, 1e-15);
    assert_true(dr < 0.0);
    reference_config_t s = {.kind = REFERENCE_STEP, .min_m = 15e-6, .max_m = 30e-6, .step_time_s = 1.0};
    reference_eval(&s, 0.999, &r, &dr);
    assert_near(r, 15e-6, 0.0);
    reference_eval(&s, 1.0, &r, &dr);
    assert_near(r, 30e-6, 0.0);
    assert_int_equal(reference_config_check(&s), 0);
    c.frequency_Hz = 0.0;
    assert_int_equal(reference_config_check(&c), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(sine_starts_at_min_at_rest),
        cmocka_unit_test(triangle_and_step),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
