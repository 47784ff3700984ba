#include "can_protocol.h"

#include <math.h>
#include <string.h>

static const char *const msg_name[CAN_MSG_COUNT] = {
    [CAN_MSG_SETPOINT] = "SETPOINT", [CAN_MSG_SAMPLE] = "SAMPLE",
    [CAN_MSG_AMP_STATUS] = "AMP_STATUS", [CAN_MSG_AMP_HEARTBEAT] = "AMP_HEARTBEAT",
    [CAN_MSG_SENSOR_HEARTBEAT] = "SENSOR_HEARTBEAT",
};

void can_protocol_config_default(can_protocol_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->id[CAN_MSG_SETPOINT] = 0x100;
    cfg->id[CAN_MSG_SAMPLE] = 0x110;
    cfg->id[CAN_MSG_AMP_STATUS] = 0x120;
    cfg->id[CAN_MSG_AMP_HEARTBEAT] = 0x701;
    cfg->id[CAN_MSG_SENSOR_HEARTBEAT] = 0x702;
    /* 24 bits at 20 uV: +-167 V, enough for the 0-150 V amplifiers of seeds 000 and
     * 004 with headroom; far finer than their 16-bit DACs (2.3 mV at 150 V). */
    cfg->voltage_scale_V = 2e-5;
    /* 1 nm: the KSG101 strain-gauge reader's resolution (seed 004, docs/papers.md). */
    cfg->displacement_scale_m = 1e-9;
    /* 1 kHz: the sample rate of seed 004's dSPACE loop and of seed 001's slow loop. */
    cfg->rate_Hz[CAN_MSG_SETPOINT] = 1000.0;
    cfg->rate_Hz[CAN_MSG_SAMPLE] = 1000.0;
    cfg->rate_Hz[CAN_MSG_AMP_STATUS] = 100.0;
    cfg->rate_Hz[CAN_MSG_AMP_HEARTBEAT] = 1.0;
    cfg->rate_Hz[CAN_MSG_SENSOR_HEARTBEAT] = 1.0;
    cfg->bitrate_bps = 1e6;     /* classic CAN's maximum (ISO 11898-1) */
    cfg->fd = false;
    /* 5 Mbit/s: the data rate CAN FD transceivers commonly guarantee (ISO 11898-2:2016
     * "SIC"/5 Mbit/s parts); used only when fd is set. */
    cfg->data_bitrate_bps = 5e6;
    /* Design choice, not from a paper: leave 40 % of the bus for retransmissions
     * after errors and for other nodes. */
    cfg->max_bus_load = 0.6;
    can_protocol_builtin_layout(cfg);
}

static void set_signal(can_signal_t *s, const char *msg, const char *sig, int start, int length, bool is_signed,
                       double scale)
{
    memset(s, 0, sizeof *s);
    s->start = (uint16_t)start;
    s->length = (uint8_t)length;
    s->is_signed = is_signed;
    s->scale = scale;
    s->min = s->max = NAN;
    snprintf(s->name, sizeof s->name, "%s.%s", msg, sig);
}

void can_protocol_builtin_layout(can_protocol_config_t *cfg)
{
    /* field name, start, length, signed, scale per message (pea.dbc) */
    static const struct { const char *name; int start, length; bool is_signed; int scale; } layout[CAN_MSG_COUNT][CAN_FIELDS] = {
        [CAN_MSG_SETPOINT] = {{"Voltage", 0, 24, true, 1}, {"Counter", 24, 8, false, 0}, {"Enable", 32, 1, false, 0}},
        [CAN_MSG_SAMPLE] = {{"Displacement", 0, 32, true, 2}, {"Counter", 32, 16, false, 0}, {"Status", 48, 8, false, 0}},
        [CAN_MSG_AMP_STATUS] = {{"OutputVoltage", 0, 24, true, 1}, {"Counter", 24, 8, false, 0},
                                {"Faults", 32, 8, false, 0}},
        [CAN_MSG_AMP_HEARTBEAT] = {{"State", 0, 8, false, 0}, {"Counter", 8, 8, false, 0}, {"Uptime", 16, 16, false, 0}},
        [CAN_MSG_SENSOR_HEARTBEAT] = {{"State", 0, 8, false, 0}, {"Counter", 8, 8, false, 0},
                                      {"Uptime", 16, 16, false, 0}},
    };
    const double scales[] = {1.0, cfg->voltage_scale_V, cfg->displacement_scale_m};
    cfg->mapped = false;
    for (int k = 1; k < CAN_MSG_COUNT; k++) {
        can_message_t *m = &cfg->msg[k];
        memset(m, 0, sizeof *m);
        m->present = true;
        m->id = cfg->id[k];
        m->extended = cfg->extended_ids;
        m->fd = cfg->fd;
        m->len = 8;
        snprintf(m->name, sizeof m->name, "%s", msg_name[k]);
        for (int i = 0; i < CAN_FIELDS; i++)
            set_signal(&m->field[i], msg_name[k], layout[k][i].name, layout[k][i].start, layout[k][i].length,
                       layout[k][i].is_signed, scales[layout[k][i].scale]);
        const can_signal_t *v = &m->field[CAN_FIELD_VALUE];
        if (layout[k][0].scale != 0) {   /* the DBC's [min|max]: the raw range */
            m->field[0].min = v->scale * -ldexp(1.0, v->length - 1);
            m->field[0].max = v->scale * (ldexp(1.0, v->length - 1) - 1.0);
        }
    }
}

