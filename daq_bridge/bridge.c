#include "bridge.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <linux/can/error.h>

enum { SEV_INFO = 0, SEV_WARNING = 1, SEV_ERROR = 2 };
enum { BOARD_AMP = 0, BOARD_SENSOR = 1, N_BOARDS = 2 };

struct bridge {
    bridge_config_t cfg;
    bridge_io_t io;
    bridge_output_t out;
    supervisor_t *sup;
    int64_t period_us;
    double sample_period_s;
    /* bus */
    int8_t can_state;
    int32_t tx_error_count, rx_error_count;
    int64_t tx_frames, rx_frames, rx_overflows, tx_enobufs, error_frames, unknown_frames;
    bool tx_full_reported;
    bool tx_error_reported;
    /* setpoints */
    uint32_t setpoint_counter;   /* packed modulo its field's width */
    int64_t last_send_us;
    double sent_V;
    /* samples */
    bool have_sample;
    uint32_t last_counter;
    uint32_t counter_mask;       /* SAMPLE's counter wraps at mask + 1; 0: no counter, each frame is the next */
    int64_t sample_index;
    int64_t sample_gaps, sample_repeats;
    int64_t last_sample_utime;   /* kernel receive time of the newest sample frame, wall clock us */
    /* amplifier and boards */
    double amplifier_V;
    uint8_t amp_faults;          /* as last reported by an event (rate-limited) */
    uint8_t amp_faults_now;      /* as in the newest status frame (bridge_status) */
    int64_t amp_event_us;        /* last amplifier_faults event: at most one a second */
    int64_t board_seen_us[N_BOARDS];
    bool board_silent[N_BOARDS];
    /* CANopen master (cfg.canopen.enabled): SYNC, NMT, heartbeats, EMCY */
    canopen_master_t *canopen;
    int64_t co_syncs, co_tpdos, co_tpdos_missed;
    bool co_tpdo_seen;           /* a TPDO since the last SYNC */
    char failed_run[240];        /* the first fault that lost control ("" none): the run failed */
    /* bridge_drain's batch */
    struct canfd_frame rx_frame[BRIDGE_RX_BATCH];
    int64_t rx_utime_us[BRIDGE_RX_BATCH];
};

void bridge_config_default(bridge_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    can_protocol_config_default(&cfg->can);
    supervisor_config_default(&cfg->supervisor);
    cfg->board_timeout_s = 3.0;   /* three missed 1 Hz heartbeats */
}

int bridge_config_check(const bridge_config_t *cfg, char *why, size_t why_bytes)
{
    int rc = can_protocol_config_check(&cfg->can, why, why_bytes);
    if (rc != 0)
        return BRIDGE_E_CONFIG;
    supervisor_config_t s = cfg->supervisor;
    s.period_s = 1.0 / cfg->can.rate_Hz[CAN_MSG_SETPOINT];
    if (supervisor_config_check(&s, why, why_bytes) != 0)
        return BRIDGE_E_CONFIG;
    if (!(cfg->board_timeout_s > 0.0))
        return snprintf(why, why_bytes, "[bridge] board_timeout_s must be > 0"), BRIDGE_E_CONFIG;
    if (canopen_config_check(&cfg->canopen, why, why_bytes) != 0)
        return BRIDGE_E_CONFIG;
    /* Every voltage the supervisor may send must fit the setpoint field. */
    can_protocol_config_t c = cfg->can;
    if (!c.mapped)
        can_protocol_builtin_layout(&c);
    const can_signal_t *v = &c.msg[CAN_MSG_SETPOINT].field[CAN_FIELD_VALUE];
    const struct { const char *key; double V; } limits[] = {
        {"min_V", s.min_V}, {"max_V", s.max_V}, {"safe_V", s.safe_V}};
    for (size_t i = 0; i < sizeof limits / sizeof limits[0]; i++) {
        if (can_signal_fits(v, limits[i].V))
            continue;
        const double raw_lo = v->is_signed ? -ldexp(1.0, v->length - 1) : 0.0;
        const double raw_hi = v->is_signed ? ldexp(1.0, v->length - 1) - 1.0 : ldexp(1.0, v->length) - 1.0;
        const double a = raw_lo * v->scale + v->offset, z = raw_hi * v->scale + v->offset;
        char range[64] = "";
        if (isfinite(v->min) && isfinite(v->max))
            snprintf(range, sizeof range, ", the DBC's range %.6g..%.6g V", v->min, v->max);
        return snprintf(why, why_bytes,
                        "%s%s %s (%u-bit %s, raw %.0f..%.0f: %g..%g V%s) cannot carry [supervisor] %s = %g V; "
                        "change setpoint_gain/setpoint_offset or the limits",
                        v->where[0] ? v->where : "[can] voltage_scale_V:",
                        !v->where[0] ? "" : cfg->canopen.enabled ? ": [canopen]" : ": [dbc] setpoint =",
                        v->name, v->length, v->is_signed ? "signed" : "unsigned", raw_lo, raw_hi, fmin(a, z),
                        fmax(a, z), range, limits[i].key, limits[i].V),
               BRIDGE_E_CONFIG;
    }
    return BRIDGE_OK;
}

