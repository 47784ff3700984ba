/* PI/PID against sequences computed by hand (the arithmetic is in the comments). */
#include "pea_test.h"

#include "pid.h"

static pid_config_t pi_config(void)
{
    pid_config_t c;
    pid_config_default(&c);
    c.kp_V_per_m = 2.0;
    c.ki_V_per_m_s = 10.0;
    c.sample_period_s = 0.1;  /* ki T = 1 */
    c.u_min_V = -100.0;
    c.u_max_V = 100.0;
    return c;
}

static void pi_sequence_by_hand(void **state)
{
    (void)state;
    pid_config_t c = pi_config();
    pid_controller_t pid;
    assert_int_equal(pid_init(&pid, &c), 0);
    /* e: 1, 2, -1, 0.5 ; i_k = i_{k-1} + 1 * e_k ; u = 2 e + i
     * k0: i = 1,   u = 2 + 1   = 3
     * k1: i = 3,   u = 4 + 3   = 7
     * k2: i = 2,   u = -2 + 2  = 0
     * k3: i = 2.5, u = 1 + 2.5 = 3.5 */
    const double e[] = {1.0, 2.0, -1.0, 0.5}, u[] = {3.0, 7.0, 0.0, 3.5};
    for (int k = 0; k < 4; k++) {
        pid_output_t out = pid_step(&pid, e[k], 0.0);
        assert_near(out.u_V, u[k], 1e-12);
        assert_int_equal(out.saturated, 0);
    }
    /* The feedforward adds, and u_fb excludes it. */
    pid_output_t out = pid_step(&pid, 0.0, 10.0); /* i = 2.5, u = 10 + 0 + 2.5 */
    assert_near(out.u_V, 12.5, 1e-12);
    assert_near(out.u_fb_V, 2.5, 1e-12);
}

static void saturation_and_anti_windup(void **state)
{
    (void)state;
    pid_config_t c = pi_config();
    c.u_max_V = 5.0;
    pid_controller_t pid;
    pid_init(&pid, &c);
    /* k0: e = 2: i = 2, u = 4 + 2 = 6 -> 5 (saturated, e > 0: i stays 0)
     * k1: e = 2: i candidate 0 + 2 = 2, u = 6 -> 5, i stays 0
     * k2: e = -1: i = -1, u = -2 - 1 = -3 (inside, integrates)
     * Without anti-windup k2 would give i = 2 + 2 - 1 = 3, u = 1. */
    pid_output_t o0 = pid_step(&pid, 2.0, 0.0);
    assert_near(o0.u_V, 5.0, 1e-12);
    assert_int_equal(o0.saturated, 1);
    pid_output_t o1 = pid_step(&pid, 2.0, 0.0);
    assert_near(o1.u_V, 5.0, 1e-12);
    assert_near(pid.integral_V, 0.0, 1e-12);
    pid_output_t o2 = pid_step(&pid, -1.0, 0.0);
    assert_near(o2.u_V, -3.0, 1e-12);
    assert_int_equal(o2.saturated, 0);
    /* At the lower limit, a negative error does not wind the integrator down. */
    c.u_min_V = -1.0;
    pid_init(&pid, &c);
    pid_output_t o3 = pid_step(&pid, -3.0, 0.0); /* i cand -3, u = -6 - 3 = -9 -> -1 */
    assert_near(o3.u_V, -1.0, 1e-12);
    assert_int_equal(o3.saturated, -1);
    assert_near(pid.integral_V, 0.0, 1e-12);
}

static void derivative_with_filter(void **state)
{
    (void)state;
    pid_config_t c;
    pid_config_default(&c);
    c.kd_V_s_per_m = 0.5;
    c.derivative_filter_s = 0.1;
    c.sample_period_s = 0.1;  /* a = tau / (tau + T) = 0.5 */
    c.u_min_V = -100.0;
    c.u_max_V = 100.0;
    pid_controller_t pid;
    pid_init(&pid, &c);
    /* e: 0, 1, 1, 1. raw d = kd (e_k - e_{k-1}) / T: -, 5, 0, 0
     * filtered: 0, 0.5*0 + 0.5*5 = 2.5, 1.25, 0.625 */
    const double e[] = {0.0, 1.0, 1.0, 1.0}, u[] = {0.0, 2.5, 1.25, 0.625};
    for (int k = 0; k < 4; k++)
        assert_near(pid_step(&pid, e[k], 0.0).u_V, u[k], 1e-12);
}

static void rejects_bad_config(void **state)
{
    (void)state;
    pid_config_t c = pi_config();
    pid_controller_t pid;
    c.u_min_V = 200.0;
    assert_int_equal(pid_init(&pid, &c), -1);
    c = pi_config();
    c.kp_V_per_m = NAN;
    assert_int_equal(pid_init(&pid, &c), -1);
    c = pi_config();
    c.sample_period_s = 0.0;
    assert_int_equal(pid_init(&pid, &c), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(pi_sequence_by_hand),
        cmocka_unit_test(saturation_and_anti_windup),
        cmocka_unit_test(derivative_with_filter),
        cmocka_unit_test(rejects_bad_config),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
