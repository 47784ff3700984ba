#include "canopen_emulator.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct canopen_emulator {
    canopen_emulator_config_t cfg;
    plant_t *plant;
    canopen_node_t *node[2];         /* [0] AO, [1] AI; node[1] == node[0] when one */
    int n_nodes;
    canopen_emulator_stats_t stats;
    double setpoint_V;               /* the AO value as volts, clamped into the input range */
    double min_input_V, max_input_V;
    bool watching;                   /* an RPDO arrived since the AO node became operational */
    int64_t last_rpdo_us;
    double trip_V;                   /* the input when the watchdog tripped */
    int64_t trip_us;
    int64_t syncs;                   /* of the AI node: the sample clock */
};

canopen_emulator_t *canopen_emulator_create(const canopen_emulator_config_t *cfg, char *why, size_t why_bytes)
{
    canopen_emulator_t *e = NULL;
    uint32_t raw = 0;
    if (!(fabs(cfg->setpoint_gain) > 0.0) || !isfinite(cfg->setpoint_gain) || !isfinite(cfg->setpoint_offset) ||
        !(fabs(cfg->sample_gain_m) > 0.0) || !isfinite(cfg->sample_gain_m) || !isfinite(cfg->sample_offset_m)) {
        snprintf(why, why_bytes, "[canopen] gains %g (setpoint), %g (sample): finite and non-zero; offsets %g, %g: "
                 "finite", cfg->setpoint_gain, cfg->sample_gain_m, cfg->setpoint_offset, cfg->sample_offset_m);
        goto fail;
    }
    if (!(cfg->watchdog_timeout_s >= 0.0) || (cfg->watchdog_timeout_s > 0.0 && !(cfg->watchdog_ramp_V_per_s > 0.0)) ||
        cfg->inject_emcy_after_syncs < 0 || cfg->inject_emcy_for_syncs < 0 ||
        (cfg->inject_emcy_after_syncs > 0 && cfg->inject_emcy_code == 0) || !(cfg->plant.amplifier_gain > 0.0)) {
        snprintf(why, why_bytes, "canopen emulator: needs watchdog_timeout_s >= 0 (%g) and with it a ramp > 0 (%g "
                 "V/s), EMCY injection after/for >= 0 syncs (%lld, %lld) with a non-zero code (0x%04X), amplifier "
                 "gain > 0 (%g)", cfg->watchdog_timeout_s, cfg->watchdog_ramp_V_per_s,
                 (long long)cfg->inject_emcy_after_syncs, (long long)cfg->inject_emcy_for_syncs,
                 (unsigned)cfg->inject_emcy_code, cfg->plant.amplifier_gain);
        goto fail;
    }
    if (cfg->ao_node < 1 || cfg->ao_node > 127 || cfg->ai_node < 1 || cfg->ai_node > 127) {
        snprintf(why, why_bytes, "[canopen] ao_node %d, ai_node %d: a node id is 1-127", cfg->ao_node, cfg->ai_node);
        goto fail;
    }
    e = calloc(1, sizeof *e);
    if (!e) {
        snprintf(why, why_bytes, "canopen emulator: out of memory");
        goto fail;
    }
    e->cfg = *cfg;
    e->n_nodes = cfg->ao_node == cfg->ai_node ? 1 : 2;
    for (int i = 0; i < e->n_nodes; i++) {
        const canopen_node_config_t ncfg = {.node_id = (uint8_t)(i == 0 ? cfg->ao_node : cfg->ai_node),
                                            .sync_cob_id = cfg->sync_cob_id};
        e->node[i] = canopen_node_create(&ncfg, why, why_bytes);
        if (!e->node[i])
            goto fail;
    }
    if (e->n_nodes == 1)
        e->node[1] = e->node[0];
    e->stats.n_nodes = e->n_nodes;
    if (cfg->ao_channel < 1 || cfg->ao_channel > 255 || cfg->ai_channel < 1 || cfg->ai_channel > 255 ||
        canopen_node_get(e->node[0], 0x6411, (uint8_t)cfg->ao_channel, &raw) != 0 ||
        canopen_node_get(e->node[1], 0x6401, (uint8_t)cfg->ai_channel, &raw) != 0) {
        snprintf(why, why_bytes, "[canopen] ao_channel %d, ai_channel %d: must be sub-indices of 0x6411 / 0x6401 "
                 "in config/canopen/pea_cia401.eds", cfg->ao_channel, cfg->ai_channel);
        goto fail;
    }
    e->plant = plant_create(&cfg->plant, why, why_bytes);
    if (!e->plant)
        goto fail;
    e->min_input_V = cfg->plant.amplifier_min_V / cfg->plant.amplifier_gain;
    e->max_input_V = cfg->plant.amplifier_max_V / cfg->plant.amplifier_gain;
    e->setpoint_V = e->min_input_V;
    return e;
fail:
    canopen_emulator_destroy(e);
    return NULL;
}

