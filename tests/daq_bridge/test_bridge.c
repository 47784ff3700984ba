/* bridge: the bridge logic on a fake bus and a simulated clock: setpoint frames from
 * commands and ticks, ENOBUFS, sample frames to sensor messages (counter extension),
 * error frames to the CAN state, rx overflow counts. */
#include "pea_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <linux/can/error.h>

#include "fake_bus.h"

static int setup(void **state)
{
    fx_t *x = calloc(1, sizeof *x);
    bridge_config_default(&x->cfg);
    assert_non_null(fake_bridge_start(x));
    *state = x;
    return 0;
}
static int teardown(void **state)
{
    fx_t *x = *state;
    bridge_destroy(x->b);
    free(x);
    return 0;
}

static void sample(fx_t *x, uint16_t counter, double pos_m)
{
    can_sample_t s = {.displacement_m = pos_m, .counter = counter};
    struct canfd_frame f;
    assert_int_equal(can_pack_sample(&x->cfg.can, &s, &f), 0);
    bridge_on_frame(x->b, &f, 1700000000000000 + counter);
}

static can_setpoint_t last_setpoint(fx_t *x)
{
    can_setpoint_t sp;
    assert_true(x->fake.n_sent > 0);
    assert_int_equal(can_unpack_setpoint(&x->cfg.can, &x->fake.sent[x->fake.n_sent - 1], &sp), 0);
    return sp;
}

static void disarmed_ticks_send_safe_frames(void **state)
{
    fx_t *x = *state;
    for (int k = 0; k < 3; k++) {
        x->fake.now_us += 1000;
        bridge_tick(x->b);
    }
    assert_int_equal(x->fake.n_sent, 3);
    can_setpoint_t sp = last_setpoint(x);
    assert_near(sp.voltage_V, 0.0, 0.0);
    assert_false(sp.enable);
    assert_int_equal(sp.counter, 2); /* counters 0, 1, 2 */
}

static void command_to_frame_after_arming(void **state)
{
    fx_t *x = *state;
    x->fake.now_us += 1000;
    sample(x, 0, 1e-6);
    bridge_on_command(x->b, 5.0, true);
    assert_int_equal(bridge_arm(x->b, true), 0);
    x->fake.now_us += 1000;
    sample(x, 1, 1e-6);
    const int before = x->fake.n_sent;
    bridge_on_command(x->b, 5.0, true);
    assert_int_equal(x->fake.n_sent, before + 1); /* sent at once, not at the next tick */
    can_setpoint_t sp = last_setpoint(x);
    assert_near(sp.voltage_V, 5.0, 1e-5);
    assert_true(sp.enable);
    /* A tick right after does not send again; one a period later does. */
    x->fake.now_us += 100;
    bridge_tick(x->b);
    assert_int_equal(x->fake.n_sent, before + 1);
    x->fake.now_us += 1000;
    bridge_tick(x->b);
    assert_int_equal(x->fake.n_sent, before + 2);
    /* NaN never reaches the frame: fault, and the frame carries the ramp. */
    bridge_on_command(x->b, NAN, true);
    assert_int_equal(bridge_supervisor(x->b)->state, SUP_FAULT);
    sp = last_setpoint(x);
    assert_true(isfinite(sp.voltage_V) && sp.voltage_V <= 5.0 + 1e-5);
}

static void enobufs_counted_not_retried(void **state)
{
    fx_t *x = *state;
    x->fake.refuse = 3;
    for (int k = 0; k < 5; k++) {
        x->fake.now_us += 1000;
        bridge_tick(x->b);
    }
    pea_bridge_status_t st;
    bridge_status(x->b, &st);
    assert_int_equal(st.tx_enobufs, 3);
    assert_int_equal(st.tx_frames, 2);
    assert_true(fake_find_event(&x->fake, "tx_queue_full") >= 0);
    /* The lost frames show as Counter gaps: 0-2 refused, so 3 and 4 arrive. */
    assert_int_equal(last_setpoint(x).counter, 4);
}

