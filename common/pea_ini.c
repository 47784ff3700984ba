#include "pea_ini.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include <ini.h>

#include "pea_parse.h"

typedef struct {
    const pea_ini_key_t *keys;
    size_t n_keys;
    char *base;
    char *why;
    size_t why_bytes;
    const char *path;
    int line;
} load_ctx_t;

static int set_value(load_ctx_t *ctx, const pea_ini_key_t *k, const char *value)
{
    void *field = ctx->base + k->offset;
    double d;
    int64_t i;
    switch (k->type) {
    case PEA_INI_DOUBLE:
        if (pea_parse_double(value, &d) != 0)
            return snprintf(ctx->why, ctx->why_bytes, "expected a finite number, got '%s'", value), -1;
        *(double *)field = d;
        return 0;
    case PEA_INI_INT:
        if (pea_parse_int64(value, &i) != 0 || i < INT32_MIN || i > INT32_MAX)
            return snprintf(ctx->why, ctx->why_bytes, "expected an integer, got '%s'", value), -1;
        *(int *)field = (int)i;
        return 0;
    case PEA_INI_UINT64: {
        char *end = NULL;
        errno = 0;
        unsigned long long u = strtoull(value, &end, 0);
        if (errno || end == value || *end)
            return snprintf(ctx->why, ctx->why_bytes, "expected an unsigned integer, got '%s'", value), -1;
        *(uint64_t *)field = (uint64_t)u;
        return 0;
    }
    case PEA_INI_BOOL:
        if (!strcasecmp(value, "true") || !strcasecmp(value, "yes") || !strcmp(value, "1") || !strcasecmp(value, "on"))
            *(bool *)field = true;
        else if (!strcasecmp(value, "false") || !strcasecmp(value, "no") || !strcmp(value, "0") || !strcasecmp(value, "off"))
            *(bool *)field = false;
        else
            return snprintf(ctx->why, ctx->why_bytes, "expected true or false, got '%s'", value), -1;
        return 0;
    case PEA_INI_STRING:
        if (strlen(value) >= k->size)
            return snprintf(ctx->why, ctx->why_bytes, "value longer than %zu characters", k->size - 1), -1;
        memcpy(field, value, strlen(value) + 1);
        return 0;
    case PEA_INI_CHOICE:
        for (int c = 0; k->choices[c]; c++)
            if (!strcmp(k->choices[c], value))
                return *(int *)field = c, 0;
        {
            int off = snprintf(ctx->why, ctx->why_bytes, "'%s' is not one of:", value);
            for (int c = 0; k->choices[c] && off > 0 && (size_t)off < ctx->why_bytes; c++)
                off += snprintf(ctx->why + off, ctx->why_bytes - (size_t)off, " %s", k->choices[c]);
        }
        return -1;
    }
    return -1;
}

static int on_key(void *user, const char *section, const char *name, const char *value
#if INI_HANDLER_LINENO
                  , int lineno
#endif
)
{
    load_ctx_t *ctx = user;
    bool section_known = false;
#if INI_HANDLER_LINENO
    ctx->line = lineno;
#endif
    for (size_t i = 0; i < ctx->n_keys; i++) {
        const pea_ini_key_t *k = &ctx->keys[i];
        if (strcmp(k->section, section) != 0)
            continue;
        section_known = true;
        if (strcmp(k->key, name) == 0) {
            char why[256];
            load_ctx_t sub = *ctx;
            sub.why = why;
            sub.why_bytes = sizeof why;
            if (set_value(&sub, k, value) != 0) {
                snprintf(ctx->why, ctx->why_bytes, "[%s] %s: %s", section, name, why);
                return 0;
            }
            return 1;
        }
    }
    if (section_known) {
        snprintf(ctx->why, ctx->why_bytes, "[%s] unknown key '%s'", section, name);
        return 0;
    }
    return 1; /* another node's section */
}

/* rc of ini_parse*: 0 ok, -1 cannot open, else the first bad line. */
static int report(int rc, const char *name, const char *detail, char *why, size_t why_bytes)
{
    if (rc == 0)
        return 0;
    if (rc == -1)
        snprintf(why, why_bytes, "%s: cannot open: %s", name, strerror(errno));
    else if (rc == -2)
        snprintf(why, why_bytes, "%s: out of memory", name);
    else if (detail[0])
        snprintf(why, why_bytes, "%s:%d: %s", name, rc, detail);
    else
        snprintf(why, why_bytes, "%s:%d: not valid INI syntax", name, rc);
    return -1;
}

int pea_ini_load(const char *path, const pea_ini_key_t *keys, size_t n_keys, void *base,
                 char *why, size_t why_bytes)
{
    char detail[300] = "";
    load_ctx_t ctx = {keys, n_keys, base, detail, sizeof detail, path, 0};
    return report(ini_parse(path, on_key, &ctx), path, detail, why, why_bytes);
}

int pea_ini_load_string(const char *text, const char *name, const pea_ini_key_t *keys, size_t n_keys,
                        void *base, char *why, size_t why_bytes)
{
    char detail[300] = "";
    load_ctx_t ctx = {keys, n_keys, base, detail, sizeof detail, name, 0};
    return report(ini_parse_string(text, on_key, &ctx), name, detail, why, why_bytes);
}
