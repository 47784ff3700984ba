/* can_protocol: the frames between daq_bridge and the amplifier and sensor boards,
 * packed and unpacked from a table of signals (can_message_t, can_signal_t: start
 * bit, length, byte order, sign, scale, offset, multiplexer) made once at start.
 * The table is either built in (can_protocol_builtin_layout: our layout, from the
 * [can] IDs and scales; config/can/pea.dbc describes it, can_protocol_write_dbc()
 * writes it) or resolved from any DBC by daq_bridge/dbc_map.py ([dbc] section,
 * dbc_map.h), pea.dbc being one such mapping (config/can/pea_mapped.ini). The tests
 * check the committed DBC and cantools' decoding against this code.
 *
 * The built-in layout: classic CAN, 8 data bytes, Intel (little-endian) signals:
 *
 *   SETPOINT   bridge -> amplifier   Voltage   0|24 signed  x voltage_scale_V   [V]
 *                                    Counter  24|8  rolling, +1 per frame
 *                                    Enable   32|1  0: the amplifier drives its safe output
 *   SAMPLE     sensor -> bridge      Displacement 0|32 signed x displacement_scale_m [m]
 *                                    Counter  32|16 sample counter, +1 per sample
 *                                    Status   48|8  1 saturated, 2 late (overrun)
 *   AMP_STATUS amplifier -> bridge   OutputVoltage 0|24 signed x voltage_scale_V [V]
 *                                    Counter  24|8
 *                                    Faults   32|8  1 over-temperature, 2 over-current,
 *                                                   4 setpoint timeout, 8 disabled
 *   HEARTBEAT  each board            State 0|8 (pea heartbeat states), Counter 8|8,
 *                                    Uptime 16|16 [s]
 *
 * CAN FD ([can] fd = true): the same signals at the same bits, in CAN FD frames
 * (FDF set; BRS when data_bitrate_bps > bitrate_bps) of 8 data bytes. A board's
 * sample or setpoint must go out the moment it exists, so batching several per frame
 * would only add latency; what FD buys the loop is the short data phase: an 8-byte
 * frame takes 56 us at 1/5 Mbit/s against 135 us on classic CAN, so a 5 kHz loop
 * that classic CAN refuses (136 % load) fits (57 %).
 *
 * One frame type for both: struct canfd_frame in the kernel's dual use (linux/can.h),
 * len up to 64, flags & CANFD_FDF marking a CAN FD frame (without it, a classic frame
 * of len <= 8; SocketCAN sends and receives both through it, can_socket.h). One
 * can_pack_* / can_unpack_* per message serves classic CAN and CAN FD alike.
 *
 * IDs, scales, rates and the bit rates are configuration (real boards differ).
 * Pure functions over a value-type config: no allocation, no I/O.
 * Return codes: 0 ok, negative can_protocol_error_t. */
#ifndef PEA_CAN_PROTOCOL_H
#define PEA_CAN_PROTOCOL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include <linux/can.h>

typedef enum {
    CAN_PROTO_OK = 0,
    CAN_PROTO_E_RANGE = -1,    /* value not finite or outside the signal's raw range */
    CAN_PROTO_E_FRAME = -2,    /* wrong ID, DLC, or an RTR/error frame */
    CAN_PROTO_E_CONFIG = -3,
} can_protocol_error_t;

typedef enum {
    CAN_MSG_UNKNOWN = 0, CAN_MSG_SETPOINT, CAN_MSG_SAMPLE, CAN_MSG_AMP_STATUS,
    CAN_MSG_AMP_HEARTBEAT, CAN_MSG_SENSOR_HEARTBEAT, CAN_MSG_COUNT
} can_msg_kind_t;

/* Sample status bits (SAMPLE.Status) and amplifier faults (AMP_STATUS.Faults). */
enum { CAN_SAMPLE_SATURATED = 1, CAN_SAMPLE_LATE = 2 };
enum { CAN_AMP_OVERTEMP = 1, CAN_AMP_OVERCURRENT = 2, CAN_AMP_SETPOINT_TIMEOUT = 4,
       CAN_AMP_DISABLED = 8 };

#define CAN_SIGNED24_MAX 8388607
#define CAN_SIGNED24_MIN (-8388608)

/* A message's fields (can_message_t.field), by kind: setpoint 0 voltage, 1 counter,
 * 2 enable; sample 0 displacement, 1 counter, 2 status; amplifier status 0 output
 * voltage, 1 counter, 2 faults; heartbeats 0 state, 1 counter, 2 uptime. */
