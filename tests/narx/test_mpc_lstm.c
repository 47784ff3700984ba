/* mpc_lstm: the decision against a dense scan of its own cost (Nc = 1), the search never
 * worse than its start and the moves inside bounds and trust region (Nc = 3), no
 * allocation in mpc_lstm_step, bad configurations and inputs refused.
 *
 *   test_mpc_lstm WEIGHTS   (tools/train_lstm_narx.py output, Ts = 1 ms) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "control_law.h"
#include "mpc_lstm.h"
#include "pea_test.h"

#include "counting_alloc.h"

static const char *weights_path;

static lstm_narx_t *load(int max_batch)
{
    lstm_narx_config_t cfg;
    lstm_narx_config_default(&cfg);
    snprintf(cfg.weights_file, sizeof cfg.weights_file, "%s", weights_path);
    cfg.max_batch = max_batch;
    char why[512] = "";
    lstm_narx_t *n = lstm_narx_create(&cfg, why, sizeof why);
    if (!n)
        fail_msg("lstm_narx_create(%s): %s", weights_path, why);
    return n;
}

static mpc_lstm_t *make(lstm_narx_t *net, int nc)
{
    mpc_lstm_config_t c;
    mpc_lstm_config_default(&c);
    c.control_horizon = nc;
    c.base.max_move = 1.0;
    c.base.output_min = 0.0;
    c.base.output_max = 38.5e-6;
    char why[512] = "";
    mpc_lstm_t *m = mpc_lstm_create(&c, net, why, sizeof why);
    if (!m)
        fail_msg("mpc_lstm_create: %s", why);
    return m;
}

/* A first-order stand-in for the actuator (0.26 um/V, the PK4FYC2's gain; time constant
 * 2 samples): the test is about the search, not the model's accuracy. */
static double plant(double y_m, double u_V)
{
    return y_m + 0.4 * (2.6e-7 * u_V - y_m);
}

static double reference_m(long k)
{
    const double p = fmod((double)k * 1e-3, 0.5) / 0.5; /* a 2 Hz triangle 5-25 um */
    return 5e-6 + 20e-6 * (p < 0.5 ? 2.0 * p : 2.0 - 2.0 * p);
}

static void test_nc1_minimises_its_cost(void **state)
{
    (void)state;
    lstm_narx_t *net = load(11);
    mpc_lstm_t *m = make(net, 1);
    double y = 5e-6, r[6], v = 0.0, v_prev = 0.0;
    mpc_lstm_reset(m, y, 0.0);
    double worst = -HUGE_VAL;
    int scans = 0, limited = 0;
    for (long k = 0; k < 400; k++) {
        for (int i = 0; i < 6; i++)
            r[i] = reference_m(k + 1 + i);
        const long before = allocations;
        assert_int_equal(mpc_lstm_step(m, y, r, &v), MPC_NARX_OK);
        assert_int_equal(allocations, before); /* the step does not allocate */
        assert_true(fabs(v - v_prev) <= 1.0 + 1e-12 && v >= 0.0 && v <= 10.0);
        mpc_narx_info_t info;
        mpc_lstm_info(m, &info);
        assert_true(fabs(mpc_lstm_cost(m, r, &v, NULL) - info.cost) <= 1e-12 * (1.0 + info.cost));
        limited += info.move_limited != 0;
        if (k % 20 == 0) {
            /* a 2001-point scan of the trust region: the decision is at its minimum or below */
            const double lo = fmax(0.0, v_prev - 1.0), hi = fmin(10.0, v_prev + 1.0);
            double best = HUGE_VAL;
            for (int i = 0; i <= 2000; i++) {
                const double x = lo + (hi - lo) * i / 2000.0;
                best = fmin(best, mpc_lstm_cost(m, r, &x, NULL));
            }
            worst = fmax(worst, (info.cost - best) / (1.0 + best));
            scans++;
        }
        y = plant(y, 15.0 * v);
        v_prev = v;
    }
    printf("[ mpc_lstm ] Nc 1: %d scans, worst relative excess over a 2001-point scan %.3g (limit 1e-4); "
           "%d of 400 moves at the trust region's edge\n", scans, worst, limited);
    assert_true(worst <= 1e-4); /* the grid zoomed 4 times to 1.6 mV, then the parabola: 3.6e-5 measured */
    mpc_lstm_destroy(m);
    lstm_narx_destroy(net);
}

