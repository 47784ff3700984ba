/* can_protocol: byte layouts computed by hand, round trips, classification, and the
 * bus-load arithmetic against Davis et al. 2007 eq. (1) worked by hand. */
#include "pea_test.h"

#include <string.h>

#include "can_protocol.h"
#include "dbc_map.h"

static can_protocol_config_t cfg;

static int setup(void **state)
{
    (void)state;
    can_protocol_config_default(&cfg);
    return 0;
}

static void setpoint_bytes_by_hand(void **state)
{
    (void)state;
    /* 75.5 V / 20 uV = 3 775 000 = 0x399A18, little-endian 18 9A 39; counter 3; enable 1. */
    can_setpoint_t m = {.voltage_V = 75.5, .counter = 3, .enable = true};
    struct canfd_frame f;
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), 0);
    const uint8_t want[8] = {0x18, 0x9A, 0x39, 0x03, 0x01, 0, 0, 0};
    assert_int_equal(f.can_id, 0x100);
    assert_int_equal(f.len, 8);
    assert_memory_equal(f.data, want, 8);
    /* -1 V = -50 000 = 0xFF3CB0 in 24-bit two's complement. */
    m.voltage_V = -1.0;
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), 0);
    const uint8_t neg[3] = {0xB0, 0x3C, 0xFF};
    assert_memory_equal(f.data, neg, 3);
    can_setpoint_t back;
    assert_int_equal(can_unpack_setpoint(&cfg, &f, &back), 0);
    assert_near(back.voltage_V, -1.0, 1e-12);
}

static void sample_bytes_by_hand(void **state)
{
    (void)state;
    /* 0.123456789 m / 1 nm = 123 456 789 = 0x075BCD15; counter 1234 = 0x04D2. */
    const uint8_t data[8] = {0x15, 0xCD, 0x5B, 0x07, 0xD2, 0x04, 0x02, 0};
    struct canfd_frame f = {.can_id = 0x110, .len = 8};
    memcpy(f.data, data, 8);
    can_sample_t s;
    assert_int_equal(can_protocol_kind(&cfg, &f), CAN_MSG_SAMPLE);
    assert_int_equal(can_unpack_sample(&cfg, &f, &s), 0);
    assert_near(s.displacement_m, 0.123456789, 1e-15);
    assert_int_equal(s.counter, 1234);
    assert_int_equal(s.status, CAN_SAMPLE_LATE);
    struct canfd_frame g;
    assert_int_equal(can_pack_sample(&cfg, &s, &g), 0);
    assert_memory_equal(g.data, data, 8);
}

static void refuses_bad_values_and_frames(void **state)
{
    (void)state;
    struct canfd_frame f;
    can_setpoint_t m = {.voltage_V = NAN};
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), CAN_PROTO_E_RANGE);
    m.voltage_V = INFINITY;
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), CAN_PROTO_E_RANGE);
    m.voltage_V = 167.8; /* above 2^23 - 1 LSB = 167.77214 V */
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), CAN_PROTO_E_RANGE);
    m.voltage_V = 167.77214;
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), 0);
    /* Wrong DLC, RTR, error frames and 29-bit IDs are not ours. */
    f.len = 7;
    can_setpoint_t out;
    assert_int_equal(can_unpack_setpoint(&cfg, &f, &out), CAN_PROTO_E_FRAME);
    f.len = 8;
    f.can_id = 0x100 | CAN_RTR_FLAG;
    assert_int_equal(can_protocol_kind(&cfg, &f), CAN_MSG_UNKNOWN);
    f.can_id = 0x100 | CAN_EFF_FLAG;
    assert_int_equal(can_protocol_kind(&cfg, &f), CAN_MSG_UNKNOWN);
    f.can_id = CAN_ERR_FLAG | 0x40;
    assert_int_equal(can_protocol_kind(&cfg, &f), CAN_MSG_UNKNOWN);
}

static void worst_case_bits_by_hand(void **state)
{
    (void)state;
    /* g = 34: 34 + 64 + 13 + floor(97 / 4) = 135; g = 54: 54 + 64 + 13 + floor(117 / 4) = 160;
     * dlc 0: 34 + 0 + 13 + floor(33 / 4) = 55. */
    assert_int_equal(can_frame_worst_case_bits(8, false), 135);
    assert_int_equal(can_frame_worst_case_bits(8, true), 160);
    assert_int_equal(can_frame_worst_case_bits(0, false), 55);
    /* 1 Mbit/s / 135 bits = 7407 frames/s, docs/architecture.md's ~7,400. */
    assert_int_equal((int)(1e6 / can_frame_worst_case_bits(8, false)), 7407);
}

