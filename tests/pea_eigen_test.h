// Shared by the tests of Eigen code built with EIGEN_RUNTIME_NO_MALLOC (and assertions
// on): cmocka, and the test that a forbidden allocation really aborts, without which
// "no allocation" could not fail.
#ifndef PEA_EIGEN_TEST_H
#define PEA_EIGEN_TEST_H

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "build with EIGEN_RUNTIME_NO_MALLOC"
#endif

#include <Eigen/Dense>

#include <csetjmp>
#include <cstdarg>
#include <cstddef>
#include <sys/wait.h>
#include <unistd.h>

extern "C" {
#include <cmocka.h>
}

static inline void forbidden_allocation_aborts(void **)
{
    pid_t child = fork();
    assert_true(child >= 0);
    if (child == 0) {
        Eigen::internal::set_is_malloc_allowed(false);
        Eigen::VectorXd v(100); // must abort here
        v.setOnes();
        _exit(v.sum() > 0.0 ? 0 : 1);
    }
    int status = 0;
    assert_int_equal(waitpid(child, &status, 0), child);
    assert_true(WIFSIGNALED(status));
}

#endif