uint32_t can_protocol_counter_mask(const can_protocol_config_t *cfg, can_msg_kind_t kind)
{
    const uint64_t m = can_protocol_counter_modulus(cfg, kind);
    return m ? (uint32_t)(m - 1) : 0;
}

uint64_t can_protocol_counter_modulus(const can_protocol_config_t *cfg, can_msg_kind_t kind)
{
    const can_signal_t *c = &cfg->msg[kind].field[CAN_FIELD_COUNTER];
    return c->length == 0 ? 0 : c->length >= 64 ? 0 : (uint64_t)1 << c->length;
}

int can_frame_worst_case_bits(int dlc, bool extended_id)
{
    const int g = extended_id ? 54 : 34;  /* Davis et al. 2007, eq. (1) */
    const int payload = 8 * dlc;
    return g + payload + 13 + (g + payload - 1) / 4;
}

int can_fd_frame_worst_case_bits(int len, bool extended_id, int *nominal_bits, int *data_bits)
{
    static const int fd_lengths[] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
    bool valid = false;
    for (size_t i = 0; i < sizeof fd_lengths / sizeof fd_lengths[0]; i++)
        valid = valid || fd_lengths[i] == len;
    if (!valid)
        return -1;
    /* Arbitration phase: SOF, ID 11, RRS, IDE, FDF, res, BRS (17 bits), or SOF, ID 11,
     * SRR, IDE, ID 18, RRS, FDF, res, BRS (36), plus at most one stuff bit per 4 after
     * the first; ACK slot, ACK delimiter, EOF 7 and the 3-bit interframe space (12). */
    const int g = extended_id ? 36 : 17;
    const int nominal = g + (g - 1) / 4 + 12;
    /* Data phase: ESI + DLC (5) + data, with dynamic stuffing (counted up, a stuff bit
     * may carry over from the arbitration phase); stuff count (4) + CRC-17 (up to 16
     * bytes) or CRC-21, with a fixed stuff bit before the stuff count and after every
     * 4 bits; CRC delimiter. */
    const int stuffed = 5 + 8 * len;
    const int crc_field = 4 + (len <= 16 ? 17 : 21);
    const int data = stuffed + (stuffed + 3) / 4 + crc_field + 1 + (crc_field - 1) / 4 + 1;
    if (nominal_bits)
        *nominal_bits = nominal;
    if (data_bits)
        *data_bits = data;
    return nominal + data;
}

uint32_t can_protocol_wire_id(const can_protocol_config_t *cfg, can_msg_kind_t kind)
{
    return cfg->msg[kind].extended ? (cfg->msg[kind].id | CAN_EFF_FLAG) : cfg->msg[kind].id;
}

bool can_protocol_uses_fd(const can_protocol_config_t *cfg)
{
    bool fd = false;
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        fd = fd || (cfg->msg[k].present && cfg->msg[k].fd);
    return fd;
}

double can_message_frame_time_s(const can_protocol_config_t *cfg, can_msg_kind_t kind)
{
    const can_message_t *m = &cfg->msg[kind];
    if (!m->fd)
        return can_frame_worst_case_bits(m->len, m->extended) / cfg->bitrate_bps;
    int nominal = 0, data = 0;
    can_fd_frame_worst_case_bits(m->len, m->extended, &nominal, &data);
    return nominal / cfg->bitrate_bps + data / cfg->data_bitrate_bps;
}

double can_protocol_frame_time_s(const can_protocol_config_t *cfg)
{
    return can_message_frame_time_s(cfg, CAN_MSG_SETPOINT);
}

