/* The CVODE plant against closed forms.
 * Hysteresis off, ideal amplifier, step of u0 held: m x'' + b x' + k x = k d u0,
 *   x(t) = d u0 (1 - e^{-z w t} (cos(wd t) + z / sqrt(1 - z^2) sin(wd t))),
 *   w = sqrt(k / m), z = b / (2 sqrt(k m)), wd = w sqrt(1 - z^2). */
#include "pea_test.h"

#include "plant.h"

static void step_response_matches_second_order_solution(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    c.hysteresis_enabled = false;
    c.amplifier_bandwidth_Hz = 0.0;   /* ideal: the stack sees the step itself */
    c.sample_period_s = 5e-6;         /* several samples per 55 us resonance period */
    c.relative_tolerance = 1e-10;
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    const double u0 = 100.0, d = c.bouc_wen.d_m_per_V;
    const double w = sqrt(c.stiffness_N_per_m / c.mass_kg);
    const double z = c.damping_N_s_per_m / (2.0 * sqrt(c.stiffness_N_per_m * c.mass_kg));
    const double wd = w * sqrt(1.0 - z * z);
    double worst = 0.0;
    for (int k = 1; k <= 400; k++) {  /* 2 ms: through the ringing */
        assert_int_equal(plant_step(p, u0), PLANT_OK);
        double t = k * c.sample_period_s;
        double x = d * u0 * (1.0 - exp(-z * w * t) * (cos(wd * t) + z / sqrt(1.0 - z * z) * sin(wd * t)));
        const plant_state_t *st = plant_state(p);
        assert_near(st->t_s, t, 1e-15);
        worst = fmax(worst, fabs(st->stack_m - x) / (d * u0));
        assert_near(st->position_m, c.amplification * st->stack_m, 1e-18);
    }
    assert_true(worst < 1e-6);
    plant_destroy(p);
}

static void amplifier_reaches_dc_gain(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    c.hysteresis_enabled = false;
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    for (int k = 0; k < 200; k++)     /* 20 ms >> 1 / (2 pi 5 kHz) and the ringing */
        assert_int_equal(plant_step(p, 75.0), PLANT_OK);
    const plant_state_t *st = plant_state(p);
    assert_near(st->amplifier_V, 75.0, 1e-6 * 75.0);
    assert_near(st->position_m, c.amplification * c.bouc_wen.d_m_per_V * 75.0, 1e-5 * st->position_m);
    plant_destroy(p);
}

static void open_loop_sine_shows_seed000_loop(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    /* 0-150 V, 1 Hz, two periods; compare rising and falling branch at 75 V in the
     * second period: the loop width there, relative to the full output range. */
    const int n = (int)(2.0 / c.sample_period_s);
    double y_max = 0.0, y_up = NAN, y_down = NAN;
    for (int k = 0; k < n; k++) {
        double t = k * c.sample_period_s;
        double u = 75.0 * (1.0 - cos(2.0 * M_PI * t));
        assert_int_equal(plant_step(p, u), PLANT_OK);
        const plant_state_t *st = plant_state(p);
        y_max = fmax(y_max, st->position_m);
        if (t >= 1.0 && isnan(y_up) && st->amplifier_V >= 75.0)
            y_up = st->position_m;
        if (t >= 1.5 && isnan(y_down) && st->amplifier_V <= 75.0)
            y_down = st->position_m;
    }
    double width_percent = 100.0 * (y_down - y_up) / y_max;
    print_message("peak %.1f um, loop width at 75 V %.2f %% of range\n", y_max * 1e6, width_percent);
    /* Seed 000 (docs/papers.md): ~230 um at 150 V and a hysteresis of about 10 % of the range. */
    assert_true(y_max > 200e-6 && y_max < 240e-6);
    assert_true(width_percent > 5.0 && width_percent < 15.0);
    plant_destroy(p);
}

static void refuses_non_finite_and_clamps(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    plant_t *p = plant_create(&c, NULL, 0);
    assert_int_equal(plant_step(p, NAN), PLANT_E_INPUT);
    assert_int_equal(plant_state(p)->sample_index, 0);  /* nothing integrated */
    assert_int_equal(plant_step(p, 1000.0), PLANT_OK);
    assert_near(plant_state(p)->command_V, 150.0, 0.0);
    assert_int_equal(plant_state(p)->clamped_commands, 1);
    plant_destroy(p);
    c.hysteresis_enabled = true;
    c.amplifier_bandwidth_Hz = 0.0; /* hysteresis needs a continuous amplifier output */
    char why[200];
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_E_CONFIG);
    assert_null(plant_create(&c, why, sizeof why));
    assert_string_equal(why, "[hysteresis] needs a continuous amplifier output: [amplifier] bandwidth_Hz > 0");
}

/* Creep, two first-order elements, on a held step with the mechanics settled: the
 * stack follows its quasi-static position q(t) = d u0 + sum_i g_i u0 (1 - exp(-t/tau_i))
 * through the spring-damper, which for inputs slow against its 18 kHz resonance is
 * x = q - (b / k) q' + O(q''/w^2): the first-order lag of m x'' + b x' + k x = k q. */
static void creep_follows_first_order_elements(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    c.hysteresis_enabled = false;
    c.amplifier_bandwidth_Hz = 0.0;
    c.sample_period_s = 1e-3;
    c.relative_tolerance = 1e-9;
    c.absolute_tolerance_m = 0.0; /* the tolerances from rtol alone: 0.1 nm would be 6e-7 here */
    c.creep_n = c.creep_n_time_constants = 2;
    const double d = c.bouc_wen.d_m_per_V, u0 = 100.0;
    c.creep_gain_m_per_V[0] = 0.03 * d;       /* 3 % of the stroke within ~0.02 s */
    c.creep_time_constant_s[0] = 0.02;
    c.creep_gain_m_per_V[1] = 0.02 * d;       /* 2 % more over ~0.5 s */
    c.creep_time_constant_s[1] = 0.5;
    char why[200];
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_OK);
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    double worst = 0.0;
    for (int k = 1; k <= 1000; k++) {        /* 1 s */
        assert_int_equal(plant_step(p, u0), PLANT_OK);
        double t = k * c.sample_period_s;
        if (t < 0.005)
            continue;
        double q = d * u0, dq = 0.0;
        for (int i = 0; i < 2; i++) {
            double e = exp(-t / c.creep_time_constant_s[i]);
            q += c.creep_gain_m_per_V[i] * u0 * (1.0 - e);
            dq += c.creep_gain_m_per_V[i] * u0 * e / c.creep_time_constant_s[i];
        }
        double x = q - c.damping_N_s_per_m / c.stiffness_N_per_m * dq;
        worst = fmax(worst, fabs(plant_state(p)->stack_m - x) / (d * u0));
    }
    print_message("creep: worst deviation from the closed form %.2e of d u0\n", worst);
    assert_true(worst < 5e-7); /* 1e-5 of the creep itself; CVODE's global error at rtol 1e-9 */
    /* The creep is really there: 5 % over the second, against the plain d u0. */
    assert_true(plant_state(p)->stack_m > 1.04 * d * u0);
    plant_destroy(p);
    c.creep_n_time_constants = 1;
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_E_CONFIG);
    c.creep_n_time_constants = 2;
    c.creep_time_constant_s[1] = 0.0;
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_E_CONFIG);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(step_response_matches_second_order_solution),
        cmocka_unit_test(amplifier_reaches_dc_gain),
        cmocka_unit_test(open_loop_sine_shows_seed000_loop),
        cmocka_unit_test(refuses_non_finite_and_clamps),
        cmocka_unit_test(creep_follows_first_order_elements),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
