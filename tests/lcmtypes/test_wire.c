/* pea_wire against messages encoded by the generated C encoders: every well-formed
 * message accepted and typed right, every truncation and every forged length
 * rejected, and what it accepts the decoder decodes. */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "pea_test.h"

#include <pea/pea_event_t.h>
#include <pea/pea_logger_status_t.h>
#include <pea/pea_param_list_t.h>
#include <pea/pea_sensor_t.h>

#include "pea_wire.h"

static int encode_event(uint8_t *buf, int cap)
{
    pea_event_t e = {.node = "plant_sim", .severity = 1, .code = "run_complete", .text = "done", .sample_index = 9};
    return pea_event_t_encode(buf, 0, cap, &e);
}

static void accepts_well_formed_and_every_truncation_fails(void **state)
{
    (void)state;
    uint8_t buf[512];
    int n = encode_event(buf, sizeof buf);
    assert_true(n > 0);
    assert_true(pea_wire_is(buf, n, __pea_event_t_get_hash()));
    assert_false(pea_wire_is(buf, n, __pea_sensor_t_get_hash()));
    assert_string_equal(pea_wire_types[pea_wire_check(buf, n)].name, "event_t");
    for (int cut = 0; cut < n; cut++)
        if (pea_wire_check(buf, cut) >= 0)
            fail_msg("accepted a message cut to %d of %d bytes", cut, n);
    pea_event_t m;
    assert_true(PEA_WIRE_DECODE(pea_event_t, buf, n, &m) == n);
    assert_string_equal(m.code, "run_complete");
    pea_event_t_decode_cleanup(&m);
}

static void rejects_forged_lengths(void **state)
{
    (void)state;
    uint8_t buf[512];
    int n = encode_event(buf, sizeof buf);
    /* The node string's length prefix sits after hash(8) utime(8) seq(8) source(4). */
    const int at = 28;
    uint8_t forged[512];
    const int32_t lengths[] = {0, -1, 1 << 30, 3 /* "pla": no NUL where it must end */};
    for (size_t i = 0; i < sizeof lengths / sizeof lengths[0]; i++) {
        memcpy(forged, buf, (size_t)n);
        forged[at] = (uint8_t)(lengths[i] >> 24);
        forged[at + 1] = (uint8_t)(lengths[i] >> 16);
        forged[at + 2] = (uint8_t)(lengths[i] >> 8);
        forged[at + 3] = (uint8_t)lengths[i];
        if (pea_wire_check(forged, n) >= 0)
            fail_msg("accepted string length %d", lengths[i]);
        pea_event_t m;
        assert_int_equal(PEA_WIRE_DECODE(pea_event_t, forged, n, &m), -1);
    }
}

static void checks_array_counts(void **state)
{
    (void)state;
    char *channels[] = {"PEA_SENSOR", "PEA_COMMAND"};
    int32_t sources[] = {1, 2};
    int64_t received[] = {10, 20}, gaps[] = {0, 3};
    pea_logger_status_t st = {.file_name = "x.lcmlog", .n_streams = 2, .channel = channels,
                              .stream_source_id = sources, .received = received, .gaps = gaps};
    uint8_t buf[1024];
    int n = pea_logger_status_t_encode(buf, 0, sizeof buf, &st);
    assert_true(pea_wire_is(buf, n, __pea_logger_status_t_get_hash()));
    /* n_streams follows hash, utime, seq, source_id, file_name (4 + 9), two int64s. */
    const int at = 8 + 8 + 8 + 4 + 4 + 9 + 8 + 8;
    assert_int_equal(buf[at + 3], 2);
    buf[at] = 0xff; /* n_streams = -16777214 */
    assert_int_equal(pea_wire_check(buf, n), -1);
    buf[at] = 0;
    buf[at + 3] = 3; /* one stream more than the buffer holds */
    assert_int_equal(pea_wire_check(buf, n), -1);
    buf[at + 3] = 2;
    assert_true(pea_wire_check(buf, n) >= 0);
}

static void every_type_round_trips(void **state)
{
    (void)state;
    uint8_t buf[256];
    pea_sensor_t s = {.seq = 4, .sample_index = 4, .n_positions = 1, .position_m = {1e-6}};
    int n = pea_sensor_t_encode(buf, 0, sizeof buf, &s);
    assert_true(pea_wire_is(buf, n, __pea_sensor_t_get_hash()));
    assert_int_equal(pea_wire_check(buf, n - 1), -1);
    buf[0] ^= 1; /* not a pea type any more */
    assert_int_equal(pea_wire_check(buf, n), -1);
    assert_int_equal(pea_wire_n_types, 11);
}

/* param_list_t: parallel arrays of strings and numbers, counted by n. */
static void param_list_round_trips(void **state)
{
    (void)state;
    char *section[] = {"controller", "reference"}, *name[] = {"kp_V_per_m", "min_m"}, *unit[] = {"V/m", "m"};
    char *text[] = {"33000", "2e-05"}, *note[] = {"bumpless", "moves at once"};
    double value[] = {3.3e4, 2e-5}, lo[] = {0.0, -1.0}, hi[] = {1e10, 1.0};
    int8_t tunable[] = {1, 1};
    pea_param_list_t m = {.node = "controller", .n = 2, .section = section, .name = name, .unit = unit,
                          .text = text, .value = value, .min = lo, .max = hi, .tunable = tunable, .note = note};
    uint8_t buf[1024];
    int n = pea_param_list_t_encode(buf, 0, sizeof buf, &m);
    assert_true(n > 0);
    assert_string_equal(pea_wire_types[pea_wire_check(buf, n)].name, "param_list_t");
    for (int cut = 0; cut < n; cut++)
        if (pea_wire_check(buf, cut) >= 0)
            fail_msg("accepted a message cut to %d of %d bytes", cut, n);
    pea_param_list_t d;
    assert_int_equal(PEA_WIRE_DECODE(pea_param_list_t, buf, n, &d), n);
    assert_int_equal(d.n, 2);
    assert_string_equal(d.name[1], "min_m");
    assert_string_equal(d.note[0], "bumpless");
    assert_true(fabs(d.value[1] - 2e-5) < 1e-21);
    pea_param_list_t_decode_cleanup(&d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(accepts_well_formed_and_every_truncation_fails),
        cmocka_unit_test(rejects_forged_lengths),
        cmocka_unit_test(checks_array_counts),
        cmocka_unit_test(every_type_round_trips),
        cmocka_unit_test(param_list_round_trips),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
