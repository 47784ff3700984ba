/* mechanics = exact (the default) against mechanics = cvode, the full CVODE integration
 * of every state, as the independent reference: same model equations, different
 * numerics (exact discretization + rate-independent hysteresis vs BDF on the rate form).
 * The reference runs at tight tolerances (rtol 1e-9, 1e-4 nm), so that what is
 * measured is the exact mode's error, not CVODE's default ~1 nm.
 *
 * Closed-loop-like runs: the demo's PI tracking seed 000's 200 um, 1 Hz sine on the
 * APA230L (commands change every sample: the case that costs CVODE ~32 steps/sample),
 * the same with creep and a sensor bandwidth, a 100 V step train (large jumps), the
 * P-611.1S preset with its MPI hysteresis, and the PK4FYC2 at 1 kHz. Each is printed in
 * nm and bounded near what it reaches (the README's claim: within 0.01 nm, 0.2 nm with
 * the MPI hysteresis), far below the sensor resolution (1-5 nm). */
#include "pea_test.h"

#include <stdlib.h>
#include <string.h>

#include "pid.h"
#include "plant.h"
#include "plant_config.h"
#include "reference.h"

#ifndef PEA_SOURCE_DIR
#error "PEA_SOURCE_DIR must point at the source tree (config/actuators)"
#endif

enum { N = 10000 };                   /* 1 s at 10 kHz */

typedef enum { DRIVE_PI, DRIVE_STEPS } drive_t;

/* Runs n samples; out[k] = sensor input (filtered displacement) after sample k.
 * stroke_ratio: the APA230L's 230 um over this plant's stroke; the reference and the
 * PI gains are scaled by it so every preset tracks the same share of its stroke with
 * the demo's loop gain. */
static void run(const plant_config_t *c, drive_t drive, double stroke_ratio, int n, double *out)
{
    plant_t *p = plant_create(c, NULL, 0);
    assert_non_null(p);
    const double gain_ratio = stroke_ratio * c->amplifier_max_V / 150.0; /* (m/V) APA230L / this */
    pid_config_t pc;
    pid_config_default(&pc);
    pc.kp_V_per_m = 3.3e4 * gain_ratio; /* the demo's gains (controller_node.c) */
    pc.ki_V_per_m_s = 9.8e8 * gain_ratio;
    pc.sample_period_s = c->sample_period_s;
    pc.u_max_V = c->amplifier_max_V;
    pid_controller_t pid;
    assert_int_equal(pid_init(&pid, &pc), 0);
    reference_config_t ref;
    reference_config_default(&ref); /* seed 000 (docs/papers.md): 1 Hz sine, 20-220 um */
    for (int k = 0; k < n; k++) {
        const plant_state_t *st = plant_state(p);
        double r, dr, u;
        reference_eval(&ref, st->t_s, &r, &dr);
        if (drive == DRIVE_PI)
            u = pid_step(&pid, r / stroke_ratio - st->measured_m, 0.0).u_V;
        else
            u = ((k / 50) % 2 ? 0.66 : 0.13 + 1e-4 * k) * c->amplifier_max_V; /* jumps every 50 samples, a ramp */
        assert_int_equal(plant_step(p, u), PLANT_OK);
        out[k] = plant_state(p)->sensor_filtered_m;
    }
    plant_destroy(p);
}

/* Max |exact - cvode| [m] over n samples. */
static double difference(const plant_config_t *base, drive_t drive, double scale_m, int n)
{
    plant_config_t exact = *base, ref = *base;
    exact.mechanics = PLANT_MECHANICS_EXACT;
    ref.mechanics = PLANT_MECHANICS_CVODE;
    ref.relative_tolerance = 1e-9;
    ref.absolute_tolerance_m = 1e-13;
    double *a = malloc(2 * (size_t)n * sizeof *a);
    assert_non_null(a);
    run(&exact, drive, scale_m, n, a);
    run(&ref, drive, scale_m, n, a + n);
    double worst = 0.0;
    for (int k = 0; k < n; k++)
        worst = fmax(worst, fabs(a[k] - a[n + k]));
    free(a);
    return worst;
}

static const double claim_m = 0.01e-9;    /* the README's "within 0.01 nm of CVODE" */
static const double claim_mpi_m = 0.2e-9; /* ... "0.2 nm with the MPI hysteresis" */

static void apa230l_closed_loop(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    double e = difference(&c, DRIVE_PI, 1.0, N);
    print_message("APA230L, PI on the 200 um sine: max |exact - cvode| = %.4f nm\n", e * 1e9);
    assert_true(e < claim_m);         /* measured 0.0091 nm */
}

static void apa230l_creep_sensor_steps(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    c.creep_n = c.creep_n_time_constants = 2; /* as test_plant.c's creep case */
    c.creep_gain_m_per_V[0] = 0.03 * c.bouc_wen.d_m_per_V;
    c.creep_time_constant_s[0] = 0.02;
    c.creep_gain_m_per_V[1] = 0.02 * c.bouc_wen.d_m_per_V;
    c.creep_time_constant_s[1] = 0.5;
    c.sensor_bandwidth_Hz = 2000.0;
    double e_pi = difference(&c, DRIVE_PI, 1.0, N);
    double e_steps = difference(&c, DRIVE_STEPS, 1.0, N / 2);
    print_message("APA230L + creep + 2 kHz sensor: PI %.4f nm, 80 V jumps %.4f nm\n", e_pi * 1e9,
                  e_steps * 1e9);
    assert_true(e_pi < 0.002e-9);     /* measured 0.0010 nm */
    assert_true(e_steps < claim_m);   /* measured 0.0059 nm */
}

