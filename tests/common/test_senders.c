/* pea_senders: a restart, a replay, a lost datagram or one stray datagram is not a
 * second sender; two senders alive at once are, signed (two signing sessions) or
 * unsigned (two seq series, even counting in step), within a few messages. */
#include "pea_test.h"

#include "pea_senders.h"

/* Feeds (epoch, seq) of source 2; returns the 1-based message at which a second
 * sender was reported, 0 none. */
static int feed(pea_senders_t *s, const int64_t (*msgs)[2], int n)
{
    for (int i = 0; i < n; i++)
        if (pea_senders_observe(s, 2, msgs[i][0], msgs[i][1], NULL, NULL))
            return i + 1;
    return 0;
}

static void test_restart_replay_and_loss_are_one_sender(void **state)
{
    (void)state;
    pea_senders_t s;
    pea_senders_init(&s);
    /* unsigned: 0..99 with 10 lost, then a restart from 0 */
    for (int64_t q = 0; q < 100; q++)
        if (q < 40 || q >= 50)
            assert_false(pea_senders_observe(&s, 2, 0, q, NULL, NULL));
    for (int64_t q = 0; q < 100; q++)
        assert_false(pea_senders_observe(&s, 2, 0, q, NULL, NULL));
    /* signed: a session, its own old seqs replayed between, then a restart (newer epoch) */
    pea_senders_init(&s);
    for (int64_t q = 0; q < 100; q++) {
        assert_false(pea_senders_observe(&s, 2, 1000, q, NULL, NULL));
        if (q > 50)
            assert_false(pea_senders_observe(&s, 2, 1000, q - 50, NULL, NULL)); /* a replay */
    }
    for (int64_t q = 0; q < 100; q++)
        assert_false(pea_senders_observe(&s, 2, 2000, q, NULL, NULL));
}

static void test_one_stray_datagram_is_not_a_sender(void **state)
{
    (void)state;
    pea_senders_t s;
    pea_senders_init(&s);
    for (int64_t q = 0; q < 100; q++) {
        assert_false(pea_senders_observe(&s, 2, 0, q, NULL, NULL));
        if (q == 50)
            assert_false(pea_senders_observe(&s, 2, 0, (int64_t)1 << 40, NULL, NULL)); /* forged jump */
    }
}

static void test_two_alive_at_once_are_reported(void **state)
{
    (void)state;
    pea_senders_t s;
    /* Unsigned, counting in step (both started together): 0,0,1,1,2,2,... */
    const int64_t in_step[][2] = {{0, 0}, {0, 0}, {0, 1}, {0, 1}, {0, 2}, {0, 2}, {0, 3}, {0, 3}};
    pea_senders_init(&s);
    const int at = feed(&s, in_step, 8);
    assert_true(at > 0 && at <= 5);
    /* Unsigned, far apart: 5000.. and 0.. interleaved. */
    const int64_t apart[][2] = {{0, 5000}, {0, 5001}, {0, 0}, {0, 5002}, {0, 1}, {0, 5003}, {0, 2}, {0, 5004}};
    pea_senders_init(&s);
    const int at2 = feed(&s, apart, 8);
    assert_true(at2 > 0 && at2 <= 6);
    /* Signed: a session running, another one joins and both go on. */
    const int64_t sessions[][2] = {{1000, 10}, {1000, 11}, {2000, 0}, {1000, 12}, {2000, 1}, {1000, 13}, {2000, 2}};
    pea_senders_init(&s);
    const pea_sender_lane_t *a = NULL, *b = NULL;
    int at3 = 0;
    for (int i = 0; i < 7 && !at3; i++)
        if (pea_senders_observe(&s, 2, sessions[i][0], sessions[i][1], &a, &b))
            at3 = i + 1;
    assert_int_equal(at3, 5); /* the later session's second message, after 1000 sent again */
    assert_true(a && b && a->epoch != b->epoch);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_restart_replay_and_loss_are_one_sender),
        cmocka_unit_test(test_one_stray_datagram_is_not_a_sender),
        cmocka_unit_test(test_two_alive_at_once_are_reported),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
