/* supervisor: clamp, slew, NaN, the watchdog ramp in simulated time, sensor silence,
 * the arming handshake and its events. Expected values are worked out by hand from
 * the configuration (T = 1 ms, slew 15 V per period, ramp 1.5 V per period). */
#include "pea_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "supervisor.h"

typedef struct {
    char codes[32][32];
    int n;
} events_t;

static void on_event(void *ctx, int severity, const char *code, const char *text)
{
    (void)severity;
    (void)text;
    events_t *e = ctx;
    if (e->n < 32)
        snprintf(e->codes[e->n++], sizeof e->codes[0], "%s", code);
}

static bool has_event(const events_t *e, const char *code)
{
    for (int i = 0; i < e->n; i++)
        if (strcmp(e->codes[i], code) == 0)
            return true;
    return false;
}

typedef struct {
    supervisor_t *sup;
    events_t ev;
    int64_t t_us;
} fixture_t;

static int setup(void **state)
{
    fixture_t *f = calloc(1, sizeof *f);
    supervisor_config_t c;
    supervisor_config_default(&c);
    c.on_event = on_event;
    c.event_ctx = &f->ev;
    f->sup = supervisor_create(&c, 0, NULL, 0);
    assert_non_null(f->sup);
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fixture_t *f = *state;
    supervisor_destroy(f->sup);
    free(f);
    return 0;
}

/* One period: a sensor sample, optionally a command, then the tick. */
static void period(fixture_t *f, bool command, double v)
{
    f->t_us += 1000;
    supervisor_sensor(f->sup, f->t_us);
    if (command)
        supervisor_command(f->sup, f->t_us, v, true);
    supervisor_tick(f->sup, f->t_us);
}

static const supervisor_status_t *st(fixture_t *f) { return supervisor_status(f->sup); }

static void arm(fixture_t *f)
{
    period(f, true, 0.0);
    assert_int_equal(supervisor_arm(f->sup, f->t_us, true), SUP_OK);
    assert_int_equal(st(f)->state, SUP_ARMED);
}

static void starts_disarmed_and_ignores_commands(void **state)
{
    fixture_t *f = *state;
    assert_int_equal(st(f)->state, SUP_DISARMED);
    f->t_us += 1000;
    assert_int_equal(supervisor_command(f->sup, f->t_us, 50.0, true), SUP_IGNORED);
    assert_near(st(f)->setpoint_V, 0.0, 0.0);
    assert_false(st(f)->enable);
}

static void arming_handshake(void **state)
{
    fixture_t *f = *state;
    /* No command yet: refused. */
    assert_int_equal(supervisor_arm(f->sup, 0, true), SUP_E_NO_COMMAND);
    assert_true(has_event(&f->ev, "arm_refused"));
    /* A command but no sensor sample: refused. */
    supervisor_command(f->sup, 1000, 0.0, true);
    assert_int_equal(supervisor_arm(f->sup, 1000, true), SUP_E_NO_SENSOR);
    /* Both, recent: armed, with an event. */
    supervisor_sensor(f->sup, 2000);
    assert_int_equal(supervisor_arm(f->sup, 2000, true), SUP_OK);
    assert_int_equal(st(f)->state, SUP_ARMED);
    assert_true(has_event(&f->ev, "armed"));
    /* A command older than N = 20 periods does not count. */
    fixture_t g = {0};
    supervisor_config_t c;
    supervisor_config_default(&c);
    g.sup = supervisor_create(&c, 0, NULL, 0);
    supervisor_command(g.sup, 0, 0.0, true);
    supervisor_sensor(g.sup, 21000);
    assert_int_equal(supervisor_arm(g.sup, 21000, true), SUP_E_NO_COMMAND);
    supervisor_destroy(g.sup);
}

static void clamp_and_slew(void **state)
{
    fixture_t *f = *state;
    arm(f);
    /* 1e6 V: limited to +15 V per 1 ms period (slew 1.5e4 V/s), up to max_V = 150 V. */
    for (int k = 1; k <= 12; k++) {
        period(f, true, 1e6);
        const double want = k * 15.0 < 150.0 ? k * 15.0 : 150.0;
        assert_near(st(f)->setpoint_V, want, 1e-9);
    }
    /* -20 V: down 15 V per period to min_V = 0. */
    for (int k = 1; k <= 11; k++)
        period(f, true, -20.0);
    assert_near(st(f)->setpoint_V, 0.0, 1e-9);
    assert_true(st(f)->limited >= 23);
    /* Within the slew: applied exactly. */
    period(f, true, 7.25);
    assert_near(st(f)->setpoint_V, 7.25, 1e-12);
    /* Two commands in one period: dt = 0.5 ms allows only 7.5 V. */
    f->t_us += 500;
    supervisor_command(f->sup, f->t_us, 100.0, true);
    assert_near(st(f)->setpoint_V, 14.75, 1e-9);
}

