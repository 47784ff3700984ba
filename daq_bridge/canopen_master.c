#include "canopen_master.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dbc_map.h"

enum { SEV_INFO = 0, SEV_WARNING = 1, SEV_ERROR = 2 };
enum { EMCY_BASE = 0x080, HEARTBEAT_BASE = 0x700, NMT_ID = 0x000 };

void canopen_config_default(canopen_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->sync_id = 0x80;
    cfg->heartbeat_producer_ms = 100;
    cfg->heartbeat_timeout_ms = 350;
    cfg->channel[CANOPEN_ROLE_AO] = cfg->channel[CANOPEN_ROLE_AI] = 1;
}

int canopen_config_check(const canopen_config_t *cfg, char *why, size_t why_bytes)
{
    if (!cfg->enabled)
        return CANOPEN_OK;
    for (int r = 0; r < CANOPEN_ROLES; r++)
        if (cfg->node[r] < 1 || cfg->node[r] > 127)
            return snprintf(why, why_bytes, "[canopen] %s = %d: a node id is 1-127", r ? "ai_node" : "ao_node",
                            cfg->node[r]), CANOPEN_E_CONFIG;
    for (int r = 0; r < CANOPEN_ROLES; r++)
        if (cfg->channel[r] < 1 || cfg->channel[r] > 254)
            return snprintf(why, why_bytes, "[canopen] %s = %d: a sub-index is 1-254",
                            r ? "ai_channel" : "ao_channel", cfg->channel[r]), CANOPEN_E_CONFIG;
    if (cfg->sync_id > CAN_SFF_MASK || cfg->sync_id == NMT_ID)
        return snprintf(why, why_bytes, "[canopen] sync_id 0x%X: an 11-bit COB-ID other than NMT's 0", cfg->sync_id),
               CANOPEN_E_CONFIG;
    if (cfg->heartbeat_producer_ms < 1 || cfg->heartbeat_producer_ms > 65535)
        return snprintf(why, why_bytes, "[canopen] heartbeat_producer_ms %d: 1-65535 (0x1017 is u16)",
                        cfg->heartbeat_producer_ms), CANOPEN_E_CONFIG;
    if (cfg->heartbeat_timeout_ms <= cfg->heartbeat_producer_ms)
        return snprintf(why, why_bytes, "[canopen] heartbeat_timeout_ms %d must exceed heartbeat_producer_ms %d "
                        "(CiA 301: a consumer time above the producer's, typically 1.5-3x)",
                        cfg->heartbeat_timeout_ms, cfg->heartbeat_producer_ms), CANOPEN_E_CONFIG;
    return CANOPEN_OK;
}

static int n_nodes(const canopen_config_t *cfg) { return cfg->node[0] == cfg->node[1] ? 1 : 2; }

void canopen_budget(const canopen_config_t *cfg, const can_protocol_config_t *can, canopen_budget_t *b)
{
    memset(b, 0, sizeof *b);
    const can_message_t *rpdo = &can->msg[CAN_MSG_SETPOINT], *tpdo = &can->msg[CAN_MSG_SAMPLE];
    b->sync_bits = can_frame_worst_case_bits(0, false);
    b->rpdo_bits = can_frame_worst_case_bits(rpdo->len, rpdo->extended);
    b->tpdo_bits = can_frame_worst_case_bits(tpdo->len, tpdo->extended);
    b->heartbeat_bits = can_frame_worst_case_bits(1, false);
    b->n_nodes = n_nodes(cfg);
    b->loop_Hz = can->rate_Hz[CAN_MSG_SETPOINT];
    const int per_period = b->sync_bits + b->rpdo_bits + b->tpdo_bits;
    b->period_wire_s = per_period / can->bitrate_bps;
    b->heartbeat_bits_per_s = b->n_nodes * b->heartbeat_bits * 1000.0 / cfg->heartbeat_producer_ms;
    b->bus_load = (b->loop_Hz * per_period + b->heartbeat_bits_per_s) / can->bitrate_bps;
    b->max_loop_Hz = (can->max_bus_load * can->bitrate_bps - b->heartbeat_bits_per_s) / per_period;
}

void canopen_add_bus_load(const canopen_config_t *cfg, can_protocol_config_t *can)
{
    canopen_budget_t b;
    canopen_budget(cfg, can, &b);
    can->other_frames_per_s = b.loop_Hz + b.n_nodes * 1000.0 / cfg->heartbeat_producer_ms;
    can->other_bits_per_s = b.loop_Hz * b.sync_bits + b.heartbeat_bits_per_s;
}

