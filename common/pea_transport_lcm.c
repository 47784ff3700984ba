/* The liblcm transport: liblcm publishes, subscribes, queues and dispatches (its
 * reader thread, notify pipe and per-subscription queues); for every provider liblcm
 * has (memq, file, udpm when asked with pea_direct=0). */
#include <poll.h>
#include <stdlib.h>

#include "pea_transport.h"
#include "pea_wait.h"

typedef struct {
    lcm_subscription_t *lcm_sub; /* NULL: a free slot */
    pea_subscription_t *sub;
    struct lcm_transport *t;
} binding_t;

typedef struct lcm_transport {
    lcm_t *lcm;
    pea_transport_deliver_fn deliver;
    int64_t busy_poll_us;
    binding_t bindings[PEA_TRANSPORT_SUBSCRIPTIONS_MAX];
} lcm_transport_t;

static void destroy(void *impl)
{
    lcm_transport_t *t = impl;
    if (!t)
        return;
    if (t->lcm)
        lcm_destroy(t->lcm);
    free(t);
}

static lcm_t *get_lcm(void *impl) { return ((lcm_transport_t *)impl)->lcm; }

static int publish(void *impl, const char *channel, const void *data, int bytes, bool hold)
{
    (void)hold; /* liblcm sends at once */
    lcm_transport_t *t = impl;
    return lcm_publish(t->lcm, channel, data, (unsigned)bytes) == 0 ? PEA_NODE_OK : PEA_NODE_E_LCM;
}

static int flush(void *impl)
{
    (void)impl;
    return PEA_NODE_OK;
}

static void on_lcm_message(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    binding_t *b = user;
    b->t->deliver(b->sub, rbuf, channel);
}

static int subscribe(void *impl, const char *pattern, bool exact, int queue_capacity, pea_subscription_t *sub)
{
    (void)exact; /* liblcm reads every pattern as a regex; a node's channel names have no syntax */
    lcm_transport_t *t = impl;
    int i = 0;
    while (i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX && t->bindings[i].lcm_sub)
        i++;
    if (i == PEA_TRANSPORT_SUBSCRIPTIONS_MAX)
        return PEA_NODE_E_ARG;
    binding_t *b = &t->bindings[i];
    b->t = t;
    b->sub = sub;
    b->lcm_sub = lcm_subscribe(t->lcm, pattern, on_lcm_message, b);
    if (!b->lcm_sub)
        return PEA_NODE_E_LCM;
    lcm_subscription_set_queue_capacity(b->lcm_sub, queue_capacity);
    return PEA_NODE_OK;
}

static void unsubscribe(void *impl, pea_subscription_t *sub)
{
    lcm_transport_t *t = impl;
    for (int i = 0; i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX; i++)
        if (t->bindings[i].lcm_sub && t->bindings[i].sub == sub) {
            lcm_unsubscribe(t->lcm, t->bindings[i].lcm_sub);
            t->bindings[i].lcm_sub = NULL;
        }
}

/* One message of liblcm's queue when its notify pipe is readable within timeout_us. */
static int handle(void *impl, int64_t timeout_us)
{
    lcm_transport_t *t = impl;
    struct pollfd pfd = {.fd = lcm_get_fileno(t->lcm), .events = POLLIN};
    const int ready = pea_poll(&pfd, 1, timeout_us, t->busy_poll_us);
    if (ready < 0)
        return PEA_NODE_E_LCM;
    if (ready == 0 || !(pfd.revents & POLLIN))
        return 0;
    return lcm_handle(t->lcm) == 0 ? 1 : PEA_NODE_E_LCM;
}

static int get_fileno(void *impl) { return lcm_get_fileno(((lcm_transport_t *)impl)->lcm); }

static void rx_stats(const void *impl, pea_node_rx_stats_t *out)
{
    (void)impl;
    *out = (pea_node_rx_stats_t){0}; /* liblcm keeps its counts to itself */
}

static const pea_transport_vtable_t lcm_vtable = {
    .name = "liblcm", .own_socket = false, .destroy = destroy, .lcm = get_lcm, .publish = publish,
    .flush = flush, .subscribe = subscribe, .unsubscribe = unsubscribe, .handle = handle,
    .fileno = get_fileno, .rx_stats = rx_stats,
};

int pea_transport_lcm_create(const pea_node_config_t *cfg, const char *url, pea_transport_deliver_fn deliver,
                             pea_transport_t *out)
{
    int rc = PEA_NODE_E_NOMEM;
    lcm_transport_t *t = calloc(1, sizeof *t);
    if (!t)
        goto fail;
    t->deliver = deliver;
    t->busy_poll_us = cfg->busy_poll_us;
    rc = PEA_NODE_E_LCM;
    t->lcm = lcm_create(url);
    if (!t->lcm)
        goto fail;
    *out = (pea_transport_t){&lcm_vtable, t};
    return PEA_NODE_OK;
fail:
    destroy(t);
    return rc;
}