static void limits_change_while_armed(void **state)
{
    fixture_t *f = *state;
    arm(f);
    for (int k = 0; k < 12; k++)
        period(f, true, 100.0); /* 15 V per period up to 100 V */
    assert_near(st(f)->setpoint_V, 100.0, 1e-9);
    char why[200];
    /* max_V 90: the next commands are clamped to it (the setpoint moves down at the slew). */
    assert_int_equal(supervisor_set_parameter(f->sup, "max_V", 90.0, why, sizeof why), SUP_OK);
    period(f, true, 100.0);
    assert_near(st(f)->setpoint_V, 90.0, 1e-9);
    /* slew 5e3 V/s: 5 V per period. */
    assert_int_equal(supervisor_set_parameter(f->sup, "slew_V_per_s", 5e3, why, sizeof why), SUP_OK);
    period(f, true, 0.0);
    assert_near(st(f)->setpoint_V, 85.0, 1e-9);
    /* What supervisor_config_check refuses is refused, nothing changed. */
    assert_int_equal(supervisor_set_parameter(f->sup, "min_V", 95.0, why, sizeof why), SUP_E_CONFIG);
    assert_non_null(strstr(why, "min_V < max_V"));
    assert_int_equal(supervisor_set_parameter(f->sup, "safe_V", 1.0, why, sizeof why), SUP_E_CONFIG);
    period(f, true, 200.0);
    assert_near(st(f)->setpoint_V, 90.0, 1e-9);
}

static void non_finite_faults(void **state)
{
    fixture_t *f = *state;
    arm(f);
    for (int k = 0; k < 4; k++)
        period(f, true, 60.0);  /* 15, 30, 45, 60 V */
    assert_near(st(f)->setpoint_V, 60.0, 1e-9);
    f->t_us += 1000;
    assert_int_equal(supervisor_command(f->sup, f->t_us, NAN, true), SUP_E_NON_FINITE);
    assert_int_equal(st(f)->state, SUP_FAULT);
    assert_true(has_event(&f->ev, "non_finite_command"));
    /* Later commands are ignored; the output ramps 1.5 V per period to 0: 40 periods. */
    for (int k = 1; k <= 40; k++) {
        period(f, true, 100.0);
        assert_near(st(f)->setpoint_V, 60.0 - 1.5 * k, 1e-9);
    }
    assert_false(st(f)->enable);
    assert_true(has_event(&f->ev, "safe_reached"));
    assert_int_equal(st(f)->state, SUP_FAULT);
    /* Infinity too. */
    assert_int_equal(supervisor_command(f->sup, f->t_us, -INFINITY, true), SUP_E_NON_FINITE);
    /* Explicit re-arm clears the fault. */
    assert_int_equal(supervisor_arm(f->sup, f->t_us, true), SUP_OK);
    assert_int_equal(st(f)->state, SUP_ARMED);
}

static void watchdog_ramp_timing(void **state)
{
    fixture_t *f = *state;
    arm(f);
    for (int k = 0; k < 10; k++)
        period(f, true, 150.0);   /* 15 V per period: 150 V after 10 */
    assert_near(st(f)->setpoint_V, 150.0, 1e-9);
    const int64_t t_last_us = f->t_us;
    /* No command: armed while now - t_last <= N T = 20 ms; the trip is at the 21st period. */
    int k = 0;
    while (st(f)->state == SUP_ARMED) {
        period(f, false, 0.0);
        k++;
        assert_true(k <= 21);
    }
    assert_int_equal(k, 21);
    assert_int_equal(f->t_us - t_last_us, 21000);
    assert_int_equal(st(f)->state, SUP_RAMPING);
    assert_true(has_event(&f->ev, "command_timeout"));
    /* The trip tick already takes the first step: 150 - 1.5 V. Then 1.5 V per period
     * (ramp 1500 V/s x 1 ms): 150 V / 1.5 V = 100 steps in all, never faster. */
    assert_near(st(f)->setpoint_V, 148.5, 1e-9);
    double prev = st(f)->setpoint_V;
    int steps = 1;
    while (st(f)->state == SUP_RAMPING) {
        period(f, true, 150.0);  /* commands while ramping do not re-arm */
        assert_true(prev - st(f)->setpoint_V <= 1.5 + 1e-9);
        prev = st(f)->setpoint_V;
        steps++;
        assert_true(steps <= 100);
    }
    assert_int_equal(steps, 100);
    assert_int_equal(st(f)->state, SUP_DISARMED);
    assert_near(st(f)->setpoint_V, 0.0, 1e-12);
    assert_false(st(f)->enable);
    assert_true(has_event(&f->ev, "safe_reached"));
    /* Stays disarmed under valid commands until re-armed. */
    for (int i = 0; i < 50; i++)
        period(f, true, 80.0);
    assert_int_equal(st(f)->state, SUP_DISARMED);
    assert_near(st(f)->setpoint_V, 0.0, 0.0);
}