static double frames_per_s(const can_protocol_config_t *cfg)
{
    double n = 0.0;
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        n += cfg->msg[k].present ? cfg->rate_Hz[k] : 0.0;
    return n + cfg->other_frames_per_s;
}

double can_protocol_bus_load(const can_protocol_config_t *cfg)
{
    double load = 0.0;
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        if (cfg->msg[k].present)
            load += cfg->rate_Hz[k] * can_message_frame_time_s(cfg, (can_msg_kind_t)k);
    return load + cfg->other_bits_per_s / cfg->bitrate_bps;
}

static bool fd_length(int len)
{
    return can_fd_frame_worst_case_bits(len, false, NULL, NULL) > 0;
}

/* A signal's bits within len bytes (DBC numbering: bit b of byte i is 8 i + b). */
static bool signal_inside(const can_signal_t *s, int len)
{
    if (s->length == 0)
        return true;
    if (!s->big_endian)
        return s->start + s->length <= 8 * len;
    /* Motorola: from the MSB down to bit 0 of its byte, then on into the next bytes. */
    const int lsb_byte = s->start / 8 + (s->length - 1 - s->start % 8 + 7) / 8;
    return s->start < 8 * len && lsb_byte < len;
}

int can_protocol_config_check(const can_protocol_config_t *given, char *why, size_t why_bytes)
{
    can_protocol_config_t resolved = *given;
    if (!resolved.mapped)
        can_protocol_builtin_layout(&resolved);
    const can_protocol_config_t *cfg = &resolved;
    bool any_fd = false;
    if (!cfg->msg[CAN_MSG_SETPOINT].present || !cfg->msg[CAN_MSG_SAMPLE].present ||
        cfg->msg[CAN_MSG_SETPOINT].field[CAN_FIELD_VALUE].length == 0 ||
        cfg->msg[CAN_MSG_SAMPLE].field[CAN_FIELD_VALUE].length == 0)
        return snprintf(why, why_bytes, "[can] the setpoint voltage and the sample displacement must be mapped"),
               CAN_PROTO_E_CONFIG;
    for (int k = 1; k < CAN_MSG_COUNT; k++) {
        const can_message_t *m = &cfg->msg[k];
        if (!m->present)
            continue;
        any_fd = any_fd || m->fd;
        if (m->id > (m->extended ? CAN_EFF_MASK : CAN_SFF_MASK))
            return snprintf(why, why_bytes, "[can] %s id 0x%X does not fit in %d bits",
                            msg_name[k], m->id, m->extended ? 29 : 11), CAN_PROTO_E_CONFIG;
        for (int j = 1; j < k; j++)
            if (cfg->msg[j].present && cfg->msg[j].id == m->id && cfg->msg[j].extended == m->extended)
                return snprintf(why, why_bytes, "[can] %s and %s share id 0x%X%s", msg_name[j], msg_name[k],
                                m->id, cfg->mapped ? ": map them to different DBC messages" : ""),
                       CAN_PROTO_E_CONFIG;
        if (!(cfg->rate_Hz[k] > 0.0) || !isfinite(cfg->rate_Hz[k]))
            return snprintf(why, why_bytes, "[can] rate of %s must be > 0 Hz", msg_name[k]),
                   CAN_PROTO_E_CONFIG;
        if (m->fd ? !fd_length(m->len) : m->len > CAN_MAX_DLEN)
            return snprintf(why, why_bytes, "%s: message %s has %d bytes: not a %s length", m->where, m->name,
                            m->len, m->fd ? "CAN FD" : "classic CAN (0-8)"), CAN_PROTO_E_CONFIG;
        for (int i = -1; i < CAN_FIELDS; i++) {
            const can_signal_t *sg = i < 0 ? &m->mux : &m->field[i];
            if (!signal_inside(sg, m->len))
                return snprintf(why, why_bytes, "%s: %s (bits %u|%u) does not fit in the %d bytes of %s",
                                sg->where, sg->name, sg->start, sg->length, m->len, m->name), CAN_PROTO_E_CONFIG;
        }
        if (m->field[CAN_FIELD_COUNTER].length > 32)
            return snprintf(why, why_bytes, "%s: counter %s is wider than 32 bits",
                            m->field[CAN_FIELD_COUNTER].where, m->field[CAN_FIELD_COUNTER].name), CAN_PROTO_E_CONFIG;
    }
    if (!cfg->mapped && (!(cfg->voltage_scale_V > 0.0) || !(cfg->displacement_scale_m > 0.0) ||
                         !isfinite(cfg->voltage_scale_V) || !isfinite(cfg->displacement_scale_m)))
        return snprintf(why, why_bytes, "[can] voltage_scale_V and displacement_scale_m must be > 0"),
               CAN_PROTO_E_CONFIG;
    if (!(cfg->bitrate_bps > 0.0) || !isfinite(cfg->bitrate_bps) || !(cfg->max_bus_load > 0.0) ||
        cfg->max_bus_load > 1.0)
        return snprintf(why, why_bytes, "[can] bitrate_bps must be > 0 and max_bus_load in (0, 1]"),
               CAN_PROTO_E_CONFIG;
    if (any_fd && (!isfinite(cfg->data_bitrate_bps) || !(cfg->data_bitrate_bps >= cfg->bitrate_bps)))
        return snprintf(why, why_bytes, "[can] fd: data_bitrate_bps (%g) must be >= bitrate_bps (%g)",
                        cfg->data_bitrate_bps, cfg->bitrate_bps), CAN_PROTO_E_CONFIG;
    const double load = can_protocol_bus_load(cfg);
    if (load > cfg->max_bus_load) {
        const double fps = frames_per_s(cfg);
        const double frame_s = load / fps;   /* the mean; every frame's when they are alike */
        const can_message_t *sp = &cfg->msg[CAN_MSG_SETPOINT];
        char frame[96];
        if (sp->fd)
            snprintf(frame, sizeof frame, "%d-byte %s CAN FD frames at %.0f/%.0f bit/s", sp->len,
                     sp->extended ? "29-bit" : "11-bit", cfg->bitrate_bps, cfg->data_bitrate_bps);
        else
            snprintf(frame, sizeof frame, "%d worst-case bits (%d-byte %s frames) on %.0f bit/s",
                     can_frame_worst_case_bits(sp->len, sp->extended), sp->len, sp->extended ? "29-bit" : "11-bit",
                     cfg->bitrate_bps);
        return snprintf(why, why_bytes,
                        "[can] bus load %.1f %% exceeds max_bus_load %.1f %%: %.0f frames/s of %.1f us "
                        "worst case (%s), where at most %.0f frames/s fit; lower the rates (setpoint %g Hz, "
                        "sample %g Hz, amplifier status %g Hz), raise the bit rates%s",
                        100.0 * load, 100.0 * cfg->max_bus_load, fps, 1e6 * frame_s, frame,
                        1.0 / frame_s, cfg->rate_Hz[CAN_MSG_SETPOINT], cfg->rate_Hz[CAN_MSG_SAMPLE],
                        cfg->rate_Hz[CAN_MSG_AMP_STATUS], any_fd ? "" : " or use CAN FD (fd = true)"),
               CAN_PROTO_E_CONFIG;
    }
    return CAN_PROTO_OK;
}

