// pea_linalg against closed forms, with Eigen's heap forbidden around every call:
// pea_linalg.cpp is built into this test with EIGEN_RUNTIME_NO_MALLOC (and assertions
// on), and the first test shows that a forbidden allocation really aborts.
#include "pea_eigen_test.h"

#include <cmath>

#include "pea_linalg.h"

static int expm_no_malloc(size_t n, const double *a, double *e)
{
    Eigen::internal::set_is_malloc_allowed(false);
    int rc = pea_linalg_expm(n, a, e);
    Eigen::internal::set_is_malloc_allowed(true);
    return rc;
}

static int solve_no_malloc(size_t n, const double *a, size_t nrhs, const double *b, double *x)
{
    Eigen::internal::set_is_malloc_allowed(false);
    int rc = pea_linalg_solve(n, a, nrhs, b, x);
    Eigen::internal::set_is_malloc_allowed(true);
    return rc;
}

// exp([[0, -t], [t, 0]]) is the rotation by t.
static void expm_rotation(void **)
{
    const double t = 2.5;
    const double a[4] = {0.0, -t, t, 0.0};
    double e[4];
    assert_int_equal(expm_no_malloc(2, a, e), PEA_LINALG_OK);
    const double want[4] = {std::cos(t), -std::sin(t), std::sin(t), std::cos(t)};
    for (int i = 0; i < 4; i++)
        assert_true(std::fabs(e[i] - want[i]) < 1e-15);
}

// exp([[p, c], [0, q]]) = [[e^p, c (e^p - e^q) / (p - q)], [0, e^q]]; a norm of ~5e3
// makes Eigen square 12 times (each doubles the rounding error), and the rows are
// row-major (the 0 is below the diagonal).
static void expm_triangular_scaled(void **)
{
    const double p = -3.0, q = -5000.0, c = 4000.0;
    const double a[4] = {p, c, 0.0, q};
    double e[4];
    assert_int_equal(expm_no_malloc(2, a, e), PEA_LINALG_OK);
    const double e12 = c * (std::exp(p) - std::exp(q)) / (p - q);
    assert_true(std::fabs(e[0] - std::exp(p)) < 2e-13 * std::exp(p)); // measured 9.9e-14: 12 squarings
    assert_true(std::fabs(e[1] - e12) < 2e-13 * e12);                  // measured 9.8e-14
    assert_true(std::fabs(e[2]) < 1e-300); // exactly 0 in exact arithmetic
    assert_true(std::fabs(e[3]) < 1e-300);
}

// The nilpotent shift of size n (ones above the diagonal): exp = sum_k S^k / k!, so
// e[i][j] = 1 / (j - i)! above the diagonal; n = PEA_LINALG_N_MAX, the largest allowed.
static void expm_largest_nilpotent(void **)
{
    enum { n = PEA_LINALG_N_MAX };
    static double a[n * n], e[n * n];
    for (int i = 0; i + 1 < n; i++)
        a[i * n + i + 1] = 1.0;
    assert_int_equal(expm_no_malloc(n, a, e), PEA_LINALG_OK);
    double worst = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            worst = std::fmax(worst, std::fabs(e[i * n + j] - (j >= i ? 1.0 / std::tgamma(j - i + 1.0) : 0.0)));
    assert_true(worst < 1e-15);
}

// a x = b for a known x (b computed here from a and x), two right-hand sides.
static void solve_known(void **)
{
    const double a[9] = {4.0, -2.0, 1.0, -2.0, 4.0, -2.0, 1.0, -2.0, 4.0};
    const double x_true[6] = {1.0, -7.0, 2.0, 0.5, 3.0, -1.25}; // 3 x 2, row-major
    double b[6] = {0.0}, x[6];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 2; j++)
            for (int k = 0; k < 3; k++)
                b[i * 2 + j] += a[i * 3 + k] * x_true[k * 2 + j];
    assert_int_equal(solve_no_malloc(3, a, 2, b, x), PEA_LINALG_OK);
    for (int i = 0; i < 6; i++)
        assert_true(std::fabs(x[i] - x_true[i]) < 1e-14);
}

static void refuses_bad_input(void **)
{
    const double singular[4] = {1.0, 2.0, 2.0, 4.0}, b[2] = {1.0, 1.0}, nan_a[4] = {1.0, NAN, 0.0, 1.0};
    double x[4] = {0.0};
    assert_int_equal(solve_no_malloc(2, singular, 1, b, x), PEA_LINALG_E_SINGULAR);
    assert_int_equal(solve_no_malloc(2, nan_a, 1, b, x), PEA_LINALG_E_NONFINITE);
    assert_int_equal(expm_no_malloc(2, nan_a, x), PEA_LINALG_E_NONFINITE);
    assert_int_equal(expm_no_malloc(0, singular, x), PEA_LINALG_E_SIZE);
    assert_int_equal(expm_no_malloc(PEA_LINALG_N_MAX + 1, singular, x), PEA_LINALG_E_SIZE);
    assert_int_equal(solve_no_malloc(2, singular, 0, b, x), PEA_LINALG_E_SIZE);
}

int main()
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(forbidden_allocation_aborts), cmocka_unit_test(expm_rotation),
        cmocka_unit_test(expm_triangular_scaled),      cmocka_unit_test(expm_largest_nilpotent),
        cmocka_unit_test(solve_known),                 cmocka_unit_test(refuses_bad_input),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
