/* Halving the solver tolerances changes what the sensor sees by less than the sensor
 * resolution: the defaults are converged for the sensor. Resolution 5 nm: 2e-5 of the
 * 250 um range, what a capacitive or strain-gauge sensor of this stroke resolves at a
 * kHz bandwidth (an assumption; seed 000 (docs/papers.md) gives none, seed 004's 38.5 um stage has
 * 1 nm, i.e. 2.6e-5 of its range). Open loop (1 Hz, 0-150 V) and closed loop (the demo's
 * PI tracking seed 000's 200 um sine). */
#include "pea_test.h"

#include <stdlib.h>

#include "pid.h"
#include "plant.h"
#include "reference.h"

enum { N = 10000 };                   /* 1 s at 10 kHz */

static void run(const plant_config_t *c, bool closed_loop, double *sensed_m, double *measured_m)
{
    plant_t *p = plant_create(c, NULL, 0);
    assert_non_null(p);
    pid_config_t pc;
    pid_config_default(&pc);
    pc.kp_V_per_m = 3.3e4;            /* the demo's gains (controller_node.c) */
    pc.ki_V_per_m_s = 9.8e8;
    pc.sample_period_s = c->sample_period_s;
    pid_controller_t pid;
    assert_int_equal(pid_init(&pid, &pc), 0);
    reference_config_t ref;
    reference_config_default(&ref);
    for (int k = 0; k < N; k++) {
        const plant_state_t *st = plant_state(p);
        double r, dr, u;
        reference_eval(&ref, st->t_s, &r, &dr);
        u = closed_loop ? pid_step(&pid, r - st->measured_m, 0.0).u_V : 75.0 * (1.0 - cos(2.0 * M_PI * st->t_s));
        assert_int_equal(plant_step(p, u), PLANT_OK);
        sensed_m[k] = plant_state(p)->sensor_filtered_m;
        measured_m[k] = plant_state(p)->measured_m;
    }
    plant_destroy(p);
}

static void check(bool closed_loop, plant_mechanics_t mechanics)
{
    plant_config_t c;
    plant_config_default(&c);
    c.mechanics = mechanics; /* exact: the tolerance on h sets where a sample is bisected */
    c.sensor_resolution_m = 5e-9;
    plant_config_t half = c;
    half.relative_tolerance /= 2.0;
    half.absolute_tolerance_m /= 2.0;
    double *a = malloc(4 * N * sizeof *a);
    assert_non_null(a);
    run(&c, closed_loop, a, a + N);
    run(&half, closed_loop, a + 2 * N, a + 3 * N);
    double worst = 0.0;
    int flips = 0;
    for (int k = 0; k < N; k++) {
        worst = fmax(worst, fabs(a[k] - a[2 * N + k]));
        flips += fabs(a[N + k] - a[3 * N + k]) > 0.5 * c.sensor_resolution_m;
    }
    print_message("%s, %s: halving the tolerances moves the sensor input by <= %.3f nm "
                  "(resolution %.1f nm); %d of %d quantised samples differ by one step\n",
                  plant_mechanics_names[mechanics], closed_loop ? "closed loop" : "open loop", worst * 1e9, c.sensor_resolution_m * 1e9, flips, N);
    assert_true(worst < c.sensor_resolution_m);
    free(a);
}

static void open_loop_converged(void **state) { (void)state; check(false, PLANT_MECHANICS_CVODE); }
static void closed_loop_converged(void **state) { (void)state; check(true, PLANT_MECHANICS_CVODE); }
static void exact_open_loop_converged(void **state) { (void)state; check(false, PLANT_MECHANICS_EXACT); }
static void exact_closed_loop_converged(void **state) { (void)state; check(true, PLANT_MECHANICS_EXACT); }

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(open_loop_converged),
        cmocka_unit_test(closed_loop_converged),
        cmocka_unit_test(exact_open_loop_converged),
        cmocka_unit_test(exact_closed_loop_converged),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
