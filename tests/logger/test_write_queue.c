/* write_queue: record sizes, capacity and wrap computed by hand from the layout
 * documented in write_queue.h (24-byte header + channel + NUL + data, 8-aligned). */
#include <pthread.h>
#include <stdint.h>
#include <string.h>

#include "pea_test.h"
#include "write_queue.h"

static void fill(uint8_t *p, size_t n, int tag)
{
    for (size_t i = 0; i < n; i++)
        p[i] = (uint8_t)(tag * 31 + (int)i);
}

static void expect_record(write_queue_t *q, const char *channel, size_t n, int tag, int64_t ts)
{
    write_queue_record_t r;
    assert_int_equal(write_queue_peek(q, &r), 1);
    assert_string_equal(r.channel, channel);
    assert_int_equal(r.channel_bytes, (int)strlen(channel));
    assert_int_equal(r.data_bytes, (int)n);
    assert_int_equal(r.timestamp_us, ts);
    uint8_t want[512];
    fill(want, n, tag);
    assert_memory_equal(r.data, want, n);
    write_queue_pop(q);
}

/* 24 + "C" + NUL + 38 = 64 bytes: exactly 16 records in 1024 bytes, the 17th full. */
static void fills_to_capacity_then_drops(void **state)
{
    (void)state;
    write_queue_t *q = write_queue_create(1024);
    assert_non_null(q);
    uint8_t data[512];
    for (int i = 0; i < 16; i++) {
        fill(data, 38, i);
        assert_int_equal(write_queue_push(q, 100 + i, "C", data, 38), WRITE_QUEUE_OK);
    }
    assert_int_equal(write_queue_used_bytes(q), 1024);
    assert_int_equal(write_queue_push(q, 0, "C", data, 38), WRITE_QUEUE_FULL);
    assert_int_equal(write_queue_dropped_full(q), 1);
    assert_int_equal(write_queue_pushed(q), 16);
    for (int i = 0; i < 16; i++)
        expect_record(q, "C", 38, i, 100 + i);
    write_queue_record_t r;
    assert_int_equal(write_queue_peek(q, &r), 0);
    assert_int_equal(write_queue_used_bytes(q), 0);
    assert_int_equal(write_queue_high_water_bytes(q), 1024);
    /* Largest record: a quarter of the ring, 256 bytes: 24 + 2 + 230 = 256 fits,
     * 231 bytes of data (264 aligned) does not. */
    assert_int_equal(write_queue_push(q, 0, "C", data, 230), WRITE_QUEUE_OK);
    assert_int_equal(write_queue_push(q, 0, "C", data, 231), WRITE_QUEUE_TOO_LARGE);
    assert_int_equal(write_queue_dropped_too_large(q), 1);
    write_queue_destroy(q);
    assert_null(write_queue_create(1000 - 1000 % 8 - 8)); /* below 1024 */
    write_queue_destroy(NULL);
}

/* 24 + "CH" + NUL + 53 = 80 bytes: 12 records take 960 bytes; the 13th needs a
 * 64-byte pad to the end plus 80, 1104 > 1024: full. After two pops (800 used) it
 * fits at offset 0 (800 + 64 + 80 = 944). */
static void wraps_with_a_pad_record(void **state)
{
    (void)state;
    write_queue_t *q = write_queue_create(1024);
    uint8_t data[512];
    for (int i = 0; i < 12; i++) {
        fill(data, 53, i);
        assert_int_equal(write_queue_push(q, i, "CH", data, 53), WRITE_QUEUE_OK);
    }
    fill(data, 53, 12);
    assert_int_equal(write_queue_push(q, 12, "CH", data, 53), WRITE_QUEUE_FULL);
    expect_record(q, "CH", 53, 0, 0);
    expect_record(q, "CH", 53, 1, 1);
    assert_int_equal(write_queue_used_bytes(q), 800);
    assert_int_equal(write_queue_push(q, 12, "CH", data, 53), WRITE_QUEUE_OK);
    assert_int_equal(write_queue_used_bytes(q), 944);
    for (int i = 2; i < 12; i++)
        expect_record(q, "CH", 53, i, i);
    expect_record(q, "CH", 53, 12, 12); /* after the pad, from the ring's start */
    assert_int_equal(write_queue_used_bytes(q), 0);
    write_queue_destroy(q);
}

/* One producer and one consumer thread: every record the producer saw accepted
 * arrives once, in order, intact; accepted + dropped = attempted. */
enum { ATTEMPTS = 200000 };
typedef struct {
    write_queue_t *q;
    volatile int done;
    int64_t accepted;
} shared_t;

static void *producer(void *arg)
{
    shared_t *s = arg;
    uint8_t data[64];
    for (int64_t i = 0; i < ATTEMPTS; i++) {
        size_t n = (size_t)(9 + i % 56); /* at least one byte after i */
        memcpy(data, &i, sizeof i);
        memset(data + 8, (int)(i & 0xff), n - 8);
        if (write_queue_push(s->q, i, "PEA_SENSOR", data, n) == WRITE_QUEUE_OK)
            s->accepted++;
    }
    __atomic_store_n(&s->done, 1, __ATOMIC_RELEASE);
    return NULL;
}

static void threads_hand_over_in_order(void **state)
{
    (void)state;
    shared_t s = {.q = write_queue_create(16384)};
    pthread_t t;
    assert_int_equal(pthread_create(&t, NULL, producer, &s), 0);
    int64_t received = 0, last = -1;
    int bad = 0;
    for (;;) {
        write_queue_record_t r;
        int done = __atomic_load_n(&s.done, __ATOMIC_ACQUIRE);
        if (!write_queue_peek(s.q, &r)) {
            if (done)
                break;
            continue;
        }
        int64_t i;
        memcpy(&i, r.data, sizeof i);
        const uint8_t *p = r.data;
        bad += i <= last || r.timestamp_us != i || r.data_bytes != 9 + i % 56 || p[r.data_bytes - 1] != (uint8_t)(i & 0xff);
        last = i;
        received++;
        write_queue_pop(s.q);
    }
    pthread_join(t, NULL);
    assert_int_equal(bad, 0);
    assert_int_equal(received, s.accepted);
    assert_int_equal(write_queue_pushed(s.q), s.accepted);
    assert_int_equal(s.accepted + write_queue_dropped_full(s.q), ATTEMPTS);
    write_queue_destroy(s.q);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(fills_to_capacity_then_drops),
        cmocka_unit_test(wraps_with_a_pad_record),
        cmocka_unit_test(threads_hand_over_in_order),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
