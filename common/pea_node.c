#include "pea_node.h"

#include <errno.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <pea/pea_event_t.h>
#include <pea/pea_heartbeat_t.h>

#include "pea_wire.h"

#define PEA_MAX_PEERS 16

static const char *const channel_suffix[PEA_CH_COUNT] = {
    [PEA_CH_SENSOR] = "SENSOR",
    [PEA_CH_COMMAND] = "COMMAND",
    [PEA_CH_REFERENCE] = "REFERENCE",
    [PEA_CH_TRUTH] = "TRUTH",
    [PEA_CH_CONTROLLER_STATUS] = "CONTROLLER_STATUS",
    [PEA_CH_BRIDGE_STATUS] = "BRIDGE_STATUS",
    [PEA_CH_HEARTBEAT] = "HEARTBEAT",
    [PEA_CH_PARAM] = "PARAM",
    [PEA_CH_EVENT] = "EVENT",
    [PEA_CH_LOGGER_STATUS] = "LOGGER_STATUS",
};

typedef struct {
    char name[PEA_NODE_NAME_MAX];
    int8_t state;
} peer_t;

static void handle_heartbeat(pea_node_t *node, const pea_heartbeat_t *msg);

struct pea_node {
    lcm_t *lcm;
    char name[PEA_NODE_NAME_MAX];
    int32_t source_id;
    int8_t state;
    int64_t start_us;
    int64_t last_heartbeat_us;
    int64_t last_hello_reply_us;
    char channel[PEA_CH_COUNT][PEA_CHANNEL_NAME_MAX];
    int64_t seq[PEA_CH_COUNT];
    uint8_t *buffer[PEA_CH_COUNT];
    int buffer_bytes;
    peer_t peers[PEA_MAX_PEERS];
    int n_peers;
};

void pea_node_config_default(pea_node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->node_name = "node";
    cfg->source_id = PEA_SOURCE_TOOL;
}

