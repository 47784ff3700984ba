// mpc: the QP of mpc.h over Eigen. Every matrix has a fixed maximal size (Eigen's
// MaxRows/MaxCols), so neither the handle's members nor any temporary of the step
// touches the heap; the only allocation is the `new` of the handle in mpc_create.
//
// Internal units: u/u_int with u_int = the input range, y/y_int with y_int = |static
// gain| * u_int (or y_ref when the gain is 0), so the QP is O(1) whatever the caller's
// units (V and m differ by 1e6 here); the weights are converted so that the cost is
// exactly the J of mpc.h. The cost is then divided by max diag(P) and each constraint
// row by its norm (a one-pass equilibration, as OSQP's Ruiz scaling does iteratively).
#include "mpc.h"

#include <Eigen/Dense>

#include <cmath>
#include <cstring>
#include <cstdio>
#include <new>

#define PEA_MPC_STR_(x) #x
#define PEA_MPC_STR(x) PEA_MPC_STR_(x)

namespace
{

constexpr int kMaxZ = MPC_MAX_CONTROL + 1;
constexpr int kMaxRows = MPC_MAX_CONTROL + 1 + 2 * MPC_MAX_PREDICTION;

template <int R, int C>
using MatMax = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, R, C>;
template <int R> using VecMax = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, R, 1>;
template <int C> using RowMax = Eigen::Matrix<double, 1, Eigen::Dynamic, Eigen::RowMajor, 1, C>;

using MatX = MatMax<MPC_MAX_STATES, MPC_MAX_STATES>;
using VecX = VecMax<MPC_MAX_STATES>;
using RowX = RowMax<MPC_MAX_STATES>;
using MatF = MatMax<MPC_MAX_PREDICTION, MPC_MAX_STATES>;
using MatG = MatMax<MPC_MAX_PREDICTION, MPC_MAX_CONTROL>;
using MatK = MatMax<MPC_MAX_CONTROL, MPC_MAX_PREDICTION>;
using MatC = MatMax<MPC_MAX_CONTROL, MPC_MAX_CONTROL>;
using VecP = VecMax<MPC_MAX_PREDICTION>;
using VecC = VecMax<MPC_MAX_CONTROL>;
using MatZ = MatMax<kMaxZ, kMaxZ>;
using MatA = MatMax<kMaxRows, kMaxZ>;
using VecZ = VecMax<kMaxZ>;
using VecR = VecMax<kMaxRows>;
constexpr int kMaxKkt = 2 * kMaxZ; // polish: variables + active rows (at most nz of them)
using MatKkt = MatMax<kMaxKkt, kMaxKkt>;
using VecKkt = VecMax<kMaxKkt>;

using RowMajorMap = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
using ConstVecMap = Eigen::Map<const Eigen::VectorXd>;

bool all_finite(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!std::isfinite(v[i]))
            return false;
    return true;
}

} // namespace

struct mpc {
    int nx, np, nc, nz, m;
    bool soft;           // output bounds set: slack variable and 2 Np rows
    double u_int, y_int; // internal units
    double u_min, u_max; // internal
    double y_min, y_max; // internal (may be infinite)
    double rho, sigma, alpha, tol;
    int max_iterations;

    MatX A; // caller units
    VecX B;
    VecX C;
    MatF F;   // C~ A^i, i = 1..Np (internal output units)
    MatG G;   // blocked step responses (internal)
    MatK GtW; // G^T W
    MatK K_E; // unconstrained: U = K_E E + k_u u_prev
    VecC k_u;
    VecP w_out;                 // output weights w_i as configured (mpc_set_weight changes them)
    double move_weight, slack_weight, output_reference, input_reference; // as configured
    double lambda;     // internal move weight
    double cost_scale; // 1 / max diag P
    double eps_scale;  // slack variable scaling
    MatZ P;            // scaled
    MatA Acon;         // rows normalised
    VecR row_scale;
    VecR lower, upper;    // per solve (scaled rows)
    MatZ AtA;             // A^T A
    MatZ KKT;             // P + sigma I + rho A^T A, for the current rho
    Eigen::LLT<MatZ> kkt; // its factor (refactorised in place when rho adapts)

