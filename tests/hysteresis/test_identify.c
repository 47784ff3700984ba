/* Identification (NLopt) from data simulated in the test, with noise at a 1 nm sensor
 * resolution (KSG101, seed 004 (docs/papers.md)), using parameter sets that are not the presets; and the
 * errors for bad data. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h> /* after the headers it needs */

#include "identify.h"
#include "test_support.h"

#define NOISE_M 1e-9 /* sensor resolution, used as the noise standard deviation */

/* Measured = true + Gaussian noise of NOISE_M, then quantised to NOISE_M. */
static double sense(double y_m, uint64_t *s)
{
    return NOISE_M * round((y_m + NOISE_M * test_normal(s)) / NOISE_M);
}

/* Seed 000's identification input: a 0-150 V 1 Hz sine (two periods, 1 kHz). */
static void sine_0_150(double *u, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        u[i] = 75.0 * (1.0 - cos(2.0 * M_PI * (double)i / 1000.0));
}

/* Bouc-Wen with n = 1 and parameters unlike seed 000's, output through AF = 8. Data
 * from the test's own RK4. Each parameter must come back within 5 %. */
static void test_bouc_wen_recovers_parameters(void **state)
{
    (void)state;
    const test_bw_t truth = {.d = 1.2e-7, .alpha = 0.30, .beta = 0.020, .gamma = 0.008, .n = 1.0};
    const double af = 8.0;
    enum { N = 2000 };
    double *u = malloc(N * sizeof *u), *y = malloc(N * sizeof *y);
    assert_non_null(u);
    assert_non_null(y);
    sine_0_150(u, N);
    uint64_t s = 77;
    double h = 0.0;
    for (size_t i = 0; i < N; ++i) {
        if (i)
            h = test_bw_rk4(&truth, h, u[i] - u[i - 1], 50);
        y[i] = sense(af * (truth.d * u[i] - h), &s);
    }
    identify_bouc_wen_config_t cfg;
    identify_bouc_wen_config_default(&cfg);
    cfg.amplification = af;
    bouc_wen_params_t p;
    identify_report_t rep;
    assert_int_equal(identify_bouc_wen(u, y, N, &cfg, &p, NULL, &rep), IDENTIFY_OK);
    print_message(
        "bouc-wen: d %+.2e, alpha %+.2e, beta %+.2e, gamma %+.2e (relative), RMSE %.3g nm, %d evals\n",
        p.d_m_per_V / truth.d - 1.0, p.alpha / truth.alpha - 1.0, p.beta_per_V / truth.beta - 1.0,
        p.gamma_per_V / truth.gamma - 1.0, rep.rmse_m * 1e9, rep.evaluations);
    assert_true(fabs(p.d_m_per_V / truth.d - 1.0) < 0.05);
    assert_true(fabs(p.alpha / truth.alpha - 1.0) < 0.05);
    assert_true(fabs(p.beta_per_V / truth.beta - 1.0) < 0.05);
    assert_true(fabs(p.gamma_per_V / truth.gamma - 1.0) < 0.05);
    assert_true(rep.rmse_m < 2.0 * NOISE_M);
    assert_int_equal(rep.n_params, 4);
    assert_int_equal(rep.n_bounds_hit, 0);
    assert_string_equal(rep.name[2], "beta_per_V");

    /* Tight bounds that exclude the truth: the fit sits on them and says so. */
    cfg.upper.alpha = 0.25;
    assert_int_equal(identify_bouc_wen(u, y, N, &cfg, &p, NULL, &rep), IDENTIFY_OK);
    assert_int_equal(rep.bound_hit[1], 1);
    assert_true(rep.n_bounds_hit >= 1);
    free(u);
    free(y);
}

/* An offset on the sensor is fitted when asked. */
static void test_bouc_wen_offset(void **state)
{
    (void)state;
    const test_bw_t truth = {.d = 2.0e-7, .alpha = 0.15, .beta = 0.010, .gamma = 0.002, .n = 1.0};
    enum { N = 2000 };
    double *u = malloc(N * sizeof *u), *y = malloc(N * sizeof *y);
    assert_non_null(u);
    assert_non_null(y);
    sine_0_150(u, N);
    uint64_t s = 78;
    double h = 0.0;
    for (size_t i = 0; i < N; ++i) {
        if (i)
            h = test_bw_rk4(&truth, h, u[i] - u[i - 1], 50);
        y[i] = sense(truth.d * u[i] - h + 1.5e-6, &s);
    }
    identify_bouc_wen_config_t cfg;
    identify_bouc_wen_config_default(&cfg);
    cfg.fit_offset = 1;
    bouc_wen_params_t p;
    double offset_m = 0.0;
    identify_report_t rep;
    assert_int_equal(identify_bouc_wen(u, y, N, &cfg, &p, &offset_m, &rep), IDENTIFY_OK);
    assert_true(fabs(offset_m - 1.5e-6) < 0.01e-6);
    assert_true(fabs(p.alpha / truth.alpha - 1.0) < 0.05);
    assert_true(rep.rmse_m < 2.0 * NOISE_M);
    free(u);
    free(y);
}

