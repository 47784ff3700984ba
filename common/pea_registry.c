#include "pea_registry.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <pea/pea_param_list_t.h>

#define TEXT_NUMBER_BYTES 32
#define UNIT_BYTES 32
#define DEFAULT_FIXED_NOTE "read at start: restart the node with the new value"

typedef struct {
    const pea_ini_key_t *key;
    unsigned char *base; /* the registry's copy of the key's block */
    unsigned char *scratch;
    size_t base_bytes;
    int tune;
    const char *note;
} entry_t;

struct pea_registry {
    char node[PEA_NODE_NAME_MAX];
    int n;
    entry_t *entry;
    size_t n_blocks;
    unsigned char **copies; /* per block: the copy and a scratch one for checks */
    pea_param_list_t msg;   /* arrays allocated once, texts refreshed when published */
    char *pool;             /* unit and text buffers */
    size_t *text_bytes;
    bool due;               /* list to publish (first tick, a change, a request) */
    int64_t request_id, last_publish_us;
};

static bool numeric(const pea_ini_key_t *k)
{
    return k->type == PEA_INI_DOUBLE || k->type == PEA_INI_INT || k->type == PEA_INI_BOOL ||
           k->type == PEA_INI_UINT64 || k->type == PEA_INI_CHOICE;
}

static double value_of(const pea_ini_key_t *k, const unsigned char *base)
{
    const void *f = base + k->offset;
    switch (k->type) {
    case PEA_INI_DOUBLE: return *(const double *)f;
    case PEA_INI_INT:
    case PEA_INI_CHOICE: return (double)*(const int *)f;
    case PEA_INI_BOOL: return *(const bool *)f ? 1.0 : 0.0;
    case PEA_INI_UINT64: return (double)*(const uint64_t *)f;
    default: return (double)NAN;
    }
}

static void text_of(const pea_ini_key_t *k, const unsigned char *base, char *out, size_t out_bytes)
{
    const void *f = base + k->offset;
    switch (k->type) {
    case PEA_INI_DOUBLE: snprintf(out, out_bytes, "%.17g", *(const double *)f); break;
    case PEA_INI_INT: snprintf(out, out_bytes, "%d", *(const int *)f); break;
    case PEA_INI_BOOL: snprintf(out, out_bytes, "%s", *(const bool *)f ? "true" : "false"); break;
    case PEA_INI_UINT64: snprintf(out, out_bytes, "%llu", (unsigned long long)*(const uint64_t *)f); break;
    case PEA_INI_STRING: snprintf(out, out_bytes, "%s", (const char *)f); break;
    case PEA_INI_CHOICE: snprintf(out, out_bytes, "%s", k->choices[*(const int *)f]); break;
    case PEA_INI_DOUBLE_LIST: {
        const int count = *(const int *)(base + k->count_offset);
        size_t off = 0;
        out[0] = '\0';
        for (int i = 0; i < count && off < out_bytes; i++)
            off += (size_t)snprintf(out + off, out_bytes - off, "%s%.17g", i ? ", " : "", ((const double *)f)[i]);
        break;
    }
    }
}

static size_t text_capacity(const pea_ini_key_t *k)
{
    if (k->type == PEA_INI_STRING)
        return k->size + 1;
    if (k->type == PEA_INI_DOUBLE_LIST)
        return k->size / sizeof(double) * 26 + 1;
    return TEXT_NUMBER_BYTES;
}

void pea_registry_destroy(pea_registry_t *reg)
{
    if (!reg)
        return;
    for (size_t b = 0; reg->copies && b < 2 * reg->n_blocks; b++)
        free(reg->copies[b]);
    free(reg->copies);
    free(reg->entry);
    free(reg->pool);
    free(reg->text_bytes);
    free(reg->msg.section);
    free(reg->msg.name);
    free(reg->msg.unit);
    free(reg->msg.text);
    free(reg->msg.value);
    free(reg->msg.min);
    free(reg->msg.max);
    free(reg->msg.tunable);
    free(reg->msg.note);
    free(reg);
}

