#include "reference.h"

#include "pea_ini.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const reference_kind_names[] = {"sine", "triangle", "step", "staircase", "csv", "chirp", NULL};
static const char *const sweep_names[] = {"logarithmic", "linear", NULL};

void reference_config_default(reference_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->kind = REFERENCE_SINE;
    /* Seed 000 (docs/papers.md): tracking of a 1 Hz sine of 200 um. It is placed at 20-220 um because the
     * Bouc-Wen actuator keeps ~16 um at 0 V after its first cycle (the remanence seed 004
     * also reports) and reaches ~230 um at 150 V: the whole sine stays reachable. */
    cfg->min_m = 20e-6;
    cfg->max_m = 220e-6;
    cfg->frequency_Hz = 1.0;
    cfg->step_time_s = 0.0;
    cfg->dwell_s = 0.1;
    cfg->repeats = 1;
}

int reference_parse_levels(const char *text, double *levels, int max)
{
    int n = 0;
    const char *p = text;
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == ',')
            p++;
        if (!*p)
            return n;
        char *end = NULL;
        errno = 0;
        double v = strtod(p, &end);
        if (end == p || errno || !isfinite(v) || n >= max)
            return -1;
        levels[n++] = v;
        p = end;
        if (*p && *p != ' ' && *p != '\t' && *p != ',')
            return -1;
    }
}

int reference_config_check(const reference_config_t *c)
{
    if (c->kind < REFERENCE_SINE || c->kind > REFERENCE_CHIRP || !isfinite(c->min_m) || !isfinite(c->max_m) ||
        !isfinite(c->step_time_s))
        return -1;
    if ((c->kind == REFERENCE_SINE || c->kind == REFERENCE_TRIANGLE) &&
        !(c->frequency_Hz > 0.0 && isfinite(c->frequency_Hz)))
        return -1;
    if (c->kind == REFERENCE_STAIRCASE) {
        double levels[REFERENCE_MAX_LEVELS];
        if (reference_parse_levels(c->levels_m, levels, REFERENCE_MAX_LEVELS) < 1 ||
            !(c->dwell_s > 0.0 && isfinite(c->dwell_s)) || c->repeats < 1)
            return -1;
    }
    if (c->kind == REFERENCE_CSV && c->csv_path[0] == '\0')
        return -1;
    if (c->kind == REFERENCE_CHIRP &&
        !(c->frequency_Hz > 0.0 && c->end_frequency_Hz > 0.0 && isfinite(c->end_frequency_Hz) &&
          c->sweep_s > 0.0 && isfinite(c->sweep_s)))
        return -1;
    return 0;
}

/* Staircase plateau at t: level index j (or -1 after the last), high = min + A_j. */
static int staircase_at(const reference_config_t *c, int n, double t_s, int *high)
{
    *high = 0;
    if (t_s < 0.0)
        return -1;
    long long plateau = (long long)floor(t_s / c->dwell_s);
    long long per_level = 2LL * c->repeats;
    long long j = plateau / per_level;
    if (j >= n)
        return -1;
    *high = (int)(plateau % 2);
    return (int)j;
}

/* The chirp at t in [0, sweep_s]: phase [rad] and instantaneous frequency [Hz]. */
static void chirp_phase(const reference_config_t *c, double t_s, double *phi_rad, double *f_Hz)
{
    double f0 = c->frequency_Hz, f1 = c->end_frequency_Hz, T = c->sweep_s;
    if (c->sweep_linear || fabs(f1 - f0) <= 1e-12 * f0) {
        *f_Hz = f0 + (f1 - f0) * t_s / T;
        *phi_rad = 2.0 * M_PI * (f0 * t_s + 0.5 * (f1 - f0) * t_s * t_s / T);
    } else {
        double k = f1 / f0;
        *f_Hz = f0 * pow(k, t_s / T);
        *phi_rad = 2.0 * M_PI * f0 * T / log(k) * (pow(k, t_s / T) - 1.0);
    }
}