void canopen_print(const canopen_config_t *cfg, const can_protocol_config_t *can, FILE *out)
{
    canopen_budget_t b;
    canopen_budget(cfg, can, &b);
    const int ao = cfg->node[CANOPEN_ROLE_AO], ai = cfg->node[CANOPEN_ROLE_AI];
    const uint32_t ao_map = can->msg[CAN_MSG_SETPOINT].id, ai_map = can->msg[CAN_MSG_SAMPLE].id;
    fprintf(out, "CANopen master (CiA 401), %s:\n", b.n_nodes == 1 ? "one module with AO and AI" : "two modules");
    fprintf(out, "  SYNC        0x%03X, 0 bytes, at %g Hz: the sample clock\n", cfg->sync_id, b.loop_Hz);
    fprintf(out, "  AO node %-3d RPDO1 0x1400:01 = 0x%03X, 0x1400:02 = 1 (synchronous), 0x1600:01 = 0x6411%02X10 "
            "(%s)\n", ao, ao_map, cfg->channel[CANOPEN_ROLE_AO], can->msg[CAN_MSG_SETPOINT].field[CAN_FIELD_VALUE].name);
    fprintf(out, "  AI node %-3d TPDO1 0x1800:01 = 0x%03X, 0x1800:02 = 1 (every SYNC), 0x1A00:01 = 0x6401%02X10 "
            "(%s)\n", ai, ai_map, cfg->channel[CANOPEN_ROLE_AI], can->msg[CAN_MSG_SAMPLE].field[CAN_FIELD_VALUE].name);
    fprintf(out, "  heartbeat   0x1017 = %d ms on each node, consumer timeout %d ms; EMCY 0x%03X", cfg->heartbeat_producer_ms,
            cfg->heartbeat_timeout_ms, EMCY_BASE + ao);
    if (b.n_nodes == 2)
        fprintf(out, ", 0x%03X", EMCY_BASE + ai);
    fprintf(out, "\n  budget      per period SYNC %d + TPDO %d + RPDO %d worst-case bits = %.1f us on the wire at "
            "%.0f bit/s (the latency floor of a sample), heartbeats %.0f bit/s; bus load %.1f %% at %g Hz; "
            "at most %.0f Hz within max_bus_load %.0f %%\n",
            b.sync_bits, b.tpdo_bits, b.rpdo_bits, 1e6 * b.period_wire_s, can->bitrate_bps, b.heartbeat_bits_per_s,
            100.0 * b.bus_load, b.loop_Hz, b.max_loop_Hz, 100.0 * can->max_bus_load);
}

void canopen_pack_sync(const canopen_config_t *cfg, struct canfd_frame *f)
{
    memset(f, 0, sizeof *f);
    f->can_id = cfg->sync_id;
    f->len = 0;
}

void canopen_pack_nmt(uint8_t command, uint8_t node, struct canfd_frame *f)
{
    memset(f, 0, sizeof *f);
    f->can_id = NMT_ID;
    f->len = 2;
    f->data[0] = command;
    f->data[1] = node;
}

int canopen_master_configure(const char *const *configs, int n_configs, const char *interface,
                             can_protocol_config_t *can, char *summary, size_t summary_bytes, char *why,
                             size_t why_bytes)
{
    enum { FILES_MAX = 16 };
    if (n_configs > FILES_MAX)
        return snprintf(why, why_bytes, "[canopen] at most %d --config files", FILES_MAX), -1;
    const char *argv[4 + 2 * FILES_MAX];
    int argc = 0;
    argv[argc++] = PEA_CANOPEN_SETUP_SCRIPT;
    for (int i = 0; i < n_configs; i++) {
        argv[argc++] = "--config";
        argv[argc++] = configs[i];
    }
    if (interface) {
        argv[argc++] = "--interface";
        argv[argc++] = interface;
    }
    argv[argc] = NULL;
    double cycle_ms[CAN_MSG_COUNT];
    return dbc_map_run(argv, can, cycle_ms, summary, summary_bytes, why, why_bytes);
}

/* One node: its roles (bit per CANOPEN_ROLE_*) and what its heartbeats said. */
typedef struct {
    uint8_t id;
    uint8_t roles;
    uint8_t state;
    bool heard;                   /* a heartbeat since the start */
    bool started;                 /* NMT start sent: supervised */
    bool operational_seen;
    bool lost, state_fault;       /* latched until the node is heard / operational again */
    int64_t start_us, seen_us;
} node_t;

