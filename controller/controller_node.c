#include "controller_node.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <pea/pea_command_t.h>
#include <pea/pea_controller_status_t.h>
#include <pea/pea_event_t.h>
#include <pea/pea_reference_t.h>
#include <pea/pea_sensor_t.h>

enum { FAULT_NONE = 0, FAULT_SENSOR_SILENCE = 1, FAULT_NON_FINITE = 2 };
enum { MODE_IDLE = 0, MODE_FEEDBACK = 1 };

void controller_node_config_default(controller_node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    pid_config_default(&cfg->pid);
    /* PI for the APA230L at 10 kHz, designed here (seed 000's gains are for a
     * continuous-time simulation and do not transfer): with the plant's static gain
     * G = d AF = 1.65e-6 m/V, ki T G = 0.15 per sample (crossover ~240 Hz, far below
     * the 5 kHz amplifier and the 18 kHz resonance) and kp G = 0.05. */
    cfg->pid.kp_V_per_m = 3.3e4;
    cfg->pid.ki_V_per_m_s = 9.8e8;
    cfg->pid.sample_period_s = 1e-4;
    cfg->pid.u_min_V = 0.0;
    cfg->pid.u_max_V = 150.0;
    reference_config_default(&cfg->reference);
    cfg->sensor_timeout_s = 1.0;
}

static const pea_ini_key_t controller_keys[] = {
    PEA_INI_KEY("controller", "sample_period_s", PEA_INI_DOUBLE, controller_node_config_t, pid.sample_period_s),
    PEA_INI_KEY("controller", "kp_V_per_m", PEA_INI_DOUBLE, controller_node_config_t, pid.kp_V_per_m),
    PEA_INI_KEY("controller", "ki_V_per_m_s", PEA_INI_DOUBLE, controller_node_config_t, pid.ki_V_per_m_s),
    PEA_INI_KEY("controller", "kd_V_s_per_m", PEA_INI_DOUBLE, controller_node_config_t, pid.kd_V_s_per_m),
    PEA_INI_KEY("controller", "derivative_filter_s", PEA_INI_DOUBLE, controller_node_config_t, pid.derivative_filter_s),
    PEA_INI_KEY("controller", "u_min_V", PEA_INI_DOUBLE, controller_node_config_t, pid.u_min_V),
    PEA_INI_KEY("controller", "u_max_V", PEA_INI_DOUBLE, controller_node_config_t, pid.u_max_V),
    PEA_INI_KEY("controller", "sensor_timeout_s", PEA_INI_DOUBLE, controller_node_config_t, sensor_timeout_s),
    PEA_INI_CHOICE_KEY("reference", "kind", controller_node_config_t, reference.kind, reference_kind_names),
    PEA_INI_KEY("reference", "min_m", PEA_INI_DOUBLE, controller_node_config_t, reference.min_m),
    PEA_INI_KEY("reference", "max_m", PEA_INI_DOUBLE, controller_node_config_t, reference.max_m),
    PEA_INI_KEY("reference", "frequency_Hz", PEA_INI_DOUBLE, controller_node_config_t, reference.frequency_Hz),
    PEA_INI_KEY("reference", "step_time_s", PEA_INI_DOUBLE, controller_node_config_t, reference.step_time_s),
};

int controller_node_config_load(const char *path, controller_node_config_t *cfg, char *why, size_t why_bytes)
{
    return pea_ini_load(path, controller_keys, sizeof controller_keys / sizeof controller_keys[0], cfg,
                        why, why_bytes);
}

int controller_node_config_check(const controller_node_config_t *cfg, char *why, size_t why_bytes)
{
    pid_controller_t probe;
    if (pid_init(&probe, &cfg->pid) != 0)
        return snprintf(why, why_bytes, "[controller]: gains must be finite, sample_period_s > 0, "
                                        "u_min_V < u_max_V"), -1;
    if (reference_config_check(&cfg->reference) != 0)
        return snprintf(why, why_bytes, "[reference]: needs finite min_m/max_m and frequency_Hz > 0"), -1;
    if (!(cfg->sensor_timeout_s > 0.0))
        return snprintf(why, why_bytes, "[controller] sensor_timeout_s must be > 0"), -1;
    return 0;
}

typedef struct {
    const controller_node_config_t *cfg;
    pea_node_t *node;
    pid_controller_t pid;
    int64_t last_index;          /* -1: no sample of this run yet */
    pea_command_t last_command;
    int64_t last_sensor_us;      /* monotonic */
    int64_t gaps, repeats, stale;
    int32_t fault;
    bool period_warned;
    bool run_ended;
} controller_t;

static void start_run(controller_t *c)
{
    pid_reset(&c->pid);
    c->last_index = -1;
    c->gaps = c->repeats = c->stale = 0;
    c->fault = FAULT_NONE;
    c->period_warned = false;
    c->run_ended = false;
    pea_node_set_state(c->node, PEA_STATE_RUNNING);
}