enum { CAN_FIELD_VALUE = 0, CAN_FIELD_COUNTER = 1, CAN_FIELD_FLAGS = 2, CAN_FIELDS = 3 };
enum { CAN_NAME_MAX = 64, CAN_WHERE_MAX = 200 };

typedef struct {
    uint16_t start;                  /* DBC start bit: Intel the LSB, Motorola the MSB (DBC numbering) */
    uint8_t length;                  /* bits, 1-64; 0: not mapped (packed as 0, unpacked as 0) */
    bool big_endian;                 /* Motorola byte order */
    bool is_signed;
    double scale, offset;            /* value = raw * scale + offset, in V, m, or counts */
    double min, max;                 /* the DBC's [min|max] in those units; NaN: none */
    char name[CAN_NAME_MAX];         /* MESSAGE.SIGNAL */
    char where[CAN_WHERE_MAX];       /* the INI file:line that mapped it; "" built in */
} can_signal_t;

typedef struct {
    bool present;                    /* false: the bus has no such message (not sent, not expected) */
    uint32_t id;
    bool extended;                   /* 29-bit ID */
    bool fd;                         /* CAN FD frame (FDF; BRS when data_bitrate_bps > bitrate_bps) */
    uint8_t len;                     /* data bytes (a CAN FD length when fd) */
    can_signal_t mux;                /* multiplexer; length 0: not multiplexed */
    uint64_t mux_value;              /* the page the mapped signals are in */
    can_signal_t field[CAN_FIELDS];
    char name[CAN_NAME_MAX];
    char where[CAN_WHERE_MAX];       /* the DBC file:line of the message; "" built in */
} can_message_t;

typedef struct {
    uint32_t id[CAN_MSG_COUNT];      /* indexed by can_msg_kind_t; [0] unused */
    bool extended_ids;               /* 29-bit IDs (flag CAN_EFF_FLAG on the wire) */
    double voltage_scale_V;          /* V per LSB of Voltage and OutputVoltage */
    double displacement_scale_m;     /* m per LSB of Displacement */
    double rate_Hz[CAN_MSG_COUNT];   /* frames per second of each message, for the bus load */
    double bitrate_bps;              /* nominal (arbitration) bit rate of the bus */
    bool fd;                         /* CAN FD frames (FDF) instead of classic ones */
    double data_bitrate_bps;         /* fd: data-phase bit rate (>= bitrate_bps; > : BRS) */
    double max_bus_load;             /* [-] refuse configurations above this fraction */
    /* Frames on the bus outside msg[] that the load counts (CANopen's SYNC and
     * heartbeats, canopen_master.h): frames per second and worst-case bits per second. */
    double other_frames_per_s, other_bits_per_s;
    /* The frames: what pack and unpack use. id, extended_ids, fd and the scales above
     * only feed the built-in layout; a DBC mapping (mapped) sets msg[] itself. */
    bool mapped;
    can_message_t msg[CAN_MSG_COUNT];
} can_protocol_config_t;

/* Counters are raw and wrap at 2^length of their field (can_protocol_counter_modulus). */
typedef struct { double voltage_V; uint32_t counter; bool enable; } can_setpoint_t;
typedef struct { double displacement_m; uint32_t counter; uint8_t status; } can_sample_t;
typedef struct { double output_V; uint32_t counter; uint8_t faults; } can_amp_status_t;
typedef struct { uint8_t state; uint32_t counter; uint16_t uptime_s; } can_heartbeat_t;

/* Defaults (config/can/bridge.ini): IDs 0x100 setpoint, 0x110 sample, 0x120 amplifier
 * status, 0x701/0x702 heartbeats (CANopen's 0x700 + node id convention), 20 uV and
 * 1 nm per LSB, 1 kHz loop, 100 Hz amplifier status, 1 Hz heartbeats, 1 Mbit/s,
 * limit 60 % bus load; classic CAN (fd false, data_bitrate_bps 5 Mbit/s for when it is set). */
void can_protocol_config_default(can_protocol_config_t *cfg);
/* msg[] from id, extended_ids, fd and the scales (our layout, pea.dbc); for a
 * configuration that is not mapped, after changing those. */
void can_protocol_builtin_layout(can_protocol_config_t *cfg);
/* 2^length of a message's counter field, 0 when it has none (then every frame is
 * the next one). */
uint64_t can_protocol_counter_modulus(const can_protocol_config_t *cfg, can_msg_kind_t kind);
/* The same as a mask for 32-bit arithmetic (modulus - 1; 0 without a counter). */
uint32_t can_protocol_counter_mask(const can_protocol_config_t *cfg, can_msg_kind_t kind);
/* A message's ID as on the wire (CAN_EFF_FLAG set for a 29-bit one), and whether any
 * message is CAN FD (the socket must take FD frames). */
