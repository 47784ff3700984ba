/* controller_node: the controller on LCM. Event-driven on PEA_SENSOR: for each
 * sample k it evaluates the reference, runs the control law and publishes
 * PEA_COMMAND (answering k), PEA_REFERENCE and PEA_CONTROLLER_STATUS, all stamped
 * with the sensor's utime. A repeated sample k (the plant re-sent it) gets the same
 * command again without stepping the law twice; sample 0 after a run starts anew.
 * Sensor silence for sensor_timeout_s during a run: fault event, commanding stops. */
#ifndef PEA_CONTROLLER_NODE_H
#define PEA_CONTROLLER_NODE_H

#include <signal.h>
#include <stdbool.h>

#include "pea_ini.h"
#include "pea_node.h"
#include "pid.h"
#include "reference.h"

typedef struct {
    pid_config_t pid;
    reference_config_t reference;
    double sensor_timeout_s;
    bool exit_after_run;        /* exit 0 when the plant reports run_complete */
} controller_node_config_t;

void controller_node_config_default(controller_node_config_t *cfg);
/* Sections [controller] and [reference]. 0 ok, -1 with why. */
int controller_node_config_load(const char *path, controller_node_config_t *cfg, char *why, size_t why_bytes);
/* 0 ok, -1 with why. */
int controller_node_config_check(const controller_node_config_t *cfg, char *why, size_t why_bytes);

/* 0: stopped by a signal or the run ended (exit_after_run); negative: fault. */
int controller_node_run(const controller_node_config_t *cfg, pea_node_t *node,
                        volatile sig_atomic_t *stop);

#endif