static void on_sensor(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void)channel;
    controller_t *c = user;
    pea_sensor_t s;
    if (pea_sensor_t_decode(rbuf->data, 0, (int)rbuf->data_size, &s) < 0)
        return;
    c->last_sensor_us = pea_monotonic_us();
    if (s.sample_index == c->last_index) {
        /* The plant re-sent k: answer again, do not step the law twice. */
        c->repeats++;
        PEA_NODE_PUBLISH(c->node, PEA_CH_COMMAND, pea_command_t, &c->last_command, c->last_command.utime);
        return;
    }
    if (s.sample_index == 0 && c->last_index != 0)
        start_run(c);  /* a new run: fresh integrator, counters and fault state */
    else if (c->last_index == -1)
        pea_node_set_state(c->node, PEA_STATE_RUNNING); /* joined a run under way */
    if (s.sample_index < c->last_index) {
        c->stale++;
        return;
    }
    if (c->last_index >= 0 && s.sample_index > c->last_index + 1)
        c->gaps += s.sample_index - c->last_index - 1;
    c->last_index = s.sample_index;

    int64_t t0_us = pea_monotonic_us();
    const double T = c->cfg->pid.sample_period_s;
    if (!c->period_warned && fabs(s.t_s - (double)s.sample_index * T) > 0.5 * T) {
        c->period_warned = true;
        pea_node_event(c->node, PEA_SEV_WARNING, "period_mismatch", s.sample_index,
                       "sample %lld at t = %g s, but this controller's period is %g s",
                       (long long)s.sample_index, s.t_s, T);
    }
    double r_m, dr_m_per_s;
    reference_eval(&c->cfg->reference, s.t_s, &r_m, &dr_m_per_s);
    double e_m = r_m - s.position_m;
    pid_output_t out = {0};
    bool enable = c->fault == FAULT_NONE;
    if (!isfinite(e_m)) {
        if (c->fault == FAULT_NONE)
            pea_node_event(c->node, PEA_SEV_ERROR, "non_finite_sensor", s.sample_index,
                           "sensor value %g is not finite: commanding stops", s.position_m);
        c->fault = FAULT_NON_FINITE;
        enable = false;
    }
    if (enable)
        out = pid_step(&c->pid, e_m, 0.0);
    else
        out.u_V = c->cfg->pid.u_min_V;

    c->last_command = (pea_command_t){.sample_index = s.sample_index, .voltage_V = out.u_V, .enable = enable};
    PEA_NODE_PUBLISH(c->node, PEA_CH_COMMAND, pea_command_t, &c->last_command, s.utime);
    int64_t t1_us = pea_monotonic_us();

    pea_reference_t ref = {.sample_index = s.sample_index, .position_m = r_m, .velocity_m_per_s = dr_m_per_s};
    PEA_NODE_PUBLISH(c->node, PEA_CH_REFERENCE, pea_reference_t, &ref, s.utime);
    pea_controller_status_t st = {
        .sample_index = s.sample_index,
        .u_ff_V = 0.0,
        .u_fb_V = out.u_fb_V,
        .u_V = out.u_V,
        .error_m = e_m,
        .step_time_us = (double)(t1_us - t0_us),
        .deadline_misses = 0,
        .sensor_gaps = c->gaps,
        .mode = enable ? MODE_FEEDBACK : MODE_IDLE,
        .fault = c->fault,
    };
    PEA_NODE_PUBLISH(c->node, PEA_CH_CONTROLLER_STATUS, pea_controller_status_t, &st, s.utime);
}

static void on_event(const lcm_recv_buf_t *rbuf, const char *channel, const pea_event_t *ev, void *user)
{
    (void)rbuf;
    (void)channel;
    controller_t *c = user;
    if (strcmp(ev->node, "plant_sim") == 0 && strcmp(ev->code, "run_complete") == 0) {
        c->run_ended = true;
        c->last_index = -1;
        pea_node_set_state(c->node, PEA_STATE_READY);
    }
}

int controller_node_run(const controller_node_config_t *cfg, pea_node_t *node, volatile sig_atomic_t *stop)
{
    controller_t c = {.cfg = cfg, .node = node, .last_index = -1};
    if (pid_init(&c.pid, &cfg->pid) != 0)
        return -1;
    lcm_t *lcm = pea_node_lcm(node);
    lcm_subscription_t *sensor_sub = lcm_subscribe(lcm, pea_node_channel(node, PEA_CH_SENSOR), on_sensor, &c);
    pea_event_t_subscription_t *event_sub =
        pea_event_t_subscribe(lcm, pea_node_channel(node, PEA_CH_EVENT), on_event, &c);
    if (!sensor_sub || !event_sub || pea_node_track_peers(node) != 0)
        return -1;
    pea_node_set_state(node, PEA_STATE_READY);
    pea_node_heartbeat(node, PEA_STATE_READY);
    c.last_sensor_us = pea_monotonic_us();
    int rc = 0;
    while (!*stop) {
        if (pea_node_handle_timeout(node, 100000) < 0) {
            rc = -1;
            break;
        }
        pea_node_heartbeat_tick(node, 1000000);
        if (c.run_ended && cfg->exit_after_run)
            break;
        bool in_run = c.last_index >= 0 && c.fault == FAULT_NONE;
        if (in_run && pea_monotonic_us() - c.last_sensor_us > (int64_t)(cfg->sensor_timeout_s * 1e6)) {
            c.fault = FAULT_SENSOR_SILENCE;
            pea_node_set_state(node, PEA_STATE_FAULT);
            pea_node_event(node, PEA_SEV_ERROR, "sensor_silence", c.last_index,
                           "no sensor sample for %.3f s after sample %lld: commanding stops",
                           cfg->sensor_timeout_s, (long long)c.last_index);
        }
    }
    pea_node_heartbeat(node, PEA_STATE_STOPPING);
    lcm_unsubscribe(lcm, sensor_sub);
    pea_event_t_unsubscribe(lcm, event_sub);
    return rc;
}
