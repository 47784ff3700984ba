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
    /* 1 nm: the KSG101 strain-gauge reader's resolution (seed 004). */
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

double can_protocol_frame_time_s(const can_protocol_config_t *cfg)
{
    if (!cfg->fd)
        return can_frame_worst_case_bits(8, cfg->extended_ids) / cfg->bitrate_bps;
    int nominal = 0, data = 0;
    can_fd_frame_worst_case_bits(8, cfg->extended_ids, &nominal, &data);
    return nominal / cfg->bitrate_bps + data / cfg->data_bitrate_bps;
}

double can_protocol_bus_load(const can_protocol_config_t *cfg)
{
    double frames_per_s = 0.0;
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        frames_per_s += cfg->rate_Hz[k];
    return frames_per_s * can_protocol_frame_time_s(cfg);
}

int can_protocol_config_check(const can_protocol_config_t *cfg, char *why, size_t why_bytes)
{
    const uint32_t id_max = cfg->extended_ids ? CAN_EFF_MASK : CAN_SFF_MASK;
    for (int k = 1; k < CAN_MSG_COUNT; k++) {
        if (cfg->id[k] > id_max)
            return snprintf(why, why_bytes, "[can] %s id 0x%X does not fit in %d bits",
                            msg_name[k], cfg->id[k], cfg->extended_ids ? 29 : 11), CAN_PROTO_E_CONFIG;
        for (int j = 1; j < k; j++)
            if (cfg->id[j] == cfg->id[k])
                return snprintf(why, why_bytes, "[can] %s and %s share id 0x%X", msg_name[j],
                                msg_name[k], cfg->id[k]), CAN_PROTO_E_CONFIG;
        if (!(cfg->rate_Hz[k] > 0.0) || !isfinite(cfg->rate_Hz[k]))
            return snprintf(why, why_bytes, "[can] rate of %s must be > 0 Hz", msg_name[k]),
                   CAN_PROTO_E_CONFIG;
    }
    if (!(cfg->voltage_scale_V > 0.0) || !(cfg->displacement_scale_m > 0.0) ||
        !isfinite(cfg->voltage_scale_V) || !isfinite(cfg->displacement_scale_m))
        return snprintf(why, why_bytes, "[can] voltage_scale_V and displacement_scale_m must be > 0"),
               CAN_PROTO_E_CONFIG;
    if (!(cfg->bitrate_bps > 0.0) || !isfinite(cfg->bitrate_bps) || !(cfg->max_bus_load > 0.0) ||
        cfg->max_bus_load > 1.0)
        return snprintf(why, why_bytes, "[can] bitrate_bps must be > 0 and max_bus_load in (0, 1]"),
               CAN_PROTO_E_CONFIG;
    if (cfg->fd && (!isfinite(cfg->data_bitrate_bps) || !(cfg->data_bitrate_bps >= cfg->bitrate_bps)))
        return snprintf(why, why_bytes, "[can] fd: data_bitrate_bps (%g) must be >= bitrate_bps (%g)",
                        cfg->data_bitrate_bps, cfg->bitrate_bps), CAN_PROTO_E_CONFIG;
    const double load = can_protocol_bus_load(cfg);
    if (load > cfg->max_bus_load) {
        const double frame_s = can_protocol_frame_time_s(cfg);
        double frames_per_s = 0.0;
        for (int k = 1; k < CAN_MSG_COUNT; k++)
            frames_per_s += cfg->rate_Hz[k];
        char frame[96];
        if (cfg->fd)
            snprintf(frame, sizeof frame, "8-byte %s CAN FD frames at %.0f/%.0f bit/s",
                     cfg->extended_ids ? "29-bit" : "11-bit", cfg->bitrate_bps, cfg->data_bitrate_bps);
        else
            snprintf(frame, sizeof frame, "%d worst-case bits (8-byte %s frames) on %.0f bit/s",
                     can_frame_worst_case_bits(8, cfg->extended_ids), cfg->extended_ids ? "29-bit" : "11-bit",
                     cfg->bitrate_bps);
        return snprintf(why, why_bytes,
                        "[can] bus load %.1f %% exceeds max_bus_load %.1f %%: %.0f frames/s of %.1f us "
                        "worst case (%s), where at most %.0f frames/s fit; lower the rates (setpoint %g Hz, "
                        "sample %g Hz, amplifier status %g Hz), raise the bit rates%s",
                        100.0 * load, 100.0 * cfg->max_bus_load, frames_per_s, 1e6 * frame_s, frame,
                        1.0 / frame_s, cfg->rate_Hz[CAN_MSG_SETPOINT], cfg->rate_Hz[CAN_MSG_SAMPLE],
                        cfg->rate_Hz[CAN_MSG_AMP_STATUS], cfg->fd ? "" : " or use CAN FD (fd = true)"),
               CAN_PROTO_E_CONFIG;
    }
    return CAN_PROTO_OK;
}

