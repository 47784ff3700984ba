/* board_emulator's CiA 401 node (canopen.h) and its plant coupling (canopen_emulator.h),
 * black box through frames, with an injected clock. The expected bytes are written out
 * from CiA 301 (SDO 7.2.4.3, NMT 7.2.8.3, EMCY 7.2.7.3), not taken from the code. */
#include "pea_test.h"

#include <math.h>
#include <string.h>

#include "canopen.h"
#include "canopen_emulator.h"

enum { NODE = 5 };

static struct canfd_frame make(uint32_t id, int len, const uint8_t *data)
{
    struct canfd_frame f;
    memset(&f, 0, sizeof f);
    f.can_id = id;
    f.len = (uint8_t)len;
    if (len)
        memcpy(f.data, data, (size_t)len);
    return f;
}

static canopen_node_t *booted(struct canfd_frame *out)
{
    const canopen_node_config_t cfg = {.node_id = NODE};
    canopen_node_t *n = canopen_node_create(&cfg, NULL, 0);
    assert_non_null(n);
    assert_int_equal(canopen_node_boot(n, 0, out), 1);
    return n;
}

/* One SDO request; returns the 8 answer bytes' first, the rest in ans. */
static int sdo(canopen_node_t *n, const uint8_t req[8], uint8_t ans[8])
{
    struct canfd_frame out[CANOPEN_NODE_MAX_OUT];
    unsigned ev;
    const struct canfd_frame f = make(0x600 + NODE, 8, req);
    const int k = canopen_node_on_frame(n, &f, 0, out, &ev);
    if (k == 1) {
        assert_int_equal(out[0].can_id, 0x580 + NODE);
        assert_int_equal(out[0].len, 8);
        memcpy(ans, out[0].data, 8);
    }
    return k;
}

static uint32_t abort_code(const uint8_t a[8])
{
    assert_int_equal(a[0], 0x80);
    return (uint32_t)a[4] | (uint32_t)a[5] << 8 | (uint32_t)a[6] << 16 | (uint32_t)a[7] << 24;
}

static void test_boot_and_sdo_upload(void **state)
{
    (void)state;
    struct canfd_frame out[2];
    canopen_node_t *n = booted(out);
    assert_int_equal(out[0].can_id, 0x700 + NODE);       /* boot-up: 0x700 + id, one byte 0 */
    assert_int_equal(out[0].len, 1);
    assert_int_equal(out[0].data[0], 0x00);
    assert_int_equal(canopen_node_state(n), CANOPEN_PRE_OPERATIONAL);
    uint8_t a[8];
    /* Upload 0x1000:00 -> 0x43 (expedited, size indicated, 4 bytes) 00 10 00 91 01 0C 00 */
    assert_int_equal(sdo(n, (const uint8_t[8]){0x40, 0x00, 0x10, 0x00}, a), 1);
    assert_memory_equal(a, ((const uint8_t[8]){0x43, 0x00, 0x10, 0x00, 0x91, 0x01, 0x0C, 0x00}), 8);
    /* 0x1017 (u16): 0x4B, 1000 ms = E8 03; 0x1001 (u8): 0x4F */
    assert_int_equal(sdo(n, (const uint8_t[8]){0x40, 0x17, 0x10, 0x00}, a), 1);
    assert_memory_equal(a, ((const uint8_t[8]){0x4B, 0x17, 0x10, 0x00, 0xE8, 0x03, 0, 0}), 8);
    /* 0x1400:01 is $NODEID+0x200 */
    assert_int_equal(sdo(n, (const uint8_t[8]){0x40, 0x00, 0x14, 0x01}, a), 1);
    assert_memory_equal(a, ((const uint8_t[8]){0x43, 0x00, 0x14, 0x01, 0x05, 0x02, 0, 0}), 8);
    canopen_node_destroy(n);
}

