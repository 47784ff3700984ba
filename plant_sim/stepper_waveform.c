/* The stepper's waveforms: tables of c1, c2, s1, s2 over the commutation angle, and the
 * shape of seed 003's Figure 5 (docs/models.md, "Waveforms"). */
#include "stepper.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "csv_columns.h"

static const double two_pi = 2.0 * M_PI;

void stepper_waveform_shape_default(stepper_waveform_shape_t *shape)
{
    shape->clamp_low_V = 0.0;
    shape->clamp_high_V = 150.0;
    shape->shear_amplitude_V = 100.0;
    shape->transition_rad = M_PI / 4.0;
    shape->n_points = 1024;
}

/* Raised-cosine ramp 0 -> 1 over t in [0, 1], flat outside. */
static double ramp(double t)
{
    return t <= 0.0 ? 0.0 : t >= 1.0 ? 1.0 : 0.5 * (1.0 - cos(M_PI * t));
}

/* Group 1's clamp and shear at alpha in [0, 2 pi); group 2's are these at alpha - pi. */
static void group1(const stepper_waveform_shape_t *sh, double alpha, double *clamp_V, double *shear_V)
{
    const double tau = sh->transition_rad, drive = M_PI - tau;
    /* clamp: high through A and B's first half, falls in B's second half, low through C,
     * rises in D's first half. */
    double up;
    if (alpha < M_PI - 0.5 * tau)
        up = 1.0;
    else if (alpha < M_PI)
        up = 1.0 - ramp((alpha - (M_PI - 0.5 * tau)) / (0.5 * tau));
    else if (alpha < two_pi - tau)
        up = 0.0;
    else
        up = ramp((alpha - (two_pi - tau)) / (0.5 * tau));
    *clamp_V = sh->clamp_low_V + (sh->clamp_high_V - sh->clamp_low_V) * up;
    /* shear: -S -> +S while clamped (A), held (B), +S -> -S while lifted (C), held (D). */
    double s;
    if (alpha < drive)
        s = -1.0 + 2.0 * ramp(alpha / drive);
    else if (alpha < M_PI)
        s = 1.0;
    else if (alpha < M_PI + drive)
        s = 1.0 - 2.0 * ramp((alpha - M_PI) / drive);
    else
        s = -1.0;
    *shear_V = sh->shear_amplitude_V * s;
}

int stepper_waveform_seed003(const stepper_waveform_shape_t *sh, stepper_waveform_t *wf, char *why,
                             size_t why_bytes)
{
    if (!(isfinite(sh->clamp_low_V) && isfinite(sh->clamp_high_V) && sh->clamp_low_V < sh->clamp_high_V &&
          isfinite(sh->shear_amplitude_V) && sh->shear_amplitude_V > 0.0 && sh->transition_rad > 0.0 &&
          sh->transition_rad < M_PI && sh->n_points >= 8 && sh->n_points <= STEPPER_WAVEFORM_POINTS_MAX)) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes,
                     "waveform shape: need clamp_low_V < clamp_high_V, shear_amplitude_V > 0, "
                     "0 < transition_rad < pi, 8 <= n_points <= %d",
                     STEPPER_WAVEFORM_POINTS_MAX);
        return STEPPER_E_CONFIG;
    }
    wf->n_points = sh->n_points;
    for (int j = 0; j < sh->n_points; j++) {
        double alpha = two_pi * j / sh->n_points;
        double alpha2 = fmod(alpha + M_PI, two_pi);
        wf->alpha_rad[j] = alpha;
        group1(sh, alpha, &wf->u_V[STEPPER_C1][j], &wf->u_V[STEPPER_S1][j]);
        group1(sh, alpha2, &wf->u_V[STEPPER_C2][j], &wf->u_V[STEPPER_S2][j]);
    }
    return STEPPER_OK;
}

int stepper_waveform_check(const stepper_waveform_t *wf, char *why, size_t why_bytes)
{
    const char *bad = NULL;
    if (wf->n_points < 2 || wf->n_points > STEPPER_WAVEFORM_POINTS_MAX)
        bad = "needs 2 .. 4096 points";
    for (int j = 0; !bad && j < wf->n_points; j++) {
        if (!(wf->alpha_rad[j] >= 0.0 && wf->alpha_rad[j] < two_pi))
            bad = "alpha_rad must lie in [0, 2 pi)";
        else if (j > 0 && !(wf->alpha_rad[j] > wf->alpha_rad[j - 1]))
            bad = "alpha_rad must be strictly increasing";
        for (int i = 0; !bad && i < STEPPER_CHANNELS; i++)
            if (!isfinite(wf->u_V[i][j]))
                bad = "voltages must be finite";
    }
    if (!bad)
        return STEPPER_OK;
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, "waveform table: %s", bad);
    return STEPPER_E_CONFIG;
}

int stepper_waveform_load(const char *path, stepper_waveform_t *wf, char *why, size_t why_bytes)
{
    static const char *const names[] = {"alpha_rad", "c1_V", "c2_V", "s1_V", "s2_V"};
    double *col[5] = {0};
    size_t n = 0;
    if (csv_read_columns(path, 5, names, col, &n, why, why_bytes) != 0)
        return -1;
    int rc = 0;
    if (n < 2 || n > STEPPER_WAVEFORM_POINTS_MAX) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "%s: %zu rows, need 2 .. %d", path, n, STEPPER_WAVEFORM_POINTS_MAX);
        rc = -1;
    } else {
        wf->n_points = (int)n;
        for (size_t j = 0; j < n; j++) {
            wf->alpha_rad[j] = col[0][j];
            for (int i = 0; i < STEPPER_CHANNELS; i++)
                wf->u_V[i][j] = col[1 + i][j];
        }
        char inner[200];
        if (stepper_waveform_check(wf, inner, sizeof inner) != STEPPER_OK) {
            if (why && why_bytes > 0)
                snprintf(why, why_bytes, "%s: %s", path, inner);
            rc = -1;
        }
    }
    for (int i = 0; i < 5; i++)
        free(col[i]);
    return rc;
}

void stepper_waveform_eval(const stepper_waveform_t *wf, double alpha_rad, double *u_V)
{
    double a = fmod(alpha_rad, two_pi);
    if (a < 0.0)
        a += two_pi;
    const int n = wf->n_points;
    /* the segment [j, j+1] holding a, the last one wrapping to alpha_0 + 2 pi */
    int lo = 0, hi = n;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (wf->alpha_rad[mid] <= a)
            lo = mid;
        else
            hi = mid;
    }
    int j0, j1;
    double a0, a1;
    if (a < wf->alpha_rad[0]) { /* before the first point: the wrap segment */
        j0 = n - 1, j1 = 0;
        a0 = wf->alpha_rad[n - 1] - two_pi, a1 = wf->alpha_rad[0];
    } else {
        j0 = lo, j1 = lo + 1 < n ? lo + 1 : 0;
        a0 = wf->alpha_rad[j0];
        a1 = lo + 1 < n ? wf->alpha_rad[j1] : wf->alpha_rad[0] + two_pi;
    }
    double t = (a - a0) / (a1 - a0);
    for (int i = 0; i < STEPPER_CHANNELS; i++)
        u_V[i] = wf->u_V[i][j0] + t * (wf->u_V[i][j1] - wf->u_V[i][j0]);
}