struct canopen_master {
    canopen_config_t cfg;
    canopen_master_output_t out;
    node_t node[CANOPEN_ROLES];
    int n_nodes;
    int64_t timeout_us;
    int64_t last_tick_us;         /* 0: no tick yet */
    canopen_master_status_t st;
};

canopen_master_t *canopen_master_create(const canopen_config_t *cfg, const canopen_master_output_t *out,
                                        int64_t now_us, char *why, size_t why_bytes)
{
    canopen_master_t *m = NULL;
    if (!cfg->enabled) {
        snprintf(why, why_bytes, "canopen master: [canopen] enabled is false");
        goto fail;
    }
    if (canopen_config_check(cfg, why, why_bytes) != 0)
        goto fail;
    if (!(m = calloc(1, sizeof *m))) {
        snprintf(why, why_bytes, "canopen master: out of memory");
        goto fail;
    }
    m->cfg = *cfg;
    if (out)
        m->out = *out;
    m->timeout_us = (int64_t)cfg->heartbeat_timeout_ms * 1000;
    for (int r = 0; r < CANOPEN_ROLES; r++) {
        int i = 0;
        while (i < m->n_nodes && m->node[i].id != cfg->node[r])
            i++;
        if (i == m->n_nodes)
            m->node[m->n_nodes++] = (node_t){.id = (uint8_t)cfg->node[r], .seen_us = now_us};
        m->node[i].roles |= (uint8_t)(1u << r);
    }
    return m;
fail:
    canopen_master_destroy(m);
    return NULL;
}

void canopen_master_destroy(canopen_master_t *m) { free(m); }

static const char *role_name(const node_t *n)
{
    return n->roles == 3 ? "AO+AI" : n->roles == 1 ? "AO" : "AI";
}

static const char *state_name(uint8_t s)
{
    switch (s) {
    case CANOPEN_STATE_BOOTUP: return "boot-up";
    case CANOPEN_STATE_STOPPED: return "stopped";
    case CANOPEN_STATE_OPERATIONAL: return "operational";
    case CANOPEN_STATE_PREOPERATIONAL: return "pre-operational";
    default: return "unknown";
    }
}

static void fault(canopen_master_t *m, const char *code, const char *text)
{
    m->st.faults++;
    if (m->out.fault)
        m->out.fault(m->out.ctx, code, text);
}

static void event(canopen_master_t *m, int severity, const char *code, const char *text)
{
    if (m->out.event)
        m->out.event(m->out.ctx, severity, code, text);
}

int canopen_master_nmt(canopen_master_t *m, bool start, int64_t now_us, struct canfd_frame f[CANOPEN_ROLES])
{
    for (int i = 0; i < m->n_nodes; i++) {
        node_t *n = &m->node[i];
        canopen_pack_nmt(start ? CANOPEN_NMT_START : CANOPEN_NMT_PREOPERATIONAL, n->id, &f[i]);
        n->started = start;
        n->operational_seen = n->lost = n->state_fault = false;
        n->start_us = n->seen_us = now_us;
    }
    return m->n_nodes;
}

static node_t *find(canopen_master_t *m, uint32_t id)
{
    for (int i = 0; i < m->n_nodes; i++)
        if (m->node[i].id == id)
            return &m->node[i];
    return NULL;
}

static void on_heartbeat(canopen_master_t *m, node_t *n, uint8_t state, int64_t now_us)
{
    char text[200];
    m->st.heartbeats++;
    n->state = state;
    n->seen_us = now_us;
    n->heard = true;
    for (int r = 0; r < CANOPEN_ROLES; r++)
        if (n->roles & (1u << r))
            m->st.state[r] = state;
    if (n->lost) {
        n->lost = false;
        snprintf(text, sizeof text, "CANopen node %u (%s) heard again (heartbeat: %s)", n->id, role_name(n),
                 state_name(state));
        event(m, SEV_INFO, "canopen_node_back", text);
    }
    if (!n->started)
        return;
    if (state == CANOPEN_STATE_OPERATIONAL) {
        if (n->state_fault) {
            snprintf(text, sizeof text, "CANopen node %u (%s) operational again", n->id, role_name(n));
            event(m, SEV_INFO, "canopen_node_operational", text);
        }
        n->operational_seen = true;
        n->state_fault = false;
        return;
    }
    /* Before its first operational heartbeat the node may still report the state it
     * had when the start went out; the tick's timeout covers a node that never starts. */
    if (!n->operational_seen || n->state_fault)
        return;
    n->state_fault = true;
    snprintf(text, sizeof text, "CANopen node %u (%s) heartbeat state %s (0x%02X), not operational: stopped or "
             "reset by someone else; its PDOs stop", n->id, role_name(n), state_name(state), state);
    fault(m, "canopen_node_state", text);
}

