/* controller_node: the controller on LCM. Event-driven on PEA_SENSOR: for each
 * sample k it runs the control law (control_law.h: FB, FF, FF+FB or MPC, at one or
 * two rates) and publishes PEA_COMMAND (answering k), PEA_REFERENCE and
 * PEA_CONTROLLER_STATUS, all stamped with the sensor's utime. A repeated sample k (the
 * plant re-sent it) gets the same command again without stepping the law twice;
 * sample 0 after a run starts anew.
 *
 * PEA_PARAM requests addressed to this node (target_node = its name) change the
 * PID's parameters bumplessly; each is answered by a param_t with is_ack = true and
 * result (0 applied, negative refused) and logged as an event.
 *
 * Sensor silence for sensor_timeout_periods sample periods of wall time during a run,
 * judged only after reading what is queued (a controller that was itself stopped finds
 * the samples waiting): sensor_silence event, commanding stops (the status reports
 * fault 1). The next sample re-arms it (sensor_resumed event): the law goes on from its
 * state before the silence, bumpless. Samples marked paced (sensor_t status bit 8, a
 * lockstep plant) are never judged by wall time: that plant waits for its peers and
 * ends the run itself when the controller is silent (lockstep_timeout).
 *
 * A sample whose t_s is not k times this controller's sample_period_s: period_mismatch
 * fatal event, nothing more is sent, the node exits with a fault. Two senders of
 * PEA_SENSOR alive at once (pea_guard's single_sender: a second plant, a stray peer):
 * second_sender fatal event, the sample answered with enable 0 at the safe voltage,
 * the node exits with a fault. At run_complete a
 * saturation event counts the commands clamped at each bound (a warning above 1 %).
 *
 * N channels ([controller] channels): N independent copies of the law, law i stepping
 * with sensor position i and the time t + i channel_time_offset_s (its reference is
 * shifted by that much), its command voltage i; the commands, references and status
 * carry all N (the status's mode and MPC figures are channel 0's). A parameter change
 * applies to every copy. Counts (saturation) are over channel samples. */
#ifndef PEA_CONTROLLER_NODE_H
#define PEA_CONTROLLER_NODE_H

#include <signal.h>
#include <stdbool.h>
#include <stdio.h>

#include "control_law.h"
#include "pea_auth.h"
#include "pea_ini.h"
#include "pea_node.h"

typedef struct {
    control_law_config_t law;
    int sensor_timeout_periods;
    double deadline_us;  /* a step taking longer is a deadline miss; 0: none counted
                            (lockstep has no deadline, and wall time would make
                            its status non-deterministic) */
    bool exit_after_run; /* exit 0 when the plant reports run_complete */
    int channels;        /* [controller] channels N: one copy of the law per channel, law i
                            on sensor channel i commanding actuator channel i (a sample
                            with another n_positions: channels_mismatch, the run fails) */
    double channel_time_offset_s; /* law i tracks r(t + i offset): 0.25 s on a 1 Hz sine
                                     puts channel 1 a quarter period ahead (an XY circle) */
} controller_node_config_t;

#define CONTROLLER_CHANNELS_MAX 8 /* PEA_CHANNELS_MAX (pea_wire.h) */

void controller_node_config_default(controller_node_config_t *cfg);
/* Sections [controller], [feedforward], [mpc] and [reference]. Relative params_file,
 * model_file, narx_file and csv_path are taken relative to the INI file's folder. 0 ok, -1 with why. */
int controller_node_config_load(const char *path, controller_node_config_t *cfg, char *why, size_t why_bytes);
/* 0 ok, -1 with why (reads the params files, as the run will). */
int controller_node_config_check(const controller_node_config_t *cfg, char *why, size_t why_bytes);
/* The configuration as INI text (--print-config). */
void controller_node_config_print(const controller_node_config_t *cfg, FILE *out);

/* 0: stopped by a signal or the run ended (exit_after_run); negative: fault. */
int controller_node_run(const controller_node_config_t *cfg, pea_node_t *node, volatile sig_atomic_t *stop);
/* The same with PEA_COMMAND signed by auth and PEA_PARAM requests accepted only when
 * signed with its key and fresh (pea_auth.h; NULL: unsigned, every request taken). */
int controller_node_run_auth(const controller_node_config_t *cfg, pea_node_t *node, pea_auth_t *auth,
                             volatile sig_atomic_t *stop);

#endif
