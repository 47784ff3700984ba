/* Bouc-Wen right-hand side against closed forms.
 * For n = 1 and a monotone input the model is rate independent:
 *   rising u, h >= 0:  dh/du = alpha d - (beta + gamma) h
 *       => h(u) = H (1 - exp(-(beta + gamma) u)),  H = alpha d / (beta + gamma)
 *   falling u from (u0, h0 > 0): dh/du = alpha d + (beta - gamma) h (while h > 0)
 *       => h(u) = (h0 + A) exp((beta - gamma)(u - u0)) - A,  A = alpha d / (beta - gamma)
 * The test integrates h' = BW(u', h) in time with its own RK4 and compares. */
#include "pea_test.h"

#include "bouc_wen.h"

static bouc_wen_params_t seed000(void)
{
    bouc_wen_params_t p;
    bouc_wen_params_apa230l(&p);
    return p;
}

/* RK4 on h' = BW(du(t), h) for u(t) = u0 + rate t. */
static double integrate_ramp(const bouc_wen_params_t *p, double h0, double rate_V_per_s, double duration_s)
{
    const int steps = 20000;
    double dt = duration_s / steps, h = h0;
    for (int i = 0; i < steps; i++) {
        double k1 = bouc_wen_rate(p, rate_V_per_s, h);
        double k2 = bouc_wen_rate(p, rate_V_per_s, h + 0.5 * dt * k1);
        double k3 = bouc_wen_rate(p, rate_V_per_s, h + 0.5 * dt * k2);
        double k4 = bouc_wen_rate(p, rate_V_per_s, h + dt * k3);
        h += dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    return h;
}

static void rising_ramp_matches_closed_form(void **state)
{
    (void)state;
    bouc_wen_params_t p = seed000();
    double H = p.alpha * p.d_m_per_V / (p.beta_per_V + p.gamma_per_V);
    double h = integrate_ramp(&p, 0.0, 150.0, 1.0); /* 0 -> 150 V in 1 s */
    double expected = H * (1.0 - exp(-(p.beta_per_V + p.gamma_per_V) * 150.0));
    assert_near(h, expected, 1e-9 * H);
    /* Rate independence: the same ramp ten times faster ends at the same h. */
    assert_near(integrate_ramp(&p, 0.0, 1500.0, 0.1), expected, 1e-9 * H);
}

static void falling_ramp_matches_closed_form(void **state)
{
    (void)state;
    bouc_wen_params_t p = seed000();
    double h0 = 1.2e-6;                      /* below the bound, as after a rise */
    double A = p.alpha * p.d_m_per_V / (p.beta_per_V - p.gamma_per_V);
    double du = -20.0;                       /* small enough that h stays > 0 */
    double h = integrate_ramp(&p, h0, du, 1.0);
    double expected = (h0 + A) * exp((p.beta_per_V - p.gamma_per_V) * du) - A;
    assert_true(expected > 0.0);
    assert_near(h, expected, 1e-9 * h0);
}

static void bound_is_alpha_d_over_beta_plus_gamma(void **state)
{
    (void)state;
    bouc_wen_params_t p = seed000();
    /* Seed 000 (docs/papers.md), Table 1: 0.2220 * 1.4310e-7 / (0.0150 + 0.0045) */
    assert_near(bouc_wen_h_bound_m(&p), 0.2220 * 1.4310e-7 / 0.0195, 1e-18);
    /* A long rise saturates at the bound. */
    assert_near(integrate_ramp(&p, 0.0, 2000.0, 1.0), bouc_wen_h_bound_m(&p), 1e-12);
}

static void partials_match_finite_differences(void **state)
{
    (void)state;
    bouc_wen_params_t p = seed000();
    p.n = 1.7; /* exercise the general exponent too */
    const double cases[][2] = {{300.0, 1e-6}, {-300.0, 1e-6}, {300.0, -8e-7}, {-50.0, -3e-7}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        double du = cases[i][0], h = cases[i][1], ddu, dh;
        bouc_wen_partials(&p, du, h, &ddu, &dh);
        double eps_u = 1e-3, eps_h = 1e-12;
        double fd_du = (bouc_wen_rate(&p, du + eps_u, h) - bouc_wen_rate(&p, du - eps_u, h)) / (2 * eps_u);
        double fd_h = (bouc_wen_rate(&p, du, h + eps_h) - bouc_wen_rate(&p, du, h - eps_h)) / (2 * eps_h);
        assert_near(ddu, fd_du, 1e-6 * fabs(fd_du) + 1e-15);
        assert_near(dh, fd_h, 1e-5 * fabs(fd_h) + 1e-12);
    }
}

static void rejects_bad_parameters(void **state)
{
    (void)state;
    bouc_wen_params_t p = seed000();
    assert_int_equal(bouc_wen_params_check(&p), 0);
    p.n = 0.5;
    assert_int_equal(bouc_wen_params_check(&p), -1);
    p = seed000();
    p.d_m_per_V = NAN;
    assert_int_equal(bouc_wen_params_check(&p), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(rising_ramp_matches_closed_form),
        cmocka_unit_test(falling_ramp_matches_closed_form),
        cmocka_unit_test(bound_is_alpha_d_over_beta_plus_gamma),
        cmocka_unit_test(partials_match_finite_differences),
        cmocka_unit_test(rejects_bad_parameters),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
