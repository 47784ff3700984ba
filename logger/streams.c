#include "streams.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <pea/pea_bridge_status_t.h>
#include <pea/pea_command_t.h>
#include <pea/pea_controller_status_t.h>
#include <pea/pea_event_t.h>
#include <pea/pea_heartbeat_t.h>
#include <pea/pea_logger_status_t.h>
#include <pea/pea_param_t.h>
#include <pea/pea_plant_truth_t.h>
#include <pea/pea_reference_t.h>
#include <pea/pea_sensor_t.h>

#define N_PEA_TYPES 10

struct stream_table {
    int max_streams;
    int n_streams;
    stream_stats_t *streams;
    uint64_t fingerprints[N_PEA_TYPES];
    int64_t foreign;
    int64_t untracked;
};

stream_table_t *stream_table_create(int max_streams)
{
    if (max_streams < 1)
        return NULL;
    stream_table_t *t = calloc(1, sizeof *t);
    if (!t)
        return NULL;
    t->streams = calloc((size_t)max_streams, sizeof *t->streams);
    if (!t->streams) {
        stream_table_destroy(t);
        return NULL;
    }
    t->max_streams = max_streams;
    const int64_t hashes[N_PEA_TYPES] = {
        __pea_sensor_t_get_hash(), __pea_command_t_get_hash(), __pea_reference_t_get_hash(),
        __pea_plant_truth_t_get_hash(), __pea_controller_status_t_get_hash(),
        __pea_bridge_status_t_get_hash(), __pea_heartbeat_t_get_hash(), __pea_param_t_get_hash(),
        __pea_event_t_get_hash(), __pea_logger_status_t_get_hash(),
    };
    for (int i = 0; i < N_PEA_TYPES; i++)
        t->fingerprints[i] = (uint64_t)hashes[i];
    return t;
}

void stream_table_destroy(stream_table_t *t)
{
    if (!t)
        return;
    free(t->streams);
    free(t);
}

static uint64_t read_be(const uint8_t *p, int bytes)
{
    uint64_t v = 0;
    for (int i = 0; i < bytes; i++)
        v = (v << 8) | p[i];
    return v;
}

int stream_table_observe(stream_table_t *t, const char *channel, const void *data, size_t data_bytes)
{
    const uint8_t *p = data;
    if (data_bytes < 28) {
        t->foreign++;
        return 1;
    }
    uint64_t fingerprint = read_be(p, 8);
    int known = 0;
    for (int i = 0; i < N_PEA_TYPES && !known; i++)
        known = fingerprint == t->fingerprints[i];
    if (!known) {
        t->foreign++;
        return 1;
    }
    int64_t seq = (int64_t)read_be(p + 16, 8);
    int32_t source_id = (int32_t)(uint32_t)read_be(p + 24, 4);
    stream_stats_t *s = NULL;
    for (int i = 0; i < t->n_streams && !s; i++)
        if (t->streams[i].source_id == source_id && strcmp(t->streams[i].channel, channel) == 0)
            s = &t->streams[i];
    if (!s) {
        if (t->n_streams == t->max_streams) {
            t->untracked++;
            return 2;
        }
        s = &t->streams[t->n_streams++];
        snprintf(s->channel, sizeof s->channel, "%s", channel);
        s->source_id = source_id;
        s->received = 1;
        s->last_seq = seq < 0 ? -1 : seq;
        return 0;
    }
    s->received++;
    /* Differences in uint64_t: exact for any two int64_t on the side tested, no overflow. */
    if (seq > s->last_seq && (uint64_t)seq - (uint64_t)s->last_seq <= (uint64_t)STREAM_SEQ_WINDOW) {
        s->gaps += (seq - 1) - s->last_seq; /* at most the window: the total cannot overflow */
        s->last_seq = seq;
        s->has_jump = 0;
    } else if (s->has_jump && s->jump_seq < INT64_MAX && seq == s->jump_seq + 1) {
        s->last_seq = seq; /* the jump was confirmed: resynchronise */
        s->has_jump = 0;
    } else {
        if (seq <= s->last_seq && (uint64_t)s->last_seq - (uint64_t)seq < (uint64_t)STREAM_SEQ_WINDOW)
            s->out_of_order++;
        else
            s->seq_jumps++;
        s->jump_seq = seq;
        s->has_jump = 1;
    }
    return 0;
}

int stream_table_count(const stream_table_t *t) { return t->n_streams; }
const stream_stats_t *stream_table_get(const stream_table_t *t, int i) { return &t->streams[i]; }
int64_t stream_table_foreign(const stream_table_t *t) { return t->foreign; }
int64_t stream_table_untracked(const stream_table_t *t) { return t->untracked; }
int stream_table_capacity(const stream_table_t *t) { return t->max_streams; }

int64_t stream_table_total_jumps(const stream_table_t *t)
{
    int64_t jumps = 0;
    for (int i = 0; i < t->n_streams; i++)
        jumps += t->streams[i].seq_jumps;
    return jumps;
}

int64_t stream_table_total_gaps(const stream_table_t *t)
{
    int64_t gaps = 0;
    for (int i = 0; i < t->n_streams; i++)
        gaps = t->streams[i].gaps > INT64_MAX - gaps ? INT64_MAX : gaps + t->streams[i].gaps;
    return gaps;
}
