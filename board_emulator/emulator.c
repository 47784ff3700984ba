#include "emulator.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


enum { HB_STATE_RUNNING = 2 };   /* heartbeat_t states (pea_node.h) */

struct emulator {
    emulator_config_t cfg;
    plant_t *plant;
    emulator_stats_t stats;
    bool have_setpoint;
    uint32_t last_counter;
    uint32_t counter_mask;         /* SETPOINT's counter wraps at mask + 1; 0: none */
    double setpoint_V;
    bool enable;
    int64_t setpoint_us;
    double watchdog_V;             /* the board watchdog's ramping input */
    int64_t amp_every, hb_every;   /* in ticks */
    uint8_t amp_counter, hb_counter[2];
};

emulator_t *emulator_create(const emulator_config_t *cfg, char *why, size_t why_bytes)
{
    emulator_t *e = NULL;
    const double T = 1.0 / cfg->can.rate_Hz[CAN_MSG_SAMPLE];
    if (can_protocol_config_check(&cfg->can, why, why_bytes) != 0)
        goto fail;
    if (!(cfg->setpoint_timeout_s > 0.0) || fabs(cfg->plant.sample_period_s - T) > 1e-9 * T ||
        !(cfg->watchdog_timeout_s >= 0.0) || (cfg->watchdog_timeout_s > 0.0 && !(cfg->watchdog_ramp_V_per_s > 0.0))) {
        snprintf(why, why_bytes, "emulator: needs setpoint_timeout_s > 0 (%g), the plant's sample period %g s = "
                 "1 / the SAMPLE rate (%g s), watchdog_timeout_s >= 0 (%g) and with it watchdog_ramp_V_per_s > 0 "
                 "(%g)", cfg->setpoint_timeout_s, cfg->plant.sample_period_s, T, cfg->watchdog_timeout_s,
                 cfg->watchdog_ramp_V_per_s);
        goto fail;
    }
    e = calloc(1, sizeof *e);
    if (!e) {
        snprintf(why, why_bytes, "emulator: out of memory");
        goto fail;
    }
    e->cfg = *cfg;
    if (!e->cfg.can.mapped)
        can_protocol_builtin_layout(&e->cfg.can);
    e->plant = plant_create(&cfg->plant, why, why_bytes);
    if (!e->plant)
        goto fail;
    e->setpoint_V = cfg->plant.amplifier_min_V;
    e->counter_mask = can_protocol_counter_mask(&e->cfg.can, CAN_MSG_SETPOINT);
    e->amp_every = llround(cfg->can.rate_Hz[CAN_MSG_SAMPLE] / cfg->can.rate_Hz[CAN_MSG_AMP_STATUS]);
    e->hb_every = llround(cfg->can.rate_Hz[CAN_MSG_SAMPLE] / cfg->can.rate_Hz[CAN_MSG_AMP_HEARTBEAT]);
    if (e->amp_every < 1)
        e->amp_every = 1;
    if (e->hb_every < 1)
        e->hb_every = 1;
    return e;
fail:
    emulator_destroy(e);
    return NULL;
}

void emulator_destroy(emulator_t *e)
{
    if (!e)
        return;
    plant_destroy(e->plant);
    free(e);
}

const emulator_stats_t *emulator_stats(const emulator_t *e) { return &e->stats; }
const plant_state_t *emulator_plant_state(const emulator_t *e) { return plant_state(e->plant); }

void emulator_on_frame(emulator_t *e, const struct canfd_frame *f, int64_t now_us)
{
    can_setpoint_t sp;
    if (can_unpack_setpoint(&e->cfg.can, f, &sp) != 0)
        return;
    if (e->have_setpoint)
        e->stats.setpoint_gaps += (sp.counter - e->last_counter - 1) & e->counter_mask;
    e->have_setpoint = true;
    e->last_counter = sp.counter;
    e->setpoint_V = sp.voltage_V;
    e->enable = sp.enable;
    e->setpoint_us = now_us;
    e->stats.setpoints++;
    if (e->stats.watchdog_tripped && !sp.enable)
        e->stats.watchdog_tripped = false;   /* a bus master that starts disarmed: trust it again */
}

