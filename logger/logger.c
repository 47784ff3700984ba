#include "logger.h"

#include <errno.h>
#include <inttypes.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <pea/pea_event_t.h>
#include <pea/pea_logger_status_t.h>

#include <lcm/lcm.h>

#include "log_file.h"
#include "pea_guard.h"
#include "pea_wire.h"
#include "streams.h"
#include "write_queue.h"

enum {
    METADATA_TEXT_BYTES = 8192,
    METADATA_BUFFER_BYTES = 16384,
    STATUS_MAX_LISTED = 256,
    WRITER_BATCH_RECORDS = 1024, /* records moved between checks of the clock */
    WRITER_IDLE_US = 1000,       /* sleep of the writer thread on an empty queue */
};

void logger_config_default(logger_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    snprintf(cfg->output_path, sizeof cfg->output_path, "out/logs/pea-%%Y%%m%%d-%%H%%M%%S.lcmlog");
    snprintf(cfg->channels_regex, sizeof cfg->channels_regex, ".*");
    cfg->status_period_s = 1.0;
    cfg->drain_quiet_s = 0.3;
    cfg->drain_max_s = 3.0;
    cfg->max_streams = 256;
    cfg->queue_capacity = 1 << 20;
    cfg->write_queue_bytes = (size_t)64 << 20;
    cfg->flush_interval_s = 0.1; /* lcm-logger's default flush interval, 100 ms */
    cfg->max_file_bytes = 0;
    cfg->on_disk_full = LOGGER_DISK_FULL_EXIT;
    cfg->rmem_max_bytes = -1;
}

typedef struct {
    const logger_config_t *cfg;
    pea_node_t *node;
    write_queue_t *queue;
    log_file_t *file;
    stream_table_t *streams;
    char metadata_channel[PEA_CHANNEL_NAME_MAX + 16];
    const char *status_channel;
    char *metadata_text;      /* the fixed part; per-file lines appended at each open */
    size_t metadata_fixed_bytes;
    uint8_t *metadata_buffer;
    int64_t last_traffic_us;
    int64_t received_since_status;   /* messages handled since the last PEA_LOGGER_STATUS */
    int64_t refused;                 /* messages not recordable (log_file_channel_ok) */
    bool refusal_told, table_full_told; /* the first of each is told in an event */
    bool run_complete;
    pea_guard_t event_guard;                 /* run_complete must be authentic */
    pea_guard_t command_guard, sensor_guard; /* one sender each (pea_guard.h) */
    /* Writer thread <-> LCM thread. */
    pthread_t writer;
    bool writer_started;
    atomic_int writer_stop;       /* LCM thread: drain the queue, close, exit */
    atomic_int rotate_requests;   /* LCM thread: SIGHUP count */
    atomic_int writer_error;      /* writer: a log_file_error_t that stopped it */
    atomic_int writer_done;
    _Atomic int64_t events_written;
    _Atomic int64_t payload_bytes_written;
    _Atomic int64_t events_lost;
    _Atomic int64_t events_deleted;
    atomic_int parts_deleted;
    pthread_mutex_t path_lock;    /* guards current_path and current_part (rotations are rare) */
    char current_path[LOGGER_PATH_MAX];
    int32_t current_part;         /* rotation part of current_path, from 0 */
} logger_t;

/* ---- writer thread ---------------------------------------------------------- */

static int64_t wall_us(void) { return pea_wall_us(); }

