/* Bouc-Wen on: seed 000's 0-150 V, 1 Hz open-loop run.
 * (1) The CVODE hysteresis state against an independent computation: within one
 *     sample the amplifier output relaxes monotonically (va' keeps its sign), so for
 *     n = 1 the rate-independent form dh/dva = alpha d - (beta sgn va' + gamma sgn h) h
 *     is solved exactly by bouc_wen_observe over each sample's va increment.
 * (2) The loop: ~230 um at 150 V and a hysteresis of ~10 % of the range (seed 000, docs/papers.md). */
#include "pea_test.h"

#include "bouc_wen.h"
#include "plant.h"

enum { BINS = 30 };

static void seed000_loop_of(plant_mechanics_t mechanics)
{
    plant_config_t c;
    plant_config_default(&c);
    c.mechanics = mechanics;
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    const int n = (int)(2.0 / c.sample_period_s);
    double up[BINS], down[BINS];
    for (int b = 0; b < BINS; b++)
        up[b] = down[b] = NAN;
    double y_max = 0.0, h_ref = plant_state(p)->hysteresis_m, va_prev = plant_state(p)->amplifier_V;
    double worst_h = 0.0;
    const double h_bound = bouc_wen_h_bound_m(&c.bouc_wen);
    for (int k = 0; k < n; k++) {
        double t = k * c.sample_period_s;
        assert_int_equal(plant_step(p, 75.0 * (1.0 - cos(2.0 * M_PI * t))), PLANT_OK);
        const plant_state_t *st = plant_state(p);
        h_ref = bouc_wen_observe(&c.bouc_wen, h_ref, st->amplifier_V - va_prev);
        va_prev = st->amplifier_V;
        worst_h = fmax(worst_h, fabs(st->hysteresis_m - h_ref));
        if (t < 1.0)
            continue;                 /* second period: the loop, past the virgin curve */
        y_max = fmax(y_max, st->position_m);
        int b = (int)(st->amplifier_V / 150.0 * BINS);
        if (b < 0 || b >= BINS)
            continue;
        double *branch = t < 1.5 ? up : down;
        if (isnan(branch[b]))
            branch[b] = st->position_m; /* first crossing into the bin */
    }
    double width = 0.0;
    for (int b = 1; b < BINS - 1; b++)
        if (!isnan(up[b]) && !isnan(down[b]))
            width = fmax(width, down[b] - up[b]);
    double width_percent = 100.0 * width / y_max;
    print_message("%s: peak %.1f um; loop width %.2f %% of the range; |h - exact| <= %.3g of its bound\n",
                  plant_mechanics_names[mechanics], y_max * 1e6, width_percent, worst_h / h_bound);
    assert_true(worst_h < 1e-5 * h_bound);
    assert_true(y_max > 225e-6 && y_max < 235e-6);
    assert_true(width_percent > 8.0 && width_percent < 12.0);
    plant_destroy(p);
}

/* cvode: h from the rate form, against the exact rate-independent solution (an
 * independent computation). exact: h is that solution by construction (evaluated at
 * sub-sample nodes, so the check is one of the bookkeeping), the loop is the test. */
static void seed000_loop(void **state) { (void)state; seed000_loop_of(PLANT_MECHANICS_CVODE); }
static void seed000_loop_exact(void **state) { (void)state; seed000_loop_of(PLANT_MECHANICS_EXACT); }

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(seed000_loop), cmocka_unit_test(seed000_loop_exact)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