/* Seed 001's identification input: amplitude rising to the full range, with inner
 * reversals: a sine around 0-100 V whose amplitude grows from 10 % to 100 %, scaled so
 * that its range is exactly 0-100 V (the identification places thresholds on it). */
static void rising_waveform(double *u, size_t n)
{
    double u_max = 0.0;
    size_t i_max = 0;
    for (size_t i = 0; i < n; ++i) {
        double t = (double)i / (double)(n - 1);
        u[i] = (0.1 + 0.9 * t) * (1.0 - cos(2.0 * M_PI * 7.5 * t));
        if (u[i] > u_max) {
            u_max = u[i];
            i_max = i;
        }
    }
    for (size_t i = 0; i < n; ++i)
        u[i] *= 100.0 / u_max;
    u[i_max] = 100.0;
}

/* A forward MPI in the test: y = sum_j ws_j S_dj[sum_i wh_i play_i(u)]. */
static void simulate_mpi(const double *r, const double *wh, int n_play, const double *d, const double *ws,
                         int n_dz, const double *u, double *y, size_t n, uint64_t *s)
{
    double z[PI_MAX_PLAYS] = {0};
    for (size_t t = 0; t < n; ++t) {
        double v = 0.0;
        for (int i = 0; i < n_play; ++i) {
            z[i] = fmax(u[t] - r[i], fmin(u[t] + r[i], z[i]));
            v += wh[i] * z[i];
        }
        double out = n_dz ? 0.0 : v;
        for (int j = 0; j < n_dz; ++j)
            out += ws[j] * (d[j] > 0.0 ? fmax(v - d[j], 0.0) : v);
        y[t] = sense(out, s);
    }
}

/* PI with 8 plays at the thresholds seed 001 places (i * range / 8), data with 1 nm
 * noise: the fitted model's output RMSE is within 2x the noise. */
static void test_pi_fit_rmse(void **state)
{
    (void)state;
    enum { N = 4000, NP = 8 };
    double *u = malloc(N * sizeof *u), *y = malloc(N * sizeof *y);
    assert_non_null(u);
    assert_non_null(y);
    rising_waveform(u, N);
    double r[NP], wh[NP];
    for (int i = 0; i < NP; ++i) {
        r[i] = 100.0 * i / NP;
        wh[i] = 0.25e-6 / (1.0 + 1.5 * i); /* 38-ish um over 100 V, like a PK4FYC2 */
    }
    uint64_t s = 5;
    simulate_mpi(r, wh, NP, NULL, NULL, 0, u, y, N, &s);
    identify_pi_config_t cfg;
    identify_pi_config_default(&cfg);
    cfg.n_play = NP;
    pi_config_t model;
    identify_report_t rep;
    assert_int_equal(identify_pi(u, y, N, &cfg, &model, &rep), IDENTIFY_OK);
    print_message("pi: RMSE %.3g nm (noise %.3g nm), w_h[0] %+.2e relative\n", rep.rmse_m * 1e9,
                  NOISE_M * 1e9, model.play_weight[0] / wh[0] - 1.0);
    assert_true(rep.rmse_m < 2.0 * NOISE_M);
    assert_true(fabs(model.play_threshold[3] - 37.5) < 1e-9);
    assert_true(fabs(model.play_weight[0] / wh[0] - 1.0) < 0.02); /* the dominant weight */
    for (int i = 0; i < NP; ++i)
        assert_true(model.play_weight[i] >= 0.0);
    free(u);
    free(y);
}

/* MPI (4 dead zones, weights of both signs): output RMSE within 2x noise, with the
 * dead-zone thresholds given (the true ones), and with them placed automatically
 * (seed 001, from the fitted PI stage's range), where they differ from the truth. */
