/* pea_registry: a node's parameters, from the INI key tables it already reads its
 * configuration with (pea_ini.h), so a key added to a table is listed, read and set
 * everywhere without more code: name, section, unit (the key's unit suffix), value,
 * range, and whether it can change while the node runs (and if not, why not).
 *
 * The registry keeps its own copy of each configuration block, taken at create: the
 * values it lists are the node's configuration as loaded, updated by every change the
 * node applied (pea_registry_apply). It answers on two channels:
 *   PEA_PARAM       a request (param_t, is_ack false) naming "section.key", or "key"
 *                   when no other section of the node has one of that name: checked
 *                   (known, tunable, the key's type and range, tighten-only while
 *                   armed), applied by the node's own function (the PID's bumpless
 *                   change, the supervisor's limits), answered with an ack (result 0
 *                   or a negative pea_registry_error_t, or the node's own) and an
 *                   event: param_applied, or param_refused with the reason. A request
 *                   with an empty name asks for the list (no key needed: it changes
 *                   nothing).
 *   PEA_PARAM_LIST  param_list_t, published by pea_registry_tick from the node's loop:
 *                   at its first call, after each applied change, after a list request
 *                   (at most one every PEA_REGISTRY_MIN_PERIOD_US).
 *
 * Allocation only in create. pea_registry_apply and pea_registry_tick format text and
 * publish: call them from the node's loop or its PEA_PARAM handler, never from a
 * real-time step. Return codes: 0 ok, negative pea_registry_error_t. */
#ifndef PEA_REGISTRY_H
#define PEA_REGISTRY_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <pea/pea_param_t.h>

#include "pea_auth.h"
#include "pea_ini.h"
#include "pea_node.h"

/* How a key may change at run time. */
typedef enum {
    PEA_TUNE_FIXED = 0,        /* read at start only; the note says why */
    PEA_TUNE_RUN = 1,          /* any value in range, at any time */
    PEA_TUNE_TIGHTEN_MAX = 2,  /* an upper limit: while armed it may only decrease */
    PEA_TUNE_TIGHTEN_MIN = 3,  /* a lower limit: while armed it may only increase */
} pea_tune_t;

/* The keys of a node that are not simply "read at start": tunable ones with how they
 * apply, fixed ones with a reason of their own. Every entry must name a key of the
 * blocks (create refuses a typo). */
typedef struct {
    const char *section, *key;
    int tune;          /* pea_tune_t */
    const char *note;  /* tunable: how a change applies; fixed: why not */
} pea_tunable_t;

/* One configuration struct and the table that reads it (base: the struct, copied). */
typedef struct {
    const pea_ini_key_t *keys;
    size_t n_keys;
    const void *base;
    size_t base_bytes;
} pea_registry_block_t;

typedef struct {
    const char *node;                  /* the node's name, as in param_t.target_node */
    const pea_registry_block_t *blocks;
    size_t n_blocks;
    const pea_tunable_t *tunables;
    size_t n_tunables;
    const char *fixed_note;            /* the note of the keys not in tunables; NULL: a default */
} pea_registry_config_t;

typedef enum {
    PEA_REGISTRY_OK = 0,
    PEA_REGISTRY_E_UNKNOWN = -1,   /* no parameter of that name (as pid_error_t) */
    PEA_REGISTRY_E_VALUE = -2,     /* out of range, or not of the key's type (as pid_error_t) */
    PEA_REGISTRY_E_FIXED = -3,     /* not tunable at run time */
    PEA_REGISTRY_E_LOOSEN = -4,    /* a limit loosened while armed */
    PEA_REGISTRY_E_AMBIGUOUS = -5, /* a bare key that several sections have */
    PEA_REGISTRY_E_NOMEM = -6,
    PEA_REGISTRY_E_CONFIG = -7,    /* a tunable that names no key */
} pea_registry_error_t;

/* At most one list published per this many microseconds on request. */
#define PEA_REGISTRY_MIN_PERIOD_US 100000

typedef struct pea_registry pea_registry_t;

pea_registry_t *pea_registry_create(const pea_registry_config_t *cfg, char *why, size_t why_bytes);
void pea_registry_destroy(pea_registry_t *reg);

/* The node's change: 0 applied, negative refused with a reason in why. key is the
 * table's entry (key->key is the bare name), value already checked against its range. */
typedef int (*pea_registry_apply_fn)(void *ctx, const pea_ini_key_t *key, double value, char *why,
                                     size_t why_bytes);

/* Finds name ("section.key" or a unique "key") and checks value for it. 0 with *index;
 * negative with the reason in why. */
int pea_registry_check(const pea_registry_t *reg, const char *name, double value, bool armed, int *index,
                       char *why, size_t why_bytes);
/* The key of entry index (NULL out of range), and its value as a number (NaN: not a
 * number type). */
const pea_ini_key_t *pea_registry_key(const pea_registry_t *reg, int index);
double pea_registry_value(const pea_registry_t *reg, int index);
int pea_registry_count(const pea_registry_t *reg);

/* A PEA_PARAM request, not an ack, for this node (target its name or "*"): a list
 * request is marked for pea_registry_tick (returns true, nothing else done); any other
 * (targeting this node only) returns false: the node checks its MAC (pea_guard) and
 * then calls pea_registry_apply. */
bool pea_registry_list_request(pea_registry_t *reg, const pea_param_t *p);
/* Checks, applies through apply (NULL: nothing is tunable), stores the value, sends the
 * event and then the ack, and marks the list to be published. Returns the result sent
 * (0 applied, negative refused). armed: the node's limits may only tighten now. */
int pea_registry_apply(pea_registry_t *reg, pea_node_t *node, const pea_param_t *p, bool armed,
                       pea_registry_apply_fn apply, void *ctx, int64_t sample_index);
/* Publishes the list (signed with auth when not NULL) when it is due. 1 published,
 * 0 nothing due, negative pea_node_error_t. */
int pea_registry_tick(pea_registry_t *reg, pea_node_t *node, const pea_auth_t *auth);

#endif
