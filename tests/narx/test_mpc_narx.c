/* mpc_narx: the direct search against a dense scan of the same cost, the iterated
 * one-step form against an iteration written here, the soft bound's slack, no
 * allocation in the step, and a closed loop on the project's CVODE plant (PK4FYC2
 * preset) with a network trained on tests/narx/simulate_hysteresis.py's data.
 *
 *   test_mpc_narx WEIGHTS_NP6 WEIGHTS_NP1 PLANT_INI */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "control_law.h"
#include "mpc_narx.h"
#include "pea_test.h"
#include "plant.h"
#include "plant_config.h"

#include "counting_alloc.h"
#include "narx_test_load.h"

static const char *weights_np6, *weights_np1, *plant_ini;

static mpc_narx_t *make(narx_t *n, const mpc_narx_config_t *cfg)
{
    char why[512] = "";
    mpc_narx_t *m = mpc_narx_create(cfg, n, why, sizeof why);
    if (!m)
        fail_msg("mpc_narx_create: %s", why);
    return m;
}

/* The move limit of these tests: the training data's random steps are +-15 V of the
 * actuator voltage, 1 V of the driver input (gain 15). */
#define MAX_MOVE_V 1.0

/* The search's answer is the minimum of J over the trust region inside [0, 10] V to
 * within the cost's change over the golden-section tolerance, checked against 20001
 * evaluations. */
static void check_against_scan(mpc_narx_t *m, double y_m, double v_prev, const double *r)
{
    const double lo = fmax(0.0, v_prev - MAX_MOVE_V), hi = fmin(10.0, v_prev + MAX_MOVE_V);
    mpc_narx_reset(m, y_m, v_prev);
    double v = -1.0;
    const long before = allocations;
    assert_int_equal(mpc_narx_step(m, y_m, r, &v), MPC_NARX_OK);
    assert_int_equal(allocations, before);
    assert_true(v >= lo && v <= hi);
    mpc_narx_info_t info;
    mpc_narx_info(m, &info);
    double J_min = HUGE_VAL, v_min = 0.0;
    for (int i = 0; i <= 20000; i++) {
        const double vi = lo + (hi - lo) * i / 20000.0;
        const double J = mpc_narx_cost(m, r, vi, NULL);
        if (J < J_min) {
            J_min = J;
            v_min = vi;
        }
    }
    const double J_v = mpc_narx_cost(m, r, v, NULL);
    assert_near(J_v, info.cost, 1e-12 * (1.0 + J_v));
    if (!(J_v <= J_min + 1e-6 * (1.0 + J_min)))
        fail_msg("search: J(%.9g V) = %.9g, the scan's minimum J(%.9g V) = %.9g", v, J_v, v_min, J_min);
}

static void test_search_finds_the_minimum(void **state)
{
    (void)state;
    narx_t *n = load(weights_np6);
    mpc_narx_config_t cfg;
    mpc_narx_config_default(&cfg);
    cfg.max_move = MAX_MOVE_V;
    mpc_narx_t *m = make(n, &cfg);
    double r[6];
    /* from rest at several heights, references up, down, flat and out of reach */
    const double starts_m[] = {2e-6, 10e-6, 20e-6, 30e-6};
    const double offsets_m[] = {0.0, 0.05e-6, -0.05e-6, 0.3e-6, -0.3e-6, 50e-6, -50e-6};
    for (size_t s = 0; s < sizeof starts_m / sizeof *starts_m; s++)
        for (size_t o = 0; o < sizeof offsets_m / sizeof *offsets_m; o++) {
            for (int i = 0; i < 6; i++)
                r[i] = starts_m[s] + offsets_m[o] * (i + 1) / 6.0;
            check_against_scan(m, starts_m[s], starts_m[s] / 2.66e-7 / 15.0, r);
        }
    /* out of reach: the move sits on the trust region's edge, then on the input bound */
    for (int i = 0; i < 6; i++)
        r[i] = 100e-6;
    double v = 0.0;
    mpc_narx_reset(m, 20e-6, 5.0);
    assert_int_equal(mpc_narx_step(m, 20e-6, r, &v), MPC_NARX_OK);
    mpc_narx_info_t info;
    mpc_narx_info(m, &info);
    assert_near(v, 5.0 + MAX_MOVE_V, 1e-12);
    assert_int_equal(info.move_limited, 1);
    assert_int_equal(info.input_at_bound, 0);
    mpc_narx_reset(m, 37e-6, 9.5);
    assert_int_equal(mpc_narx_step(m, 37e-6, r, &v), MPC_NARX_OK);
    mpc_narx_info(m, &info);
    assert_near(v, 10.0, 0.0);
    assert_int_equal(info.input_at_bound, 1);
    assert_int_equal(info.move_limited, 0);
    r[0] = NAN;
    assert_int_equal(mpc_narx_step(m, 20e-6, r, &v), MPC_NARX_E_INPUT);
    mpc_narx_destroy(m);
    narx_destroy(n);
}