void canopen_emulator_destroy(canopen_emulator_t *e)
{
    if (!e)
        return;
    plant_destroy(e->plant);
    for (int i = 0; i < e->n_nodes; i++)
        canopen_node_destroy(e->node[i]);
    free(e);
}

const canopen_emulator_stats_t *canopen_emulator_stats(const canopen_emulator_t *e) { return &e->stats; }
const plant_state_t *canopen_emulator_plant_state(const canopen_emulator_t *e) { return plant_state(e->plant); }

int canopen_emulator_start(canopen_emulator_t *e, int64_t now_us, struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT])
{
    int n = 0;
    for (int i = 0; i < e->n_nodes; i++)
        n += canopen_node_boot(e->node[i], now_us, &out[n]);
    return n;
}

static void copy_stats(canopen_emulator_t *e)
{
    for (int i = 0; i < e->n_nodes; i++)
        e->stats.node[i] = *canopen_node_stats(e->node[i]);
}

static int set_watchdog(canopen_emulator_t *e, bool tripped, int64_t now_us, struct canfd_frame *out)
{
    if (tripped == e->stats.watchdog_tripped)
        return 0;
    e->stats.watchdog_tripped = tripped;
    if (tripped) {
        e->stats.watchdog_trips++;
        e->trip_V = e->stats.input_V;
        e->trip_us = now_us;
    }
    return canopen_node_error(e->node[0], CANOPEN_EMCY_RPDO_TIMEOUT, CANOPEN_REG_COMMUNICATION, tripped, out);
}

/* The amplifier input for the coming sample: the setpoint, or the watchdog's ramp
 * from where it tripped (wall time: the output reaches safe with or without SYNCs). */
static double input_V(const canopen_emulator_t *e, int64_t now_us)
{
    if (!e->stats.watchdog_tripped)
        return e->setpoint_V;
    uint32_t mode = 1;
    (void)canopen_node_get(e->node[0], 0x6443, (uint8_t)e->cfg.ao_channel, &mode);
    if (mode == 0)
        return e->trip_V;
    const double step_V = e->cfg.watchdog_ramp_V_per_s * 1e-6 * (double)(now_us - e->trip_us);
    const double safe_V = e->min_input_V;
    return e->trip_V > safe_V ? fmax(safe_V, e->trip_V - step_V) : fmin(safe_V, e->trip_V + step_V);
}

