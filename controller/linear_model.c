#include "linear_model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pea_ini.h"
#include "reference.h"

int linear_model_from_arx(int na, const double *a, int nb, const double *b, linear_model_t *out)
{
    int n = na > nb ? na : nb;
    if (na < 0 || nb < 1 || n > MPC_MAX_STATES)
        return -1;
    memset(out->A, 0, sizeof out->A);
    memset(out->B, 0, sizeof out->B);
    memset(out->C, 0, sizeof out->C);
    out->n_state = n;
    for (int i = 0; i < n; i++) {
        out->A[i * n] = i < na ? a[i] : 0.0;
        if (i + 1 < n)
            out->A[i * n + i + 1] = 1.0;
        out->B[i] = i < nb ? b[i] : 0.0;
    }
    out->C[0] = 1.0;
    return 0;
}

static const char *const model_kinds[] = {"arx", "state-space", NULL};

typedef struct {
    int kind;
    int n_state;
    char a[1024], b[1024], A[4096], B[1024], C[1024];
    double sample_period_s;
} model_file_t;

static const pea_ini_key_t model_keys[] = {
    PEA_INI_CHOICE_KEY("model", "kind", model_file_t, kind, model_kinds),
    PEA_INI_KEY("model", "n_state", PEA_INI_INT, model_file_t, n_state),
    PEA_INI_KEY("model", "a", PEA_INI_STRING, model_file_t, a),
    PEA_INI_KEY("model", "b", PEA_INI_STRING, model_file_t, b),
    PEA_INI_KEY("model", "A", PEA_INI_STRING, model_file_t, A),
    PEA_INI_KEY("model", "B", PEA_INI_STRING, model_file_t, B),
    PEA_INI_KEY("model", "C", PEA_INI_STRING, model_file_t, C),
    PEA_INI_RANGE_KEY("model", "sample_period_s", PEA_INI_DOUBLE, model_file_t, sample_period_s,
                      PEA_SAMPLE_PERIOD_MIN_S, PEA_SAMPLE_PERIOD_MAX_S),
};

static int parse_model(const char *path, const model_file_t *fp, linear_model_t *out, char *why,
                       size_t why_bytes)
{
    const model_file_t *f = fp;
    if (!(f->sample_period_s > 0.0))
        return snprintf(why, why_bytes, "%s: [model] needs sample_period_s > 0", path), -1;
    if (f->kind == 0) {
        double a[MPC_MAX_STATES], b[MPC_MAX_STATES];
        int na = reference_parse_levels(f->a, a, MPC_MAX_STATES),
            nb = reference_parse_levels(f->b, b, MPC_MAX_STATES);
        if (na < 0 || nb < 1 || linear_model_from_arx(na, a, nb, b, out) != 0)
            return snprintf(why, why_bytes, "%s: [model] arx needs a (0..%d values) and b (1..%d values)",
                            path, MPC_MAX_STATES, MPC_MAX_STATES),
                   -1;
    } else if (f->kind == 1) {
        int n = f->n_state;
        if (n < 1 || n > MPC_MAX_STATES ||
            reference_parse_levels(f->A, out->A, MPC_MAX_STATES * MPC_MAX_STATES) != n * n ||
            reference_parse_levels(f->B, out->B, MPC_MAX_STATES) != n ||
            reference_parse_levels(f->C, out->C, MPC_MAX_STATES) != n)
            return snprintf(why, why_bytes,
                            "%s: [model] state-space needs n_state in 1..%d and A (n*n), B, C (n)", path,
                            MPC_MAX_STATES),
                   -1;
        out->n_state = n;
    } else {
        return snprintf(why, why_bytes, "%s: [model] needs kind = arx or state-space", path), -1;
    }
    out->sample_period_s = f->sample_period_s;
    return 0;
}

int linear_model_load(const char *path, linear_model_t *out, char *why, size_t why_bytes)
{
    model_file_t *f = calloc(1, sizeof *f); /* 8 KiB of strings: not on the stack */
    if (!f)
        return snprintf(why, why_bytes, "out of memory"), -1;
    f->kind = -1;
    int rc = pea_ini_load(path, model_keys, sizeof model_keys / sizeof model_keys[0], f, why, why_bytes);
    if (rc == 0)
        rc = parse_model(path, f, out, why, why_bytes);
    free(f);
    return rc;
}
