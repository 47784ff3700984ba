/* pea_auth: MACs against an independent computation (auth_vectors.py: lcm-gen's
 * Python encoder and hashlib's BLAKE2b), every altered byte rejected, replay window
 * per sender and epoch, key-file permission checks, signed publishing over memq. */
#include "pea_test.h"

#include <fcntl.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <pea/pea_command_t.h>
#include <pea/pea_param_t.h>

#include "pea_auth.h"

/* From auth_vectors.py (key 00 01 .. 1f; command below; channel PEA_COMMAND). */
static const uint8_t expected_encoding[134] = {0x88, 0x81, 0x0b, 0xe9, 0xd8, 0xc1, 0xff, 0x90, 0x00, 0x00, 0x00, 0x00, 0x00, 0x12, 0xd6, 0x87, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x2a, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x09, 0x02, 0x40, 0x52, 0xe0, 0x00, 0x00, 0x00, 0x00, 0x00, 0xbf, 0xf4, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x01, 0x23, 0x45, 0x67, 0x89, 0xab, 0xcd, 0xef, 0x00, 0x06, 0x0a, 0x24, 0x18, 0x1e, 0x40, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00};
static const uint8_t expected_mac[16] = {0x74, 0x47, 0x15, 0x20, 0xdd, 0x93, 0x4e, 0x29, 0x0b, 0xf5, 0xc3, 0xcb, 0xf8, 0xae, 0x8d, 0x78};
static const uint8_t expected_mac_other_channel[16] = {0x5a, 0xa3, 0xd3, 0xaa, 0x78, 0x2a, 0x58, 0x22, 0x22, 0xac, 0xb9, 0xcb, 0x63, 0xb0, 0x58, 0xb0};

static uint8_t test_key[PEA_AUTH_KEY_BYTES];

static pea_auth_t *make_auth(const uint8_t *key, int64_t epoch_us)
{
    pea_auth_config_t cfg;
    pea_auth_config_default(&cfg);
    cfg.key = key;
    cfg.epoch_us = epoch_us;
    pea_auth_t *a = pea_auth_create(&cfg, NULL, 0);
    assert_non_null(a);
    return a;
}

static pea_command_t vector_command(void)
{
    return (pea_command_t){.utime = 1234567, .seq = 42, .source_id = 2, .sample_index = 9, .n_voltages = 2,
                           .voltage_V = {75.5, -1.25},
                           .enable = 1, .run_nonce = 0x0123456789ABCDEF, .auth_epoch = 1700000000000000};
}

/* Encodes and signs a command with the given seq and epoch; returns its length. */
static int signed_command(const pea_auth_t *a, const char *channel, int64_t seq, int32_t source, int64_t epoch,
                          uint8_t *buf, int cap)
{
    pea_command_t m = vector_command();
    m.seq = seq;
    m.source_id = source;
    m.auth_epoch = epoch;
    int n = pea_command_t_encode(buf, 0, cap, &m);
    assert_true(n > 0);
    assert_int_equal(pea_auth_sign(a, channel, buf, n), PEA_AUTH_OK);
    return n;
}

static void test_mac_matches_independent_blake2b(void **state)
{
    (void)state;
    pea_auth_t *a = make_auth(test_key, 1);
    pea_command_t m = vector_command();
    uint8_t buf[256];
    int n = pea_command_t_encode(buf, 0, sizeof buf, &m);
    assert_int_equal(n, (int)sizeof expected_encoding);
    assert_memory_equal(buf, expected_encoding, sizeof expected_encoding); /* C and Python encoders agree */
    assert_int_equal(pea_auth_verify(a, "PEA_COMMAND", buf, n), PEA_AUTH_E_UNSIGNED);
    assert_int_equal(pea_auth_sign(a, "PEA_COMMAND", buf, n), PEA_AUTH_OK);
    assert_memory_equal(buf + n - 16, expected_mac, 16);
    assert_memory_equal(buf, expected_encoding, (size_t)n - 16); /* signing touches only the MAC */
    assert_int_equal(pea_auth_verify(a, "PEA_COMMAND", buf, n), PEA_AUTH_OK);
    assert_int_equal(pea_auth_sign(a, "RIG2_COMMAND", buf, n), PEA_AUTH_OK);
    assert_memory_equal(buf + n - 16, expected_mac_other_channel, 16);
    /* The decoded MAC fields are the same bytes, big-endian. */
    pea_command_t back;
    assert_int_equal(pea_command_t_decode(buf, 0, n, &back), n);
    assert_true((uint64_t)back.mac_0 >> 56 == expected_mac_other_channel[0]);
    assert_true(((uint64_t)back.mac_1 & 0xff) == expected_mac_other_channel[15]);
    pea_auth_destroy(a);
}