static void test_mpi_fit_rmse(void **state)
{
    (void)state;
    enum { N = 4000, NP = 8, ND = 4 };
    double *u = malloc(N * sizeof *u), *y = malloc(N * sizeof *y);
    assert_non_null(u);
    assert_non_null(y);
    rising_waveform(u, N);
    double r[NP], wh[NP], d[ND], ws[ND] = {1.0, 0.3, -0.25, -0.2};
    double v_top = 0.0;
    for (int i = 0; i < NP; ++i) {
        r[i] = 100.0 * i / NP;
        wh[i] = 0.25e-6 / (1.0 + 1.5 * i);
        v_top += wh[i] * (100.0 - r[i]);
    }
    for (int j = 0; j < ND; ++j)
        d[j] = v_top * j / ND;
    uint64_t s = 6;
    simulate_mpi(r, wh, NP, d, ws, ND, u, y, N, &s);
    double y_range = 0.0;
    for (size_t t = 0; t < N; ++t)
        y_range = fmax(y_range, y[t]);

    identify_pi_config_t cfg;
    identify_pi_config_default(&cfg);
    cfg.n_play = NP;
    cfg.n_dead_zone = ND;
    cfg.dead_zone_thresholds_given = 1;
    for (int j = 0; j < ND; ++j)
        cfg.dead_zone_threshold_m[j] = d[j];
    pi_config_t model;
    identify_report_t rep;
    assert_int_equal(identify_pi(u, y, N, &cfg, &model, &rep), IDENTIFY_OK);
    print_message("mpi, thresholds given: RMSE %.3g nm\n", rep.rmse_m * 1e9);
    assert_true(rep.rmse_m < 2.0 * NOISE_M);
    assert_int_equal(model.n_dead_zone, ND);
    double sum = 0.0;
    for (int j = 0; j < ND; ++j) { /* invertible: partial sums > 0 */
        sum += model.dead_zone_weight[j];
        assert_true(sum > 0.0);
    }
    pi_config_t inv;
    assert_int_equal(pi_inverse_config(&model, &inv), PI_OK);

    cfg.dead_zone_thresholds_given = 0;
    assert_int_equal(identify_pi(u, y, N, &cfg, &model, &rep), IDENTIFY_OK);
    print_message("mpi, thresholds placed: RMSE %.3g nm = %.2g %% of range\n", rep.rmse_m * 1e9,
                  100.0 * rep.rmse_m / y_range);
    assert_true(rep.rmse_m < 2.0 * NOISE_M);
    free(u);
    free(y);
}

/* Seed 003: steps 0 -> A_k -> 0 of increasing amplitude, 60 samples each, one A_k
 * between consecutive thresholds (0, 25, 50, 75 V for 0-100 V and 4 levels). */
static size_t staircase(double *u, size_t cap)
{
    static const double amplitude[] = {15.0, 40.0, 65.0, 100.0};
    size_t n = 0;
    for (int k = 0; k < 4; ++k)
        for (int phase = 0; phase < 2; ++phase)
            for (int i = 0; i < 60 && n < cap; ++i)
                u[n++] = phase == 0 ? amplitude[k] : 0.0;
    return n;
}

static void test_memory_pi_levels(void **state)
{
    (void)state;
    double u[600], y[600];
    size_t n = staircase(u, 600);
    const double r[4] = {0.0, 25.0, 50.0, 75.0}, wh[4] = {0.3e-6, 0.1e-6, 0.05e-6, 0.02e-6};
    uint64_t s = 9;
    simulate_mpi(r, wh, 4, NULL, NULL, 0, u, y, n, &s);
    identify_memory_pi_config_t cfg;
    identify_memory_pi_config_default(&cfg);
    memory_pi_config_t m;
    identify_report_t rep;
    assert_int_equal(identify_memory_pi(u, y, n, &cfg, &m, &rep), IDENTIFY_OK);
    const double level[4] = {0.3e-6, 0.4e-6, 0.45e-6, 0.47e-6}; /* cumulative sums, by hand */
    for (int k = 0; k < 4; ++k)
        assert_true(fabs(m.level[k] / level[k] - 1.0) < 0.005);
    assert_true(rep.rmse_m < 2.0 * NOISE_M);

    /* A ramp has no settled step at the top levels: they are not excited. */
    for (size_t i = 0; i < n; ++i)
        u[i] = 100.0 * (double)i / (double)(n - 1);
    assert_int_equal(identify_memory_pi(u, y, n, &cfg, &m, &rep), IDENTIFY_E_NOT_EXCITING);
    assert_int_equal(rep.bad_level, 0);
}

/* The joint fit on a triangle: first loading 0 -> 110 V, then three periods between
 * 10 and 110 V. Its thresholds are i * (range / 2) / n = 0, 13.75, 27.5, 41.25 V
 * (range 110 V), where every play keeps moving; data from such a PI with known
 * weights (plus noise) gives back the levels, the running sums of the weights. The
 * level-by-level procedure cannot: a ramp has no settled steps. */