static void test_sdo_aborts(void **state)
{
    (void)state;
    struct canfd_frame out[2];
    canopen_node_t *n = booted(out);
    uint8_t a[8];
    sdo(n, (const uint8_t[8]){0x40, 0x00, 0x20, 0x00}, a);                       /* no 0x2000 */
    assert_int_equal(abort_code(a), 0x06020000);
    assert_memory_equal(&a[1], ((const uint8_t[3]){0x00, 0x20, 0x00}), 3);         /* echoes index, sub */
    sdo(n, (const uint8_t[8]){0x40, 0x18, 0x10, 0x07}, a);                       /* no 0x1018:07 */
    assert_int_equal(abort_code(a), 0x06090011);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x10, 0x00, 1, 2, 3, 4}, a);           /* 0x1000 is ro */
    assert_int_equal(abort_code(a), 0x06010002);
    sdo(n, (const uint8_t[8]){0x23, 0x17, 0x10, 0x00, 100, 0, 0, 0}, a);         /* 4 bytes into u16 */
    assert_int_equal(abort_code(a), 0x06070012);
    sdo(n, (const uint8_t[8]){0x2F, 0x17, 0x10, 0x00, 100}, a);                  /* 1 byte into u16 */
    assert_int_equal(abort_code(a), 0x06070013);
    sdo(n, (const uint8_t[8]){0x2F, 0x43, 0x64, 0x01, 2}, a);                    /* 0x6443:01 HighLimit 1 */
    assert_int_equal(abort_code(a), 0x06090031);
    sdo(n, (const uint8_t[8]){0x21, 0x17, 0x10, 0x00, 4, 0, 0, 0}, a);           /* segmented download */
    assert_int_equal(abort_code(a), 0x06010000);
    sdo(n, (const uint8_t[8]){0x60, 0x17, 0x10, 0x00}, a);                       /* upload segment: ccs 3 */
    assert_int_equal(abort_code(a), 0x05040001);
    /* TPDO COB-ID: 29-bit refused; a valid PDO's ID changes only through invalid. */
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x18, 0x01, 0x85, 0x01, 0x00, 0x20}, a);
    assert_int_equal(abort_code(a), 0x06090030);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x18, 0x01, 0x85, 0x02, 0x00, 0x00}, a);
    assert_int_equal(abort_code(a), 0x06090030);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x18, 0x01, 0x85, 0x01, 0x00, 0x80}, a); /* invalidate */
    assert_int_equal(a[0], 0x60);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x18, 0x01, 0x05, 0x06, 0x00, 0x00}, a); /* 0x605: SDO range */
    assert_int_equal(abort_code(a), 0x06090030);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x18, 0x01, 0x85, 0x02, 0x00, 0x00}, a); /* 0x285: fine */
    assert_int_equal(a[0], 0x60);
    const canopen_node_stats_t *st = canopen_node_stats(n);
    assert_int_equal(st->sdo_aborts, 11);
    canopen_node_destroy(n);
}