/* The board watchdog: the amplifier input it applies. */
static double watchdog_input(emulator_t *e, int64_t now_us, double wanted_V)
{
    const double min_V = e->cfg.plant.amplifier_min_V;
    const bool silent = e->have_setpoint && (double)(now_us - e->setpoint_us) > 1e6 * e->cfg.watchdog_timeout_s;
    if (e->cfg.watchdog_timeout_s > 0.0 && silent && !e->stats.watchdog_tripped) {
        e->stats.watchdog_tripped = true;
        e->stats.watchdog_trips++;
        e->watchdog_V = e->stats.input_V;
    }
    if (!e->stats.watchdog_tripped) {
        e->watchdog_V = wanted_V;
        return wanted_V;
    }
    /* A piezo stack is a capacitor: bounded dV/dt, one sample period per tick. */
    const double step_V = e->cfg.watchdog_ramp_V_per_s / e->cfg.can.rate_Hz[CAN_MSG_SAMPLE];
    e->watchdog_V = e->watchdog_V > min_V ? fmax(min_V, e->watchdog_V - step_V) : fmin(min_V, e->watchdog_V + step_V);
    return e->watchdog_V;
}

int emulator_tick(emulator_t *e, int64_t now_us, bool late, struct canfd_frame out[EMULATOR_MAX_FRAMES])
{
    const int64_t k = e->stats.ticks;
    const double wanted_V = e->enable ? e->setpoint_V : e->cfg.plant.amplifier_min_V;
    const double input_V = watchdog_input(e, now_us, wanted_V);
    if (k > 0 && plant_step(e->plant, input_V) != PLANT_OK)
        return EMULATOR_E_PLANT;
    e->stats.input_V = input_V;
    e->stats.enabled = e->enable && !e->stats.watchdog_tripped;
    if (late)
        e->stats.late_ticks++;
    const plant_state_t *ps = plant_state(e->plant);
    int n = 0;
    can_sample_t s = {.displacement_m = ps->measured_m, .counter = (uint32_t)k,
                      .status = late ? CAN_SAMPLE_LATE : 0};
    if (can_pack_sample(&e->cfg.can, &s, &out[n]) != 0) {   /* beyond the field: a saturated 0 */
        s.displacement_m = 0.0;
        s.status |= CAN_SAMPLE_SATURATED;
    }
    if (can_pack_sample(&e->cfg.can, &s, &out[n]) == 0)
        n++;
    if (k % e->amp_every == 0) {
        uint8_t faults = 0;
        if (!e->stats.enabled)
            faults |= CAN_AMP_DISABLED;
        if (e->stats.watchdog_tripped ||
            (e->have_setpoint && (double)(now_us - e->setpoint_us) > 1e6 * e->cfg.setpoint_timeout_s))
            faults |= CAN_AMP_SETPOINT_TIMEOUT;
        can_amp_status_t a = {.output_V = ps->amplifier_V, .counter = e->amp_counter++, .faults = faults};
        if (can_pack_amp_status(&e->cfg.can, &a, &out[n]) == 0)
            n++;
    }
    if (k % e->hb_every == 0) {
        const uint16_t uptime_s = (uint16_t)((double)k / e->cfg.can.rate_Hz[CAN_MSG_SAMPLE]);
        for (int b = 0; b < 2; b++) {
            can_heartbeat_t h = {.state = HB_STATE_RUNNING, .counter = e->hb_counter[b]++, .uptime_s = uptime_s};
            if (can_pack_heartbeat(&e->cfg.can, b == 0 ? CAN_MSG_AMP_HEARTBEAT : CAN_MSG_SENSOR_HEARTBEAT, &h,
                                     &out[n]) == 0)
                n++;
        }
    }
    e->stats.ticks++;
    return n;
}
