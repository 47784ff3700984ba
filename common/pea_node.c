#include "pea_node.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <pea/pea_event_t.h>
#include <pea/pea_heartbeat_t.h>

#include "pea_guard.h"
#include "pea_transport.h"
#include "pea_wait.h"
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
    [PEA_CH_PARAM_LIST] = "PARAM_LIST",
};

typedef struct {
    char name[PEA_NODE_NAME_MAX];
    int8_t state;
    bool answered;                /* it answered this node's hello_nonce: live, not a recording */
} peer_t;

struct pea_subscription {
    lcm_msg_handler_t handler;
    void *user;
    bool active;
};

struct pea_node {
    pea_transport_t transport;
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
    bool batching;                /* between pea_node_batch_begin and _end */
    bool batched[PEA_CH_COUNT];   /* the transport may still hold this channel's buffer */
    bool tx_failed;               /* a flush in pea_node_buffer failed: the next send says so */
    int64_t busy_poll_us;         /* configured; 0: none */
    peer_t peers[PEA_MAX_PEERS];
    int n_peers;
    pea_subscription_t subs[PEA_NODE_SUBSCRIPTIONS_MAX];
    int64_t hello_nonce, answers_nonce; /* heartbeat_t's: this process's, the peer's it answers */
    pea_auth_t *auth;             /* pea_node_set_auth: signs heartbeats and events */
    pea_guard_t heartbeat_guard;  /* ... and peers' heartbeats must be signed */
    int64_t messages_malformed;   /* pea_node_count_malformed, published in heartbeats */
};

void pea_node_config_default(pea_node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->node_name = "node";
    cfg->source_id = PEA_SOURCE_TOOL;
    cfg->direct_receive = true;
    cfg->kernel_filter = true;
}

static int64_t clock_us(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

int64_t pea_wall_us(void) { return clock_us(CLOCK_REALTIME); }
int64_t pea_monotonic_us(void) { return clock_us(CLOCK_MONOTONIC); }

/* The transport's delivery: the subscription's handler, unless it was released in the
 * meantime (by another handler of the same message). */
static void deliver(pea_subscription_t *sub, const lcm_recv_buf_t *rbuf, const char *channel)
{
    if (sub->active)
        sub->handler(rbuf, channel, sub->user);
}

pea_node_t *pea_node_create(const pea_node_config_t *cfg, char *why, size_t why_bytes)
{
    pea_node_t *node = NULL;
    const char *prefix = cfg->channel_prefix ? cfg->channel_prefix : "PEA_";
    const char *url = cfg->lcm_url ? cfg->lcm_url : "the default URL";
    if (!cfg->node_name || strlen(cfg->node_name) >= PEA_NODE_NAME_MAX ||
        strlen(prefix) + 20 >= PEA_CHANNEL_NAME_MAX || cfg->publish_buffer_bytes < 0 ||
        cfg->busy_poll_us < 0) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, "pea_node: node_name must be under %d characters, channel_prefix under %d, "
                     "publish_buffer_bytes and busy_poll_us >= 0", PEA_NODE_NAME_MAX, PEA_CHANNEL_NAME_MAX - 20);
        goto fail;
    }
    node = calloc(1, sizeof *node);
    if (!node)
        goto no_memory;
    snprintf(node->name, sizeof node->name, "%s", cfg->node_name);
    node->source_id = cfg->source_id;
    node->busy_poll_us = cfg->busy_poll_us;
    node->buffer_bytes = cfg->publish_buffer_bytes ? cfg->publish_buffer_bytes : 65536;
    for (int ch = 0; ch < PEA_CH_COUNT; ch++) {
        snprintf(node->channel[ch], PEA_CHANNEL_NAME_MAX, "%s%s", prefix, channel_suffix[ch]);
        node->buffer[ch] = malloc((size_t)node->buffer_bytes);
        if (!node->buffer[ch])
            goto no_memory;
    }
    int rc = pea_transport_open(cfg, deliver, &node->transport);
    if (rc != PEA_NODE_OK) {
        if (why && why_bytes > 0)
            snprintf(why, why_bytes, rc == PEA_NODE_E_ARG ? "pea_node: LCM URL %s: a malformed option"
                     : rc == PEA_NODE_E_NOMEM ? "pea_node: LCM URL %s: out of memory"
                     : "pea_node: LCM URL %s: lcm_create or a socket call failed", url);
        goto fail;
    }
    node->start_us = pea_monotonic_us();
    node->last_heartbeat_us = INT64_MIN / 2;
    node->last_hello_reply_us = INT64_MIN / 2;
    return node;