/* CiA 301 7.5.2.36: a mapping changes only with the PDO invalid and sub 0 at 0. */
static void test_mapping(void **state)
{
    (void)state;
    struct canfd_frame out[2];
    canopen_node_t *n = booted(out);
    uint8_t a[8];
    sdo(n, (const uint8_t[8]){0x2F, 0x00, 0x1A, 0x00, 0}, a);                    /* TPDO still valid */
    assert_int_equal(abort_code(a), 0x08000022);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x18, 0x01, 0x85, 0x01, 0x00, 0x80}, a); /* invalidate */
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x1A, 0x01, 0x10, 0x01, 0x01, 0x64}, a); /* sub 0 still 1 */
    assert_int_equal(abort_code(a), 0x08000022);
    sdo(n, (const uint8_t[8]){0x2F, 0x00, 0x1A, 0x00, 0}, a);
    assert_int_equal(a[0], 0x60);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x1A, 0x01, 0x10, 0x01, 0x11, 0x64}, a); /* AO 0x6411 in a TPDO */
    assert_int_equal(abort_code(a), 0x06040041);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x1A, 0x01, 0x10, 0x01, 0x00, 0x10}, a); /* 0x1000: not mappable */
    assert_int_equal(abort_code(a), 0x06040041);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x1A, 0x01, 0x08, 0x00, 0x01, 0x10}, a); /* 0x1001 u8: mappable */
    assert_int_equal(a[0], 0x60);
    sdo(n, (const uint8_t[8]){0x2F, 0x00, 0x1A, 0x00, 2}, a);                    /* no entry 2 */
    assert_int_equal(abort_code(a), 0x06040042);
    sdo(n, (const uint8_t[8]){0x2F, 0x00, 0x1A, 0x00, 1}, a);
    assert_int_equal(a[0], 0x60);
    sdo(n, (const uint8_t[8]){0x23, 0x00, 0x18, 0x01, 0x85, 0x01, 0x00, 0x00}, a); /* valid again */
    /* Honoured: the TPDO now carries 0x1001, one byte. */
    unsigned ev;
    const struct canfd_frame start = make(0x000, 2, (const uint8_t[]){0x01, NODE});
    canopen_node_on_frame(n, &start, 0, out, &ev);
    canopen_node_error(n, 0x5000, 0x80, true, out);
    assert_int_equal(canopen_node_tpdo(n, out), 1);
    assert_int_equal(out[0].len, 1);
    assert_int_equal(out[0].data[0], 0x81);
    canopen_node_destroy(n);
}

static void send(canopen_node_t *n, uint32_t id, int len, const uint8_t *data, unsigned *ev, int64_t now_us,
                 struct canfd_frame out[2], int expect_frames)
{
    const struct canfd_frame f = make(id, len, data);
    assert_int_equal(canopen_node_on_frame(n, &f, now_us, out, ev), expect_frames);
}

static void test_nmt_heartbeat_pdo(void **state)
{
    (void)state;
    struct canfd_frame out[2];
    canopen_node_t *n = booted(out);
    unsigned ev;
    int64_t next_us;
    /* Heartbeat at 0x1017 = 1000 ms after boot, state 0x7F. */
    assert_int_equal(canopen_node_poll(n, 999999, out, &next_us), 0);
    assert_int_equal(next_us, 1000000);
    assert_int_equal(canopen_node_poll(n, 1000000, out, &next_us), 1);
    assert_int_equal(out[0].data[0], 0x7F);
    /* RPDO in pre-operational: ignored. */
    send(n, 0x205, 2, (const uint8_t[]){0x34, 0x12}, &ev, 0, out, 0);
    assert_int_equal(ev, 0);
    /* NMT start for all nodes (node 0), then SYNC: the TPDO 0x185 with 0x6401:01. */
    send(n, 0x000, 2, (const uint8_t[]){0x01, 0x00}, &ev, 0, out, 0);
    assert_int_equal(ev, CANOPEN_EV_START);
    assert_int_equal(canopen_node_state(n), CANOPEN_OPERATIONAL);
    assert_int_equal(canopen_node_set(n, 0x6401, 1, 0xFFFE), 0);                 /* -2 */
    send(n, 0x080, 0, NULL, &ev, 0, out, 0);
    assert_int_equal(ev, CANOPEN_EV_SYNC);
    assert_int_equal(canopen_node_tpdo(n, out), 1);
    assert_int_equal(out[0].can_id, 0x185);
    assert_int_equal(out[0].len, 2);
    assert_memory_equal(out[0].data, ((const uint8_t[]){0xFE, 0xFF}), 2);
    /* Two RPDOs before a SYNC: the newer is applied, and only at apply_rpdo. */
    send(n, 0x205, 2, (const uint8_t[]){0x34, 0x12}, &ev, 0, out, 0);
    assert_int_equal(ev, CANOPEN_EV_RPDO);
    send(n, 0x205, 2, (const uint8_t[]){0x78, 0x56}, &ev, 0, out, 0);
    uint32_t raw = 1;
    canopen_node_get(n, 0x6411, 1, &raw);
    assert_int_equal(raw, 0);
    assert_true(canopen_node_apply_rpdo(n));
    canopen_node_get(n, 0x6411, 1, &raw);
    assert_int_equal(raw, 0x5678);
    assert_false(canopen_node_apply_rpdo(n));
    send(n, 0x205, 1, (const uint8_t[]){0x01}, &ev, 0, out, 0);                    /* shorter than mapped */
    assert_int_equal(ev, 0);
    assert_int_equal(canopen_node_stats(n)->rpdos_overwritten, 1);
    /* Another node's NMT is not ours; stop is; no SDO answer and no TPDO in STOPPED. */
    send(n, 0x000, 2, (const uint8_t[]){0x02, 0x06}, &ev, 0, out, 0);
    assert_int_equal(canopen_node_state(n), CANOPEN_OPERATIONAL);
    send(n, 0x000, 2, (const uint8_t[]){0x02, NODE}, &ev, 0, out, 0);
    assert_int_equal(canopen_node_state(n), CANOPEN_STOPPED);
    send(n, 0x605, 8, (const uint8_t[8]){0x40, 0x00, 0x10, 0x00}, &ev, 0, out, 0);
    send(n, 0x080, 0, NULL, &ev, 0, out, 0);
    assert_int_equal(ev, CANOPEN_EV_SYNC);
    assert_int_equal(canopen_node_tpdo(n, out), 0);
    assert_int_equal(canopen_node_poll(n, 2000000, out, NULL), 1);
    assert_int_equal(out[0].data[0], 0x04);
    /* EMCY suppressed in STOPPED; reset node: boot-up again, values back to defaults. */
    assert_int_equal(canopen_node_error(n, 0x1234, 0x80, true, out), 0);
    assert_int_equal(canopen_node_stats(n)->emcys_suppressed, 1);
    send(n, 0x000, 2, (const uint8_t[]){0x81, NODE}, &ev, 0, out, 1);
    assert_int_equal(ev, CANOPEN_EV_RESET);
    assert_int_equal(out[0].can_id, 0x705);
    assert_int_equal(out[0].data[0], 0x00);
    canopen_node_get(n, 0x6411, 1, &raw);
    assert_int_equal(raw, 0);
    assert_false(canopen_node_error_active(n, 0x1234));
    canopen_node_destroy(n);
}