pea_registry_t *pea_registry_create(const pea_registry_config_t *cfg, char *why, size_t why_bytes)
{
    pea_registry_t *reg = calloc(1, sizeof *reg);
    size_t n = 0, pool_bytes = 0;
    if (!reg)
        goto nomem;
    snprintf(reg->node, sizeof reg->node, "%s", cfg->node);
    for (size_t b = 0; b < cfg->n_blocks; b++)
        for (size_t i = 0; i < cfg->blocks[b].n_keys; i++) {
            n++;
            pool_bytes += UNIT_BYTES + text_capacity(&cfg->blocks[b].keys[i]);
        }
    reg->n_blocks = cfg->n_blocks;
    reg->copies = calloc(2 * cfg->n_blocks + 1, sizeof *reg->copies);
    reg->entry = calloc(n + 1, sizeof *reg->entry);
    reg->pool = calloc(pool_bytes + 1, 1);
    reg->text_bytes = calloc(n + 1, sizeof *reg->text_bytes);
    pea_param_list_t *m = &reg->msg;
    m->section = calloc(n + 1, sizeof *m->section);
    m->name = calloc(n + 1, sizeof *m->name);
    m->unit = calloc(n + 1, sizeof *m->unit);
    m->text = calloc(n + 1, sizeof *m->text);
    m->note = calloc(n + 1, sizeof *m->note);
    m->value = calloc(n + 1, sizeof *m->value);
    m->min = calloc(n + 1, sizeof *m->min);
    m->max = calloc(n + 1, sizeof *m->max);
    m->tunable = calloc(n + 1, sizeof *m->tunable);
    if (!reg->copies || !reg->entry || !reg->pool || !reg->text_bytes || !m->section || !m->name || !m->unit ||
        !m->text || !m->note || !m->value || !m->min || !m->max || !m->tunable)
        goto nomem;
    char *pool = reg->pool;
    for (size_t b = 0; b < cfg->n_blocks; b++) {
        const pea_registry_block_t *blk = &cfg->blocks[b];
        if (!(reg->copies[2 * b] = malloc(blk->base_bytes)) || !(reg->copies[2 * b + 1] = malloc(blk->base_bytes)))
            goto nomem;
        memcpy(reg->copies[2 * b], blk->base, blk->base_bytes);
        for (size_t i = 0; i < blk->n_keys; i++) {
            entry_t *e = &reg->entry[reg->n];
            const pea_ini_key_t *k = &blk->keys[i];
            *e = (entry_t){.key = k, .base = reg->copies[2 * b], .scratch = reg->copies[2 * b + 1],
                           .base_bytes = blk->base_bytes, .tune = PEA_TUNE_FIXED,
                           .note = cfg->fixed_note ? cfg->fixed_note : DEFAULT_FIXED_NOTE};
            /* lcm-gen's struct has char *: the strings are only read by the encoder. */
            m->section[reg->n] = (char *)(uintptr_t)k->section;
            m->name[reg->n] = (char *)(uintptr_t)k->key;
            m->unit[reg->n] = pool;
            pea_ini_unit(k->key, pool, UNIT_BYTES);
            pool += UNIT_BYTES;
            m->text[reg->n] = pool;
            reg->text_bytes[reg->n] = text_capacity(k);
            pool += reg->text_bytes[reg->n];
            m->min[reg->n] = k->type == PEA_INI_BOOL ? 0.0 : k->type == PEA_INI_CHOICE ? 0.0 : k->min;
            m->max[reg->n] = k->type == PEA_INI_BOOL ? 1.0 : k->max;
            if (k->type == PEA_INI_CHOICE) {
                int c = 0;
                while (k->choices[c])
                    c++;
                m->max[reg->n] = c - 1;
            }
            reg->n++;
        }
    }
    for (size_t t = 0; t < cfg->n_tunables; t++) {
        const pea_tunable_t *tu = &cfg->tunables[t];
        int found = -1;
        for (int i = 0; i < reg->n; i++)
            if (strcmp(reg->entry[i].key->section, tu->section) == 0 && strcmp(reg->entry[i].key->key, tu->key) == 0)
                found = i;
        if (found < 0 || (tu->tune != PEA_TUNE_FIXED && !numeric(reg->entry[found].key))) {
            snprintf(why, why_bytes, "parameter registry of %s: [%s] %s is %s", cfg->node, tu->section, tu->key,
                     found < 0 ? "not a key of its configuration" : "not a number: it cannot be tunable");
            pea_registry_destroy(reg);
            return NULL;
        }
        reg->entry[found].tune = tu->tune;
        reg->entry[found].note = tu->note;
    }
    m->node = reg->node;
    m->n = reg->n;
    for (int i = 0; i < reg->n; i++) {
        m->note[i] = (char *)(uintptr_t)reg->entry[i].note;
        m->tunable[i] = (int8_t)(reg->entry[i].tune == PEA_TUNE_FIXED ? 0 : reg->entry[i].tune == PEA_TUNE_RUN ? 1 : 2);
    }
    reg->due = true;
    return reg;
nomem:
    snprintf(why, why_bytes, "parameter registry: out of memory");
    pea_registry_destroy(reg);
    return NULL;
}

