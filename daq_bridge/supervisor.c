#include "supervisor.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Event severities, as PEA_SEV_* in pea_node.h (this library does not depend on LCM). */
enum { SEV_INFO = 0, SEV_WARNING = 1, SEV_ERROR = 2 };

struct supervisor {
    supervisor_config_t cfg;
    supervisor_status_t st;
    int64_t period_us;
    int64_t last_update_us;       /* last change of the output */
    int64_t last_command_us;      /* last valid (finite) command */
    int64_t last_sensor_us;
    bool have_command, have_sensor;
    bool ever_armed;
    double target_V;              /* armed: the limited command's goal */
};

void supervisor_config_default(supervisor_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->min_V = 0.0;
    cfg->max_V = 150.0;
    cfg->safe_V = 0.0;
    cfg->slew_V_per_s = 1.5e4;
    cfg->ramp_V_per_s = 1.5e3;
    cfg->period_s = 1e-3;
    cfg->command_timeout_periods = 20;
    cfg->sensor_timeout_periods = 20;
}

int supervisor_config_check(const supervisor_config_t *c, char *why, size_t why_bytes)
{
    if (!isfinite(c->min_V) || !isfinite(c->max_V) || !(c->min_V < c->max_V))
        return snprintf(why, why_bytes, "[supervisor] needs finite min_V < max_V"), SUP_E_CONFIG;
    if (!(c->safe_V >= c->min_V && c->safe_V <= c->max_V))
        return snprintf(why, why_bytes, "[supervisor] safe_V %g is outside [min_V, max_V] = [%g, %g]",
                        c->safe_V, c->min_V, c->max_V), SUP_E_CONFIG;
    if (!(c->slew_V_per_s > 0.0) || !(c->ramp_V_per_s > 0.0) || !isfinite(c->slew_V_per_s) ||
        !isfinite(c->ramp_V_per_s))
        return snprintf(why, why_bytes, "[supervisor] slew_V_per_s and ramp_V_per_s must be > 0"),
               SUP_E_CONFIG;
    if (!(c->period_s > 0.0) || !isfinite(c->period_s))
        return snprintf(why, why_bytes, "[supervisor] period must be > 0 s"), SUP_E_CONFIG;
    if (c->command_timeout_periods < 1 || c->sensor_timeout_periods < 1)
        return snprintf(why, why_bytes, "[supervisor] command_timeout_periods and "
                                        "sensor_timeout_periods must be >= 1"), SUP_E_CONFIG;
    return SUP_OK;
}

static void emit(supervisor_t *s, int severity, const char *code, const char *fmt, double a, double b)
{
    if (!s->cfg.on_event)
        return;
    char text[200];
    snprintf(text, sizeof text, fmt, a, b);
    s->cfg.on_event(s->cfg.event_ctx, severity, code, text);
}

supervisor_t *supervisor_create(const supervisor_config_t *cfg, int64_t now_us, char *why, size_t why_bytes)
{
    supervisor_t *s = NULL;
    if (supervisor_config_check(cfg, why, why_bytes) != 0)
        goto fail;
    s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(why, why_bytes, "supervisor: out of memory");
        goto fail;
    }
    s->cfg = *cfg;
    s->period_us = llround(cfg->period_s * 1e6);
    s->st.state = SUP_DISARMED;
    s->st.setpoint_V = cfg->safe_V;
    s->target_V = cfg->safe_V;
    s->last_update_us = now_us;
    return s;
fail:
    supervisor_destroy(s);
    return NULL;
}

void supervisor_destroy(supervisor_t *s) { free(s); }

const supervisor_status_t *supervisor_status(const supervisor_t *s) { return &s->st; }

const char *supervisor_state_name(int state)
{
    static const char *const names[] = {"disarmed", "armed", "ramping", "fault"};
    return (state >= 0 && state <= SUP_FAULT) ? names[state] : "?";
}

const char *supervisor_error_text(int rc)
{
    switch (rc) {
    case SUP_OK: return "ok";
    case SUP_E_NO_COMMAND: return "no valid command within the command timeout";
    case SUP_E_NO_SENSOR: return "no sensor sample within the sensor timeout";
    case SUP_E_NOT_SAFE: return "the output is still ramping to the safe voltage";
    case SUP_E_NON_FINITE: return "non-finite command";
    default: return "error";
    }
}

