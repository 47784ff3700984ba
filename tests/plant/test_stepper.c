/* The walking piezo stepper (plant_sim/stepper.h, docs/models.md "The walking piezo stepper")
 * against what it must do: walk at the closed-form step length per cycle, reverse with
 * the angle rate's sign, stand still at a constant angle, show seed 003's phases A-D from
 * the waveforms, balance its energy, agree between the FAST mode and the event-located
 * CVODE reference, and repeat its walking disturbances in the angle domain. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "narx/counting_alloc.h"
#include "pea_test.h"
#include "stepper.h"

enum { SAMPLES_PER_CYCLE = 1000 }; /* 10 Hz cycles at 10 kHz */

/* ---- the independent reference: the step length per cycle in closed form ----
 * Each group's shear element drives while clamped from -S to +S. On the periodic Bouc-Wen
 * loop (n = 1) its free stroke over that sweep is d 2S - 2H, where the loop's extreme
 * state H is the fixed point of the ascending branch from -H over 2S:
 *   h < 0: dh/du = A - (beta - gamma) h,  h > 0: dh/du = A - (beta + gamma) h,  A = alpha d.
 * The handover costs the guide's Coulomb load on the contact spring once per half cycle,
 * F_c / k_t (docs/models.md derives both). */
static double loop_extreme_m(const bouc_wen_params_t *p, double sweep_V)
{
    const double a = p->alpha * p->d_m_per_V, k1 = p->beta_per_V - p->gamma_per_V,
                 k2 = p->beta_per_V + p->gamma_per_V;
    double lo = 0.0, hi = a / k2;
    for (int i = 0; i < 200; i++) {
        double h = 0.5 * (lo + hi);
        double s0 = log1p(h * k1 / a) / k1; /* input span from -H to h = 0 */
        double end = a / k2 * (1.0 - exp(-k2 * (sweep_V - s0)));
        if (end > h)
            lo = h;
        else
            hi = h;
    }
    return 0.5 * (lo + hi);
}

/* With a PI on the shear elements the free stroke is Gamma[va] itself; over a sweep of 2S
 * on the periodic loop each play of threshold r moves by max(0, 2S - 2r). */
static double pi_stroke_m(const pi_config_t *pi, double sweep_V)
{
    double stroke_m = 0.0;
    for (int i = 0; i < pi->n_play; i++)
        stroke_m += pi->play_weight[i] * fmax(0.0, sweep_V - 2.0 * pi->play_threshold[i]);
    return stroke_m;
}

static double closed_form_step_m(const stepper_config_t *c, const stepper_waveform_shape_t *sh)
{
    const double sweep_V = 2.0 * sh->shear_amplitude_V;
    const bool pi = c->hysteresis_enabled && c->shear_hysteresis == STEPPER_HYSTERESIS_PI;
    const double stroke_m = pi ? pi_stroke_m(&c->shear_pi, sweep_V)
                               : c->shear.d_m_per_V * sweep_V -
                                     (c->hysteresis_enabled ? 2.0 * loop_extreme_m(&c->shear, sweep_V) : 0.0);
    return 2.0 * (stroke_m - c->guide_friction_N / c->tangential_stiffness_N_per_m);
}

/* ---- running the stepper at a constant angle rate ---- */

typedef struct {
    stepper_config_t cfg;
    stepper_waveform_shape_t shape;
    stepper_waveform_t wf;
    double cycles_per_s;
} run_t;

#define PI_PRESET PEA_SOURCE_DIR "/config/stepper/seed003_pi.ini"

/* The defaults, or those with preset (a file of config/stepper, may be NULL) loaded over them. */
static run_t *run_preset(stepper_mechanics_t mechanics, const char *preset)
{
    run_t *r = calloc(1, sizeof *r);
    assert_non_null(r);
    stepper_config_default(&r->cfg);
    char why[300];
    if (preset && stepper_config_load(preset, &r->cfg, why, sizeof why) != 0)
        fail_msg("%s", why);
    r->cfg.mechanics = mechanics;
    stepper_waveform_shape_default(&r->shape);
    assert_int_equal(stepper_waveform_seed003(&r->shape, &r->wf, why, sizeof why), 0);
    r->cycles_per_s = 10.0;
    return r;
}

