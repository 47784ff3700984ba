/* fopencookie needs _GNU_SOURCE: defined for the whole project (CMakeLists.txt). */
#include "log_file.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <lcm/eventlog.h>
#include <lcm/lcm.h>

/* LCM event framing (lcm/eventlog.c): sync word (4 bytes), eventnum and timestamp
 * (8 each), channel length and data length (4 each), then channel and data. */
enum { EVENT_HEADER_BYTES = 28, STDIO_BUFFER_BYTES = 65536 };

struct log_file {
    log_file_config_t cfg;
    char pattern[LOG_FILE_PATH_MAX];
    char path[LOG_FILE_PATH_MAX];
    int fd;
    int part;                 /* index of the open or last part; -1 before the first */
    /* The batch: LCM's writer formats into a stdio stream whose cookie copies into
     * this buffer, so an event boundary is known after each fflush. */
    FILE *stream;
    char *stdio_buffer;
    uint8_t *batch;
    size_t batch_capacity;
    size_t batch_used;
    lcm_eventlog_t eventlog;  /* public LCM struct: f + eventcount */
    int64_t pending_events;
    int64_t pending_payload_bytes;
    int64_t payload_bytes_committed;
    int64_t part_bytes;
    int64_t bytes_committed;
    int64_t events_committed;
    int64_t events_lost;
    int last_errno;
    char (*parts)[LOG_FILE_PATH_MAX]; /* ring of the last part names, oldest first */
    int64_t *parts_first_event;       /* ... and events_committed when each was opened */
    int parts_first;
    int parts_count;
    int parts_deleted;
    int64_t events_deleted;
};

static ssize_t default_pwrite(int fd, const void *buf, size_t bytes, off_t offset, void *user)
{
    (void)user;
    return pwrite(fd, buf, bytes, offset);
}
static int default_fdatasync(int fd, void *user)
{
    (void)user;
    return fdatasync(fd);
}

void log_file_config_default(log_file_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->path_pattern = "pea-%Y%m%d-%H%M%S.lcmlog";
    cfg->batch_bytes = 1 << 20;
    cfg->max_event_bytes = 4 << 20;
}

static ssize_t cookie_write(void *cookie, const char *buf, size_t bytes)
{
    log_file_t *lf = cookie;
    if (bytes > lf->batch_capacity - lf->batch_used) {
        errno = ENOBUFS; /* cannot happen: log_file_write commits before an event that does not fit */
        return -1;
    }
    memcpy(lf->batch + lf->batch_used, buf, bytes);
    lf->batch_used += bytes;
    return (ssize_t)bytes;
}