static void test_every_altered_byte_is_rejected(void **state)
{
    (void)state;
    pea_auth_t *a = make_auth(test_key, 1);
    uint8_t buf[256];
    int n = signed_command(a, "PEA_COMMAND", 42, 2, 7, buf, sizeof buf);
    for (int i = 0; i < n; i++)
        for (int bit = 0; bit < 8; bit++) {
            buf[i] ^= (uint8_t)(1u << bit);
            int rc = pea_auth_verify(a, "PEA_COMMAND", buf, n);
            if (rc != PEA_AUTH_E_BAD_MAC && rc != PEA_AUTH_E_UNSIGNED)
                fail_msg("byte %d bit %d flipped: accepted (%d)", i, bit, rc);
            buf[i] ^= (uint8_t)(1u << bit);
        }
    assert_int_equal(pea_auth_verify(a, "PEA_COMMAND", buf, n), PEA_AUTH_OK);
    assert_int_equal(pea_auth_verify(a, "PEA_COMMANDX", buf, n), PEA_AUTH_E_BAD_MAC);
    assert_int_equal(pea_auth_verify(a, "PEA_COMMAN", buf, n), PEA_AUTH_E_BAD_MAC);
    assert_int_equal(pea_auth_verify(a, "PEA_COMMAND", buf, n - 1), PEA_AUTH_E_BAD_MAC);
    assert_int_equal(pea_auth_verify(a, "PEA_COMMAND", buf, PEA_AUTH_MIN_MESSAGE_BYTES - 1), PEA_AUTH_E_SHORT);
    uint8_t other_key[PEA_AUTH_KEY_BYTES];
    memcpy(other_key, test_key, sizeof other_key);
    other_key[31] ^= 1;
    pea_auth_t *b = make_auth(other_key, 1);
    assert_int_equal(pea_auth_verify(b, "PEA_COMMAND", buf, n), PEA_AUTH_E_BAD_MAC);
    pea_auth_destroy(b);
    pea_auth_destroy(a);
}