static run_t *run_default(stepper_mechanics_t mechanics)
{
    return run_preset(mechanics, NULL);
}

/* A stepper brought from rest (0 V) to the waveform at alpha = 0 over 20 ms, raised-cosine
 * ramped, as a drive would start it: no 150 V step at t = 0. */
static stepper_t *make(const run_t *r)
{
    char why[200] = "";
    stepper_t *s = stepper_create(&r->cfg, why, sizeof why);
    if (!s)
        fail_msg("stepper_create: %s", why);
    double u0[STEPPER_CHANNELS];
    stepper_waveform_eval(&r->wf, 0.0, u0);
    enum { RAMP = 200 };
    for (int k = 0; k < RAMP + 100; k++) {
        double f = k < RAMP ? 0.5 * (1.0 - cos(M_PI * (k + 1) / RAMP)) : 1.0, u[STEPPER_CHANNELS];
        for (int i = 0; i < STEPPER_CHANNELS; i++)
            u[i] = f * u0[i];
        assert_int_equal(stepper_step(s, u), STEPPER_OK);
    }
    return s;
}

/* n samples from angle alpha0 at rate dir * 2 pi cycles_per_s (alpha at each sample's
 * start); x_m[k] (may be NULL) the mover after sample k. Returns the final angle. */
static double drive(stepper_t *s, const run_t *r, double alpha0, double dir, int n, double *x_m)
{
    const double dalpha = dir * 2.0 * M_PI * r->cycles_per_s * r->cfg.sample_period_s;
    double alpha = alpha0;
    for (int k = 0; k < n; k++) {
        double u[STEPPER_CHANNELS];
        stepper_waveform_eval(&r->wf, alpha, u);
        assert_int_equal(stepper_step(s, u), STEPPER_OK);
        if (x_m)
            x_m[k] = stepper_state(s)->mover_m;
        alpha = alpha0 + dalpha * (k + 1);
    }
    return alpha;
}

/* The mean step per cycle over cycles 3..6 (the first two settle the hysteresis loop). */
static double measured_step_m(stepper_mechanics_t mechanics, const char *preset, double dir, double *x_out)
{
    run_t *r = run_preset(mechanics, preset);
    stepper_t *s = make(r);
    enum { N = 6 * SAMPLES_PER_CYCLE };
    double *x = x_out ? x_out : calloc(N, sizeof *x);
    drive(s, r, 0.0, dir, N, x);
    double step = (x[N - 1] - x[2 * SAMPLES_PER_CYCLE - 1]) / 4.0;
    /* every cycle the same within a part in 1e4: steady walking */
    for (int c = 2; c < 6; c++) {
        double one = x[(c + 1) * SAMPLES_PER_CYCLE - 1] - x[c * SAMPLES_PER_CYCLE - 1];
        assert_true(fabs(one - step) <= 1e-4 * fabs(step));
    }
    if (!x_out)
        free(x);
    stepper_destroy(s);
    free(r);
    return step;
}

static void walks_at_the_closed_form_step_length(void **state)
{
    (void)state;
    const char *presets[] = {NULL, PI_PRESET};
    for (int p = 0; p < 2; p++) {
        run_t *r = run_preset(STEPPER_MECHANICS_FAST, presets[p]);
        const double expect_m = closed_form_step_m(&r->cfg, &r->shape);
        for (int mech = 0; mech < 2; mech++) {
            double fwd = measured_step_m((stepper_mechanics_t)mech, presets[p], 1.0, NULL);
            double rev = measured_step_m((stepper_mechanics_t)mech, presets[p], -1.0, NULL);
            print_message(
                "%s, %s: step %.6f um forward, %.6f um reverse, closed form %.6f um (rel. %.2e, %.2e)\n",
                p ? "shear PI" : "shear Bouc-Wen", stepper_mechanics_names[mech], fwd * 1e6, rev * 1e6,
                expect_m * 1e6, fwd / expect_m - 1.0, -rev / expect_m - 1.0);
            assert_true(fabs(fwd / expect_m - 1.0) < 3e-5);
            assert_true(fabs(-rev / expect_m - 1.0) < 3e-5); /* reverses with the rate's sign */
        }
        free(r);
    }
}