static void samples_to_sensor_messages(void **state)
{
    fx_t *x = *state;
    sample(x, 65534, 10e-6);
    sample(x, 65535, 11e-6);
    sample(x, 65535, 11e-6); /* repeat: dropped */
    sample(x, 2, 12e-6);     /* wraps: 65535 -> 2 skips 0 and 1 */
    assert_int_equal(x->fake.n_sensor, 3);
    assert_int_equal(x->fake.sensor[0].sample_index, 0);
    assert_int_equal(x->fake.sensor[1].sample_index, 1);
    assert_int_equal(x->fake.sensor[2].sample_index, 4);
    assert_int_equal(bridge_sample_gaps(x->b), 2);
    assert_near(x->fake.sensor[2].t_s, 4 * 1e-3, 1e-15);
    assert_near(x->fake.sensor[2].position_m[0], 12e-6, 1e-15);
    assert_int_equal(x->fake.sensor[0].utime, 1700000000000000 + 65534);
}

static struct canfd_frame err_frame(canid_t classes, uint8_t ctrl, uint8_t tec, uint8_t rec)
{
    struct canfd_frame f = {.can_id = CAN_ERR_FLAG | classes, .len = 8};
    f.data[1] = ctrl;
    f.data[6] = tec;
    f.data[7] = rec;
    return f;
}

static void error_frames_to_can_state(void **state)
{
    fx_t *x = *state;
    pea_bridge_status_t st;
    struct canfd_frame f = err_frame(CAN_ERR_CRTL, CAN_ERR_CRTL_TX_WARNING, 97, 3);
    bridge_on_frame(x->b, &f, 0);
    bridge_status(x->b, &st);
    assert_int_equal(st.can_state, BRIDGE_CAN_WARNING);
    assert_int_equal(st.tx_error_count, 97);
    f = err_frame(CAN_ERR_CRTL, CAN_ERR_CRTL_RX_PASSIVE, 0x88, 0x99);
    bridge_on_frame(x->b, &f, 0);
    bridge_status(x->b, &st);
    assert_int_equal(st.can_state, BRIDGE_CAN_PASSIVE);
    assert_int_equal(st.rx_error_count, 0x99);
    f = err_frame(CAN_ERR_BUSOFF, 0, 0, 0);
    bridge_on_frame(x->b, &f, 0);
    bridge_status(x->b, &st);
    assert_int_equal(st.can_state, BRIDGE_CAN_BUS_OFF);
    assert_int_equal(st.safety_state, SUP_FAULT);
    assert_true(fake_find_event(&x->fake, "bus_off") >= 0);
    assert_int_equal(bridge_arm(x->b, true), BRIDGE_E_IO);  /* not while bus-off */
    f = err_frame(CAN_ERR_RESTARTED, 0, 0, 0);
    bridge_on_frame(x->b, &f, 0);
    bridge_status(x->b, &st);
    assert_int_equal(st.can_state, BRIDGE_CAN_ACTIVE);
    assert_int_equal(st.error_frames, 4);
    assert_int_equal(st.rx_frames, 0);  /* error frames are not data frames */
}

static void rx_overflow_counted(void **state)
{
    fx_t *x = *state;
    bridge_on_rx_overflow(x->b, 0);
    bridge_on_rx_overflow(x->b, 17);
    pea_bridge_status_t st;
    bridge_status(x->b, &st);
    assert_int_equal(st.rx_overflows, 17);
    assert_true(fake_find_event(&x->fake, "rx_overflow") >= 0);
}

/* bridge_drain: a fake socket holding queued sample frames, served in batches as
 * recvmmsg would (up to max, fewer when it runs dry). */
typedef struct {
    fake_t fake;
    bridge_config_t cfg;
    struct canfd_frame queue[512];
    int n_queued, next;
    int calls, fail;
    uint32_t dropped_total;
} sock_t;