uint32_t can_protocol_wire_id(const can_protocol_config_t *cfg, can_msg_kind_t kind);
bool can_protocol_uses_fd(const can_protocol_config_t *cfg);
/* Worst-case time on the wire of one frame of that message, in s. */
double can_message_frame_time_s(const can_protocol_config_t *cfg, can_msg_kind_t kind);
/* Whether value (V, m) fits the field: its raw range and the DBC's [min|max]. */
bool can_signal_fits(const can_signal_t *s, double value);
/* The resolved table, one line a message and a signal (daq_bridge --print-config),
 * headed by where it comes from: source, or NULL for "DBC mapping" / the built-in layout. */
void can_protocol_print_layout(const can_protocol_config_t *cfg, const char *source, FILE *out);

/* 0 when usable; else CAN_PROTO_E_CONFIG with one line in why: IDs in range and
 * distinct, lengths and signals within their frames, scales and rates positive, and
 * the worst-case bus load within the limit. Not mapped: checks the built-in layout of
 * the [can] fields as they are now (so do bridge_create and emulator_create). */
int can_protocol_config_check(const can_protocol_config_t *cfg, char *why, size_t why_bytes);

/* Worst-case bits on the wire of a classic data frame with dlc bytes, including bit
 * stuffing and the 3-bit interframe space: Davis, Burns, Bril, Lukkien, "Controller
 * Area Network (CAN) schedulability analysis: refuted, revisited and revised",
 * Real-Time Systems 35 (2007), eq. (1): C = (g + 8 s + 13 + floor((g + 8 s - 1) / 4)) bits,
 * g = 34 (11-bit ID) or 54 (29-bit ID). 8 bytes, 11-bit: 135 bits -> 7,407 frames/s at 1 Mbit/s. */
int can_frame_worst_case_bits(int dlc, bool extended_id);
/* Worst-case bits of a CAN FD frame with len data bytes (0-8, 12, 16, 20, 24, 32, 48
 * or 64), split into the arbitration phase (nominal rate: SOF to BRS, its worst-case
 * stuff bits, ACK, EOF and the 3-bit interframe space) and the data phase (data rate:
 * ESI, DLC, data and their stuff bits, stuff count, CRC with its fixed stuff bits,
 * CRC delimiter); ISO 11898-1:2015 frame format, stuffing bounded as in Davis et al.
 * eq. (1). 8 bytes, 11-bit ID: 33 + 115 bits -> 56 us at 1/5 Mbit/s. -1 for a len
 * that is not a CAN FD length. */
int can_fd_frame_worst_case_bits(int len, bool extended_id, int *nominal_bits, int *data_bits);
/* Worst-case time on the wire of the setpoint frame, in s. */
double can_protocol_frame_time_s(const can_protocol_config_t *cfg);
/* Worst-case fraction of the bus the configured rates occupy (every present message
 * at its rate, each frame with its own length, ID width and kind, plus other_bits_per_s). */
double can_protocol_bus_load(const can_protocol_config_t *cfg);

/* Which message a received frame is (CAN_MSG_UNKNOWN for other IDs, RTR, error frames,
 * and frames of the other kind: a classic frame where the message is FD, an FD frame
 * where it is not). Unpack also checks the length and the multiplexer page. */
can_msg_kind_t can_protocol_kind(const can_protocol_config_t *cfg, const struct canfd_frame *f);

int can_pack_setpoint(const can_protocol_config_t *cfg, const can_setpoint_t *m, struct canfd_frame *f);
int can_pack_sample(const can_protocol_config_t *cfg, const can_sample_t *m, struct canfd_frame *f);
int can_pack_amp_status(const can_protocol_config_t *cfg, const can_amp_status_t *m, struct canfd_frame *f);
int can_pack_heartbeat(const can_protocol_config_t *cfg, can_msg_kind_t which, const can_heartbeat_t *m,
                       struct canfd_frame *f);
int can_unpack_setpoint(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_setpoint_t *m);
int can_unpack_sample(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_sample_t *m);
int can_unpack_amp_status(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_amp_status_t *m);
int can_unpack_heartbeat(const can_protocol_config_t *cfg, const struct canfd_frame *f, can_heartbeat_t *m);

/* Writes the DBC of this configuration (config/can/pea.dbc is the default's);
 * CAN_PROTO_E_CONFIG for a mapped one (its DBC is the user's). */
int can_protocol_write_dbc(const can_protocol_config_t *cfg, FILE *out);

#endif