int pea_registry_count(const pea_registry_t *reg) { return reg->n; }

const pea_ini_key_t *pea_registry_key(const pea_registry_t *reg, int index)
{
    return index >= 0 && index < reg->n ? reg->entry[index].key : NULL;
}

double pea_registry_value(const pea_registry_t *reg, int index)
{
    return index >= 0 && index < reg->n ? value_of(reg->entry[index].key, reg->entry[index].base) : (double)NAN;
}

static int find(const pea_registry_t *reg, const char *name, int *index, char *why, size_t why_bytes)
{
    const char *dot = strchr(name, '.');
    int found = -1, matches = 0;
    for (int i = 0; i < reg->n; i++) {
        const pea_ini_key_t *k = reg->entry[i].key;
        const bool hit = dot ? (strlen(k->section) == (size_t)(dot - name) &&
                                strncmp(k->section, name, (size_t)(dot - name)) == 0 && strcmp(k->key, dot + 1) == 0)
                             : strcmp(k->key, name) == 0;
        if (hit)
            found = i, matches++;
    }
    if (matches == 1)
        return *index = found, 0;
    if (matches == 0)
        return snprintf(why, why_bytes, "%s has no parameter '%s' (./hil param list %s)", reg->node, name,
                        reg->node), PEA_REGISTRY_E_UNKNOWN;
    return snprintf(why, why_bytes, "'%s' is in several sections of %s: name it section.%s", name, reg->node,
                    name), PEA_REGISTRY_E_AMBIGUOUS;
}

int pea_registry_check(const pea_registry_t *reg, const char *name, double value, bool armed, int *index,
                       char *why, size_t why_bytes)
{
    int rc = find(reg, name, index, why, why_bytes);
    if (rc != 0)
        return rc;
    const entry_t *e = &reg->entry[*index];
    const pea_ini_key_t *k = e->key;
    if (e->tune == PEA_TUNE_FIXED)
        return snprintf(why, why_bytes, "[%s] %s is not tunable at run time: %s", k->section, k->key, e->note),
               PEA_REGISTRY_E_FIXED;
    /* The key's own type and range checks, on a scratch copy (pea_ini_set). */
    char text[TEXT_NUMBER_BYTES], detail[240];
    if (!isfinite(value))
        return snprintf(why, why_bytes, "[%s] %s: %g is not a finite number", k->section, k->key, value),
               PEA_REGISTRY_E_VALUE;
    if (k->type == PEA_INI_CHOICE) {
        const int c = (int)value;
        if (value - floor(value) > 0.0 || c < 0 || c > (int)reg->msg.max[*index])
            return snprintf(why, why_bytes, "[%s] %s: %g is not a choice index in [0, %g]", k->section, k->key,
                            value, reg->msg.max[*index]), PEA_REGISTRY_E_VALUE;
        snprintf(text, sizeof text, "%s", k->choices[c]);
    } else if (k->type == PEA_INI_BOOL) {
        if (fabs(value) > 0.0 && fabs(value - 1.0) > 0.0)
            return snprintf(why, why_bytes, "[%s] %s: %g is not 0 or 1", k->section, k->key, value),
                   PEA_REGISTRY_E_VALUE;
        snprintf(text, sizeof text, "%d", value > 0.5);
    } else {
        snprintf(text, sizeof text, "%.17g", value);
    }
    memcpy(e->scratch, e->base, e->base_bytes);
    if (pea_ini_set(k, 1, k->section, k->key, text, e->scratch, detail, sizeof detail) != 0)
        return snprintf(why, why_bytes, "%s", detail), PEA_REGISTRY_E_VALUE;
    const double now = value_of(k, e->base);
    if (armed && ((e->tune == PEA_TUNE_TIGHTEN_MAX && value > now) || (e->tune == PEA_TUNE_TIGHTEN_MIN && value < now)))
        return snprintf(why, why_bytes, "[%s] %s: %.9g would loosen the limit (now %.9g) while armed: only %s values "
                        "are taken now; disarm first", k->section, k->key, value, now,
                        e->tune == PEA_TUNE_TIGHTEN_MAX ? "lower" : "higher"), PEA_REGISTRY_E_LOOSEN;
    return 0;
}

