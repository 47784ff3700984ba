#include "narx.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct narx {
    narx_info_t info;
    double *input_mean, *input_scale;   /* n_0 */
    double *output_mean, *output_scale; /* n_L */
    double *W[NARX_MAX_LAYERS];         /* n_l x n_{l-1}, row-major */
    double *b[NARX_MAX_LAYERS];         /* n_l */
    double *act[2];                     /* two work vectors of the widest layer */
};

void narx_config_default(narx_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
}

void narx_destroy(narx_t *n)
{
    if (!n)
        return;
    free(n->input_mean);
    free(n->input_scale);
    free(n->output_mean);
    free(n->output_scale);
    for (int l = 0; l < NARX_MAX_LAYERS; l++) {
        free(n->W[l]);
        free(n->b[l]);
    }
    free(n->act[0]);
    free(n->act[1]);
    free(n);
}

void narx_get_info(const narx_t *n, narx_info_t *info)
{
    *info = n->info;
}

/* ---- the weights file: whitespace-separated tokens, '#' to the end of a line ---- */

typedef struct {
    char *text;
    char *at;
    int line;
    const char *path;
    char *why;
    size_t why_bytes;
} reader_t;

static bool is_space(char c)
{
    return c == ' ' || c == '\t' || c == '\r' || c == '\n';
}

/* Comments were blanked by read_file, so a token ends at white space or the end. */
static char *next_token(reader_t *r)
{
    while (is_space(*r->at)) {
        if (*r->at == '\n')
            r->line++;
        r->at++;
    }
    if (!*r->at)
        return NULL;
    char *start = r->at;
    while (*r->at && !is_space(*r->at))
        r->at++;
    if (*r->at) {
        if (*r->at == '\n')
            r->line++;
        *r->at++ = '\0';
    }
    return start;
}

static int fail_at(reader_t *r, const char *what)
{
    snprintf(r->why, r->why_bytes, "%s:%d: %s", r->path, r->line, what);
    return -1;
}

static int expect_key(reader_t *r, const char *key)
{
    char *t = next_token(r);
    if (!t || strcmp(t, key) != 0) {
        char what[128];
        snprintf(what, sizeof what, "expected '%s'%s%s", key, t ? ", found " : " at the end", t ? t : "");
        return fail_at(r, what);
    }
    return 0;
}

static int read_double(reader_t *r, double *v)
{
    char *t = next_token(r);
    if (!t)
        return fail_at(r, "expected a number, found the end of the file");
    char *end = NULL;
    errno = 0;
    *v = strtod(t, &end);
    if (end == t || *end != '\0' || errno == ERANGE || !isfinite(*v))
        return fail_at(r, "expected a finite number");
    return 0;
}

static int read_int(reader_t *r, const char *key, int lo, int hi, int *v)
{
    double d = 0.0;
    if (expect_key(r, key) != 0 || read_double(r, &d) != 0)
        return -1;
    if (!(d >= lo && d <= hi) || d - floor(d) > 0.0) {
        char what[128];
        snprintf(what, sizeof what, "%s must be an integer in [%d, %d]", key, lo, hi);
        return fail_at(r, what);
    }
    *v = (int)d;
    return 0;
}

static double *read_vector(reader_t *r, const char *key, int index, long count)
{
    char label[32];
    if (index >= 0) {
        snprintf(label, sizeof label, "%d", index);
        if (expect_key(r, key) != 0 || expect_key(r, label) != 0)
            return NULL;
    } else if (expect_key(r, key) != 0) {
        return NULL;
    }
    double *v = malloc((size_t)count * sizeof *v);
    if (!v) {
        fail_at(r, "out of memory");
        return NULL;
    }
    for (long i = 0; i < count; i++)
        if (read_double(r, &v[i]) != 0) {
            free(v);
            return NULL;
        }
    return v;
}

static char *read_file(const char *path, char *why, size_t why_bytes)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(why, why_bytes, "%s: %s", path, strerror(errno));
        return NULL;
    }
    char *text = NULL;
    long size = -1;
    if (fseek(f, 0, SEEK_END) == 0)
        size = ftell(f);
    if (size < 0 || fseek(f, 0, SEEK_SET) != 0) {
        snprintf(why, why_bytes, "%s: cannot read", path);
        goto done;
    }
    text = malloc((size_t)size + 1);
    if (!text) {
        snprintf(why, why_bytes, "%s: out of memory", path);
        goto done;
    }
    if (fread(text, 1, (size_t)size, f) != (size_t)size) {
        snprintf(why, why_bytes, "%s: short read", path);
        free(text);
        text = NULL;
        goto done;
    }
    text[size] = '\0';
    bool in_comment = false; /* blank the comments: '#' to the end of the line */
    for (char *c = text; *c; c++) {
        in_comment = (in_comment || *c == '#') && *c != '\n';
        if (in_comment)
            *c = ' ';
    }
    if (strlen(text) != (size_t)size) {
        snprintf(why, why_bytes, "%s: not a text file (NUL byte)", path);
        free(text);
        text = NULL;
    }
done:
    fclose(f);
    return text;
}