can_msg_kind_t can_protocol_kind(const can_protocol_config_t *cfg, const struct canfd_frame *f)
{
    if (f->can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG))
        return CAN_MSG_UNKNOWN;
    const bool extended = (f->can_id & CAN_EFF_FLAG) != 0, fd = (f->flags & CANFD_FDF) != 0;
    const uint32_t id = f->can_id & (extended ? CAN_EFF_MASK : CAN_SFF_MASK);
    for (int k = 1; k < CAN_MSG_COUNT; k++) {
        const can_message_t *m = &cfg->msg[k];
        if (m->present && m->id == id && m->extended == extended && m->fd == fd)
            return (can_msg_kind_t)k;
    }
    return CAN_MSG_UNKNOWN;
}

/* Bit i of a field (0 = its LSB) sits at DBC position p(i): Intel from the start bit
 * up; Motorola from the start bit (the MSB) down its byte, then on at bit 7 of the
 * next byte. Position p is bit p % 8 of byte p / 8. One bit at a time: at most 64
 * steps a field, a few fields a frame, and plainly the DBC's numbering. */
static int next_position(const can_signal_t *s, int p)
{
    return !s->big_endian ? p + 1 : p % 8 == 0 ? p + 15 : p - 1;
}

static void put_raw(uint8_t *data, const can_signal_t *s, uint64_t raw)
{
    int p = s->start;
    for (int n = 0; n < s->length; n++, p = next_position(s, p)) {
        const int i = s->big_endian ? s->length - 1 - n : n;
        const uint8_t bit = (uint8_t)(1u << (p % 8));
        if ((raw >> i) & 1u)
            data[p / 8] |= bit;
        else
            data[p / 8] &= (uint8_t)~bit;
    }
}

