/* logger: records every LCM channel matching a regex into LCM event logs (LCM's own
 * format: lcm-logplayer, lcm-spy and Python lcm.EventLog read them).
 *
 * Threads: the caller's thread runs LCM (lcm_handle); its handler only counts seq
 * gaps per (channel, source) (streams.h) and copies the message into a bounded
 * write queue (write_queue.h) allocated at start: when the queue is full the
 * message is dropped and counted, the LCM thread never waits. A writer thread
 * moves the queue into the file (log_file.h), write(2)s it and fdatasyncs every
 * flush_interval_s, and rotates by size or on request (SIGHUP in the node).
 *
 * In the log: first in every file a metadata event (channel <prefix>LOG_METADATA,
 * type pea.event_t, code "log_metadata", text "key=value" lines: git revision,
 * host, config, file part); then every message received; PEA_LOGGER_STATUS every
 * status_period_s, after every LOGGER_PROGRESS_MESSAGES messages received (the
 * progress a lockstep plant paces itself by: plant_node.h) and at the end, written
 * into the log by the logger itself and published (its own loopback copy is not
 * recorded twice). Besides the per-stream seq gaps (streams.h), the status counts
 * the logger's own losses (queue_dropped, too_large_dropped, write_lost,
 * events_deleted in parts_deleted files), what it would not record (refused) or
 * track (untracked beyond max_streams), seq_jumps, and the malformed datagrams its
 * socket read (rx_bad, rx_fragments_inconsistent: pea_node_rx_stats).
 *
 * Crash behaviour: SIGKILL loses what was not yet write(2)n, at most one flush
 * interval (plus the queue); files always end on whole events except a write
 * torn by the kill itself, which LCM's readers stop before. Disk full: the file is
 * cut back to its last whole event and closed, then per on_disk_full the logger
 * either stops (LOGGER_E_DISK_FULL) or deletes its oldest part and goes on in a
 * new one (counting the events lost, so the run ends LOGGER_E_LOST).
 * SIGINT/SIGTERM: drain, final status, close.
 *
 * Never recorded, counted in the status (refused): a message whose channel no LCM
 * log reader accepts (empty, over 63 bytes): one would stop every reader there. */
#ifndef PEA_LOGGER_H
#define PEA_LOGGER_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pea_node.h"

#define LOGGER_PATH_MAX 4096
#define LOGGER_PROGRESS_MESSAGES 512

typedef enum {
    LOGGER_OK = 0,
    LOGGER_E_ARG = -1,        /* bad configuration */
    LOGGER_E_SETUP = -2,      /* no memory, LCM subscription, thread */
    LOGGER_E_OPEN = -3,       /* the log file could not be created */
    LOGGER_E_DISK_FULL = -4,  /* no space left (and no part left to rotate away) */
    LOGGER_E_IO = -5,         /* another write or sync error */
    LOGGER_E_LOST = -6,       /* closed cleanly, but received events are not in the log
                                 (queue full, too large, write lost, files deleted) */
    LOGGER_E_TWO_SENDERS = -7, /* the log is complete, but PEA_COMMAND or PEA_SENSOR had two
                                  senders at once (pea_guard.h): the run it records failed */
} logger_error_t;

typedef enum { LOGGER_DISK_FULL_EXIT = 0, LOGGER_DISK_FULL_ROTATE = 1 } logger_disk_full_t;

typedef struct {
    char output_path[LOGGER_PATH_MAX]; /* strftime pattern of the file names (log_file.h) */
    char channels_regex[256];
    bool exit_after_run;               /* stop when plant_sim reports run_complete */
    double status_period_s;
    double drain_quiet_s;      /* on stop: close after this long without traffic */
    double drain_max_s;        /* ... or after this long in all */
    int max_streams;
    int queue_capacity;        /* messages LCM's receive thread may hold for us */
    size_t write_queue_bytes;  /* the logger's own queue to the writer thread */
    double flush_interval_s;   /* write(2) + fdatasync at least this often */
    int64_t max_file_bytes;    /* start a new part at this size; 0: never */
    logger_disk_full_t on_disk_full;
    /* For the metadata event only (the node's main fills them); NULL: "unknown". */
    const char *git_revision;
    const char *host;
    const char *command_line;
    const char *lcm_url;
    int recv_buffer_bytes;     /* requested socket receive buffer */
    int64_t rmem_max_bytes;    /* net.core.rmem_max, -1 unknown */
    /* With a key (NULL: none) the logger signs its heartbeats, events and status, takes
     * run_complete only when signed and fresh, and follows the senders of PEA_COMMAND
     * and PEA_SENSOR among the signed messages only. */
    struct pea_auth *auth;
} logger_config_t;

/* Stop and rotate requests, set by signal handlers. */
typedef struct {
    volatile sig_atomic_t *stop;
    volatile sig_atomic_t *rotate;   /* NULL: none; the logger clears it when served */
} logger_signals_t;

void logger_config_default(logger_config_t *cfg);

/* Records until *stop (or run_complete). Prints a one-line summary and, on error
 * or loss, what went wrong on stderr. Returns 0 or a negative logger_error_t. */
int logger_run(const logger_config_t *cfg, pea_node_t *node, const logger_signals_t *signals);

/* net.core.rmem_max read from path (normally /proc/sys/net/core/rmem_max):
 * bytes, or -1 when it cannot be read. */
int64_t logger_read_rmem_max(const char *path);

#endif