static void test_nc3_never_worse_than_its_start(void **state)
{
    (void)state;
    lstm_narx_t *net = load(11);
    mpc_lstm_t *m = make(net, 3);
    double y = 5e-6, r[6], v = 0.0, moves[3], start[3] = {0.0, 0.0, 0.0};
    mpc_lstm_reset(m, y, 0.0);
    double gain = 0.0;
    for (long k = 0; k < 300; k++) {
        for (int i = 0; i < 6; i++)
            r[i] = reference_m(k + 1 + i);
        const long before = allocations;
        assert_int_equal(mpc_lstm_step(m, y, r, &v), MPC_NARX_OK);
        assert_int_equal(allocations, before);
        mpc_lstm_moves(m, moves);
        mpc_narx_info_t info;
        mpc_lstm_info(m, &info);
        const double J_start = mpc_lstm_cost(m, r, start, NULL);
        assert_true(info.cost <= J_start * (1.0 + 1e-12));
        gain = fmax(gain, (J_start - info.cost) / (1.0 + J_start));
        for (int j = 0; j < 3; j++)
            assert_true(moves[j] >= 0.0 && moves[j] <= 10.0);
        assert_true(fabs(moves[1] - moves[0]) <= 1.0 + 1e-12 && fabs(moves[2] - moves[1]) <= 1.0 + 1e-12);
        assert_memory_equal(&v, &moves[0], sizeof v); /* v(k) is the first move */
        /* the next step starts from these moves shifted by one sample */
        start[0] = moves[1];
        start[1] = moves[2];
        start[2] = moves[2];
        y = plant(y, 15.0 * v);
    }
    /* the search does improve on its start (a test that always kept the start would pass the rest) */
    printf("[ mpc_lstm ] Nc 3: cost never above the shifted start; largest relative improvement %.3g\n", gain);
    assert_true(gain > 1e-3);
    mpc_lstm_destroy(m);
    lstm_narx_destroy(net);
}

static void test_refused(void **state)
{
    (void)state;
    lstm_narx_t *net = load(11);
    mpc_lstm_config_t c;
    char why[512];
    static const struct {
        int nc, grid, zoom;
        const char *reason;
    } bad[] = {
        {0, 11, 4, "control_horizon"},
        {7, 11, 4, "control_horizon"},
        {1, 2, 4, "grid_points"},
        {1, 11, 0, "zoom_levels"},
        {1, 12, 4, "max_batch"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        mpc_lstm_config_default(&c);
        c.control_horizon = bad[i].nc;
        c.base.grid_points = bad[i].grid;
        c.zoom_levels = bad[i].zoom;
        why[0] = '\0';
        mpc_lstm_t *m = mpc_lstm_create(&c, net, why, sizeof why);
        if (m || !strstr(why, bad[i].reason))
            fail_msg("case %zu: expected a refusal naming %s, got '%s'", i, bad[i].reason, why);
    }
    mpc_lstm_config_default(&c);
    assert_null(mpc_lstm_create(&c, NULL, why, sizeof why));
    mpc_lstm_t *m = mpc_lstm_create(&c, net, why, sizeof why);
    assert_non_null(m);
    double r[6] = {1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6}, v = 0.0;
    assert_int_equal(mpc_lstm_step(m, NAN, r, &v), MPC_NARX_E_INPUT);
    r[3] = INFINITY;
    assert_int_equal(mpc_lstm_step(m, 0.0, r, &v), MPC_NARX_E_INPUT);
    mpc_lstm_destroy(m);
    lstm_narx_destroy(net);
}

/* control_law's [mpc] lstm_file: taken with Nc 3, refused beside narx_file or at another Ts. */
static void test_control_law_lstm_file(void **state)
{
    (void)state;
    control_law_config_t c;
    control_law_config_default(&c);
    c.mode = CONTROL_MODE_MPC;
    c.sample_period_s = 1e-3;
    c.pid.u_min_V = 0.0;
    c.pid.u_max_V = 150.0;
    c.reference.kind = REFERENCE_TRIANGLE;
    c.reference.min_m = 2e-6;
    c.reference.max_m = 30e-6;
    c.reference.frequency_Hz = 0.5;
    c.mpc.control_horizon = 3;
    c.mpc.max_move = 1.0;
    snprintf(c.mpc.lstm_file, sizeof c.mpc.lstm_file, "%s", weights_path);
    char why[512] = "";
    control_law_t *law = control_law_create(&c, why, sizeof why);
    if (!law)
        fail_msg("control_law_create with lstm_file: %s", why);
    control_output_t out;
    for (long k = 0; k < 20; k++)
        assert_int_equal(control_law_step(law, k, (double)k * 1e-3, 2e-6, &out), 0);
    mpc_narx_info_t info;
    assert_int_equal(control_law_mpc_narx_info(law, &info), 0);
    assert_true(info.steps == 20 && info.evaluations > 1);
    control_law_destroy(law);

    snprintf(c.mpc.narx_file, sizeof c.mpc.narx_file, "%s", weights_path);
    assert_null(control_law_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "set one prediction model"));
    c.mpc.narx_file[0] = '\0';
    c.sample_period_s = 2e-3;
    assert_null(control_law_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "was trained at"));
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s WEIGHTS\n", argv[0]);
        return 2;
    }
    weights_path = argv[1];
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_nc1_minimises_its_cost),
        cmocka_unit_test(test_nc3_never_worse_than_its_start),
        cmocka_unit_test(test_refused),
        cmocka_unit_test(test_control_law_lstm_file),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