/* Opens the next part and writes the metadata event first in it. */
static int open_part(logger_t *lg)
{
    int rc = log_file_open_next(lg->file, wall_us() / 1000000);
    if (rc != LOG_FILE_OK)
        return rc;
    pthread_mutex_lock(&lg->path_lock);
    snprintf(lg->current_path, sizeof lg->current_path, "%s", log_file_path(lg->file));
    lg->current_part = (int32_t)log_file_part(lg->file);
    pthread_mutex_unlock(&lg->path_lock);
    int64_t now_us = wall_us();
    time_t now_s = (time_t)(now_us / 1000000);
    struct tm tm;
    char started[32] = "unknown";
    if (gmtime_r(&now_s, &tm))
        strftime(started, sizeof started, "%Y-%m-%dT%H:%M:%SZ", &tm);
    char *text = lg->metadata_text;
    snprintf(text + lg->metadata_fixed_bytes, METADATA_TEXT_BYTES - lg->metadata_fixed_bytes,
             "file=%s\nfile_part=%d\nfile_opened_utc=%s\n", log_file_path(lg->file), log_file_part(lg->file),
             started);
    pea_event_t ev = {
        .utime = now_us,
        .seq = log_file_part(lg->file),
        .source_id = pea_node_source_id(lg->node),
        .node = (char *)pea_node_name(lg->node),
        .severity = PEA_SEV_INFO,
        .code = "log_metadata",
        .text = text,
        .sample_index = -1,
    };
    int n = pea_event_t_encode(lg->metadata_buffer, 0, METADATA_BUFFER_BYTES, &ev);
    if (n < 0)
        return LOG_FILE_E_ARG;
    return log_file_write(lg->file, now_us, lg->metadata_channel, lg->metadata_buffer, (size_t)n);
}

/* A write error: with on_disk_full = rotate, delete this run's oldest part and
 * retry the same batch until it is written or nothing is left to delete. */
static int handle_write_error(logger_t *lg, int rc)
{
    while (rc == LOG_FILE_E_FULL && lg->cfg->on_disk_full == LOGGER_DISK_FULL_ROTATE &&
           log_file_is_open(lg->file) && log_file_delete_oldest(lg->file) == LOG_FILE_OK)
        rc = log_file_sync(lg->file);
    return rc;
}

static int sync_or_make_room(logger_t *lg)
{
    int rc = log_file_sync(lg->file);
    return rc == LOG_FILE_OK ? rc : handle_write_error(lg, rc);
}

static void publish_counters(logger_t *lg)
{
    atomic_store(&lg->events_written, log_file_events_committed(lg->file));
    atomic_store(&lg->payload_bytes_written, log_file_payload_bytes_committed(lg->file));
    atomic_store(&lg->events_lost, log_file_events_lost(lg->file));
    atomic_store(&lg->events_deleted, log_file_events_deleted(lg->file));
    atomic_store(&lg->parts_deleted, log_file_parts_deleted(lg->file));
}

static void sleep_us(int64_t us)
{
    struct timespec ts = {.tv_sec = (time_t)(us / 1000000), .tv_nsec = (long)(us % 1000000) * 1000};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR)
        ;
}

static void *writer_main(void *arg)
{
    logger_t *lg = arg;
    const int64_t flush_us = (int64_t)(lg->cfg->flush_interval_s * 1e6);
    int64_t next_flush_us = pea_monotonic_us() + flush_us;
    int rotations_done = 0;
    bool part_has_records = false; /* besides its metadata event */
    int rc = LOG_FILE_OK;
    for (;;) {
        int moved = 0;
        write_queue_record_t rec;
        while (moved < WRITER_BATCH_RECORDS && write_queue_peek(lg->queue, &rec)) {
            rc = log_file_write(lg->file, rec.timestamp_us, rec.channel, rec.data, (size_t)rec.data_bytes);
            write_queue_pop(lg->queue);
            moved++;
            part_has_records = true;
            if (rc != LOG_FILE_OK && (rc = handle_write_error(lg, rc)) != LOG_FILE_OK)
                goto failed;
            /* A part ends with the event that brings it to max_file_bytes, not up to a
             * batch of records (up to 1024 messages of any size) later. */
            if (log_file_wants_rotation(lg->file))
                break;
        }
        /* By size only once the part holds a record: a metadata event alone at or above
         * max_file_bytes would otherwise open a new part every round, even when idle. */
        int wanted = atomic_load(&lg->rotate_requests);
        if (wanted != rotations_done || (part_has_records && log_file_wants_rotation(lg->file))) {
            rotations_done = wanted;
            if ((rc = sync_or_make_room(lg)) != LOG_FILE_OK || (rc = log_file_close(lg->file)) != LOG_FILE_OK ||
                (rc = open_part(lg)) != LOG_FILE_OK)
                goto failed;
            part_has_records = false;
        }
        int64_t now_us = pea_monotonic_us();
        if (now_us >= next_flush_us) {
            next_flush_us = now_us + flush_us;
            if ((rc = sync_or_make_room(lg)) != LOG_FILE_OK)
                goto failed;
        }
        publish_counters(lg);
        if (moved == 0) {
            /* Stop only on a queue found empty after the stop was seen: what the LCM
             * thread pushed before setting it (the final status) may have come between
             * this round's last peek and the load of the flag. */
            if (atomic_load(&lg->writer_stop)) {
                if (!write_queue_peek(lg->queue, &rec))
                    break;
                continue;
            }
            sleep_us(WRITER_IDLE_US);
        }
    }
    if ((rc = sync_or_make_room(lg)) != LOG_FILE_OK || (rc = log_file_close(lg->file)) != LOG_FILE_OK)
        goto failed;
    publish_counters(lg);
    atomic_store(&lg->writer_done, 1);
    return NULL;
failed:
    if (log_file_is_open(lg->file))
        log_file_close(lg->file);
    publish_counters(lg);
    atomic_store(&lg->writer_error, rc);
    atomic_store(&lg->writer_done, 1);
    return NULL;
}

