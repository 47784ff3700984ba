#include "logger.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <lcm/eventlog.h>
#include <pea/pea_event_t.h>
#include <pea/pea_logger_status_t.h>

#include "streams.h"

void logger_config_default(logger_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    snprintf(cfg->channels_regex, sizeof cfg->channels_regex, ".*");
    cfg->status_period_s = 1.0;
    cfg->drain_quiet_s = 0.3;
    cfg->drain_max_s = 3.0;
    cfg->max_streams = 256;
    cfg->queue_capacity = 1 << 20;
}

typedef struct {
    const logger_config_t *cfg;
    pea_node_t *node;
    lcm_eventlog_t *log;
    stream_table_t *streams;
    int64_t events_written;
    int64_t bytes_written;
    int64_t write_errors;
    int64_t last_traffic_us;
    bool run_complete;
} logger_t;

static void on_message(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    logger_t *lg = user;
    lg->last_traffic_us = pea_monotonic_us();
    lcm_eventlog_event_t ev = {
        .eventnum = lg->events_written,
        .timestamp = rbuf->recv_utime,
        .channellen = (int32_t)strlen(channel),
        .datalen = (int32_t)rbuf->data_size,
        .channel = (char *)channel,
        .data = rbuf->data,
    };
    if (lcm_eventlog_write_event(lg->log, &ev) != 0) {
        lg->write_errors++;
        return;
    }
    lg->events_written++;
    lg->bytes_written += (int64_t)rbuf->data_size;
    stream_table_observe(lg->streams, channel, rbuf->data, rbuf->data_size);
    if (lg->cfg->exit_after_run && strcmp(channel, pea_node_channel(lg->node, PEA_CH_EVENT)) == 0) {
        pea_event_t ev_msg;
        if (pea_event_t_decode(rbuf->data, 0, (int)rbuf->data_size, &ev_msg) >= 0) {
            if (strcmp(ev_msg.node, "plant_sim") == 0 && strcmp(ev_msg.code, "run_complete") == 0)
                lg->run_complete = true;
            pea_event_t_decode_cleanup(&ev_msg);
        }
    }
}

static int publish_status(logger_t *lg)
{
    enum { MAX_LISTED = 256 };
    int n = stream_table_count(lg->streams);
    if (n > MAX_LISTED)
        n = MAX_LISTED;
    char *channels[MAX_LISTED];
    int32_t sources[MAX_LISTED];
    int64_t received[MAX_LISTED], gaps[MAX_LISTED];
    for (int i = 0; i < n; i++) {
        const stream_stats_t *s = stream_table_get(lg->streams, i);
        channels[i] = (char *)s->channel;
        sources[i] = s->source_id;
        received[i] = s->received;
        gaps[i] = s->gaps;
    }
    pea_logger_status_t st = {
        .file_name = (char *)lg->cfg->output_path,
        .events_written = lg->events_written,
        .bytes_written = lg->bytes_written,
        .n_streams = n,
        .channel = channels,
        .stream_source_id = sources,
        .received = received,
        .gaps = gaps,
    };
    return PEA_NODE_PUBLISH(lg->node, PEA_CH_LOGGER_STATUS, pea_logger_status_t, &st, pea_wall_us());
}

int logger_run(const logger_config_t *cfg, pea_node_t *node, volatile sig_atomic_t *stop)
{
    int rc = -1;
    logger_t lg = {.cfg = cfg, .node = node};
    lcm_subscription_t *sub = NULL;
    lg.streams = stream_table_create(cfg->max_streams);
    lg.log = lcm_eventlog_create(cfg->output_path, "w");
    if (!lg.log) {
        fprintf(stderr, "logger: cannot create '%s': %s\n", cfg->output_path, strerror(errno));
        pea_node_event(node, PEA_SEV_FATAL, "log_open_failed", -1, "cannot create %s", cfg->output_path);
        goto done;
    }
    if (!lg.streams)
        goto done;
    sub = lcm_subscribe(pea_node_lcm(node), cfg->channels_regex, on_message, &lg);
    if (!sub || pea_node_track_peers(node) != 0)
        goto done;
    /* LCM's receive thread drops a message when its subscription queue is full
     * (default 30 messages): a logger descheduled for a few ms would lose data. */
    lcm_subscription_set_queue_capacity(sub, cfg->queue_capacity);
    pea_node_set_state(node, PEA_STATE_READY);
    pea_node_heartbeat(node, PEA_STATE_READY);
    int64_t last_status_us = pea_monotonic_us();
    const int64_t status_period_us = (int64_t)(cfg->status_period_s * 1e6);
    while (!*stop && !lg.run_complete) {
        if (pea_node_handle_timeout(node, 100000) < 0)
            goto done;
        pea_node_heartbeat_tick(node, 1000000);
        if (pea_monotonic_us() - last_status_us >= status_period_us) {
            last_status_us = pea_monotonic_us();
            publish_status(&lg);
        }
    }
    /* Drain: keep recording until the network has been quiet for a while. */
    pea_node_set_state(node, PEA_STATE_STOPPING);
    pea_node_heartbeat(node, PEA_STATE_STOPPING);
    int64_t drain_end_us = pea_monotonic_us() + (int64_t)(cfg->drain_max_s * 1e6);
    lg.last_traffic_us = pea_monotonic_us();
    while (pea_monotonic_us() < drain_end_us &&
           pea_monotonic_us() - lg.last_traffic_us < (int64_t)(cfg->drain_quiet_s * 1e6))
        if (pea_node_handle_timeout(node, 50000) < 0)
            break;
    /* The final status, recorded by ourselves: the log says what it lost. */
    publish_status(&lg);
    for (int i = 0; i < 10 && pea_node_handle_timeout(node, 20000) > 0; i++)
        ;
    rc = lg.write_errors ? -1 : 0;
    if (lg.write_errors)
        fprintf(stderr, "logger: %lld events could not be written to %s\n", (long long)lg.write_errors,
                cfg->output_path);
    int64_t gaps = stream_table_total_gaps(lg.streams);
    fprintf(stderr, "logger: %lld events, %lld bytes in %s; %lld messages missing (seq gaps) in %d streams\n",
            (long long)lg.events_written, (long long)lg.bytes_written, cfg->output_path, (long long)gaps,
            stream_table_count(lg.streams));
done:
    if (sub)
        lcm_unsubscribe(pea_node_lcm(node), sub);
    if (lg.log)
        lcm_eventlog_destroy(lg.log);
    stream_table_destroy(lg.streams);
    return rc;
}
