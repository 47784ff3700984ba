/* plant_node: plant_sim on LCM. Publishes PEA_SENSOR and PEA_TRUTH every sample,
 * subscribes to PEA_COMMAND, and paces the loop in one of two modes.
 *
 * Lockstep: sensor(k) is published, then the node waits for the command answering
 * k, then integrates one period. Messages carry simulated time in utime, so two runs
 * give identical payloads on the loop channels. A lost sample is re-sent after
 * lockstep_timeout_s (same sample_index, next seq); a controller that answers
 * nothing for lockstep_max_retries re-sends ends the run with a fault. With "logger"
 * in wait_for, the loop also keeps within PLANT_LOGGER_WINDOW_SAMPLES sensor messages
 * of what the logger has counted (its PEA_LOGGER_STATUS, sent every few hundred
 * messages; with a key only a status the logger signed counts, pea_guard): a lockstep loop runs as fast as its slowest node, and without this the
 * logger's socket buffer overflows when the loop outruns it (messages lost). A logger
 * that counts nothing for lockstep_timeout_s * lockstep_max_retries is left behind
 * with a logger_lagging warning.
 *
 * Real time: sample k is due at t_start + k T on CLOCK_MONOTONIC and the node sleeps
 * to it with clock_nanosleep(TIMER_ABSTIME) (absolute deadlines, so lateness never
 * accumulates); a plant that finds itself behind by more than command_timeout_s (it
 * was stopped) restarts the schedule from now, with a plant_stalled warning. sensor(k) is published at its deadline (utime: wall clock), the
 * command answering k is applied over [k T, (k+1) T] when it arrives before deadline
 * k+1 (or within T/2 of publishing, when the plant itself is behind: an overrun);
 * otherwise sample k is late: counted, the previous command is held over it,
 * sensor(k+1) carries status bit 2, and a late_samples event reports the count (at
 * most once a second). No valid command for command_timeout_s (counted in samples the
 * plant ran, so a plant that was itself stopped does not blame the controller): a command_timeout
 * event, status bit 4 on every sensor sample while it lasts, and the plant either
 * holds the last command or goes to 0 V (command_timeout_action). Commands coming
 * back end it with a command_resumed event.
 *
 * Commands: NaN/Inf refused (the last valid one is held), outside the amplifier
 * limits clamped; both counted and reported by an event on the first occurrence and
 * in run_complete; a saturation event before run_complete counts the samples clamped
 * at each bound. Lockstep samples carry status bit 8 (paced: no wall-clock deadline).
 *
 * Channels ([plant] channels = N, plant_config.h): N independent copies of the actuator
 * (channel i with noise_seed + i, built at start), one command of N voltages stepping
 * all of them, one sample and one truth of all N; a command with another n_voltages is
 * refused (a command_channels error event, the first time). Refusals, clamps and
 * timeouts act per channel (each holds its own last valid command); the saturation
 * event counts channel samples. With an [fmu] file N must be 1. */
#ifndef PEA_PLANT_NODE_H
#define PEA_PLANT_NODE_H

#include <signal.h>
#include <stdbool.h>

#include "pea_auth.h"
#include "pea_ini.h"
#include "pea_node.h"
#include "plant.h"
#include "plant_fmu.h"

#define PLANT_NODE_WAIT_FOR_MAX 128
/* 1000 samples: ~5,000 datagrams (sensor, truth, command, reference, status), ~6 MiB
 * of the logger's 16 MiB socket buffer at ~1.2 KiB kernel truesize each. */
#define PLANT_LOGGER_WINDOW_SAMPLES 1000

typedef enum { PLANT_MODE_LOCKSTEP = 0, PLANT_MODE_REALTIME = 1 } plant_mode_t;
typedef enum { PLANT_TIMEOUT_HOLD = 0, PLANT_TIMEOUT_ZERO = 1 } plant_timeout_action_t;

extern const char *const plant_mode_names[];           /* "lockstep", "realtime", NULL */
extern const char *const plant_timeout_action_names[]; /* "hold", "zero", NULL */

/* Sensor status bits (sensor_t.status). */
enum { PLANT_STATUS_SATURATED = 1, PLANT_STATUS_LATE = 2, PLANT_STATUS_COMMAND_TIMEOUT = 4,
       PLANT_STATUS_PACED = 8 /* lockstep: the loop runs on simulated time, no wall-clock silence */ };

typedef struct {
    double duration_s;               /* simulated time to run; must be > 0 */
    char wait_for[PLANT_NODE_WAIT_FOR_MAX]; /* comma-separated nodes to wait for, "" none */
    double start_timeout_s;          /* how long to wait for them */
    int mode;                        /* plant_mode_t */
    double lockstep_timeout_s;       /* lockstep: re-send sensor(k) after this wall time */
    int lockstep_max_retries;        /* then give up with a fault */
    double command_timeout_s;        /* real time: no valid command for this long -> timeout */
    int command_timeout_action;      /* plant_timeout_action_t */
    int realtime_priority;           /* real time: SCHED_FIFO priority 1..99; 0: do not ask */
    bool lock_memory;                /* real time: mlockall(MCL_CURRENT | MCL_FUTURE) */
    plant_fmu_config_t fmu;          /* [fmu]: the actuator from a co-simulation FMU (file
                                        "": the built-in model); a relative file is taken
                                        from the folder of the INI that names it */
} plant_node_config_t;

void plant_node_config_default(plant_node_config_t *cfg);

/* Sections [run] and [fmu]: 0 ok, -1 with "file:line: why" in why. */
int plant_node_config_load(const char *path, plant_node_config_t *cfg, char *why, size_t why_bytes);
/* The [run] key table, for options that set the same keys (pea_cli_set). */
const pea_ini_key_t *plant_node_config_keys(size_t *n_keys);
/* 0 ok, -1 with a one-line reason in why. */
int plant_node_config_check(const plant_node_config_t *cfg, char *why, size_t why_bytes);

/* What a real-time run counted (also in its run_complete event). */
typedef struct {
    int64_t samples;
    int64_t late_samples;            /* command for k not there by deadline k+1 */
    int64_t overruns;                /* the plant itself finished a sample after its deadline */
    int64_t stalls;                  /* it stood still longer than command_timeout_s: schedule restarted */
    int64_t command_timeouts;        /* times a command timeout began */
    int64_t timeout_samples;         /* samples integrated while timed out */
    int64_t refused_commands;        /* non-finite */
    int64_t stale_commands;          /* for another sample, or duplicates */
    int64_t resends;                 /* lockstep re-sends */
    int64_t logger_waits;            /* lockstep: waits (up to 10 ms each) for the logger to catch up */
    int64_t clamped_low, clamped_high; /* channel samples whose command was below / above the amplifier
                                          range */
} plant_node_stats_t;

/* Runs to completion. 0 when the run completed, 1 when stopped by a signal
 * (*stop set), negative on a fault (an event says why). stats may be NULL. */
int plant_node_run(const plant_node_config_t *cfg, const plant_config_t *plant_cfg,
                   pea_node_t *node, volatile sig_atomic_t *stop, plant_node_stats_t *stats);

/* plant_node_run that accepts only commands signed with auth's key and newer than the
 * last from their sender (pea_auth.h); auth NULL accepts unsigned ones, as
 * plant_node_run. auth_stats (may be NULL) gets what the check decided. */
int plant_node_run_auth(const plant_node_config_t *cfg, const plant_config_t *plant_cfg, pea_node_t *node,
                        pea_auth_t *auth, volatile sig_atomic_t *stop, plant_node_stats_t *stats_out,
                        pea_auth_stats_t *auth_stats);

#endif
