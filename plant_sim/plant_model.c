#include "plant_model.h"

#include <math.h>

/* Seed 001 eqs. (1), (4), (6)-(8) (docs/papers.md): each play moves from its state at
 * the last sample instant, which a monotone input makes exact. */
double plant_model_mpi_free_m(const plant_model_t *p, double va_V, double *slope_m_per_V)
{
    const pi_config_t *m = &p->cfg.mpi;
    double v = 0.0, dv = 0.0;
    for (int i = 0; i < m->n_play; i++) {
        const double r = m->play_threshold[i], y0 = p->play_y[i];
        v += m->play_weight[i] * play_step(r, va_V, y0);
        if (va_V - r > y0 || va_V + r < y0)      /* the play is being pushed */
            dv += m->play_weight[i];
    }
    if (m->n_dead_zone == 0) {
        if (slope_m_per_V)
            *slope_m_per_V = dv;
        return v;
    }
    double dz = 0.0;
    for (int j = 0; j < m->n_dead_zone; j++)
        if (!(m->dead_zone_threshold[j] > 0.0) || v > m->dead_zone_threshold[j])
            dz += m->dead_zone_weight[j];
    if (slope_m_per_V)
        *slope_m_per_V = dz * dv;
    return dead_zone_sum(m->n_dead_zone, m->dead_zone_threshold, m->dead_zone_weight, v);
}

void plant_model_mpi_commit(plant_model_t *p, double va_V)
{
    const pi_config_t *m = &p->cfg.mpi;
    for (int i = 0; i < m->n_play; i++)
        p->play_y[i] = play_step(m->play_threshold[i], va_V, p->play_y[i]);
}

/* The tighter of two rules per state.
 * (1) rtol times each state's full range (the skeleton's rule, so a smaller rtol
 *     tightens everything). (2) With absolute_tolerance_m = e at the output, the stack
 *     may be off by e / AF; a velocity error of w_n e / AF is that of a ringing of that
 *     amplitude at the resonance; va and h move x by d per volt and 1:1 (quasi-
 *     statically, x = d va - h), so their shares are e / (AF d) and e / AF. */
void plant_model_tolerances(const plant_model_t *m, double *tol)
{
    const plant_config_t *c = &m->cfg;
    double omega_n = sqrt(c->stiffness_N_per_m / c->mass_kg);
    double d = c->bouc_wen.d_m_per_V;
    double range_V = fmax(fabs(c->amplifier_min_V), fabs(c->amplifier_max_V));
    double range_m = d * range_V;
    tol[S_VA] = c->relative_tolerance * range_V;
    tol[S_X] = c->relative_tolerance * range_m;
    tol[S_V] = c->relative_tolerance * range_m * omega_n;
    tol[S_H] = c->relative_tolerance * range_m * 0.1;
    if (c->absolute_tolerance_m > 0.0) {
        double e_x = c->absolute_tolerance_m / c->amplification;
        tol[S_VA] = fmin(tol[S_VA], e_x / d);
        tol[S_X] = fmin(tol[S_X], e_x);
        tol[S_V] = fmin(tol[S_V], e_x * omega_n);
        tol[S_H] = fmin(tol[S_H], e_x);
    }
    if (m->creep_base > S_YS)
        tol[S_YS] = tol[S_X] * c->amplification;
    for (int i = 0; i < c->creep_n; i++) /* a creep state moves x 1:1 */
        tol[m->creep_base + i] = tol[S_X];
}
