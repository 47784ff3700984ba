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

/* Sections of every table of the project; a section missing here makes other nodes
 * refuse the files that hold it (tests/cli: every config file loads everywhere). */
const char *const pea_ini_project_sections[] = {
    /* plant_sim (plant_config.c, plant_node.c) and pea_identify's params files */
    "plant", "amplifier", "hysteresis", "mpi", "stepper", "dynamics", "creep", "sensor", "solver", "run", "fmu",
    /* controller (controller_node.c, reference.c, feedforward.c, linear_model.c) */
    "controller", "feedforward", "mpc", "reference", "model", "pi", "memory_pi",
    /* daq_bridge and board_emulator (node_config.c, dbc_map.c, emulator_main.c) */
    "can", "supervisor", "bridge", "emulator", "dbc", "canopen",
    /* tools/report.py */
    "experiment", "excitation",
    NULL};

typedef struct {
    char *name; /* "section\nkey", owned */
    int line;
} seen_key_t;

typedef struct {
    const pea_ini_key_t *keys; /* NULL: locating find_section/find_key only */
    size_t n_keys;
    char *base;
    char *why;
    size_t why_bytes;
    int line_no;
    seen_key_t *seen; /* keys this file set so far: a second one is an error */
    size_t n_seen, seen_capacity;
    const char *find_section, *find_key;
    int found_line;
} load_ctx_t;

static bool is_unit_token(const char *t, size_t len)
{
    static const char *const units[] = {"s", "ms", "us", "ns", "s2", "m", "mm", "um", "nm", "m2", "V", "A",
                                        "Hz", "N", "kg", "bps", "K", "rad", "Pa", "W", "J", "F", NULL};
    for (int i = 0; units[i]; i++)
        if (strlen(units[i]) == len && strncmp(units[i], t, len) == 0)
            return true;
    return false;
}

void pea_ini_unit(const char *key, char *out, size_t out_bytes)
{
    /* The longest run of unit tokens (and "per") ending the name, after its first token. */
    const char *tok[16];
    size_t len[16];
    int n = 0;
    for (const char *p = key; *p && n < 16;) {
        size_t l = strcspn(p, "_");
        tok[n] = p;
        len[n++] = l;
        p += l + (p[l] == '_');
    }
    int first = n;
    while (first > 1 && (is_unit_token(tok[first - 1], len[first - 1]) ||
                         (len[first - 1] == 3 && strncmp(tok[first - 1], "per", 3) == 0)))
        first--;
    size_t off = 0;
    out[0] = '\0';
    int per = -1;
    for (int i = first; i < n; i++)
        if (len[i] == 3 && strncmp(tok[i], "per", 3) == 0)
            per = i;
    if (per == n - 1)
        per = -1, n--; /* a trailing "per" is no unit */
#define PUT(...) (off += (size_t)snprintf(out + off, off < out_bytes ? out_bytes - off : 0, __VA_ARGS__))
    for (int i = first; i < (per >= 0 ? per : n); i++)
        PUT("%s%.*s", i > first ? " " : "", (int)len[i], tok[i]);
    if (per >= 0) {
        const bool group = n - per - 1 > 1;
        PUT("%s/%s", per == first ? "1" : "", group ? "(" : "");
        for (int i = per + 1; i < n; i++)
            PUT("%s%.*s", i > per + 1 ? " " : "", (int)len[i], tok[i]);
        PUT("%s", group ? ")" : "");
    }
#undef PUT
}


/* 0 when v is in k's range, else -1 with the range in why. */
static int check_range(load_ctx_t *ctx, const pea_ini_key_t *k, double v)
{
    if (v >= k->min && v <= k->max)
        return 0;
    char unit[40] = "";
    pea_ini_unit(k->key, unit + 1, sizeof unit - 1);
    if (unit[1])
        unit[0] = ' ';
    if (k->max >= HUGE_VAL)
        snprintf(ctx->why, ctx->why_bytes, "%.6g is out of range: must be >= %.6g%s", v, k->min, unit);
    else if (k->min <= -HUGE_VAL)
        snprintf(ctx->why, ctx->why_bytes, "%.6g is out of range: must be <= %.6g%s", v, k->max, unit);
    else
        snprintf(ctx->why, ctx->why_bytes, "%.6g is out of range: must be in [%.6g, %.6g]%s", v, k->min,
                 k->max, unit);
    return -1;
}

