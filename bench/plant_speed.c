/* plant_speed: how fast the plant core runs in-process (no LCM), and what each CVODE
 * strategy costs and gets right.
 *
 * 1. The defaults (mechanics = exact) and mechanics = cvode (the full CVODE integration
 *    it is checked against), driven by the demo's PI loop (the 1 Hz, 200 um sine of seed 000, docs/papers.md,
 *    at 10 kHz), and a held command: real-time factor (wall and CPU), steps/sample
 *    (exact: intervals advanced), the ratio of the two in the same run, and their max
 *    difference in closed loop.
 * 2. Each solver strategy: steps per sample, CPU us per sample, the error against the
 *    closed-form ZOH response (hysteresis off, 1 Hz 0-150 V sine, tests/plant/
 *    closed_form.h), and how far halving its tolerances moves the output (closed loop,
 *    Bouc-Wen on). A strategy is only as good as both numbers.
 * 3. The walking piezo stepper (stepper.h) beside the stack, same run: open loop through
 *    the preset waveforms at 10 cycles/s, 10 kHz, mechanics = fast (the default) and its
 *    event-located CVODE reference; real-time factor and their max difference.
 * Timing is best of three (the machine may be shared); steps are deterministic. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "closed_form.h"
#include "pid.h"
#include "plant.h"
#include "reference.h"
#include "stepper.h"

enum { N_LOOP = 20000, N_FORM = 2500 };

static double clock_s(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct {
    double wall_s, cpu_s;
    plant_solver_stats_t stats;
} timing_t;

/* closed_loop: the demo's PI on the sensor; otherwise 100 V held. out: position. */
static int run(const plant_config_t *cfg, bool closed_loop, int n, double *out_m, timing_t *t)
{
    char why[160];
    plant_t *plant = plant_create(cfg, why, sizeof why);
    if (!plant)
        return fprintf(stderr, "plant_create failed: %s\n", why), -1;
    pid_config_t pc;
    pid_config_default(&pc);
    pc.kp_V_per_m = 3.3e4;            /* the demo's gains (controller_node.c) */
    pc.ki_V_per_m_s = 9.8e8;
    pc.sample_period_s = cfg->sample_period_s;
    pid_controller_t pid;
    pid_init(&pid, &pc);
    reference_config_t ref;
    reference_config_default(&ref);
    double w0 = clock_s(CLOCK_MONOTONIC), c0 = clock_s(CLOCK_PROCESS_CPUTIME_ID);
    for (int k = 0; k < n; k++) {
        const plant_state_t *st = plant_state(plant);
        double r, dr, u = 100.0;
        if (closed_loop) {
            reference_eval(&ref, st->t_s, &r, &dr);
            u = pid_step(&pid, r - st->measured_m, 0.0).u_V;
        }
        if (plant_step(plant, u) != 0)
            return fprintf(stderr, "plant_step failed at %d\n", k), plant_destroy(plant), -1;
        if (out_m)
            out_m[k] = plant_state(plant)->position_m;
    }
    t->wall_s = clock_s(CLOCK_MONOTONIC) - w0;
    t->cpu_s = clock_s(CLOCK_PROCESS_CPUTIME_ID) - c0;
    plant_solver_stats(plant, &t->stats);
    plant_destroy(plant);
    return 0;
}

