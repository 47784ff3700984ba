// pea_linalg: Eigen::Map over the caller's row-major buffers; every temporary has a
// fixed maximal size (MaxRows/MaxCols), so nothing touches the heap.
#include "pea_linalg.h"

#include <Eigen/Dense>
#include <unsupported/Eigen/MatrixFunctions>

namespace
{

constexpr int kMax = PEA_LINALG_N_MAX;
using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, kMax, kMax>;
using ConstMap = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
using OutMap = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;

bool size_ok(size_t n) { return n > 0 && n <= static_cast<size_t>(kMax); }

} // namespace

extern "C" int pea_linalg_expm(size_t n, const double *a, double *e)
{
    if (!size_ok(n))
        return PEA_LINALG_E_SIZE;
    const auto rows = static_cast<Eigen::Index>(n);
    const Mat m = ConstMap(a, rows, rows);
    if (!m.allFinite())
        return PEA_LINALG_E_NONFINITE;
    Mat out(rows, rows);
    out = m.exp();
    if (!out.allFinite())
        return PEA_LINALG_E_NONFINITE;
    OutMap(e, rows, rows) = out;
    return PEA_LINALG_OK;
}

extern "C" int pea_linalg_solve(size_t n, const double *a, size_t nrhs, const double *b, double *x)
{
    if (!size_ok(n) || !size_ok(nrhs))
        return PEA_LINALG_E_SIZE;
    const auto rows = static_cast<Eigen::Index>(n), cols = static_cast<Eigen::Index>(nrhs);
    const Mat m = ConstMap(a, rows, rows), rhs = ConstMap(b, rows, cols);
    if (!m.allFinite() || !rhs.allFinite())
        return PEA_LINALG_E_NONFINITE;
    const Eigen::FullPivLU<Mat> lu(m);
    if (!lu.isInvertible())
        return PEA_LINALG_E_SINGULAR;
    Mat out(rows, cols);
    out.noalias() = lu.solve(rhs);
    if (!out.allFinite())
        return PEA_LINALG_E_NONFINITE;
    OutMap(x, rows, cols) = out;
    return PEA_LINALG_OK;
}