static void test_emcy(void **state)
{
    (void)state;
    struct canfd_frame out[2];
    canopen_node_t *n = booted(out);
    /* EMCY 0x085: code LE, 0x1001 (generic bit 0 added), 5 zero bytes. */
    assert_int_equal(canopen_node_error(n, 0x8250, 0x10, true, out), 1);
    assert_int_equal(out[0].can_id, 0x085);
    assert_int_equal(out[0].len, 8);
    assert_memory_equal(out[0].data, ((const uint8_t[8]){0x50, 0x82, 0x11, 0, 0, 0, 0, 0}), 8);
    assert_int_equal(canopen_node_error(n, 0x8250, 0x10, true, out), 0);        /* already active */
    assert_int_equal(canopen_node_error(n, 0x3300, 0x04, true, out), 1);
    assert_int_equal(out[0].data[2], 0x15);
    uint32_t reg = 0;
    canopen_node_get(n, 0x1001, 0, &reg);
    assert_int_equal(reg, 0x15);
    /* One clears: error reset with the register that remains; then the last. */
    assert_int_equal(canopen_node_error(n, 0x8250, 0x10, false, out), 1);
    assert_memory_equal(out[0].data, ((const uint8_t[8]){0x00, 0x00, 0x05, 0, 0, 0, 0, 0}), 8);
    assert_int_equal(canopen_node_error(n, 0x3300, 0x04, false, out), 1);
    assert_memory_equal(out[0].data, ((const uint8_t[8]){0x00, 0x00, 0x00, 0, 0, 0, 0, 0}), 8);
    canopen_node_destroy(n);
}

/* The emulator with an ideal amplifier and no hysteresis, so the sensor reads the
 * stack's static answer: the watchdog's ramp is checked on the amplifier input. */
