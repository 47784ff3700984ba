/* Node plumbing over LCM's memq provider: seq, source_id, channel prefix. */
#include <string.h>
#include "pea_test.h"

#include <pea/pea_sensor_t.h>

#include "pea_node.h"

typedef struct {
    int count;
    int64_t seq[4];
    int32_t source_id;
    char channel[64];
} received_t;

static void on_sensor(const lcm_recv_buf_t *rbuf, const char *channel, const pea_sensor_t *msg, void *user)
{
    (void)rbuf;
    received_t *r = user;
    if (r->count < 4)
        r->seq[r->count] = msg->seq;
    r->count++;
    r->source_id = msg->source_id;
    strncpy(r->channel, channel, sizeof r->channel - 1);
}

static void publishes_with_seq_and_source(void **state)
{
    (void)state;
    pea_node_config_t cfg;
    pea_node_config_default(&cfg);
    cfg.node_name = "test";
    cfg.source_id = 42;
    cfg.lcm_url = "memq://";
    cfg.channel_prefix = "RIG2_";
    pea_node_t *node = pea_node_create(&cfg, NULL, 0);
    assert_non_null(node);
    assert_string_equal(pea_node_channel(node, PEA_CH_SENSOR), "RIG2_SENSOR");
    received_t r = {0};
    pea_sensor_t_subscribe(pea_node_lcm(node), "RIG2_SENSOR", on_sensor, &r);
    for (int i = 0; i < 3; i++) {
        pea_sensor_t m = {.sample_index = i, .n_positions = 1, .position_m = {1e-6 * i}};
        assert_int_equal(PEA_NODE_PUBLISH(node, PEA_CH_SENSOR, pea_sensor_t, &m, 1000 + i), 0);
        assert_int_equal(m.seq, i);
        assert_int_equal(m.source_id, 42);
    }
    for (int i = 0; i < 3; i++)
        lcm_handle(pea_node_lcm(node));
    assert_int_equal(r.count, 3);
    assert_int_equal(r.seq[2], 2);
    assert_int_equal(r.source_id, 42);
    pea_node_destroy(node);
}

static void rejects_bad_config(void **state)
{
    (void)state;
    pea_node_config_t cfg;
    pea_node_config_default(&cfg);
    cfg.node_name = "a-name-that-is-far-too-long-for-a-heartbeat-field";
    char why[200];
    assert_null(pea_node_create(&cfg, why, sizeof why));
    assert_string_equal(why, "pea_node: node_name must be under 32 characters, channel_prefix under 76, "
                             "publish_buffer_bytes and busy_poll_us >= 0");
    pea_node_config_default(&cfg);
    cfg.lcm_url = "nosuchprovider://";
    assert_null(pea_node_create(&cfg, why, sizeof why));
    assert_string_equal(why, "pea_node: LCM URL nosuchprovider://: lcm_create or a socket call failed");
    pea_node_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(publishes_with_seq_and_source),
        cmocka_unit_test(rejects_bad_config),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