static int64_t clock_us(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

int64_t pea_wall_us(void) { return clock_us(CLOCK_REALTIME); }
int64_t pea_monotonic_us(void) { return clock_us(CLOCK_MONOTONIC); }

pea_node_t *pea_node_create(const pea_node_config_t *cfg, int *err)
{
    int rc = PEA_NODE_E_ARG;
    pea_node_t *node = NULL;
    const char *prefix = cfg->channel_prefix ? cfg->channel_prefix : "PEA_";
    if (!cfg->node_name || strlen(cfg->node_name) >= PEA_NODE_NAME_MAX ||
        strlen(prefix) + 20 >= PEA_CHANNEL_NAME_MAX || cfg->publish_buffer_bytes < 0)
        goto fail;
    rc = PEA_NODE_E_NOMEM;
    node = calloc(1, sizeof *node);
    if (!node)
        goto fail;
    snprintf(node->name, sizeof node->name, "%s", cfg->node_name);
    node->source_id = cfg->source_id;
    node->buffer_bytes = cfg->publish_buffer_bytes ? cfg->publish_buffer_bytes : 65536;
    for (int ch = 0; ch < PEA_CH_COUNT; ch++) {
        snprintf(node->channel[ch], PEA_CHANNEL_NAME_MAX, "%s%s", prefix, channel_suffix[ch]);
        node->buffer[ch] = malloc((size_t)node->buffer_bytes);
        if (!node->buffer[ch])
            goto fail;
    }
    rc = PEA_NODE_E_LCM;
    /* lcm_create(NULL) reads LCM_DEFAULT_URL itself, then falls back to its default;
     * a receive buffer size needs the URL spelled out. */
    const char *url = cfg->lcm_url;
    char url_buffer[512];
    if (cfg->recv_buffer_bytes > 0) {
        const char *base = url ? url : getenv("LCM_DEFAULT_URL");
        if (!base || !base[0])
            base = "udpm://239.255.76.67:7667?ttl=0";
        if (strncmp(base, "udpm://", 7) == 0 && !strstr(base, "recv_buf_size=")) {
            snprintf(url_buffer, sizeof url_buffer, "%s%crecv_buf_size=%d", base,
                     strchr(base, '?') ? '&' : '?', cfg->recv_buffer_bytes);
            url = url_buffer;
        }
    }
    node->lcm = lcm_create(url);
    if (!node->lcm)
        goto fail;
    node->start_us = pea_monotonic_us();
    node->last_heartbeat_us = INT64_MIN / 2;
    node->last_hello_reply_us = INT64_MIN / 2;
    if (err)
        *err = PEA_NODE_OK;
    return node;
fail:
    pea_node_destroy(node);
    if (err)
        *err = rc;
    return NULL;
}

void pea_node_destroy(pea_node_t *node)
{
    if (!node)
        return;
    if (node->lcm)
        lcm_destroy(node->lcm);
    for (int ch = 0; ch < PEA_CH_COUNT; ch++)
        free(node->buffer[ch]);
    free(node);
}

lcm_t *pea_node_lcm(pea_node_t *node) { return node->lcm; }
const char *pea_node_channel(const pea_node_t *node, pea_channel_t ch) { return node->channel[ch]; }
const char *pea_node_name(const pea_node_t *node) { return node->name; }
int32_t pea_node_source_id(const pea_node_t *node) { return node->source_id; }

void *pea_node_buffer(pea_node_t *node, pea_channel_t ch, int *capacity_bytes)
{
    *capacity_bytes = node->buffer_bytes;
    return node->buffer[ch];
}

int64_t pea_node_next_seq(pea_node_t *node, pea_channel_t ch) { return node->seq[ch]++; }

int pea_node_send(pea_node_t *node, pea_channel_t ch, int encoded_bytes)
{
    if (encoded_bytes < 0)
        return PEA_NODE_E_ENCODE;
    if (lcm_publish(node->lcm, node->channel[ch], node->buffer[ch], (unsigned)encoded_bytes) != 0)
        return PEA_NODE_E_LCM;
    return PEA_NODE_OK;
}

int pea_node_heartbeat(pea_node_t *node, int8_t state)
{
    int64_t now_us = pea_monotonic_us();
    pea_heartbeat_t msg = {
        .node = node->name,
        .state = state,
        .uptime_us = now_us - node->start_us,
    };
    node->last_heartbeat_us = now_us;
    return PEA_NODE_PUBLISH(node, PEA_CH_HEARTBEAT, pea_heartbeat_t, &msg, pea_wall_us());
}

int pea_node_event(pea_node_t *node, int8_t severity, const char *code, int64_t sample_index,
                   const char *fmt, ...)
{
    char text[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    /* Warnings and worse also go to stderr: a person starting a node by hand sees
     * them. Events are rare transitions, never per-sample. */
    if (severity >= PEA_SEV_WARNING)
        fprintf(stderr, "%s: %s: %s\n", node->name, code, text);
    pea_event_t msg = {
        .node = node->name,
        .severity = severity,
        .code = (char *)code,
        .text = text,
        .sample_index = sample_index,
    };
    return PEA_NODE_PUBLISH(node, PEA_CH_EVENT, pea_event_t, &msg, pea_wall_us());
}

static void on_heartbeat(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void)channel;
    pea_node_t *node = user;
    pea_heartbeat_t decoded;
    if (PEA_WIRE_DECODE(pea_heartbeat_t, rbuf->data, (int)rbuf->data_size, &decoded) < 0)
        return; /* malformed: never handed to the decoder's mallocs */
    const pea_heartbeat_t *msg = &decoded;
    handle_heartbeat(node, msg);
    pea_heartbeat_t_decode_cleanup(&decoded);
}

static void handle_heartbeat(pea_node_t *node, const pea_heartbeat_t *msg)
{
    if (strcmp(msg->node, node->name) == 0 && msg->source_id == node->source_id)
        return; /* our own heartbeat, looped back */
    int i = 0;
    while (i < node->n_peers && strcmp(node->peers[i].name, msg->node) != 0)
        i++;
    if (i == node->n_peers && node->n_peers < PEA_MAX_PEERS) {
        snprintf(node->peers[i].name, PEA_NODE_NAME_MAX, "%s", msg->node);
        node->n_peers++;
    }
    if (i < node->n_peers)
        node->peers[i].state = msg->state;
    /* A starting peer wants to know who is up: answer now, at most every 50 ms. */
    int64_t now_us = pea_monotonic_us();
    if (msg->state == PEA_STATE_STARTING && now_us - node->last_hello_reply_us > 50000) {
        node->last_hello_reply_us = now_us;
        pea_node_heartbeat(node, node->state);
    }
}

lcm_subscription_t *pea_node_subscribe(pea_node_t *node, pea_channel_t ch,
                                       lcm_msg_handler_t handler, void *user)
{
    lcm_subscription_t *sub = lcm_subscribe(node->lcm, node->channel[ch], handler, user);
    if (sub)
        lcm_subscription_set_queue_capacity(sub, PEA_NODE_QUEUE_CAPACITY);
    return sub;
}

int pea_node_track_peers(pea_node_t *node)
{
    return pea_node_subscribe(node, PEA_CH_HEARTBEAT, on_heartbeat, node) ? PEA_NODE_OK : PEA_NODE_E_LCM;
}

bool pea_node_peer_ready(const pea_node_t *node, const char *name)
{
    for (int i = 0; i < node->n_peers; i++)
        if (strcmp(node->peers[i].name, name) == 0)
            return node->peers[i].state >= PEA_STATE_READY &&
                   node->peers[i].state <= PEA_STATE_RUNNING;
    return false;
}

void pea_node_set_state(pea_node_t *node, int8_t state) { node->state = state; }

int pea_node_heartbeat_tick(pea_node_t *node, int64_t period_us)
{
    if (pea_monotonic_us() - node->last_heartbeat_us < period_us)
        return PEA_NODE_OK;
    return pea_node_heartbeat(node, node->state);
}

int pea_node_handle_timeout(pea_node_t *node, int64_t timeout_us)
{
    struct pollfd pfd = {.fd = lcm_get_fileno(node->lcm), .events = POLLIN};
    int timeout_ms = (int)((timeout_us + 999) / 1000);
    int n = poll(&pfd, 1, timeout_ms);
    if (n < 0)
        return errno == EINTR ? 0 : PEA_NODE_E_LCM;
    if (n == 0)
        return 0;
    return lcm_handle(node->lcm) == 0 ? 1 : PEA_NODE_E_LCM;
}
