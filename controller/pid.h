/* pid: discrete PI/PID feedback with output limits and anti-windup.
 *
 *   e(k) = r(k) - y(k)
 *   i(k) = i(k-1) + ki T e(k)                  (backward Euler)
 *   d(k) = filtered kd (e(k) - e(k-1)) / T      (first-order filter, tau = derivative_filter_s)
 *   u(k) = clamp(u_ff + kp e(k) + i(k) + d(k), u_min, u_max)
 *
 * Anti-windup by conditional integration: when u(k) is at a limit and e(k) pushes
 * it further out, i(k) = i(k-1). No allocation; pid_step does not print or block.
 *
 * Bumpless gain changes (pid_set_parameter): the integrator is rescaled so that the
 * feedback part kp e(k-1) + i + d, i.e. the last command for the last error, is the
 * same with the new gains as with the old ones: i <- i + (kp_old - kp_new) e(k-1)
 * (and the derivative state, scaled by kd_new / kd_old, likewise absorbed). The next
 * sample then differs from the old law only by what the new gains do to the new
 * error, never by a step. */
#ifndef PEA_PID_H
#define PEA_PID_H

typedef struct {
    double kp_V_per_m;
    double ki_V_per_m_s;
    double kd_V_s_per_m;
    double derivative_filter_s; /* time constant of the derivative filter; 0: none */
    double sample_period_s;
    double u_min_V;
    double u_max_V;
} pid_config_t;

/* A value type (no allocation): declare one, pid_init it. */
typedef struct {
    pid_config_t cfg;
    double integral_V;
    double derivative_V;
    double previous_error_m;
    int has_previous;
} pid_controller_t;

typedef struct {
    double u_V;    /* command after limits */
    double u_fb_V; /* feedback part: u_V - u_ff */
    int saturated; /* -1 at u_min, +1 at u_max, 0 inside */
} pid_output_t;

void pid_config_default(pid_config_t *cfg);
/* 0 ok, -1 invalid (non-finite gains, T <= 0, u_min >= u_max). */
int pid_init(pid_controller_t *pid, const pid_config_t *cfg);
void pid_reset(pid_controller_t *pid);
pid_output_t pid_step(pid_controller_t *pid, double error_m, double u_ff_V);

typedef enum {
    PID_OK = 0,
    PID_E_UNKNOWN = -1, /* no parameter of that name */
    PID_E_VALUE = -2,   /* value out of range (non-finite, negative filter, u_min >= u_max) */
} pid_error_t;

/* Changes one parameter at run time, bumplessly (see above). Names are the config
 * fields: kp_V_per_m, ki_V_per_m_s, kd_V_s_per_m, derivative_filter_s, u_min_V,
 * u_max_V. Returns PID_OK or a negative pid_error_t (then nothing changed).
 * No allocation. */
int pid_set_parameter(pid_controller_t *pid, const char *name, double value);

#endif