static canopen_emulator_t *emulator(double watchdog_s, struct canfd_frame *out)
{
    canopen_emulator_config_t cfg = {.ao_node = NODE, .ai_node = NODE, .ao_channel = 1, .ai_channel = 1,
                                     .setpoint_gain = 200.0, .sample_gain_m = 1e-8,
                                     .watchdog_timeout_s = watchdog_s, .watchdog_ramp_V_per_s = 1000.0};
    plant_config_default(&cfg.plant);
    cfg.plant.sample_period_s = 1e-3;
    canopen_emulator_t *e = canopen_emulator_create(&cfg, NULL, 0);
    assert_non_null(e);
    assert_int_equal(canopen_emulator_start(e, 0, out), 1);
    return e;
}

static int emu_send(canopen_emulator_t *e, uint32_t id, int len, const uint8_t *d, int64_t now_us,
                    struct canfd_frame *out)
{
    const struct canfd_frame f = make(id, len, d);
    return canopen_emulator_on_frame(e, &f, now_us, out);
}

static void test_emulator_setpoint_and_watchdog(void **state)
{
    (void)state;
    struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT];
    canopen_emulator_t *e = emulator(0.1, out);
    const canopen_emulator_stats_t *st = canopen_emulator_stats(e);
    /* No SYNC, no sample. */
    assert_int_equal(emu_send(e, 0x000, 2, (const uint8_t[]){0x01, 0x00}, 0, out), 0);
    assert_int_equal(st->samples, 0);
    /* 100 V = 20000 counts at gain 200: applied at the SYNC, one TPDO out. */
    emu_send(e, 0x205, 2, (const uint8_t[]){0x20, 0x4E}, 1000, out);
    assert_int_equal(emu_send(e, 0x080, 0, NULL, 2000, out), 1);
    assert_int_equal(out[0].can_id, 0x185);
    assert_near(st->input_V, 100.0, 1e-12);
    assert_int_equal(st->samples, 1);
    /* -1 V is beyond the 0..150 V input range: clamped to 0 V, EMCY 0x3300 before the TPDO. */
    emu_send(e, 0x205, 2, (const uint8_t[]){0x38, 0xFF}, 3000, out);              /* -200 counts */
    assert_int_equal(emu_send(e, 0x080, 0, NULL, 4000, out), 2);
    assert_int_equal(out[0].can_id, 0x085);
    assert_memory_equal(out[0].data, ((const uint8_t[3]){0x00, 0x33, 0x05}), 3);
    assert_near(st->input_V, 0.0, 1e-12);
    /* 50 V: in range, error reset. */
    emu_send(e, 0x205, 2, (const uint8_t[]){0x10, 0x27}, 5000, out);
    assert_int_equal(emu_send(e, 0x080, 0, NULL, 6000, out), 2);
    assert_memory_equal(out[0].data, ((const uint8_t[3]){0x00, 0x00, 0x00}), 3);
    /* RPDO silence of 0.1 s (last at 5 ms): poll at 105 ms is not yet, 105.001 ms trips. */
    int64_t next_us = 0;
    assert_int_equal(canopen_emulator_poll(e, 105000, out, &next_us), 0);
    assert_int_equal(next_us, 105001);
    assert_int_equal(canopen_emulator_poll(e, 105001, out, &next_us), 1);
    assert_memory_equal(out[0].data, ((const uint8_t[3]){0x50, 0x82, 0x11}), 3);
    /* The ramp runs on wall time from the trip at 50 V: 20 ms later 30 V, after 50 ms 0 V. */
    emu_send(e, 0x080, 0, NULL, 125001, out);
    assert_near(st->input_V, 30.0, 1e-9);
    emu_send(e, 0x205, 2, (const uint8_t[]){0x10, 0x27}, 130000, out);             /* ignored: latched */
    emu_send(e, 0x080, 0, NULL, 200000, out);
    assert_near(st->input_V, 0.0, 1e-12);
    /* NMT start: error reset, the next RPDO counts again. */
    assert_int_equal(emu_send(e, 0x000, 2, (const uint8_t[]){0x01, NODE}, 210000, out), 1);
    assert_memory_equal(out[0].data, ((const uint8_t[3]){0x00, 0x00, 0x00}), 3);
    emu_send(e, 0x205, 2, (const uint8_t[]){0x10, 0x27}, 211000, out);
    emu_send(e, 0x080, 0, NULL, 212000, out);
    assert_near(st->input_V, 50.0, 1e-12);
    assert_int_equal(st->watchdog_trips, 1);
    canopen_emulator_destroy(e);
}

