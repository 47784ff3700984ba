/* log_file: one LCM event log being written, in parts. Events are encoded by LCM's
 * own lcm_eventlog_write_event (so lcm-logplayer, lcm-spy and Python lcm.EventLog
 * read the files) into a memory batch; log_file_commit hands the batch to the file
 * with write(2) and log_file_sync adds fdatasync. A batch holds whole events only,
 * so the file always ends on an event boundary after a commit: when write(2) fails
 * part way (ENOSPC, EDQUOT, EIO) the file is truncated back to the end of the last
 * committed batch and stays valid; the batch is kept for a retry (after making
 * room) until log_file_discard or log_file_close, which count its events lost.
 *
 * File names: path_pattern is expanded by strftime(3) at each open (local time);
 * part 0 is the expansion itself, part k > 0 inserts "_k" (3 digits at least)
 * before the extension: out/pea-20260509-101500.lcmlog, ...-101730_001.lcmlog;
 * byte order of the names is part order (up to 999 parts in one second).
 * The names of the last LOG_FILE_PARTS_KEPT parts are kept so that the oldest can
 * be deleted (log_file_delete_oldest) when the disk is full and rotation is wanted.
 *
 * Allocation only in create; write/commit/sync/open never allocate.
 * Return codes: 0 ok, negative log_file_error_t (log_file_errno says why). */
#ifndef PEA_LOG_FILE_H
#define PEA_LOG_FILE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <sys/types.h>

#define LOG_FILE_PATH_MAX 4096
#define LOG_FILE_PARTS_KEPT 64

typedef enum {
    LOG_FILE_OK = 0,
    LOG_FILE_E_ARG = -1,
    LOG_FILE_E_OPEN = -3,    /* the file could not be created */
    LOG_FILE_E_FULL = -4,    /* ENOSPC or EDQUOT: no room on the file system */
    LOG_FILE_E_IO = -5,      /* another write, sync or truncate error */
    LOG_FILE_E_CLOSED = -6,  /* no file open */
} log_file_error_t;

/* The system calls on the file, injectable so that tests can fail them. */
typedef struct {
    ssize_t (*pwrite)(int fd, const void *buf, size_t bytes, off_t offset, void *user);
    int (*fdatasync)(int fd, void *user);
    void *user;
} log_file_io_t;

typedef struct {
    const char *path_pattern;  /* strftime pattern of the file names; copied */
    int64_t max_file_bytes;    /* log_file_wants_rotation once a part reaches this; 0 never */
    size_t batch_bytes;        /* log_file_write commits once the batch holds this much */
    size_t max_event_bytes;    /* largest channel + payload accepted */
    log_file_io_t io;          /* NULL members: pwrite(2), fdatasync(2) */
} log_file_config_t;

typedef struct log_file log_file_t;

void log_file_config_default(log_file_config_t *cfg);
/* NULL on failure (a path pattern empty or too long, a size out of range, io with one
 * of its two calls, no memory), with a one-line reason in why (may be NULL). */
log_file_t *log_file_create(const log_file_config_t *cfg, char *why, size_t why_bytes);
/* Commits, syncs and closes the open part (errors ignored: call log_file_close
 * first to see them), then frees. NULL-tolerant. */
void log_file_destroy(log_file_t *lf);

/* Opens the next part (part 0 first), named from the pattern at wall_s (seconds
 * since the epoch). The previous part must be closed. */
int log_file_open_next(log_file_t *lf, int64_t wall_s);
/* Commits, fdatasyncs and closes the open part; a batch that cannot be written
 * is discarded (counted lost) and the error returned. */
int log_file_close(log_file_t *lf);

/* True when LCM's log readers (lcm_eventlog_read_next_event, lcm-logplayer's
 * publish) accept an event on channel: 1 to LCM_MAX_CHANNEL_NAME_LENGTH bytes. */
bool log_file_channel_ok(const char *channel);

/* Appends one event to the batch (LOG_FILE_E_ARG for a channel that is not
 * log_file_channel_ok: the file never holds an event its readers stop at); commits first when the batch is full. An error
 * of that commit is returned (the new event is then not written either). */
int log_file_write(log_file_t *lf, int64_t timestamp_us, const char *channel,
                   const void *data, size_t data_bytes);
int log_file_commit(log_file_t *lf);
/* Drops the batch (after a failed commit), counting its events lost. */
void log_file_discard(log_file_t *lf);
int log_file_sync(log_file_t *lf);   /* commit + fdatasync */

/* Deletes the oldest closed part still remembered; 0 done, LOG_FILE_E_ARG when
 * there is none (only the open part, or nothing). Its events are counted deleted:
 * they were in the log and are lost. */
int log_file_delete_oldest(log_file_t *lf);

bool log_file_is_open(const log_file_t *lf);
bool log_file_wants_rotation(const log_file_t *lf);
const char *log_file_path(const log_file_t *lf);      /* open or last part */
int log_file_part(const log_file_t *lf);              /* index of the open or last part */
int log_file_errno(const log_file_t *lf);             /* errno of the last error, 0 none */
int64_t log_file_events_committed(const log_file_t *lf); /* in all parts, since create */
int64_t log_file_bytes_committed(const log_file_t *lf);  /* file bytes, all parts */
int64_t log_file_part_bytes(const log_file_t *lf);       /* committed bytes of the open part */
int64_t log_file_payload_bytes_committed(const log_file_t *lf); /* LCM payloads only */
int64_t log_file_events_lost(const log_file_t *lf);      /* discarded batches, and an event
                                                            whose write found the batch full
                                                            and could not commit it */
int64_t log_file_events_pending(const log_file_t *lf);   /* in the batch, not yet committed */
int log_file_parts_deleted(const log_file_t *lf);        /* by log_file_delete_oldest */
int64_t log_file_events_deleted(const log_file_t *lf);   /* committed events in those parts */

#endif
