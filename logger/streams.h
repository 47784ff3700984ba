/* streams: drop accounting per (channel, source_id) from the seq every pea message
 * carries. Every pea type encodes, after its 8-byte fingerprint, utime (int64),
 * seq (int64) and source_id (int32), big-endian, so seq is read without decoding
 * the type. Messages of other types are counted as foreign and not tracked.
 *
 * Within a stream, a seq in (last, last + STREAM_SEQ_WINDOW] adds the messages
 * skipped to gaps; a seq at or below the last one, by less than the window, counts
 * as out of order (a duplicate or reordering). Any other seq (a forged one, or a
 * sender restarted far from where it was) counts once as a jump and is not adopted:
 * the stream's next seq is judged against the last good one, so one forged seq can
 * neither inflate the gaps nor hide later ones. A jump the next message confirms (it
 * is the jump's seq + 1: a restarted sender) resynchronises the stream there, without
 * counting gaps. So a real loss of more than the window on one stream shows as a jump.
 * The table holds max_streams pairs; messages of further pairs are counted untracked.
 * Allocation only in create; stream_table_observe does not allocate. */
#ifndef PEA_STREAMS_H
#define PEA_STREAMS_H

#include <stddef.h>
#include <stdint.h>

#define STREAM_CHANNEL_MAX 96
/* Messages one stream may lose at once and still be counted as gaps: 100 s of a
 * 10 kHz stream. */
#define STREAM_SEQ_WINDOW ((int64_t)1 << 20)

typedef struct {
    char channel[STREAM_CHANNEL_MAX];
    int32_t source_id;
    int64_t last_seq;
    int64_t received;
    int64_t gaps;            /* messages missing */
    int64_t out_of_order;    /* seq not above the last one, within the window */
    int64_t seq_jumps;       /* seq outside the window (module comment) */
    int64_t jump_seq;        /* the last jump's seq, a resynchronisation candidate */
    int has_jump;            /* jump_seq is set */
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
int64_t stream_table_total_jumps(const stream_table_t *t);
int stream_table_capacity(const stream_table_t *t);

#endif