static void test_iterated_one_step(void **state)
{
    (void)state;
    narx_t *n = load(weights_np1);
    narx_info_t in;
    narx_get_info(n, &in);
    assert_int_equal(in.horizon, 1);
    mpc_narx_config_t cfg;
    mpc_narx_config_default(&cfg);
    mpc_narx_t *m = make(n, &cfg);
    const double y0 = 12e-6, v0 = 4.0, v = 4.5;
    mpc_narx_reset(m, y0, v0);
    double r[6] = {0}, pred[6];
    (void)mpc_narx_cost(m, r, v, pred);
    /* the same iteration by hand */
    double py[NARX_MAX_HISTORY], pu[NARX_MAX_HISTORY + 1];
    for (int i = 0; i < in.n_past_y; i++)
        py[i] = y0;
    for (int i = 0; i < in.n_past_u; i++)
        pu[i] = 15.0 * v0;
    const double u = 15.0 * v;
    for (int i = 0; i < 6; i++) {
        double y = 0.0;
        assert_int_equal(narx_predict(n, py, pu, &u, &y), NARX_OK);
        assert_near(pred[i], y, 0.0);
        memmove(py + 1, py, (size_t)(in.n_past_y - 1) * sizeof *py);
        py[0] = y;
        if (in.n_past_u > 0) {
            memmove(pu + 1, pu, (size_t)(in.n_past_u - 1) * sizeof *pu);
            pu[0] = u;
        }
    }
    /* raising u raises the predicted displacement (the stack's gain is positive) */
    assert_true(pred[5] > y0);
    mpc_narx_destroy(m);
    /* a 1-step network serves any horizon; a 6-step one not a horizon of 7 */
    narx_t *n6 = load(weights_np6);
    cfg.prediction_horizon = 7;
    char why[256] = "";
    assert_null(mpc_narx_create(&cfg, n6, why, sizeof why));
    assert_non_null(strstr(why, "--horizon"));
    cfg.prediction_horizon = 6;
    cfg.input_min = 10.0;
    assert_null(mpc_narx_create(&cfg, n6, why, sizeof why));
    narx_destroy(n6);
    narx_destroy(n);
}

static void test_soft_bound_slack(void **state)
{
    (void)state;
    narx_t *n = load(weights_np6);
    mpc_narx_config_t cfg;
    mpc_narx_config_default(&cfg);
    cfg.output_max = 15e-6;
    cfg.max_move = MAX_MOVE_V;
    cfg.slack_weight = 1e-6; /* cheap: the bound is violated, and eps says by how much */
    mpc_narx_t *m = make(n, &cfg);
    double r[6], v = 0.0;
    for (int i = 0; i < 6; i++)
        r[i] = 20e-6;
    mpc_narx_reset(m, 14e-6, 14e-6 / 2.66e-7 / 15.0);
    assert_int_equal(mpc_narx_step(m, 14e-6, r, &v), MPC_NARX_OK);
    mpc_narx_info_t info;
    mpc_narx_info(m, &info);
    double worst = 0.0;
    for (int i = 0; i < 6; i++)
        worst = fmax(worst, info.predicted_m[i] - cfg.output_max);
    assert_true(worst > 0.0);
    assert_near(info.slack, worst, 1e-18);
    mpc_narx_destroy(m);
    narx_destroy(n);
}

/* The disturbance estimate: d(k) = y(k) - y_model(k | k-1) of the applied move, and the
 * cost with it, against narx_predict and the header's formulas evaluated here, for the
 * three disturbance models (and the filter). */
