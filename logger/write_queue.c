#include "write_queue.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

enum { HEADER_BYTES = 24, FLAG_PAD = 1 };

typedef struct {
    uint32_t record_bytes; /* whole record, header included, multiple of 8 */
    uint32_t flags;
    int32_t channel_bytes;
    int32_t data_bytes;
    int64_t timestamp_us;
} header_t;

_Static_assert(sizeof(header_t) == HEADER_BYTES, "record header layout");

struct write_queue {
    uint8_t *ring;
    size_t capacity;
    size_t max_record;
    /* Positions grow without wrapping (64 bits); the offset is pos % capacity.
     * tail: written by the producer only; head: by the consumer only. */
    _Atomic uint64_t tail;
    _Atomic uint64_t head;
    uint64_t peeked_end; /* consumer-private: head after the peeked record */
    _Atomic int64_t pushed;
    _Atomic int64_t dropped_full;
    _Atomic int64_t dropped_too_large;
    _Atomic size_t high_water;
};

static size_t align8(size_t n) { return (n + 7u) & ~(size_t)7u; }

write_queue_t *write_queue_create(size_t capacity_bytes)
{
    capacity_bytes &= ~(size_t)7u;
    if (capacity_bytes < 1024 || capacity_bytes > UINT32_MAX)
        return NULL;
    write_queue_t *q = calloc(1, sizeof *q);
    if (!q)
        return NULL;
    q->ring = malloc(capacity_bytes);
    if (!q->ring) {
        write_queue_destroy(q);
        return NULL;
    }
    q->capacity = capacity_bytes;
    q->max_record = capacity_bytes / 4;
    atomic_init(&q->tail, 0);
    atomic_init(&q->head, 0);
    atomic_init(&q->pushed, 0);
    atomic_init(&q->dropped_full, 0);
    atomic_init(&q->dropped_too_large, 0);
    atomic_init(&q->high_water, 0);
    return q;
}

void write_queue_destroy(write_queue_t *q)
{
    if (!q)
        return;
    free(q->ring);
    free(q);
}

int write_queue_push(write_queue_t *q, int64_t timestamp_us, const char *channel,
                     const void *data, size_t data_bytes)
{
    size_t channel_bytes = strlen(channel);
    size_t need = align8(HEADER_BYTES + channel_bytes + 1 + data_bytes);
    if (need > q->max_record || data_bytes > INT32_MAX) {
        atomic_fetch_add_explicit(&q->dropped_too_large, 1, memory_order_relaxed);
        return WRITE_QUEUE_TOO_LARGE;
    }
    uint64_t tail = atomic_load_explicit(&q->tail, memory_order_relaxed);
    uint64_t head = atomic_load_explicit(&q->head, memory_order_acquire);
    size_t offset = (size_t)(tail % q->capacity);
    size_t to_end = q->capacity - offset;
    size_t pad = to_end < need ? to_end : 0;
    size_t used = (size_t)(tail - head);
    if (used + pad + need > q->capacity) {
        atomic_fetch_add_explicit(&q->dropped_full, 1, memory_order_relaxed);
        return WRITE_QUEUE_FULL;
    }
    if (pad) {
        /* to_end >= 8 (all offsets are multiples of 8): room for the two words
         * the consumer reads of a pad record. */
        uint32_t pad_words[2] = {(uint32_t)pad, FLAG_PAD};
        memcpy(q->ring + offset, pad_words, sizeof pad_words);
        offset = 0;
    }
    header_t h = {
        .record_bytes = (uint32_t)need,
        .channel_bytes = (int32_t)channel_bytes,
        .data_bytes = (int32_t)data_bytes,
        .timestamp_us = timestamp_us,
    };
    uint8_t *p = q->ring + offset;
    memcpy(p, &h, sizeof h);
    memcpy(p + HEADER_BYTES, channel, channel_bytes + 1);
    if (data_bytes)
        memcpy(p + HEADER_BYTES + channel_bytes + 1, data, data_bytes);
    atomic_store_explicit(&q->tail, tail + pad + need, memory_order_release);
    atomic_fetch_add_explicit(&q->pushed, 1, memory_order_relaxed);
    size_t now_used = used + pad + need;
    if (now_used > atomic_load_explicit(&q->high_water, memory_order_relaxed))
        atomic_store_explicit(&q->high_water, now_used, memory_order_relaxed);
    return WRITE_QUEUE_OK;
}

int write_queue_peek(write_queue_t *q, write_queue_record_t *rec)
{
    uint64_t head = atomic_load_explicit(&q->head, memory_order_relaxed);
    uint64_t tail = atomic_load_explicit(&q->tail, memory_order_acquire);
    while (head != tail) {
        size_t offset = (size_t)(head % q->capacity);
        uint32_t words[2];
        memcpy(words, q->ring + offset, sizeof words);
        if (words[1] & FLAG_PAD) {
            head += words[0];
            atomic_store_explicit(&q->head, head, memory_order_release);
            continue;
        }
        header_t h;
        memcpy(&h, q->ring + offset, sizeof h);
        const uint8_t *p = q->ring + offset;
        rec->timestamp_us = h.timestamp_us;
        rec->channel = (const char *)(p + HEADER_BYTES);
        rec->channel_bytes = h.channel_bytes;
        rec->data = p + HEADER_BYTES + h.channel_bytes + 1;
        rec->data_bytes = h.data_bytes;
        q->peeked_end = head + h.record_bytes;
        return 1;
    }
    return 0;
}

void write_queue_pop(write_queue_t *q)
{
    atomic_store_explicit(&q->head, q->peeked_end, memory_order_release);
}

int64_t write_queue_pushed(const write_queue_t *q)
{
    return atomic_load_explicit(&((write_queue_t *)q)->pushed, memory_order_relaxed);
}
int64_t write_queue_dropped_full(const write_queue_t *q)
{
    return atomic_load_explicit(&((write_queue_t *)q)->dropped_full, memory_order_relaxed);
}
int64_t write_queue_dropped_too_large(const write_queue_t *q)
{
    return atomic_load_explicit(&((write_queue_t *)q)->dropped_too_large, memory_order_relaxed);
}
size_t write_queue_used_bytes(const write_queue_t *q)
{
    write_queue_t *m = (write_queue_t *)q;
    return (size_t)(atomic_load(&m->tail) - atomic_load(&m->head));
}
size_t write_queue_high_water_bytes(const write_queue_t *q)
{
    return atomic_load_explicit(&((write_queue_t *)q)->high_water, memory_order_relaxed);
}
size_t write_queue_capacity_bytes(const write_queue_t *q) { return q->capacity; }
size_t write_queue_max_record_bytes(const write_queue_t *q) { return q->max_record - HEADER_BYTES - 8; }
