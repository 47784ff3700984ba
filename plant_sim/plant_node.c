#include "plant_node.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <pea/pea_command_t.h>
#include <pea/pea_plant_truth_t.h>
#include <pea/pea_sensor_t.h>

void plant_node_config_default(plant_node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->duration_s = 5.0;
    snprintf(cfg->wait_for, sizeof cfg->wait_for, "controller");
    cfg->start_timeout_s = 10.0;
    cfg->lockstep_timeout_s = 0.2;
    cfg->lockstep_max_retries = 50;
}

typedef struct {
    int64_t awaited_index;           /* sample_index of the command we wait for */
    bool have_command;
    pea_command_t command;
    int64_t stale_commands;          /* commands for another sample (late duplicates) */
    int64_t bad_commands;            /* undecodable */
} command_inbox_t;

static void on_command(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void)channel;
    command_inbox_t *in = user;
    pea_command_t msg;
    if (pea_command_t_decode(rbuf->data, 0, (int)rbuf->data_size, &msg) < 0) {
        in->bad_commands++;
        return;
    }
    if (msg.sample_index != in->awaited_index || in->have_command) {
        in->stale_commands++;
        return;
    }
    in->command = msg;
    in->have_command = true;
}

static bool peers_ready(pea_node_t *node, const char *wait_for)
{
    char list[PLANT_NODE_WAIT_FOR_MAX];
    snprintf(list, sizeof list, "%s", wait_for);
    char *save = NULL;
    for (char *name = strtok_r(list, ", ", &save); name; name = strtok_r(NULL, ", ", &save))
        if (!pea_node_peer_ready(node, name))
            return false;
    return true;
}

static int publish_sample(pea_node_t *node, const plant_state_t *st)
{
    int64_t utime = llround(st->t_s * 1e6); /* simulated time: deterministic payloads */
    pea_sensor_t sensor = {
        .sample_index = st->sample_index,
        .t_s = st->t_s,
        .position_m = st->measured_m,
    };
    pea_plant_truth_t truth = {
        .sample_index = st->sample_index,
        .t_s = st->t_s,
        .amplifier_V = st->amplifier_V,
        .stack_m = st->stack_m,
        .stack_velocity_m_per_s = st->stack_velocity_m_per_s,
        .hysteresis_m = st->hysteresis_m,
        .position_m = st->position_m,
        .solver_steps = st->solver_steps,
    };
    int rc = PEA_NODE_PUBLISH(node, PEA_CH_TRUTH, pea_plant_truth_t, &truth, utime);
    if (rc == 0)
        rc = PEA_NODE_PUBLISH(node, PEA_CH_SENSOR, pea_sensor_t, &sensor, utime);
    return rc;
}