/* Without the guide's Coulomb load and without hysteresis the closed form is d 2S per
 * group: the terms of the closed form each matter (a model that ignored one would fail
 * one of these). */
static void step_length_follows_each_term(void **state)
{
    (void)state;
    for (int variant = 0; variant < 3; variant++) {
        run_t *r = run_default(STEPPER_MECHANICS_FAST);
        if (variant == 0)
            r->cfg.hysteresis_enabled = false;
        else if (variant == 1)
            r->cfg.guide_friction_N = 2.0, r->cfg.shear.d_m_per_V = 1.5e-8;
        else {
            r->shape.shear_amplitude_V = 60.0; /* a smaller loop: H depends on the sweep */
            char why[200];
            assert_int_equal(stepper_waveform_seed003(&r->shape, &r->wf, why, sizeof why), 0);
        }
        stepper_t *s = make(r);
        enum { N = 4 * SAMPLES_PER_CYCLE };
        static double x[N];
        drive(s, r, 0.0, 1.0, N, x);
        double step = (x[N - 1] - x[2 * SAMPLES_PER_CYCLE - 1]) / 2.0;
        double expect = closed_form_step_m(&r->cfg, &r->shape);
        print_message("variant %d: step %.6f um, closed form %.6f um (rel. %.2e)\n", variant, step * 1e6,
                      expect * 1e6, step / expect - 1.0);
        assert_true(fabs(step / expect - 1.0) < 3e-5);
        stepper_destroy(s);
        free(r);
    }
}

static void stands_still_at_constant_angle(void **state)
{
    (void)state;
    const double holds_rad[] = {0.3 * M_PI, 0.85 * M_PI, 1.3 * M_PI, 1.9 * M_PI}; /* in A, B, C, D */
    for (int mech = 0; mech < 2; mech++)
        for (size_t i = 0; i < sizeof holds_rad / sizeof holds_rad[0]; i++) {
            run_t *r = run_default((stepper_mechanics_t)mech);
            stepper_t *s = make(r);
            /* walk two cycles, then to the hold angle, then hold it 0.3 s */
            int n_walk = (int)((4.0 * M_PI + holds_rad[i]) / (2.0 * M_PI) * SAMPLES_PER_CYCLE);
            double alpha = drive(s, r, 0.0, 1.0, n_walk, NULL);
            r->cycles_per_s = 0.0;
            drive(s, r, alpha, 1.0, 500, NULL); /* 50 ms: the ring-down */
            double x0 = stepper_state(s)->mover_m;
            drive(s, r, alpha, 1.0, 2500, NULL);
            double moved = stepper_state(s)->mover_m - x0;
            print_message("%s: hold at %.2f pi: moved %.3e m in 0.25 s\n", stepper_mechanics_names[mech],
                          holds_rad[i] / M_PI, moved);
            assert_true(fabs(moved) < 1e-12);
            stepper_destroy(s);
            free(r);
        }
}

/* Seed 003's phases from the contacts alone: A group 1 only, B both, C group 2 only, D
 * both, in that order over a cycle, at the preset's angles. */
static void phases_emerge_from_the_waveforms(void **state)
{
    (void)state;
    for (int mech = 0; mech < 2; mech++) {
        run_t *r = run_default((stepper_mechanics_t)mech);
        stepper_t *s = make(r);
        double alpha = drive(s, r, 0.0, 1.0, 2 * SAMPLES_PER_CYCLE, NULL);
        char seen[16] = "";
        size_t n_seen = 0;
        double first_both_rad = -1.0;
        for (int k = 0; k < SAMPLES_PER_CYCLE; k++) {
            alpha = drive(s, r, alpha, 1.0, 1, NULL);
            const stepper_state_t *st = stepper_state(s);
            bool c1 = st->contact[0] != STEPPER_CONTACT_LIFTED, c2 = st->contact[1] != STEPPER_CONTACT_LIFTED;
            char phase = c1 && !c2 ? 'A' : c1 && c2 ? 'B' : !c1 && c2 ? 'C' : '-';
            if (phase == 'B' && n_seen > 0 && (seen[n_seen - 1] == 'C' || seen[n_seen - 1] == 'D'))
                phase = 'D';
            if (phase == 'B' && first_both_rad < 0.0)
                first_both_rad = fmod(alpha, 2.0 * M_PI);
            if (n_seen == 0 || seen[n_seen - 1] != phase) {
                assert_true(n_seen + 1 < sizeof seen);
                seen[n_seen++] = phase;
            }
        }
        print_message("%s: phases over a cycle from alpha = 0: %s, both groups first in contact at %.3f pi\n",
                      stepper_mechanics_names[mech], seen, first_both_rad / M_PI);
        assert_string_equal(seen, "ABCDA");
        /* B starts where c2's rise reaches the gap, within the first half of B */
        assert_true(first_both_rad > 0.75 * M_PI && first_both_rad < 0.875 * M_PI);
        stepper_destroy(s);
        free(r);
    }
}

