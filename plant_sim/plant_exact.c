/* PLANT_MECHANICS_EXACT (plant.h): the linear part of the model advanced by its exact
 * discretisation, the hysteresis by its rate-independent form along the amplifier's
 * exact path within a sample. The tables are computed at create (matrix exponentials
 * and a Vandermonde solve through pea_linalg); a step is fixed arithmetic on them. */
#include "plant_model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pea_linalg.h"

enum { EXACT_LEVELS = 6 };           /* a sample bisected down to T / 32 at most */
enum { N_AUG_MAX = N_ALL_MAX + PLANT_EXACT_NODES_MAX };

/* The exact discretization over one interval of length T / 2^level:
 * s(end) = phi s(start) + g_target r + sum_i g_node[i] h(node i) (row-major phi, n x n;
 * the rows and columns of S_H are those of a constant: h comes from the hysteresis
 * model). check_w: midpoints in w between consecutive nodes, where the interpolant
 * (check_basis: the Lagrange basis there) is compared with the model. */
typedef struct {
    double node_w[PLANT_EXACT_NODES_MAX];   /* w = exp(-a tau) at each node, 1 first */
    double phi[N_ALL_MAX * N_ALL_MAX];
    double g_target[N_ALL_MAX];
    double g_node[PLANT_EXACT_NODES_MAX][N_ALL_MAX];
    double check_w[PLANT_EXACT_NODES_MAX];
    double check_basis[PLANT_EXACT_NODES_MAX][PLANT_EXACT_NODES_MAX];
} exact_level_t;

typedef struct {
    int n_nodes;
    double h_tolerance_m;            /* allowed interpolation error of h: the tolerance on h */
    exact_level_t level[EXACT_LEVELS];
} plant_exact_t;

/* The linear part s' = A s + b_target r + b_h h (row-major A, n x n): the Jacobian of
 * the state equations without the hysteresis row (h is an input here), free
 * displacement d va - h. */
static void linear_model(const plant_model_t *p, double *A, double *b_target, double *b_h)
{
    const plant_config_t *c = &p->cfg;
    const int n = p->n_states;
    const double k_per_m = c->stiffness_N_per_m / c->mass_kg;
    memset(A, 0, (size_t)(n * n) * sizeof *A);
    memset(b_target, 0, (size_t)n * sizeof *b_target);
    memset(b_h, 0, (size_t)n * sizeof *b_h);
    A[S_VA * n + S_VA] = -p->amplifier_rate_per_s;
    b_target[S_VA] = p->amplifier_rate_per_s;
    A[S_X * n + S_V] = 1.0;
    A[S_V * n + S_VA] = k_per_m * c->bouc_wen.d_m_per_V;
    A[S_V * n + S_X] = -k_per_m;
    A[S_V * n + S_V] = -c->damping_N_s_per_m / c->mass_kg;
    b_h[S_V] = -k_per_m;
    if (p->creep_base > S_YS) {
        A[S_YS * n + S_X] = p->sensor_rate_per_s * c->amplification;
        A[S_YS * n + S_YS] = -p->sensor_rate_per_s;
    }
    for (int i = 0; i < c->creep_n; i++) {
        const int j = p->creep_base + i;
        A[j * n + S_VA] = c->creep_gain_m_per_V[i] / c->creep_time_constant_s[i];
        A[j * n + j] = -1.0 / c->creep_time_constant_s[i];
        A[S_V * n + j] = k_per_m;
    }
}

/* exp over an interval T of [[A, b e_j^T], [0, Z]] (Z: nz x nz, the linear ODE z' = Z z
 * of the forcing functions, z(0) = e_0): Phi = e^{AT} and g = the response of the
 * state at T to the forcing b z_j(t), from rest. Computed on the system balanced by each
 * state's range (scale; b_scale for the z), so that the stack's metres and the
 * velocity's metres per second weigh alike in the matrix norm. */
static int exp_response(const plant_model_t *p, double T, const double *A, const double *b, double b_scale, int nz,
                        const double *Z, int j, const double *scale, double *phi, double *g)
{
    const int n = p->n_states, na = n + nz;
    double m[N_AUG_MAX * N_AUG_MAX] = {0}, e[N_AUG_MAX * N_AUG_MAX];
    for (int i = 0; i < n; i++) {
        for (int k = 0; k < n; k++)
            m[i * na + k] = A[i * n + k] * T * scale[k] / scale[i];
        m[i * na + n + j] = b[i] * T * b_scale / scale[i];
    }
    for (int i = 0; i < nz; i++)
        for (int k = 0; k < nz; k++)
            m[(n + i) * na + n + k] = Z[i * nz + k] * T;
    if (pea_linalg_expm((size_t)na, m, e) != PEA_LINALG_OK)
        return -1;
    for (int i = 0; i < n; i++) {
        if (phi)
            for (int k = 0; k < n; k++)
                phi[i * n + k] = e[i * na + k] * scale[i] / scale[k];
        g[i] = e[i * na + n] * scale[i] / b_scale;
    }
    return 0;
}

