/* pea_wire: checks that an encoded pea message is well formed before lcm-gen's C
 * decoder reads it. The decoder trusts every length in the buffer: it mallocs a
 * string's or array's stated length, leaks what it allocated when a later field
 * runs past the end, and frees uninitialised array slots in cleanup. pea_wire walks
 * the wire layout (generated from the .lcm files) and accepts a message only when
 * every string is at least its NUL, every array length is non-negative, and all of
 * it fits the buffer. No allocation; O(message size). */
#ifndef PEA_WIRE_H
#define PEA_WIRE_H

#include <stdint.h>

/* A rig uses N <= 8 actuator channels (n_voltages) and M <= 8 sensor channels
 * (n_positions). command_t and sensor_t, decoded in the nodes' loops, hold them in
 * fixed arrays of this size (the generated schema asserts it), so decoding never
 * allocates; reference_t, plant_truth_t and controller_status_t, decoded only by tools,
 * in arrays of exactly N or M. */
#define PEA_CHANNELS_MAX 8

typedef enum { PEA_WIRE_I8, PEA_WIRE_I16, PEA_WIRE_I32, PEA_WIRE_I64, PEA_WIRE_F32, PEA_WIRE_F64,
               PEA_WIRE_STRING } pea_wire_kind_t;

typedef struct {
    pea_wire_kind_t kind;
    int dim_field;        /* -1: one value; else the index of the earlier field holding the count */
} pea_wire_field_t;

typedef struct {
    const char *name;
    const pea_wire_field_t *fields;
    int n_fields;
} pea_wire_type_t;

extern const pea_wire_type_t pea_wire_types[];
extern const int pea_wire_n_types;
int64_t pea_wire_type_hash(int type_index);

/* The index of the pea type the buffer encodes, when it is well formed; -1 when it
 * is malformed or not a pea type. */
int pea_wire_check(const void *buf, int len);

/* True when buf is a well-formed message of the type whose hash is given. */
int pea_wire_is(const void *buf, int len, int64_t type_hash);

/* Decode only what pea_wire accepts: evaluates to the decoder's result, or -1. */
#define PEA_WIRE_DECODE(type, buf, len, msg) \
    (pea_wire_is((buf), (len), __##type##_get_hash()) ? type##_decode((buf), 0, (len), (msg)) : -1)

#endif
