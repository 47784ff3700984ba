/* Shared by the unit tests: cmocka, and a double-precision closeness assertion
 * (cmocka 1.1's assert_float_equal works in float, too coarse for these checks). */
#ifndef PEA_TEST_H
#define PEA_TEST_H

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#define assert_near(actual, expected, tolerance)                                         \
    do {                                                                                 \
        double a_ = (actual), e_ = (expected), t_ = (tolerance);                         \
        if (!(fabs(a_ - e_) <= t_))                                                      \
            fail_msg("%s = %.17g, expected %.17g within %.3g (off by %.3g)", #actual,    \
                     a_, e_, t_, fabs(a_ - e_));                                         \
    } while (0)

#endif