static void chirp_eval(const reference_config_t *c, double t_s, double *r_m, double *dr_m_per_s)
{
    double mid_m = 0.5 * (c->min_m + c->max_m), amp_m = 0.5 * (c->max_m - c->min_m);
    double t = fmin(fmax(t_s, 0.0), c->sweep_s), phi_rad, f_Hz;
    chirp_phase(c, t, &phi_rad, &f_Hz);
    double fade_s = fmin(10.0 / c->frequency_Hz, c->sweep_s / 4.0);
    double w = fmin(t / fade_s, 1.0), dw_per_s = t < fade_s ? 1.0 / fade_s : 0.0;
    *r_m = mid_m + amp_m * sin(phi_rad) * w;
    *dr_m_per_s = t_s > c->sweep_s || t_s < 0.0
                      ? 0.0
                      : amp_m * (cos(phi_rad) * 2.0 * M_PI * f_Hz * w + sin(phi_rad) * dw_per_s);
}

void reference_eval(const reference_config_t *c, double t_s, double *r_m, double *dr_m_per_s)
{
    double span_m = c->max_m - c->min_m;
    switch (c->kind) {
    case REFERENCE_SINE: {
        double w = 2.0 * M_PI * c->frequency_Hz;
        *r_m = c->min_m + span_m * 0.5 * (1.0 - cos(w * t_s));
        *dr_m_per_s = span_m * 0.5 * w * sin(w * t_s);
        return;
    }
    case REFERENCE_TRIANGLE: {
        double phase = t_s * c->frequency_Hz - floor(t_s * c->frequency_Hz); /* [0, 1) */
        double rate_m_per_s = 2.0 * span_m * c->frequency_Hz;
        if (phase < 0.5) {
            *r_m = c->min_m + 2.0 * span_m * phase;
            *dr_m_per_s = rate_m_per_s;
        } else {
            *r_m = c->max_m - 2.0 * span_m * (phase - 0.5);
            *dr_m_per_s = -rate_m_per_s;
        }
        return;
    }
    case REFERENCE_STEP:
        *r_m = t_s < c->step_time_s ? c->min_m : c->max_m;
        *dr_m_per_s = 0.0;
        return;
    case REFERENCE_STAIRCASE: {
        double levels[REFERENCE_MAX_LEVELS];
        int n = reference_parse_levels(c->levels_m, levels, REFERENCE_MAX_LEVELS), high;
        int j = n > 0 ? staircase_at(c, n, t_s, &high) : -1;
        *r_m = j >= 0 && high ? c->min_m + levels[j] : c->min_m;
        *dr_m_per_s = 0.0;
        return;
    }
    case REFERENCE_CHIRP:
        chirp_eval(c, t_s, r_m, dr_m_per_s);
        return;
    default:
        *r_m = c->min_m;
        *dr_m_per_s = 0.0;
        return;
    }
}

struct reference {
    reference_config_t cfg;
    double levels[REFERENCE_MAX_LEVELS];
    int n_levels;
    double *t_s, *r_m; /* csv table */
    size_t n_rows;
};

void reference_destroy(reference_t *ref)
{
    if (!ref)
        return;
    free(ref->t_s);
    free(ref->r_m);
    free(ref);
}