static canid_t wire_id(const can_protocol_config_t *cfg, can_msg_kind_t kind)
{
    return cfg->extended_ids ? (cfg->id[kind] | CAN_EFF_FLAG) : cfg->id[kind];
}

can_msg_kind_t can_protocol_kind(const can_protocol_config_t *cfg, const struct canfd_frame *f)
{
    if (f->can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG))
        return CAN_MSG_UNKNOWN;
    if (((f->can_id & CAN_EFF_FLAG) != 0) != cfg->extended_ids)
        return CAN_MSG_UNKNOWN;
    if (((f->flags & CANFD_FDF) != 0) != cfg->fd)
        return CAN_MSG_UNKNOWN;
    const uint32_t id = f->can_id & (cfg->extended_ids ? CAN_EFF_MASK : CAN_SFF_MASK);
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        if (cfg->id[k] == id)
            return (can_msg_kind_t)k;
    return CAN_MSG_UNKNOWN;
}

/* Little-endian field access: bit 0 is the least significant bit of data[0]. All
 * fields here start on byte boundaries. */
static void put_le(uint8_t *data, int start_byte, int n_bytes, uint32_t v)
{
    for (int i = 0; i < n_bytes; i++)
        data[start_byte + i] = (uint8_t)(v >> (8 * i));
}

static uint32_t get_le(const uint8_t *data, int start_byte, int n_bytes)
{
    uint32_t v = 0;
    for (int i = 0; i < n_bytes; i++)
        v |= (uint32_t)data[start_byte + i] << (8 * i);
    return v;
}

static int32_t sign_extend(uint32_t v, int bits)
{
    const uint32_t sign = 1u << (bits - 1);
    v &= (bits == 32) ? 0xFFFFFFFFu : ((1u << bits) - 1u);
    return (int32_t)((v ^ sign) - sign);
}

/* Physical value -> raw integer; E_RANGE when not finite or outside [lo, hi]. */
static int to_raw(double value, double scale, int64_t lo, int64_t hi, int32_t *raw)
{
    if (!isfinite(value))
        return CAN_PROTO_E_RANGE;
    const double r = nearbyint(value / scale);
    if (!(r >= (double)lo && r <= (double)hi))
        return CAN_PROTO_E_RANGE;
    *raw = (int32_t)r;
    return CAN_PROTO_OK;
}

static void frame_init(const can_protocol_config_t *cfg, can_msg_kind_t kind, struct canfd_frame *f)
{
    memset(f, 0, sizeof *f);
    f->can_id = wire_id(cfg, kind);
    f->len = 8;
    if (cfg->fd)
        f->flags = (uint8_t)(CANFD_FDF | (cfg->data_bitrate_bps > cfg->bitrate_bps ? CANFD_BRS : 0));
}

int can_pack_setpoint(const can_protocol_config_t *cfg, const can_setpoint_t *m, struct canfd_frame *f)
{
    int32_t raw;
    if (to_raw(m->voltage_V, cfg->voltage_scale_V, CAN_SIGNED24_MIN, CAN_SIGNED24_MAX, &raw) != 0)
        return CAN_PROTO_E_RANGE;
    frame_init(cfg, CAN_MSG_SETPOINT, f);
    put_le(f->data, 0, 3, (uint32_t)raw);
    f->data[3] = m->counter;
    f->data[4] = m->enable ? 1 : 0;
    return CAN_PROTO_OK;
}

