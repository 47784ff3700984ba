/* control_law: modes, multirate and the ARX model conversion, against hand sums. */
#include "pea_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "control_law.h"
#include "linear_model.h"

static void arx_is_the_difference_equation(void **state)
{
    (void)state;
    /* y(k) = 0.5 y(k-1) - 0.1 y(k-2) + 2 u(k-1) + 0.3 u(k-2), simulated directly and
     * through the observer canonical form from rest, for an arbitrary input. */
    const double a[2] = {0.5, -0.1}, b[2] = {2.0, 0.3};
    linear_model_t m;
    assert_int_equal(linear_model_from_arx(2, a, 2, b, &m), 0);
    double x[2] = {0, 0}, y1 = 0, y2 = 0, u1 = 0, u2 = 0;
    for (int k = 0; k < 50; k++) {
        double u = sin(0.3 * k) + (k % 7 == 0);
        double y_arx = a[0] * y1 + a[1] * y2 + b[0] * u1 + b[1] * u2;
        double y_ss = m.C[0] * x[0] + m.C[1] * x[1];
        assert_near(y_ss, y_arx, 1e-12);
        double n0 = m.A[0] * x[0] + m.A[1] * x[1] + m.B[0] * u,
               n1 = m.A[2] * x[0] + m.A[3] * x[1] + m.B[1] * u;
        x[0] = n0;
        x[1] = n1;
        y2 = y1;
        y1 = y_arx;
        u2 = u1;
        u1 = u;
    }
    assert_int_equal(linear_model_from_arx(0, NULL, 0, b, &m), -1);
}

static void model_file(void **state)
{
    (void)state;
    char path[] = "/tmp/pea_test_model_XXXXXX", why[256];
    int fd = mkstemp(path);
    FILE *f = fdopen(fd, "w");
    fputs("[model]\nkind = arx\na =\nb = 1.5\nsample_period_s = 1e-3\n", f);
    fclose(f);
    linear_model_t m;
    assert_int_equal(linear_model_load(path, &m, why, sizeof why), 0);
    assert_int_equal(m.n_state, 1);
    assert_near(m.A[0], 0.0, 0.0);
    assert_near(m.B[0], 1.5, 0.0);
    f = fopen(path, "w");
    fputs(
        "[model]\nkind = state-space\nn_state = 2\nA = 1, 2, 3\nB = 1, 0\nC = 1, 0\nsample_period_s = 1e-3\n",
        f);
    fclose(f);
    assert_int_equal(linear_model_load(path, &m, why, sizeof why), -1); /* A has 3 of 4 */
    unlink(path);
}

static control_law_config_t pi_law(void)
{
    control_law_config_t c;
    control_law_config_default(&c);
    c.sample_period_s = 0.1;
    c.pid.kp_V_per_m = 2.0;
    c.pid.ki_V_per_m_s = 10.0;
    c.pid.u_min_V = -100.0;
    c.pid.u_max_V = 100.0;
    c.reference.kind = REFERENCE_STEP;
    c.reference.min_m = 1.0; /* r = 1 from t = 0 */
    c.reference.max_m = 1.0;
    return c;
}

static void multirate_holds_feedback(void **state)
{
    (void)state;
    /* N = 2, PI at period 0.2 s (ki N T = 2), y = 0 so e = 1 always:
     * k0: i = 2, u_fb = 2 + 2 = 4; k1: held 4; k2: i = 4, u_fb = 6; k3: held 6.
     * Linear feedforward u_ff = r / 0.5 = 2 every sample: u = 6, 6, 8, 8. */
    control_law_config_t c = pi_law();
    c.mode = CONTROL_MODE_FF_FB;
    c.feedback_decimation = 2;
    c.feedforward.model = FEEDFORWARD_LINEAR;
    c.feedforward.gain_m_per_V = 0.5;
    char why[256];
    control_law_t *law = control_law_create(&c, why, sizeof why);
    if (!law)
        fail_msg("%s", why);
    const double u[] = {6, 6, 8, 8}, ufb[] = {4, 4, 6, 6};
    const bool ran[] = {true, false, true, false};
    for (int k = 0; k < 4; k++) {
        control_output_t o;
        assert_int_equal(control_law_step(law, k, 0.1 * k, 0.0, &o), 0);
        assert_near(o.u_V, u[k], 1e-12);
        assert_near(o.u_fb_V, ufb[k], 1e-12);
        assert_near(o.u_ff_V, 2.0, 1e-12);
        assert_int_equal(o.feedback_ran, ran[k]);
    }
    assert_int_equal(control_law_status_mode(law), 3);
    /* A new run starts from zero again; a bumpless kp change is passed to the PID. */
    control_law_reset(law);
    control_output_t o;
    control_law_step(law, 0, 0.0, 0.0, &o);
    assert_near(o.u_V, 6.0, 1e-12);
    assert_int_equal(control_law_set_parameter(law, "kp_V_per_m", 3.0), 0);
    assert_int_equal(control_law_set_parameter(law, "nope", 3.0), PID_E_UNKNOWN);
    control_law_step(law, 1, 0.1, 0.0, &o); /* held */
    assert_near(o.u_V, 6.0, 1e-12);
    assert_int_equal(control_law_step(law, 2, 0.2, NAN, &o), -1);
    control_law_destroy(law);
}