static void test_disturbance_estimate(void **state)
{
    (void)state;
    narx_t *n = load(weights_np6);
    narx_info_t in;
    narx_get_info(n, &in);
    assert_int_equal(in.n_past_y, 2);
    assert_int_equal(in.n_past_u, 2);
    const int kinds[] = {MPC_NARX_DISTURBANCE_NONE, MPC_NARX_DISTURBANCE_OUTPUT, MPC_NARX_DISTURBANCE_INCREMENT,
                         MPC_NARX_DISTURBANCE_OUTPUT};
    const double filters[] = {1.0, 1.0, 1.0, 0.25};
    for (int t = 0; t < 4; t++) {
        mpc_narx_config_t cfg;
        mpc_narx_config_default(&cfg);
        cfg.max_move = MAX_MOVE_V;
        cfg.disturbance = kinds[t];
        cfg.disturbance_filter = filters[t];
        mpc_narx_t *m = make(n, &cfg);
        const double y0 = 12e-6, v0 = 12e-6 / 2.66e-7 / 15.0, offset = 0.2e-6;
        double r[6], v1 = 0.0, v2 = 0.0;
        for (int i = 0; i < 6; i++)
            r[i] = y0 + 0.1e-6 * (i + 1);
        mpc_narx_reset(m, y0, v0);
        assert_int_equal(mpc_narx_step(m, y0, r, &v1), MPC_NARX_OK);
        mpc_narx_info_t info;
        mpc_narx_info(m, &info);
        assert_near(info.disturbance_m, 0.0, 0.0); /* no prediction before the first step */
        /* the model's y(k+1) for the move applied, by hand */
        double py[2] = {y0, y0}, pu[2] = {15.0 * v0, 15.0 * v0}, fu[6], out[6];
        for (int i = 0; i < 6; i++)
            fu[i] = 15.0 * v1;
        assert_int_equal(narx_predict(n, py, pu, fu, out), NARX_OK);
        assert_near(info.predicted_m[0], out[0], 1e-18);
        /* the plant lands 0.2 um above the model's prediction */
        const double y1 = out[0] + offset;
        const long before = allocations;
        assert_int_equal(mpc_narx_step(m, y1, r, &v2), MPC_NARX_OK);
        assert_int_equal(allocations, before);
        mpc_narx_info(m, &info);
        const double d = kinds[t] == MPC_NARX_DISTURBANCE_NONE ? 0.0 : filters[t] * offset;
        assert_near(info.disturbance_m, d, 1e-15);
        /* J(v) for the step just taken: history y1, y0 and u1, u0 */
        const double py2[2] = {y1, y0}, pu2[2] = {15.0 * v1, 15.0 * v0};
        for (double v = 0.0; v <= 10.0; v += 0.37) {
            for (int i = 0; i < 6; i++)
                fu[i] = 15.0 * v;
            assert_int_equal(narx_predict(n, py2, pu2, fu, out), NARX_OK);
            double J = 0.0, pred[6];
            for (int i = 0; i < 6; i++) {
                const double add = kinds[t] == MPC_NARX_DISTURBANCE_INCREMENT ? (i + 1) * d : d;
                const double e = (r[i] - (out[i] + add)) / 1e-6;
                J += e * e;
            }
            const double Jm = mpc_narx_cost(m, r, v, pred);
            assert_near(Jm, J, 1e-9 * (1.0 + J));
            const double add1 = kinds[t] == MPC_NARX_DISTURBANCE_NONE ? 0.0 : d;
            assert_near(pred[0], out[0] + add1, 1e-18);
        }
        /* reset forgets it */
        mpc_narx_reset(m, y0, v0);
        assert_int_equal(mpc_narx_step(m, y0, r, &v1), MPC_NARX_OK);
        mpc_narx_info(m, &info);
        assert_near(info.disturbance_m, 0.0, 0.0);
        mpc_narx_destroy(m);
    }
    /* refused settings */
    mpc_narx_config_t cfg;
    mpc_narx_config_default(&cfg);
    char why[256] = "";
    cfg.disturbance = 3;
    assert_null(mpc_narx_create(&cfg, n, why, sizeof why));
    cfg.disturbance = MPC_NARX_DISTURBANCE_OUTPUT;
    cfg.disturbance_filter = 0.0;
    assert_null(mpc_narx_create(&cfg, n, why, sizeof why));
    narx_destroy(n);
}