/* ---- LCM thread ------------------------------------------------------------- */

static int32_t read_source_id(const uint8_t *p)
{
    return (int32_t)(((uint32_t)p[24] << 24) | ((uint32_t)p[25] << 16) | ((uint32_t)p[26] << 8) | p[27]);
}

static void on_message(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    logger_t *lg = user;
    lg->last_traffic_us = pea_monotonic_us();
    /* Our own status is written into the log directly; skip its loopback copy. */
    if (rbuf->data_size >= 28 && strcmp(channel, lg->status_channel) == 0 &&
        read_source_id(rbuf->data) == pea_node_source_id(lg->node))
        return;
    /* A datagram with an empty channel would be an event every LCM log reader stops
     * at, hiding the rest of the log: refused, counted, told once. */
    if (!log_file_channel_ok(channel)) {
        if (lg->refused++ == 0)
            pea_node_event(lg->node, PEA_SEV_WARNING, "message_refused", -1,
                           "a message on a channel of %zu bytes (LCM logs take 1 to %d) was not recorded; "
                           "PEA_LOGGER_STATUS counts them (refused)",
                           strnlen(channel, LCM_MAX_CHANNEL_NAME_LENGTH + 1), LCM_MAX_CHANNEL_NAME_LENGTH);
        return;
    }
    if (stream_table_observe(lg->streams, channel, rbuf->data, rbuf->data_size) == 2 && !lg->table_full_told) {
        lg->table_full_told = true;
        pea_node_event(lg->node, PEA_SEV_WARNING, "stream_table_full", -1,
                       "%d (channel, source) streams tracked, %s from source %d is not: its seq gaps are not "
                       "counted; PEA_LOGGER_STATUS counts such messages (untracked)",
                       stream_table_capacity(lg->streams), channel, (int)read_source_id(rbuf->data));
    }
    pea_guard_t *one_sender = strcmp(channel, pea_node_channel(lg->node, PEA_CH_COMMAND)) == 0 ? &lg->command_guard
                              : strcmp(channel, pea_node_channel(lg->node, PEA_CH_SENSOR)) == 0 ? &lg->sensor_guard
                                                                                                 : NULL;
    if (one_sender) /* everything is recorded; the guard only follows who sends */
        pea_guard_check(one_sender, channel, rbuf->data, (int)rbuf->data_size, -1);
    lg->received_since_status++;
    write_queue_push(lg->queue, rbuf->recv_utime, channel, rbuf->data, rbuf->data_size);
    if (lg->cfg->exit_after_run && strcmp(channel, pea_node_channel(lg->node, PEA_CH_EVENT)) == 0) {
        pea_event_t ev_msg; /* rare: the decode's allocation is harmless here */
        if (PEA_WIRE_DECODE(pea_event_t, rbuf->data, (int)rbuf->data_size, &ev_msg) >= 0) {
            if (strcmp(ev_msg.node, "plant_sim") == 0 && strcmp(ev_msg.code, "run_complete") == 0 &&
                pea_guard_check(&lg->event_guard, channel, rbuf->data, (int)rbuf->data_size, -1) == PEA_GUARD_ACCEPT)
                lg->run_complete = true;
            pea_event_t_decode_cleanup(&ev_msg);
        }
    }
}

