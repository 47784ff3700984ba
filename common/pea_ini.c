#include "pea_ini.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "pea_parse.h"

typedef struct {
    const pea_ini_key_t *keys;
    size_t n_keys;
    char *base;
    char *why;
    size_t why_bytes;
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
    case PEA_INI_DOUBLE_LIST: {
        double *list = field;
        size_t capacity = k->size / sizeof(double), n = 0;
        const char *p = value;
        while (*p) {
            char item[64];
            size_t len = strcspn(p, ",");
            while (len > 0 && (p[len - 1] == ' ' || p[len - 1] == '\t'))
                len--;
            if (len == 0 || len >= sizeof item)
                return snprintf(ctx->why, ctx->why_bytes, "expected numbers separated by commas"), -1;
            memcpy(item, p, len);
            item[len] = '\0';
            if (n == capacity)
                return snprintf(ctx->why, ctx->why_bytes, "more than %zu values", capacity), -1;
            if (pea_parse_double(item, &list[n]) != 0)
                return snprintf(ctx->why, ctx->why_bytes, "expected a finite number, got '%s'", item), -1;
            n++;
            p += strcspn(p, ",");
            if (*p == ',')
                p += 1 + strspn(p + 1, " \t");
        }
        *(int *)(ctx->base + k->count_offset) = (int)n;
        return 0;
    }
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

/* One key = value of section: 0 ok (or another node's section), -1 with why. */
static int on_key(load_ctx_t *ctx, const char *section, const char *name, const char *value)
{
    bool section_known = false;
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
                return -1;
            }
            return 0;
        }
    }
    if (section_known) {
        snprintf(ctx->why, ctx->why_bytes, "[%s] unknown key '%s'", section, name);
        return -1;
    }
    return 0; /* another node's section */
}

static char *trim(char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    char *end = s + strlen(s);
    while (end > s && (end[-1] == ' ' || end[-1] == '\t' || end[-1] == '\r' || end[-1] == '\n'))
        *--end = '\0';
    return s;
}

/* Cuts a comment: ';' or '#' at the start or after whitespace. */
static void cut_comment(char *s)
{
    for (char *p = s; *p; p++)
        if ((*p == ';' || *p == '#') && (p == s || p[-1] == ' ' || p[-1] == '\t')) {
            *p = '\0';
            return;
        }
}

/* Parses one line; 0 ok, -1 with why. section is the current section (updated). */
static int parse_line(load_ctx_t *ctx, char *raw, char *section, size_t section_bytes)
{
    cut_comment(raw);
    char *line = trim(raw);
    if (!*line)
        return 0;
    if (*line == '[') {
        char *close = strchr(line, ']');
        if (!close || trim(close + 1)[0] != '\0')
            return snprintf(ctx->why, ctx->why_bytes, "a section line must be [name]"), -1;
        *close = '\0';
        char *name = trim(line + 1);
        if (!*name || strlen(name) >= section_bytes)
            return snprintf(ctx->why, ctx->why_bytes, "bad section name"), -1;
        memcpy(section, name, strlen(name) + 1);
        return 0;
    }
    char *eq = strchr(line, '=');
    if (!eq)
        return snprintf(ctx->why, ctx->why_bytes, "expected key = value or [section]"), -1;
    *eq = '\0';
    char *key = trim(line), *value = trim(eq + 1);
    if (!*key)
        return snprintf(ctx->why, ctx->why_bytes, "a key is missing before '='"), -1;
    if (!*section)
        return snprintf(ctx->why, ctx->why_bytes, "key '%s' before any [section]", key), -1;
    return on_key(ctx, section, key, value);
}

/* Parses text line by line; modifies it. 0, or the first bad line number. */
static int parse_text(load_ctx_t *ctx, char *text)
{
    char section[128] = "";
    int line_no = 0;
    for (char *line = text; line; ) {
        char *next = strchr(line, '\n');
        if (next)
            *next++ = '\0';
        line_no++;
        if (parse_line(ctx, line, section, sizeof section) != 0)
            return line_no;
        line = next;
    }
    return 0;
}

static int load(const char *text, const char *name, const pea_ini_key_t *keys, size_t n_keys, void *base,
                char *why, size_t why_bytes)
{
    char detail[300] = "";
    load_ctx_t ctx = {keys, n_keys, base, detail, sizeof detail};
    char *copy = strdup(text);
    if (!copy)
        return snprintf(why, why_bytes, "%s: out of memory", name), -1;
    int bad_line = parse_text(&ctx, copy);
    free(copy);
    if (bad_line)
        return snprintf(why, why_bytes, "%s:%d: %s", name, bad_line, detail), -1;
    return 0;
}

int pea_ini_load_string(const char *text, const char *name, const pea_ini_key_t *keys, size_t n_keys,
                        void *base, char *why, size_t why_bytes)
{
    return load(text, name, keys, n_keys, base, why, why_bytes);
}

int pea_ini_load(const char *path, const pea_ini_key_t *keys, size_t n_keys, void *base,
                 char *why, size_t why_bytes)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return snprintf(why, why_bytes, "%s: cannot open: %s", path, strerror(errno)), -1;
    char *text = NULL;
    size_t text_bytes = 0;
    FILE *mem = open_memstream(&text, &text_bytes);
    char chunk[4096];
    size_t n;
    while (mem && (n = fread(chunk, 1, sizeof chunk, f)) > 0)
        fwrite(chunk, 1, n, mem);
    int read_failed = ferror(f);
    fclose(f);
    if (!mem || fclose(mem) != 0 || read_failed) {
        free(text);
        return snprintf(why, why_bytes, "%s: cannot read: %s", path, strerror(errno)), -1;
    }
    int rc = load(text, path, keys, n_keys, base, why, why_bytes);
    free(text);
    return rc;
}