/* One level's tables for intervals of length T. Within an interval va is affine in
 * w = e^{-a t}, so h is a smooth function of z = (1 - w) / (1 - e^{-aT}), which goes
 * from 0 to 1; h is taken as the polynomial sum_j c_j z^j through its values at the
 * nodes. The powers z_j = z^j obey the linear ODE z_j' = j a (z_{j-1} / u - z_j),
 * u = 1 - e^{-aT}, z(0) = e_0, so the response g_j of the state to b_h z_j(t) is one
 * matrix exponential; the state at T gets sum_j c_j g_j = sum_i G_i h_i with
 * G = V^-T g (rows G_i, g_j), V_{ij} = z_i^j. The nodes are Chebyshev-Lobatto on
 * [0, 1] in z: the first is the interval's start, the last its end. (Powers of w
 * itself are exact too but make V hopeless on the short intervals of deep levels.)
 * An ideal amplifier (a = 0) only runs without hysteresis: h is constant, one node. */
static int exact_setup_level(const plant_model_t *p, int n_nodes, double T, exact_level_t *lv)
{
    const plant_config_t *c = &p->cfg;
    const int n = p->n_states;
    double A[N_ALL_MAX * N_ALL_MAX], b_target[N_ALL_MAX], b_h[N_ALL_MAX], scale[N_ALL_MAX];
    linear_model(p, A, b_target, b_h);
    const double range_V = fmax(fmax(fabs(c->amplifier_min_V), fabs(c->amplifier_max_V)), 1e-300);
    const double range_m = c->bouc_wen.d_m_per_V * range_V;
    for (int i = 0; i < n; i++)
        scale[i] = range_m;
    scale[S_VA] = range_V;
    scale[S_V] = range_m * sqrt(c->stiffness_N_per_m / c->mass_kg);
    if (p->creep_base > S_YS)
        scale[S_YS] = range_m * c->amplification;
    const double zero = 0.0;
    if (exp_response(p, T, A, b_target, range_V, 1, &zero, 0, scale, lv->phi, lv->g_target) != 0)
        return -1;
    const double a = p->amplifier_rate_per_s;
    const int nn = n_nodes;
    double g[PLANT_EXACT_NODES_MAX * N_ALL_MAX];  /* row j: the response g_j, n values */
    if (nn == 1) {
        lv->node_w[0] = 1.0;
        return exp_response(p, T, A, b_h, range_m, 1, &zero, 0, scale, NULL, lv->g_node[0]);
    }
    const double u_end = -expm1(-a * T);
    double Z[PLANT_EXACT_NODES_MAX * PLANT_EXACT_NODES_MAX] = {0};
    for (int j = 1; j < nn; j++) {
        Z[j * nn + j - 1] = j * a / u_end;
        Z[j * nn + j] = -j * a;
    }
    for (int j = 0; j < nn; j++)
        if (exp_response(p, T, A, b_h, range_m, nn, Z, j, scale, NULL, &g[j * n]) != 0)
            return -1;
    double vt[PLANT_EXACT_NODES_MAX * PLANT_EXACT_NODES_MAX], g_node[PLANT_EXACT_NODES_MAX * N_ALL_MAX];
    double node_z[PLANT_EXACT_NODES_MAX];
    for (int i = 0; i < nn; i++) {
        node_z[i] = i == 0 ? 0.0 : i == nn - 1 ? 1.0 : 0.5 * (1.0 - cos(M_PI * i / (nn - 1)));
        lv->node_w[i] = 1.0 - u_end * node_z[i];
        double pw = 1.0;
        for (int j = 0; j < nn; j++, pw *= node_z[i])
            vt[j * nn + i] = pw;     /* V^T */
    }
    if (pea_linalg_solve((size_t)nn, vt, (size_t)n, g, g_node) != PEA_LINALG_OK)
        return -1;
    for (int i = 0; i < nn; i++)
        memcpy(lv->g_node[i], &g_node[i * n], (size_t)n * sizeof g_node[0]);
    for (int m = 0; m + 1 < nn; m++) {   /* Lagrange basis at the midpoints */
        const double z = 0.5 * (node_z[m] + node_z[m + 1]);
        lv->check_w[m] = 1.0 - u_end * z;
        for (int i = 0; i < nn; i++) {
            double l = 1.0;
            for (int j = 0; j < nn; j++)
                if (j != i)
                    l *= (z - node_z[j]) / (node_z[i] - node_z[j]);
            lv->check_basis[m][i] = l;
        }
    }
    return 0;
}