static void bus_load_check(void **state)
{
    (void)state;
    /* Defaults: (1000 + 1000 + 100 + 1 + 1) frames/s x 135 bits / 1e6 = 0.28404. */
    assert_near(can_protocol_bus_load(&cfg), 2102.0 * 135.0 / 1e6, 1e-12);
    char why[512];
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), 0);
    /* 3000 + 3000 + 100 + 2 = 6102 frames/s: 0.82377 > 0.6, refused with the numbers. */
    cfg.rate_Hz[CAN_MSG_SETPOINT] = cfg.rate_Hz[CAN_MSG_SAMPLE] = 3000.0;
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), CAN_PROTO_E_CONFIG);
    assert_non_null(strstr(why, "bus load 82.4 % exceeds max_bus_load 60.0 %"));
    assert_non_null(strstr(why, "7407 frames/s fit"));
    /* Raising the limit to 0.9 accepts it; 29-bit IDs (160 bits) make it 0.976: refused. */
    cfg.max_bus_load = 0.9;
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), 0);
    cfg.extended_ids = true;
    can_protocol_builtin_layout(&cfg);
    assert_near(can_protocol_bus_load(&cfg), 6102.0 * 160.0 / 1e6, 1e-12);
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), CAN_PROTO_E_CONFIG);
}

static void fd_worst_case_by_hand(void **state)
{
    (void)state;
    /* 8 bytes, 11-bit ID. Nominal: SOF + ID 11 + RRS + IDE + FDF + res + BRS = 17, stuff
     * floor(16 / 4) = 4, ACK 2 + EOF 7 + IFS 3 = 12: 33. Data: ESI + DLC 4 + 64 = 69,
     * stuff ceil(69 / 4) = 18, stuff count 4 + CRC-17 = 21 with 6 fixed stuff bits,
     * CRC delimiter 1: 69 + 18 + 21 + 6 + 1 = 115. */
    int nominal = 0, data = 0;
    assert_int_equal(can_fd_frame_worst_case_bits(8, false, &nominal, &data), 148);
    assert_int_equal(nominal, 33);
    assert_int_equal(data, 115);
    /* 29-bit: 36 + floor(35 / 4) = 8 + 12 = 56 nominal. 64 bytes: 5 + 512 = 517, stuff
     * 130, CRC-21: 25 + 7 fixed stuff bits, delimiter: 517 + 130 + 25 + 7 + 1 = 680. */
    assert_int_equal(can_fd_frame_worst_case_bits(64, true, &nominal, &data), 56 + 680);
    assert_int_equal(nominal, 56);
    assert_int_equal(can_fd_frame_worst_case_bits(9, false, NULL, NULL), -1); /* no such FD length */
    /* 1 Mbit/s arbitration, 5 Mbit/s data: 33 us + 23 us = 56 us per frame. */
    cfg.fd = true;
    can_protocol_builtin_layout(&cfg);
    assert_near(can_protocol_frame_time_s(&cfg), 33e-6 + 115.0 / 5e6, 1e-15);
    /* 5 kHz setpoints and samples + 100 + 2: 10102 x 56 us = 56.6 % (classic: 136 %). */
    cfg.rate_Hz[CAN_MSG_SETPOINT] = cfg.rate_Hz[CAN_MSG_SAMPLE] = 5000.0;
    assert_near(can_protocol_bus_load(&cfg), 10102.0 * 56e-6, 1e-12);
    char why[512];
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), 0);
    cfg.fd = false;
    can_protocol_builtin_layout(&cfg);
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), CAN_PROTO_E_CONFIG);
    assert_non_null(strstr(why, "or use CAN FD"));
    /* Without a faster data phase FD is longer than classic: 148 > 135 bits. */
    cfg.fd = true;
    can_protocol_builtin_layout(&cfg);
    cfg.data_bitrate_bps = 1e6;
    assert_near(can_protocol_frame_time_s(&cfg), 148e-6, 1e-15);
    cfg.data_bitrate_bps = 0.5e6; /* slower than arbitration: refused */
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), CAN_PROTO_E_CONFIG);
    assert_non_null(strstr(why, "data_bitrate_bps"));
}