/* work in = kinetic + stored + dissipated, each term integrated on its own; the slip and
 * guide dissipation never negative. */
static void energy_balances(void **state)
{
    (void)state;
    for (int run = 0; run < 4; run++) {
        const int mech = run % 2;
        const char *preset = run < 2 ? NULL : PI_PRESET;
        run_t *r = run_preset((stepper_mechanics_t)mech, preset);
        r->cfg.length_mismatch_m[1] = 0.2e-6; /* slip at the handovers, not only stick */
        r->cfg.tilt_rad[0] = 0.2;
        stepper_t *s = make(r);
        /* the dissipation's increments over each sample: never negative (passive contacts) */
        double alpha = 0.0, worst = 0.0, slip_min = 0.0, guide_min = 0.0, excess_N = -HUGE_VAL;
        double slip_before = stepper_state(s)->dissipated_slip_J,
               guide_before = stepper_state(s)->dissipated_guide_J;
        int n_slip = 0;
        for (int k = 0; k < 4 * SAMPLES_PER_CYCLE; k++) {
            alpha = drive(s, r, alpha, 1.0, 1, NULL);
            const stepper_state_t *st = stepper_state(s);
            double residual = st->work_in_J -
                              (st->kinetic_J + st->stored_J + st->dissipated_slip_J + st->dissipated_guide_J);
            worst = fmax(worst, fabs(residual) / st->work_in_J);
            for (int g = 0; g < 2; g++) { /* Coulomb's bound, and no force without contact */
                double bound_N = r->cfg.friction_coefficient * st->normal_force_N[g];
                excess_N = fmax(excess_N, fabs(st->tangential_force_N[g]) - bound_N);
                if (st->contact[g] == STEPPER_CONTACT_SLIP)
                    n_slip++;
            }
            slip_min = fmin(slip_min, st->dissipated_slip_J - slip_before);
            guide_min = fmin(guide_min, st->dissipated_guide_J - guide_before);
            slip_before = st->dissipated_slip_J, guide_before = st->dissipated_guide_J;
        }
        const stepper_state_t *st = stepper_state(s);
        print_message("%s%s: work in %.4e J = kinetic %.3e + stored %.3e + slip %.4e + guide %.4e; worst "
                      "|residual| / work %.2e\n",
                      stepper_mechanics_names[mech], preset ? " (shear PI)" : "", st->work_in_J,
                      st->kinetic_J, st->stored_J, st->dissipated_slip_J, st->dissipated_guide_J, worst);
        print_message("%s: max |F_g| - mu N_g %.2e N over %d samples in slip\n",
                      stepper_mechanics_names[mech], excess_N, n_slip);
        /* fast: the play clamps exactly; cvode: its slipping and lifted plays are put on
         * their bounds at the sample instant (rounding only) */
        assert_true(excess_N <= 1e-13);
        assert_true(n_slip > 0);
        assert_true(st->dissipated_slip_J > 0.01 * st->work_in_J); /* the case does slip */
        print_message("%s: smallest dissipation over a sample: slip %.2e J, guide %.2e J\n",
                      stepper_mechanics_names[mech], slip_min, guide_min);
        assert_true(slip_min >= 0.0 && guide_min >= 0.0);
        /* CVODE: its rtol 1e-8 accumulated over ~1.7e5 steps; FAST: first order in the substep */
        assert_true(worst < (mech == STEPPER_MECHANICS_CVODE ? 1e-4 : 2.5e-3));
        stepper_destroy(s);
        free(r);
    }
}

/* FAST against the reference over 3 cycles: aligned, and with a tilt and a length mismatch
 * (slip at the handovers); then with 8x the substeps, where it must come closer. */
