/* Feedforward: params files as pea_identify writes them, each inverse driven through
 * its forward model (the hysteresis library's own forward operators) reproduces the
 * reference; the linear and acceleration terms by hand; the plant's preset refused. */
#include "pea_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bouc_wen.h"
#include "feedforward.h"
#include "memory_pi.h"
#include "prandtl_ishlinskii.h"

static void write_file(char *path, const char *text)
{
    strcpy(path, "/tmp/pea_test_ff_XXXXXX");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    FILE *f = fdopen(fd, "w");
    fputs(text, f);
    fclose(f);
}

static feedforward_t *from_file(int model, const char *text, feedforward_config_t *cfg)
{
    char path[64], why[256];
    write_file(path, text);
    feedforward_config_default(cfg);
    cfg->model = model;
    int rc = feedforward_params_load(path, cfg, why, sizeof why);
    unlink(path);
    if (rc != 0)
        fail_msg("%s", why);
    feedforward_t *ff = feedforward_create(cfg, why, sizeof why);
    if (!ff)
        fail_msg("%s", why);
    return ff;
}

/* Two cycles; the low end above what the actuator keeps at 0 V after a cycle (its
 * remanence), so that the whole reference is reachable with u >= 0. */
static double sine_ref(int k, int n, double lo_m, double hi_m)
{
    return lo_m + (hi_m - lo_m) * 0.5 * (1.0 - cos(2.0 * M_PI * 2.0 * k / n)); /* two cycles */
}

static void bouc_wen_inverse_through_the_model(void **state)
{
    (void)state;
    feedforward_config_t cfg;
    feedforward_t *ff =
        from_file(FEEDFORWARD_BOUC_WEN,
                  "# Identified by pea_identify --model bouc-wen\n[hysteresis]\nmodel = bouc-wen\n"
                  "d_m_per_V = 1.6e-06\nalpha = 0.2\nbeta_per_V = 0.012\ngamma_per_V = 0.004\n"
                  "n = 1\n\n[sensor]\noffset_m = 1e-6\n",
                  &cfg);
    assert_near(cfg.bouc_wen.d_m_per_V, 1.6e-6, 0.0);
    assert_near(cfg.offset_m, 1e-6, 0.0);
    /* y = AF (d u - h) + offset with AF = 1, h from the exact observer of the applied u. */
    double u_prev = 0.0, h = 0.0, max_err = 0.0;
    for (int k = 0; k < 4000; k++) {
        reference_point_t r = {.r_m = sine_ref(k, 4000, 20e-6, 200e-6)};
        double u;
        assert_int_equal(feedforward_step(ff, &r, &u), 0);
        h = bouc_wen_observe(&cfg.bouc_wen, h, u - u_prev);
        u_prev = u;
        double y = cfg.bouc_wen.d_m_per_V * u - h + cfg.offset_m;
        max_err = fmax(max_err, fabs(y - r.r_m));
    }
    if (!(max_err < 1e-9))
        fail_msg("max error %g m", max_err);
    feedforward_destroy(ff);
}

static void mpi_inverse_through_the_model(void **state)
{
    (void)state;
    feedforward_config_t cfg;
    feedforward_t *ff = from_file(FEEDFORWARD_MPI,
                                  "[mpi]\nplay_threshold_V = 0, 30, 60, 90\n"
                                  "play_weight_m_per_V = 1.2e-06, 2e-07, 1e-07, 5e-08\n"
                                  "dead_zone_threshold_m = 0, 8e-05\ndead_zone_weight = 1.0, -0.05\n",
                                  &cfg);
    assert_int_equal(cfg.pi.n_play, 4);
    assert_int_equal(cfg.pi.n_dead_zone, 2);
    pi_t *model = pi_create(&cfg.pi, NULL, 0);
    assert_non_null(model);
    double max_err = 0.0;
    for (int k = 0; k < 4000; k++) {
        reference_point_t r = {.r_m = sine_ref(k, 4000, 20e-6, 150e-6)};
        double u;
        feedforward_step(ff, &r, &u);
        max_err = fmax(max_err, fabs(pi_step(model, u) - r.r_m));
    }
    if (!(max_err < 1e-12))
        fail_msg("max error %g m", max_err);
    pi_destroy(model);
    feedforward_destroy(ff);
}