static int load_csv(reference_t *ref, char *why, size_t why_bytes)
{
    FILE *f = fopen(ref->cfg.csv_path, "r");
    if (!f)
        return snprintf(why, why_bytes, "[reference] csv_path '%s': %s", ref->cfg.csv_path, strerror(errno)),
               -1;
    char line[512];
    size_t cap = 0, lineno = 0;
    int rc = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        char *p = line;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p == '#' || *p == '\n' || *p == '\r' || *p == '\0')
            continue;
        char *end = NULL;
        double t = strtod(p, &end);
        if (end == p) {
            if (ref->n_rows == 0 && lineno == 1)
                continue; /* header */
            rc = (snprintf(why, why_bytes, "%s:%zu: expected 't_s, r_m'", ref->cfg.csv_path, lineno), -1);
            break;
        }
        p = end;
        while (*p == ' ' || *p == '\t' || *p == ',')
            p++;
        double r = strtod(p, &end);
        if (end == p || !isfinite(t) || !isfinite(r) ||
            (ref->n_rows > 0 && !(t > ref->t_s[ref->n_rows - 1]))) {
            rc = (snprintf(why, why_bytes, "%s:%zu: expected finite 't_s, r_m' with t increasing",
                           ref->cfg.csv_path, lineno),
                  -1);
            break;
        }
        if (ref->n_rows == cap) {
            cap = cap ? 2 * cap : 1024;
            double *nt = realloc(ref->t_s, cap * sizeof *nt);
            if (nt)
                ref->t_s = nt;
            double *nr = realloc(ref->r_m, cap * sizeof *nr);
            if (nr)
                ref->r_m = nr;
            if (!nt || !nr) {
                rc = (snprintf(why, why_bytes, "out of memory reading %s", ref->cfg.csv_path), -1);
                break;
            }
        }
        ref->t_s[ref->n_rows] = t;
        ref->r_m[ref->n_rows] = r;
        ref->n_rows++;
    }
    fclose(f);
    if (rc == 0 && ref->n_rows == 0)
        rc = (snprintf(why, why_bytes, "%s: no (t_s, r_m) rows", ref->cfg.csv_path), -1);
    return rc;
}

