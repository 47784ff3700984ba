/* streams: drop accounting per (channel, source_id) from the seq every pea message
 * carries. Every pea type encodes, after its 8-byte fingerprint, utime (int64),
 * seq (int64) and source_id (int32), big-endian, so seq is read without decoding
 * the type. Messages of other types are counted as foreign and not tracked.
 *
 * A seq above last + 1 adds the difference to gaps; a seq at or below the last one
 * counts as out of order (a duplicate or reordering; a restarted sender shows as
 * one too, and tracking continues from its seq).
 * Allocation only in create; stream_table_observe does not allocate. */
#ifndef PEA_STREAMS_H
#define PEA_STREAMS_H

#include <stddef.h>
#include <stdint.h>

#define STREAM_CHANNEL_MAX 96

typedef struct {
    char channel[STREAM_CHANNEL_MAX];
    int32_t source_id;
    int64_t last_seq;
    int64_t received;
    int64_t gaps;            /* messages missing */
    int64_t out_of_order;    /* seq not above the last one */
} stream_stats_t;

typedef struct stream_table stream_table_t;

stream_table_t *stream_table_create(int max_streams);
void stream_table_destroy(stream_table_t *t);

/* 0: counted; 1: not a pea message (foreign); 2: table full (counted as untracked). */
int stream_table_observe(stream_table_t *t, const char *channel, const void *data, size_t data_bytes);

int stream_table_count(const stream_table_t *t);
const stream_stats_t *stream_table_get(const stream_table_t *t, int i);
int64_t stream_table_total_gaps(const stream_table_t *t);
int64_t stream_table_foreign(const stream_table_t *t);
int64_t stream_table_untracked(const stream_table_t *t);

#endif
