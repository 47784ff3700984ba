/* plant_node: plant_sim on LCM. Publishes PEA_SENSOR and PEA_TRUTH every sample,
 * subscribes to PEA_COMMAND, and paces the loop.
 *
 * Lockstep: sensor(k) is published, then the node waits for the command answering
 * k, then integrates one period. Messages carry simulated time in utime, so two runs
 * give identical payloads on the loop channels. A lost sample is re-sent after
 * lockstep_timeout_s (same sample_index, next seq); a controller that answers
 * nothing for lockstep_max_retries re-sends ends the run with a fault. */
#ifndef PEA_PLANT_NODE_H
#define PEA_PLANT_NODE_H

#include <signal.h>

#include "pea_node.h"
#include "plant.h"

#define PLANT_NODE_WAIT_FOR_MAX 128

typedef struct {
    double duration_s;               /* simulated time to run; must be > 0 */
    char wait_for[PLANT_NODE_WAIT_FOR_MAX]; /* comma-separated nodes to wait for, "" none */
    double start_timeout_s;          /* how long to wait for them */
    double lockstep_timeout_s;       /* re-send sensor(k) after this wall time */
    int lockstep_max_retries;        /* then give up with a fault */
} plant_node_config_t;

void plant_node_config_default(plant_node_config_t *cfg);

/* Runs to completion. 0 when the run completed, 1 when stopped by a signal
 * (*stop set), negative on a fault (an event says why). */
int plant_node_run(const plant_node_config_t *cfg, const plant_config_t *plant_cfg,
                   pea_node_t *node, volatile sig_atomic_t *stop);

#endif