static void preset(const char *name, plant_config_t *c)
{
    char path[512], why[256];
    snprintf(path, sizeof path, "%s/config/actuators/%s", PEA_SOURCE_DIR, name);
    plant_config_default(c);
    int rc = plant_config_load(path, c, why, sizeof why);
    if (rc == PLANT_OK)
        rc = plant_config_check(c, why, sizeof why);
    if (rc != PLANT_OK)
        print_message("%s: %s\n", path, why);
    assert_int_equal(rc, PLANT_OK);
}

/* The comparison is of the model: a noisy, quantised sensor in the loop would turn a
 * 1e-3 nm difference into a different command wherever a reading flips a count. */
static void ideal_reading(plant_config_t *c, double *resolution)
{
    *resolution = c->sensor_resolution_m;
    c->sensor_noise_rms_m = 0.0;
    c->sensor_resolution_m = 0.0;
}

static void p611_mpi_closed_loop(void **state)
{
    (void)state;
    plant_config_t c;
    double resolution;
    preset("p611_1s.ini", &c);
    assert_true(c.hysteresis_enabled && c.hysteresis_model == PLANT_HYSTERESIS_MPI);
    ideal_reading(&c, &resolution);
    /* 100 um at 100 V against the APA230L's 230 um at 150 V */
    double e = difference(&c, DRIVE_PI, 2.3, N);
    double e_steps = difference(&c, DRIVE_STEPS, 2.3, N / 2);
    print_message("P-611.1S (MPI), PI: max |exact - cvode| = %.4f nm, jumps %.4f nm (resolution %.3f nm)\n",
                  e * 1e9, e_steps * 1e9, resolution * 1e9);
    assert_true(e < claim_mpi_m);     /* measured 0.161 nm, resolution 1.5 nm */
    assert_true(e_steps < 0.03e-9);   /* measured 0.018 nm */
}

static void pk4fyc2_1kHz(void **state)
{
    (void)state;
    plant_config_t c;
    double resolution;
    preset("pk4fyc2.ini", &c);
    ideal_reading(&c, &resolution);
    double e = difference(&c, DRIVE_PI, 230.0 / 38.5, 1000); /* 1 s at 1 kHz */
    double e_steps = difference(&c, DRIVE_STEPS, 230.0 / 38.5, 500);
    print_message("PK4FYC2 at 1 kHz: PI %.4f nm, jumps %.4f nm (resolution %.1f nm)\n", e * 1e9,
                  e_steps * 1e9, resolution * 1e9);
    assert_true(e < claim_m);         /* measured 0.0038 nm, resolution 1 nm */
    assert_true(e_steps < claim_m);   /* measured 0.0034 nm */
}

/* The exact mode's one approximation, the interpolation of h within a sample:
 * doubling the nodes moves the closed-loop output by far less than the resolution. */
static void nodes_converged(void **state)
{
    (void)state;
    plant_config_t c, fine;
    plant_config_default(&c);
    fine = c;
    fine.exact_nodes = 2 * c.exact_nodes;
    double *a = malloc(2 * N * sizeof *a);
    assert_non_null(a);
    run(&c, DRIVE_PI, 1.0, N, a);
    run(&fine, DRIVE_PI, 1.0, N, a + N);
    plant_config_t coarse = c;
    coarse.exact_nodes = 2;           /* h linear in w: must be visibly worse, or the */
    double *b = malloc(N * sizeof *b); /* comparison above could not fail */
    assert_non_null(b);
    run(&coarse, DRIVE_PI, 1.0, N, b);
    double worst = 0.0, worst_coarse = 0.0;
    for (int k = 0; k < N; k++) {
        worst = fmax(worst, fabs(a[k] - a[N + k]));
        worst_coarse = fmax(worst_coarse, fabs(b[k] - a[N + k]));
    }
    print_message("%d vs %d nodes: %.2e nm; 2 nodes: %.2e nm\n", c.exact_nodes, fine.exact_nodes,
                  worst * 1e9, worst_coarse * 1e9);
    assert_true(worst < 1e-14);       /* measured 5.2e-6 nm */
    assert_true(worst_coarse > worst);
    free(a);
    free(b);
}

static void exact_stats(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    for (int k = 0; k < 10; k++)
        assert_int_equal(plant_step(p, 10.0 * k), PLANT_OK);
    plant_solver_stats_t s;
    plant_solver_stats(p, &s);
    assert_int_equal(s.samples, 10);
    /* steps: intervals advanced, one per sample unless a sample is bisected */
    assert_true(s.steps >= 10 && s.steps <= 10 * 32);
    assert_int_equal(plant_state(p)->solver_steps, s.steps);
    assert_int_equal(s.restarts, 0);  /* no CVODE */
    plant_destroy(p);
    c.exact_nodes = 1;
    char why[160];
    assert_int_equal(plant_config_check(&c, why, sizeof why), PLANT_E_CONFIG);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(apa230l_closed_loop),
        cmocka_unit_test(apa230l_creep_sensor_steps),
        cmocka_unit_test(p611_mpi_closed_loop),
        cmocka_unit_test(pk4fyc2_1kHz),
        cmocka_unit_test(nodes_converged),
        cmocka_unit_test(exact_stats),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