static void test_emulator_config_and_two_modules(void **state)
{
    (void)state;
    canopen_emulator_config_t cfg = {.ao_node = 2, .ai_node = 3, .ao_channel = 2, .ai_channel = 1,
                                     .setpoint_gain = 1.0, .sample_gain_m = 1e-8};
    plant_config_default(&cfg.plant);
    char why[300];
    assert_null(canopen_emulator_create(&cfg, why, sizeof why));   /* 0x6411 has no sub 2 */
    assert_string_equal(why, "[canopen] ao_channel 2, ai_channel 1: must be sub-indices of 0x6411 / 0x6401 in "
                             "config/canopen/pea_cia401.eds");
    cfg.ao_channel = 1;
    cfg.ai_node = 128;
    assert_null(canopen_emulator_create(&cfg, why, sizeof why));
    assert_string_equal(why, "[canopen] ao_node 2, ai_node 128: a node id is 1-127");
    cfg.ai_node = 3;
    canopen_emulator_t *e = canopen_emulator_create(&cfg, NULL, 0);
    assert_non_null(e);
    struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT];
    assert_int_equal(canopen_emulator_start(e, 0, out), 2);    /* two modules, two boot-ups */
    assert_int_equal(out[0].can_id, 0x702);
    assert_int_equal(out[1].can_id, 0x703);
    /* The AO node's output drives the plant, the AI node's input carries the sensor:
     * 100 V on 0x202 moves 0x183's position; node 2's own input reads 0; node 3's
     * output (0x203) goes nowhere. */
    emu_send(e, 0x000, 2, (const uint8_t[]){0x01, 0x00}, 0, out);
    emu_send(e, 0x203, 2, (const uint8_t[]){0x64, 0x00}, 500, out);                /* 100 counts, unwired */
    assert_int_equal(emu_send(e, 0x080, 0, NULL, 1000, out), 2);
    assert_near(canopen_emulator_stats(e)->input_V, 0.0, 0.0);
    emu_send(e, 0x202, 2, (const uint8_t[]){0x64, 0x00}, 1500, out);               /* 100 V at gain 1 */
    int16_t pos[2] = {0, 0};
    for (int k = 0; k < 20; k++) {
        assert_int_equal(emu_send(e, 0x080, 0, NULL, 2000 + 1000 * k, out), 2);
        for (int i = 0; i < 2; i++) {
            assert_true(out[i].can_id == 0x182 || out[i].can_id == 0x183);
            pos[out[i].can_id - 0x182] = (int16_t)(out[i].data[0] | out[i].data[1] << 8);
        }
    }
    assert_near(canopen_emulator_stats(e)->input_V, 100.0, 0.0);
    assert_int_equal(pos[0], 0);
    /* 10 nm per count: the AI value is the measured position, rounded (tens of microns). */
    const double measured_m = canopen_emulator_plant_state(e)->measured_m;
    assert_int_equal(pos[1], (int16_t)lround(measured_m / 1e-8));
    assert_true(pos[1] > 1000);
    canopen_emulator_destroy(e);
    canopen_emulator_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boot_and_sdo_upload),
        cmocka_unit_test(test_sdo_aborts),
        cmocka_unit_test(test_mapping),
        cmocka_unit_test(test_nmt_heartbeat_pdo),
        cmocka_unit_test(test_emcy),
        cmocka_unit_test(test_emulator_setpoint_and_watchdog),
        cmocka_unit_test(test_emulator_config_and_two_modules),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
