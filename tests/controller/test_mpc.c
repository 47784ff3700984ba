/* MPC against independent computations. The reference solutions here never use the
 * module's prediction matrices: they simulate the model sample by sample, evaluate
 * the cost of mpc.h directly, obtain its (exactly quadratic) Hessian and gradient by
 * evaluating it at unit inputs, and solve the normal equations by Gaussian
 * elimination; constrained optima by enumerating active sets or a 1-D search. */
#include "pea_test.h"

#include <string.h>

#include "mpc.h"

/* A two-state model, poles 0.7 and 0.5, y in m, u in V (static gain 2.4 um/V). */
static const double A2[4] = {1.2, -0.35, 1.0, 0.0};
static const double B2[2] = {1.0, 0.0};
static const double C2[2] = {0.3e-6, 0.06e-6};

typedef struct {
    int np, nc;
    double w[64];
    double lambda, rho_eps, y_ref, u_ref;
    double y_min, y_max;
} cost_t;

/* y(k+1..k+np) of the 2-state model from x, u(k+i) = U[min(i, nc-1)]. */
static void simulate(const double *x0, double d, const double *U, int np, int nc, double *y)
{
    double x[2] = {x0[0], x0[1]};
    for (int i = 0; i < np; i++) {
        double u = U[i < nc ? i : nc - 1];
        double n0 = A2[0] * x[0] + A2[1] * x[1] + B2[0] * u;
        double n1 = A2[2] * x[0] + A2[3] * x[1] + B2[1] * u;
        x[0] = n0;
        x[1] = n1;
        y[i] = C2[0] * x[0] + C2[1] * x[1] + d;
    }
}

/* J of mpc.h, with the optimal slack for U when output bounds are set. */
static double cost(const cost_t *c, const double *x, double d, double u_prev, const double *r,
                   const double *U, double *slack)
{
    double y[64], J = 0.0, eps = 0.0;
    simulate(x, d, U, c->np, c->nc, y);
    for (int i = 0; i < c->np; i++) {
        double e = c->w[i] * (r[i] - y[i]) / c->y_ref;
        J += e * e;
        eps = fmax(eps, fmax(y[i] - c->y_max, c->y_min - y[i]));
    }
    for (int j = 0; j < c->nc; j++) {
        double du = (U[j] - (j ? U[j - 1] : u_prev)) / c->u_ref;
        J += c->lambda * du * du;
    }
    if (slack)
        *slack = eps;
    return J + c->rho_eps * (eps / c->y_ref) * (eps / c->y_ref);
}

/* Solves M v = b (n <= 16) by Gaussian elimination with partial pivoting. */
static void gauss(int n, double M[16][17], double *v)
{
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(M[i][k]) > fabs(M[p][k]))
                p = i;
        for (int j = 0; j <= n; j++) {
            double t = M[k][j];
            M[k][j] = M[p][j];
            M[p][j] = t;
        }
        for (int i = k + 1; i < n; i++) {
            double f = M[i][k] / M[k][k];
            for (int j = k; j <= n; j++)
                M[i][j] -= f * M[k][j];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = M[i][n];
        for (int j = i + 1; j < n; j++)
            s -= M[i][j] * v[j];
        v[i] = s / M[i][i];
    }
}

/* Minimiser of the unconstrained cost over the free inputs (free[j] != 0), the others
 * held at U[j]: normal equations H v = -g from J at 0, +-e_j and e_j + e_l. */
static void normal_equations(const cost_t *c, const double *x, double d, double u_prev, const double *r,
                             const int *free, double *U)
{
    int idx[16], n = 0;
    for (int j = 0; j < c->nc; j++)
        if (free[j])
            idx[n++] = j;
    if (n == 0)
        return;
    double base[16], M[16][17];
    memcpy(base, U, sizeof(double) * (size_t)c->nc);
    for (int a = 0; a < n; a++)
        base[idx[a]] = 0.0;
    double J0 = cost(c, x, d, u_prev, r, base, NULL), Jp[16], Jm[16];
    for (int a = 0; a < n; a++) {
        base[idx[a]] = 1.0;
        Jp[a] = cost(c, x, d, u_prev, r, base, NULL);
        base[idx[a]] = -1.0;
        Jm[a] = cost(c, x, d, u_prev, r, base, NULL);
        base[idx[a]] = 0.0;
    }
    for (int a = 0; a < n; a++) {
        for (int b = 0; b < n; b++) {
            if (a == b) {
                M[a][b] = Jp[a] + Jm[a] - 2.0 * J0;
                continue;
            }
            base[idx[a]] = base[idx[b]] = 1.0;
            double Jab = cost(c, x, d, u_prev, r, base, NULL);
            base[idx[a]] = base[idx[b]] = 0.0;
            M[a][b] = Jab - Jp[a] - Jp[b] + J0;
        }
        M[a][n] = -(Jp[a] - Jm[a]) / 2.0;
    }
    double v[16];
    gauss(n, M, v);
    for (int a = 0; a < n; a++)
        U[idx[a]] = v[a];
}