/* Publishes PEA_LOGGER_STATUS and queues the same bytes for the log. */
static int publish_status(logger_t *lg)
{
    int n = stream_table_count(lg->streams);
    if (n > STATUS_MAX_LISTED)
        n = STATUS_MAX_LISTED;
    char *channels[STATUS_MAX_LISTED];
    int32_t sources[STATUS_MAX_LISTED];
    int64_t received[STATUS_MAX_LISTED], gaps[STATUS_MAX_LISTED];
    for (int i = 0; i < n; i++) {
        const stream_stats_t *s = stream_table_get(lg->streams, i);
        channels[i] = (char *)s->channel;
        sources[i] = s->source_id;
        received[i] = s->received;
        gaps[i] = s->gaps;
    }
    const int32_t self = pea_node_source_id(lg->node);
    pea_node_rx_stats_t rx;
    pea_node_rx_stats(lg->node, &rx);
    char path[LOGGER_PATH_MAX];
    pthread_mutex_lock(&lg->path_lock);
    snprintf(path, sizeof path, "%s", lg->current_path);
    const int32_t file_part = lg->current_part;
    pthread_mutex_unlock(&lg->path_lock);
    pea_logger_status_t st = {
        .utime = pea_wall_us(),
        .seq = pea_node_next_seq(lg->node, PEA_CH_LOGGER_STATUS),
        .source_id = self,
        .file_name = path,
        .events_written = atomic_load(&lg->events_written),
        .bytes_written = atomic_load(&lg->payload_bytes_written),
        .queue_dropped = write_queue_dropped_full(lg->queue),
        .too_large_dropped = write_queue_dropped_too_large(lg->queue),
        .write_lost = atomic_load(&lg->events_lost),
        .queue_high_water_bytes = (int64_t)write_queue_high_water_bytes(lg->queue),
        .file_part = file_part,
        .refused = lg->refused,
        .untracked = stream_table_untracked(lg->streams),
        .max_streams = stream_table_capacity(lg->streams),
        .seq_jumps = stream_table_total_jumps(lg->streams),
        .rx_bad = rx.bad,
        .rx_fragments_inconsistent = rx.fragments_inconsistent,
        .parts_deleted = atomic_load(&lg->parts_deleted),
        .events_deleted = atomic_load(&lg->events_deleted),
        .auth_epoch = lg->cfg->auth ? pea_auth_epoch(lg->cfg->auth) : 0,
        .n_streams = n,
        .channel = channels,
        .stream_source_id = sources,
        .received = received,
        .gaps = gaps,
    };
    lg->received_since_status = 0;
    int capacity;
    void *buffer = pea_node_buffer(lg->node, PEA_CH_LOGGER_STATUS, &capacity);
    int bytes = pea_logger_status_t_encode(buffer, 0, capacity, &st);
    /* Signed with a key: a lockstep plant paces itself by it, the tools judge a run by it. */
    if (bytes < 0 || (lg->cfg->auth && pea_auth_sign(lg->cfg->auth, lg->status_channel, buffer, bytes) != 0))
        return PEA_NODE_E_ENCODE;
    write_queue_push(lg->queue, st.utime, lg->status_channel, buffer, (size_t)bytes);
    return pea_node_send(lg->node, PEA_CH_LOGGER_STATUS, bytes);
}