bool pea_registry_list_request(pea_registry_t *reg, const pea_param_t *p)
{
    if (p->is_ack || p->name[0] != '\0' ||
        !(strcmp(p->target_node, reg->node) == 0 || strcmp(p->target_node, "*") == 0))
        return false;
    reg->due = true;
    reg->request_id = p->request_id;
    return true;
}

int pea_registry_apply(pea_registry_t *reg, pea_node_t *node, const pea_param_t *p, bool armed,
                       pea_registry_apply_fn apply, void *ctx, int64_t sample_index)
{
    char why[400] = "";
    int index = -1;
    int rc = pea_registry_check(reg, p->name, p->value, armed, &index, why, sizeof why);
    if (rc == 0 && !apply)
        rc = PEA_REGISTRY_E_FIXED, snprintf(why, sizeof why, "%s applies no change at run time", reg->node);
    if (rc == 0) {
        rc = apply(ctx, reg->entry[index].key, p->value, why, sizeof why);
        if (rc == 0) {
            entry_t *e = &reg->entry[index];
            memcpy(e->base, e->scratch, e->base_bytes); /* the checked value, as the key's type holds it */
            reg->due = true;
        }
    }
    /* The event first: a tool that waits for the ack then has the reason too. */
    if (rc == 0)
        pea_node_event(node, PEA_SEV_INFO, "param_applied", sample_index, "%s = %.9g applied: %s (request %lld)",
                       p->name, p->value, reg->entry[index].note, (long long)p->request_id);
    else
        pea_node_event(node, PEA_SEV_WARNING, "param_refused", sample_index, "%s = %.9g refused: %s (request %lld)",
                       p->name, p->value, why, (long long)p->request_id);
    pea_param_t ack = {.target_node = p->target_node, .name = p->name, .value = p->value,
                       .request_id = p->request_id, .is_ack = 1, .result = rc};
    PEA_NODE_PUBLISH(node, PEA_CH_PARAM, pea_param_t, &ack, pea_wall_us());
    return rc;
}

int pea_registry_tick(pea_registry_t *reg, pea_node_t *node, const pea_auth_t *auth)
{
    if (!reg->due)
        return 0;
    const int64_t now_us = pea_monotonic_us();
    if (reg->last_publish_us != 0 && now_us - reg->last_publish_us < PEA_REGISTRY_MIN_PERIOD_US)
        return 0;
    pea_param_list_t *m = &reg->msg;
    for (int i = 0; i < reg->n; i++) {
        const entry_t *e = &reg->entry[i];
        m->value[i] = value_of(e->key, e->base);
        text_of(e->key, e->base, m->text[i], reg->text_bytes[i]);
    }
    m->request_id = reg->request_id;
    reg->due = false;
    reg->request_id = 0;
    reg->last_publish_us = now_us;
    const int rc = PEA_AUTH_PUBLISH(node, auth, PEA_CH_PARAM_LIST, pea_param_list_t, m, pea_wall_us());
    return rc < 0 ? rc : 1;
}