static void test_memory_pi_joint(void **state)
{
    (void)state;
    enum { RISE = 110, PERIOD = 200, N = RISE + 3 * PERIOD };
    double u[N], y[N];
    for (size_t i = 0; i < N; ++i) {
        if (i < RISE) {
            u[i] = (double)i;
        } else {
            const double ph = (double)((i - RISE) % PERIOD) / PERIOD; /* 0..1: down, up */
            u[i] = ph < 0.5 ? 110.0 - 200.0 * ph : 10.0 + 200.0 * (ph - 0.5);
        }
    }
    const double r[4] = {0.0, 13.75, 27.5, 41.25}, wh[4] = {1.2e-6, 0.15e-6, 0.1e-6, 0.05e-6};
    uint64_t s = 11;
    simulate_mpi(r, wh, 4, NULL, NULL, 0, u, y, N, &s);
    identify_memory_pi_config_t cfg;
    identify_memory_pi_config_default(&cfg);
    cfg.joint = 1;
    cfg.settle_samples = 0;
    cfg.skip_samples = RISE;
    memory_pi_config_t m;
    identify_report_t rep;
    assert_int_equal(identify_memory_pi(u, y, N, &cfg, &m, &rep), IDENTIFY_OK);
    const double level[4] = {1.2e-6, 1.35e-6, 1.45e-6, 1.5e-6}; /* running sums, by hand */
    for (int k = 0; k < 4; ++k) {
        assert_true(fabs(m.threshold[k] - r[k]) < 1e-9);
        assert_true(fabs(m.level[k] / level[k] - 1.0) < 0.005);
    }
    assert_true(rep.rmse_m < 2.0 * NOISE_M);
    identify_memory_pi_config_default(&cfg); /* level by level, settled steps only */
    assert_int_equal(identify_memory_pi(u, y, N, &cfg, &m, &rep), IDENTIFY_E_NOT_EXCITING);
}

static void test_bad_data(void **state)
{
    (void)state;
    enum { N = 200 };
    double u[N], y[N];
    for (size_t i = 0; i < N; ++i) {
        u[i] = 100.0 * sin((double)i / 20.0);
        y[i] = 1e-6 * u[i];
    }
    identify_bouc_wen_config_t bw;
    identify_bouc_wen_config_default(&bw);
    identify_pi_config_t pi;
    identify_pi_config_default(&pi);
    bouc_wen_params_t p;
    pi_config_t model;
    identify_report_t rep;

    y[17] = NAN;
    assert_int_equal(identify_bouc_wen(u, y, N, &bw, &p, NULL, &rep), IDENTIFY_E_NONFINITE);
    assert_int_equal(rep.bad_sample, 17);
    assert_int_equal(identify_pi(u, y, N, &pi, &model, &rep), IDENTIFY_E_NONFINITE);
    y[17] = 0.0;
    u[3] = INFINITY;
    assert_int_equal(identify_pi(u, y, N, &pi, &model, &rep), IDENTIFY_E_NONFINITE);
    assert_int_equal(rep.bad_sample, 3);
    u[3] = 0.0;

    assert_int_equal(identify_bouc_wen(u, y, 10, &bw, &p, NULL, &rep), IDENTIFY_E_TOO_FEW);
    assert_int_equal(identify_pi(u, y, 0, &pi, &model, &rep), IDENTIFY_E_TOO_FEW);

    for (size_t i = 0; i < N; ++i)
        u[i] = 42.0; /* constant input: nothing to fit */
    assert_int_equal(identify_bouc_wen(u, y, N, &bw, &p, NULL, &rep), IDENTIFY_E_NOT_EXCITING);
    assert_int_equal(identify_pi(u, y, N, &pi, &model, &rep), IDENTIFY_E_NOT_EXCITING);

    assert_int_equal(identify_pi(NULL, y, N, &pi, &model, &rep), IDENTIFY_E_ARGS);
    pi.n_play = 0;
    assert_int_equal(identify_pi(u, y, N, &pi, &model, &rep), IDENTIFY_E_ARGS);
    assert_string_equal(identify_strerror(IDENTIFY_E_TOO_FEW), "too few samples");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bouc_wen_recovers_parameters),
        cmocka_unit_test(test_bouc_wen_offset),
        cmocka_unit_test(test_pi_fit_rmse),
        cmocka_unit_test(test_mpi_fit_rmse),
        cmocka_unit_test(test_memory_pi_levels),
        cmocka_unit_test(test_memory_pi_joint),
        cmocka_unit_test(test_bad_data),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