static void memory_pi_through_the_model(void **state)
{
    (void)state;
    feedforward_config_t cfg;
    feedforward_t *ff = from_file(FEEDFORWARD_MEMORY_PI,
                                  "[memory_pi]\nthreshold_V = 0, 30, 60, 90\n"
                                  "level_m_per_V = 1.3e-06, 1.5e-06, 1.6e-06, 1.65e-06\n",
                                  &cfg);
    memory_pi_t *model = memory_pi_create(&cfg.memory_pi, NULL, 0);
    assert_non_null(model);
    double max_err = 0.0;
    for (int k = 0; k < 4000; k++) {
        reference_point_t r = {.r_m = sine_ref(k, 4000, 20e-6, 150e-6)};
        double u, y;
        feedforward_step(ff, &r, &u);
        memory_pi_step(model, u, &y);
        max_err = fmax(max_err, fabs(y - r.r_m));
    }
    if (!(max_err < 1e-12))
        fail_msg("max error %g m", max_err);
    memory_pi_destroy(model);
    feedforward_destroy(ff);
}

static void linear_and_acceleration_by_hand(void **state)
{
    (void)state;
    feedforward_config_t cfg;
    feedforward_config_default(&cfg);
    cfg.model = FEEDFORWARD_LINEAR;
    cfg.gain_m_per_V = 2e-6;
    cfg.acceleration_gain_V_s2_per_m = 0.5;
    char why[128];
    feedforward_t *ff = feedforward_create(&cfg, why, sizeof why);
    assert_non_null(ff);
    /* u = 100e-6 / 2e-6 + 0.5 * 4 = 52 V; then 400 um asks 200 V: clamped to 150. */
    reference_point_t r = {.r_m = 100e-6, .ddr_m_per_s2 = 4.0};
    double u;
    feedforward_step(ff, &r, &u);
    assert_near(u, 52.0, 1e-12);
    r.r_m = 400e-6;
    feedforward_step(ff, &r, &u);
    assert_near(u, 150.0, 0.0);
    feedforward_counters_t n;
    feedforward_counters(ff, &n);
    assert_int_equal(n.clamped, 1);
    r.r_m = NAN;
    assert_int_equal(feedforward_step(ff, &r, &u), FEEDFORWARD_E_INPUT);
    assert_near(u, 150.0, 0.0); /* the previous voltage */
    feedforward_destroy(ff);
    /* acceleration alone (model none) is an unclamped additive term: -2 V */
    cfg.model = FEEDFORWARD_NONE;
    ff = feedforward_create(&cfg, why, sizeof why);
    r = (reference_point_t){.r_m = 1e-6, .ddr_m_per_s2 = -4.0};
    feedforward_step(ff, &r, &u);
    assert_near(u, -2.0, 1e-12);
    feedforward_destroy(ff);
}

static void refuses_the_plant_preset_and_bad_files(void **state)
{
    (void)state;
    feedforward_config_t cfg;
    feedforward_config_default(&cfg);
    cfg.model = FEEDFORWARD_BOUC_WEN;
    char why[256];
    /* The preset's [sensor] has noise and resolution keys no params file has. */
    assert_int_equal(
        feedforward_params_load(PEA_SOURCE_DIR "/config/actuators/apa230l.ini", &cfg, why, sizeof why), -1);
    assert_non_null(strstr(why, "unknown key"));
    char path[64];
    write_file(path, "[mpi]\nplay_threshold_V = 0, 30\nplay_weight_m_per_V = 1e-6\n");
    cfg.model = FEEDFORWARD_MPI;
    assert_int_equal(feedforward_params_load(path, &cfg, why, sizeof why), -1); /* lengths differ */
    unlink(path);
    write_file(path, "[pi]\nplay_threshold_V = 0, 30\nplay_weight_m_per_V = 1e-6, -2e-6\n");
    cfg.model = FEEDFORWARD_PI;
    assert_int_equal(feedforward_params_load(path, &cfg, why, sizeof why), 0);
    assert_null(feedforward_create(&cfg, why, sizeof why)); /* partial sum < 0: not invertible */
    unlink(path);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(bouc_wen_inverse_through_the_model),
        cmocka_unit_test(mpi_inverse_through_the_model),
        cmocka_unit_test(memory_pi_through_the_model),
        cmocka_unit_test(linear_and_acceleration_by_hand),
        cmocka_unit_test(refuses_the_plant_preset_and_bad_files),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
