/* pea_linalg: the dense linear algebra of set-up code (create functions), Eigen behind
 * a C API. Matrices are row-major arrays of double, n x n with n <= PEA_LINALG_N_MAX;
 * the caller owns every buffer. Neither function allocates (Eigen's fixed maximal
 * sizes: tests/common/test_linalg.cpp runs them under EIGEN_RUNTIME_NO_MALLOC), but
 * both are O(n^3) work for create, not for a step.
 * Returns 0, or a negative pea_linalg_error_t. */
#ifndef PEA_LINALG_H
#define PEA_LINALG_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PEA_LINALG_N_MAX 24

typedef enum {
    PEA_LINALG_OK = 0,
    PEA_LINALG_E_SIZE = -1,     /* n or nrhs is 0 or above PEA_LINALG_N_MAX */
    PEA_LINALG_E_SINGULAR = -2, /* a is not invertible (full-pivot LU rank below n) */
    PEA_LINALG_E_NONFINITE = -3 /* a NaN or infinity in the input or the result */
} pea_linalg_error_t;

/* e = exp(a), n x n: Eigen's scaling and squaring with Pade approximants (Higham 2005,
 * unsupported/Eigen/MatrixFunctions). Badly scaled systems should be balanced first. */
int pea_linalg_expm(size_t n, const double *a, double *e);

/* x = a^-1 b: a n x n, b and x n x nrhs (x may not alias b), by full-pivot LU. */
int pea_linalg_solve(size_t n, const double *a, size_t nrhs, const double *b, double *x);

#ifdef __cplusplus
}
#endif

#endif
