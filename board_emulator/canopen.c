#include "canopen.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum {
    NMT_ID = 0x000,
    SDO_TX_BASE = 0x580,             /* server -> client */
    SDO_RX_BASE = 0x600,             /* client -> server */
    HEARTBEAT_BASE = 0x700,
    PDO_MAP_MAX = 8,                 /* 8 bytes of classic CAN, 1 byte at least each */
    PDO_MAP_BITS_MAX = 64,
};

#define COB_INVALID 0x80000000u       /* COB-ID bit 31: PDO/EMCY not valid */
#define COB_SYNC_GENERATE 0x40000000u /* 0x1005 bit 30: this node produces SYNC */
#define COB_29BIT 0x20000000u

/* One PDO: its communication and mapping objects and the mapping in force. */
typedef struct {
    bool receive;
    uint16_t comm_index, map_index;
    int map_rows[PDO_MAP_MAX];       /* OD rows of the mapped objects, in order */
    int map_n, map_bytes;
    int sync_count;                  /* TPDO: SYNCs since the last transmission */
    uint8_t pending[8];              /* RPDO: the newest data since the last SYNC */
    bool have_pending;
} pdo_t;

typedef struct {
    uint16_t code;
    uint8_t register_bits;
} error_t;

struct canopen_node {
    canopen_node_config_t cfg;
    uint32_t *value;                 /* per canopen_od_table row */
    canopen_nmt_state_t state;
    pdo_t rpdo, tpdo;
    error_t errors[CANOPEN_ERRORS_MAX];
    int n_errors;
    int64_t next_heartbeat_us;
    canopen_node_stats_t stats;
};

/* The OD row of (index, sub): >= 0, or -1 with *abort saying which part is missing. */
static int find_row(uint16_t index, uint8_t sub, uint32_t *abort)
{
    bool index_seen = false;
    for (int i = 0; i < canopen_od_entries; i++) {
        if (canopen_od_table[i].index != index)
            continue;
        index_seen = true;
        if (canopen_od_table[i].sub == sub)
            return i;
    }
    if (abort)
        *abort = index_seen ? CANOPEN_ABORT_NO_SUBINDEX : CANOPEN_ABORT_NO_OBJECT;
    return -1;
}

static uint32_t get(const canopen_node_t *n, uint16_t index, uint8_t sub)
{
    const int row = find_row(index, sub, NULL);
    return row >= 0 ? n->value[row] : 0;
}

static int64_t as_signed(canopen_type_t t, uint32_t raw)
{
    switch (t) {
    case CANOPEN_I8: return (int8_t)(uint8_t)raw;
    case CANOPEN_I16: return (int16_t)(uint16_t)raw;
    case CANOPEN_I32: return (int32_t)raw;
    default: return raw;
    }
}