static mpc_config_t model_config(int np, int nc)
{
    mpc_config_t m;
    mpc_config_default(&m);
    m.n_state = 2;
    m.A = A2;
    m.B = B2;
    m.C = C2;
    m.prediction_horizon = np;
    m.control_horizon = nc;
    return m;
}

static cost_t cost_of(const mpc_config_t *m)
{
    cost_t c = {.np = m->prediction_horizon,
                .nc = m->control_horizon,
                .lambda = m->move_weight,
                .rho_eps = m->slack_weight,
                .y_ref = m->output_reference,
                .u_ref = m->input_reference,
                .y_min = m->output_min,
                .y_max = m->output_max};
    for (int i = 0; i < c.np; i++)
        c.w[i] = m->output_weights ? m->output_weights[i] : m->output_weight;
    return c;
}

static void references(int np, double *r)
{
    for (int i = 0; i < np; i++)
        r[i] = 10e-6 + 0.5e-6 * (double)i + 2e-6 * sin(0.7 * (double)i);
}

static void unconstrained_equals_normal_equations(void **state)
{
    (void)state;
    const int cases[3][2] = {{6, 1}, {20, 5}, {12, 12}};
    double weights[64];
    for (int i = 0; i < 64; i++)
        weights[i] = 0.5 + 0.05 * (double)i;
    for (int t = 0; t < 3; t++) {
        mpc_config_t m = model_config(cases[t][0], cases[t][1]);
        m.input_min = -1e3; /* far away: the bounds do not bind */
        m.input_max = 1e3;
        m.move_weight = t == 0 ? 0.0 : 0.3;
        m.output_weights = t == 2 ? weights : NULL;
        mpc_t *mpc = mpc_create(&m, NULL, 0);
        assert_non_null(mpc);
        const double x[2] = {1.5, -0.7}, d = 0.4e-6, u_prev = 2.0;
        double r[64], U[16], Uref[16] = {0};
        references(m.prediction_horizon, r);
        assert_int_equal(mpc_solve(mpc, x, d, u_prev, r, U), MPC_OK);
        cost_t c = cost_of(&m);
        int free[16];
        for (int j = 0; j < 16; j++)
            free[j] = 1;
        normal_equations(&c, x, d, u_prev, r, free, Uref);
        for (int j = 0; j < m.control_horizon; j++)
            assert_near(U[j], Uref[j], 1e-8 * (1.0 + fabs(Uref[j])));
        mpc_info_t info;
        mpc_info(mpc, &info);
        assert_int_equal(info.status, MPC_SOLVED_UNCONSTRAINED);
        mpc_destroy(mpc);
    }
}

static void horizon_one_is_one_step_ahead(void **state)
{
    (void)state;
    mpc_config_t m = model_config(1, 1);
    m.input_min = -1e3;
    m.input_max = 1e3;
    mpc_t *mpc = mpc_create(&m, NULL, 0);
    assert_non_null(mpc);
    /* y(k+1) = C A x + C B u + d = r  =>  u = (r - C A x - d) / (C B). */
    const double x[2] = {2.0, 1.0}, d = -0.3e-6, r = 7e-6;
    double CAx = C2[0] * (A2[0] * x[0] + A2[1] * x[1]) + C2[1] * (A2[2] * x[0] + A2[3] * x[1]);
    double CB = C2[0] * B2[0] + C2[1] * B2[1];
    double u;
    assert_int_equal(mpc_solve(mpc, x, d, 0.0, &r, &u), MPC_OK);
    assert_near(u, (r - CAx - d) / CB, 1e-9);
    mpc_destroy(mpc);
}