/* Steps 1-3 of one SYNC (canopen_emulator.h). */
static int on_sync(canopen_emulator_t *e, unsigned ev_ao, unsigned ev_ai, int64_t now_us, struct canfd_frame *out)
{
    int n = 0;
    if ((ev_ao & CANOPEN_EV_SYNC) && canopen_node_apply_rpdo(e->node[0]) && !e->stats.watchdog_tripped) {
        uint32_t raw = 0;
        (void)canopen_node_get(e->node[0], 0x6411, (uint8_t)e->cfg.ao_channel, &raw);
        const double v = ((double)(int16_t)(uint16_t)raw - e->cfg.setpoint_offset) / e->cfg.setpoint_gain;
        const bool in_range = v >= e->min_input_V && v <= e->max_input_V;
        e->setpoint_V = fmin(e->max_input_V, fmax(e->min_input_V, v));
        e->stats.setpoints++;
        if (!in_range)
            e->stats.out_of_range++;
        n += canopen_node_error(e->node[0], CANOPEN_EMCY_OUTPUT_VOLTAGE, CANOPEN_REG_VOLTAGE, !in_range, &out[n]);
    }
    if (!(ev_ai & CANOPEN_EV_SYNC))
        return n;
    const double u_V = input_V(e, now_us);
    if (plant_step(e->plant, u_V) != PLANT_OK)
        return CANOPEN_EMULATOR_E_PLANT;
    e->stats.input_V = u_V;
    e->stats.samples++;
    e->syncs++;
    const double counts = round((plant_state(e->plant)->measured_m - e->cfg.sample_offset_m) / e->cfg.sample_gain_m);
    if (!(counts >= INT16_MIN && counts <= INT16_MAX))
        e->stats.saturated_samples++;
    const int16_t raw = (int16_t)fmin(INT16_MAX, fmax(INT16_MIN, isnan(counts) ? 0.0 : counts));
    (void)canopen_node_set(e->node[1], 0x6401, (uint8_t)e->cfg.ai_channel, (uint16_t)raw);
    const int64_t inject_at = e->cfg.inject_emcy_after_syncs;
    if (inject_at > 0 && e->syncs == inject_at)
        n += canopen_node_error(e->node[0], e->cfg.inject_emcy_code, CANOPEN_REG_MANUFACTURER, true, &out[n]);
    if (inject_at > 0 && e->cfg.inject_emcy_for_syncs > 0 && e->syncs == inject_at + e->cfg.inject_emcy_for_syncs)
        n += canopen_node_error(e->node[0], e->cfg.inject_emcy_code, CANOPEN_REG_MANUFACTURER, false, &out[n]);
    for (int i = 0; i < e->n_nodes; i++)
        n += canopen_node_tpdo(e->node[i], &out[n]);
    return n;
}

int canopen_emulator_on_frame(canopen_emulator_t *e, const struct canfd_frame *f, int64_t now_us,
                              struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT])
{
    unsigned ev[2] = {0, 0};
    int n = 0;
    for (int i = 0; i < e->n_nodes; i++)
        n += canopen_node_on_frame(e->node[i], f, now_us, &out[n], &ev[i]);
    if (e->n_nodes == 1)
        ev[1] = ev[0];
    if (ev[0] & (CANOPEN_EV_START | CANOPEN_EV_RESET)) {
        /* A master that (re)started this node: trust it again, watch from its first RPDO. */
        e->watching = false;
        n += set_watchdog(e, false, now_us, &out[n]);
        if (ev[0] & CANOPEN_EV_RESET)
            e->setpoint_V = e->min_input_V;
    }
    if (ev[0] & CANOPEN_EV_RPDO) {
        e->watching = true;
        e->last_rpdo_us = now_us;
    }
    if (ev[0] & CANOPEN_EV_SYNC || ev[1] & CANOPEN_EV_SYNC) {
        const int s = on_sync(e, ev[0], ev[1], now_us, &out[n]);
        if (s < 0)
            return s;
        n += s;
    }
    copy_stats(e);
    return n;
}

int canopen_emulator_poll(canopen_emulator_t *e, int64_t now_us, struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT],
                          int64_t *next_us)
{
    int n = 0;
    int64_t next = INT64_MAX, node_next;
    for (int i = 0; i < e->n_nodes; i++) {
        n += canopen_node_poll(e->node[i], now_us, &out[n], &node_next);
        if (node_next < next)
            next = node_next;
    }
    if (canopen_node_state(e->node[0]) != CANOPEN_OPERATIONAL)
        e->watching = false;
    if (e->cfg.watchdog_timeout_s > 0.0 && e->watching && !e->stats.watchdog_tripped) {
        const int64_t due_us = e->last_rpdo_us + llround(1e6 * e->cfg.watchdog_timeout_s);
        if (now_us > due_us)
            n += set_watchdog(e, true, now_us, &out[n]);
        else if (due_us + 1 < next)
            next = due_us + 1;
    }
    copy_stats(e);
    if (next_us)
        *next_us = next;
    return n;
}
