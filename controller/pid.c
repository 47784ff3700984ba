#include "pid.h"

#include <math.h>
#include <string.h>

void pid_config_default(pid_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->sample_period_s = 1e-4;
    cfg->u_min_V = 0.0;
    cfg->u_max_V = 150.0;
}

int pid_init(pid_controller_t *pid, const pid_config_t *cfg)
{
    if (!(isfinite(cfg->kp_V_per_m) && isfinite(cfg->ki_V_per_m_s) && isfinite(cfg->kd_V_s_per_m) &&
          cfg->derivative_filter_s >= 0.0 && cfg->sample_period_s > 0.0 && isfinite(cfg->u_min_V) &&
          isfinite(cfg->u_max_V) && cfg->u_min_V < cfg->u_max_V))
        return -1;
    memset(pid, 0, sizeof *pid);
    pid->cfg = *cfg;
    return 0;
}

void pid_reset(pid_controller_t *pid)
{
    pid->integral_V = 0.0;
    pid->derivative_V = 0.0;
    pid->previous_error_m = 0.0;
    pid->has_previous = 0;
}

pid_output_t pid_step(pid_controller_t *pid, double error_m, double u_ff_V)
{
    const pid_config_t *c = &pid->cfg;
    double integral_V = pid->integral_V + c->ki_V_per_m_s * c->sample_period_s * error_m;
    if (pid->has_previous) {
        double raw_V = c->kd_V_s_per_m * (error_m - pid->previous_error_m) / c->sample_period_s;
        /* Backward-Euler discretisation of 1 / (tau s + 1). */
        double a = c->derivative_filter_s / (c->derivative_filter_s + c->sample_period_s);
        pid->derivative_V = a * pid->derivative_V + (1.0 - a) * raw_V;
    }
    double unlimited_V = u_ff_V + c->kp_V_per_m * error_m + integral_V + pid->derivative_V;
    pid_output_t out = {.u_V = unlimited_V, .saturated = 0};
    if (unlimited_V > c->u_max_V) {
        out.u_V = c->u_max_V;
        out.saturated = 1;
    } else if (unlimited_V < c->u_min_V) {
        out.u_V = c->u_min_V;
        out.saturated = -1;
    }
    /* Integrate only when it does not drive the output further into its limit. */
    if (!(out.saturated > 0 && error_m > 0.0) && !(out.saturated < 0 && error_m < 0.0))
        pid->integral_V = integral_V;
    pid->previous_error_m = error_m;
    pid->has_previous = 1;
    out.u_fb_V = out.u_V - u_ff_V;
    return out;
}

int pid_set_parameter(pid_controller_t *pid, const char *name, double value)
{
    pid_config_t next = pid->cfg;
    if (strcmp(name, "kp_V_per_m") == 0)
        next.kp_V_per_m = value;
    else if (strcmp(name, "ki_V_per_m_s") == 0)
        next.ki_V_per_m_s = value;
    else if (strcmp(name, "kd_V_s_per_m") == 0)
        next.kd_V_s_per_m = value;
    else if (strcmp(name, "derivative_filter_s") == 0)
        next.derivative_filter_s = value;
    else if (strcmp(name, "u_min_V") == 0)
        next.u_min_V = value;
    else if (strcmp(name, "u_max_V") == 0)
        next.u_max_V = value;
    else
        return PID_E_UNKNOWN;
    pid_controller_t probe;
    if (!isfinite(value) || pid_init(&probe, &next) != 0)
        return PID_E_VALUE;
    /* Feedback part for the last error with the old gains; keep it with the new ones. */
    double e_m = pid->has_previous ? pid->previous_error_m : 0.0;
    double before_V = pid->cfg.kp_V_per_m * e_m + pid->integral_V + pid->derivative_V;
    double kd_old = pid->cfg.kd_V_s_per_m;
    if (fabs(kd_old) > 0.0)
        pid->derivative_V *= next.kd_V_s_per_m / kd_old;
    else
        pid->derivative_V = 0.0;
    pid->cfg = next;
    pid->integral_V = before_V - next.kp_V_per_m * e_m - pid->derivative_V;
    return PID_OK;
}