static void late_ticks_never_step_more_than_a_period(void **state)
{
    fixture_t *f = *state;
    arm(f);
    for (int k = 0; k < 10; k++)
        period(f, true, 150.0);
    supervisor_arm(f->sup, f->t_us, false); /* disarm request: ramp */
    assert_int_equal(st(f)->state, SUP_RAMPING);
    assert_true(has_event(&f->ev, "disarm_requested"));
    /* A tick 50 ms late moves one period's worth (1.5 V), not 75 V. */
    f->t_us += 50000;
    supervisor_tick(f->sup, f->t_us);
    assert_near(st(f)->setpoint_V, 148.5, 1e-9);
}

static void sensor_silence(void **state)
{
    fixture_t *f = *state;
    arm(f);
    for (int k = 1; k <= 21; k++) {
        f->t_us += 1000;
        supervisor_command(f->sup, f->t_us, 30.0, true);
        supervisor_tick(f->sup, f->t_us);
    }
    assert_int_equal(st(f)->state, SUP_RAMPING);
    assert_true(has_event(&f->ev, "sensor_silence"));
}

static void auto_arm_once(void **state)
{
    (void)state;
    events_t ev = {0};
    supervisor_config_t c;
    supervisor_config_default(&c);
    c.auto_arm = true;
    c.on_event = on_event;
    c.event_ctx = &ev;
    supervisor_t *s = supervisor_create(&c, 0, NULL, 0);
    int64_t t = 0;
    supervisor_tick(s, t);
    assert_int_equal(supervisor_status(s)->state, SUP_DISARMED); /* nothing received yet */
    t += 1000;
    supervisor_sensor(s, t);
    supervisor_command(s, t, 0.0, true);
    supervisor_tick(s, t);
    assert_int_equal(supervisor_status(s)->state, SUP_ARMED);
    /* Trip, ramp to safe: no second auto-arm. */
    for (int k = 0; k < 200; k++) {
        t += 1000;
        supervisor_sensor(s, t);
        supervisor_tick(s, t);
    }
    assert_int_equal(supervisor_status(s)->state, SUP_DISARMED);
    for (int k = 0; k < 10; k++) {
        t += 1000;
        supervisor_sensor(s, t);
        supervisor_command(s, t, 10.0, true);
        supervisor_tick(s, t);
    }
    assert_int_equal(supervisor_status(s)->state, SUP_DISARMED);
    supervisor_destroy(s);
}

static void config_checked(void **state)
{
    (void)state;
    supervisor_config_t c;
    supervisor_config_default(&c);
    char why[200];
    c.safe_V = 200.0;
    assert_int_equal(supervisor_config_check(&c, why, sizeof why), SUP_E_CONFIG);
    assert_non_null(strstr(why, "safe_V"));
    supervisor_config_default(&c);
    c.ramp_V_per_s = NAN;
    assert_int_equal(supervisor_config_check(&c, why, sizeof why), SUP_E_CONFIG);
    assert_null(supervisor_create(&c, 0, why, sizeof why));
    assert_string_equal(why, "[supervisor] slew_V_per_s and ramp_V_per_s must be > 0");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(starts_disarmed_and_ignores_commands, setup, teardown),
        cmocka_unit_test_setup_teardown(arming_handshake, setup, teardown),
        cmocka_unit_test_setup_teardown(clamp_and_slew, setup, teardown),
        cmocka_unit_test_setup_teardown(limits_change_while_armed, setup, teardown),
        cmocka_unit_test_setup_teardown(non_finite_faults, setup, teardown),
        cmocka_unit_test_setup_teardown(watchdog_ramp_timing, setup, teardown),
        cmocka_unit_test_setup_teardown(late_ticks_never_step_more_than_a_period, setup, teardown),
        cmocka_unit_test_setup_teardown(sensor_silence, setup, teardown),
        cmocka_unit_test(auto_arm_once),
        cmocka_unit_test(config_checked),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