static void exact_destroy(void *self) { free(self); }

static void *exact_create(const plant_model_t *m, char *why, size_t why_bytes)
{
    plant_exact_t *ex = calloc(1, sizeof *ex);
    if (!ex) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "mechanics = exact: out of memory");
        return NULL;
    }
    ex->n_nodes = m->amplifier_rate_per_s > 0.0 ? m->cfg.exact_nodes : 1;
    double tol[N_ALL_MAX];
    plant_model_tolerances(m, tol);
    ex->h_tolerance_m = tol[S_H];
    for (int l = 0; l < EXACT_LEVELS; l++)
        if (exact_setup_level(m, ex->n_nodes, ldexp(m->cfg.sample_period_s, -l), &ex->level[l]) != 0) {
            if (why && why_bytes > 0)
                snprintf(why, why_bytes, "mechanics = exact: the discretisation over T / %d is singular", 1 << l);
            exact_destroy(ex);
            return NULL;
        }
    return ex;
}

/* h [m] after the amplifier output went monotonically from va_prev to va (h_prev there). */
static double hysteresis_at(const plant_model_t *p, double h_prev_m, double va_prev_V, double va_V)
{
    const plant_config_t *c = &p->cfg;
    if (!c->hysteresis_enabled)
        return h_prev_m;
    if (p->mpi)
        return c->bouc_wen.d_m_per_V * va_V - plant_model_mpi_free_m(p, va_V, NULL);
    return bouc_wen_observe(&c->bouc_wen, h_prev_m, va_V - va_prev_V);
}

/* Advances s (p->n_states values) over one interval of the given level with the target
 * r held; returns the intervals advanced. The model's h at the midpoints between nodes
 * is compared with the interpolant; where they differ by more than h_tolerance_m (h
 * crosses 0 and Bouc-Wen's h'' jumps, an MPI play starts or stops moving) the interval
 * is bisected. */
static int64_t exact_advance(const plant_exact_t *ex, const plant_model_t *p, int level, double *s, double r_V)
{
    const exact_level_t *lv = &ex->level[level];
    const int n = p->n_states, nn = ex->n_nodes;
    const bool check = p->cfg.hysteresis_enabled && level + 1 < EXACT_LEVELS;
    const double va0 = s[S_VA];
    double h[PLANT_EXACT_NODES_MAX], h_check[PLANT_EXACT_NODES_MAX];
    double h_m = s[S_H], va_prev = va0;
    for (int i = 0; i < nn; i++) {
        const double va_V = r_V + (va0 - r_V) * lv->node_w[i]; /* exact amplifier output */
        h[i] = h_m = hysteresis_at(p, h_m, va_prev, va_V);
        va_prev = va_V;
        if (check && i + 1 < nn) {
            const double vc_V = r_V + (va0 - r_V) * lv->check_w[i];
            h_m = h_check[i] = hysteresis_at(p, h_m, va_prev, vc_V);
            va_prev = vc_V;
        }
    }
    if (check) {
        double worst = 0.0;
        for (int m = 0; m + 1 < nn; m++) {
            double interp = 0.0;
            for (int i = 0; i < nn; i++)
                interp += lv->check_basis[m][i] * h[i];
            worst = fmax(worst, fabs(interp - h_check[m]));
        }
        if (worst > ex->h_tolerance_m) {
            const int64_t first = exact_advance(ex, p, level + 1, s, r_V);
            return first + exact_advance(ex, p, level + 1, s, r_V);
        }
    }
    double next[N_ALL_MAX];
    for (int i = 0; i < n; i++) {
        double sum = lv->g_target[i] * r_V;
        for (int j = 0; j < n; j++)
            sum += lv->phi[i * n + j] * s[j];
        for (int k = 0; k < nn; k++)
            sum += lv->g_node[k][i] * h[k];
        next[i] = sum;
    }
    memcpy(s, next, (size_t)n * sizeof *s);
    s[S_H] = h[nn - 1];
    return 1;
}

static int exact_step(void *self, plant_model_t *m, int64_t k, bool target_changed, plant_solver_stats_t *stats,
                      int64_t *steps)
{
    (void)k;
    (void)target_changed;            /* the tables hold for any target */
    *steps = exact_advance(self, m, 0, m->s, m->target_V);
    if (m->mpi)
        plant_model_mpi_commit(m, m->s[S_VA]);
    stats->steps += *steps;
    return PLANT_OK;
}

const plant_integrator_t plant_integrator_exact = {exact_create, exact_step, exact_destroy};