static void fast_agrees_with_the_cvode_reference(void **state)
{
    (void)state;
    enum { N = 3 * SAMPLES_PER_CYCLE };
    static double x_fast[N], x_cvode[N];
    const struct {
        const char *name;
        double tilt_rad, mismatch_m;
        int substeps;
        double cycles_per_s, bound_m;
        const char *preset;
    } cases[] = {
        {"aligned", 0.0, 0.0, 10, 10.0, 0.2e-9, NULL},
        {"tilt + mismatch", 0.05, 0.1e-6, 10, 10.0, 2e-9, NULL},
        {"tilt + mismatch, 80 substeps", 0.05, 0.1e-6, 80, 10.0, 0.1e-9, NULL},
        {"aligned, 100 cycles/s (30 cycles)", 0.0, 0.0, 10, 100.0, 6e-9, NULL},
        {"shear PI, tilt + mismatch", 0.05, 0.1e-6, 10, 10.0, 2e-9, PI_PRESET},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        double *xs[2] = {x_fast, x_cvode};
        for (int mech = 0; mech < 2; mech++) {
            run_t *r = run_preset((stepper_mechanics_t)mech, cases[c].preset);
            r->cfg.tilt_rad[0] = cases[c].tilt_rad, r->cfg.length_mismatch_m[1] = cases[c].mismatch_m;
            r->cfg.substeps_per_sample = cases[c].substeps;
            r->cycles_per_s = cases[c].cycles_per_s;
            stepper_t *s = make(r);
            drive(s, r, 0.0, 1.0, N, xs[mech]);
            if (mech == STEPPER_MECHANICS_CVODE)
                print_message("cvode: %.1f steps a sample, %lld events located\n",
                              (double)stepper_state(s)->solver_steps / N,
                              (long long)stepper_state(s)->events);
            stepper_destroy(s);
            free(r);
        }
        double worst = 0.0;
        for (int k = 0; k < N; k++)
            worst = fmax(worst, fabs(x_fast[k] - x_cvode[k]));
        print_message("%s: max |fast - cvode| %.3f nm (travel %.3f um)\n", cases[c].name, worst * 1e9,
                      x_cvode[N - 1] * 1e6);
        assert_true(worst < cases[c].bound_m);
    }
}

/* Seed 003: the walking disturbances repeat in the angle domain. The mover minus its mean
 * walk, d(alpha) = x(alpha) - L alpha / 2 pi, over cycles 3 and 4 into profile[]; returns
 * the largest change of d from one cycle to the next. */
enum { PROFILE = SAMPLES_PER_CYCLE };
static double disturbance_profile(double tilt_rad, double mismatch_m, double *profile_m)
{
    run_t *r = run_default(STEPPER_MECHANICS_FAST);
    r->cfg.tilt_rad[0] = tilt_rad;
    r->cfg.length_mismatch_m[1] = mismatch_m;
    stepper_t *s = make(r);
    enum { N = 5 * SAMPLES_PER_CYCLE };
    static double x[N];
    drive(s, r, 0.0, 1.0, N, x);
    double step = (x[N - 1] - x[2 * SAMPLES_PER_CYCLE - 1]) / 3.0, worst = 0.0;
    for (int k = 2 * SAMPLES_PER_CYCLE; k < 4 * SAMPLES_PER_CYCLE; k++) {
        double d = x[k] - step * (k + 1) / SAMPLES_PER_CYCLE;
        double d_next = x[k + SAMPLES_PER_CYCLE] - step * (k + 1 + SAMPLES_PER_CYCLE) / SAMPLES_PER_CYCLE;
        worst = fmax(worst, fabs(d_next - d));
        if (k < 3 * SAMPLES_PER_CYCLE)
            profile_m[k - 2 * SAMPLES_PER_CYCLE] = d;
    }
    stepper_destroy(s);
    free(r);
    return worst;
}