static int sock_recv_batch(void *ctx, struct canfd_frame *f, int64_t *rx_utime_us, int max, uint32_t *dropped)
{
    sock_t *k = ctx;
    k->calls++;
    if (k->fail)
        return -1;
    int n = 0;
    for (; n < max && k->next < k->n_queued; n++, k->next++) {
        f[n] = k->queue[k->next];
        rx_utime_us[n] = 1700000000000000 + 1000 * (int64_t)k->next;
    }
    *dropped = k->dropped_total;
    return n;
}
static int64_t sock_now(void *ctx) { return ((sock_t *)ctx)->fake.now_us; }
static int sock_send(void *ctx, const struct canfd_frame *f) { return fake_send(&((sock_t *)ctx)->fake, f); }
static void sock_sensor(void *ctx, pea_sensor_t *m) { fake_sensor(&((sock_t *)ctx)->fake, m); }
static void sock_event(void *ctx, int sev, const char *code, int64_t k_, const char *text)
{
    fake_event(&((sock_t *)ctx)->fake, sev, code, k_, text);
}

static void queue_samples(sock_t *k, int n, int gap_at, uint16_t gap)
{
    assert_true(k->n_queued + n <= (int)(sizeof k->queue / sizeof k->queue[0]));
    for (int i = 0; i < n; i++) {
        can_sample_t smp = {.displacement_m = 1e-9 * i, .counter = (uint16_t)(i + (i >= gap_at ? gap : 0))};
        assert_int_equal(can_pack_sample(&k->cfg.can, &smp, &k->queue[k->n_queued++]), 0);
    }
}

static void drain_empties_socket_in_batches(void **state)
{
    (void)state;
    sock_t *k = calloc(1, sizeof *k);
    k->fake.now_us = 1000;
    bridge_config_default(&k->cfg);
    bridge_io_t io = {.ctx = k, .now_us = sock_now, .send = sock_send, .recv_batch = sock_recv_batch};
    bridge_output_t out = {.ctx = k, .sensor = sock_sensor, .event = sock_event};
    bridge_t *b = bridge_create(&k->cfg, &io, &out, NULL, 0);
    assert_non_null(b);
    /* Nothing waiting: one call, nothing handled. */
    assert_int_equal(bridge_drain(b, 256, k->fake.now_us), 0);
    assert_int_equal(k->calls, 1);
    /* 150 frames, counters 0..99 then 103..152 (3 missing), 7 dropped by the socket:
     * batches of 64, 64, 22; the short one ends it without an empty call. */
    queue_samples(k, 150, 100, 3);
    k->dropped_total = 7;
    k->calls = 0;
    assert_int_equal(bridge_drain(b, 256, k->fake.now_us), 150);
    assert_int_equal(k->calls, 3);
    assert_int_equal(k->fake.n_sensor_total, 150);
    assert_int_equal(k->fake.last_sensor.sample_index, 152);
    assert_int_equal(k->fake.last_sensor.utime, 1700000000000000 + 1000 * 149);
    assert_near(k->fake.last_sensor.position_m[0], 149e-9, 1e-15);
    pea_bridge_status_t st;
    bridge_status(b, &st);
    assert_int_equal(st.sample_gaps, 3);
    assert_int_equal(st.rx_overflows, 7);
    assert_int_equal(st.rx_frames, 150);
    assert_true(fake_find_event(&k->fake, "rx_overflow") >= 0);
    /* 300 more in order: the bound (256) stops the first drain after 4 full batches;
     * the next takes the 44 left, in one short batch. */
    queue_samples(k, 300, 300, 0);
    k->calls = 0;
    k->fake.index_not_next = 0;
    assert_int_equal(bridge_drain(b, 256, k->fake.now_us), 256);
    assert_int_equal(k->calls, 4);
    assert_int_equal(bridge_drain(b, 256, k->fake.now_us), 44);
    assert_int_equal(k->calls, 5);
    assert_int_equal(k->fake.n_sensor_total, 450);
    /* The second run's counters restart at 0: 153 -> 0 is a wrap of 65383 frames, then
     * every message is the previous index + 1. */
    assert_int_equal(k->fake.index_not_next, 1);
    assert_int_equal(k->fake.last_sensor.sample_index, 152 + (65536 - 153) + 299 + 1);
    /* A failing receive is an error; without recv_batch bridge_drain refuses. */
    k->fail = 1;
    assert_int_equal(bridge_drain(b, 256, k->fake.now_us), BRIDGE_E_IO);
    bridge_destroy(b);
    io.recv_batch = NULL;
    b = bridge_create(&k->cfg, &io, &out, NULL, 0);
    assert_non_null(b);
    assert_int_equal(bridge_drain(b, 256, k->fake.now_us), BRIDGE_E_CONFIG);
    bridge_destroy(b);
    free(k);
}