static void event(bridge_t *b, int severity, const char *code, const char *text)
{
    if (b->out.event)
        b->out.event(b->out.ctx, severity, code, b->have_sample ? b->sample_index : -1, text);
}

static void on_supervisor_event(void *ctx, int severity, const char *code, const char *text)
{
    event(ctx, severity, code, text);
}

static void on_canopen_fault(void *ctx, const char *code, const char *text)
{
    bridge_t *b = ctx;
    if (!b->failed_run[0])
        snprintf(b->failed_run, sizeof b->failed_run, "%s", text);
    /* The supervisor says it on its way to FAULT; already there, it would not. */
    if (supervisor_status(b->sup)->state == SUP_FAULT)
        event(b, SEV_ERROR, code, text);
    else
        supervisor_fault(b->sup, code, text);
}

bridge_t *bridge_create(const bridge_config_t *cfg, const bridge_io_t *io, const bridge_output_t *out,
                        char *why, size_t why_bytes)
{
    bridge_t *b = NULL;
    if (!io || !io->now_us || !io->send) {
        snprintf(why, why_bytes, "bridge: the io needs now_us and send");
        goto fail;
    }
    if (bridge_config_check(cfg, why, why_bytes) != 0)
        goto fail;
    b = calloc(1, sizeof *b);
    if (!b) {
        snprintf(why, why_bytes, "bridge: out of memory");
        goto fail;
    }
    b->cfg = *cfg;
    if (!b->cfg.can.mapped)
        can_protocol_builtin_layout(&b->cfg.can);
    b->io = *io;
    if (out)
        b->out = *out;
    supervisor_config_t s = cfg->supervisor;
    s.period_s = 1.0 / cfg->can.rate_Hz[CAN_MSG_SETPOINT];
    s.on_event = on_supervisor_event;
    s.event_ctx = b;
    const int64_t now_us = io->now_us(io->ctx);
    if (!(b->sup = supervisor_create(&s, now_us, why, why_bytes)))
        goto fail;
    b->period_us = llround(s.period_s * 1e6);
    b->sample_period_s = 1.0 / cfg->can.rate_Hz[CAN_MSG_SAMPLE];
    b->counter_mask = can_protocol_counter_mask(&b->cfg.can, CAN_MSG_SAMPLE);
    b->last_send_us = now_us - b->period_us;
    b->sent_V = cfg->supervisor.safe_V;
    b->amplifier_V = NAN;
    b->amp_event_us = now_us - 1000000;
    for (int i = 0; i < N_BOARDS; i++)
        b->board_seen_us[i] = now_us;
    if (cfg->canopen.enabled) {
        const canopen_master_output_t co_out = {.ctx = b, .event = on_supervisor_event, .fault = on_canopen_fault};
        if (!(b->canopen = canopen_master_create(&cfg->canopen, &co_out, now_us, why, why_bytes)))
            goto fail;
    }
    return b;
fail:
    bridge_destroy(b);
    return NULL;
}

void bridge_destroy(bridge_t *b)
{
    if (!b)
        return;
    supervisor_destroy(b->sup);
    canopen_master_destroy(b->canopen);
    free(b);
}

static void send_setpoint(bridge_t *b, int64_t now_us)
{
    const supervisor_status_t *st = supervisor_status(b->sup);
    can_setpoint_t sp = {.voltage_V = st->setpoint_V, .counter = b->setpoint_counter, .enable = st->enable};
    struct canfd_frame f;
    if (can_pack_setpoint(&b->cfg.can, &sp, &f) != 0)
        return; /* unreachable: the supervisor's output is finite and within limits */
    b->last_send_us = now_us;
    b->setpoint_counter++;   /* per attempt: a frame lost here shows as a Counter gap */
    const int rc = b->io.send(b->io.ctx, &f);
    if (rc == BRIDGE_TX_FULL) {
        b->tx_enobufs++;
        if (!b->tx_full_reported)
            event(b, SEV_WARNING, "tx_queue_full", "CAN transmit queue full (ENOBUFS): setpoint frames "
                                                   "dropped until it drains (counted in tx_enobufs)");
        b->tx_full_reported = true;
        return;
    }
    if (rc < 0) {
        if (!b->tx_error_reported)
            event(b, SEV_ERROR, "tx_error", "CAN transmit failed (is the interface up?)");
        b->tx_error_reported = true;
        return;
    }
    b->tx_full_reported = b->tx_error_reported = false;
    b->tx_frames++;
    b->sent_V = sp.voltage_V;
}