static void fd_frames(void **state)
{
    (void)state;
    cfg.fd = true;
    can_protocol_builtin_layout(&cfg);
    /* The same bytes as classic (setpoint_bytes_by_hand), in an FD frame with BRS. */
    can_setpoint_t m = {.voltage_V = 75.5, .counter = 3, .enable = true};
    struct canfd_frame f;
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), 0);
    const uint8_t want[8] = {0x18, 0x9A, 0x39, 0x03, 0x01, 0, 0, 0};
    assert_int_equal(f.can_id, 0x100);
    assert_int_equal(f.len, 8);
    assert_int_equal(f.flags, CANFD_FDF | CANFD_BRS);
    assert_memory_equal(f.data, want, 8);
    can_setpoint_t back;
    assert_int_equal(can_unpack_setpoint(&cfg, &f, &back), 0);
    assert_near(back.voltage_V, 75.5, 1e-12);
    /* A classic frame is not an FD configuration's message, and the other way round. */
    f.flags = 0;
    assert_int_equal(can_protocol_kind(&cfg, &f), CAN_MSG_UNKNOWN);
    assert_int_equal(can_unpack_setpoint(&cfg, &f, &back), CAN_PROTO_E_FRAME);
    f.flags = CANFD_FDF;   /* BRS or not is the bus's business: still ours */
    assert_int_equal(can_protocol_kind(&cfg, &f), CAN_MSG_SETPOINT);
    cfg.fd = false;
    can_protocol_builtin_layout(&cfg);
    assert_int_equal(can_protocol_kind(&cfg, &f), CAN_MSG_UNKNOWN);
    /* One pack for both: the configuration decides the frame kind. */
    struct canfd_frame c;
    assert_int_equal(can_pack_setpoint(&cfg, &m, &c), 0);
    assert_int_equal(c.flags, 0);
    assert_memory_equal(c.data, want, 8);
}

static void ids_checked(void **state)
{
    (void)state;
    char why[256];
    cfg.id[CAN_MSG_SAMPLE] = cfg.id[CAN_MSG_SETPOINT];
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), CAN_PROTO_E_CONFIG);
    assert_non_null(strstr(why, "share id 0x100"));
    can_protocol_config_default(&cfg);
    cfg.id[CAN_MSG_SAMPLE] = 0x800; /* 12 bits */
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), CAN_PROTO_E_CONFIG);
    cfg.extended_ids = true;
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), 0);
}

/* A DBC mapping's table (dbc_map.py's output for tests/daq_bridge/dbc/motorola_12bit.ini
 * and fd_mux_29bit.ini, as the resolver printed it): Motorola fields, a 12-bit DAC at
 * 1/15 V/V, 4-bit counters, an offset; 29-bit CAN FD frames with multiplexer pages.
 * Bytes worked by hand (and what cantools encodes and decodes for them). */