static void on_emcy(canopen_master_t *m, node_t *n, const struct canfd_frame *f)
{
    char text[200];
    const uint16_t code = (uint16_t)(f->data[0] | f->data[1] << 8);
    m->st.emcys++;
    m->st.last_emcy_code = code;
    if (code == 0x0000) {
        snprintf(text, sizeof text, "CANopen node %u (%s) EMCY 0x0000: error reset (error register 0x%02X)", n->id,
                 role_name(n), f->len > 2 ? f->data[2] : 0);
        event(m, SEV_INFO, "canopen_emcy_reset", text);
        return;
    }
    snprintf(text, sizeof text, "CANopen node %u (%s) EMCY 0x%04X (error register 0x%02X, manufacturer "
             "%02X %02X %02X %02X %02X)", n->id, role_name(n), code, f->len > 2 ? f->data[2] : 0, f->data[3],
             f->data[4], f->data[5], f->data[6], f->data[7]);
    fault(m, "canopen_emcy", text);
}

bool canopen_master_on_frame(canopen_master_t *m, const struct canfd_frame *f, int64_t now_us)
{
    if (f->can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG | CAN_EFF_FLAG) || (f->flags & CANFD_FDF))
        return false;
    const uint32_t id = f->can_id & CAN_SFF_MASK;
    node_t *n;
    if (id > HEARTBEAT_BASE && (n = find(m, id - HEARTBEAT_BASE)) && f->len >= 1) {
        on_heartbeat(m, n, f->data[0] & 0x7F, now_us);   /* bit 7: node guarding's toggle */
        return true;
    }
    if (id > EMCY_BASE && id != m->cfg.sync_id && (n = find(m, id - EMCY_BASE)) && f->len >= 2) {
        on_emcy(m, n, f);
        return true;
    }
    return false;
}

void canopen_master_tick(canopen_master_t *m, int64_t now_us)
{
    char text[200];
    /* A gap between ticks of half the timeout is the bridge not running (a stalled host
     * or VM), not the nodes being silent: that time is not held against them. */
    const int64_t gap_us = m->last_tick_us ? now_us - m->last_tick_us : 0;
    m->last_tick_us = now_us;
    if (gap_us > m->timeout_us / 2) {
        m->st.stalls++;
        for (int i = 0; i < m->n_nodes; i++) {
            m->node[i].seen_us += gap_us;
            m->node[i].start_us += gap_us;
        }
    }
    for (int i = 0; i < m->n_nodes; i++) {
        node_t *n = &m->node[i];
        if (!n->started)
            continue;
        const int64_t silent_us = now_us - n->seen_us;
        if (!n->lost && silent_us > m->timeout_us) {
            n->lost = true;
            m->st.nodes_lost++;
            for (int r = 0; r < CANOPEN_ROLES; r++)
                if (n->roles & (1u << r))
                    m->st.lost |= (uint8_t)(1u << r);
            snprintf(text, sizeof text, "CANopen node %u (%s) lost: no heartbeat for %lld ms (heartbeat_timeout_ms "
                     "%d)", n->id, role_name(n), (long long)(silent_us / 1000), m->cfg.heartbeat_timeout_ms);
            fault(m, "canopen_node_lost", text);
        } else if (!n->lost && !n->operational_seen && !n->state_fault && now_us - n->start_us > m->timeout_us) {
            n->state_fault = true;
            snprintf(text, sizeof text, "CANopen node %u (%s) not operational %d ms after the NMT start "
                     "(heartbeat state %s)", n->id, role_name(n), m->cfg.heartbeat_timeout_ms,
                     n->heard ? state_name(n->state) : "none yet");
            fault(m, "canopen_node_state", text);
        }
        if (!n->lost)
            for (int r = 0; r < CANOPEN_ROLES; r++)
                if (n->roles & (1u << r))
                    m->st.lost &= (uint8_t)~(1u << r);
    }
}

const canopen_master_status_t *canopen_master_status(const canopen_master_t *m) { return &m->st; }