static void feedforward_and_reference_change_at_run_time(void **state)
{
    (void)state;
    /* ff+fb, N = 1, T = 0.1 s (ki T = 1), kp = 2, r = 1, y = 0.5 so e = 0.5, linear gain 0.5:
     * k0: u_ff = 2, i = 0.5, u_fb = 1 + 0.5 = 1.5, u = 3.5.
     * gain 0.5 -> 0.25: u_ff at r = 1 steps by 2; bumpless, i = 0.5 - 2 = -1.5.
     * k1: u_ff = 4, i = -1.5 + 0.5 = -1, u_fb = 1 - 1 = 0, u = 4: what the old gain gave
     * (u_ff 2, i 1, u_fb 2), not 4 + 2 = 6. */
    control_law_config_t c = pi_law();
    c.mode = CONTROL_MODE_FF_FB;
    c.feedforward.model = FEEDFORWARD_LINEAR;
    c.feedforward.gain_m_per_V = 0.5;
    char why[256];
    control_law_t *law = control_law_create(&c, why, sizeof why);
    if (!law)
        fail_msg("%s", why);
    control_output_t o;
    assert_int_equal(control_law_step(law, 0, 0.0, 0.5, &o), 0);
    assert_near(o.u_V, 3.5, 1e-12);
    assert_int_equal(control_law_set_parameter(law, "gain_m_per_V", 0.25), 0);
    assert_int_equal(control_law_set_parameter(law, "gain_m_per_V", -1.0), PID_E_VALUE);
    assert_int_equal(control_law_step(law, 1, 0.1, 0.5, &o), 0);
    assert_near(o.u_ff_V, 4.0, 1e-12);
    assert_near(o.u_V, 4.0, 1e-12);
    /* The reference's level: r = 2 from the next sample (u_ff = 8); a tighter u_max_V
     * clamps the command of every mode. */
    assert_int_equal(control_law_set_parameter(law, "max_m", 2.0), 0);
    assert_int_equal(control_law_set_parameter(law, "max_m", NAN), PID_E_VALUE);
    assert_int_equal(control_law_set_parameter(law, "u_max_V", 5.0), 0);
    assert_int_equal(control_law_step(law, 2, 0.2, 0.5, &o), 0);
    assert_near(o.r_m, 2.0, 1e-12);
    assert_near(o.u_V, 5.0, 1e-12);
    control_law_destroy(law);
    /* Feedforward alone: u moves with the gain; a law without feedforward has no gain. */
    c.mode = CONTROL_MODE_FF;
    law = control_law_create(&c, why, sizeof why);
    assert_non_null(law);
    assert_int_equal(control_law_step(law, 0, 0.0, 0.5, &o), 0);
    assert_near(o.u_V, 2.0, 1e-12);
    assert_int_equal(control_law_set_parameter(law, "gain_m_per_V", 0.25), 0);
    assert_int_equal(control_law_set_parameter(law, "u_max_V", 3.0), 0);
    assert_int_equal(control_law_step(law, 1, 0.1, 0.5, &o), 0);
    assert_near(o.u_V, 3.0, 1e-12);
    control_law_destroy(law);
    c.mode = CONTROL_MODE_FB;
    law = control_law_create(&c, why, sizeof why);
    assert_non_null(law);
    assert_int_equal(control_law_set_parameter(law, "gain_m_per_V", 0.25), PID_E_UNKNOWN);
    control_law_destroy(law);
}

static void mpc_mode_one_step_ahead(void **state)
{
    (void)state;
    /* Model y(k+1) = 1.5e-6 u_d(k), driver gain 10, horizon 1: u_d = (r - d) / 1.5e-6
     * with d = y - 0 at the first sample; r(k+1) = 3 um, y = 0: u_d = 2 V, u = 20 V. */
    char path[] = "/tmp/pea_test_law_model_XXXXXX";
    int fd = mkstemp(path);
    FILE *f = fdopen(fd, "w");
    fputs("[model]\nkind = arx\nb = 1.5e-7\nsample_period_s = 0.1\n", f); /* per actuator V */
    fclose(f);
    control_law_config_t c = pi_law();
    c.mode = CONTROL_MODE_MPC;
    c.reference.min_m = c.reference.max_m = 3e-6;
    c.pid.u_min_V = 0.0;
    c.pid.u_max_V = 150.0;
    snprintf(c.mpc.model_file, sizeof c.mpc.model_file, "%s", path);
    c.mpc.prediction_horizon = c.mpc.control_horizon = 1;
    c.mpc.driver_gain = 10.0;
    char why[256];
    control_law_t *law = control_law_create(&c, why, sizeof why);
    if (!law)
        fail_msg("%s", why);
    control_output_t o;
    assert_int_equal(control_law_step(law, 0, 0.0, 0.0, &o), 0);
    assert_near(o.u_V, 20.0, 1e-9);
    assert_int_equal(control_law_status_mode(law), 4);
    control_law_destroy(law);
    c.sample_period_s = 0.05; /* the model is for 0.1 s: refused */
    assert_null(control_law_create(&c, why, sizeof why));
    assert_non_null(strstr(why, "is for 0.1 s"));
    unlink(path);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(arx_is_the_difference_equation),
        cmocka_unit_test(model_file),
        cmocka_unit_test(multirate_holds_feedback),
        cmocka_unit_test(feedforward_and_reference_change_at_run_time),
        cmocka_unit_test(mpc_mode_one_step_ahead),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