log_file_t *log_file_create(const log_file_config_t *cfg, char *why, size_t why_bytes)
{
    log_file_t *lf = NULL;
    if (!cfg->path_pattern || !cfg->path_pattern[0] || strlen(cfg->path_pattern) >= LOG_FILE_PATH_MAX - 16) {
        snprintf(why, why_bytes, "log_file: bad output name '%.200s': 1 to %d characters",
                 cfg->path_pattern ? cfg->path_pattern : "", LOG_FILE_PATH_MAX - 17);
        goto fail;
    }
    if (cfg->batch_bytes < 1 || cfg->max_event_bytes < 1 || cfg->max_file_bytes < 0 ||
        !!cfg->io.pwrite != !!cfg->io.fdatasync) {
        snprintf(why, why_bytes, "log_file: needs batch_bytes (%zu) and max_event_bytes (%zu) >= 1, "
                 "max_file_bytes (%lld) >= 0, io.pwrite and io.fdatasync both set or neither",
                 cfg->batch_bytes, cfg->max_event_bytes, (long long)cfg->max_file_bytes);
        goto fail;
    }
    lf = calloc(1, sizeof *lf);
    if (!lf)
        goto no_memory;
    lf->fd = -1;
    lf->part = -1;
    lf->cfg = *cfg;
    snprintf(lf->pattern, sizeof lf->pattern, "%s", cfg->path_pattern);
    lf->cfg.path_pattern = lf->pattern;
    lf->batch_capacity = cfg->batch_bytes + cfg->max_event_bytes + EVENT_HEADER_BYTES;
    lf->batch = malloc(lf->batch_capacity);
    lf->stdio_buffer = malloc(STDIO_BUFFER_BYTES);
    lf->parts = calloc(LOG_FILE_PARTS_KEPT, sizeof *lf->parts);
    lf->parts_first_event = calloc(LOG_FILE_PARTS_KEPT, sizeof *lf->parts_first_event);
    if (!lf->batch || !lf->stdio_buffer || !lf->parts || !lf->parts_first_event)
        goto no_memory;
    lf->stream = fopencookie(lf, "w", (cookie_io_functions_t){.write = cookie_write});
    if (!lf->stream || setvbuf(lf->stream, lf->stdio_buffer, _IOFBF, STDIO_BUFFER_BYTES) != 0)
        goto no_memory;   /* glibc's fopencookie and setvbuf fail only for want of memory */
    lf->eventlog.f = lf->stream;
    return lf;
no_memory:
    snprintf(why, why_bytes, "log_file: out of memory (a batch of %zu bytes)", cfg->batch_bytes);
fail:
    log_file_destroy(lf);
    return NULL;
}

void log_file_destroy(log_file_t *lf)
{
    if (!lf)
        return;
    if (lf->fd >= 0)
        log_file_close(lf);
    if (lf->stream)
        fclose(lf->stream);
    free(lf->stdio_buffer);
    free(lf->batch);
    free(lf->parts);
    free(lf->parts_first_event);
    free(lf);
}

/* pattern expanded at wall_s, "_NNN" before the extension for parts after the first:
 * '_' sorts after '.', so that byte order of the names (sorted(), LC_ALL=C ls) is
 * part order also for parts opened in the same second as part 0 ("run.lcmlog",
 * "run_001.lcmlog"; ".001" sorted before it). */
static int make_name(const log_file_t *lf, int part, int64_t wall_s, char *out, size_t out_bytes)
{
    time_t t = (time_t)wall_s;
    struct tm tm;
    char expanded[LOG_FILE_PATH_MAX];
    if (!localtime_r(&t, &tm) || strftime(expanded, sizeof expanded, lf->pattern, &tm) == 0)
        return LOG_FILE_E_ARG;
    if (part == 0) {
        if ((size_t)snprintf(out, out_bytes, "%s", expanded) >= out_bytes)
            return LOG_FILE_E_ARG;
        return LOG_FILE_OK;
    }
    const char *slash = strrchr(expanded, '/');
    const char *dot = strrchr(slash ? slash + 1 : expanded, '.');
    int stem = dot ? (int)(dot - expanded) : (int)strlen(expanded);
    if ((size_t)snprintf(out, out_bytes, "%.*s_%03d%s", stem, expanded, part, dot ? dot : "") >= out_bytes)
        return LOG_FILE_E_ARG;
    return LOG_FILE_OK;
}