/* The stepper walking open loop (after a 20 ms ramp from 0 V, not timed) for n samples. */
static int run_stepper(const stepper_config_t *cfg, const stepper_waveform_t *wf, int n, double *out_m,
                       timing_t *t, int64_t *steps)
{
    char why[160];
    stepper_t *s = stepper_create(cfg, why, sizeof why);
    if (!s)
        return fprintf(stderr, "stepper_create failed: %s\n", why), -1;
    double u0[STEPPER_CHANNELS], u[STEPPER_CHANNELS];
    stepper_waveform_eval(wf, 0.0, u0);
    for (int k = 0; k < 200; k++) {
        for (int i = 0; i < STEPPER_CHANNELS; i++)
            u[i] = 0.5 * (1.0 - cos(M_PI * (k + 1) / 200.0)) * u0[i];
        if (stepper_step(s, u) != 0)
            return stepper_destroy(s), -1;
    }
    int64_t steps0 = stepper_state(s)->solver_steps;
    const double dalpha = 2.0 * M_PI * 10.0 * cfg->sample_period_s;
    double w0 = clock_s(CLOCK_MONOTONIC), c0 = clock_s(CLOCK_PROCESS_CPUTIME_ID);
    for (int k = 0; k < n; k++) {
        stepper_waveform_eval(wf, dalpha * k, u);
        if (stepper_step(s, u) != 0)
            return fprintf(stderr, "stepper_step failed at %d\n", k), stepper_destroy(s), -1;
        out_m[k] = stepper_state(s)->mover_m;
    }
    t->wall_s = clock_s(CLOCK_MONOTONIC) - w0;
    t->cpu_s = clock_s(CLOCK_PROCESS_CPUTIME_ID) - c0;
    *steps = stepper_state(s)->solver_steps - steps0;
    stepper_destroy(s);
    return 0;
}

static int stepper_best_of_3(const stepper_config_t *cfg, const stepper_waveform_t *wf, int n, double *out_m,
                             timing_t *best, int64_t *steps)
{
    for (int i = 0; i < 3; i++) {
        timing_t t;
        if (run_stepper(cfg, wf, n, out_m, &t, steps) != 0)
            return -1;
        if (i == 0 || t.cpu_s < best->cpu_s)
            *best = t;
    }
    return 0;
}

/* Section 3: the stepper's rows, beside the stack's closed-loop exact run (stack). */
static int stepper_rows(const timing_t *stack, int n)
{
    stepper_config_t sc;
    stepper_config_default(&sc);
    static stepper_waveform_t wf;
    stepper_waveform_shape_t shape;
    stepper_waveform_shape_default(&shape);
    double *x = malloc(2 * (size_t)n * sizeof *x);
    if (!x || stepper_waveform_seed003(&shape, &wf, NULL, 0) != 0)
        return free(x), -1;
    timing_t tf, tc;
    int64_t steps_fast = 0, steps_cvode = 0;
    stepper_config_t cc = sc;
    cc.mechanics = STEPPER_MECHANICS_CVODE;
    if (stepper_best_of_3(&sc, &wf, n, x, &tf, &steps_fast) != 0 ||
        stepper_best_of_3(&cc, &wf, n, x + n, &tc, &steps_cvode) != 0)
        return free(x), -1;
    double diff = 0.0;
    for (int k = 0; k < n; k++)
        diff = fmax(diff, fabs(x[k] - x[n + k]));
    const double sim_s = n * sc.sample_period_s;
    printf("\nstepper in-process, mechanics = fast (default), walking open loop at 10 cycles/s at 10000 Hz: "
           "real-time factor %.1fx (wall) %.1fx (CPU); %.2f substeps per sample; %.3f us CPU per sample\n",
           sim_s / tf.wall_s, sim_s / tf.cpu_s, (double)steps_fast / n, 1e6 * tf.cpu_s / n);
    printf("stepper in-process, mechanics = cvode (events located), same walk: real-time factor %.1fx (wall) "
           "%.1fx (CPU); %.2f CVODE steps per sample; %.2f us CPU per sample\n",
           sim_s / tc.wall_s, sim_s / tc.cpu_s, (double)steps_cvode / n, 1e6 * tc.cpu_s / n);
    printf("  stepper fast / stack exact (closed loop, above): %.2fx the CPU per sample; max |fast - cvode| "
           "over "
           "%.0f cycles %.3f nm (walked %.2f um)\n",
           tf.cpu_s / stack->cpu_s, sim_s * 10.0, 1e9 * diff, 1e6 * x[n - 1]);
    printf("summary: stepper in-process, 10 kHz, walking open loop | %.0fx real time (fast mechanics, %.3f "
           "us/sample; "
           "CVODE reference %.1fx; the stack's exact mode %.0fx, same run) | | \n",
           sim_s / tf.wall_s, 1e6 * tf.cpu_s / n, sim_s / tc.wall_s, sim_s / stack->wall_s);
    free(x);
    return 0;
}