/* Nc = 3: the best feasible point over all 27 active sets (each input free, at its
 * lower or at its upper bound), by the normal equations of each. */
static void best_over_active_sets(const mpc_config_t *m, const double *x0, double u_prev, const double *r,
                                  double best[3])
{
    cost_t c = cost_of(m);
    double best_J = HUGE_VAL;
    for (int code = 0; code < 27; code++) {
        int free[3], k = code;
        double cand[3];
        for (int j = 0; j < 3; j++, k /= 3) {
            free[j] = k % 3 == 0;
            cand[j] = k % 3 == 1 ? m->input_min : m->input_max;
        }
        normal_equations(&c, x0, 0.0, u_prev, r, free, cand);
        int ok = 1;
        for (int j = 0; j < 3; j++)
            ok &= cand[j] >= m->input_min - 1e-12 && cand[j] <= m->input_max + 1e-12;
        double J = cost(&c, x0, 0.0, u_prev, r, cand, NULL);
        if (ok && J < best_J) {
            best_J = J;
            memcpy(best, cand, 3 * sizeof best[0]);
        }
    }
}

static void input_bounds_bind(void **state)
{
    (void)state;
    /* Nc = 1: the clamped stationary point is the optimum of a scalar convex QP. */
    mpc_config_t m = model_config(6, 1);
    m.input_min = 0.0;
    m.input_max = 10.0;
    mpc_t *mpc = mpc_create(&m, NULL, 0);
    const double x[2] = {0.0, 0.0};
    double r[6], u;
    for (int i = 0; i < 6; i++)
        r[i] = 40e-6; /* needs ~16.7 V at 2.4 um/V */
    assert_int_equal(mpc_solve(mpc, x, 0.0, 0.0, r, &u), MPC_OK);
    assert_near(u, 10.0, 0.0);
    for (int i = 0; i < 6; i++)
        r[i] = -5e-6;
    assert_int_equal(mpc_solve(mpc, x, 0.0, 0.0, r, &u), MPC_OK);
    assert_near(u, 0.0, 0.0);
    mpc_destroy(mpc);

    /* Nc = 3 with a move penalty: ADMM + polish against the best feasible point over
     * all 27 active sets (each input free, at its lower or at its upper bound). */
    m = model_config(10, 3);
    m.move_weight = 2.0;
    m.input_min = 0.0;
    m.input_max = 10.0;
    mpc = mpc_create(&m, NULL, 0); /* default tolerance: ADMM finds the face, polish solves it */
    double r10[10];
    for (int i = 0; i < 10; i++)
        r10[i] = i < 4 ? 30e-6 : 1e-6; /* up into the upper bound, then down to the lower */
    const double x0[2] = {3.0, 3.0};
    const double u_prev = 4.0;
    double U[3];
    assert_int_equal(mpc_solve(mpc, x0, 0.0, u_prev, r10, U), MPC_OK);
    mpc_info_t info;
    mpc_info(mpc, &info);
    assert_int_equal(info.status, MPC_SOLVED_POLISHED);
    double best[3];
    best_over_active_sets(&m, x0, u_prev, r10, best);
    int n_active_bounds = 0;
    for (int j = 0; j < 3; j++) {
        assert_true(U[j] >= m.input_min && U[j] <= m.input_max);
        assert_near(U[j], best[j], 1e-9);
        n_active_bounds += fabs(best[j] - m.input_min) < 1e-9 || fabs(best[j] - m.input_max) < 1e-9;
    }
    assert_true(n_active_bounds >= 1); /* the case really exercises a binding bound */
    mpc_destroy(mpc);
}

/* Weights and bounds changed on a running MPC (mpc_set_weight, mpc_set_bounds: what
 * ./hil param sets) give the optimum of the new cost and bounds, by the same active-set
 * enumeration; refused values change nothing. */