/* A frame that is not a setpoint (SYNC, NMT): counted as the setpoints are. */
static void send_frame(bridge_t *b, const struct canfd_frame *f)
{
    const int rc = b->io.send(b->io.ctx, f);
    if (rc == BRIDGE_TX_FULL)
        b->tx_enobufs++;
    else if (rc == BRIDGE_OK)
        b->tx_frames++;
}

int bridge_canopen_nmt(bridge_t *b, bool start)
{
    if (!b->canopen)
        return BRIDGE_E_CONFIG;
    struct canfd_frame f[CANOPEN_ROLES];
    const int n = canopen_master_nmt(b->canopen, start, b->io.now_us(b->io.ctx), f);
    for (int i = 0; i < n; i++)
        send_frame(b, &f[i]);
    return BRIDGE_OK;
}

const char *bridge_failed_run(const bridge_t *b) { return b->failed_run[0] ? b->failed_run : NULL; }

const canopen_master_status_t *bridge_canopen_status(const bridge_t *b)
{
    return b->canopen ? canopen_master_status(b->canopen) : NULL;
}

int bridge_on_command(bridge_t *b, double voltage_V, bool enable)
{
    const int64_t now_us = b->io.now_us(b->io.ctx);
    int rc = supervisor_command(b->sup, now_us, voltage_V, enable);
    if (rc != SUP_IGNORED)
        send_setpoint(b, now_us);   /* applied, limited, or the fault's first ramp frame */
    return rc < 0 ? rc : BRIDGE_OK;
}

static void set_can_state(bridge_t *b, int8_t state)
{
    static const char *const names[] = {"error-active", "error-warning", "error-passive", "bus-off"};
    if (state == b->can_state)
        return;
    char text[160];
    snprintf(text, sizeof text, "CAN %s -> %s (tx errors %d, rx errors %d)", names[b->can_state],
             names[state], b->tx_error_count, b->rx_error_count);
    b->can_state = state;
    static const char *const codes[] = {"can_error_active", "can_error_warning", "can_error_passive", "bus_off"};
    event(b, state == BRIDGE_CAN_ACTIVE ? SEV_INFO : state == BRIDGE_CAN_BUS_OFF ? SEV_ERROR : SEV_WARNING,
          codes[state], text);
    if (state == BRIDGE_CAN_BUS_OFF)
        supervisor_fault(b->sup, "bus_off_fault", "CAN bus-off: setpoints cannot reach the amplifier; "
                                                  "ramping to safe, re-arm needed after the bus recovers");
}

static void on_error_frame(bridge_t *b, const struct canfd_frame *f)
{
    b->error_frames++;
    const canid_t e = f->can_id & CAN_ERR_MASK;
    if ((e & (CAN_ERR_CRTL | CAN_ERR_CNT)) && f->len >= 8) {
        b->tx_error_count = f->data[6];
        b->rx_error_count = f->data[7];
    }
    if (e & CAN_ERR_BUSOFF) {
        set_can_state(b, BRIDGE_CAN_BUS_OFF);
        return;
    }
    if (e & CAN_ERR_RESTARTED) {
        set_can_state(b, BRIDGE_CAN_ACTIVE);
        return;
    }
    if ((e & CAN_ERR_CRTL) && f->len >= 2) {
        const uint8_t c = f->data[1];
        if (c & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE))
            set_can_state(b, BRIDGE_CAN_PASSIVE);
        else if (c & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING))
            set_can_state(b, BRIDGE_CAN_WARNING);
        else if (c & CAN_ERR_CRTL_ACTIVE)
            set_can_state(b, BRIDGE_CAN_ACTIVE);
    }
}