static uint64_t get_raw(const uint8_t *data, const can_signal_t *s)
{
    uint64_t raw = 0;
    int p = s->start;
    for (int n = 0; n < s->length; n++, p = next_position(s, p)) {
        const int i = s->big_endian ? s->length - 1 - n : n;
        if (data[p / 8] & (1u << (p % 8)))
            raw |= (uint64_t)1 << i;
    }
    return raw;
}

static double raw_lo(const can_signal_t *s) { return s->is_signed ? -ldexp(1.0, s->length - 1) : 0.0; }
static double raw_hi(const can_signal_t *s)
{
    return s->is_signed ? ldexp(1.0, s->length - 1) - 1.0 : ldexp(1.0, s->length) - 1.0;
}

/* value -> raw integer of the field; E_RANGE when not finite or outside the raw range
 * or the DBC's [min|max] (which a board's firmware may enforce). */
static int value_to_raw(const can_signal_t *s, double value, uint64_t *raw)
{
    if (!isfinite(value))
        return CAN_PROTO_E_RANGE;
    const double r = nearbyint((value - s->offset) / s->scale);
    if (!(r >= raw_lo(s) && r <= raw_hi(s)))
        return CAN_PROTO_E_RANGE;
    const double tol = 1e-9 * fabs(s->scale) + 1e-12 * fabs(value);
    if ((isfinite(s->min) && value < s->min - tol) || (isfinite(s->max) && value > s->max + tol))
        return CAN_PROTO_E_RANGE;
    *raw = r < 0.0 ? (uint64_t)(int64_t)r : (uint64_t)r;
    return CAN_PROTO_OK;
}

bool can_signal_fits(const can_signal_t *s, double value)
{
    uint64_t raw;
    return s->length > 0 && value_to_raw(s, value, &raw) == CAN_PROTO_OK;
}

static double raw_to_value(const can_signal_t *s, uint64_t raw)
{
    double r = (double)raw;
    if (s->is_signed && ((raw >> (s->length - 1)) & 1u))   /* sign-extend */
        r = (double)(int64_t)(s->length < 64 ? raw | ~(((uint64_t)1 << s->length) - 1) : raw);
    return r * s->scale + s->offset;
}

static uint64_t field_raw(const struct canfd_frame *f, const can_signal_t *s)
{
    return s->length ? get_raw(f->data, s) : 0;
}

static void frame_init(const can_protocol_config_t *cfg, can_msg_kind_t kind, struct canfd_frame *f)
{
    const can_message_t *m = &cfg->msg[kind];
    memset(f, 0, sizeof *f);
    f->can_id = can_protocol_wire_id(cfg, kind);
    f->len = m->len;
    if (m->fd)
        f->flags = (uint8_t)(CANFD_FDF | (cfg->data_bitrate_bps > cfg->bitrate_bps ? CANFD_BRS : 0));
    if (m->mux.length)
        put_raw(f->data, &m->mux, m->mux_value);
}

/* One message: field 0 a value (V or m, range-checked) or, without value, raw like the
 * others; counters wrap at their width. Unmapped fields stay 0. */
static int pack(const can_protocol_config_t *cfg, can_msg_kind_t kind, const double *value, uint64_t raw0,
                uint64_t counter, uint64_t flags, struct canfd_frame *f)
{
    const can_message_t *m = &cfg->msg[kind];
    if (!m->present)
        return CAN_PROTO_E_CONFIG;
    if (value && m->field[CAN_FIELD_VALUE].length && value_to_raw(&m->field[CAN_FIELD_VALUE], *value, &raw0) != 0)
        return CAN_PROTO_E_RANGE;
    frame_init(cfg, kind, f);
    const uint64_t fields[CAN_FIELDS] = {raw0, counter, flags};
    for (int i = 0; i < CAN_FIELDS; i++)
        if (m->field[i].length)
            put_raw(f->data, &m->field[i], fields[i]);
    return CAN_PROTO_OK;
}

static int expect(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_msg_kind_t kind)
{
    const can_message_t *m = &cfg->msg[kind];
    if (can_protocol_kind(cfg, f) != kind || f->len != m->len)
        return CAN_PROTO_E_FRAME;
    return m->mux.length && get_raw(f->data, &m->mux) != m->mux_value ? CAN_PROTO_E_FRAME : CAN_PROTO_OK;
}