static void disturbances_repeat_in_the_angle_domain(void **state)
{
    (void)state;
    static double d0[PROFILE], d1[PROFILE], d2[PROFILE];
    double rep0 = disturbance_profile(0.0, 0.0, d0);
    double rep1 = disturbance_profile(0.05, 0.0, d1);
    double rep2 = disturbance_profile(0.0, 0.1e-6, d2);
    double by_tilt = 0.0, by_mismatch = 0.0;
    for (int k = 0; k < PROFILE; k++) {
        by_tilt = fmax(by_tilt, fabs((d1[k] - d1[0]) - (d0[k] - d0[0])));
        by_mismatch = fmax(by_mismatch, fabs((d2[k] - d2[0]) - (d0[k] - d0[0])));
    }
    print_message(
        "disturbance over a cycle from a 0.05 rad tilt: %.2f nm, from a 0.1 um length mismatch: %.2f nm; "
        "cycle to cycle %.1e, %.1e, %.1e m\n",
        by_tilt * 1e9, by_mismatch * 1e9, rep0, rep1, rep2);
    assert_true(rep0 < 1e-12 && rep1 < 1e-12 && rep2 < 1e-12);
    assert_true(by_tilt > 10e-9 && by_mismatch > 10e-9);
}

/* stepper_step allocates nothing over a walking cycle with slip (this executable links
 * with --wrap=malloc,calloc,realloc: every call from pea's code is counted; SUNDIALS'
 * own, inside its shared libraries, is not seen). */
static void step_does_not_allocate(void **state)
{
    (void)state;
    for (int mech = 0; mech < 2; mech++) {
        run_t *r = run_default((stepper_mechanics_t)mech);
        r->cfg.tilt_rad[0] = 0.2, r->cfg.length_mismatch_m[1] = 0.2e-6;
        long at_create = allocations;
        stepper_t *s = make(r);
        assert_true(allocations > at_create); /* the counter sees stepper_create's */
        long before = allocations;
        drive(s, r, 0.0, 1.0, SAMPLES_PER_CYCLE, NULL);
        assert_int_equal(allocations - before, 0);
        assert_true(stepper_state(s)->dissipated_slip_J > 0.0);
        stepper_destroy(s);
        free(r);
    }
}

/* A harsh drive: every 7 samples all four channels jump to a random voltage in the full
 * range (impacts, slips, lift-offs mid-stroke). cvode locates thousands of transitions and
 * keeps its energy balance; fast, made for waveforms smooth on the scale of a substep,
 * converges to it as its substeps grow. */
static double random_drive(stepper_mechanics_t mechanics, int substeps, double *residual, int64_t *events)
{
    stepper_config_t c;
    stepper_config_default(&c);
    c.mechanics = mechanics, c.substeps_per_sample = substeps;
    c.tilt_rad[0] = 0.1, c.length_mismatch_m[1] = 0.3e-6;
    stepper_t *s = stepper_create(&c, NULL, 0);
    assert_non_null(s);
    uint64_t seed = 12345;
    double u[STEPPER_CHANNELS] = {0};
    for (int k = 0; k < 5000; k++) {
        for (int i = 0; k % 7 == 0 && i < STEPPER_CHANNELS; i++) {
            seed = seed * 6364136223846793005ULL + 1442695040888963407ULL; /* Knuth's LCG */
            u[i] = -150.0 + 300.0 * (double)(seed >> 11) / 9007199254740992.0;
        }
        assert_int_equal(stepper_step(s, u), STEPPER_OK);
    }
    const stepper_state_t *st = stepper_state(s);
    *residual = fabs(st->work_in_J -
                     (st->kinetic_J + st->stored_J + st->dissipated_slip_J + st->dissipated_guide_J)) /
                st->work_in_J;
    *events = st->events;
    double x = st->mover_m;
    stepper_destroy(s);
    return x;
}

static void random_steps_balance_and_fast_converges(void **state)
{
    (void)state;
    double res_cv, res_10, res_400;
    int64_t events, none;
    double x_cv = random_drive(STEPPER_MECHANICS_CVODE, 10, &res_cv, &events);
    double x_10 = random_drive(STEPPER_MECHANICS_FAST, 10, &res_10, &none);
    double x_400 = random_drive(STEPPER_MECHANICS_FAST, 400, &res_400, &none);
    print_message(
        "random full-range steps: cvode %lld events, |residual| / work %.2e; fast |residual| / work "
        "%.2e (10 substeps), %.2e (400); mover %.2f nm from cvode's (10), %.2f nm (400)\n",
        (long long)events, res_cv, res_10, res_400, 1e9 * fabs(x_10 - x_cv), 1e9 * fabs(x_400 - x_cv));
    assert_true(events > 1000);
    assert_true(res_cv < 2e-5);
    assert_true(res_400 < 5e-3 && res_10 > 10.0 * res_400);
    assert_true(fabs(x_400 - x_cv) < 15e-9 && fabs(x_10 - x_cv) > 10.0 * fabs(x_400 - x_cv));
}