reference_t *reference_create(const reference_config_t *cfg, char *why, size_t why_bytes)
{
    if (reference_config_check(cfg) != 0) {
        snprintf(why, why_bytes,
                 "[reference]: needs finite min_m/max_m, frequency_Hz > 0 (sine, triangle), "
                 "levels_m, dwell_s > 0, repeats >= 1 (staircase), csv_path (csv), frequency_Hz > 0, "
                 "end_frequency_Hz > 0 and sweep_s > 0 (chirp)");
        return NULL;
    }
    reference_t *ref = calloc(1, sizeof *ref);
    if (!ref) {
        snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    ref->cfg = *cfg;
    if (cfg->kind == REFERENCE_STAIRCASE)
        ref->n_levels = reference_parse_levels(cfg->levels_m, ref->levels, REFERENCE_MAX_LEVELS);
    if (cfg->kind == REFERENCE_CSV && load_csv(ref, why, why_bytes) != 0)
        goto fail;
    return ref;
fail:
    reference_destroy(ref);
    return NULL;
}

reference_point_t reference_sample(const reference_t *ref, double t_s)
{
    const reference_config_t *c = &ref->cfg;
    reference_point_t p = {0};
    switch (c->kind) {
    case REFERENCE_STAIRCASE: {
        int high;
        int j = staircase_at(c, ref->n_levels, t_s, &high);
        p.r_m = j >= 0 && high ? c->min_m + ref->levels[j] : c->min_m;
        return p;
    }
    case REFERENCE_CSV: {
        size_t n = ref->n_rows;
        if (t_s <= ref->t_s[0] || n == 1) {
            p.r_m = ref->r_m[0];
            return p;
        }
        if (t_s >= ref->t_s[n - 1]) {
            p.r_m = ref->r_m[n - 1];
            return p;
        }
        size_t lo = 0, hi = n - 1; /* t[lo] <= t < t[hi] */
        while (hi - lo > 1) {
            size_t mid = lo + (hi - lo) / 2;
            if (ref->t_s[mid] <= t_s)
                lo = mid;
            else
                hi = mid;
        }
        double slope = (ref->r_m[hi] - ref->r_m[lo]) / (ref->t_s[hi] - ref->t_s[lo]);
        p.r_m = ref->r_m[lo] + slope * (t_s - ref->t_s[lo]);
        p.dr_m_per_s = slope;
        return p;
    }
    case REFERENCE_SINE: {
        double w = 2.0 * M_PI * c->frequency_Hz;
        reference_eval(c, t_s, &p.r_m, &p.dr_m_per_s);
        p.ddr_m_per_s2 = (c->max_m - c->min_m) * 0.5 * w * w * cos(w * t_s);
        return p;
    }
    default:
        reference_eval(c, t_s, &p.r_m, &p.dr_m_per_s);
        return p;
    }
}

int reference_level_index(const reference_t *ref, double t_s)
{
    if (ref->cfg.kind != REFERENCE_STAIRCASE)
        return -1;
    int high;
    return staircase_at(&ref->cfg, ref->n_levels, t_s, &high);
}

int reference_staircase_at(const reference_t *ref, double t_s, int *high, double *in_plateau_s)
{
    *high = 0;
    *in_plateau_s = 0.0;
    if (ref->cfg.kind != REFERENCE_STAIRCASE)
        return -1;
    int j = staircase_at(&ref->cfg, ref->n_levels, t_s, high);
    if (j >= 0)
        *in_plateau_s = t_s - floor(t_s / ref->cfg.dwell_s) * ref->cfg.dwell_s;
    return j;
}

double reference_level_amplitude_m(const reference_t *ref, int level)
{
    return level >= 0 && level < ref->n_levels ? ref->levels[level] : 0.0;
}

static const pea_ini_key_t reference_keys[] = {
    PEA_INI_CHOICE_KEY("reference", "kind", reference_config_t, kind, reference_kind_names),
    PEA_INI_KEY("reference", "min_m", PEA_INI_DOUBLE, reference_config_t, min_m),
    PEA_INI_KEY("reference", "max_m", PEA_INI_DOUBLE, reference_config_t, max_m),
    PEA_INI_RANGE_KEY("reference", "frequency_Hz", PEA_INI_DOUBLE, reference_config_t, frequency_Hz, 0.0,
                      PEA_RATE_MAX_HZ),
    PEA_INI_RANGE_KEY("reference", "step_time_s", PEA_INI_DOUBLE, reference_config_t, step_time_s, 0.0,
                      PEA_DURATION_MAX_S),
    PEA_INI_KEY("reference", "levels_m", PEA_INI_STRING, reference_config_t, levels_m),
    PEA_INI_RANGE_KEY("reference", "dwell_s", PEA_INI_DOUBLE, reference_config_t, dwell_s,
                      PEA_SAMPLE_PERIOD_MIN_S, PEA_DURATION_MAX_S),
    PEA_INI_KEY("reference", "repeats", PEA_INI_INT, reference_config_t, repeats),
    PEA_INI_KEY("reference", "csv_path", PEA_INI_STRING, reference_config_t, csv_path),
    PEA_INI_RANGE_KEY("reference", "end_frequency_Hz", PEA_INI_DOUBLE, reference_config_t, end_frequency_Hz, 0.0,
                      PEA_RATE_MAX_HZ),
    PEA_INI_RANGE_KEY("reference", "sweep_s", PEA_INI_DOUBLE, reference_config_t, sweep_s, 0.0,
                      PEA_DURATION_MAX_S),
    PEA_INI_CHOICE_KEY("reference", "sweep", reference_config_t, sweep_linear, sweep_names),
};

const pea_ini_key_t *reference_config_keys(size_t *n_keys)
{
    *n_keys = sizeof reference_keys / sizeof reference_keys[0];
    return reference_keys;
}

int reference_set_parameter(reference_t *ref, const char *name, double value)
{
    reference_config_t next = ref->cfg;
    if (strcmp(name, "min_m") == 0)
        next.min_m = value;
    else if (strcmp(name, "max_m") == 0)
        next.max_m = value;
    else
        return -1;
    if (reference_config_check(&next) != 0)
        return -1;
    ref->cfg = next;
    return 0;
}

int reference_config_load(const char *path, reference_config_t *cfg, char *why, size_t why_bytes)
{
    return pea_ini_load(path, reference_keys, sizeof reference_keys / sizeof reference_keys[0], cfg, why,
                        why_bytes);
}