static int set_value(load_ctx_t *ctx, const pea_ini_key_t *k, const char *value)
{
    void *field = ctx->base + k->offset;
    double d;
    int64_t i;
    switch (k->type) {
    case PEA_INI_DOUBLE:
        if (pea_parse_double(value, &d) != 0)
            return snprintf(ctx->why, ctx->why_bytes, "expected a finite number, got '%s'", value), -1;
        if (check_range(ctx, k, d) != 0)
            return -1;
        *(double *)field = d;
        return 0;
    case PEA_INI_INT:
        if (pea_parse_int64(value, &i) != 0 || i < INT32_MIN || i > INT32_MAX)
            return snprintf(ctx->why, ctx->why_bytes, "expected an integer, got '%s'", value), -1;
        if (check_range(ctx, k, (double)i) != 0)
            return -1;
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
            if (check_range(ctx, k, list[n]) != 0)
                return -1;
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

/* Records [section] name as set on this line; -1 with why when the file set it before. */
static int mark_seen(load_ctx_t *ctx, const char *section, const char *name)
{
    char *joined = NULL;
    if (asprintf(&joined, "%s\n%s", section, name) < 0)
        return snprintf(ctx->why, ctx->why_bytes, "out of memory"), -1;
    for (size_t i = 0; i < ctx->n_seen; i++)
        if (strcmp(ctx->seen[i].name, joined) == 0) {
            free(joined);
            return snprintf(ctx->why, ctx->why_bytes, "[%s] %s is set twice (first on line %d)", section,
                            name, ctx->seen[i].line), -1;
        }
    if (ctx->n_seen == ctx->seen_capacity) {
        size_t capacity = ctx->seen_capacity ? 2 * ctx->seen_capacity : 32;
        seen_key_t *grown = realloc(ctx->seen, capacity * sizeof *grown);
        if (!grown) {
            free(joined);
            return snprintf(ctx->why, ctx->why_bytes, "out of memory"), -1;
        }
        ctx->seen = grown;
        ctx->seen_capacity = capacity;
    }
    ctx->seen[ctx->n_seen].name = joined;
    ctx->seen[ctx->n_seen++].line = ctx->line_no;
    return 0;
}

/* One key = value of section: 0 ok (or another node's section), -1 with why. */
static int on_key(load_ctx_t *ctx, const char *section, const char *name, const char *value)
{
    if (!ctx->keys) {
        if (strcmp(section, ctx->find_section) == 0 && strcmp(name, ctx->find_key) == 0)
            ctx->found_line = ctx->line_no;
        return 0;
    }
    if (mark_seen(ctx, section, name) != 0)
        return -1;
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

/* A section of the table, or of another node of the project (any, when locating). */
static bool section_is_known(const load_ctx_t *ctx, const char *name)
{
    if (!ctx->keys)
        return true;
    for (size_t i = 0; i < ctx->n_keys; i++)
        if (strcmp(ctx->keys[i].section, name) == 0)
            return true;
    for (int i = 0; pea_ini_project_sections[i]; i++)
        if (strcmp(pea_ini_project_sections[i], name) == 0)
            return true;
    return false;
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
        if (!section_is_known(ctx, name)) {
            int off = snprintf(ctx->why, ctx->why_bytes, "unknown section [%s]; the sections are:", name);
            for (int i = 0; pea_ini_project_sections[i] && off > 0 && (size_t)off < ctx->why_bytes; i++)
                off += snprintf(ctx->why + off, ctx->why_bytes - (size_t)off, " %s", pea_ini_project_sections[i]);
            return -1;
        }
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
    ctx->line_no = 0;
    for (char *line = text; line; ) {
        char *next = strchr(line, '\n');
        if (next)
            *next++ = '\0';
        ctx->line_no++;
        if (parse_line(ctx, line, section, sizeof section) != 0)
            return ctx->line_no;
        line = next;
    }
    return 0;
}

/* The line number of the first NUL byte of text[0, bytes), or 0 when there is none. */
static int nul_line(const char *text, size_t bytes)
{
    const char *nul = memchr(text, '\0', bytes);
    if (!nul)
        return 0;
    int line = 1;
    for (const char *p = text; p < nul; p++)
        line += *p == '\n';
    return line;
}

static void ctx_free(load_ctx_t *ctx)
{
    for (size_t i = 0; i < ctx->n_seen; i++)
        free(ctx->seen[i].name);
    free(ctx->seen);
}

/* Parses text[0, bytes) (a file's whole content, NULs included) through ctx. */
static int load(load_ctx_t *ctx, const char *text, size_t bytes, const char *name, char *why, size_t why_bytes)
{
    char detail[400] = "";
    ctx->why = detail;
    ctx->why_bytes = sizeof detail;
    int bad_nul = nul_line(text, bytes);
    if (bad_nul)
        return snprintf(why, why_bytes, "%s:%d: a NUL byte (not a text file?)", name, bad_nul), -1;
    char *copy = strndup(text, bytes);
    if (!copy)
        return snprintf(why, why_bytes, "%s: out of memory", name), -1;
    int bad_line = parse_text(ctx, copy);
    free(copy);
    ctx_free(ctx);
    if (bad_line)
        return snprintf(why, why_bytes, "%s:%d: %s", name, bad_line, detail), -1;
    return 0;
}

int pea_ini_load_string(const char *text, const char *name, const pea_ini_key_t *keys, size_t n_keys,
                        void *base, char *why, size_t why_bytes)
{
    load_ctx_t ctx = {.keys = keys, .n_keys = n_keys, .base = base};
    return load(&ctx, text, strlen(text), name, why, why_bytes);
}

/* The whole of path in *text (malloc'd, NUL-terminated besides) and *bytes; 0, or -1 with why. */
static int read_file(const char *path, char **text, size_t *bytes, char *why, size_t why_bytes)
{
    *text = NULL;
    *bytes = 0;
    FILE *f = fopen(path, "r");
    if (!f)
        return snprintf(why, why_bytes, "%s: cannot open: %s", path, strerror(errno)), -1;
    FILE *mem = open_memstream(text, bytes);
    char chunk[4096];
    size_t n;
    while (mem && (n = fread(chunk, 1, sizeof chunk, f)) > 0)
        fwrite(chunk, 1, n, mem);
    int read_failed = ferror(f);
    fclose(f);
    if (!mem || fclose(mem) != 0 || read_failed) {
        free(*text);
        *text = NULL;
        return snprintf(why, why_bytes, "%s: cannot read: %s", path, strerror(errno)), -1;
    }
    return 0;
}

int pea_ini_load(const char *path, const pea_ini_key_t *keys, size_t n_keys, void *base,
                 char *why, size_t why_bytes)
{
    char *text;
    size_t bytes;
    if (read_file(path, &text, &bytes, why, why_bytes) != 0)
        return -1;
    load_ctx_t ctx = {.keys = keys, .n_keys = n_keys, .base = base};
    int rc = load(&ctx, text, bytes, path, why, why_bytes);
    free(text);
    return rc;
}

int pea_ini_line_of(const char *path, const char *section, const char *key)
{
    char *text, why[16];
    size_t bytes;
    if (read_file(path, &text, &bytes, why, sizeof why) != 0)
        return 0;
    load_ctx_t ctx = {.find_section = section, .find_key = key};
    int rc = load(&ctx, text, bytes, path, why, sizeof why);
    free(text);
    return rc == 0 ? ctx.found_line : 0;
}

int pea_ini_set(const pea_ini_key_t *keys, size_t n_keys, const char *section, const char *key,
                const char *value, void *base, char *why, size_t why_bytes)
{
    char detail[300] = "";
    load_ctx_t ctx = {.keys = keys, .n_keys = n_keys, .base = base, .why = detail, .why_bytes = sizeof detail};
    for (size_t i = 0; i < n_keys; i++)
        if (strcmp(keys[i].section, section) == 0 && strcmp(keys[i].key, key) == 0) {
            if (set_value(&ctx, &keys[i], value) == 0)
                return 0;
            return snprintf(why, why_bytes, "[%s] %s: %s", section, key, detail), -1;
        }
    return snprintf(why, why_bytes, "[%s] %s: no such key", section, key), -1;
}

int pea_ini_resolve_path(char *field, size_t size, const char *before, const char *ini_path)
{
    const char *slash = strrchr(ini_path, '/');
    if (strcmp(field, before) == 0 || field[0] == '/' || field[0] == '\0' || !slash)
        return 0;
    char joined[4096];
    int n = snprintf(joined, sizeof joined, "%.*s/%s", (int)(slash - ini_path), ini_path, field);
    if (n < 0 || (size_t)n >= size || (size_t)n >= sizeof joined)
        return -1;
    memcpy(field, joined, (size_t)n + 1);
    return 0;
}