static void on_sample(bridge_t *b, const struct canfd_frame *f, int64_t rx_utime_us, int64_t now_us)
{
    can_sample_t s;
    if (can_unpack_sample(&b->cfg.can, f, &s) != 0) {
        b->unknown_frames++;
        return;
    }
    if (b->canopen) {
        b->co_tpdos++;
        b->co_tpdo_seen = true;
    }
    if (b->have_sample) {
        const uint32_t delta = b->counter_mask ? (s.counter - b->last_counter) & b->counter_mask : 1;
        if (delta == 0) {
            b->sample_repeats++;
            return;
        }
        b->sample_gaps += delta - 1;
        b->sample_index += delta;
    }
    b->have_sample = true;
    b->last_counter = s.counter;
    b->last_sample_utime = rx_utime_us;
    b->board_seen_us[BOARD_SENSOR] = now_us;
    supervisor_sensor(b->sup, now_us);
    if (!b->out.sensor)
        return;
    int32_t status = 0;
    if (s.status & CAN_SAMPLE_SATURATED)
        status |= 1;
    if (s.status & CAN_SAMPLE_LATE)
        status |= 2;
    if (supervisor_status(b->sup)->state == SUP_RAMPING)
        status |= 4;   /* sensor_t: command timeout */
    pea_sensor_t msg = {
        .utime = rx_utime_us,
        .sample_index = b->sample_index,
        .t_s = (double)b->sample_index * b->sample_period_s,
        .n_positions = 1,
        .position_m = {s.displacement_m},
        .status = status,
    };
    b->out.sensor(b->out.ctx, &msg);
}

static void on_frame(bridge_t *b, const struct canfd_frame *f, int64_t rx_utime_us, int64_t now_us);

void bridge_on_frame(bridge_t *b, const struct canfd_frame *f, int64_t rx_utime_us)
{
    on_frame(b, f, rx_utime_us, b->io.now_us(b->io.ctx));
}

int bridge_drain(bridge_t *b, int max_frames, int64_t now_us)
{
    if (!b->io.recv_batch)
        return BRIDGE_E_CONFIG;
    int handled = 0;
    while (handled < max_frames) {
        const int want = max_frames - handled < BRIDGE_RX_BATCH ? max_frames - handled : BRIDGE_RX_BATCH;
        uint32_t dropped = 0;
        const int n = b->io.recv_batch(b->io.ctx, b->rx_frame, b->rx_utime_us, want, &dropped);
        if (n < 0)
            return BRIDGE_E_IO;
        if (n == 0)
            break;
        /* One clock read per batch: the frames of a batch were all waiting at this time. */
        if (handled > 0)
            now_us = b->io.now_us(b->io.ctx);
        for (int i = 0; i < n && i < want; i++)
            on_frame(b, &b->rx_frame[i], b->rx_utime_us[i], now_us);
        bridge_on_rx_overflow(b, dropped);
        handled += n < want ? n : want;
        if (n < want)
            break;   /* short batch: the socket ran dry, no empty call to find it out */
    }
    return handled;
}

static void on_frame(bridge_t *b, const struct canfd_frame *f, int64_t rx_utime_us, int64_t now_us)
{
    if (f->can_id & CAN_ERR_FLAG) {
        on_error_frame(b, f);
        return;
    }
    b->rx_frames++;
    if (b->canopen && canopen_master_on_frame(b->canopen, f, now_us))
        return;
    switch (can_protocol_kind(&b->cfg.can, f)) {
    case CAN_MSG_SAMPLE:
        on_sample(b, f, rx_utime_us, now_us);
        break;
    case CAN_MSG_AMP_STATUS: {
        can_amp_status_t a;
        if (can_unpack_amp_status(&b->cfg.can, f, &a) != 0) {
            b->unknown_frames++;
            break;
        }
        b->amplifier_V = a.output_V;
        b->amp_faults_now = a.faults;
        b->board_seen_us[BOARD_AMP] = now_us;
        if (a.faults != b->amp_faults && now_us - b->amp_event_us >= 1000000) {
            b->amp_event_us = now_us;
            char text[160];
            snprintf(text, sizeof text, "amplifier faults 0x%02X -> 0x%02X (1 over-temperature, "
                     "2 over-current, 4 setpoint timeout, 8 disabled)", b->amp_faults, a.faults);
            event(b, a.faults ? SEV_WARNING : SEV_INFO, "amplifier_faults", text);
            b->amp_faults = a.faults;
        }
        break;
    }
    case CAN_MSG_AMP_HEARTBEAT:
        b->board_seen_us[BOARD_AMP] = now_us;
        break;
    case CAN_MSG_SENSOR_HEARTBEAT:
        b->board_seen_us[BOARD_SENSOR] = now_us;
        break;
    default:
        b->unknown_frames++;
        break;
    }
}