no_memory:
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, "pea_node: out of memory");
fail:
    pea_node_destroy(node);
    return NULL;
}

void pea_node_destroy(pea_node_t *node)
{
    if (!node)
        return;
    pea_transport_close(&node->transport);
    for (int ch = 0; ch < PEA_CH_COUNT; ch++)
        free(node->buffer[ch]);
    free(node);
}

lcm_t *pea_node_lcm(pea_node_t *node) { return node->transport.vt->lcm(node->transport.impl); }

bool pea_node_direct_active(const pea_node_t *node)
{
    return node->transport.vt->own_socket && node->transport.vt->fileno(node->transport.impl) >= 0;
}

int pea_node_fileno(pea_node_t *node) { return node->transport.vt->fileno(node->transport.impl); }

void pea_node_rx_stats(const pea_node_t *node, pea_node_rx_stats_t *out)
{
    node->transport.vt->rx_stats(node->transport.impl, out);
}

const char *pea_node_channel(const pea_node_t *node, pea_channel_t ch) { return node->channel[ch]; }
const char *pea_node_name(const pea_node_t *node) { return node->name; }
int32_t pea_node_source_id(const pea_node_t *node) { return node->source_id; }

/* Sends what the transport holds of a batch; the buffers are the node's again. */
static int flush(pea_node_t *node)
{
    memset(node->batched, 0, sizeof node->batched);
    return node->transport.vt->flush(node->transport.impl);
}

void *pea_node_buffer(pea_node_t *node, pea_channel_t ch, int *capacity_bytes)
{
    /* A channel already in the batch goes out before its buffer is written again. */
    if (node->batched[ch])
        node->tx_failed |= flush(node) != 0;
    *capacity_bytes = node->buffer_bytes;
    return node->buffer[ch];
}

int64_t pea_node_next_seq(pea_node_t *node, pea_channel_t ch) { return node->seq[ch]++; }

int pea_node_send(pea_node_t *node, pea_channel_t ch, int encoded_bytes)
{
    if (encoded_bytes < 0)
        return PEA_NODE_E_ENCODE;
    if (node->tx_failed) { /* pea_node_buffer's flush, for a channel batched twice */
        node->tx_failed = false;
        return PEA_NODE_E_LCM;
    }
    node->batched[ch] |= node->batching;
    return node->transport.vt->publish(node->transport.impl, node->channel[ch], node->buffer[ch], encoded_bytes,
                                       node->batching);
}

void pea_node_batch_begin(pea_node_t *node) { node->batching = true; }

int pea_node_batch_end(pea_node_t *node)
{
    node->batching = false;
    return flush(node);
}

void pea_node_count_malformed(pea_node_t *node) { node->messages_malformed++; }

int pea_node_heartbeat(pea_node_t *node, int8_t state)
{
    int64_t now_us = pea_monotonic_us();
    pea_node_rx_stats_t rx;
    pea_node_rx_stats(node, &rx);
    pea_heartbeat_t msg = {
        .node = node->name,
        .state = state,
        .uptime_us = now_us - node->start_us,
        .hello_nonce = node->hello_nonce,
        .answers_nonce = node->answers_nonce,
        .rx_bad = rx.bad,
        .rx_fragments_inconsistent = rx.fragments_inconsistent,
        .messages_malformed = node->messages_malformed,
    };
    node->last_heartbeat_us = now_us;
    return PEA_AUTH_PUBLISH(node, node->auth, PEA_CH_HEARTBEAT, pea_heartbeat_t, &msg, pea_wall_us());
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
    return PEA_AUTH_PUBLISH(node, node->auth, PEA_CH_EVENT, pea_event_t, &msg, pea_wall_us());
}

static void handle_heartbeat(pea_node_t *node, const pea_heartbeat_t *msg)
{
    int i = 0;
    while (i < node->n_peers && strcmp(node->peers[i].name, msg->node) != 0)
        i++;
    if (i == node->n_peers && node->n_peers < PEA_MAX_PEERS) {
        snprintf(node->peers[i].name, PEA_NODE_NAME_MAX, "%s", msg->node);
        node->n_peers++;
    }
    if (i < node->n_peers) {
        node->peers[i].state = msg->state;
        /* 0: a peer that does not echo (not a pea node); accepted only without a key. */
        if (msg->answers_nonce == node->hello_nonce || (!node->auth && msg->answers_nonce == 0))
            node->peers[i].answered = true;
    }
    /* A starting peer wants to know who is up: answer now, at most every 50 ms, with
     * its nonce (the answer is the proof that this node is alive now). */
    int64_t now_us = pea_monotonic_us();
    if (msg->state == PEA_STATE_STARTING)
        node->answers_nonce = msg->hello_nonce;
    if (msg->state == PEA_STATE_STARTING && now_us - node->last_hello_reply_us > 50000) {
        node->last_hello_reply_us = now_us;
        pea_node_heartbeat(node, node->state);
    }
}