/* dt of one step: the time since the last update, at most one period. */
static double step_dt_s(supervisor_t *s, int64_t now_us)
{
    int64_t dt_us = now_us - s->last_update_us;
    if (dt_us > s->period_us)
        dt_us = s->period_us;
    if (dt_us < 0)
        dt_us = 0;
    s->last_update_us = now_us;
    return 1e-6 * (double)dt_us;
}

/* Moves the output toward goal by at most rate * dt; true when it had to limit. */
static bool move_toward(supervisor_t *s, double goal_V, double rate_V_per_s, double dt_s)
{
    const double max_step_V = rate_V_per_s * dt_s;
    const double d = goal_V - s->st.setpoint_V;
    if (fabs(d) <= max_step_V) {
        s->st.setpoint_V = goal_V;
        return false;
    }
    s->st.setpoint_V += d > 0.0 ? max_step_V : -max_step_V;
    return true;
}

static void trip(supervisor_t *s, int state, int severity, const char *code, const char *fmt, double a, double b)
{
    if (s->st.state == state)
        return;
    s->st.state = state;
    s->st.trips++;
    emit(s, severity, code, fmt, a, b);
}

int supervisor_command(supervisor_t *s, int64_t now_us, double voltage_V, bool enable)
{
    if (!isfinite(voltage_V)) {
        s->st.non_finite++;
        trip(s, SUP_FAULT, SEV_ERROR, "non_finite_command",
             "command %g V is not finite: ramping to the safe %g V, re-arm needed", voltage_V, s->cfg.safe_V);
        return SUP_E_NON_FINITE;
    }
    s->last_command_us = now_us;
    s->have_command = true;
    if (s->st.state != SUP_ARMED) {
        s->st.ignored++;
        return SUP_IGNORED;
    }
    double goal_V = enable ? voltage_V : s->cfg.safe_V;
    bool limited = false;
    if (goal_V > s->cfg.max_V) {
        goal_V = s->cfg.max_V;
        limited = true;
    } else if (goal_V < s->cfg.min_V) {
        goal_V = s->cfg.min_V;
        limited = true;
    }
    s->target_V = goal_V;
    limited |= move_toward(s, goal_V, s->cfg.slew_V_per_s, step_dt_s(s, now_us));
    s->st.enable = true;
    if (limited)
        s->st.limited++;
    return limited ? SUP_LIMITED : SUP_OK;
}

void supervisor_sensor(supervisor_t *s, int64_t now_us)
{
    s->last_sensor_us = now_us;
    s->have_sensor = true;
}

static int arm_conditions(const supervisor_t *s, int64_t now_us)
{
    if (fabs(s->st.setpoint_V - s->cfg.safe_V) > 1e-9)
        return SUP_E_NOT_SAFE;
    if (!s->have_command || now_us - s->last_command_us > s->cfg.command_timeout_periods * s->period_us)
        return SUP_E_NO_COMMAND;
    if (!s->have_sensor || now_us - s->last_sensor_us > s->cfg.sensor_timeout_periods * s->period_us)
        return SUP_E_NO_SENSOR;
    return SUP_OK;
}

static void arm_now(supervisor_t *s, int64_t now_us, const char *how)
{
    s->st.state = SUP_ARMED;
    s->ever_armed = true;
    s->target_V = s->st.setpoint_V;
    s->last_update_us = now_us;
    s->st.enable = true;
    if (s->cfg.on_event) {
        char text[160];
        snprintf(text, sizeof text, "%s: setpoints follow the commands within [%g, %g] V", how,
                 s->cfg.min_V, s->cfg.max_V);
        s->cfg.on_event(s->cfg.event_ctx, SEV_INFO, "armed", text);
    }
}

