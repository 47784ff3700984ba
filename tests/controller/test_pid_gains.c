/* PID: saturation, anti-windup and bumpless run-time gain changes against sequences
 * computed by hand (the arithmetic is in the comments). */
#include "pea_test.h"

#include "pid.h"

static pid_config_t pi_config(void)
{
    pid_config_t c;
    pid_config_default(&c);
    c.kp_V_per_m = 2.0;
    c.ki_V_per_m_s = 10.0;
    c.sample_period_s = 0.1; /* ki T = 1 */
    c.u_min_V = 0.0;
    c.u_max_V = 10.0;
    return c;
}

static void saturation_then_recovery(void **state)
{
    (void)state;
    pid_config_t c = pi_config();
    pid_controller_t pid;
    assert_int_equal(pid_init(&pid, &c), 0);
    /* e: 3, 3, 3, -1, -1 ; u = 2 e + i, i integrates only when not pushing outward
     * k0: i cand 3, u = 6 + 3 = 9 inside      -> i = 3, u = 9
     * k1: i cand 6, u = 6 + 6 = 12 -> 10 sat  -> i stays 3
     * k2: same as k1                          -> u = 10, i = 3
     * k3: i cand 2, u = -2 + 2 = 0 inside (at 0, not below) -> i = 2, u = 0
     * k4: i cand 1, u = -2 + 1 = -1 -> 0 sat low, e < 0 -> i stays 2
     * Without anti-windup k3 would be i = 3+3+3-1 = 8, u = 6 (a windup overshoot). */
    const double e[] = {3, 3, 3, -1, -1}, u[] = {9, 10, 10, 0, 0}, i[] = {3, 3, 3, 2, 2};
    const int sat[] = {0, 1, 1, 0, -1};
    for (int k = 0; k < 5; k++) {
        pid_output_t o = pid_step(&pid, e[k], 0.0);
        assert_near(o.u_V, u[k], 1e-12);
        assert_int_equal(o.saturated, sat[k]);
        assert_near(pid.integral_V, i[k], 1e-12);
    }
}

static void feedforward_counts_in_the_limits(void **state)
{
    (void)state;
    pid_config_t c = pi_config();
    pid_controller_t pid;
    pid_init(&pid, &c);
    /* u_ff = 8, e = 1: i = 1, u = 8 + 2 + 1 = 11 -> 10, e > 0: i stays 0; u_fb = 2. */
    pid_output_t o = pid_step(&pid, 1.0, 8.0);
    assert_near(o.u_V, 10.0, 1e-12);
    assert_near(o.u_fb_V, 2.0, 1e-12);
    assert_near(pid.integral_V, 0.0, 1e-12);
}

static void bumpless_gain_change(void **state)
{
    (void)state;
    pid_config_t c = pi_config();
    c.u_min_V = -100.0;
    c.u_max_V = 100.0;
    pid_controller_t pid;
    pid_init(&pid, &c);
    /* k0: e = 1: i = 1, u = 3.
     * kp 2 -> 4 with e(k-1) = 1: i = 1 + (2 - 4) 1 = -1, so 4 e + i = 3 still.
     * k1: e = 1: i = -1 + 1 = 0, u = 4 + 0 = 4 -- the old law also gives 2 + 2 = 4:
     *     no bump. Without the rescaling: i = 2, u = 4 + 2 = 6. */
    assert_near(pid_step(&pid, 1.0, 0.0).u_V, 3.0, 1e-12);
    assert_int_equal(pid_set_parameter(&pid, "kp_V_per_m", 4.0), PID_OK);
    assert_near(pid.integral_V, -1.0, 1e-12);
    assert_near(pid_step(&pid, 1.0, 0.0).u_V, 4.0, 1e-12);
    /* ki 10 -> 20 (ki T = 2): the integral is in volts, so it is already bumpless.
     * k2: e = 0.5: i = 0 + 2 * 0.5 = 1, u = 4 * 0.5 + 1 = 3. */
    assert_int_equal(pid_set_parameter(&pid, "ki_V_per_m_s", 20.0), PID_OK);
    assert_near(pid_step(&pid, 0.5, 0.0).u_V, 3.0, 1e-12);
    /* kd 0 -> 0.1 with the filter off: the derivative starts from 0, i unchanged.
     * k3: e = 0.5: raw d = 0.1 (0.5 - 0.5) / 0.1 = 0; i = 1 + 1 = 2; u = 2 + 2 = 4. */
    assert_int_equal(pid_set_parameter(&pid, "kd_V_s_per_m", 0.1), PID_OK);
    assert_near(pid_step(&pid, 0.5, 0.0).u_V, 4.0, 1e-12);
    /* k4: e = 1.5: raw d = 0.1 * 1 / 0.1 = 1; i = 2 + 3 = 5; u = 6 + 5 + 1 = 12.
     * kd 0.1 -> 0.2 doubles d (1 -> 2) and takes 1 from i: 4 * 1.5 + 4 + 2 = 12. */
    assert_near(pid_step(&pid, 1.5, 0.0).u_V, 12.0, 1e-12);
    assert_int_equal(pid_set_parameter(&pid, "kd_V_s_per_m", 0.2), PID_OK);
    assert_near(pid.derivative_V, 2.0, 1e-12);
    assert_near(pid.integral_V, 4.0, 1e-12);
}

static void refuses_bad_parameters(void **state)
{
    (void)state;
    pid_config_t c = pi_config();
    pid_controller_t pid;
    pid_init(&pid, &c);
    pid_step(&pid, 1.0, 0.0);
    double i_before = pid.integral_V;
    assert_int_equal(pid_set_parameter(&pid, "kp", 1.0), PID_E_UNKNOWN);
    assert_int_equal(pid_set_parameter(&pid, "kp_V_per_m", NAN), PID_E_VALUE);
    assert_int_equal(pid_set_parameter(&pid, "u_max_V", -5.0), PID_E_VALUE); /* below u_min */
    assert_int_equal(pid_set_parameter(&pid, "derivative_filter_s", -1.0), PID_E_VALUE);
    assert_near(pid.cfg.kp_V_per_m, 2.0, 0.0);
    assert_near(pid.integral_V, i_before, 0.0);
    assert_int_equal(pid_set_parameter(&pid, "u_max_V", 5.0), PID_OK);
    assert_near(pid_step(&pid, 10.0, 0.0).u_V, 5.0, 0.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(saturation_then_recovery),
        cmocka_unit_test(feedforward_counts_in_the_limits),
        cmocka_unit_test(bumpless_gain_change),
        cmocka_unit_test(refuses_bad_parameters),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