int can_pack_sample(const can_protocol_config_t *cfg, const can_sample_t *m, struct canfd_frame *f)
{
    int32_t raw;
    if (to_raw(m->displacement_m, cfg->displacement_scale_m, INT32_MIN, INT32_MAX, &raw) != 0)
        return CAN_PROTO_E_RANGE;
    frame_init(cfg, CAN_MSG_SAMPLE, f);
    put_le(f->data, 0, 4, (uint32_t)raw);
    put_le(f->data, 4, 2, m->counter);
    f->data[6] = m->status;
    return CAN_PROTO_OK;
}

int can_pack_amp_status(const can_protocol_config_t *cfg, const can_amp_status_t *m, struct canfd_frame *f)
{
    int32_t raw;
    if (to_raw(m->output_V, cfg->voltage_scale_V, CAN_SIGNED24_MIN, CAN_SIGNED24_MAX, &raw) != 0)
        return CAN_PROTO_E_RANGE;
    frame_init(cfg, CAN_MSG_AMP_STATUS, f);
    put_le(f->data, 0, 3, (uint32_t)raw);
    f->data[3] = m->counter;
    f->data[4] = m->faults;
    return CAN_PROTO_OK;
}

int can_pack_heartbeat(const can_protocol_config_t *cfg, can_msg_kind_t which, const can_heartbeat_t *m,
                         struct canfd_frame *f)
{
    if (which != CAN_MSG_AMP_HEARTBEAT && which != CAN_MSG_SENSOR_HEARTBEAT)
        return CAN_PROTO_E_FRAME;
    frame_init(cfg, which, f);
    f->data[0] = m->state;
    f->data[1] = m->counter;
    put_le(f->data, 2, 2, m->uptime_s);
    return CAN_PROTO_OK;
}

static int expect(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_msg_kind_t kind)
{
    return (can_protocol_kind(cfg, f) == kind && f->len == 8) ? CAN_PROTO_OK : CAN_PROTO_E_FRAME;
}

int can_unpack_setpoint(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_setpoint_t *m)
{
    if (expect(cfg, f, CAN_MSG_SETPOINT) != 0)
        return CAN_PROTO_E_FRAME;
    m->voltage_V = cfg->voltage_scale_V * sign_extend(get_le(f->data, 0, 3), 24);
    m->counter = f->data[3];
    m->enable = (f->data[4] & 1) != 0;
    return CAN_PROTO_OK;
}

int can_unpack_sample(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_sample_t *m)
{
    if (expect(cfg, f, CAN_MSG_SAMPLE) != 0)
        return CAN_PROTO_E_FRAME;
    m->displacement_m = cfg->displacement_scale_m * sign_extend(get_le(f->data, 0, 4), 32);
    m->counter = (uint16_t)get_le(f->data, 4, 2);
    m->status = f->data[6];
    return CAN_PROTO_OK;
}

int can_unpack_amp_status(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_amp_status_t *m)
{
    if (expect(cfg, f, CAN_MSG_AMP_STATUS) != 0)
        return CAN_PROTO_E_FRAME;
    m->output_V = cfg->voltage_scale_V * sign_extend(get_le(f->data, 0, 3), 24);
    m->counter = f->data[3];
    m->faults = f->data[4];
    return CAN_PROTO_OK;
}

int can_unpack_heartbeat(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_heartbeat_t *m)
{
    const can_msg_kind_t kind = can_protocol_kind(cfg, f);
    if ((kind != CAN_MSG_AMP_HEARTBEAT && kind != CAN_MSG_SENSOR_HEARTBEAT) || f->len != 8)
        return CAN_PROTO_E_FRAME;
    m->state = f->data[0];
    m->counter = f->data[1];
    m->uptime_s = (uint16_t)get_le(f->data, 2, 2);
    return CAN_PROTO_OK;
}

int can_protocol_write_dbc(const can_protocol_config_t *cfg, FILE *out)
{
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