static int best_of_3(const plant_config_t *cfg, bool closed_loop, int n, double *out_m, timing_t *best)
{
    for (int i = 0; i < 3; i++) {
        timing_t t;
        if (run(cfg, closed_loop, n, out_m, &t) != 0)
            return -1;
        if (i == 0 || t.cpu_s < best->cpu_s)
            *best = t;
    }
    return 0;
}

/* Max |output - closed form| [m] on the fastest quarter of a 1 Hz, 0-150 V sine. */
static double closed_form_error(plant_config_t cfg, double *u)
{
    cfg.hysteresis_enabled = false;
    closed_form_t f = closed_form(cfg.mass_kg, cfg.damping_N_s_per_m, cfg.stiffness_N_per_m,
                                  2.0 * M_PI * cfg.amplifier_bandwidth_Hz);
    plant_t *p = plant_create(&cfg, NULL, 0);
    if (!p)
        return NAN;
    double worst = 0.0, scale = cfg.bouc_wen.d_m_per_V * cfg.amplifier_gain * cfg.amplification;
    for (int k = 0; k < N_FORM; k++)
        u[k] = 75.0 * (1.0 - cos(2.0 * M_PI * k * cfg.sample_period_s));
    for (int k = 1; k <= N_FORM; k++) {
        plant_step(p, u[k - 1]);
        worst = fmax(worst, fabs(plant_state(p)->position_m - scale * closed_form_zoh(&f, u, k, cfg.sample_period_s)));
    }
    plant_destroy(p);
    return worst;
}

typedef struct {
    const char *name;
    void (*apply)(plant_config_t *);
} variant_t;

static void v_skeleton(plant_config_t *c)
{
    c->solver_restart = PLANT_RESTART_EVERY_SAMPLE;
    c->absolute_tolerance_m = 0.0;
}
static void v_every(plant_config_t *c) { c->solver_restart = PLANT_RESTART_EVERY_SAMPLE; }
static void v_init(plant_config_t *c) { c->initial_step_from_previous = true; }
static void v_stab(plant_config_t *c) { c->stability_limit_detection = true; }
static void v_default(plant_config_t *c) { (void)c; }
static void v_exact(plant_config_t *c) { c->mechanics = PLANT_MECHANICS_EXACT; }
static void v_never(plant_config_t *c) { c->solver_restart = PLANT_RESTART_NEVER; }
static void v_ord2(plant_config_t *c) { c->max_order = 2; }
static void v_ord3(plant_config_t *c) { c->max_order = 3; }
static void v_adams(plant_config_t *c) { c->solver_method = PLANT_METHOD_ADAMS; c->max_order = 12; }
static void v_loose(plant_config_t *c) { c->relative_tolerance = 1e-5; c->absolute_tolerance_m = 1e-9; }

