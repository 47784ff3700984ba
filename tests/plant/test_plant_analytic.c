/* The CVODE plant with hysteresis off against the closed forms of closed_form.h:
 * steps and ZOH sines, ideal and first-order amplifier, first-order sensor, and the
 * accuracy the default solver settings reach. */
#include "pea_test.h"

#include <stdlib.h>

#include "closed_form.h"
#include "plant.h"

/* Tolerances for the 1e-6 comparisons: tight, because the point is the model
 * equations and the handling of the input jumps, not the default accuracy (that has
 * its own test below). */
static void linear_config(plant_config_t *c, double amplifier_Hz)
{
    plant_config_default(c);
    c->hysteresis_enabled = false;
    c->amplifier_bandwidth_Hz = amplifier_Hz;
    c->relative_tolerance = 1e-10;
    c->absolute_tolerance_m = 1e-14;
}

static closed_form_t form_of(const plant_config_t *c, double pole_Hz)
{
    return closed_form(c->mass_kg, c->damping_N_s_per_m, c->stiffness_N_per_m, 2.0 * M_PI * pole_Hz);
}

/* Runs u[0..n-1] with the given mechanics; max |x - closed form| / scale (m of x). */
static double worst_relative_error_of(const plant_config_t *c, const closed_form_t *f, const double *u, int n,
                                      double scale_m, bool sensor)
{
    plant_t *p = plant_create(c, NULL, 0);
    assert_non_null(p);
    double worst = 0.0;
    const double dg = c->bouc_wen.d_m_per_V * c->amplifier_gain;
    for (int k = 1; k <= n; k++) {
        assert_int_equal(plant_step(p, u[k - 1]), PLANT_OK);
        const plant_state_t *st = plant_state(p);
        assert_near(st->t_s, k * c->sample_period_s, 1e-15);
        double expected = dg * closed_form_zoh(f, u, k, c->sample_period_s);
        double got = sensor ? st->sensor_filtered_m / c->amplification : st->stack_m;
        worst = fmax(worst, fabs(got - expected) / scale_m);
    }
    plant_destroy(p);
    return worst;
}

/* The same in both mechanics (exact and the CVODE reference); the larger error. */
static double worst_relative_error(const plant_config_t *c, const closed_form_t *f, const double *u, int n,
                                   double scale_m, bool sensor)
{
    plant_config_t e = *c, v = *c;
    e.mechanics = PLANT_MECHANICS_EXACT;
    v.mechanics = PLANT_MECHANICS_CVODE;
    double we = worst_relative_error_of(&e, f, u, n, scale_m, sensor);
    double wv = worst_relative_error_of(&v, f, u, n, scale_m, sensor);
    print_message("  exact %.3g, cvode %.3g\n", we, wv);
    return fmax(we, wv);
}

static void closed_forms_are_consistent(void **state)
{
    (void)state;
    plant_config_t c;
    linear_config(&c, 5000.0);
    closed_form_t f = form_of(&c, c.amplifier_bandwidth_Hz);
    assert_true(closed_form_check(&f) < 1e-12);
    assert_near(closed_form_step(&f, 0.0), 0.0, 1e-12);
    assert_near(closed_form_step(&f, 1.0), 1.0, 1e-12);      /* static gain 1 */
    closed_form_t f2 = form_of(&c, 0.0);
    assert_near(closed_form_step(&f2, 0.0), 0.0, 1e-15);
    /* The seed 000 (docs/papers.md) resonance: ~18 kHz, damping ratio ~0.04 (docs/models.md). */
    assert_true(f.w / (2.0 * M_PI) > 18.0e3 && f.w / (2.0 * M_PI) < 18.6e3);
    assert_true(f.z > 0.035 && f.z < 0.045);
}

static void step_matches_second_order_ideal_amplifier(void **state)
{
    (void)state;
    plant_config_t c;
    linear_config(&c, 0.0);
    closed_form_t f = form_of(&c, 0.0);
    enum { N = 100 };                 /* 10 ms at 10 kHz: through the ringing */
    double u[N];
    for (int k = 0; k < N; k++)
        u[k] = 100.0;
    double e = worst_relative_error(&c, &f, u, N, c.bouc_wen.d_m_per_V * 100.0, false);
    print_message("ideal amplifier, 100 V step: worst relative error %.3g\n", e);
    assert_true(e < 1e-6);
}

