// The MPC step does not allocate: mpc.cpp is built into this test with
// EIGEN_RUNTIME_NO_MALLOC (and assertions on), and every step runs with Eigen's heap
// forbidden. A forbidden allocation aborts, which the first test shows really happens.
#include "pea_eigen_test.h"

#include <cmath>

#include "mpc.h"

static void steps_do_not_allocate(void **)
{
    static const double A[4] = {1.2, -0.35, 1.0, 0.0}, B[2] = {1.0, 0.0}, C[2] = {0.3e-6, 0.06e-6};
    const int horizons[2][2] = {{6, 1}, {20, 5}};
    for (const auto &h : horizons) {
        mpc_config_t m;
        mpc_config_default(&m);
        m.n_state = 2;
        m.A = A;
        m.B = B;
        m.C = C;
        m.prediction_horizon = h[0];
        m.control_horizon = h[1];
        m.move_weight = 0.1;
        m.output_min = 1e-6; // soft bounds: the ADMM path with every row
        m.output_max = 20e-6;
        mpc_t *mpc = mpc_create(&m, nullptr, 0);
        assert_non_null(mpc);
        double r[64], u = 0.0, y = 0.0, x[2] = {0.0, 0.0};
        long long admm_before = 0;
        for (int k = 0; k < 400; k++) {
            for (int i = 0; i < h[0]; i++)
                r[i] = ((k + i) / 50) % 2 ? 30e-6 : 2e-6; // steps beyond the bounds
            Eigen::internal::set_is_malloc_allowed(false);
            if (k == 200) { // what ./hil param sets mid-run: the cost rebuilt in place
                assert_int_equal(mpc_set_weight(mpc, "move_weight", 0.5), MPC_OK);
                assert_int_equal(mpc_set_weight(mpc, "output_weight", 2.0), MPC_OK);
                assert_int_equal(mpc_set_weight(mpc, "slack_weight", 1e3), MPC_OK);
                assert_int_equal(mpc_set_bounds(mpc, 1.0, 9.0, 2e-6, 18e-6), MPC_OK);
            }
            int rc = mpc_step(mpc, y, r, &u);
            Eigen::internal::set_is_malloc_allowed(true);
            assert_int_equal(rc, MPC_OK);
            double n0 = A[0] * x[0] + A[1] * x[1] + B[0] * u, n1 = x[0];
            x[0] = n0;
            x[1] = n1;
            y = C[0] * x[0] + C[1] * x[1];
        }
        mpc_info_t info;
        mpc_info(mpc, &info);
        assert_true(info.admm_solves > admm_before); // the constrained path ran
        assert_true(info.solves == 400);
        mpc_destroy(mpc);
    }
}

int main()
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(forbidden_allocation_aborts),
        cmocka_unit_test(steps_do_not_allocate),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
