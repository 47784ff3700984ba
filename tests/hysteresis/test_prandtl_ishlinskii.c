/* Play, dead zone, PI and MPI (seed 001, docs/papers.md) and their analytic inverses. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h> /* after the headers it needs */

#include "prandtl_ishlinskii.h"
#include "test_support.h"

/* A backlash of half-width 1 on a hand-built input, output worked out by hand: the
 * output stays put until the input is more than 1 away, then trails it by 1. */
static void test_play_is_backlash(void **state)
{
    (void)state;
    static const double x[] = {0, 0.5, 2, 3, 2.5, 1, 0, 1.5, 4, 3.5, -2};
    static const double expected[] = {0, 0, 1, 2, 2, 2, 1, 1, 3, 3, -1};
    double y = 0.0;
    for (size_t i = 0; i < sizeof x / sizeof x[0]; ++i) {
        y = play_step(1.0, x[i], y);
        assert_true(fabs(y - expected[i]) < 1e-15);
    }
}

/* The same through a one-play PI with weight 2 (and with a nonzero initial state). */
static void test_single_play_pi(void **state)
{
    (void)state;
    pi_config_t cfg;
    pi_config_default(&cfg);
    cfg.play_threshold[0] = 1.0;
    cfg.play_weight[0] = 2.0;
    cfg.play_initial[0] = 0.5;
    pi_t *pi = pi_create(&cfg, NULL, 0);
    assert_non_null(pi);
    static const double x[] = {0, 1, 2, 0.5, -1};
    static const double expected[] = {1.0, 1.0, 2.0, 2.0, 0.0}; /* 2 * {0.5, 0.5, 1, 1, 0} */
    for (size_t i = 0; i < 5; ++i)
        assert_true(fabs(pi_step(pi, x[i]) - expected[i]) < 1e-15);
    pi_destroy(pi);
}

static void test_dead_zone(void **state)
{
    (void)state;
    assert_true(fabs(dead_zone(0.0, -3.0) + 3.0) < 1e-15); /* d = 0: identity */
    assert_true(fabs(dead_zone(2.0, 1.0)) < 1e-15);        /* below threshold: 0 */
    assert_true(fabs(dead_zone(2.0, 5.0) - 3.0) < 1e-15);
    static const double d[] = {0.0, 1.0, 3.0}, w[] = {1.0, 0.5, -0.25};
    /* v = 4: 1*4 + 0.5*3 - 0.25*1 = 5.25 */
    assert_true(fabs(dead_zone_sum(3, d, w, 4.0) - 5.25) < 1e-15);
}

/* 10 plays over 0-100 V with decreasing positive weights, as identified PIs look. */
static void forward_pi(pi_config_t *cfg, uint64_t *s)
{
    pi_config_default(cfg);
    cfg->n_play = 10;
    pi_thresholds_equal(10, 100.0, cfg->play_threshold);
    for (int i = 0; i < 10; ++i)
        cfg->play_weight[i] = (i == 0 ? 0.3e-6 : 0.1e-6) * (0.2 + test_uniform(s)) / (1.0 + i);
}

/* x -> forward -> inverse must give x back to 1e-9 (of a 0-100 range). */
static void check_inverse_identity(const pi_config_t *fwd)
{
    pi_config_t inv;
    assert_int_equal(pi_inverse_config(fwd, &inv), PI_OK);
    pi_t *f = pi_create(fwd, NULL, 0), *g = pi_create(&inv, NULL, 0);
    assert_non_null(f);
    assert_non_null(g);
    enum { N = 20000 };
    double *x = malloc(N * sizeof *x);
    assert_non_null(x);
    uint64_t s = 1234;
    test_random_reversals(x, N, 0.0, 100.0, &s);
    double worst = 0.0;
    for (int i = 0; i < N; ++i)
        worst = fmax(worst, fabs(pi_step(g, pi_step(f, x[i])) - x[i]));
    assert_true(worst < 1e-9);
    free(x);
    pi_destroy(f);
    pi_destroy(g);
}

static void test_inverse_pi_is_identity(void **state)
{
    (void)state;
    uint64_t s = 99;
    pi_config_t fwd;
    forward_pi(&fwd, &s);
    check_inverse_identity(&fwd);
}