int plant_node_run(const plant_node_config_t *cfg, const plant_config_t *plant_cfg,
                   pea_node_t *node, volatile sig_atomic_t *stop)
{
    int rc = -1;
    plant_t *plant = NULL;
    command_inbox_t inbox = {0};
    lcm_subscription_t *sub = NULL;
    int err = 0;

    if (!(cfg->duration_s > 0.0) || !(cfg->lockstep_timeout_s > 0.0) || cfg->lockstep_max_retries < 1) {
        pea_node_event(node, PEA_SEV_FATAL, "bad_config", -1, "duration_s and lockstep_timeout_s must be > 0");
        return -1;
    }
    plant = plant_create(plant_cfg, &err);
    if (!plant) {
        pea_node_event(node, PEA_SEV_FATAL, "plant_create_failed", -1, "plant_create failed (%d)", err);
        return -1;
    }
    sub = lcm_subscribe(pea_node_lcm(node), pea_node_channel(node, PEA_CH_COMMAND), on_command, &inbox);
    if (!sub || pea_node_track_peers(node) != 0)
        goto done;

    /* Start-up: announce ourselves, wait for the nodes the run needs. */
    pea_node_set_state(node, PEA_STATE_STARTING);
    int64_t deadline_us = pea_monotonic_us() + (int64_t)(cfg->start_timeout_s * 1e6);
    while (!peers_ready(node, cfg->wait_for)) {
        if (*stop)
            goto stopped;
        if (pea_monotonic_us() > deadline_us) {
            pea_node_event(node, PEA_SEV_FATAL, "start_timeout", -1,
                           "nodes '%s' not ready after %.1f s", cfg->wait_for, cfg->start_timeout_s);
            goto done;
        }
        pea_node_heartbeat_tick(node, 200000);
        if (pea_node_handle_timeout(node, 50000) < 0)
            goto done;
    }
    pea_node_set_state(node, PEA_STATE_RUNNING);
    pea_node_heartbeat(node, PEA_STATE_RUNNING);

    const int64_t n_samples = llround(cfg->duration_s / plant_cfg->sample_period_s);
    const int64_t timeout_us = (int64_t)(cfg->lockstep_timeout_s * 1e6);
    pea_node_event(node, PEA_SEV_INFO, "run_start", 0, "lockstep run of %lld samples, T = %g s",
                   (long long)n_samples, plant_cfg->sample_period_s);
    double last_valid_V = plant_state(plant)->command_V;
    int64_t refused = 0, retries = 0;
    for (int64_t k = 0; k < n_samples; k++) {
        inbox.awaited_index = k;
        inbox.have_command = false;
        if (publish_sample(node, plant_state(plant)) != 0)
            goto done;
        int tries = 0;
        int64_t sent_us = pea_monotonic_us();
        while (!inbox.have_command) {
            if (*stop)
                goto stopped;
            int64_t left_us = sent_us + timeout_us - pea_monotonic_us();
            if (left_us <= 0) {
                if (++tries > cfg->lockstep_max_retries) {
                    pea_node_event(node, PEA_SEV_FATAL, "lockstep_timeout", k,
                                   "no command for sample %lld after %d re-sends", (long long)k, tries - 1);
                    goto done;
                }
                retries++;
                if (publish_sample(node, plant_state(plant)) != 0)
                    goto done;
                sent_us = pea_monotonic_us();
                continue;
            }
            if (pea_node_handle_timeout(node, left_us) < 0)
                goto done;
        }
        double u_V = inbox.command.enable ? inbox.command.voltage_V : plant_cfg->amplifier_min_V;
        if (!isfinite(u_V)) {
            if (refused++ == 0)
                pea_node_event(node, PEA_SEV_ERROR, "command_refused", k,
                               "non-finite command refused; holding %.3f V", last_valid_V);
            u_V = last_valid_V;
        }
        last_valid_V = u_V;
        if (plant_step(plant, u_V) != PLANT_OK) {
            pea_node_event(node, PEA_SEV_FATAL, "solver_failed", k, "CVODE failed at sample %lld", (long long)k);
            goto done;
        }
        pea_node_heartbeat_tick(node, 1000000);
    }
    publish_sample(node, plant_state(plant)); /* the final state, answered by nobody */
    pea_node_event(node, PEA_SEV_INFO, "run_complete", n_samples,
                   "%lld samples; %lld solver steps; %lld clamped, %lld refused commands; %lld re-sends",
                   (long long)n_samples, (long long)plant_state(plant)->solver_steps,
                   (long long)plant_state(plant)->clamped_commands, (long long)refused, (long long)retries);
    rc = 0;
    goto done;
stopped:
    pea_node_event(node, PEA_SEV_WARNING, "stopped", plant_state(plant)->sample_index, "stopped by a signal");
    rc = 1;
done:
    pea_node_set_state(node, rc < 0 ? PEA_STATE_FAULT : PEA_STATE_STOPPING);
    pea_node_heartbeat(node, rc < 0 ? PEA_STATE_FAULT : PEA_STATE_STOPPING);
    if (sub)
        lcm_unsubscribe(pea_node_lcm(node), sub);
    plant_destroy(plant);
    return rc;
}