static void weights_and_bounds_set_between_steps(void **state)
{
    (void)state;
    mpc_config_t m = model_config(10, 3);
    m.move_weight = 2.0;
    m.input_min = 0.0;
    m.input_max = 10.0;
    mpc_t *mpc = mpc_create(&m, NULL, 0);
    assert_non_null(mpc);
    double r10[10];
    for (int i = 0; i < 10; i++)
        r10[i] = i < 4 ? 30e-6 : 1e-6;
    const double x0[2] = {3.0, 3.0}, u_prev = 4.0;
    double U[3], before[3], best[3];
    assert_int_equal(mpc_solve(mpc, x0, 0.0, u_prev, r10, before), MPC_OK);
    assert_int_equal(mpc_set_weight(mpc, "output_weight", 1.7), MPC_OK);
    assert_int_equal(mpc_set_weight(mpc, "move_weight", 0.4), MPC_OK);
    assert_int_equal(mpc_set_bounds(mpc, 1.0, 8.0, -HUGE_VAL, HUGE_VAL), MPC_OK);
    assert_int_equal(mpc_solve(mpc, x0, 0.0, u_prev, r10, U), MPC_OK);
    m.output_weight = 1.7;
    m.move_weight = 0.4;
    m.input_min = 1.0;
    m.input_max = 8.0;
    best_over_active_sets(&m, x0, u_prev, r10, best);
    int moved = 0;
    for (int j = 0; j < 3; j++) {
        assert_true(U[j] >= 1.0 && U[j] <= 8.0);
        assert_near(U[j], best[j], 1e-9);
        moved |= fabs(U[j] - before[j]) > 1e-3; /* the change really changed the answer */
    }
    assert_true(moved);
    /* Refused: nothing changes. */
    assert_int_equal(mpc_set_weight(mpc, "nosuch", 1.0), MPC_E_CONFIG);
    assert_int_equal(mpc_set_weight(mpc, "slack_weight", 0.0), MPC_E_CONFIG);
    assert_int_equal(mpc_set_weight(mpc, "move_weight", -1.0), MPC_E_CONFIG);
    assert_int_equal(mpc_set_weight(mpc, "move_weight", NAN), MPC_E_CONFIG);
    assert_int_equal(mpc_set_weight(mpc, "move_weight", 0.0), MPC_OK);
    assert_int_equal(mpc_set_weight(mpc, "output_weight", 0.0), MPC_E_CONFIG); /* no cost left */
    assert_int_equal(mpc_set_weight(mpc, "move_weight", 0.4), MPC_OK);
    assert_int_equal(mpc_set_bounds(mpc, 5.0, 5.0, -HUGE_VAL, HUGE_VAL), MPC_E_CONFIG);
    assert_int_equal(mpc_set_bounds(mpc, 0.0, 10.0, 0.0, 20e-6), MPC_E_CONFIG); /* created without */
    double again[3];
    assert_int_equal(mpc_solve(mpc, x0, 0.0, u_prev, r10, again), MPC_OK);
    for (int j = 0; j < 3; j++)
        assert_near(again[j], best[j], 1e-9);
    mpc_destroy(mpc);
}

static void soft_output_bound(void **state)
{
    (void)state;
    /* The reference asks for 30 um, the soft bound says 25 um: the optimum trades
     * tracking error against rho_eps eps^2. Reference: a fine 1-D search of
     * J(u) + rho_eps eps(u)^2, eps(u) the largest violation. */
    mpc_config_t m = model_config(6, 1);
    m.input_min = 0.0;
    m.input_max = 20.0;
    m.output_max = 25e-6;
    m.slack_weight = 3.0;
    m.tolerance = 1e-10;
    m.max_iterations = 20000;
    mpc_t *mpc = mpc_create(&m, NULL, 0);
    assert_non_null(mpc);
    const double x[2] = {0.0, 0.0};
    double r[6], u;
    for (int i = 0; i < 6; i++)
        r[i] = 30e-6;
    assert_int_equal(mpc_solve(mpc, x, 0.0, 0.0, r, &u), MPC_OK);
    cost_t c = cost_of(&m);
    double best_u = 0.0, best_J = HUGE_VAL;
    for (double lo = 0.0, hi = 20.0, step = 0.01; step > 1e-9; step /= 10.0) {
        for (double v = lo; v <= hi; v += step) {
            double J = cost(&c, x, 0.0, 0.0, r, &v, NULL);
            if (J < best_J) {
                best_J = J;
                best_u = v;
            }
        }
        lo = fmax(0.0, best_u - step);
        hi = fmin(20.0, best_u + step);
    }
    assert_near(u, best_u, 1e-4);
    double slack;
    cost(&c, x, 0.0, 0.0, r, &best_u, &slack);
    mpc_info_t info;
    mpc_info(mpc, &info);
    assert_true(slack > 1e-7);            /* the bound is really violated ... */
    assert_near(info.slack, slack, 1e-9); /* ... by the reported slack */
    mpc_destroy(mpc);
    /* Without the bound the same problem asks for more voltage. */
    m.output_max = HUGE_VAL;
    mpc = mpc_create(&m, NULL, 0);
    double u_free;
    assert_int_equal(mpc_solve(mpc, x, 0.0, 0.0, r, &u_free), MPC_OK);
    assert_true(u_free > u + 0.1);
    mpc_destroy(mpc);
}