int can_pack_setpoint(const can_protocol_config_t *cfg, const can_setpoint_t *m, struct canfd_frame *f)
{
    return pack(cfg, CAN_MSG_SETPOINT, &m->voltage_V, 0, m->counter, m->enable ? 1 : 0, f);
}

int can_pack_sample(const can_protocol_config_t *cfg, const can_sample_t *m, struct canfd_frame *f)
{
    return pack(cfg, CAN_MSG_SAMPLE, &m->displacement_m, 0, m->counter, m->status, f);
}

int can_pack_amp_status(const can_protocol_config_t *cfg, const can_amp_status_t *m, struct canfd_frame *f)
{
    return pack(cfg, CAN_MSG_AMP_STATUS, &m->output_V, 0, m->counter, m->faults, f);
}

int can_pack_heartbeat(const can_protocol_config_t *cfg, can_msg_kind_t which, const can_heartbeat_t *m,
                       struct canfd_frame *f)
{
    if (which != CAN_MSG_AMP_HEARTBEAT && which != CAN_MSG_SENSOR_HEARTBEAT)
        return CAN_PROTO_E_FRAME;
    return pack(cfg, which, NULL, m->state, m->counter, m->uptime_s, f);
}

int can_unpack_setpoint(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_setpoint_t *m)
{
    if (expect(cfg, f, CAN_MSG_SETPOINT) != 0)
        return CAN_PROTO_E_FRAME;
    const can_signal_t *s = cfg->msg[CAN_MSG_SETPOINT].field;
    m->voltage_V = raw_to_value(&s[CAN_FIELD_VALUE], field_raw(f, &s[CAN_FIELD_VALUE]));
    m->counter = (uint32_t)field_raw(f, &s[CAN_FIELD_COUNTER]);
    /* No Enable signal: the board is enabled whenever it gets setpoints. */
    m->enable = s[CAN_FIELD_FLAGS].length == 0 || (field_raw(f, &s[CAN_FIELD_FLAGS]) & 1) != 0;
    return CAN_PROTO_OK;
}

int can_unpack_sample(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_sample_t *m)
{
    if (expect(cfg, f, CAN_MSG_SAMPLE) != 0)
        return CAN_PROTO_E_FRAME;
    const can_signal_t *s = cfg->msg[CAN_MSG_SAMPLE].field;
    m->displacement_m = raw_to_value(&s[CAN_FIELD_VALUE], field_raw(f, &s[CAN_FIELD_VALUE]));
    m->counter = (uint32_t)field_raw(f, &s[CAN_FIELD_COUNTER]);
    m->status = (uint8_t)field_raw(f, &s[CAN_FIELD_FLAGS]);
    return CAN_PROTO_OK;
}

int can_unpack_amp_status(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_amp_status_t *m)
{
    if (expect(cfg, f, CAN_MSG_AMP_STATUS) != 0)
        return CAN_PROTO_E_FRAME;
    const can_signal_t *s = cfg->msg[CAN_MSG_AMP_STATUS].field;
    m->output_V = s[CAN_FIELD_VALUE].length ? raw_to_value(&s[CAN_FIELD_VALUE], field_raw(f, &s[CAN_FIELD_VALUE]))
                                            : (double)NAN;
    m->counter = (uint32_t)field_raw(f, &s[CAN_FIELD_COUNTER]);
    m->faults = (uint8_t)field_raw(f, &s[CAN_FIELD_FLAGS]);
    return CAN_PROTO_OK;
}

int can_unpack_heartbeat(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_heartbeat_t *m)
{
    const can_msg_kind_t kind = can_protocol_kind(cfg, f);
    if ((kind != CAN_MSG_AMP_HEARTBEAT && kind != CAN_MSG_SENSOR_HEARTBEAT) || expect(cfg, f, kind) != 0)
        return CAN_PROTO_E_FRAME;
    const can_signal_t *s = cfg->msg[kind].field;
    m->state = (uint8_t)field_raw(f, &s[0]);
    m->counter = (uint32_t)field_raw(f, &s[1]);
    m->uptime_s = (uint16_t)field_raw(f, &s[2]);
    return CAN_PROTO_OK;
}