narx_t *narx_create(const narx_config_t *cfg, char *why, size_t why_bytes)
{
    narx_t *n = calloc(1, sizeof *n);
    reader_t r = {0};
    if (!n) {
        snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    if (cfg->weights_file[0] == '\0') {
        snprintf(why, why_bytes, "narx: needs a weights file (tools/train_narx.py writes one)");
        goto fail;
    }
    if (!(r.text = read_file(cfg->weights_file, why, why_bytes)))
        goto fail;
    r.at = r.text;
    r.line = 1;
    r.path = cfg->weights_file;
    r.why = why;
    r.why_bytes = why_bytes;
    narx_info_t *in = &n->info;
    int version = 0;
    if (read_int(&r, "narx", 1, 1, &version) != 0)
        goto fail;
    if (expect_key(&r, "sample_period_s") != 0 || read_double(&r, &in->sample_period_s) != 0)
        goto fail;
    if (!(in->sample_period_s > 0.0)) {
        fail_at(&r, "sample_period_s must be > 0");
        goto fail;
    }
    if (read_int(&r, "n_past_y", 1, NARX_MAX_HISTORY, &in->n_past_y) != 0 ||
        read_int(&r, "n_past_u", 0, NARX_MAX_HISTORY, &in->n_past_u) != 0 ||
        read_int(&r, "horizon", 1, NARX_MAX_HORIZON, &in->horizon) != 0 ||
        read_int(&r, "derivative_input", 0, 1, &in->derivative_input) != 0 ||
        read_int(&r, "layers", 1, NARX_MAX_LAYERS, &in->layers) != 0)
        goto fail;
    if (in->derivative_input && in->n_past_y < 2) {
        fail_at(&r, "derivative_input needs n_past_y >= 2");
        goto fail;
    }
    if (expect_key(&r, "sizes") != 0)
        goto fail;
    int widest = 0;
    for (int l = 0; l <= in->layers; l++) {
        double d = 0.0;
        if (read_double(&r, &d) != 0)
            goto fail;
        if (!(d >= 1 && d <= NARX_MAX_WIDTH) || d - floor(d) > 0.0) {
            fail_at(&r, "layer sizes must be integers in [1, NARX_MAX_WIDTH]");
            goto fail;
        }
        in->sizes[l] = (int)d;
        widest = in->sizes[l] > widest ? in->sizes[l] : widest;
    }
    const int n_in = in->horizon + in->n_past_u + in->n_past_y + in->derivative_input;
    if (in->sizes[0] != n_in || in->sizes[in->layers] != in->horizon) {
        fail_at(&r, "sizes: the first must be horizon + n_past_u + n_past_y + derivative_input, "
                    "the last the horizon");
        goto fail;
    }
    if (!(n->input_mean = read_vector(&r, "input_mean", -1, n_in)) ||
        !(n->input_scale = read_vector(&r, "input_scale", -1, n_in)) ||
        !(n->output_mean = read_vector(&r, "output_mean", -1, in->horizon)) ||
        !(n->output_scale = read_vector(&r, "output_scale", -1, in->horizon)))
        goto fail;
    for (int i = 0; i < n_in; i++)
        if (!(n->input_scale[i] > 0.0)) {
            fail_at(&r, "input_scale values must be > 0");
            goto fail;
        }
    in->parameters = 0;
    for (int l = 1; l <= in->layers; l++) {
        long rows = in->sizes[l], cols = in->sizes[l - 1];
        if (!(n->W[l - 1] = read_vector(&r, "W", l, rows * cols)) || !(n->b[l - 1] = read_vector(&r, "b", l, rows)))
            goto fail;
        in->parameters += rows * cols + rows;
    }
    if (next_token(&r) != NULL) {
        fail_at(&r, "unexpected text after the last layer");
        goto fail;
    }
    for (int k = 0; k < 2; k++)
        if (!(n->act[k] = calloc((size_t)widest, sizeof(double)))) {
            snprintf(why, why_bytes, "out of memory");
            goto fail;
        }
    free(r.text);
    return n;
fail:
    free(r.text);
    narx_destroy(n);
    return NULL;
}

int narx_predict(narx_t *n, const double *past_y, const double *past_u, const double *future_u, double *y_out)
{
    const narx_info_t *in = &n->info;
    double *x = n->act[0], *h = n->act[1];
    int j = 0;
    for (int i = 0; i < in->horizon; i++)
        x[j++] = future_u[i];
    for (int i = 0; i < in->n_past_u; i++)
        x[j++] = past_u[i];
    for (int i = 0; i < in->n_past_y; i++)
        x[j++] = past_y[i];
    if (in->derivative_input)
        x[j++] = (past_y[0] - past_y[1]) / in->sample_period_s;
    for (int i = 0; i < j; i++) {
        if (!isfinite(x[i]))
            return NARX_E_INPUT;
        x[i] = (x[i] - n->input_mean[i]) / n->input_scale[i];
    }
    for (int l = 0; l < in->layers; l++) {
        const int rows = in->sizes[l + 1], cols = in->sizes[l];
        const double *W = n->W[l];
        for (int o = 0; o < rows; o++) {
            double s = n->b[l][o];
            const double *w = W + (long)o * cols;
            for (int i = 0; i < cols; i++)
                s += w[i] * x[i];
            h[o] = l + 1 < in->layers ? tanh(s) : s;
        }
        double *t = x;
        x = h;
        h = t;
    }
    for (int i = 0; i < in->horizon; i++) {
        y_out[i] = past_y[0] + n->output_mean[i] + n->output_scale[i] * x[i];
        if (!isfinite(y_out[i]))
            return NARX_E_INPUT;
    }
    return NARX_OK;
}
