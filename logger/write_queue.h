/* write_queue: the bounded hand-over from the LCM thread (one producer) to the
 * writer thread (one consumer). A byte ring allocated once in create; a record is
 * a 24-byte header, the channel name with its NUL and the payload, 8-byte aligned,
 * always contiguous (a pad record fills the end of the ring when one does not fit).
 *
 * write_queue_push copies and never blocks, locks or allocates: when the record
 * does not fit it returns WRITE_QUEUE_FULL and counts a drop. Positions are
 * C11 atomics (release on publish, acquire on read), so exactly one thread may push
 * and exactly one may peek/pop. Records larger than a quarter of the ring are
 * refused (WRITE_QUEUE_TOO_LARGE), so that any record fits after the wrap pad.
 * Return codes: 0 ok, negative write_queue_status_t. */
#ifndef PEA_WRITE_QUEUE_H
#define PEA_WRITE_QUEUE_H

#include <stddef.h>
#include <stdint.h>

typedef enum {
    WRITE_QUEUE_OK = 0,
    WRITE_QUEUE_FULL = -1,      /* no room now: the record is dropped and counted */
    WRITE_QUEUE_TOO_LARGE = -2, /* can never fit: dropped and counted */
} write_queue_status_t;

typedef struct write_queue write_queue_t;

/* A record inside the ring: pointers valid until write_queue_pop. */
typedef struct {
    int64_t timestamp_us;   /* receive time, wall clock */
    const char *channel;    /* NUL-terminated */
    int32_t channel_bytes;  /* without the NUL */
    const void *data;
    int32_t data_bytes;
} write_queue_record_t;

/* capacity_bytes is rounded down to a multiple of 8; at least 1024. NULL on bad
 * size or no memory. */
write_queue_t *write_queue_create(size_t capacity_bytes);
void write_queue_destroy(write_queue_t *q);

/* Producer. */
int write_queue_push(write_queue_t *q, int64_t timestamp_us, const char *channel,
                     const void *data, size_t data_bytes);

/* Consumer: 1 and *rec filled when a record is waiting, 0 when empty. */
int write_queue_peek(write_queue_t *q, write_queue_record_t *rec);
/* Releases the record last returned by peek. */
void write_queue_pop(write_queue_t *q);

/* Counters (any thread; monotonic). */
int64_t write_queue_pushed(const write_queue_t *q);
int64_t write_queue_dropped_full(const write_queue_t *q);
int64_t write_queue_dropped_too_large(const write_queue_t *q);
/* Bytes in use now, and the most ever in use (a fill gauge for the status). */
size_t write_queue_used_bytes(const write_queue_t *q);
size_t write_queue_high_water_bytes(const write_queue_t *q);
size_t write_queue_capacity_bytes(const write_queue_t *q);
/* The largest payload + channel a record may carry. */
size_t write_queue_max_record_bytes(const write_queue_t *q);

#endif
