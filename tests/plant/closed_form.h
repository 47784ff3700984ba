/* Closed-form responses of the plant with hysteresis off, for the tests (independent
 * of CVODE: complex arithmetic only).
 *
 * The stack  m x'' + b x' + k x = k d va  has  G2(s) = w^2 / (s^2 + 2 z w s + w^2),
 * w = sqrt(k/m), z = b / (2 sqrt(k m)), wd = w sqrt(1 - z^2), p = -z w + i wd.
 *
 * Ideal amplifier, unit step of va at t = 0 from rest:
 *   s2(t) = 1 - e^{-z w t} (cos wd t + z / sqrt(1 - z^2) sin wd t).
 *
 * First-order amplifier (or a first-order sensor: a linear chain commutes), pole a:
 *   X(s) = a w^2 / (s (s + a) (s^2 + 2 z w s + w^2)); partial fractions
 *   s3(t) = 1 + A e^{-a t} + 2 Re(R e^{p t}),
 *   A = Res_{s=-a} X = a w^2 / ((-a)(a^2 - 2 z w a + w^2)) = -w^2 / (a^2 - 2 z w a + w^2),
 *   R = Res_{s=p} X = a w^2 / (p (p + a) (p - conj p)),  p - conj p = 2 i wd.
 * From rest x(0) = x'(0) = x''(0) = 0:  1 + A + 2 Re R = 0,  -a A + 2 Re(R p) = 0,
 * a^2 A + 2 Re(R p^2) = 0 (closed_form_check asserts them, a check of the algebra).
 *
 * A ZOH input u_j held over [jT, (j+1)T) is a sum of steps (u_j - u_{j-1}) at jT, so
 *   x(nT) = d g sum_{j<n} (u_j - u_{j-1}) s(nT - jT),  u_{-1} = 0 (start at rest, 0 V).
 * That is exact for the linear plant and is what the tests compare against. */
#ifndef PEA_TEST_CLOSED_FORM_H
#define PEA_TEST_CLOSED_FORM_H

#include <complex.h>
#include <math.h>

typedef struct {
    double w, z, wd, a;      /* a <= 0: ideal first stage (second-order response) */
    double complex p, R;
    double A;
} closed_form_t;

static inline closed_form_t closed_form(double m, double b, double k, double a_per_s)
{
    closed_form_t c;
    c.w = sqrt(k / m);
    c.z = b / (2.0 * sqrt(k * m));
    c.wd = c.w * sqrt(1.0 - c.z * c.z);
    c.a = a_per_s;
    c.p = CMPLX(-c.z * c.w, c.wd);
    c.A = 0.0;
    c.R = 0.0;
    if (a_per_s > 0.0) {
        c.A = -c.w * c.w / (a_per_s * a_per_s - 2.0 * c.z * c.w * a_per_s + c.w * c.w);
        c.R = a_per_s * c.w * c.w / (c.p * (c.p + a_per_s) * CMPLX(0.0, 2.0 * c.wd));
    }
    return c;
}

/* Unit step response at t >= 0. */
static inline double closed_form_step(const closed_form_t *c, double t)
{
    if (c->a <= 0.0)
        return 1.0 - exp(-c->z * c->w * t) * (cos(c->wd * t) + c->z / sqrt(1.0 - c->z * c->z) * sin(c->wd * t));
    return 1.0 + c->A * exp(-c->a * t) + 2.0 * creal(c->R * cexp(c->p * t));
}

/* Largest of the three initial conditions of the third-order form (should be ~0). */
static inline double closed_form_check(const closed_form_t *c)
{
    double e0 = fabs(1.0 + c->A + 2.0 * creal(c->R));
    double e1 = fabs(-c->a * c->A + 2.0 * creal(c->R * c->p)) / c->w;
    double e2 = fabs(c->a * c->a * c->A + 2.0 * creal(c->R * c->p * c->p)) / (c->w * c->w);
    return fmax(e0, fmax(e1, e2));
}

/* x(nT) / (d g) for the ZOH sequence u[0..n-1] (superposition of steps). */
static inline double closed_form_zoh(const closed_form_t *c, const double *u, int n, double T)
{
    double x = 0.0, prev = 0.0;
    for (int j = 0; j < n; j++) {
        x += (u[j] - prev) * closed_form_step(c, (double)(n - j) * T);
        prev = u[j];
    }
    return x;
}

#endif