    // per-solve work, all fixed-capacity
    VecP E, c, Y;
    VecC U;
    VecZ q, x, xt, rhs, Px;
    VecR z, zt, zr, y, Ax, tmp;
    VecX x_hat, x_next;
    // polish (Stellato et al. 2020, Sec. 5.4): the equality-constrained QP on the
    // active set ADMM found, solved exactly
    MatKkt Kp;
    VecKkt kp_rhs, kp_sol;
    Eigen::PartialPivLU<MatKkt> kp_lu;
    int active_row[kMaxZ];
    int active_side[kMaxZ]; // -1 lower, +1 upper
    double u_prev;
    bool warm; // x, y hold a previous ADMM solution
    mpc_info_t info;
};

extern "C" {

void mpc_config_default(mpc_config_t *cfg)
{
    *cfg = mpc_config_t{};
    cfg->n_state = 0;
    cfg->prediction_horizon = 6; // seed 004 (docs/papers.md)
    cfg->control_horizon = 1;    // seed 004
    cfg->output_weight = 1.0;
    cfg->move_weight = 0.0; // seed 004's cost has no move penalty
    cfg->slack_weight = 1e4;
    cfg->output_reference = 1e-6;
    cfg->input_reference = 1.0;
    cfg->input_min = 0.0; // seed 004: KPZ101 driver input 0-10 V
    cfg->input_max = 10.0;
    cfg->output_min = -HUGE_VAL;
    cfg->output_max = HUGE_VAL;
    cfg->max_iterations = 200;
    cfg->tolerance = 1e-4; // then polished to the exact solution
    cfg->admm_rho = 0.1;   // OSQP defaults (Stellato et al. 2020, Sec. 5.1)
    cfg->admm_sigma = 1e-6;
    cfg->admm_alpha = 1.6;
}

int mpc_static_gain(int n_state, const double *A, const double *B, const double *C, double *gain)
{
    if (n_state < 1 || n_state > MPC_MAX_STATES || !A || !B || !C || !gain)
        return -1;
    MatX IA = MatX::Identity(n_state, n_state) - RowMajorMap(A, n_state, n_state);
    Eigen::FullPivLU<MatX> lu(IA);
    if (!lu.isInvertible())
        return -1;
    VecX g = lu.solve(ConstVecMap(B, n_state));
    *gain = ConstVecMap(C, n_state).dot(g);
    return std::isfinite(*gain) ? 0 : -1;
}

// What is wrong with the configuration, or nullptr.
static const char *config_problem(const mpc_config_t *c)
{
    if (!c || c->n_state < 1 || c->n_state > MPC_MAX_STATES || !c->A || !c->B || !c->C)
        return "n_state must be 1.." PEA_MPC_STR(MPC_MAX_STATES) " with A, B and C given";
    int nx = c->n_state;
    if (!all_finite(c->A, nx * nx) || !all_finite(c->B, nx) || !all_finite(c->C, nx))
        return "A, B and C must be finite";
    if (c->prediction_horizon < 1 || c->prediction_horizon > MPC_MAX_PREDICTION || c->control_horizon < 1 ||
        c->control_horizon > MPC_MAX_CONTROL || c->control_horizon > c->prediction_horizon)
        return "horizons must be 1 <= control_horizon <= prediction_horizon <= " PEA_MPC_STR(
            MPC_MAX_PREDICTION) ", control_horizon <= " PEA_MPC_STR(MPC_MAX_CONTROL);
    if (c->output_weights && !all_finite(c->output_weights, c->prediction_horizon))
        return "output_weights must be finite";
    if (!(std::isfinite(c->output_weight) && c->move_weight >= 0.0 && std::isfinite(c->move_weight) &&
          c->slack_weight > 0.0 && std::isfinite(c->slack_weight) && c->output_reference > 0.0 &&
          std::isfinite(c->output_reference) && c->input_reference > 0.0 &&
          std::isfinite(c->input_reference)))
        return "weights must be finite, move_weight >= 0, slack_weight, output_reference and input_reference > 0";
    if (!(std::isfinite(c->input_min) && std::isfinite(c->input_max) && c->input_min < c->input_max))
        return "input_min must be below input_max, both finite";
    if (std::isnan(c->output_min) || std::isnan(c->output_max) || !(c->output_min < c->output_max))
        return "output_min must be below output_max";
    if (c->max_iterations < 1 || !(c->tolerance > 0.0) || !(c->admm_rho > 0.0) || !(c->admm_sigma > 0.0) ||
        !(c->admm_alpha > 0.0 && c->admm_alpha < 2.0))
        return "max_iterations must be >= 1, tolerance, admm_rho and admm_sigma > 0, admm_alpha in (0, 2)";
    return nullptr;
}

/* The cost's matrices from the weights of p (w_out, move_weight, slack_weight): the
 * unconstrained gains, the QP's P, its constraint rows (the slack's scaling follows the
 * cost) and the KKT factor. Fixed capacities: no allocation, so mpc_set_weight may call
 * it between steps. nullptr, or why the weights do not make a cost. */
static const char *build_cost(mpc_t *p)
{
    const int np = p->np, nc = p->nc;
    const double wy = p->y_int / p->output_reference; // internal error -> cost units
    const double wu = p->u_int / p->input_reference;
    VecP w2(np);
    for (int i = 0; i < np; i++) {
        const double w = p->w_out(i) * wy;
        w2(i) = w * w;
    }
    p->lambda = p->move_weight * wu * wu;
    p->GtW = p->G.transpose() * w2.asDiagonal();
    MatC Dm = MatC::Identity(nc, nc);
    for (int j = 1; j < nc; j++)
        Dm(j, j - 1) = -1.0;
    MatC M = p->GtW * p->G + p->lambda * (Dm.transpose() * Dm);
    Eigen::LLT<MatC> llt(M);
    if (llt.info() != Eigen::Success)
        return "the cost does not determine the inputs (all weights zero?)";
    p->K_E = llt.solve(p->GtW);
    VecC e1 = VecC::Zero(nc);
    e1(0) = p->lambda;
    p->k_u = llt.solve(e1);

    // QP data: P = 2 blkdiag(M, rho_eps~), normalised.
    const double rho_eps = p->slack_weight * wy * wy;
    // The slack is scaled, eps = eps_scale e~, so that its diagonal matches the
    // inputs' (rho_eps is usually >> the tracking weights; left unscaled, P would
    // be ill-conditioned and ADMM slow).
    MatZ P = MatZ::Zero(p->nz, p->nz);
    P.topLeftCorner(nc, nc) = 2.0 * M;
    p->eps_scale = 1.0;
    if (p->soft) {
        p->eps_scale = std::sqrt(M.diagonal().mean() / rho_eps);
        P(nc, nc) = 2.0 * rho_eps * p->eps_scale * p->eps_scale;
    }
    p->cost_scale = 1.0 / P.diagonal().maxCoeff();
    p->P = p->cost_scale * P;
    p->Acon.setZero(p->m, p->nz);
    p->row_scale.setOnes(p->m);
    for (int j = 0; j < nc; j++)
        p->Acon(j, j) = 1.0;
    if (p->soft) {
        p->Acon(nc, nc) = 1.0;
        for (int i = 0; i < np; i++) {
            int ru = nc + 1 + 2 * i, rl = ru + 1;
            const double es = p->eps_scale;
            double s = 1.0 / std::sqrt(p->G.row(i).squaredNorm() + es * es);
            p->Acon.row(ru).head(nc) = s * p->G.row(i);
            p->Acon(ru, nc) = -s * es;
            p->Acon.row(rl).head(nc) = s * p->G.row(i);
            p->Acon(rl, nc) = s * es;
            p->row_scale(ru) = p->row_scale(rl) = s;
        }
    }
    p->AtA.noalias() = p->Acon.transpose() * p->Acon;
    p->KKT = p->P + p->sigma * MatZ::Identity(p->nz, p->nz) + p->rho * p->AtA;
    p->kkt.compute(p->KKT);
    if (p->kkt.info() != Eigen::Success)
        return "the QP's KKT matrix is not positive definite";
    return nullptr;
}

mpc_t *mpc_create(const mpc_config_t *cfg, char *why, size_t why_bytes)
{
    const char *problem = config_problem(cfg);
    mpc_t *p = nullptr;
    if (problem)
        goto fail;
    problem = "out of memory";
    p = new (std::nothrow) mpc;
    if (!p)
        goto fail;
    {
        const int nx = cfg->n_state, np = cfg->prediction_horizon, nc = cfg->control_horizon;
        p->nx = nx;
        p->np = np;
        p->nc = nc;
        p->soft = std::isfinite(cfg->output_min) || std::isfinite(cfg->output_max);
        p->nz = nc + (p->soft ? 1 : 0);
        p->m = nc + (p->soft ? 1 + 2 * np : 0);
        p->A = RowMajorMap(cfg->A, nx, nx);
        p->B = ConstVecMap(cfg->B, nx);
        p->C = ConstVecMap(cfg->C, nx);
        p->u_int = cfg->input_max - cfg->input_min;
        double gain = 0.0;
        if (mpc_static_gain(nx, cfg->A, cfg->B, cfg->C, &gain) != 0)
            gain = 0.0;
        p->y_int = std::fabs(gain) > 0.0 ? std::fabs(gain) * p->u_int : cfg->output_reference;
        p->u_min = cfg->input_min / p->u_int;
        p->u_max = cfg->input_max / p->u_int;
        p->y_min = cfg->output_min / p->y_int;
        p->y_max = cfg->output_max / p->y_int;
        p->rho = cfg->admm_rho;
        p->sigma = cfg->admm_sigma;
        p->alpha = cfg->admm_alpha;
        p->tol = cfg->tolerance;
        p->max_iterations = cfg->max_iterations;

        // Prediction matrices in internal units.
        RowX Ct = p->C.transpose() / p->y_int;
        VecX Bt = p->B * p->u_int;
        p->F.resize(np, nx);
        VecP h(np); // Markov parameters h_l = C~ A^(l-1) B~, l = 1..Np
        {
            RowX CA = Ct;
            for (int i = 0; i < np; i++) {
                h(i) = (CA * Bt)(0);
                CA = (CA * p->A).eval();
                p->F.row(i) = CA;
            }
        }
        p->G.setZero(np, nc);
        for (int i = 1; i <= np; i++)
            for (int j = 0; j < nc; j++) {
                if (j < nc - 1) {
                    if (i > j)
                        p->G(i - 1, j) = h(i - j - 1);
                } else {
                    for (int l = nc - 1; l <= i - 1; l++)
                        p->G(i - 1, j) += h(i - l - 1);
                }
            }
        p->w_out.resize(np);
        for (int i = 0; i < np; i++)
            p->w_out(i) = cfg->output_weights ? cfg->output_weights[i] : cfg->output_weight;
        p->move_weight = cfg->move_weight;
        p->slack_weight = cfg->slack_weight;
        p->output_reference = cfg->output_reference;
        p->input_reference = cfg->input_reference;
        if ((problem = build_cost(p)))
            goto fail;

        p->lower.resize(p->m);
        p->upper.resize(p->m);
        p->E.resize(np);
        p->c.resize(np);
        p->Y.resize(np);
        p->U.resize(nc);
        for (auto *v : {&p->q, &p->x, &p->xt, &p->rhs, &p->Px})
            v->setZero(p->nz);
        for (auto *v : {&p->z, &p->zt, &p->zr, &p->y, &p->Ax, &p->tmp})
            v->setZero(p->m);
        p->x_hat.setZero(nx);
        p->x_next.setZero(nx);
        p->u_prev = 0.0;
        p->warm = false;
        p->info = mpc_info_t{};
    }
    return p;
fail:
    delete p;
    if (why && why_bytes > 0)
        std::snprintf(why, why_bytes, "mpc: %s", problem);
    return nullptr;
}

int mpc_set_weight(mpc_t *p, const char *name, double value)
{
    const bool output = !std::strcmp(name, "output_weight"), move = !std::strcmp(name, "move_weight"),
               slack = !std::strcmp(name, "slack_weight");
    if (!(output || move || slack) || !std::isfinite(value) || value < 0.0 || (slack && !(value > 0.0)))
        return MPC_E_CONFIG;
    const VecP w_before = p->w_out;
    const double move_before = p->move_weight, slack_before = p->slack_weight;
    if (output)
        p->w_out.setConstant(value);
    else
        (move ? p->move_weight : p->slack_weight) = value;
    if (build_cost(p)) { /* not a cost: the previous one back (it was one) */
        p->w_out = w_before;
        p->move_weight = move_before;
        p->slack_weight = slack_before;
        build_cost(p);
        return MPC_E_CONFIG;
    }
    p->warm = false; /* ADMM's dual belongs to the old cost */
    return MPC_OK;
}

int mpc_set_bounds(mpc_t *p, double input_min, double input_max, double output_min, double output_max)
{
    if (!(std::isfinite(input_min) && std::isfinite(input_max) && input_min < input_max) ||
        std::isnan(output_min) || std::isnan(output_max) || !(output_min < output_max))
        return MPC_E_CONFIG;
    if (!p->soft && (std::isfinite(output_min) || std::isfinite(output_max)))
        return MPC_E_CONFIG; /* the slack and its rows are made at create */
    p->u_min = input_min / p->u_int;
    p->u_max = input_max / p->u_int;
    p->y_min = output_min / p->y_int;
    p->y_max = output_max / p->y_int;
    p->warm = false;
    return MPC_OK;
}

void mpc_destroy(mpc_t *mpc)
{
    delete mpc;
}

int mpc_prediction_horizon(const mpc_t *mpc)
{
    return mpc->np;
}
int mpc_control_horizon(const mpc_t *mpc)
{
    return mpc->nc;
}

void mpc_info(const mpc_t *mpc, mpc_info_t *out)
{
    *out = mpc->info;
}

void mpc_reset(mpc_t *mpc, const double *x_hat, double u_prev)
{
    if (x_hat)
        mpc->x_hat = ConstVecMap(x_hat, mpc->nx);
    else
        mpc->x_hat.setZero();
    mpc->u_prev = u_prev;
    mpc->warm = false;
    mpc->y.setZero();
}

// Projection onto [lower, upper] of the (row-scaled) constraints.
static void project(const mpc_t *p, const VecR &v, VecR &out)
{
    out = v.cwiseMax(p->lower).cwiseMin(p->upper);
}

// OSQP's step-size adaptation (Stellato et al. 2020, Sec. 5.2): rho scaled by the
// square root of the ratio of the normalised primal and dual residuals, refactorised
// only when it moves by more than 5x. The factor has fixed maximal size: no heap.
static void set_rho(mpc_t *p, double rho)
{
    p->rho = rho;
    p->KKT = p->P;
    p->KKT.diagonal().array() += p->sigma;
    p->KKT += rho * p->AtA;
    p->kkt.compute(p->KKT);
}

static int admm(mpc_t *p)
{
    const double sigma = p->sigma, alpha = p->alpha;
    double rho = p->rho;
    p->Ax.noalias() = p->Acon * p->x;
    project(p, p->Ax, p->z);
    if (!p->warm)
        p->y.setZero();
    int it = 0;
    for (it = 1; it <= p->max_iterations; it++) {
        p->tmp = rho * p->z - p->y;
        p->rhs = sigma * p->x - p->q;
        p->rhs.noalias() += p->Acon.transpose() * p->tmp;
        p->xt = p->rhs;
        p->kkt.solveInPlace(p->xt);
        p->zt.noalias() = p->Acon * p->xt;
        p->x = alpha * p->xt + (1.0 - alpha) * p->x;
        p->zr = alpha * p->zt + (1.0 - alpha) * p->z;
        p->tmp = p->zr + p->y / rho;
        project(p, p->tmp, p->z);
        p->y += rho * (p->zr - p->z);
        // Residuals (Stellato et al. 2020, Sec. 3.4), absolute = relative tolerance.
        p->Ax.noalias() = p->Acon * p->x;
        p->Px.noalias() = p->P * p->x;
        p->rhs = p->Px + p->q;
        p->rhs.noalias() += p->Acon.transpose() * p->y;
        double r_prim = (p->Ax - p->z).lpNorm<Eigen::Infinity>();
        double r_dual = p->rhs.lpNorm<Eigen::Infinity>();
        double s_prim = std::fmax(p->Ax.lpNorm<Eigen::Infinity>(), p->z.lpNorm<Eigen::Infinity>());
        double s_dual = std::fmax(p->Px.lpNorm<Eigen::Infinity>(), p->q.lpNorm<Eigen::Infinity>());
        if (r_prim <= p->tol * (1.0 + s_prim) && r_dual <= p->tol * (1.0 + s_dual))
            return it;
        if (it % 10 == 0) {
            double s_dual_y = (p->Acon.transpose() * p->y).lpNorm<Eigen::Infinity>();
            double num = r_prim / (s_prim + 1e-30), den = r_dual / (std::fmax(s_dual, s_dual_y) + 1e-30);
            double rho_new = std::fmin(std::fmax(rho * std::sqrt(num / (den + 1e-30)), 1e-6), 1e6);
            if (rho_new > 5.0 * rho || rho_new < 0.2 * rho) {
                set_rho(p, rho_new);
                rho = rho_new;
            }
        }
    }
    return -(it - 1);
}

// Exact solution on the active set guessed from (z, y); accepted only when it is
// primal feasible and its multipliers have the right signs. Returns true if accepted.
static bool polish(mpc_t *p)
{
    const int nz = p->nz;
    // Guess: rows ADMM holds at a bound (OSQP's test), the largest multipliers first,
    // at most nz of them (several output rows can touch the bound at once: keep the
    // strongest; the checks below reject a wrong guess).
    int na = 0;
    for (int i = 0; i < p->m; i++) {
        int side = 0;
        if (p->z(i) - p->lower(i) < -p->y(i))
            side = -1;
        else if (p->upper(i) - p->z(i) < p->y(i))
            side = 1;
        if (!side)
            continue;
        int at = na < nz ? na++ : nz; // insertion by |y|, dropping the weakest
        while (at > 0 && std::fabs(p->y(p->active_row[at - 1])) < std::fabs(p->y(i))) {
            if (at < nz) {
                p->active_row[at] = p->active_row[at - 1];
                p->active_side[at] = p->active_side[at - 1];
            }
            at--;
        }
        if (at < nz) {
            p->active_row[at] = i;
            p->active_side[at] = side;
        }
    }
    const int n = nz + na;
    p->Kp.setZero(n, n);
    p->Kp.topLeftCorner(nz, nz) = p->P;
    p->kp_rhs.resize(n);
    p->kp_rhs.head(nz) = -p->q;
    for (int a = 0; a < na; a++) {
        int i = p->active_row[a];
        p->Kp.row(nz + a).head(nz) = p->Acon.row(i);
        p->Kp.col(nz + a).head(nz) = p->Acon.row(i).transpose();
        p->kp_rhs(nz + a) = p->active_side[a] < 0 ? p->lower(i) : p->upper(i);
    }
    p->kp_lu.compute(p->Kp);
    p->kp_sol.noalias() = p->kp_lu.solve(p->kp_rhs);
    if (!p->kp_sol.allFinite())
        return false;
    const double feas =
        1e-9 * (1.0 + p->kp_rhs.lpNorm<Eigen::Infinity>() + p->upper.head(p->nc).lpNorm<Eigen::Infinity>());
    p->Ax.noalias() = p->Acon * p->kp_sol.head(nz);
    if (((p->Ax - p->lower).array() < -feas).any() || ((p->Ax - p->upper).array() > feas).any())
        return false;
    for (int a = 0; a < na; a++)
        if (p->kp_sol(nz + a) * p->active_side[a] < -1e-12)
            return false; // a multiplier pulls the wrong way: not the optimal face
    p->x = p->kp_sol.head(nz);
    p->y.setZero();
    for (int a = 0; a < na; a++)
        p->y(p->active_row[a]) = p->kp_sol(nz + a);
    return true;
}

int mpc_solve(mpc_t *p, const double *x, double d, double u_prev, const double *r, double *u_out)
{
    const int np = p->np, nc = p->nc;
    if (!x || !r || !u_out || !all_finite(x, p->nx) || !all_finite(r, np) || !std::isfinite(d) ||
        !std::isfinite(u_prev))
        return MPC_E_INPUT;
    Eigen::Map<const VecX> xm(x, p->nx);
    Eigen::Map<const VecP> rm(r, np);
    Eigen::Map<VecC> um(u_out, nc);
    const double up = u_prev / p->u_int;
    // Free response c = F x + d, error to remove E = R - c (internal units).
    p->c.noalias() = p->F * xm;
    p->c.array() += d / p->y_int;
    p->E = rm / p->y_int - p->c;
    p->U.noalias() = p->K_E * p->E;
    p->U += p->k_u * up;
    p->info.solves++;
    p->info.slack = 0.0;
    bool feasible = (p->U.array() >= p->u_min).all() && (p->U.array() <= p->u_max).all();
    if (feasible && p->soft) {
        p->Y = p->c;
        p->Y.noalias() += p->G * p->U;
        feasible = (p->Y.array() >= p->y_min).all() && (p->Y.array() <= p->y_max).all();
    }
    if (feasible) {
        p->info.status = MPC_SOLVED_UNCONSTRAINED;
        p->info.iterations = 0;
        p->x.head(nc) = p->U;
        if (p->soft)
            p->x(nc) = 0.0;
        p->warm = false;
    } else if (nc == 1 && !p->soft) {
        // A scalar convex QP with a box: its minimiser is the clamped stationary point.
        p->U(0) = std::fmin(std::fmax(p->U(0), p->u_min), p->u_max);
        p->info.status = MPC_SOLVED_UNCONSTRAINED;
        p->info.iterations = 0;
        p->x(0) = p->U(0);
        p->warm = false;
    } else {
        // q = -2 (G^T W E + lambda e1 u_prev), scaled; bounds of the scaled rows.
        p->q.head(nc).noalias() = p->GtW * p->E;
        p->q(0) += p->lambda * up;
        p->q.head(nc) *= -2.0 * p->cost_scale;
        p->lower.head(nc).setConstant(p->u_min);
        p->upper.head(nc).setConstant(p->u_max);
        if (p->soft) {
            p->q(nc) = 0.0;
            p->lower(nc) = 0.0;
            p->upper(nc) = HUGE_VAL;
            for (int i = 0; i < np; i++) {
                int ru = nc + 1 + 2 * i, rl = ru + 1;
                p->lower(ru) = -HUGE_VAL;
                p->upper(ru) = (p->y_max - p->c(i)) * p->row_scale(ru);
                p->lower(rl) = (p->y_min - p->c(i)) * p->row_scale(rl);
                p->upper(rl) = HUGE_VAL;
            }
        }
        if (!p->warm)
            p->x.head(nc) = p->U; // start from the unconstrained minimiser
        int it = admm(p);
        bool polished = polish(p);
        p->info.admm_solves++;
        p->info.polished_solves += polished;
        p->info.iterations = it > 0 ? it : -it;
        p->info.status = polished ? MPC_SOLVED_POLISHED : (it > 0 ? MPC_SOLVED : MPC_MAX_ITERATIONS);
        if (!polished && it <= 0)
            p->info.max_iteration_solves++;
        p->U = p->x.head(nc).cwiseMax(p->u_min).cwiseMin(p->u_max);
        if (p->soft)
            p->info.slack = std::fmax(p->x(nc), 0.0) * p->eps_scale * p->y_int;
        p->warm = true;
    }
    um = p->U * p->u_int;
    // Warm start for the next sample: the plan shifted by one, last move held.
    for (int j = 0; j + 1 < nc; j++)
        p->x(j) = p->x(j + 1);
    const double u0 = u_out[0];
    p->info.input_at_bound = u0 <= p->u_min * p->u_int ? -1 : (u0 >= p->u_max * p->u_int ? 1 : 0);
    return MPC_OK;
}

int mpc_step(mpc_t *p, double y_measured, const double *r, double *u_out)
{
    if (!std::isfinite(y_measured))
        return MPC_E_INPUT;
    const double d = y_measured - p->C.dot(p->x_hat);
    double U[MPC_MAX_CONTROL];
    int rc = mpc_solve(p, p->x_hat.data(), d, p->u_prev, r, U);
    if (rc != MPC_OK)
        return rc;
    *u_out = U[0];
    p->x_next.noalias() = p->A * p->x_hat;
    p->x_next += p->B * U[0];
    p->x_hat = p->x_next;
    p->u_prev = U[0];
    return MPC_OK;
}

} // extern "C"