int main(void)
{
    plant_config_t def;
    plant_config_default(&def);
    char host[128] = "?";
    gethostname(host, sizeof host);
    double load[1] = {0};
    if (getloadavg(load, 1) < 1)
        load[0] = -1.0;
    printf("plant_speed on %s, %ld CPUs, load average %.2f\n", host, sysconf(_SC_NPROCESSORS_ONLN), load[0]);

    timing_t t, tc, stack_closed_loop = {0};
    const double sim_s = N_LOOP * def.sample_period_s;
    plant_config_t cv = def;
    cv.mechanics = PLANT_MECHANICS_CVODE;
    double *loop_m = malloc(2 * N_LOOP * sizeof *loop_m);
    if (!loop_m)
        return 1;
    for (int held = 0; held < 2; held++) {
        if (best_of_3(&def, !held, N_LOOP, loop_m, &t) != 0 || best_of_3(&cv, !held, N_LOOP, loop_m + N_LOOP, &tc) != 0)
            return 1;
        double diff = 0.0;
        for (int k = 0; k < N_LOOP; k++)
            diff = fmax(diff, fabs(loop_m[k] - loop_m[N_LOOP + k]));
        const char *what = held ? "100 V step then held" : "PI tracking the 1 Hz 200 um sine at 10000 Hz";
        printf("plant in-process, mechanics = exact (default), %s: real-time factor %.1fx (wall) %.1fx (CPU); "
               "%.2f steps per sample; %.3f us CPU per sample\n", what, sim_s / t.wall_s, sim_s / t.cpu_s,
               (double)t.stats.steps / N_LOOP, 1e6 * t.cpu_s / N_LOOP);
        printf("plant in-process, mechanics = cvode, %s: real-time factor %.1fx (wall) %.1fx (CPU); "
               "%.2f CVODE steps per sample; %.2f us CPU per sample; %.2f restarts per sample\n", what,
               sim_s / tc.wall_s, sim_s / tc.cpu_s, (double)tc.stats.steps / N_LOOP, 1e6 * tc.cpu_s / N_LOOP,
               (double)tc.stats.restarts / N_LOOP);
        printf("  exact / cvode: %.1fx faster (CPU); max |exact - cvode| at the output %.3f nm\n",
               tc.cpu_s / t.cpu_s, 1e9 * diff);
        if (!held)
            stack_closed_loop = t;
    }
    free(loop_m);
    if (stepper_rows(&stack_closed_loop, N_LOOP) != 0)
        return 1;

    static const variant_t variants[] = {
        {"skeleton: restart every sample, range tol.", v_skeleton},
        {"restart every sample, per-state tolerances", v_every},
        {"default + initial step from previous restart", v_init},
        {"default + stability limit detection", v_stab},
        {"default: restart on change, per-state tol.", v_default},
        {"default, never restart (stop time only)", v_never},
        {"default, max order 2", v_ord2},
        {"default, max order 3", v_ord3},
        {"default, Adams max order 12 (Newton, dense)", v_adams},
        {"default, looser: rtol 1e-5, atol 1 nm", v_loose},
        {"mechanics = exact (the default; no CVODE)", v_exact},
    };
    double *u = malloc(N_FORM * sizeof *u);
    double *a = malloc(2 * N_LOOP * sizeof *a);
    if (!u || !a)
        return 1;
    printf("\n%-50s %8s %8s %7s %10s %10s\n", "mechanics = cvode strategy (closed loop, 10 kHz)", "steps/k", "us/k CPU",
           "RT CPU", "err vs cf", "halving");
    for (size_t i = 0; i < sizeof variants / sizeof variants[0]; i++) {
        plant_config_t c = def;
        c.mechanics = PLANT_MECHANICS_CVODE; /* the strategies are CVODE's; the last row is not */
        variants[i].apply(&c);
        plant_config_t half = c;
        half.relative_tolerance /= 2.0;
        half.absolute_tolerance_m /= 2.0;
        timing_t th;
        if (best_of_3(&c, true, N_LOOP, a, &t) != 0 || run(&half, true, N_LOOP, a + N_LOOP, &th) != 0)
            return 1;
        double halving = 0.0;
        for (int k = 0; k < N_LOOP; k++)
            halving = fmax(halving, fabs(a[k] - a[N_LOOP + k]));
        printf("%-50s %8.2f %8.2f %6.1fx %7.2f nm %7.2f nm\n", variants[i].name, (double)t.stats.steps / N_LOOP,
               1e6 * t.cpu_s / N_LOOP, sim_s / t.cpu_s, 1e9 * closed_form_error(c, u), 1e9 * halving);
    }
    printf("(err vs cf: max |output - closed-form ZOH response|, 1 Hz 0-150 V sine, hysteresis off;\n"
           " halving: max output change when rtol and atol are halved, closed loop, Bouc-Wen on;\n"
           " max |exact - cvode| above is cvode's own error at its default tolerances: against cvode at\n"
           " rtol 1e-9 the exact mode is within 0.01 nm, tests/plant/test_plant_exact.c)\n");
    free(u);
    free(a);
    return 0;
}