static void mapped_layouts_by_hand(void **state)
{
    (void)state;
    static const char motorola[] =
        "message setpoint 1280 0 0 4 0 AO_CMD 0 0 0 0 - m.dbc:9\n"
        "message sample 1296 0 0 6 0 AI_DATA 0 0 0 0 - m.dbc:14\n"
        "field setpoint 0 7 12 1 0 0.03663003663001768 0.0 0.0 149.999999999925 AO_CMD.AO1 m.ini:6\n"
        "field setpoint 1 11 4 1 0 1.0 0.0 nan nan AO_CMD.Alive m.ini:8\n"
        "field setpoint 2 23 1 1 0 1.0 0.0 nan nan AO_CMD.OutputEnable m.ini:9\n"
        "field sample 0 7 16 1 0 1e-08 -9.999999999999999e-05 -9.999999999999999e-05 0.00055535 AI_DATA.Position m.ini:10\n"
        "field sample 1 23 4 1 0 1.0 0.0 nan nan AI_DATA.Counter m.ini:12\n"
        "field sample 2 19 4 1 0 1.0 0.0 nan nan AI_DATA.Flags m.ini:13\n";
    double cycle_ms[CAN_MSG_COUNT];
    char why[256];
    assert_int_equal(dbc_map_parse(motorola, &cfg, cycle_ms, why, sizeof why), 0);
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), 0);
    /* 60 V / (10 V / 4095 x 15) = raw 1638 = 0x666: MSB first from bit 7: 66, then 6 in
     * byte 1's high nibble; Alive 5 in its low nibble; Enable at bit 23: 0x80. */
    can_setpoint_t m = {.voltage_V = 60.0, .counter = 5 + 16, .enable = true};
    struct canfd_frame f;
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), 0);
    const uint8_t want[4] = {0x66, 0x65, 0x80, 0x00};
    assert_int_equal(f.can_id, 0x500);
    assert_int_equal(f.len, 4);
    assert_int_equal(f.flags, 0);
    assert_memory_equal(f.data, want, 4);
    m.voltage_V = 150.2;   /* beyond the DBC's 10 V (and the 12 bits): refused */
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), CAN_PROTO_E_RANGE);
    /* AB CD 53: Position 0xABCD = 43981 x 0.01 um - 100 um = 339.81 um, Counter 5, Flags 3. */
    struct canfd_frame g = {.can_id = 0x510, .len = 6, .data = {0xAB, 0xCD, 0x53, 0x00, 0xAA, 0x55}};
    can_sample_t s;
    assert_int_equal(can_unpack_sample(&cfg, &g, &s), 0);
    assert_near(s.displacement_m, 339.81e-6, 1e-15);
    assert_int_equal(s.counter, 5);
    assert_int_equal(s.status, 3);
    assert_int_equal(can_protocol_counter_modulus(&cfg, CAN_MSG_SAMPLE), 16);
    g.len = 8;   /* not the DBC's length */
    assert_int_equal(can_unpack_sample(&cfg, &g, &s), CAN_PROTO_E_FRAME);

    static const char fd_mux[] =
        "message setpoint 419368960 1 1 8 0 AO_CMD 0 8 0 1 Channel x.dbc:9\n"
        "message sample 419373056 1 1 16 0 AI_DATA 0 8 0 3 Channel x.dbc:15\n"
        "field setpoint 0 8 16 0 1 0.01 0.0 -327.68 327.67 AO_CMD.AO x.ini:6\n"
        "field sample 0 8 24 0 1 5e-10 0.0 -0.004194304 0.0041943035 AI_DATA.Pos x.ini:8\n"
        "field sample 1 32 16 0 0 1.0 0.0 nan nan AI_DATA.Cnt x.ini:10\n"
        "field sample 2 48 8 0 0 1.0 0.0 nan nan AI_DATA.Stat x.ini:11\n";
    assert_int_equal(dbc_map_parse(fd_mux, &cfg, cycle_ms, why, sizeof why), 0);
    assert_int_equal(can_protocol_config_check(&cfg, why, sizeof why), 0);
    /* -12.34 V = raw -1234 = 0xFB2E little-endian at byte 1, page 1 in byte 0; 29-bit, FD, BRS. */
    m = (can_setpoint_t){.voltage_V = -12.34, .enable = true};
    assert_int_equal(can_pack_setpoint(&cfg, &m, &f), 0);
    assert_int_equal(f.can_id, 0x18FF1000u | CAN_EFF_FLAG);
    assert_int_equal(f.flags, CANFD_FDF | CANFD_BRS);
    assert_int_equal(f.len, 8);
    const uint8_t want_fd[3] = {0x01, 0x2E, 0xFB};
    assert_memory_equal(f.data, want_fd, 3);
    /* Page 3: Pos 0xF02010 = -1040368 x 0.5 nm = -520184 nm, Cnt 0x1234, Stat 2; the
     * same bytes in page 4 are another channel, not a sample. */
    struct canfd_frame h = {.can_id = 0x18FF2000u | CAN_EFF_FLAG, .len = 16, .flags = CANFD_FDF,
                            .data = {3, 0x10, 0x20, 0xF0, 0x34, 0x12, 0x02}};
    assert_int_equal(can_unpack_sample(&cfg, &h, &s), 0);
    assert_near(s.displacement_m, -520184e-9, 1e-15);
    assert_int_equal(s.counter, 0x1234);
    assert_int_equal(s.status, 2);
    h.data[0] = 4;
    assert_int_equal(can_unpack_sample(&cfg, &h, &s), CAN_PROTO_E_FRAME);
    h.data[0] = 3;
    h.flags = 0;   /* a classic frame of that ID: not the DBC's FD message */
    assert_int_equal(can_protocol_kind(&cfg, &h), CAN_MSG_UNKNOWN);
    /* No amplifier status or heartbeats mapped: none packed, none in the bus load
     * (1000 + 1000 frames/s of 8- and 16-byte 29-bit FD frames). */
    can_heartbeat_t hb = {0};
    assert_int_equal(can_pack_heartbeat(&cfg, CAN_MSG_AMP_HEARTBEAT, &hb, &f), CAN_PROTO_E_CONFIG);
    assert_near(can_protocol_bus_load(&cfg),
                1000.0 * can_message_frame_time_s(&cfg, CAN_MSG_SETPOINT) +
                1000.0 * can_message_frame_time_s(&cfg, CAN_MSG_SAMPLE), 1e-12);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(setpoint_bytes_by_hand, setup),
        cmocka_unit_test_setup(mapped_layouts_by_hand, setup),
        cmocka_unit_test_setup(sample_bytes_by_hand, setup),
        cmocka_unit_test_setup(refuses_bad_values_and_frames, setup),
        cmocka_unit_test_setup(worst_case_bits_by_hand, setup),
        cmocka_unit_test_setup(bus_load_check, setup),
        cmocka_unit_test_setup(ids_checked, setup),
        cmocka_unit_test_setup(fd_worst_case_by_hand, setup),
        cmocka_unit_test_setup(fd_frames, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