int log_file_open_next(log_file_t *lf, int64_t wall_s)
{
    if (lf->fd >= 0)
        return LOG_FILE_E_ARG;
    char name[LOG_FILE_PATH_MAX];
    int rc = make_name(lf, lf->part + 1, wall_s, name, sizeof name);
    if (rc != LOG_FILE_OK)
        return rc;
    int fd;
    do
        fd = open(name, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    while (fd < 0 && errno == EINTR);
    if (fd < 0) {
        lf->last_errno = errno;
        return LOG_FILE_E_OPEN;
    }
    lf->fd = fd;
    lf->part++;
    snprintf(lf->path, sizeof lf->path, "%s", name);
    lf->part_bytes = 0;
    lf->batch_used = 0;
    lf->pending_events = 0;
    lf->pending_payload_bytes = 0;
    lf->eventlog.eventcount = 0; /* eventnum restarts in every file, as lcm-logger's do */
    if (lf->parts_count == LOG_FILE_PARTS_KEPT) { /* forget the oldest name */
        lf->parts_first = (lf->parts_first + 1) % LOG_FILE_PARTS_KEPT;
        lf->parts_count--;
    }
    int slot = (lf->parts_first + lf->parts_count) % LOG_FILE_PARTS_KEPT;
    snprintf(lf->parts[slot], LOG_FILE_PATH_MAX, "%s", name);
    lf->parts_first_event[slot] = lf->events_committed;
    lf->parts_count++;
    return LOG_FILE_OK;
}

static int error_code(int err) { return (err == ENOSPC || err == EDQUOT) ? LOG_FILE_E_FULL : LOG_FILE_E_IO; }

int log_file_commit(log_file_t *lf)
{
    if (lf->fd < 0)
        return LOG_FILE_E_CLOSED;
    if (lf->batch_used == 0)
        return LOG_FILE_OK;
    size_t done = 0;
    while (done < lf->batch_used) {
        off_t at = (off_t)(lf->part_bytes + (int64_t)done);
        ssize_t n = lf->cfg.io.pwrite
                        ? lf->cfg.io.pwrite(lf->fd, lf->batch + done, lf->batch_used - done, at, lf->cfg.io.user)
                        : default_pwrite(lf->fd, lf->batch + done, lf->batch_used - done, at, NULL);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            int err = n < 0 ? errno : ENOSPC;
            lf->last_errno = err;
            /* Cut the partial batch off: the file ends on the last whole event. The
             * batch stays, for a retry once there is room, or log_file_discard. */
            int trc;
            do
                trc = ftruncate(lf->fd, (off_t)lf->part_bytes);
            while (trc != 0 && errno == EINTR);
            if (trc != 0)
                return LOG_FILE_E_IO;
            return error_code(err);
        }
        done += (size_t)n;
    }
    lf->part_bytes += (int64_t)lf->batch_used;
    lf->bytes_committed += (int64_t)lf->batch_used;
    lf->events_committed += lf->pending_events;
    lf->payload_bytes_committed += lf->pending_payload_bytes;
    lf->pending_events = 0;
    lf->pending_payload_bytes = 0;
    lf->batch_used = 0;
    return LOG_FILE_OK;
}

int log_file_sync(log_file_t *lf)
{
    int rc = log_file_commit(lf);
    if (rc != LOG_FILE_OK)
        return rc;
    int src;
    do
        src = lf->cfg.io.fdatasync ? lf->cfg.io.fdatasync(lf->fd, lf->cfg.io.user) : default_fdatasync(lf->fd, NULL);
    while (src != 0 && errno == EINTR);
    if (src != 0) {
        lf->last_errno = errno;
        return error_code(errno);
    }
    return LOG_FILE_OK;
}

void log_file_discard(log_file_t *lf)
{
    lf->events_lost += lf->pending_events;
    lf->pending_events = 0;
    lf->pending_payload_bytes = 0;
    lf->batch_used = 0;
}

int log_file_close(log_file_t *lf)
{
    if (lf->fd < 0)
        return LOG_FILE_E_CLOSED;
    int rc = log_file_sync(lf);
    log_file_discard(lf); /* what a failed sync left in the batch */
    if (close(lf->fd) != 0 && rc == LOG_FILE_OK) {
        lf->last_errno = errno;
        rc = LOG_FILE_E_IO;
    }
    lf->fd = -1;
    return rc;
}

