/* Amplifier gain and saturation, solver statistics and restart policy, config checks. */
#include "pea_test.h"

#include "plant.h"

/* va' = 2 pi f_a (sat(g u) - va) from va = 0: va(t) = sat(g u) (1 - e^{-2 pi f_a t}). */
static void amplifier_gain_and_saturation(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    c.hysteresis_enabled = false;
    c.amplifier_gain = 20.0;          /* LA75 (seed 000, docs/papers.md) */
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    const double a = 2.0 * M_PI * c.amplifier_bandwidth_Hz;
    for (int k = 1; k <= 20; k++) {
        assert_int_equal(plant_step(p, 5.0), PLANT_OK);                 /* 100 V asked */
        assert_near(plant_state(p)->amplifier_V, 100.0 * (1.0 - exp(-a * k * c.sample_period_s)), 1e-6 * 100.0);
    }
    assert_int_equal(plant_state(p)->clamped_commands, 0);
    for (int k = 1; k <= 20; k++) {
        assert_int_equal(plant_step(p, 10.0), PLANT_OK);                /* 200 V asked: 150 V */
        double expected = 150.0 - 50.0 * exp(-a * k * c.sample_period_s);
        assert_near(plant_state(p)->amplifier_V, expected, 1e-6 * 150.0);
    }
    assert_int_equal(plant_state(p)->clamped_commands, 20);
    assert_near(plant_state(p)->command_V, 7.5, 1e-12);                 /* after clamping */
    plant_destroy(p);
}

static void refuses_non_finite(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    assert_int_equal(plant_step(p, NAN), PLANT_E_INPUT);
    assert_int_equal(plant_step(p, INFINITY), PLANT_E_INPUT);
    assert_int_equal(plant_state(p)->sample_index, 0);
    plant_solver_stats_t s;
    plant_solver_stats(p, &s);
    assert_int_equal(s.samples, 0);
    assert_int_equal(s.steps, 0);
    plant_destroy(p);
}

/* A constant command restarts CVODE once (at its first change) with restart = on_change,
 * at every sample with every_sample; both give the same trajectory within 10 nm on a
 * 165 um step (each is within ~5 nm of the closed form: test_plant_analytic). */
static void restart_policy_and_stats(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    c.mechanics = PLANT_MECHANICS_CVODE; /* the policy of the CVODE reference */
    plant_config_t every = c;
    every.solver_restart = PLANT_RESTART_EVERY_SAMPLE;
    plant_t *p = plant_create(&c, NULL, 0), *q = plant_create(&every, NULL, 0);
    assert_non_null(p);
    assert_non_null(q);
    for (int k = 0; k < 2000; k++) {
        assert_int_equal(plant_step(p, 100.0), PLANT_OK);
        assert_int_equal(plant_step(q, 100.0), PLANT_OK);
        assert_near(plant_state(p)->position_m, plant_state(q)->position_m, 1e-8);
    }
    plant_solver_stats_t s, t;
    plant_solver_stats(p, &s);
    plant_solver_stats(q, &t);
    print_message("on_change: %lld restarts, %lld steps; every_sample: %lld restarts, %lld steps\n",
                  (long long)s.restarts, (long long)s.steps, (long long)t.restarts, (long long)t.steps);
    assert_int_equal(s.restarts, 1);
    assert_int_equal(t.restarts, 2000);
    assert_int_equal(s.samples, 2000);
    /* Held long after the ringing has decayed: without restarts CVODE keeps its order
     * and steps over whole samples (stop time), ~1 step per sample. */
    long before = (long)s.steps;
    for (int k = 0; k < 1000; k++)
        assert_int_equal(plant_step(p, 100.0), PLANT_OK);
    plant_solver_stats(p, &s);
    print_message("then 1000 held samples: %ld steps\n", (long)s.steps - before);
    assert_true(s.steps - before <= 1100);
    assert_int_equal(s.restarts, 1);
    assert_int_equal(s.steps, plant_state(p)->solver_steps);
    assert_true(s.rhs_evals >= s.steps);
    assert_true(s.linear_setups >= 1 && s.jacobian_evals >= 1);
    assert_true(s.last_step_s > 0.0 && s.last_step_s <= c.sample_period_s * (1.0 + 1e-9));
    assert_true(s.last_order >= 1 && s.last_order <= 5);
    assert_true(s.max_steps_in_a_sample >= 1);
    plant_destroy(p);
    plant_destroy(q);
}

static void config_checks(void **state)
{
    (void)state;
    plant_config_t c;
    char why[160];
    plant_config_default(&c);
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_OK);
    c.amplifier_gain = 0.0;
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_E_CONFIG);
    plant_config_default(&c);
    c.max_order = 6;                  /* BDF has 5 */
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_E_CONFIG);
    c.solver_method = PLANT_METHOD_ADAMS;
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_OK);
    plant_config_default(&c);
    c.sensor_bandwidth_Hz = NAN;
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_E_CONFIG);
    why[0] = '\0';
    assert_null(plant_create(&c, why, sizeof why));
    assert_string_equal(why, "[sensor] bandwidth_Hz must be finite");
    plant_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(amplifier_gain_and_saturation),
        cmocka_unit_test(refuses_non_finite),
        cmocka_unit_test(restart_policy_and_stats),
        cmocka_unit_test(config_checks),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