static void print_signal(FILE *out, const char *role, const can_signal_t *s)
{
    if (s->length == 0)
        return;
    fprintf(out, "  %-8s %-32s %3u|%-2u %-8s %-8s scale %.10g offset %.10g", role, s->name, s->start, s->length,
            s->big_endian ? "Motorola" : "Intel", s->is_signed ? "signed" : "unsigned", s->scale, s->offset);
    if (isfinite(s->min) || isfinite(s->max))
        fprintf(out, " [%.10g|%.10g]", s->min, s->max);
    fprintf(out, "%s%s\n", s->where[0] ? "  from " : "", s->where);
}

void can_protocol_print_layout(const can_protocol_config_t *cfg, const char *source, FILE *out)
{
    static const char *const roles[CAN_MSG_COUNT][CAN_FIELDS] = {
        [CAN_MSG_SETPOINT] = {"voltage", "counter", "enable"}, [CAN_MSG_SAMPLE] = {"position", "counter", "status"},
        [CAN_MSG_AMP_STATUS] = {"output", "counter", "faults"},
        [CAN_MSG_AMP_HEARTBEAT] = {"state", "counter", "uptime"},
        [CAN_MSG_SENSOR_HEARTBEAT] = {"state", "counter", "uptime"}};
    fprintf(out, "frames (%s), bus load %.1f %% of %.0f bit/s:\n",
            source ? source : cfg->mapped ? "DBC mapping" : "built-in layout, config/can/pea.dbc",
            100.0 * can_protocol_bus_load(cfg),
            cfg->bitrate_bps);
    for (int k = 1; k < CAN_MSG_COUNT; k++) {
        const can_message_t *m = &cfg->msg[k];
        if (!m->present) {
            fprintf(out, "%-16s (none)\n", msg_name[k]);
            continue;
        }
        fprintf(out, "%-16s %s 0x%X%s %s %d bytes at %g Hz (%.1f us worst case)\n", msg_name[k], m->name, m->id,
                m->extended ? " (29-bit)" : "", m->fd ? "CAN FD" : "classic", m->len, cfg->rate_Hz[k],
                1e6 * can_message_frame_time_s(cfg, (can_msg_kind_t)k));
        if (m->mux.length)
            fprintf(out, "  mux      %-32s %3u|%-2u %-8s page %llu\n", m->mux.name, m->mux.start, m->mux.length,
                    m->mux.big_endian ? "Motorola" : "Intel", (unsigned long long)m->mux_value);
        for (int i = 0; i < CAN_FIELDS; i++)
            print_signal(out, roles[k][i], &m->field[i]);
    }
}