/* bridge_create refuses with a sentence: what the io lacks, or the check's reason. */
static void create_says_why(void **state)
{
    (void)state;
    fake_t fake = {.now_us = 1000};
    bridge_config_t cfg;
    bridge_config_default(&cfg);
    bridge_io_t io = {.ctx = &fake, .now_us = fake_now};
    char why[300] = "";
    assert_null(bridge_create(&cfg, &io, NULL, why, sizeof why));
    assert_string_equal(why, "bridge: the io needs now_us and send");
    io.send = fake_send;
    cfg.supervisor.safe_V = 200.0;
    assert_null(bridge_create(&cfg, &io, NULL, why, sizeof why));
    assert_string_equal(why, "[supervisor] safe_V 200 is outside [min_V, max_V] = [0, 150]");
    cfg.supervisor.safe_V = 0.0;
    cfg.canopen.enabled = true;
    cfg.canopen.node[0] = 0;
    assert_null(bridge_create(&cfg, &io, NULL, why, sizeof why));
    assert_string_equal(why, "[canopen] ao_node = 0: a node id is 1-127");
}

/* CAN FD: every frame sent with FDF and BRS; FD sample frames become sensor messages;
 * a classic frame of the sample ID is not a sample (counted unknown, no message). */

static void fd_frames_both_ways(void **state)
{
    (void)state;
    fake_t fake = {.now_us = 1000};
    bridge_config_t cfg;
    bridge_config_default(&cfg);
    cfg.can.fd = true;
    can_protocol_builtin_layout(&cfg.can);
    bridge_io_t io = {.ctx = &fake, .now_us = fake_now, .send = fake_send};
    bridge_output_t out = {.ctx = &fake, .sensor = fake_sensor, .event = fake_event};
    bridge_t *b = bridge_create(&cfg, &io, &out, NULL, 0);
    assert_non_null(b);
    fake.now_us += 1000;
    bridge_tick(b);
    assert_int_equal(fake.n_sent, 1);
    assert_int_equal(fake.sent[0].flags, CANFD_FDF | CANFD_BRS);
    can_setpoint_t sp;
    assert_int_equal(can_unpack_setpoint(&cfg.can, &fake.sent[0], &sp), 0);
    assert_false(sp.enable);
    /* 0.123456789 m, counter 1234, as an FD frame: a sensor message. */
    struct canfd_frame f = {.can_id = 0x110, .len = 8, .flags = CANFD_FDF | CANFD_BRS,
                            .data = {0x15, 0xCD, 0x5B, 0x07, 0xD2, 0x04, 0, 0}};
    bridge_on_frame(b, &f, 1700000000000000);
    assert_int_equal(fake.n_sensor, 1);
    assert_near(fake.sensor[0].position_m[0], 0.123456789, 1e-15);
    /* The same bytes in a classic frame: not a sample of this bus. */
    struct canfd_frame c = {.can_id = 0x110, .len = 8, .data = {0x15, 0xCD, 0x5B, 0x07, 0xD3, 0x04, 0, 0}};
    bridge_on_frame(b, &c, 1700000000001000);
    assert_int_equal(fake.n_sensor, 1);
    pea_bridge_status_t st;
    bridge_status(b, &st);
    assert_int_equal(st.rx_frames, 2);
    bridge_destroy(b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(disarmed_ticks_send_safe_frames, setup, teardown),
        cmocka_unit_test_setup_teardown(command_to_frame_after_arming, setup, teardown),
        cmocka_unit_test_setup_teardown(enobufs_counted_not_retried, setup, teardown),
        cmocka_unit_test_setup_teardown(samples_to_sensor_messages, setup, teardown),
        cmocka_unit_test_setup_teardown(error_frames_to_can_state, setup, teardown),
        cmocka_unit_test_setup_teardown(rx_overflow_counted, setup, teardown),
        cmocka_unit_test(create_says_why),
        cmocka_unit_test(fd_frames_both_ways),
        cmocka_unit_test(drain_empties_socket_in_batches),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