void bridge_on_rx_overflow(bridge_t *b, uint32_t dropped_total)
{
    if ((int64_t)dropped_total > b->rx_overflows) {
        if (b->rx_overflows == 0)
            event(b, SEV_WARNING, "rx_overflow", "the CAN socket dropped received frames (SO_RXQ_OVFL); "
                                                 "counted in rx_overflows");
        b->rx_overflows = dropped_total;
    }
}

int bridge_tick(bridge_t *b)
{
    const int64_t now_us = b->io.now_us(b->io.ctx);
    const int state = supervisor_tick(b->sup, now_us);
    if (now_us - b->last_send_us >= b->period_us - b->period_us / 10)
        send_setpoint(b, now_us);
    if (b->canopen) {
        /* After the period's RPDO: the AO applies it at this SYNC, the AI samples. */
        struct canfd_frame sync;
        canopen_pack_sync(&b->cfg.canopen, &sync);
        const int64_t sent_before = b->tx_frames;
        send_frame(b, &sync);
        if (b->tx_frames > sent_before) {
            if (b->co_syncs > 0 && !b->co_tpdo_seen)
                b->co_tpdos_missed++;   /* the previous SYNC went unanswered */
            b->co_tpdo_seen = false;
            b->co_syncs++;
        }
        canopen_master_tick(b->canopen, now_us);
    }
    static const char *const board_name[N_BOARDS] = {"amplifier", "sensor"};
    const int64_t timeout_us = llround(b->cfg.board_timeout_s * 1e6);
    for (int i = 0; i < N_BOARDS; i++) {
        if (i == BOARD_AMP && !b->cfg.can.msg[CAN_MSG_AMP_STATUS].present &&
            !b->cfg.can.msg[CAN_MSG_AMP_HEARTBEAT].present)
            continue;   /* a board that sends nothing cannot be heard */
        const bool silent = now_us - b->board_seen_us[i] > timeout_us;
        if (silent != b->board_silent[i]) {
            char text[120];
            snprintf(text, sizeof text, "%s board %s", board_name[i],
                     silent ? "silent (no frame within board_timeout_s)" : "heard again");
            event(b, silent ? SEV_WARNING : SEV_INFO, silent ? "board_silent" : "board_back", text);
            b->board_silent[i] = silent;
        }
    }
    return state;
}

int bridge_arm(bridge_t *b, bool arm)
{
    if (arm && b->can_state == BRIDGE_CAN_BUS_OFF) {
        event(b, SEV_WARNING, "arm_refused", "arm refused: the CAN bus is off");
        return BRIDGE_E_IO;
    }
    return supervisor_arm(b->sup, b->io.now_us(b->io.ctx), arm);
}

void bridge_status(const bridge_t *b, pea_bridge_status_t *st)
{
    const supervisor_status_t *s = supervisor_status(b->sup);
    st->can_state = b->can_state;
    st->tx_error_count = b->tx_error_count;
    st->rx_error_count = b->rx_error_count;
    st->tx_frames = b->tx_frames;
    st->rx_frames = b->rx_frames;
    st->rx_overflows = b->rx_overflows;
    st->tx_enobufs = b->tx_enobufs;
    st->error_frames = b->error_frames;
    st->safety_state = (int8_t)s->state;
    st->setpoint_V = b->sent_V;
    st->amplifier_V = b->amplifier_V;
    st->clamps = s->limited;
    st->sample_gaps = b->sample_gaps;
    st->amplifier_faults = (int8_t)b->amp_faults_now;
    st->boards_silent = (int8_t)((b->board_silent[BOARD_AMP] ? 1 : 0) | (b->board_silent[BOARD_SENSOR] ? 2 : 0) |
                                 (b->canopen ? canopen_master_status(b->canopen)->lost : 0));
    st->last_sample_utime = b->last_sample_utime;
    if (b->canopen) {
        const canopen_master_status_t *co = canopen_master_status(b->canopen);
        st->canopen_syncs = b->co_syncs;
        st->canopen_tpdos = b->co_tpdos;
        st->canopen_tpdos_missed = b->co_tpdos_missed;
        st->canopen_emcys = co->emcys;
        st->canopen_nodes_lost = co->nodes_lost;
    }
}

const supervisor_status_t *bridge_supervisor(const bridge_t *b) { return supervisor_status(b->sup); }

int bridge_set_supervisor(bridge_t *b, const char *name, double value, char *why, size_t why_bytes)
{
    return supervisor_set_parameter(b->sup, name, value, why, why_bytes);
}
int64_t bridge_sample_gaps(const bridge_t *b) { return b->sample_gaps; }