static int compose_metadata(logger_t *lg)
{
    const logger_config_t *c = lg->cfg;
#define OR_UNKNOWN(s) ((s) && (s)[0] ? (s) : "unknown")
    int n = snprintf(lg->metadata_text, METADATA_TEXT_BYTES,
                     "format=pea-hil logger metadata 1\n"
                     "git_revision=%s\nhost=%s\npid=%ld\ncommand_line=%s\nlcm_url=%s\n"
                     "source_id=%" PRId32 "\nchannels_regex=%s\n"
                     "output_pattern=%s\nflush_interval_s=%g\nmax_file_bytes=%" PRId64 "\n"
                     "on_disk_full=%s\nwrite_queue_bytes=%zu\nlcm_queue_capacity=%d\n"
                     "recv_buffer_bytes=%d\nrmem_max_bytes=%" PRId64 "\nstatus_period_s=%g\n",
                     OR_UNKNOWN(c->git_revision), OR_UNKNOWN(c->host), (long)getpid(),
                     OR_UNKNOWN(c->command_line), OR_UNKNOWN(c->lcm_url), pea_node_source_id(lg->node), c->channels_regex, c->output_path, c->flush_interval_s,
                     c->max_file_bytes, c->on_disk_full == LOGGER_DISK_FULL_ROTATE ? "rotate" : "exit",
                     c->write_queue_bytes, c->queue_capacity, c->recv_buffer_bytes, c->rmem_max_bytes,
                     c->status_period_s);
#undef OR_UNKNOWN
    if (n < 0 || n >= METADATA_TEXT_BYTES - 1024) /* room for the per-file lines */
        return LOGGER_E_ARG;
    lg->metadata_fixed_bytes = (size_t)n;
    return LOGGER_OK;
}

static int validate(const logger_config_t *c)
{
    if (!c->output_path[0] || c->status_period_s <= 0 || c->drain_quiet_s < 0 || c->drain_max_s < 0 ||
        c->max_streams < 1 || c->queue_capacity < 1 || c->write_queue_bytes < 4096 ||
        !(c->flush_interval_s > 0) || c->max_file_bytes < 0)
        return LOGGER_E_ARG;
    return LOGGER_OK;
}

static const char *error_text(int rc)
{
    switch (rc) {
    case LOG_FILE_E_FULL: return "disk full";
    case LOG_FILE_E_OPEN: return "cannot create the file";
    default: return "write error";
    }
}

