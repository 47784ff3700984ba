/* emulator: the emulated boards' frames in CAN FD, and the amplifier board's own
 * watchdog: no SETPOINT for watchdog_timeout_s -> its input ramps to amplifier_min_V
 * at watchdog_ramp_V_per_s (one sample period per tick, checked step by step against
 * the ramp rate) and stays there, whatever Enable says, until a SETPOINT with Enable 0
 * (a bus master that restarted disarmed) arrives. */
#include "pea_test.h"

#include <string.h>

#include "emulator.h"
#include "plant_config.h"

static emulator_t *make(bool fd, double watchdog_s)
{
    emulator_config_t cfg;
    memset(&cfg, 0, sizeof cfg);
    can_protocol_config_default(&cfg.can);
    cfg.can.fd = fd;
    plant_config_default(&cfg.plant);
    cfg.plant.sample_period_s = 1.0 / cfg.can.rate_Hz[CAN_MSG_SAMPLE];
    cfg.setpoint_timeout_s = 0.1;
    cfg.watchdog_timeout_s = watchdog_s;
    cfg.watchdog_ramp_V_per_s = 1500.0;
    emulator_t *e = emulator_create(&cfg, NULL, 0);
    assert_non_null(e);
    return e;
}

static void setpoint(emulator_t *e, bool fd, double v, bool enable, uint8_t counter, int64_t now_us)
{
    can_protocol_config_t c;
    can_protocol_config_default(&c);
    c.fd = fd;
    can_protocol_builtin_layout(&c);
    can_setpoint_t sp = {.voltage_V = v, .counter = counter, .enable = enable};
    struct canfd_frame f;
    assert_int_equal(can_pack_setpoint(&c, &sp, &f), 0);
    emulator_on_frame(e, &f, now_us);
}

static void fd_frames_out_and_in(void **state)
{
    (void)state;
    emulator_t *e = make(true, 0.0);
    struct canfd_frame out[EMULATOR_MAX_FRAMES];
    const int n = emulator_tick(e, 0, false, out);
    assert_int_equal(n, 4);   /* tick 0: sample, amplifier status, two heartbeats */
    for (int i = 0; i < n; i++)
        assert_int_equal(out[i].flags, CANFD_FDF | CANFD_BRS);
    /* An FD setpoint is taken; a classic one is not a frame of this bus. */
    setpoint(e, false, 50.0, true, 0, 1000);
    assert_int_equal(emulator_stats(e)->setpoints, 0);
    setpoint(e, true, 50.0, true, 0, 1000);
    assert_int_equal(emulator_stats(e)->setpoints, 1);
    emulator_tick(e, 1000, false, out);
    assert_near(emulator_stats(e)->input_V, 50.0, 1e-4);
    emulator_destroy(e);
}

static void board_watchdog_ramps_and_waits_for_disarmed_master(void **state)
{
    (void)state;
    emulator_t *e = make(false, 0.5);
    struct canfd_frame out[EMULATOR_MAX_FRAMES];
    int64_t t_us = 0;
    uint8_t counter = 0;
    /* 0.2 s at 120 V, enabled, a setpoint every 1 ms sample. */
    for (int k = 0; k < 200; k++, t_us += 1000) {
        setpoint(e, false, 120.0, true, counter++, t_us);
        assert_true(emulator_tick(e, t_us, false, out) > 0);
    }
    assert_near(emulator_stats(e)->input_V, 120.0, 1e-4);
    /* The bus master dies: held for 0.5 s, then 1.5 V per 1 ms tick down to 0 V. */
    const int64_t last_us = t_us - 1000;
    double prev_V = 120.0;
    int64_t tripped_us = -1, safe_us = -1;
    for (; t_us < last_us + 800000; t_us += 1000) {
        emulator_tick(e, t_us, false, out);
        const double v = emulator_stats(e)->input_V;
        assert_true(prev_V - v <= 1.5 + 1e-9);   /* bounded dV/dt */
        if (tripped_us < 0 && emulator_stats(e)->watchdog_tripped)
            tripped_us = t_us;
        if (safe_us < 0 && v <= 0.0)
            safe_us = t_us;
        prev_V = v;
    }
    assert_int_equal(emulator_stats(e)->watchdog_trips, 1);
    assert_true(tripped_us - last_us > 500000 && tripped_us - last_us <= 502000);
    /* 120 V / 1500 V/s = 80 ms after the trip. */
    assert_true(safe_us - tripped_us >= 79000 && safe_us - tripped_us <= 81000);
    assert_false(emulator_stats(e)->enabled);
    /* AMP_STATUS says setpoint timeout and disabled. */
    can_protocol_config_t c;
    can_protocol_config_default(&c);
    bool saw_status = false;
    for (int k = 0; k < 10 && !saw_status; k++, t_us += 1000) {
        const int n = emulator_tick(e, t_us, false, out);
        for (int i = 0; i < n; i++) {
            can_amp_status_t a;
            if (can_unpack_amp_status(&c, &out[i], &a) == 0) {
                assert_int_equal(a.faults, CAN_AMP_SETPOINT_TIMEOUT | CAN_AMP_DISABLED);
                saw_status = true;
            }
        }
    }
    assert_true(saw_status);
    /* A master that comes back armed (Enable 1) is not obeyed ... */
    setpoint(e, false, 80.0, true, counter++, t_us);
    emulator_tick(e, t_us, false, out);
    assert_near(emulator_stats(e)->input_V, 0.0, 0.0);
    assert_true(emulator_stats(e)->watchdog_tripped);
    /* ... one that starts disarmed (Enable 0) is, and may then arm. */
    t_us += 1000;
    setpoint(e, false, 0.0, false, counter++, t_us);
    emulator_tick(e, t_us, false, out);
    assert_false(emulator_stats(e)->watchdog_tripped);
    t_us += 1000;
    setpoint(e, false, 10.0, true, counter++, t_us);
    emulator_tick(e, t_us, false, out);
    assert_near(emulator_stats(e)->input_V, 10.0, 1e-4);
    emulator_destroy(e);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(fd_frames_out_and_in),
        cmocka_unit_test(board_watchdog_ramps_and_waits_for_disarmed_master),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
