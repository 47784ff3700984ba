/* logger: records every LCM channel matching a regex into one LCM event log (LCM's
 * own eventlog format: lcm-logplayer, lcm-spy and Python lcm.EventLog read it),
 * counts seq gaps per (channel, source), and publishes PEA_LOGGER_STATUS once a
 * second and at the end, which it also records. On stop (signal, or the plant's
 * run_complete with exit_after_run) it drains what is still arriving, then closes. */
#ifndef PEA_LOGGER_H
#define PEA_LOGGER_H

#include <signal.h>
#include <stdbool.h>

#include "pea_node.h"

#define LOGGER_PATH_MAX 4096

typedef struct {
    char output_path[LOGGER_PATH_MAX];
    char channels_regex[256];
    bool exit_after_run;
    double status_period_s;
    double drain_quiet_s;      /* on stop: close after this long without traffic */
    double drain_max_s;        /* ... or after this long in all */
    int max_streams;
    int queue_capacity;        /* messages LCM may hold for us before dropping */
} logger_config_t;

void logger_config_default(logger_config_t *cfg);

/* 0 on a clean close; negative when the log could not be opened or written
 * (a message on stderr and an event say why). */
int logger_run(const logger_config_t *cfg, pea_node_t *node, volatile sig_atomic_t *stop);

#endif
