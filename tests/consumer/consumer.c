/* Uses the installed headers and libraries: publish one sensor sample over memq
 * and check it arrives with its value, seq and source id. */
#include <stdio.h>

#include <pea/pea_sensor_t.h>
#include <pea_node.h>

static int received;

static void on_sensor(const lcm_recv_buf_t *rbuf, const char *channel, const pea_sensor_t *msg, void *user)
{
    (void)rbuf; (void)channel; (void)user;
    received = msg->position_m[0] > 1.49e-6 && msg->position_m[0] < 1.51e-6 && msg->seq == 0 &&
               msg->source_id == 77;
}

int main(void)
{
    pea_node_config_t cfg;
    pea_node_config_default(&cfg);
    cfg.node_name = "consumer";
    cfg.source_id = 77;
    cfg.lcm_url = "memq://";
    pea_node_t *node = pea_node_create(&cfg, NULL, 0);
    if (!node)
        return 1;
    pea_sensor_t_subscribe(pea_node_lcm(node), pea_node_channel(node, PEA_CH_SENSOR), on_sensor, NULL);
    pea_sensor_t msg = {.sample_index = 0, .n_positions = 1, .position_m = {1.5e-6}};
    PEA_NODE_PUBLISH(node, PEA_CH_SENSOR, pea_sensor_t, &msg, 0);
    lcm_handle(pea_node_lcm(node));
    pea_node_destroy(node);
    printf(received ? "consumer: ok\n" : "consumer: FAIL\n");
    return received ? 0 : 1;
}
