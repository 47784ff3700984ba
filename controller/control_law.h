/* control_law: everything the controller computes for one sensor sample, without a
 * network: the reference, feedforward (FF), feedback (PID, FB), their sum (FF+FB), or
 * MPC, at one or two rates.
 *
 *   mode fb:     u = clamp(PID(e))
 *   mode ff:     u = clamp(u_ff(r, r''))
 *   mode ff+fb:  u = clamp(u_ff + PID(e)), the PID's anti-windup seeing u_ff (seed 000, docs/papers.md)
 *   mode mpc:    u = clamp(driver_gain * MPC(y, r(k+1..k+Np))), or with a hysteresis
 *                inverse in front, u = clamp(H^-1(MPC(...))) where the MPC's input is
 *                the output of the hysteresis model [m] (seed 004's model structure)
 *
 * Multirate (seed 001): the feedback (PID or MPC) runs on every feedback_decimation-th
 * sample (k % N == 0), with period N T, and its output is held in between; the
 * feedforward runs on every sample at the fast rate T. Seed 001: T_f = 0.1 ms,
 * T_l = 1 ms, i.e. N = 10.
 *
 * Allocation only in control_law_create; control_law_step does not allocate, print or
 * block. Return codes: 0 ok, negative on a refused (non-finite) input. */
#ifndef PEA_CONTROL_LAW_H
#define PEA_CONTROL_LAW_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "feedforward.h"
#include "mpc.h"
#include "mpc_lstm.h"
#include "mpc_narx.h"
#include "pid.h"
#include "reference.h"

typedef enum { CONTROL_MODE_FB, CONTROL_MODE_FF, CONTROL_MODE_FF_FB, CONTROL_MODE_MPC } control_mode_t;
extern const char *const control_mode_names[]; /* "fb", "ff", "ff+fb", "mpc", NULL */

typedef struct {
    char model_file[512];              /* linear_model params file ([model]): from the commanded
                                          actuator voltage [V] (or, with hysteresis_inverse, from
                                          the hysteresis model output [m]) to y [m] */
    int prediction_horizon;            /* seed 004: 6 */
    int control_horizon;               /* seed 004: 1 */
    double output_weight;              /* w per um of error */
    double move_weight;                /* lambda per input unit of move */
    double slack_weight;               /* rho_eps per um of violation */
    double input_min, input_max;       /* driver input [V] (seed 004: 0-10 V), or [m] of the
                                          hysteresis model output when hysteresis_inverse */
    double driver_gain;                /* actuator V per driver input V (KPZ101: 15); 1: the MPC
                                          commands the actuator voltage (0-150 V) */
    double output_min_m, output_max_m; /* soft output bounds; equal: none */
    bool hysteresis_inverse;           /* the [feedforward] model inverts the MPC's input */
    int max_iterations;
    char narx_file[512];               /* NARX weights (tools/train_narx.py), from the commanded
                                          actuator voltage [V] to y [m]; set: the NARX MPC
                                          (needs control_horizon 1, no model_file, no
                                          hysteresis_inverse); empty: the linear model MPC */
    char lstm_file[512];               /* seed 004's LSTM NARX weights (tools/train_lstm_narx.py);
                                          set: the NARX MPC over it (mpc_lstm.h, any
                                          control_horizon), instead of narx_file */
    double max_move;                   /* NARX MPC trust region |v(k) - v(k-1)| [driver V] > 0;
                                          0 (default): none */
    int disturbance;                   /* NARX MPC: mpc_narx_disturbance_t (default output) */
} control_law_mpc_config_t;

typedef struct {
    int mode;                /* control_mode_t */
    double sample_period_s;  /* sensor period T */
    int feedback_decimation; /* N >= 1 */
    pid_config_t pid;        /* gains; its sample_period_s is set to N T at create;
                                u_min_V/u_max_V limit every mode's command */
    feedforward_config_t feedforward;
    control_law_mpc_config_t mpc;
    reference_config_t reference;
} control_law_config_t;

typedef struct {
    double r_m, dr_m_per_s;
    double error_m;             /* r(k) - y(k) */
    double u_ff_V, u_fb_V, u_V; /* u = u_ff + u_fb after limits */
    int saturated;              /* -1 at u_min, +1 at u_max */
    bool feedback_ran;          /* this sample was a slow-rate instant */
    int mpc_iterations;         /* of this sample's solve */
} control_output_t;

typedef struct control_law control_law_t;

void control_law_config_default(control_law_config_t *cfg);
/* Loads params files (feedforward model, MPC model) and allocates. NULL with why. */
control_law_t *control_law_create(const control_law_config_t *cfg, char *why, size_t why_bytes);
void control_law_destroy(control_law_t *law);
/* A new run: integrators, observers and the hysteresis inverse back to their start.
 * Re-creates the hysteresis inverse (its modules have no reset), so it allocates:
 * call it between runs, not per sample. 0 ok, -1 out of memory. */
int control_law_reset(control_law_t *law);

int control_law_step(control_law_t *law, int64_t sample_index, double t_s, double y_m, control_output_t *out);

/* Run-time parameter change: the PID's (bumpless, see pid.h; u_min_V and u_max_V limit
 * every mode's command), the feedforward's gain_m_per_V (linear model) and
 * acceleration_gain_V_s2_per_m (in ff+fb bumpless: the PID's integrator takes over the
 * step of u_ff), the reference's min_m and max_m (it moves at once). 0, PID_E_UNKNOWN
 * (no such parameter in this mode) or PID_E_VALUE. No allocation. */
int control_law_set_parameter(control_law_t *law, const char *name, double value);

/* controller_status_t.mode: 1 feedback, 2 feedforward, 3 both, 4 MPC. */
int8_t control_law_status_mode(const control_law_t *law);
double control_law_safe_voltage(const control_law_t *law);
/* MPC counters (zeros when not in MPC mode). With the NARX MPC: solves = steps,
 * iterations = the horizon predictions of the last step, status MPC_SOLVED, slack and
 * input_at_bound of the last step. */
void control_law_mpc_info(const control_law_t *law, mpc_info_t *info);
/* The NARX MPC's last step (mpc_narx.h); 0 ok, -1 not a NARX MPC (info zeroed). */
int control_law_mpc_narx_info(const control_law_t *law, mpc_narx_info_t *info);

#endif