static void zoh_sine_matches_second_order_ideal_amplifier(void **state)
{
    (void)state;
    plant_config_t c;
    linear_config(&c, 0.0);
    closed_form_t f = form_of(&c, 0.0);
    enum { N = 500 };                 /* 50 ms of a 100 Hz, 0-150 V sine: 5 periods */
    double u[N];
    for (int k = 0; k < N; k++)
        u[k] = 75.0 * (1.0 - cos(2.0 * M_PI * 100.0 * k * c.sample_period_s));
    double e = worst_relative_error(&c, &f, u, N, c.bouc_wen.d_m_per_V * 150.0, false);
    print_message("ideal amplifier, 100 Hz ZOH sine: worst error %.3g of the range\n", e);
    assert_true(e < 1e-6);
}

static void step_matches_third_order_first_order_amplifier(void **state)
{
    (void)state;
    plant_config_t c;
    linear_config(&c, 5000.0);
    closed_form_t f = form_of(&c, c.amplifier_bandwidth_Hz);
    enum { N = 100 };
    double u[N];
    for (int k = 0; k < N; k++)
        u[k] = 100.0;
    double e = worst_relative_error(&c, &f, u, N, c.bouc_wen.d_m_per_V * 100.0, false);
    print_message("5 kHz amplifier, 100 V step: worst relative error %.3g\n", e);
    assert_true(e < 1e-6);
}

static void zoh_sine_matches_third_order_with_gain(void **state)
{
    (void)state;
    plant_config_t c;
    linear_config(&c, 5000.0);
    c.amplifier_gain = 20.0;          /* LA75: 0-7.5 V in, 0-150 V out (seed 000) */
    closed_form_t f = form_of(&c, c.amplifier_bandwidth_Hz);
    enum { N = 500 };
    double u[N];
    for (int k = 0; k < N; k++)
        u[k] = 3.75 * (1.0 - cos(2.0 * M_PI * 100.0 * k * c.sample_period_s));
    double e = worst_relative_error(&c, &f, u, N, c.bouc_wen.d_m_per_V * 150.0, false);
    print_message("5 kHz amplifier, gain 20, 100 Hz ZOH sine: worst error %.3g of the range\n", e);
    assert_true(e < 1e-6);
}

static void sensor_bandwidth_is_first_order(void **state)
{
    (void)state;
    plant_config_t c;
    linear_config(&c, 0.0);           /* ideal amplifier: the sensor is the only first-order stage */
    c.sensor_bandwidth_Hz = 2000.0;
    closed_form_t f = form_of(&c, c.sensor_bandwidth_Hz);
    enum { N = 100 };
    double u[N];
    for (int k = 0; k < N; k++)
        u[k] = 100.0;
    double e = worst_relative_error(&c, &f, u, N, c.bouc_wen.d_m_per_V * 100.0, true);
    print_message("2 kHz sensor, 100 V step: worst relative error %.3g\n", e);
    assert_true(e < 1e-6);
}

/* The defaults on seed 000's 1 Hz full-range sine: the error against the closed form
 * stays below 1 nm at the output (seed 004's sensor resolution). */
static void default_tolerances_reach_1nm(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    c.hysteresis_enabled = false;
    closed_form_t f = form_of(&c, c.amplifier_bandwidth_Hz);
    enum { N = 2500 };                /* the fastest quarter period */
    double *u = malloc(N * sizeof *u);
    assert_non_null(u);
    for (int k = 0; k < N; k++)
        u[k] = 75.0 * (1.0 - cos(2.0 * M_PI * k * c.sample_period_s));
    double e = worst_relative_error(&c, &f, u, N, 1.0 / c.amplification, false); /* -> m at the output */
    print_message("defaults, 1 Hz full-range sine: worst error %.3f nm at the output\n", e * 1e9);
    assert_true(e < 1e-9);
    free(u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(closed_forms_are_consistent),
        cmocka_unit_test(step_matches_second_order_ideal_amplifier),
        cmocka_unit_test(zoh_sine_matches_second_order_ideal_amplifier),
        cmocka_unit_test(step_matches_third_order_first_order_amplifier),
        cmocka_unit_test(zoh_sine_matches_third_order_with_gain),
        cmocka_unit_test(sensor_bandwidth_is_first_order),
        cmocka_unit_test(default_tolerances_reach_1nm),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