static void bad_input_is_refused(void **state)
{
    (void)state;
    stepper_config_t c;
    stepper_config_default(&c);
    c.friction_coefficient = -0.1;
    char why[200] = "";
    assert_null(stepper_create(&c, why, sizeof why));
    assert_string_equal(why, "[stepper] friction_coefficient = -0.1 must be finite and > 0");
    stepper_config_default(&c);
    c.shear.beta_per_V = -1.0;
    assert_null(stepper_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "[stepper] shear_*: beta_per_V + gamma_per_V"));
    stepper_config_default(&c);
    c.shear_hysteresis = STEPPER_HYSTERESIS_PI;
    c.shear_pi.n_play = 2, c.shear_pi.play_threshold[1] = 10.0;
    assert_null(stepper_create(&c, why, sizeof why));
    assert_string_equal(why,
                        "[stepper] shear_play_weight_m_per_V has 1 values, shear_play_threshold_V 2: need "
                        "one weight per play");
    stepper_config_default(&c);
    stepper_t *s = stepper_create(&c, why, sizeof why);
    assert_non_null(s);
    double u[STEPPER_CHANNELS] = {0.0, NAN, 0.0, 0.0};
    assert_int_equal(stepper_step(s, u), STEPPER_E_INPUT);
    assert_int_equal(stepper_state(s)->sample_index, 0);
    double big[STEPPER_CHANNELS] = {400.0, 0.0, 0.0, 0.0};
    assert_int_equal(stepper_step(s, big), STEPPER_OK);
    assert_int_equal(stepper_state(s)->clamped_commands, 1);
    stepper_destroy(s);
    stepper_destroy(NULL);
}

/* A user table: the preset written as CSV reads back to the same waveform; broken tables
 * are refused with the file named. */
static void waveform_tables_load(void **state)
{
    (void)state;
    stepper_waveform_shape_t sh;
    stepper_waveform_shape_default(&sh);
    sh.n_points = 64;
    static stepper_waveform_t wf, back;
    char why[300] = "";
    assert_int_equal(stepper_waveform_seed003(&sh, &wf, why, sizeof why), 0);
    char path[] = "/tmp/test_stepper_XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    FILE *f = fdopen(fd, "w");
    fprintf(f, "# a user table\nalpha_rad,c1_V,c2_V,s1_V,s2_V\n");
    for (int j = 0; j < wf.n_points; j++)
        fprintf(f, "%.17g,%.17g,%.17g,%.17g,%.17g\n", wf.alpha_rad[j], wf.u_V[0][j], wf.u_V[1][j],
                wf.u_V[2][j], wf.u_V[3][j]);
    fclose(f);
    assert_int_equal(stepper_waveform_load(path, &back, why, sizeof why), 0);
    for (double a = -7.0; a < 14.0; a += 0.0137) {
        double u0[4], u1[4];
        stepper_waveform_eval(&wf, a, u0);
        stepper_waveform_eval(&back, a, u1);
        for (int i = 0; i < 4; i++)
            assert_true(fabs(u0[i] - u1[i]) < 1e-12);
    }
    /* interpolation is linear and periodic: halfway between the last point and 2 pi */
    double u[4];
    stepper_waveform_eval(&wf, 0.5 * (wf.alpha_rad[63] + 2.0 * M_PI), u);
    assert_true(fabs(u[STEPPER_S1] - 0.5 * (wf.u_V[STEPPER_S1][63] + wf.u_V[STEPPER_S1][0])) < 1e-12);
    f = fopen(path, "w");
    fprintf(f, "alpha_rad,c1_V,c2_V,s1_V,s2_V\n1,0,0,0,0\n0.5,0,0,0,0\n");
    fclose(f);
    assert_int_equal(stepper_waveform_load(path, &back, why, sizeof why), -1);
    assert_non_null(strstr(why, path));
    assert_non_null(strstr(why, "strictly increasing"));
    unlink(path);
}