/* control_law with [mpc] narx_file: refusals with their reasons, then steps that
 * command gain * v of mpc_narx (checked against an mpc_narx run beside it on the same
 * measurements), without allocating; reset starts from the next measurement again. */
static void test_control_law_narx(void **state)
{
    (void)state;
    control_law_config_t cfg;
    control_law_config_default(&cfg);
    cfg.mode = CONTROL_MODE_MPC;
    cfg.sample_period_s = 1e-3;
    cfg.pid.u_min_V = 0.0;
    cfg.pid.u_max_V = 150.0;
    cfg.reference.kind = REFERENCE_SINE;
    cfg.reference.min_m = 5e-6;
    cfg.reference.max_m = 25e-6;
    cfg.reference.frequency_Hz = 1.0;
    cfg.mpc.max_move = MAX_MOVE_V;
    snprintf(cfg.mpc.narx_file, sizeof cfg.mpc.narx_file, "%s", weights_np6);
    char why[512] = "";
    control_law_config_t c = cfg;
    c.mpc.control_horizon = 2;
    assert_null(control_law_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "control_horizon = 1"));
    c = cfg;
    snprintf(c.mpc.narx_file, sizeof c.mpc.narx_file, "%s", "/nonexistent/weights.txt");
    assert_null(control_law_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "narx_file"));
    assert_non_null(strstr(why, "/nonexistent/weights.txt"));
    c = cfg;
    c.sample_period_s = 1e-4; /* the network is for 1 ms */
    assert_null(control_law_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "trained at"));
    c = cfg;
    c.mpc.max_move = -1.0;
    assert_null(control_law_create(&c, why, sizeof why));
    c = cfg;
    snprintf(c.mpc.model_file, sizeof c.mpc.model_file, "%s", "arx.ini");
    assert_null(control_law_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "model_file"));

    control_law_t *law = control_law_create(&cfg, why, sizeof why);
    if (!law)
        fail_msg("control_law_create: %s", why);
    narx_t *n = load(weights_np6);
    mpc_narx_config_t mc;
    mpc_narx_config_default(&mc);
    mc.max_move = MAX_MOVE_V;
    mc.output_min = -HUGE_VAL;
    mc.output_max = HUGE_VAL;
    mpc_narx_t *m = make(n, &mc);
    for (int run = 0; run < 2; run++) {
        if (run == 1)
            assert_int_equal(control_law_reset(law), 0);
        double y = 6e-6 + 1e-6 * run;
        mpc_narx_reset(m, y, 0.0);
        for (int k = 0; k < 50; k++) {
            const double t = k * 1e-3;
            double r[6], v = 0.0;
            for (int i = 0; i < 6; i++)
                r[i] = 15e-6 - 10e-6 * cos(2.0 * M_PI * (t + (i + 1) * 1e-3));
            control_output_t out;
            const long before = allocations;
            assert_int_equal(control_law_step(law, k, t, y, &out), 0);
            assert_int_equal(allocations, before);
            assert_int_equal(mpc_narx_step(m, y, r, &v), MPC_NARX_OK);
            assert_near(out.u_V, 15.0 * v, 1e-9);
            assert_true(out.feedback_ran);
            y += 0.3 * (2.66e-7 * out.u_V - y); /* a first-order stand-in for the plant */
        }
    }
    mpc_info_t mi;
    control_law_mpc_info(law, &mi);
    assert_int_equal(mi.solves, 100);
    assert_true(mi.iterations > 0);
    mpc_narx_info_t ni;
    assert_int_equal(control_law_mpc_narx_info(law, &ni), 0);
    assert_int_equal(ni.steps, 100);
    control_law_destroy(law);
    mpc_narx_destroy(m);
    narx_destroy(n);
}

typedef struct {
    double rmse_m, e_max_m;
} loop_result_t;

/* Closed loop: the network (trained on the numpy simulation) controls the CVODE plant
 * with the PK4FYC2 preset, on a 0.5 Hz triangle of 2..30 um (inside the training
 * data's range and rate). Noise-free sensor, so the error is the model's. */