static void test_replay_window_per_sender_and_epoch(void **state)
{
    (void)state;
    pea_auth_t *signer = make_auth(test_key, 1);
    pea_auth_t *rx = make_auth(test_key, 1);
    uint8_t m[256], old[256];
    const char *ch = "PEA_COMMAND";
    int n = signed_command(signer, ch, 10, 2, 1000, m, sizeof m);
    memcpy(old, m, (size_t)n);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_NEW_EPOCH); /* first from sender 2 */
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_E_REPLAY);  /* the same again */
    n = signed_command(signer, ch, 9, 2, 1000, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_E_REPLAY);  /* older seq */
    n = signed_command(signer, ch, 11, 2, 1000, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_OK);
    n = signed_command(signer, ch, 5, 3, 1000, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_NEW_EPOCH); /* another sender: its own window */
    /* Sender 2 restarts: seq from 0, newer epoch. */
    n = signed_command(signer, ch, 0, 2, 2000, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_NEW_EPOCH);
    n = signed_command(signer, ch, 1, 2, 2000, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_OK);
    /* A message of the old session, even with a high seq, stays refused. */
    assert_int_equal(pea_auth_check(rx, ch, old, n, 0), PEA_AUTH_E_REPLAY);
    n = signed_command(signer, ch, 1000000, 2, 1000, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_E_REPLAY);
    /* A param_t from the same source id has a window of its own (another type). */
    pea_param_t p = {.seq = 0, .source_id = 2, .target_node = "daq_bridge", .name = "arm", .value = 1,
                     .auth_epoch = 1};
    uint8_t pb[256];
    int pn = pea_param_t_encode(pb, 0, sizeof pb, &p);
    assert_true(pn > 0);
    assert_int_equal(pea_auth_sign(signer, "PEA_PARAM", pb, pn), PEA_AUTH_OK);
    assert_int_equal(pea_auth_check(rx, "PEA_PARAM", pb, pn, 0), PEA_AUTH_NEW_EPOCH);
    assert_int_equal(pea_auth_check(rx, "PEA_PARAM", pb, pn, 0), PEA_AUTH_E_REPLAY);
    /* Forgeries never enter the table: fill it with valid senders, then one more. */
    for (int32_t s = 10; s < 10 + PEA_AUTH_MAX_SENDERS - 3; s++) {
        n = signed_command(signer, ch, 0, s, 1, m, sizeof m);
        assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_NEW_EPOCH);
    }
    n = signed_command(signer, ch, 0, 999, 1, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_E_FULL);
    n = signed_command(signer, ch, 2, 2, 2000, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_OK); /* known senders still pass */
    m[40] ^= 0x80;
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_E_BAD_MAC);
    memset(m + n - 16, 0, 16);
    assert_int_equal(pea_auth_check(rx, ch, m, n, 0), PEA_AUTH_E_UNSIGNED);
    assert_int_equal(pea_auth_check(rx, ch, m, 20, 0), PEA_AUTH_E_SHORT);

    pea_auth_stats_t st;
    pea_auth_stats(rx, &st);
    /* accepted: 10,11 | 5 | 0,1 | param | 13 new senders | 2 */
    assert_int_equal(st.accepted, 2 + 1 + 2 + 1 + (PEA_AUTH_MAX_SENDERS - 3) + 1);
    assert_int_equal(st.new_epochs, 1 + 1 + 1 + 1 + (PEA_AUTH_MAX_SENDERS - 3));
    assert_int_equal(st.replayed, 5);
    assert_int_equal(st.bad_mac, 1);
    assert_int_equal(st.unsigned_rejected, 1);
    assert_int_equal(st.too_short, 1);
    assert_int_equal(st.too_many_senders, 1);
    pea_auth_destroy(rx);
    pea_auth_destroy(signer);
}

static void test_freshness_against_the_receiver_clock(void **state)
{
    (void)state;
    pea_auth_t *signer = make_auth(test_key, 1);
    pea_auth_config_t cfg;
    pea_auth_config_default(&cfg);
    cfg.key = test_key;
    cfg.max_age_us = 2000000;
    pea_auth_t *rx = pea_auth_create(&cfg, NULL, 0);
    assert_non_null(rx);
    uint8_t m[256];
    const int64_t utime = 1234567; /* vector_command's */
    int n = signed_command(signer, "PEA_COMMAND", 1, 2, 10, m, sizeof m);
    /* A recording replayed into a freshly started receiver: too old, refused. */
    assert_int_equal(pea_auth_check(rx, "PEA_COMMAND", m, n, utime + 2000001), PEA_AUTH_E_REPLAY);
    assert_int_equal(pea_auth_check(rx, "PEA_COMMAND", m, n, utime - 2000001), PEA_AUTH_E_REPLAY);
    assert_int_equal(pea_auth_check(rx, "PEA_COMMAND", m, n, utime + 2000000), PEA_AUTH_NEW_EPOCH);
    n = signed_command(signer, "PEA_COMMAND", 2, 2, 10, m, sizeof m);
    assert_int_equal(pea_auth_check(rx, "PEA_COMMAND", m, n, utime - 1999999), PEA_AUTH_OK);
    pea_auth_stats_t st;
    pea_auth_stats(rx, &st);
    assert_int_equal(st.replayed, 2);
    assert_int_equal(st.accepted, 2);
    pea_auth_destroy(rx);
    pea_auth_destroy(signer);
}

static void write_file(const char *path, const char *text, mode_t mode)
{
    unlink(path);
    int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    assert_true(fd >= 0);
    assert_int_equal(write(fd, text, strlen(text)), (ssize_t)strlen(text));
    close(fd);
    assert_int_equal(chmod(path, mode), 0);
}