static void put_le(uint8_t *p, uint32_t v, int bytes)
{
    for (int i = 0; i < bytes; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}

static uint32_t get_le(const uint8_t *p, int bytes)
{
    uint32_t v = 0;
    for (int i = 0; i < bytes; i++)
        v |= (uint32_t)p[i] << (8 * i);
    return v;
}

static void frame(struct canfd_frame *f, uint32_t id, int len)
{
    memset(f, 0, sizeof *f);
    f->can_id = id;
    f->len = (uint8_t)len;
}

/* The OD row a mapping entry of p names: >= 0, or -1 when the module cannot honour it
 * (no such object, not PDO-mappable, the other direction, another bit length). */
static int mapped_row(const pdo_t *p, uint32_t entry)
{
    const int row = find_row((uint16_t)(entry >> 16), (uint8_t)(entry >> 8), NULL);
    if (row < 0)
        return -1;
    const canopen_od_entry_t *o = &canopen_od_table[row];
    const bool direction_ok = p->receive ? (o->access == CANOPEN_RW || o->access == CANOPEN_RWW ||
                                            o->access == CANOPEN_WO)
                                         : (o->access != CANOPEN_WO && o->access != CANOPEN_RWW);
    return o->pdo_mappable && direction_ok && (int)(entry & 0xFF) == 8 * canopen_type_size(o->type) ? row : -1;
}

/* The first count entries of p's mapping object as the mapping in force: 0, or the
 * abort code that refuses them (then nothing changes). */
static uint32_t map_compile(canopen_node_t *n, pdo_t *p, int count)
{
    int rows[PDO_MAP_MAX], bits = 0;
    if (count > PDO_MAP_MAX || (count > 0 && find_row(p->map_index, (uint8_t)count, NULL) < 0))
        return CANOPEN_ABORT_PDO_LENGTH;
    for (int i = 0; i < count; i++) {
        const uint32_t entry = get(n, p->map_index, (uint8_t)(i + 1));
        if ((rows[i] = mapped_row(p, entry)) < 0)
            return CANOPEN_ABORT_NOT_MAPPABLE;
        bits += (int)(entry & 0xFF);
    }
    if (bits > PDO_MAP_BITS_MAX)
        return CANOPEN_ABORT_PDO_LENGTH;
    memcpy(p->map_rows, rows, sizeof rows);
    p->map_n = count;
    p->map_bytes = bits / 8;
    p->have_pending = false;
    return 0;
}

/* Restricted CAN-IDs a PDO or EMCY must not use (CiA 301 7.3.5). */
static bool restricted_id(uint32_t id)
{
    return id == 0 || (id >= 0x001 && id <= 0x07F) || (id >= 0x101 && id <= 0x180) ||
           (id >= 0x581 && id <= 0x5FF) || (id >= 0x601 && id <= 0x67F) || (id >= 0x6E0 && id <= 0x6FF) ||
           id >= 0x701;
}

/* A COB-ID written to a PDO's or EMCY's object: 0 or the abort. A valid object's ID
 * changes only through invalid (CiA 301 7.5.2.35). */
static uint32_t check_cob_id(uint32_t old, uint32_t v)
{
    if (v & COB_29BIT)
        return CANOPEN_ABORT_VALUE;
    if (!(v & COB_INVALID) && restricted_id(v & CAN_SFF_MASK))
        return CANOPEN_ABORT_VALUE;
    if (!(v & COB_INVALID) && !(old & COB_INVALID) && (v & CAN_SFF_MASK) != (old & CAN_SFF_MASK))
        return CANOPEN_ABORT_VALUE;
    return 0;
}

static pdo_t *pdo_of(canopen_node_t *n, uint16_t index)
{
    if (index == n->rpdo.comm_index || index == n->rpdo.map_index)
        return &n->rpdo;
    if (index == n->tpdo.comm_index || index == n->tpdo.map_index)
        return &n->tpdo;
    return NULL;
}

/* The object-specific rules of an SDO download; 0 or the abort. The value is stored by
 * the caller. */
static uint32_t check_write(canopen_node_t *n, int row, uint32_t v, int64_t now_us)
{
    const canopen_od_entry_t *o = &canopen_od_table[row];
    const uint32_t old = n->value[row];
    pdo_t *p = pdo_of(n, o->index);
    if (o->index == 0x1005)
        return (v & (COB_SYNC_GENERATE | COB_29BIT)) ? CANOPEN_ABORT_VALUE : 0;
    if (o->index == 0x1014)
        return check_cob_id(old, v);
    if (o->index == 0x1017) {
        n->next_heartbeat_us = now_us + 1000 * (int64_t)v;
        return 0;
    }
    if (p && o->index == p->comm_index) {
        if (o->sub == 1)
            return check_cob_id(old, v);
        if (o->sub == 2)
            return (p->receive ? (v <= 240 || v >= 254) : (v >= 1 && v <= 240)) ? 0 : CANOPEN_ABORT_VALUE;
        return 0;
    }
    if (p && o->index == p->map_index) {
        const bool valid = !(get(n, p->comm_index, 1) & COB_INVALID);
        if (o->sub == 0) {
            if (valid && v != old)
                return CANOPEN_ABORT_STATE;
            return map_compile(n, p, (int)v);   /* the entries as they stand */
        }
        if (get(n, p->map_index, 0) != 0)
            return CANOPEN_ABORT_STATE;
        return v == 0 || mapped_row(p, v) >= 0 ? 0 : CANOPEN_ABORT_NOT_MAPPABLE;
    }
    return 0;
}

static int abort_frame(const canopen_node_t *n, const uint8_t *req, uint32_t code, struct canfd_frame *out)
{
    frame(out, SDO_TX_BASE + (uint32_t)n->cfg.node_id, 8);
    out->data[0] = 0x80;
    memcpy(&out->data[1], &req[1], 3);
    put_le(&out->data[4], code, 4);
    return 1;
}

/* CiA 301 7.2.4.3: initiate download (ccs 1) and upload (ccs 2), expedited; a client
 * abort (ccs 4) needs no answer; everything else is refused. */
static int sdo_server(canopen_node_t *n, const struct canfd_frame *f, int64_t now_us, struct canfd_frame *out)
{
    if (f->len != 8 || n->state == CANOPEN_STOPPED)
        return 0;
    n->stats.sdo_requests++;
    const uint8_t *req = f->data;
    const int ccs = req[0] >> 5;
    const uint16_t index = (uint16_t)get_le(&req[1], 2);
    const uint8_t sub = req[3];
    uint32_t abort = 0;
    if (ccs == 4)
        return 0;
    const int row = find_row(index, sub, &abort);
    int size = 0;
    if (ccs != 1 && ccs != 2)
        abort = CANOPEN_ABORT_COMMAND;
    else if (row >= 0) {
        const canopen_od_entry_t *o = &canopen_od_table[row];
        size = canopen_type_size(o->type);
        if (ccs == 2 && o->access == CANOPEN_WO)
            abort = CANOPEN_ABORT_WRITE_ONLY;
        else if (ccs == 1 && (o->access == CANOPEN_RO || o->access == CANOPEN_CONST))
            abort = CANOPEN_ABORT_READ_ONLY;
        else if (ccs == 1 && !(req[0] & 0x02))
            abort = CANOPEN_ABORT_UNSUPPORTED;       /* segmented: no object is longer than 4 bytes */
        else if (ccs == 1 && (req[0] & 0x01)) {
            const int given = 4 - ((req[0] >> 2) & 0x3);
            abort = given > size ? CANOPEN_ABORT_LENGTH_HIGH : given < size ? CANOPEN_ABORT_LENGTH_LOW : 0;
        }
        if (ccs == 1 && !abort) {
            const uint32_t v = get_le(&req[4], size);
            const int64_t sv = as_signed(o->type, v);
            abort = sv > o->max ? CANOPEN_ABORT_VALUE_HIGH : sv < o->min ? CANOPEN_ABORT_VALUE_LOW
                                                                          : check_write(n, row, v, now_us);
            if (!abort)
                n->value[row] = v;
        }
    }
    if (abort) {
        n->stats.sdo_aborts++;
        return abort_frame(n, req, abort, out);
    }
    frame(out, SDO_TX_BASE + (uint32_t)n->cfg.node_id, 8);
    memcpy(&out->data[1], &req[1], 3);
    if (ccs == 1) {
        out->data[0] = 0x60;
    } else {
        out->data[0] = (uint8_t)(0x43 | ((4 - size) << 2));
        put_le(&out->data[4], n->value[row], size);
    }
    return 1;
}

static void reset_values(canopen_node_t *n, bool communication_only)
{
    for (int i = 0; i < canopen_od_entries; i++) {
        const canopen_od_entry_t *o = &canopen_od_table[i];
        if (communication_only && (o->index < 0x1000 || o->index > 0x1FFF))
            continue;
        n->value[i] = o->default_value + (o->plus_node_id ? n->cfg.node_id : 0u);
    }
    if (n->cfg.sync_cob_id) {
        const int row = find_row(0x1005, 0, NULL);
        if (row >= 0)
            n->value[row] = n->cfg.sync_cob_id;
    }
}

static int boot(canopen_node_t *n, bool communication_only, int64_t now_us, struct canfd_frame *out)
{
    reset_values(n, communication_only);
    n->n_errors = 0;
    const int row = find_row(0x1001, 0, NULL);
    if (row >= 0)
        n->value[row] = 0;
    n->rpdo.sync_count = n->tpdo.sync_count = 0;
    (void)map_compile(n, &n->rpdo, (int)get(n, n->rpdo.map_index, 0));
    (void)map_compile(n, &n->tpdo, (int)get(n, n->tpdo.map_index, 0));
    n->state = CANOPEN_PRE_OPERATIONAL;
    n->next_heartbeat_us = now_us + 1000 * (int64_t)get(n, 0x1017, 0);
    frame(out, HEARTBEAT_BASE + (uint32_t)n->cfg.node_id, 1);
    out->data[0] = CANOPEN_BOOT_UP;
    return 1;
}

int canopen_node_boot(canopen_node_t *n, int64_t now_us, struct canfd_frame *out)
{
    return boot(n, false, now_us, out);
}

canopen_node_t *canopen_node_create(const canopen_node_config_t *cfg, char *why, size_t why_bytes)
{
    canopen_node_t *n = NULL;
    if (cfg->node_id < 1 || cfg->node_id > 127 || (cfg->sync_cob_id & ~(uint32_t)CAN_SFF_MASK) != 0) {
        snprintf(why, why_bytes, "canopen node: node id %d must be 1-127, SYNC COB-ID 0x%X 11-bit", cfg->node_id,
                 (unsigned)cfg->sync_cob_id);
        goto fail;
    }
    n = calloc(1, sizeof *n);
    if (!n || !(n->value = calloc((size_t)canopen_od_entries, sizeof *n->value))) {
        snprintf(why, why_bytes, "canopen node: out of memory");
        goto fail;
    }
    n->cfg = *cfg;
    n->rpdo = (pdo_t){.receive = true, .comm_index = 0x1400, .map_index = 0x1600};
    n->tpdo = (pdo_t){.receive = false, .comm_index = 0x1800, .map_index = 0x1A00};
    reset_values(n, false);
    /* The EDS's own defaults must be a mapping the node serves. */
    if (map_compile(n, &n->rpdo, (int)get(n, 0x1600, 0)) || map_compile(n, &n->tpdo, (int)get(n, 0x1A00, 0))) {
        snprintf(why, why_bytes, "canopen node: the dictionary's default PDO mapping (0x1600, 0x1A00) is not one "
                 "the node serves");
        goto fail;
    }
    n->state = CANOPEN_BOOT_UP;
    return n;
fail:
    canopen_node_destroy(n);
    return NULL;
}

void canopen_node_destroy(canopen_node_t *n)
{
    if (!n)
        return;
    free(n->value);
    free(n);
}

static void nmt(canopen_node_t *n, const struct canfd_frame *f, int64_t now_us, struct canfd_frame *out, int *n_out,
                unsigned *events)
{
    if (f->len != 2 || (f->data[1] != 0 && f->data[1] != n->cfg.node_id))
        return;
    n->stats.nmt_commands++;
    const canopen_nmt_state_t before = n->state;
    switch (f->data[0]) {
    case 0x01:
        n->state = CANOPEN_OPERATIONAL;
        *events |= CANOPEN_EV_START;
        break;
    case 0x02:
        n->state = CANOPEN_STOPPED;
        break;
    case 0x80:
        n->state = CANOPEN_PRE_OPERATIONAL;
        break;
    case 0x81:
    case 0x82:
        n->stats.resets++;
        *n_out += boot(n, f->data[0] == 0x82, now_us, &out[*n_out]);
        *events |= CANOPEN_EV_RESET;
        return;
    default:
        return;
    }
    if (before == CANOPEN_OPERATIONAL && n->state != CANOPEN_OPERATIONAL)
        n->rpdo.have_pending = false;   /* PDOs exist in operational only */
}

static void rpdo(canopen_node_t *n, const struct canfd_frame *f, unsigned *events)
{
    pdo_t *p = &n->rpdo;
    if (n->state != CANOPEN_OPERATIONAL || f->len < p->map_bytes) {
        n->stats.rpdos_ignored++;
        return;
    }
    if (p->have_pending)
        n->stats.rpdos_overwritten++;
    memcpy(p->pending, f->data, (size_t)p->map_bytes);
    p->have_pending = true;
    n->stats.rpdos++;
    *events |= CANOPEN_EV_RPDO;
}

int canopen_node_on_frame(canopen_node_t *n, const struct canfd_frame *f, int64_t now_us,
                          struct canfd_frame out[CANOPEN_NODE_MAX_OUT], unsigned *events)
{
    int n_out = 0;
    *events = 0;
    if (n->state == CANOPEN_BOOT_UP || (f->can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) || (f->flags & CANFD_FDF))
        return 0;
    const uint32_t id = f->can_id & CAN_SFF_MASK;
    const uint32_t rpdo_cob = get(n, n->rpdo.comm_index, 1);
    if (id == NMT_ID)
        nmt(n, f, now_us, out, &n_out, events);
    else if (id == (get(n, 0x1005, 0) & CAN_SFF_MASK) && f->len <= 1) {
        n->stats.syncs++;
        *events |= CANOPEN_EV_SYNC;
    } else if (id == SDO_RX_BASE + (uint32_t)n->cfg.node_id)
        n_out += sdo_server(n, f, now_us, &out[n_out]);
    else if (!(rpdo_cob & COB_INVALID) && id == (rpdo_cob & CAN_SFF_MASK))
        rpdo(n, f, events);
    return n_out;
}

bool canopen_node_apply_rpdo(canopen_node_t *n)
{
    pdo_t *p = &n->rpdo;
    if (!p->have_pending)
        return false;
    int at = 0;
    for (int i = 0; i < p->map_n; i++) {
        const int size = canopen_type_size(canopen_od_table[p->map_rows[i]].type);
        n->value[p->map_rows[i]] = get_le(&p->pending[at], size);
        at += size;
    }
    p->have_pending = false;
    return true;
}

int canopen_node_tpdo(canopen_node_t *n, struct canfd_frame *out)
{
    pdo_t *p = &n->tpdo;
    const uint32_t cob = get(n, p->comm_index, 1);
    if (n->state != CANOPEN_OPERATIONAL || (cob & COB_INVALID))
        return 0;
    if (++p->sync_count < (int)get(n, p->comm_index, 2))
        return 0;
    p->sync_count = 0;
    frame(out, cob & CAN_SFF_MASK, p->map_bytes);
    int at = 0;
    for (int i = 0; i < p->map_n; i++) {
        const int size = canopen_type_size(canopen_od_table[p->map_rows[i]].type);
        put_le(&out->data[at], n->value[p->map_rows[i]], size);
        at += size;
    }
    n->stats.tpdos++;
    return 1;
}

int canopen_node_poll(canopen_node_t *n, int64_t now_us, struct canfd_frame *out, int64_t *next_us)
{
    const int64_t period_us = 1000 * (int64_t)get(n, 0x1017, 0);
    int n_out = 0;
    if (n->state != CANOPEN_BOOT_UP && period_us > 0 && now_us >= n->next_heartbeat_us) {
        frame(out, HEARTBEAT_BASE + (uint32_t)n->cfg.node_id, 1);
        out->data[0] = (uint8_t)n->state;
        n->stats.heartbeats++;
        n_out = 1;
        n->next_heartbeat_us += period_us;
        if (n->next_heartbeat_us <= now_us)
            n->next_heartbeat_us = now_us + period_us;   /* far behind: one, not a burst */
    }
    if (next_us)
        *next_us = period_us > 0 && n->state != CANOPEN_BOOT_UP ? n->next_heartbeat_us : INT64_MAX;
    return n_out;
}

static uint8_t error_register(const canopen_node_t *n)
{
    uint8_t r = 0;
    for (int i = 0; i < n->n_errors; i++)
        r |= n->errors[i].register_bits | 0x01;
    return r;
}

bool canopen_node_error_active(const canopen_node_t *n, uint16_t code)
{
    for (int i = 0; i < n->n_errors; i++)
        if (n->errors[i].code == code)
            return true;
    return false;
}

int canopen_node_error(canopen_node_t *n, uint16_t code, uint8_t register_bits, bool active,
                       struct canfd_frame *out)
{
    int at = -1;
    for (int i = 0; i < n->n_errors; i++)
        if (n->errors[i].code == code)
            at = i;
    if (active == (at >= 0) || code == 0)
        return 0;
    if (active) {
        if (n->n_errors == CANOPEN_ERRORS_MAX) {
            n->stats.emcys_suppressed++;
            return 0;
        }
        n->errors[n->n_errors++] = (error_t){.code = code, .register_bits = register_bits};
    } else {
        n->errors[at] = n->errors[--n->n_errors];
    }
    const uint8_t reg = error_register(n);
    (void)canopen_node_set(n, 0x1001, 0, reg);
    const uint32_t cob = get(n, 0x1014, 0);
    if (n->state == CANOPEN_STOPPED || n->state == CANOPEN_BOOT_UP || (cob & COB_INVALID)) {
        n->stats.emcys_suppressed++;
        return 0;
    }
    frame(out, cob & CAN_SFF_MASK, 8);
    put_le(&out->data[0], active ? code : 0u, 2);
    out->data[2] = reg;
    n->stats.emcys++;
    return 1;
}

int canopen_node_get(const canopen_node_t *n, uint16_t index, uint8_t sub, uint32_t *raw)
{
    const int row = find_row(index, sub, NULL);
    if (row < 0)
        return -1;
    *raw = n->value[row];
    return 0;
}

int canopen_node_set(canopen_node_t *n, uint16_t index, uint8_t sub, uint32_t raw)
{
    const int row = find_row(index, sub, NULL);
    if (row < 0)
        return -1;
    n->value[row] = raw;
    return 0;
}

canopen_nmt_state_t canopen_node_state(const canopen_node_t *n) { return n->state; }
const canopen_node_stats_t *canopen_node_stats(const canopen_node_t *n) { return &n->stats; }