static void on_heartbeat(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    pea_node_t *node = user;
    pea_heartbeat_t decoded;
    if (PEA_WIRE_DECODE(pea_heartbeat_t, rbuf->data, (int)rbuf->data_size, &decoded) < 0) {
        node->messages_malformed++; /* never handed to the decoder's mallocs */
        return;
    }
    const bool own = strcmp(decoded.node, node->name) == 0 && decoded.source_id == node->source_id;
    if (!own && (!node->auth || pea_guard_check(&node->heartbeat_guard, channel, rbuf->data,
                                                (int)rbuf->data_size, -1) == PEA_GUARD_ACCEPT))
        handle_heartbeat(node, &decoded);
    pea_heartbeat_t_decode_cleanup(&decoded);
}

/* A subscription in the node's table, registered with the transport; NULL when the
 * table is full or the transport refused. */
static pea_subscription_t *add_subscription(pea_node_t *node, const char *pattern, bool exact,
                                            lcm_msg_handler_t handler, void *user, int queue_capacity)
{
    int i = 0;
    while (i < PEA_NODE_SUBSCRIPTIONS_MAX && node->subs[i].active)
        i++;
    if (i == PEA_NODE_SUBSCRIPTIONS_MAX || !handler)
        return NULL;
    pea_subscription_t *sub = &node->subs[i];
    *sub = (pea_subscription_t){.handler = handler, .user = user, .active = true};
    if (node->transport.vt->subscribe(node->transport.impl, pattern, exact, queue_capacity, sub) != PEA_NODE_OK) {
        sub->active = false;
        return NULL;
    }
    return sub;
}

pea_subscription_t *pea_node_subscribe(pea_node_t *node, pea_channel_t ch, lcm_msg_handler_t handler, void *user)
{
    return add_subscription(node, node->channel[ch], true, handler, user, PEA_NODE_QUEUE_CAPACITY);
}

pea_subscription_t *pea_node_subscribe_all(pea_node_t *node, const char *regex, lcm_msg_handler_t handler,
                                           void *user, int queue_capacity)
{
    return add_subscription(node, regex, false, handler, user, queue_capacity);
}

int pea_node_unsubscribe(pea_node_t *node, pea_subscription_t *sub)
{
    if (!sub || sub < node->subs || sub >= node->subs + PEA_NODE_SUBSCRIPTIONS_MAX || !sub->active)
        return PEA_NODE_E_ARG;
    sub->active = false;
    node->transport.vt->unsubscribe(node->transport.impl, sub);
    return PEA_NODE_OK;
}

int pea_node_track_peers(pea_node_t *node)
{
    node->hello_nonce = pea_guard_new_run_nonce();
    return pea_node_subscribe(node, PEA_CH_HEARTBEAT, on_heartbeat, node) ? PEA_NODE_OK : PEA_NODE_E_LCM;
}

void pea_node_set_auth(pea_node_t *node, pea_auth_t *auth)
{
    node->auth = auth;
    /* Heartbeats carry the sender's wall clock: older than 2 s is a recording. */
    const pea_guard_config_t g = {.node = node, .auth = auth, .what = "heartbeat",
                                  .reject_code = "heartbeat_rejected", .max_age_us = 2000000};
    pea_guard_init(&node->heartbeat_guard, &g);
}

bool pea_node_peer_ready(const pea_node_t *node, const char *name)
{
    for (int i = 0; i < node->n_peers; i++)
        if (strcmp(node->peers[i].name, name) == 0)
            return node->peers[i].answered && node->peers[i].state >= PEA_STATE_READY &&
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

int pea_node_poll(const pea_node_t *node, struct pollfd *fds, int n, int64_t timeout_us)
{
    return pea_poll(fds, n, timeout_us, node->busy_poll_us);
}

int pea_node_handle_timeout(pea_node_t *node, int64_t timeout_us)
{
    return node->transport.vt->handle(node->transport.impl, timeout_us);
}