static loop_result_t closed_loop_on_plant(int disturbance)
{
    plant_config_t pc;
    plant_config_default(&pc);
    char why[512] = "";
    if (plant_config_load(plant_ini, &pc, why, sizeof why) != 0)
        fail_msg("%s", why);
    pc.sensor_noise_rms_m = 0.0;
    pc.sensor_resolution_m = 0.0;
    plant_t *p = plant_create(&pc, NULL, 0);
    assert_non_null(p);
    narx_t *n = load(weights_np6);
    mpc_narx_config_t cfg;
    mpc_narx_config_default(&cfg);
    cfg.max_move = MAX_MOVE_V;
    cfg.disturbance = disturbance;
    mpc_narx_t *m = make(n, &cfg);
    const double Ts = pc.sample_period_s, lo = 2e-6, hi = 30e-6, period = 2.0;
    /* drive to lo first, then track for one period and score the second half-cycle on */
    double y = plant_state(p)->measured_m, v = 0.0, sum2 = 0.0, e_max = 0.0;
    mpc_narx_reset(m, y, 0.0);
    const int settle = 500, n_track = (int)(period / Ts);
    int scored = 0;
    long allocs = 0;
    for (int k = 0; k < settle + n_track; k++) {
        double r[6];
        for (int i = 0; i < 6; i++) {
            const double t = (k + i + 1 - settle) * Ts;
            const double ph = t <= 0 ? 0.0 : fmod(t / period, 1.0);
            r[i] = lo + (hi - lo) * (ph < 0.5 ? 2 * ph : 2 - 2 * ph);
        }
        if (k >= settle + n_track / 4) {
            const double t = (k - settle) * Ts, ph = fmod(t / period, 1.0);
            const double e = lo + (hi - lo) * (ph < 0.5 ? 2 * ph : 2 - 2 * ph) - y;
            sum2 += e * e;
            e_max = fmax(e_max, fabs(e));
            scored++;
        }
        const long before = allocations;
        assert_int_equal(mpc_narx_step(m, y, r, &v), MPC_NARX_OK);
        allocs += allocations - before;
        assert_int_equal(plant_step(p, 15.0 * v), PLANT_OK);
        y = plant_state(p)->measured_m;
    }
    const double rmse = sqrt(sum2 / scored);
    printf("[ narx ] closed loop, CVODE plant (PK4FYC2), 0.5 Hz triangle 2-30 um, disturbance %s: "
           "RMSE %.4f um, max %.4f um\n",
           mpc_narx_disturbance_names[disturbance], rmse * 1e6, e_max * 1e6);
    assert_int_equal(allocs, 0);
    mpc_narx_destroy(m);
    narx_destroy(n);
    plant_destroy(p);
    return (loop_result_t){rmse, e_max};
}

static void test_closed_loop_on_plant(void **state)
{
    (void)state;
    const loop_result_t bare = closed_loop_on_plant(MPC_NARX_DISTURBANCE_NONE);
    const loop_result_t output = closed_loop_on_plant(MPC_NARX_DISTURBANCE_OUTPUT);
    const loop_result_t increment = closed_loop_on_plant(MPC_NARX_DISTURBANCE_INCREMENT);
    /* bounds: the open-loop hysteresis here is ~2.9 um wide (7.5 % of 38.5 um); a
     * model-based loop must stay far inside it */
    const loop_result_t all[] = {bare, output, increment};
    for (int i = 0; i < 3; i++) {
        assert_true(all[i].rmse_m < 0.15e-6);
        assert_true(all[i].e_max_m < 0.6e-6);
    }
    /* the offset-free correction is what it is for: a smaller RMSE than the bare model
     * (the increment form is not asserted better here: on this fast triangle it is not;
     * on seed 004's 0.1 Hz one (docs/papers.md) it is, bench_narx_mpc --disturbance increment) */
    assert_true(output.rmse_m < 0.8 * bare.rmse_m);
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: %s WEIGHTS_NP6 WEIGHTS_NP1 PLANT_INI\n", argv[0]);
        return 2;
    }
    weights_np6 = argv[1];
    weights_np1 = argv[2];
    plant_ini = argv[3];
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_search_finds_the_minimum),
        cmocka_unit_test(test_iterated_one_step),
        cmocka_unit_test(test_soft_bound_slack),
        cmocka_unit_test(test_disturbance_estimate),
        cmocka_unit_test(test_control_law_narx),
        cmocka_unit_test(test_closed_loop_on_plant),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