static void offset_free_with_wrong_gain(void **state)
{
    (void)state;
    /* The plant's gain is 25 % below the model's: the disturbance estimate removes the
     * offset, as integral action would. */
    mpc_config_t m = model_config(6, 1);
    m.input_min = 0.0;
    m.input_max = 20.0;
    m.move_weight = 0.05;
    mpc_t *mpc = mpc_create(&m, NULL, 0);
    double xp[2] = {0.0, 0.0}, r[6], u = 0.0, y = 0.0;
    for (int i = 0; i < 6; i++)
        r[i] = 12e-6;
    for (int k = 0; k < 300; k++) {
        y = 0.75 * (C2[0] * xp[0] + C2[1] * xp[1]);
        assert_int_equal(mpc_step(mpc, y, r, &u), MPC_OK);
        double n0 = A2[0] * xp[0] + A2[1] * xp[1] + B2[0] * u;
        double n1 = A2[2] * xp[0] + A2[3] * xp[1] + B2[1] * u;
        xp[0] = n0;
        xp[1] = n1;
    }
    assert_near(y, 12e-6, 1e-12);
    assert_near(u, 12e-6 / (0.75 * 2.4e-6), 1e-6);
    mpc_destroy(mpc);
}

static void rejects_bad_config_and_input(void **state)
{
    (void)state;
    char why[200];
    mpc_config_t m = model_config(6, 7); /* Nc > Np */
    assert_null(mpc_create(&m, why, sizeof why));
    assert_string_equal(why, "mpc: horizons must be 1 <= control_horizon <= prediction_horizon <= 64, "
                             "control_horizon <= 16");
    m = model_config(6, 1);
    m.input_min = 10.0;
    m.input_max = 0.0;
    assert_null(mpc_create(&m, why, sizeof why));
    assert_string_equal(why, "mpc: input_min must be below input_max, both finite");
    m = model_config(6, 1);
    m.n_state = 0;
    assert_null(mpc_create(&m, why, sizeof why));
    assert_string_equal(why, "mpc: n_state must be 1..8 with A, B and C given");
    m = model_config(6, 1);
    m.output_weight = 0.0; /* the cost no longer determines u */
    assert_null(mpc_create(&m, why, sizeof why));
    assert_string_equal(why, "mpc: the cost does not determine the inputs (all weights zero?)");
    m = model_config(6, 1);
    mpc_t *mpc = mpc_create(&m, NULL, 0);
    assert_non_null(mpc);
    double r[6] = {0, 0, 0, NAN, 0, 0}, x[2] = {0, 0}, u;
    assert_int_equal(mpc_solve(mpc, x, 0.0, 0.0, r, &u), MPC_E_INPUT);
    assert_int_equal(mpc_step(mpc, NAN, r, &u), MPC_E_INPUT);
    double g;
    assert_int_equal(mpc_static_gain(2, A2, B2, C2, &g), 0);
    assert_near(g, 2.4e-6, 1e-18); /* (0.3 + 0.06) / (1 - 1.2 + 0.35) um/V */
    mpc_destroy(mpc);
    mpc_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(unconstrained_equals_normal_equations),
        cmocka_unit_test(horizon_one_is_one_step_ahead),
        cmocka_unit_test(input_bounds_bind),
        cmocka_unit_test(weights_and_bounds_set_between_steps),
        cmocka_unit_test(soft_output_bound),
        cmocka_unit_test(offset_free_with_wrong_gain),
        cmocka_unit_test(rejects_bad_config_and_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
