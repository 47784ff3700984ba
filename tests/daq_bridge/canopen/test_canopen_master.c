/* canopen_master through the bridge, on a fake bus and a simulated clock: RPDO then
 * SYNC each tick, NMT start/pre-operational frames, heartbeat consumption (lost, not
 * operational, stopped by someone else), EMCY (fault with its code; 0x0000 logged),
 * the failed-run reason, and the wire budget against hand-computed worst-case bits. */
#include "pea_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fake_bus.h"
#include "dbc_map.h"

/* canopen_setup.py's table for AO node 2, AI node 3, 218.4 counts/V, 1e-8 m/count. */
static const char table[] =
    "message setpoint 514 0 0 2 0 RPDO1_node2 0 0 0 0 - pea_cia401.eds\n"
    "message sample 387 0 0 2 0 TPDO1_node3 0 0 0 0 - pea_cia401.eds\n"
    "field setpoint 0 0 16 0 1 0.004578754578754579 0.0 nan nan RPDO1_node2.0x6411sub1 rig.ini:7\n"
    "field sample 0 0 16 0 1 1e-08 0.0 nan nan TPDO1_node3.0x6401sub1 rig.ini:8\n"
    "# configured node 2: 0x1017:00=0x64\n";

static int setup(void **state)
{
    fx_t *x = calloc(1, sizeof *x);
    bridge_config_default(&x->cfg);
    double cycle_ms[CAN_MSG_COUNT];
    char why[200];
    assert_int_equal(dbc_map_parse(table, &x->cfg.can, cycle_ms, why, sizeof why), 0);
    x->cfg.can.rate_Hz[CAN_MSG_SAMPLE] = x->cfg.can.rate_Hz[CAN_MSG_SETPOINT];
    canopen_config_default(&x->cfg.canopen);
    x->cfg.canopen.enabled = true;
    x->cfg.canopen.node[CANOPEN_ROLE_AO] = 2;
    x->cfg.canopen.node[CANOPEN_ROLE_AI] = 3;
    x->fake.now_us = 1000000;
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

static void frame(fx_t *x, uint32_t id, const uint8_t *data, uint8_t len)
{
    struct canfd_frame f = {.can_id = id, .len = len};
    memcpy(f.data, data, len);
    bridge_on_frame(x->b, &f, 0);
}
static void heartbeat(fx_t *x, int node, uint8_t state) { frame(x, 0x700u + (uint32_t)node, &state, 1); }
static void tick(fx_t *x, int64_t dt_us)
{
    x->fake.now_us += dt_us;
    bridge_tick(x->b);
}
static void start_operational(fx_t *x)
{
    assert_int_equal(bridge_canopen_nmt(x->b, true), BRIDGE_OK);
    heartbeat(x, 2, CANOPEN_STATE_OPERATIONAL);
    heartbeat(x, 3, CANOPEN_STATE_OPERATIONAL);
}

static void nmt_start_and_stop_frames(void **state)
{
    fx_t *x = *state;
    assert_int_equal(bridge_canopen_nmt(x->b, true), BRIDGE_OK);
    assert_int_equal(bridge_canopen_nmt(x->b, false), BRIDGE_OK);
    assert_int_equal(x->fake.n_sent, 4);
    const uint8_t want[4][2] = {{0x01, 2}, {0x01, 3}, {0x80, 2}, {0x80, 3}};
    for (int i = 0; i < 4; i++) {
        assert_int_equal(x->fake.sent[i].can_id, 0x000);
        assert_int_equal(x->fake.sent[i].len, 2);
        assert_memory_equal(x->fake.sent[i].data, want[i], 2);
    }
}

static void each_tick_sends_the_rpdo_then_sync(void **state)
{
    fx_t *x = *state;
    start_operational(x);
    x->fake.n_sent = 0;
    for (int k = 0; k < 3; k++)
        tick(x, 1000);
    assert_int_equal(x->fake.n_sent, 6);
    for (int k = 0; k < 3; k++) {
        assert_int_equal(x->fake.sent[2 * k].can_id, 0x202);   /* RPDO: safe 0 V = raw 0, INT16 LE */
        assert_int_equal(x->fake.sent[2 * k].len, 2);
        assert_int_equal(x->fake.sent[2 * k].data[0] | x->fake.sent[2 * k].data[1], 0);
        assert_int_equal(x->fake.sent[2 * k + 1].can_id, 0x080);  /* SYNC, 0 bytes */
        assert_int_equal(x->fake.sent[2 * k + 1].len, 0);
    }
    /* A TPDO (raw -1234 -> -12.34 um) becomes PEA_SENSOR; the heartbeats are not samples. */
    const uint8_t tpdo[2] = {0x2E, 0xFB};
    frame(x, 0x183, tpdo, 2);
    assert_int_equal(x->fake.n_sensor, 1);
    assert_null(bridge_failed_run(x->b));
    /* The status counts them: 3 SYNCs, the first two unanswered when the next went out,
     * the third answered; then a fourth SYNC. */
    tick(x, 1000);
    pea_bridge_status_t st;
    bridge_status(x->b, &st);
    assert_int_equal(st.canopen_syncs, 4);
    assert_int_equal(st.canopen_tpdos, 1);
    assert_int_equal(st.canopen_tpdos_missed, 2);
    assert_int_equal(st.canopen_emcys, 0);
    assert_int_equal(st.canopen_nodes_lost, 0);
}

static void silent_node_is_lost(void **state)
{
    fx_t *x = *state;
    start_operational(x);
    for (int k = 0; k < 340; k++) {   /* 340 ms: node 2 keeps beating, node 3 is silent */
        tick(x, 1000);
        if (k % 100 == 99)
            heartbeat(x, 2, CANOPEN_STATE_OPERATIONAL);
    }
    assert_int_equal(fake_find_event(&x->fake, "canopen_node_lost"), -1);
    for (int k = 0; k < 20; k++) {
        tick(x, 1000);
    }
    const int e = fake_find_event(&x->fake, "canopen_node_lost");
    assert_true(e >= 0);
    assert_non_null(strstr(x->fake.texts[e], "CANopen node 3 (AI) lost: no heartbeat for 351 ms"));
    assert_int_equal(bridge_supervisor(x->b)->state, SUP_FAULT);
    assert_non_null(bridge_failed_run(x->b));
    pea_bridge_status_t st;
    bridge_status(x->b, &st);
    assert_int_equal(st.boards_silent & 2, 2);   /* the AI role's bit */
    assert_int_equal(st.canopen_nodes_lost, 1);
}

static void a_stall_of_the_bridge_is_not_the_nodes_silence(void **state)
{
    fx_t *x = *state;
    start_operational(x);
    tick(x, 1000);
    tick(x, 2000000);   /* the bridge itself did not run for 2 s */
    assert_int_equal(fake_find_event(&x->fake, "canopen_node_lost"), -1);
    assert_int_equal(bridge_canopen_status(x->b)->stalls, 1);
    for (int k = 0; k < 360; k++)   /* but 360 ms of ticks without a heartbeat are */
        tick(x, 1000);
    assert_true(fake_find_event(&x->fake, "canopen_node_lost") >= 0);
}

static void stopped_by_someone_else_is_a_fault(void **state)
{
    fx_t *x = *state;
    start_operational(x);
    tick(x, 1000);
    heartbeat(x, 3, CANOPEN_STATE_STOPPED);
    const int e = fake_find_event(&x->fake, "canopen_node_state");
    assert_true(e >= 0);
    assert_non_null(strstr(x->fake.texts[e], "node 3 (AI) heartbeat state stopped (0x04), not operational"));
    assert_int_equal(bridge_supervisor(x->b)->state, SUP_FAULT);
    heartbeat(x, 3, CANOPEN_STATE_OPERATIONAL);
    assert_true(fake_find_event(&x->fake, "canopen_node_operational") >= 0);
}

static void never_operational_is_a_fault(void **state)
{
    fx_t *x = *state;
    assert_int_equal(bridge_canopen_nmt(x->b, true), BRIDGE_OK);
    for (int k = 0; k < 36; k++) {   /* pre-operational heartbeats only, every 10 ms */
        tick(x, 10000);
        heartbeat(x, 2, CANOPEN_STATE_OPERATIONAL);
        heartbeat(x, 3, CANOPEN_STATE_PREOPERATIONAL);
    }
    const int e = fake_find_event(&x->fake, "canopen_node_state");
    assert_true(e >= 0);
    assert_non_null(strstr(x->fake.texts[e], "node 3 (AI) not operational 350 ms after the NMT start "
                                             "(heartbeat state pre-operational)"));
}

static void emcy_faults_with_its_code_and_reset_is_logged(void **state)
{
    fx_t *x = *state;
    start_operational(x);
    const uint8_t emcy[8] = {0x10, 0x81, 0x11, 1, 2, 3, 4, 5};
    frame(x, 0x082, emcy, 8);
    const int e = fake_find_event(&x->fake, "canopen_emcy");
    assert_true(e >= 0);
    assert_int_equal(x->fake.sev[e], 2);
    assert_string_equal(x->fake.texts[e], "CANopen node 2 (AO) EMCY 0x8110 (error register 0x11, manufacturer "
                                          "01 02 03 04 05)");
    assert_int_equal(bridge_supervisor(x->b)->state, SUP_FAULT);
    assert_string_equal(bridge_failed_run(x->b), x->fake.texts[e]);
    const uint8_t reset[8] = {0};
    frame(x, 0x082, reset, 8);
    const int r = fake_find_event(&x->fake, "canopen_emcy_reset");
    assert_true(r >= 0);
    assert_int_equal(x->fake.sev[r], 0);
    assert_int_equal(bridge_canopen_status(x->b)->emcys, 2);
    pea_bridge_status_t st;
    bridge_status(x->b, &st);
    assert_int_equal(st.canopen_emcys, 2);
    assert_int_equal(bridge_canopen_status(x->b)->last_emcy_code, 0);
    assert_int_equal(bridge_canopen_status(x->b)->faults, 1);
}

static void budget_from_worst_case_bits(void **state)
{
    fx_t *x = *state;
    canopen_budget_t b;
    x->cfg.can.rate_Hz[CAN_MSG_SETPOINT] = 1000.0;
    canopen_budget(&x->cfg.canopen, &x->cfg.can, &b);
    /* Davis et al. eq. (1), 11-bit: C = 34 + 8 s + 13 + floor((34 + 8 s - 1) / 4):
     * s = 0: 47 + 8 = 55; s = 2: 63 + 12 = 75; s = 1: 55 + 10 = 65. */
    assert_int_equal(b.sync_bits, 55);
    assert_int_equal(b.rpdo_bits, 75);
    assert_int_equal(b.tpdo_bits, 75);
    assert_int_equal(b.heartbeat_bits, 65);
    /* 2 nodes x 65 bits / 0.1 s = 1300 bit/s; (205 x 1000 + 1300) / 1e6 = 20.63 %;
     * (0.6 x 1e6 - 1300) / 205 = 2920.5 Hz. */
    assert_near(b.heartbeat_bits_per_s, 1300.0, 1e-9);
    assert_near(b.bus_load, 0.2063, 1e-12);
    assert_near(b.max_loop_Hz, 598700.0 / 205.0, 1e-9);
    assert_near(b.period_wire_s, 205e-6, 1e-15);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(nmt_start_and_stop_frames, setup, teardown),
        cmocka_unit_test_setup_teardown(each_tick_sends_the_rpdo_then_sync, setup, teardown),
        cmocka_unit_test_setup_teardown(silent_node_is_lost, setup, teardown),
        cmocka_unit_test_setup_teardown(a_stall_of_the_bridge_is_not_the_nodes_silence, setup, teardown),
        cmocka_unit_test_setup_teardown(stopped_by_someone_else_is_a_fault, setup, teardown),
        cmocka_unit_test_setup_teardown(never_operational_is_a_fault, setup, teardown),
        cmocka_unit_test_setup_teardown(emcy_faults_with_its_code_and_reset_is_logged, setup, teardown),
        cmocka_unit_test_setup_teardown(budget_from_worst_case_bits, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