static void test_key_file_permissions_and_content(void **state)
{
    (void)state;
    char dir[] = "/tmp/pea-auth-test-XXXXXX";
    assert_non_null(mkdtemp(dir));
    char path[256];
    snprintf(path, sizeof path, "%s/key", dir);
    const char *hex = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n";
    uint8_t key[PEA_AUTH_KEY_BYTES];
    char why[512];

    write_file(path, hex, 0600);
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_OK);
    assert_memory_equal(key, test_key, sizeof key);
    write_file(path, hex, 0400);
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_OK);

    write_file(path, hex, 0644);
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_E_KEY_FILE);
    assert_non_null(strstr(why, "mode 0644"));
    assert_non_null(strstr(why, "chmod 600"));
    write_file(path, hex, 0640);
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_E_KEY_FILE);

    write_file(path, "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e\n", 0600); /* 31 bytes */
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_E_KEY_FILE);
    assert_non_null(strstr(why, "64 hexadecimal digits"));
    write_file(path, "zz0102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n", 0600);
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_E_KEY_FILE);
    write_file(path, "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f00\n", 0600);
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_E_KEY_FILE);

    unlink(path);
    assert_int_equal(pea_auth_key_load(path, key, why, sizeof why), PEA_AUTH_E_KEY_FILE);
    assert_non_null(strstr(why, "keygen.sh"));
    assert_int_equal(pea_auth_key_load(dir, key, why, sizeof why), PEA_AUTH_E_KEY_FILE); /* a directory */
    rmdir(dir);
}

typedef struct {
    pea_auth_t *rx;
    int accepted, rejected;
    pea_command_t last;
} inbox_t;

static void on_command(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    inbox_t *in = user;
    if (pea_auth_check(in->rx, channel, rbuf->data, (int)rbuf->data_size, 0) >= 0) {
        in->accepted++;
        pea_command_t_decode(rbuf->data, 0, (int)rbuf->data_size, &in->last);
    } else {
        in->rejected++;
    }
}

static void test_signed_publish_over_memq(void **state)
{
    (void)state;
    pea_node_config_t nc;
    pea_node_config_default(&nc);
    nc.lcm_url = "memq://";
    nc.source_id = 2;
    nc.channel_prefix = "T_";
    pea_node_t *node = pea_node_create(&nc, NULL, 0);
    assert_non_null(node);
    pea_auth_t *signer = make_auth(test_key, 5000);
    inbox_t in = {.rx = make_auth(test_key, 1)};
    assert_non_null(lcm_subscribe(pea_node_lcm(node), "T_COMMAND", on_command, &in));
    pea_command_t c = {.sample_index = 3, .n_voltages = 1, .voltage_V = {12.5}, .enable = 1};
    assert_int_equal(PEA_AUTH_PUBLISH(node, signer, PEA_CH_COMMAND, pea_command_t, &c, 77), 0);
    assert_int_equal(PEA_AUTH_PUBLISH(node, NULL, PEA_CH_COMMAND, pea_command_t, &c, 78), 0); /* unsigned */
    assert_int_equal(PEA_AUTH_PUBLISH(node, signer, PEA_CH_COMMAND, pea_command_t, &c, 79), 0);
    while (pea_node_handle_timeout(node, 0) > 0)
        ;
    assert_int_equal(in.accepted, 2);
    assert_int_equal(in.rejected, 1);
    assert_int_equal(in.last.utime, 79);
    assert_int_equal(in.last.seq, 2);
    assert_int_equal(in.last.auth_epoch, 5000);
    assert_near(in.last.voltage_V[0], 12.5, 0.0);
    pea_auth_destroy(in.rx);
    pea_auth_destroy(signer);
    pea_node_destroy(node);
}

int main(void)
{
    for (int i = 0; i < PEA_AUTH_KEY_BYTES; i++)
        test_key[i] = (uint8_t)i;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_mac_matches_independent_blake2b),
        cmocka_unit_test(test_every_altered_byte_is_rejected),
        cmocka_unit_test(test_replay_window_per_sender_and_epoch),
        cmocka_unit_test(test_freshness_against_the_receiver_clock),
        cmocka_unit_test(test_key_file_permissions_and_content),
        cmocka_unit_test(test_signed_publish_over_memq),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