/* The committed table (tests/plant/stepper_waveforms.py's numpy version of docs/models.md's
 * table, checked by plant_stepper_waveforms_csv) equals the C preset. */
static void preset_table_equals_the_shape(void **state)
{
    (void)state;
    static stepper_waveform_t file, shape;
    stepper_waveform_shape_t sh;
    stepper_waveform_shape_default(&sh);
    char why[300] = "";
    assert_int_equal(stepper_waveform_seed003(&sh, &shape, why, sizeof why), 0);
    if (stepper_waveform_load(PEA_SOURCE_DIR "/config/stepper/seed003_waveforms.csv", &file, why,
                              sizeof why) != 0)
        fail_msg("%s", why);
    assert_int_equal(file.n_points, shape.n_points);
    double worst = 0.0;
    for (int j = 0; j < file.n_points; j++) {
        worst = fmax(worst, fabs(file.alpha_rad[j] - shape.alpha_rad[j]));
        for (int i = 0; i < STEPPER_CHANNELS; i++)
            worst = fmax(worst, fabs(file.u_V[i][j] - shape.u_V[i][j]));
    }
    print_message("seed003_waveforms.csv against stepper_waveform_seed003: max difference %.2e\n", worst);
    assert_true(worst < 1e-11);
}

static void preset_file_loads(void **state)
{
    (void)state;
    stepper_config_t c, d;
    stepper_config_default(&c);
    stepper_config_default(&d);
    char why[300] = "";
    if (stepper_config_load(PEA_SOURCE_DIR "/config/stepper/seed003.ini", &c, why, sizeof why) != 0)
        fail_msg("%s", why);
    /* the preset states the defaults (docs/models.md's table) */
    assert_memory_equal(&c, &d, sizeof c);
    assert_int_equal(stepper_config_load("/nonexistent.ini", &c, why, sizeof why), -1);
    /* print reads back: every key, changed from its default */
    char path[] = "/tmp/test_stepper_ini_XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    FILE *f = fdopen(fd, "w");
    d.mechanics = STEPPER_MECHANICS_CVODE, d.hysteresis_enabled = false, d.substeps_per_sample = 7;
    d.tilt_rad[1] = 0.0123456789012345, d.shear.gamma_per_V = 0.00123, d.length_mismatch_m[0] = 1.5e-7;
    stepper_config_print(f, &d);
    fclose(f);
    stepper_config_default(&c);
    if (stepper_config_load(path, &c, why, sizeof why) != 0)
        fail_msg("%s", why);
    assert_memory_equal(&c, &d, sizeof c);
    size_t n_keys = 0;
    stepper_config_keys(&n_keys);
    assert_int_equal(n_keys, 36);
    /* a bad value is refused with the file and the key named */
    f = fopen(path, "w");
    fprintf(f, "[stepper]\nfriction_coefficient = -1\n");
    fclose(f);
    assert_int_equal(stepper_config_load(path, &c, why, sizeof why), -1);
    char expect[300];
    snprintf(expect, sizeof expect, "%s: [stepper] friction_coefficient = -1 must be finite and > 0", path);
    assert_string_equal(why, expect);
    f = fopen(path, "w");
    fprintf(f, "[stepper]\nfriction = 0.3\n");
    fclose(f);
    assert_int_equal(stepper_config_load(path, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, ":2:"));
    unlink(path);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(walks_at_the_closed_form_step_length),
        cmocka_unit_test(step_length_follows_each_term),
        cmocka_unit_test(stands_still_at_constant_angle),
        cmocka_unit_test(phases_emerge_from_the_waveforms),
        cmocka_unit_test(energy_balances),
        cmocka_unit_test(fast_agrees_with_the_cvode_reference),
        cmocka_unit_test(disturbances_repeat_in_the_angle_domain),
        cmocka_unit_test(random_steps_balance_and_fast_converges),
        cmocka_unit_test(step_does_not_allocate),
        cmocka_unit_test(bad_input_is_refused),
        cmocka_unit_test(waveform_tables_load),
        cmocka_unit_test(preset_table_equals_the_shape),
        cmocka_unit_test(preset_file_loads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
