/* Drop accounting on messages encoded by the generated C types. */
#include <stdint.h>
#include "pea_test.h"

#include <pea/pea_command_t.h>
#include <pea/pea_sensor_t.h>

#include "streams.h"

static int encode_sensor(uint8_t *buf, int64_t seq, int32_t source)
{
    pea_sensor_t m = {.utime = 5, .seq = seq, .source_id = source, .sample_index = seq};
    return pea_sensor_t_encode(buf, 0, 256, &m);
}

static void counts_gaps_exactly(void **state)
{
    (void)state;
    stream_table_t *t = stream_table_create(8);
    uint8_t buf[256];
    /* seq 0 1 2 5 6 9 on one stream: missing 3 4 7 8 = 4 */
    const int64_t seqs[] = {0, 1, 2, 5, 6, 9};
    for (size_t i = 0; i < 6; i++) {
        int n = encode_sensor(buf, seqs[i], 1);
        assert_int_equal(stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n), 0);
    }
    /* Same channel, another source: its own stream, no gaps. */
    for (int64_t s = 0; s < 3; s++) {
        int n = encode_sensor(buf, s, 7);
        stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    }
    assert_int_equal(stream_table_count(t), 2);
    const stream_stats_t *a = stream_table_get(t, 0), *b = stream_table_get(t, 1);
    assert_int_equal(a->received, 6);
    assert_int_equal(a->gaps, 4);
    assert_int_equal(b->source_id, 7);
    assert_int_equal(b->gaps, 0);
    assert_int_equal(stream_table_total_gaps(t), 4);
    /* A repeat counts as out of order, not as a gap. */
    int n = encode_sensor(buf, 9, 1);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(a->out_of_order, 1);
    assert_int_equal(a->gaps, 4);
    /* Forged extremes (found by fuzz_streams): a seq far outside the window, either
     * way, is one jump, never a gap of ~2^63, and is not adopted. */
    n = encode_sensor(buf, INT64_MIN + 2, 1);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    n = encode_sensor(buf, INT64_MAX, 1);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(a->seq_jumps, 2);
    assert_int_equal(a->out_of_order, 1);
    assert_int_equal(a->gaps, 4);
    /* The real stream goes on from 9: its next gap (10, 11 missing) is counted. */
    n = encode_sensor(buf, 12, 1);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(a->gaps, 6);
    assert_int_equal(a->last_seq, 12);
    n = encode_sensor(buf, 5, 7);  /* source 7: 2 -> 5 */
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(b->gaps, 2);
    /* The largest gap still counted, and one past it. */
    n = encode_sensor(buf, 5 + STREAM_SEQ_WINDOW, 7);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(b->gaps, 2 + STREAM_SEQ_WINDOW - 1);
    n = encode_sensor(buf, 5 + 2 * STREAM_SEQ_WINDOW + 1, 7);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(b->gaps, 2 + STREAM_SEQ_WINDOW - 1);
    assert_int_equal(b->seq_jumps, 1);
    /* A sender restarted at 0 (a jump back), confirmed by its next seq: the stream
     * resynchronises there, and a later gap is counted again. */
    n = encode_sensor(buf, 0, 7);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    n = encode_sensor(buf, 1, 7);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(b->last_seq, 1);
    n = encode_sensor(buf, 4, 7);
    stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n);
    assert_int_equal(b->gaps, 2 + STREAM_SEQ_WINDOW - 1 + 2);
    assert_int_equal(b->seq_jumps, 2);
    /* A stream that starts with a negative seq (last_seq -1), then INT64_MAX: a jump,
     * computed without overflow (found by fuzz_streams); INT64_MAX + 1 cannot confirm it. */
    n = encode_sensor(buf, -5, 3);
    stream_table_observe(t, "PEA_COMMAND", buf, (size_t)n);
    n = encode_sensor(buf, INT64_MAX, 3);
    stream_table_observe(t, "PEA_COMMAND", buf, (size_t)n);
    n = encode_sensor(buf, INT64_MIN, 3);
    stream_table_observe(t, "PEA_COMMAND", buf, (size_t)n);
    assert_int_equal(stream_table_get(t, 2)->gaps, 0);
    assert_int_equal(stream_table_get(t, 2)->seq_jumps, 2);
    assert_int_equal(stream_table_total_gaps(t), 6 + 2 + STREAM_SEQ_WINDOW - 1 + 2);
    assert_int_equal(stream_table_total_jumps(t), 6);
    stream_table_destroy(t);
}

static void foreign_and_full(void **state)
{
    (void)state;
    stream_table_t *t = stream_table_create(1);
    uint8_t junk[40] = {1, 2, 3};
    assert_int_equal(stream_table_observe(t, "OTHER", junk, sizeof junk), 1);
    assert_int_equal(stream_table_observe(t, "SHORT", junk, 10), 1);
    assert_int_equal(stream_table_foreign(t), 2);
    uint8_t buf[256];
    pea_command_t c = {.seq = 0, .source_id = 2};
    int n = pea_command_t_encode(buf, 0, 256, &c);
    assert_int_equal(stream_table_observe(t, "PEA_COMMAND", buf, (size_t)n), 0);
    n = encode_sensor(buf, 0, 1);
    assert_int_equal(stream_table_observe(t, "PEA_SENSOR", buf, (size_t)n), 2);
    assert_int_equal(stream_table_untracked(t), 1);
    assert_int_equal(stream_table_capacity(t), 1);
    stream_table_destroy(t);
    assert_null(stream_table_create(0));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(counts_gaps_exactly),
        cmocka_unit_test(foreign_and_full),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