/* MPI with dead-zone weights of both signs (partial sums > 0) over the PI output range. */
static void test_inverse_mpi_is_identity(void **state)
{
    (void)state;
    uint64_t s = 5;
    pi_config_t fwd;
    forward_pi(&fwd, &s);
    double v_max = 0.0; /* the PI output at 100 V on first loading bounds its range */
    for (int i = 0; i < 10; ++i)
        v_max += fwd.play_weight[i] * (100.0 - fwd.play_threshold[i]);
    fwd.n_dead_zone = 4;
    pi_thresholds_equal(4, v_max, fwd.dead_zone_threshold);
    static const double w_s[] = {1.0, 0.4, -0.3, 0.2};
    for (int j = 0; j < 4; ++j)
        fwd.dead_zone_weight[j] = w_s[j];
    check_inverse_identity(&fwd);
}

/* Also from a nonzero initial memory: the inverse's initial states follow from it. */
static void test_inverse_with_initial_states(void **state)
{
    (void)state;
    uint64_t s = 17;
    pi_config_t fwd;
    forward_pi(&fwd, &s);
    pi_t *f = pi_create(&fwd, NULL, 0);
    assert_non_null(f);
    for (int k = 0; k <= 100; ++k) /* 0 -> 100 -> 40 V leaves a memory */
        pi_step(f, k <= 50 ? 2.0 * k : 100.0 - 1.2 * (k - 50));
    pi_play_states(f, fwd.play_initial);
    pi_destroy(f);
    check_inverse_identity(&fwd);
}

/* The inverse of the inverse gives back the forward thresholds and weights. */
static void test_inverse_of_inverse(void **state)
{
    (void)state;
    uint64_t s = 3;
    pi_config_t fwd, inv, back;
    forward_pi(&fwd, &s);
    fwd.n_dead_zone = 2;
    fwd.dead_zone_threshold[1] = 1e-6;
    fwd.dead_zone_weight[0] = 1.0;
    fwd.dead_zone_weight[1] = 0.5;
    assert_int_equal(pi_inverse_config(&fwd, &inv), PI_OK);
    assert_true(inv.dead_zone_first);
    assert_int_equal(pi_inverse_config(&inv, &back), PI_OK);
    assert_false(back.dead_zone_first);
    for (int i = 0; i < fwd.n_play; ++i) {
        assert_true(fabs(back.play_threshold[i] - fwd.play_threshold[i]) < 1e-12);
        assert_true(fabs(back.play_weight[i] - fwd.play_weight[i]) < 1e-12 * fwd.play_weight[0]);
    }
    assert_true(fabs(back.dead_zone_weight[1] - 0.5) < 1e-12);
    /* Two plays by hand: r' = (0, w0 (r1 - r0)), w' = (1/w0, -w1 / ((w0 + w1) w0)). */
    pi_config_t two;
    pi_config_default(&two);
    two.n_play = 2;
    two.play_threshold[1] = 10.0;
    two.play_weight[0] = 2.0;
    two.play_weight[1] = 2.0;
    assert_int_equal(pi_inverse_config(&two, &inv), PI_OK);
    assert_true(fabs(inv.play_threshold[1] - 20.0) < 1e-12);
    assert_true(fabs(inv.play_weight[0] - 0.5) < 1e-15);
    assert_true(fabs(inv.play_weight[1] + 0.25) < 1e-15);
}

static void test_not_invertible_and_bad_config(void **state)
{
    (void)state;
    pi_config_t cfg, inv;
    pi_config_default(&cfg);
    cfg.n_play = 2;
    cfg.play_threshold[1] = 1.0;
    cfg.play_weight[0] = 1.0;
    cfg.play_weight[1] = -1.0; /* partial sum 0: flat branch, no inverse */
    assert_int_equal(pi_inverse_config(&cfg, &inv), PI_E_NOT_INVERTIBLE);
    cfg.play_threshold[1] = 0.0; /* not increasing */
    char why[128] = "";
    assert_int_equal(pi_config_check(&cfg, why, sizeof why), PI_E_CONFIG);
    assert_true(why[0] != '\0');
    assert_null(pi_create(&cfg, why, sizeof why));
    assert_string_equal(why, "play 1: thresholds must start at 0 (dead zones) or >= 0 and increase strictly; "
                             "values finite");
    pi_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_play_is_backlash),
        cmocka_unit_test(test_single_play_pi),
        cmocka_unit_test(test_dead_zone),
        cmocka_unit_test(test_inverse_pi_is_identity),
        cmocka_unit_test(test_inverse_mpi_is_identity),
        cmocka_unit_test(test_inverse_with_initial_states),
        cmocka_unit_test(test_inverse_of_inverse),
        cmocka_unit_test(test_not_invertible_and_bad_config),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
