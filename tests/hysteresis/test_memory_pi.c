/* The M(p) memory-element form of PI (seed 003, docs/papers.md): the model equals the PI it was built
 * from, M(p) takes one level per play, and the feedforward inverts it exactly. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h> /* after the headers it needs */

#include "memory_pi.h"
#include "test_support.h"

/* Four plays over 0-100 V (seed 003's stepper used four), levels by hand:
 * weights 0.4, 0.2, 0.1, 0.05 um/V -> levels 0.4, 0.6, 0.7, 0.75 um/V. */
static void four_levels(memory_pi_config_t *m)
{
    *m = (memory_pi_config_t){
        .n_level = 4, .threshold = {0.0, 12.5, 25.0, 37.5}, .level = {0.4e-6, 0.6e-6, 0.7e-6, 0.75e-6}};
}

/* The PI written out in the test: y = sum_k w_k play_k(u). */
static double reference_pi(const memory_pi_config_t *m, double *z, double u)
{
    double y = 0.0;
    for (int k = 0; k < m->n_level; ++k) {
        double w = m->level[k] - (k ? m->level[k - 1] : 0.0);
        z[k] = fmax(u - m->threshold[k], fmin(u + m->threshold[k], z[k]));
        y += w * z[k];
    }
    return y;
}

static void test_model_equals_pi(void **state)
{
    (void)state;
    memory_pi_config_t cfg;
    four_levels(&cfg);
    memory_pi_t *m = memory_pi_create(&cfg, NULL, 0);
    assert_non_null(m);
    enum { N = 5000 };
    double *u = malloc(N * sizeof *u), z[4] = {0};
    assert_non_null(u);
    uint64_t s = 8;
    test_random_reversals(u, N, 0.0, 100.0, &s);
    for (int i = 0; i < N; ++i) {
        double y;
        assert_int_equal(memory_pi_step(m, u[i], &y), 0);
        assert_true(fabs(y - reference_pi(&cfg, z, u[i])) < 1e-12 * 100.0 * 0.75e-6);
    }
    free(u);
    memory_pi_destroy(m);
}

/* From rest, going up: play k starts moving once the input has travelled r_k, so M(p)
 * steps up through the levels. After a reversal play k moves again only after 2 r_k of
 * travel, so M drops back to level 0 (only the r = 0 play moves). */
static void test_levels_step_up_and_reset_on_reversal(void **state)
{
    (void)state;
    memory_pi_config_t cfg;
    four_levels(&cfg);
    memory_pi_t *m = memory_pi_create(&cfg, NULL, 0);
    assert_non_null(m);
    double y;
    assert_true(fabs(memory_pi_slope(m, 1) - 0.4e-6) < 1e-18);
    memory_pi_step(m, 20.0, &y); /* plays 0 and 1 moving (r = 0, 12.5) */
    assert_true(fabs(memory_pi_slope(m, 1) - 0.6e-6) < 1e-18);
    assert_true(fabs(memory_pi_slope(m, -1) - 0.4e-6) < 1e-18);
    /* y(20) = 0.4*20 + 0.2*(20 - 12.5) = 9.5 um */
    assert_true(fabs(y - 9.5e-6) < 1e-18);
    memory_pi_step(m, 45.0, &y); /* all four moving */
    assert_true(fabs(memory_pi_slope(m, 1) - 0.75e-6) < 1e-18);
    memory_pi_step(m, 30.0, &y); /* down by 15 V < 2 r_1 = 25 V: only play 0 moves */
    assert_true(fabs(memory_pi_slope(m, -1) - 0.4e-6) < 1e-18);
    /* After a reset, the virgin curve again: the same 9.5 um at 20 V. */
    memory_pi_reset(m);
    memory_pi_step(m, 20.0, &y);
    assert_true(fabs(y - 9.5e-6) < 1e-18);
    memory_pi_destroy(m);
}

/* u_ff' = y_d' / M(p) driven by any y_d, then the PI model: y = y_d. */
static void test_feedforward_inverts_model(void **state)
{
    (void)state;
    memory_pi_config_t cfg;
    four_levels(&cfg);
    memory_pi_t *ff = memory_pi_create(&cfg, NULL, 0);
    assert_non_null(ff);
    enum { N = 5000 };
    double *y_d = malloc(N * sizeof *y_d), z[4] = {0};
    assert_non_null(y_d);
    uint64_t s = 21;
    test_random_reversals(y_d, N, 0.0, 50e-6, &s);
    double worst = 0.0;
    for (int i = 0; i < N; ++i) {
        double u;
        assert_int_equal(memory_pi_feedforward_step(ff, y_d[i], &u), 0);
        worst = fmax(worst, fabs(reference_pi(&cfg, z, u) - y_d[i]));
    }
    assert_true(worst < 1e-9 * 50e-6);
    double u;
    assert_int_equal(memory_pi_feedforward_step(ff, NAN, &u), MEMORY_PI_E_INPUT);
    free(y_d);
    memory_pi_destroy(ff);
}

static void test_conversions_and_checks(void **state)
{
    (void)state;
    memory_pi_config_t m, back;
    four_levels(&m);
    pi_config_t pi;
    memory_pi_config_to_pi(&m, &pi);
    assert_true(fabs(pi.play_weight[2] - 0.1e-6) < 1e-18);
    assert_int_equal(memory_pi_config_from_pi(&pi, &back), MEMORY_PI_OK);
    assert_true(fabs(back.level[3] - 0.75e-6) < 1e-18);
    m.level[1] = 0.0; /* M must stay > 0 for the feedforward */
    char why[200];
    assert_null(memory_pi_create(&m, why, sizeof why));
    assert_string_equal(why, "memory-pi: level 1 (threshold 12.5, level 0): thresholds must be >= 0 and increase "
                             "strictly, levels > 0, values finite");
    memory_pi_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_model_equals_pi),
        cmocka_unit_test(test_levels_step_up_and_reset_on_reversal),
        cmocka_unit_test(test_feedforward_inverts_model),
        cmocka_unit_test(test_conversions_and_checks),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