int log_file_write(log_file_t *lf, int64_t timestamp_us, const char *channel, const void *data,
                   size_t data_bytes)
{
    if (lf->fd < 0)
        return LOG_FILE_E_CLOSED;
    if (!log_file_channel_ok(channel))
        return LOG_FILE_E_ARG;
    size_t channel_bytes = strlen(channel);
    if (channel_bytes + data_bytes > lf->cfg.max_event_bytes || data_bytes > INT32_MAX)
        return LOG_FILE_E_ARG;
    size_t event_bytes = EVENT_HEADER_BYTES + channel_bytes + data_bytes;
    if (lf->batch_used + event_bytes > lf->batch_capacity) {
        int rc = log_file_commit(lf);
        if (rc != LOG_FILE_OK) {
            lf->events_lost++; /* this one too */
            return rc;
        }
    }
    lcm_eventlog_event_t ev = {
        .timestamp = timestamp_us,
        .channellen = (int32_t)channel_bytes,
        .datalen = (int32_t)data_bytes,
        .channel = (char *)channel,
        .data = (void *)data,
    };
    size_t before = lf->batch_used;
    if (lcm_eventlog_write_event(&lf->eventlog, &ev) != 0 || fflush(lf->stream) != 0 ||
        lf->batch_used - before != event_bytes) {
        clearerr(lf->stream);
        lf->batch_used = before;
        lf->last_errno = ENOBUFS;
        return LOG_FILE_E_IO;
    }
    lf->pending_events++;
    lf->pending_payload_bytes += (int64_t)data_bytes;
    return lf->batch_used >= lf->cfg.batch_bytes ? log_file_commit(lf) : LOG_FILE_OK;
}

bool log_file_channel_ok(const char *channel)
{
    size_t n = strnlen(channel, LCM_MAX_CHANNEL_NAME_LENGTH + 1);
    return n >= 1 && n <= LCM_MAX_CHANNEL_NAME_LENGTH;
}

int log_file_delete_oldest(log_file_t *lf)
{
    int closed = lf->parts_count - (lf->fd >= 0 ? 1 : 0);
    if (closed <= 0)
        return LOG_FILE_E_ARG;
    const char *oldest = lf->parts[lf->parts_first];
    int rc = unlink(oldest) == 0 || errno == ENOENT ? LOG_FILE_OK : LOG_FILE_E_IO;
    if (rc != LOG_FILE_OK) {
        lf->last_errno = errno;
    } else {
        /* A closed part is followed in the ring by the next one opened. */
        int next = (lf->parts_first + 1) % LOG_FILE_PARTS_KEPT;
        lf->parts_deleted++;
        lf->events_deleted += lf->parts_first_event[next] - lf->parts_first_event[lf->parts_first];
    }
    lf->parts_first = (lf->parts_first + 1) % LOG_FILE_PARTS_KEPT;
    lf->parts_count--;
    return rc;
}

bool log_file_is_open(const log_file_t *lf) { return lf->fd >= 0; }
bool log_file_wants_rotation(const log_file_t *lf)
{
    return lf->fd >= 0 && lf->cfg.max_file_bytes > 0 &&
           lf->part_bytes + (int64_t)lf->batch_used >= lf->cfg.max_file_bytes;
}
const char *log_file_path(const log_file_t *lf) { return lf->path; }
int log_file_part(const log_file_t *lf) { return lf->part; }
int log_file_errno(const log_file_t *lf) { return lf->last_errno; }
int64_t log_file_events_committed(const log_file_t *lf) { return lf->events_committed; }
int64_t log_file_bytes_committed(const log_file_t *lf) { return lf->bytes_committed; }
int64_t log_file_part_bytes(const log_file_t *lf) { return lf->part_bytes; }
int64_t log_file_events_lost(const log_file_t *lf) { return lf->events_lost; }
int64_t log_file_events_pending(const log_file_t *lf) { return lf->pending_events; }
int log_file_parts_deleted(const log_file_t *lf) { return lf->parts_deleted; }
int64_t log_file_events_deleted(const log_file_t *lf) { return lf->events_deleted; }
int64_t log_file_payload_bytes_committed(const log_file_t *lf) { return lf->payload_bytes_committed; }