int can_protocol_write_dbc(const can_protocol_config_t *cfg, FILE *out)
{
    if (cfg->mapped)
        return CAN_PROTO_E_CONFIG;
    const double v = cfg->voltage_scale_V, x = cfg->displacement_scale_m;
    unsigned dbc_id[CAN_MSG_COUNT];
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        dbc_id[k] = cfg->id[k] | (cfg->extended_ids ? 0x80000000u : 0u); /* DBC marks 29-bit IDs by bit 31 */
    int n = fprintf(out,
        "VERSION \"pea-hil 1\"\n\n"
        "NS_ :\n\n"
        "BS_:\n\n"
        "BU_: BRIDGE AMPLIFIER SENSOR\n\n"
        "BO_ %u SETPOINT: 8 BRIDGE\n"
        " SG_ Voltage : 0|24@1- (%.10g,0) [%.10g|%.10g] \"V\" AMPLIFIER\n"
        " SG_ Counter : 24|8@1+ (1,0) [0|255] \"\" AMPLIFIER\n"
        " SG_ Enable : 32|1@1+ (1,0) [0|1] \"\" AMPLIFIER\n\n"
        "BO_ %u SAMPLE: 8 SENSOR\n"
        " SG_ Displacement : 0|32@1- (%.10g,0) [%.10g|%.10g] \"m\" BRIDGE\n"
        " SG_ Counter : 32|16@1+ (1,0) [0|65535] \"\" BRIDGE\n"
        " SG_ Status : 48|8@1+ (1,0) [0|255] \"\" BRIDGE\n\n"
        "BO_ %u AMP_STATUS: 8 AMPLIFIER\n"
        " SG_ OutputVoltage : 0|24@1- (%.10g,0) [%.10g|%.10g] \"V\" BRIDGE\n"
        " SG_ Counter : 24|8@1+ (1,0) [0|255] \"\" BRIDGE\n"
        " SG_ Faults : 32|8@1+ (1,0) [0|255] \"\" BRIDGE\n\n",
        dbc_id[CAN_MSG_SETPOINT], v, v * CAN_SIGNED24_MIN, v * CAN_SIGNED24_MAX,
        dbc_id[CAN_MSG_SAMPLE], x, x * INT32_MIN, x * INT32_MAX,
        dbc_id[CAN_MSG_AMP_STATUS], v, v * CAN_SIGNED24_MIN, v * CAN_SIGNED24_MAX);
    if (n < 0)
        return CAN_PROTO_E_CONFIG;
    static const char *const board[CAN_MSG_COUNT] = {[CAN_MSG_AMP_HEARTBEAT] = "AMPLIFIER",
                                                      [CAN_MSG_SENSOR_HEARTBEAT] = "SENSOR"};
    for (int k = CAN_MSG_AMP_HEARTBEAT; k <= CAN_MSG_SENSOR_HEARTBEAT; k++)
        fprintf(out,
                "BO_ %u %s: 8 %s\n"
                " SG_ State : 0|8@1+ (1,0) [0|255] \"\" BRIDGE\n"
                " SG_ Counter : 8|8@1+ (1,0) [0|255] \"\" BRIDGE\n"
                " SG_ Uptime : 16|16@1+ (1,0) [0|65535] \"s\" BRIDGE\n\n",
                dbc_id[k], msg_name[k], board[k]);
    fprintf(out,
            "CM_ BO_ %u \"Amplifier voltage setpoint; Counter +1 per frame; Enable 0: safe output\";\n"
            "CM_ BO_ %u \"Displacement sample; Counter +1 per sample; Status 1 saturated, 2 late\";\n"
            "CM_ BO_ %u \"Amplifier output; Faults 1 over-temperature, 2 over-current, 4 setpoint timeout, 8 disabled\";\n"
            "CM_ BO_ %u \"Amplifier board heartbeat; State 0 starting, 1 ready, 2 running, 3 stopping, 4 fault\";\n"
            "CM_ BO_ %u \"Sensor board heartbeat; State as AMP_HEARTBEAT\";\n"
            "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n"
            "BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\n",
            dbc_id[CAN_MSG_SETPOINT], dbc_id[CAN_MSG_SAMPLE], dbc_id[CAN_MSG_AMP_STATUS],
            dbc_id[CAN_MSG_AMP_HEARTBEAT], dbc_id[CAN_MSG_SENSOR_HEARTBEAT]);
    if (cfg->fd) {
        /* Vector's CAN FD attributes, which cantools (is_fd), CANdb++ and SavvyCAN read:
         * VFrameFormat 14 StandardCAN_FD / 15 ExtendedCAN_FD, CANFD_BRS, the bus type
         * and both bit rates. */
        fprintf(out,
                "BA_DEF_  \"BusType\" STRING ;\n"
                "BA_DEF_  \"Baudrate\" INT 0 1000000;\n"
                "BA_DEF_  \"BaudrateCANFD\" INT 0 16000000;\n"
                "BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\","
                "\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\","
                "\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n"
                "BA_DEF_ BO_ \"CANFD_BRS\" ENUM \"0\",\"1\";\n"
                "BA_DEF_DEF_ \"BusType\" \"CAN FD\";\n"
                "BA_DEF_DEF_ \"Baudrate\" 1000000;\n"
                "BA_DEF_DEF_ \"BaudrateCANFD\" 5000000;\n"
                "BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n"
                "BA_DEF_DEF_ \"CANFD_BRS\" \"1\";\n"
                "BA_ \"BusType\" \"CAN FD\";\n"
                "BA_ \"Baudrate\" %ld;\n"
                "BA_ \"BaudrateCANFD\" %ld;\n",
                lround(cfg->bitrate_bps), lround(cfg->data_bitrate_bps));
    }
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        fprintf(out, "BA_ \"GenMsgCycleTime\" BO_ %u %ld;\n", dbc_id[k], lround(1000.0 / cfg->rate_Hz[k]));
    if (cfg->fd)
        for (int k = 1; k < CAN_MSG_COUNT; k++)
            fprintf(out, "BA_ \"VFrameFormat\" BO_ %u %d;\nBA_ \"CANFD_BRS\" BO_ %u %d;\n", dbc_id[k],
                    cfg->extended_ids ? 15 : 14, dbc_id[k], cfg->data_bitrate_bps > cfg->bitrate_bps ? 1 : 0);
    return fprintf(out, "VAL_ %u Enable 0 \"safe\" 1 \"enabled\" ;\n", dbc_id[CAN_MSG_SETPOINT]) < 0
               ? CAN_PROTO_E_CONFIG : CAN_PROTO_OK;
}
