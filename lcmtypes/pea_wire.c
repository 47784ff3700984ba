#include "pea_wire.h"

#include <stddef.h>

#define MAX_FIELDS 64

static int64_t read_be(const uint8_t *p, int bytes)
{
    uint64_t v = 0;
    for (int i = 0; i < bytes; i++)
        v = (v << 8) | p[i];
    if (bytes < 8 && (v >> (8 * bytes - 1)) & 1) /* sign-extend */
        v |= ~(uint64_t)0 << (8 * bytes);
    return (int64_t)v;
}

static int kind_bytes(pea_wire_kind_t kind)
{
    switch (kind) {
    case PEA_WIRE_I8: return 1;
    case PEA_WIRE_I16: return 2;
    case PEA_WIRE_I32: case PEA_WIRE_F32: return 4;
    default: return 8; /* I64, F64; a string's length prefix is 4, handled apart */
    }
}

/* Walks one type's fields from pos; 0 when all of it fits in len. */
static int walk(const pea_wire_type_t *t, const uint8_t *p, int64_t len)
{
    int64_t pos = 8; /* after the fingerprint */
    int64_t value[MAX_FIELDS] = {0};
    if (t->n_fields > MAX_FIELDS)
        return -1;
    for (int f = 0; f < t->n_fields; f++) {
        const pea_wire_field_t *field = &t->fields[f];
        int64_t count = 1;
        if (field->dim_field >= 0) {
            count = value[field->dim_field];
            if (count < 0 || count > len) /* each element takes at least one byte */
                return -1;
        }
        for (int64_t i = 0; i < count; i++) {
            if (field->kind == PEA_WIRE_STRING) {
                if (len - pos < 4)
                    return -1;
                int64_t n = read_be(p + pos, 4); /* length including the NUL */
                pos += 4;
                if (n < 1 || n > len - pos || p[pos + n - 1] != 0)
                    return -1;
                pos += n;
            } else {
                int b = kind_bytes(field->kind);
                if (len - pos < b)
                    return -1;
                if (field->dim_field < 0 && field->kind != PEA_WIRE_F32 && field->kind != PEA_WIRE_F64)
                    value[f] = read_be(p + pos, b);
                pos += b;
            }
        }
    }
    return 0;
}

int pea_wire_check(const void *buf, int len)
{
    if (!buf || len < 8)
        return -1;
    int64_t hash = read_be(buf, 8);
    for (int i = 0; i < pea_wire_n_types; i++)
        if (pea_wire_type_hash(i) == hash)
            return walk(&pea_wire_types[i], buf, len) == 0 ? i : -1;
    return -1;
}

int pea_wire_is(const void *buf, int len, int64_t type_hash)
{
    int i = pea_wire_check(buf, len);
    return i >= 0 && pea_wire_type_hash(i) == type_hash;
}