int logger_run(const logger_config_t *cfg, pea_node_t *node, const logger_signals_t *signals)
{
    int rc = validate(cfg);
    if (rc != LOGGER_OK) {
        fprintf(stderr, "logger: invalid configuration\n");
        return rc;
    }
    rc = LOGGER_E_SETUP;
    logger_t lg = {.cfg = cfg, .node = node};
    bool lock_made = false;
    pea_subscription_t *sub = NULL;
    atomic_init(&lg.writer_stop, 0);
    atomic_init(&lg.rotate_requests, 0);
    atomic_init(&lg.writer_error, 0);
    atomic_init(&lg.writer_done, 0);
    atomic_init(&lg.events_written, 0);
    atomic_init(&lg.payload_bytes_written, 0);
    atomic_init(&lg.events_lost, 0);
    atomic_init(&lg.events_deleted, 0);
    atomic_init(&lg.parts_deleted, 0);
    lg.status_channel = pea_node_channel(node, PEA_CH_LOGGER_STATUS);
    pea_node_set_auth(node, cfg->auth);
    pea_guard_init(&lg.event_guard, &(pea_guard_config_t){
        .node = node, .auth = cfg->auth, .what = "event", .reject_code = "event_rejected",
        .max_age_us = cfg->auth ? pea_auth_max_age_us(cfg->auth) : 0});
    pea_guard_init(&lg.command_guard, &(pea_guard_config_t){.node = node, .auth = cfg->auth, .what = "command",
                                                            .single_sender = true});
    pea_guard_init(&lg.sensor_guard, &(pea_guard_config_t){.node = node, .auth = cfg->auth,
                                                           .what = "sensor sample", .single_sender = true});
    /* <prefix>LOG_METADATA: the event channel's name with its suffix replaced. */
    const char *event_channel = pea_node_channel(node, PEA_CH_EVENT);
    snprintf(lg.metadata_channel, sizeof lg.metadata_channel, "%.*sLOG_METADATA",
             (int)(strlen(event_channel) - strlen("EVENT")), event_channel);
    lg.streams = stream_table_create(cfg->max_streams);
    lg.queue = write_queue_create(cfg->write_queue_bytes);
    lg.metadata_text = malloc(METADATA_TEXT_BYTES);
    lg.metadata_buffer = malloc(METADATA_BUFFER_BYTES);
    if (!lg.streams || !lg.queue || !lg.metadata_text || !lg.metadata_buffer)
        goto done;
    if (pthread_mutex_init(&lg.path_lock, NULL) != 0)
        goto done;
    lock_made = true;
    if ((rc = compose_metadata(&lg)) != LOGGER_OK)
        goto done;
    log_file_config_t fcfg;
    log_file_config_default(&fcfg);
    fcfg.path_pattern = cfg->output_path;
    fcfg.max_file_bytes = cfg->max_file_bytes;
    fcfg.max_event_bytes = write_queue_max_record_bytes(lg.queue) + METADATA_BUFFER_BYTES;
    char why[320];
    lg.file = log_file_create(&fcfg, why, sizeof why);
    rc = LOGGER_E_ARG;
    if (!lg.file) {
        fprintf(stderr, "logger: %s\n", why);
        goto done;
    }
    int ferr;
    if ((ferr = open_part(&lg)) != LOG_FILE_OK || (ferr = log_file_commit(lg.file)) != LOG_FILE_OK) {
        fprintf(stderr, "logger: cannot create '%s': %s\n",
                log_file_path(lg.file)[0] ? log_file_path(lg.file) : cfg->output_path,
                strerror(log_file_errno(lg.file)));
        pea_node_event(node, PEA_SEV_FATAL, "log_open_failed", -1, "cannot create %s: %s", cfg->output_path,
                       strerror(log_file_errno(lg.file)));
        rc = ferr == LOG_FILE_E_FULL ? LOGGER_E_DISK_FULL : LOGGER_E_OPEN;
        goto done;
    }
    rc = LOGGER_E_SETUP;
    if (pthread_create(&lg.writer, NULL, writer_main, &lg) != 0)
        goto done;
    lg.writer_started = true;
    /* Every channel: read from the node's own socket (no LCM reader thread, no pipe, no
     * LCM queue); another regex: through liblcm, whose receive thread drops a message
     * when its subscription queue is full (default 30 messages), so a large one. */
    sub = pea_node_subscribe_all(node, cfg->channels_regex, on_message, &lg, cfg->queue_capacity);
    if (!sub || pea_node_track_peers(node) != 0)
        goto done;
    pea_node_rx_stats_t rx;
    pea_node_rx_stats(node, &rx);
    if (pea_node_direct_active(node) ? rx.recv_buffer_bytes < cfg->recv_buffer_bytes
                                     : cfg->rmem_max_bytes >= 0 && cfg->rmem_max_bytes < cfg->recv_buffer_bytes)
        pea_node_event(node, PEA_SEV_WARNING, "recv_buffer_capped", -1,
                       "socket receive buffer %d bytes requested, the kernel granted %" PRId64
                       " bytes (net.core.rmem_max): bursts beyond it are lost before the logger sees them",
                       cfg->recv_buffer_bytes,
                       pea_node_direct_active(node) ? (int64_t)rx.recv_buffer_bytes : cfg->rmem_max_bytes);
    pea_node_set_state(node, PEA_STATE_READY);
    pea_node_heartbeat(node, PEA_STATE_READY);
    int64_t last_status_us = pea_monotonic_us();
    const int64_t status_period_us = (int64_t)(cfg->status_period_s * 1e6);
    while (!*signals->stop && !lg.run_complete && !atomic_load(&lg.writer_done)) {
        if (pea_node_handle_timeout(node, 100000) < 0)
            goto done;
        pea_node_heartbeat_tick(node, 1000000);
        if (signals->rotate && *signals->rotate) {
            *signals->rotate = 0;
            atomic_fetch_add(&lg.rotate_requests, 1);
        }
        if (pea_monotonic_us() - last_status_us >= status_period_us ||
            lg.received_since_status >= LOGGER_PROGRESS_MESSAGES) {
            last_status_us = pea_monotonic_us();
            publish_status(&lg);
        }
    }
    if (!atomic_load(&lg.writer_done)) {
        /* Drain: keep recording until the network has been quiet for a while. */
        pea_node_set_state(node, PEA_STATE_STOPPING);
        pea_node_heartbeat(node, PEA_STATE_STOPPING);
        int64_t drain_end_us = pea_monotonic_us() + (int64_t)(cfg->drain_max_s * 1e6);
        lg.last_traffic_us = pea_monotonic_us();
        while (pea_monotonic_us() < drain_end_us && !atomic_load(&lg.writer_done) &&
               pea_monotonic_us() - lg.last_traffic_us < (int64_t)(cfg->drain_quiet_s * 1e6))
            if (pea_node_handle_timeout(node, 50000) < 0)
                break;
        /* The final status: the log says what it lost. */
        publish_status(&lg);
    }
    atomic_store(&lg.writer_stop, 1);
    pthread_join(lg.writer, NULL);
    lg.writer_started = false;
    int werr = atomic_load(&lg.writer_error);
    int64_t written = atomic_load(&lg.events_written);
    int64_t not_written = write_queue_pushed(lg.queue) - written;
    if (werr != LOG_FILE_OK) {
        int e = log_file_errno(lg.file);
        fprintf(stderr,
                "logger: %s writing '%s' (%s): stopped. The file is closed and valid: it ends on its last "
                "whole event; %" PRId64 " events are in the log, %" PRId64 " received events are not.\n",
                error_text(werr), log_file_path(lg.file), strerror(e), written, not_written);
        pea_node_set_state(node, PEA_STATE_FAULT);
        pea_node_event(node, PEA_SEV_FATAL, werr == LOG_FILE_E_FULL ? "log_disk_full" : "log_write_failed", -1,
                       "%s writing %s (%s); %" PRId64 " events logged, %" PRId64 " not", error_text(werr),
                       log_file_path(lg.file), strerror(e), written, not_written);
        rc = werr == LOG_FILE_E_FULL ? LOGGER_E_DISK_FULL : LOGGER_E_IO;
        goto done;
    }
    /* Deleted parts (rotate on disk full) held recorded events: data lost like a drop. */
    int64_t deleted = atomic_load(&lg.events_deleted);
    int64_t dropped = write_queue_dropped_full(lg.queue) + write_queue_dropped_too_large(lg.queue) +
                      atomic_load(&lg.events_lost) + deleted;
    pea_node_rx_stats(node, &rx);
    fprintf(stderr,
            "logger: %" PRId64 " events, %" PRId64 " payload bytes in %d file(s), last %s; %" PRId64
            " messages missing (seq gaps) in %d streams; %" PRId64 " dropped by the logger (%" PRId64
            " in %d deleted files); not recorded: %" PRId64 " refused (no valid LCM log channel); %" PRId64
            " untracked (beyond %d streams); %" PRId64 " seq jumps; %" PRId64 " malformed datagrams\n",
            written, atomic_load(&lg.payload_bytes_written), log_file_part(lg.file) + 1, log_file_path(lg.file),
            stream_table_total_gaps(lg.streams), stream_table_count(lg.streams), dropped, deleted,
            atomic_load(&lg.parts_deleted), lg.refused, stream_table_untracked(lg.streams),
            stream_table_capacity(lg.streams), stream_table_total_jumps(lg.streams),
            rx.bad + rx.fragments_inconsistent);
    if (dropped > 0) {
        fprintf(stderr, "logger: FAILED: %" PRId64 " received events are not in the log%s\n", dropped,
                deleted ? " (files deleted to make room count as lost)" : "");
        rc = LOGGER_E_LOST;
        goto done;
    }
    rc = LOGGER_OK;
    if (pea_guard_second_sender(&lg.command_guard) || pea_guard_second_sender(&lg.sensor_guard)) {
        fprintf(stderr, "logger: the recorded run failed: two senders at once on %s (second_sender event)\n",
                pea_guard_second_sender(&lg.command_guard) ? pea_node_channel(node, PEA_CH_COMMAND)
                                                           : pea_node_channel(node, PEA_CH_SENSOR));
        rc = LOGGER_E_TWO_SENDERS;
    }
done:
    if (sub)
        pea_node_unsubscribe(node, sub);
    if (lg.writer_started) {
        atomic_store(&lg.writer_stop, 1);
        pthread_join(lg.writer, NULL);
    }
    log_file_destroy(lg.file);
    if (lock_made)
        pthread_mutex_destroy(&lg.path_lock);
    free(lg.metadata_buffer);
    free(lg.metadata_text);
    write_queue_destroy(lg.queue);
    stream_table_destroy(lg.streams);
    return rc;
}

int64_t logger_read_rmem_max(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    long long v = -1;
    if (fscanf(f, "%lld", &v) != 1)
        v = -1;
    fclose(f);
    return (int64_t)v;
}