int supervisor_arm(supervisor_t *s, int64_t now_us, bool arm)
{
    if (!arm) {
        if (s->st.state == SUP_ARMED)
            trip(s, SUP_RAMPING, SEV_INFO, "disarm_requested",
                 "disarm requested: ramping to the safe %g V at %g V/s", s->cfg.safe_V, s->cfg.ramp_V_per_s);
        return SUP_OK;
    }
    if (s->st.state == SUP_ARMED)
        return SUP_OK;
    int rc = (s->st.state == SUP_RAMPING) ? SUP_E_NOT_SAFE : arm_conditions(s, now_us);
    if (rc != SUP_OK) {
        if (s->cfg.on_event) {
            char text[160];
            snprintf(text, sizeof text, "arm refused while %s: %s", supervisor_state_name(s->st.state),
                     supervisor_error_text(rc));
            s->cfg.on_event(s->cfg.event_ctx, SEV_WARNING, "arm_refused", text);
        }
        return rc;
    }
    arm_now(s, now_us, "armed on request");
    return SUP_OK;
}

void supervisor_fault(supervisor_t *s, const char *code, const char *text)
{
    if (s->st.state == SUP_FAULT)
        return;
    s->st.state = SUP_FAULT;
    s->st.trips++;
    if (s->cfg.on_event)
        s->cfg.on_event(s->cfg.event_ctx, SEV_ERROR, code, text);
}

int supervisor_tick(supervisor_t *s, int64_t now_us)
{
    const int64_t cmd_timeout_us = s->cfg.command_timeout_periods * s->period_us;
    const int64_t sensor_timeout_us = s->cfg.sensor_timeout_periods * s->period_us;
    switch (s->st.state) {
    case SUP_ARMED:
        if (now_us - s->last_command_us > cmd_timeout_us)
            trip(s, SUP_RAMPING, SEV_ERROR, "command_timeout",
                 "no valid command for %g periods: ramping to the safe %g V, re-arm needed",
                 (double)s->cfg.command_timeout_periods, s->cfg.safe_V);
        else if (now_us - s->last_sensor_us > sensor_timeout_us)
            trip(s, SUP_RAMPING, SEV_ERROR, "sensor_silence",
                 "no sensor sample for %g periods: ramping to the safe %g V, re-arm needed",
                 (double)s->cfg.sensor_timeout_periods, s->cfg.safe_V);
        else
            step_dt_s(s, now_us); /* the output holds between commands */
        break;
    case SUP_DISARMED:
        step_dt_s(s, now_us);
        s->st.enable = false;
        if (s->cfg.auto_arm && !s->ever_armed && arm_conditions(s, now_us) == SUP_OK)
            arm_now(s, now_us, "auto-armed at start");
        break;
    default:
        break;
    }
    if (s->st.state == SUP_RAMPING || s->st.state == SUP_FAULT) {
        const bool was_safe = !s->st.enable;
        move_toward(s, s->cfg.safe_V, s->cfg.ramp_V_per_s, step_dt_s(s, now_us));
        const bool at_safe = fabs(s->st.setpoint_V - s->cfg.safe_V) <= 1e-12;
        if (at_safe && !was_safe) {
            s->st.enable = false;
            if (s->st.state == SUP_RAMPING) {
                s->st.state = SUP_DISARMED;
                emit(s, SEV_WARNING, "safe_reached", "setpoint at the safe %g V: disarmed until re-armed",
                     s->cfg.safe_V, 0.0);
            } else {
                emit(s, SEV_WARNING, "safe_reached", "setpoint at the safe %g V: in fault until re-armed",
                     s->cfg.safe_V, 0.0);
            }
        }
    }
    return s->st.state;
}

int supervisor_set_parameter(supervisor_t *sup, const char *name, double value, char *why, size_t why_bytes)
{
    supervisor_config_t next = sup->cfg;
    if (strcmp(name, "min_V") == 0)
        next.min_V = value;
    else if (strcmp(name, "max_V") == 0)
        next.max_V = value;
    else if (strcmp(name, "slew_V_per_s") == 0)
        next.slew_V_per_s = value;
    else if (strcmp(name, "ramp_V_per_s") == 0)
        next.ramp_V_per_s = value;
    else
        return snprintf(why, why_bytes, "[supervisor] %s cannot change at run time", name), SUP_E_CONFIG;
    if (supervisor_config_check(&next, why, why_bytes) != 0)
        return SUP_E_CONFIG;
    sup->cfg = next;
    return SUP_OK;
}
