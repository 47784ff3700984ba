/* pea_transport: how a node's messages reach the wire and come back, behind one
 * interface that pea_node_create chooses once, as LCM's providers are a vtable
 * (lcm_provider_vtable_t in liblcm's lcm_internal.h). Internal to pea_node.
 *
 *   udpm    pea_transport_udpm.c: LCM's udpm wire protocol on the node's own sockets
 *           (LC02 datagrams sent directly, LC03 fragments reassembled by
 *           pea_udpm_reassembly, a kernel channel filter from pea_udpm_filter); for a
 *           udpm URL unless direct_receive is false or the URL says pea_direct=0.
 *   liblcm  pea_transport_lcm.c: liblcm does everything (memq, file, udpm on request).
 *
 * Both deliver each received message to the subscriptions it matches by calling the
 * deliver function given at open, with the subscription pea_node handed to subscribe:
 * the transport never sees handlers; pea_node never sees sockets. Return codes: 0 ok,
 * negative pea_node_error_t. */
#ifndef PEA_TRANSPORT_H
#define PEA_TRANSPORT_H

#include <stdbool.h>
#include <netinet/in.h>
#include <stdint.h>
#include <lcm/lcm.h>

#include "pea_node.h"

/* Subscriptions a transport holds at once. */
#define PEA_TRANSPORT_SUBSCRIPTIONS_MAX PEA_NODE_SUBSCRIPTIONS_MAX

/* Hands one received message to subscription sub; rbuf and channel are valid only
 * during the call. */
typedef void (*pea_transport_deliver_fn)(pea_subscription_t *sub, const lcm_recv_buf_t *rbuf, const char *channel);

typedef struct {
    const char *name;       /* "udpm" or "liblcm" */
    bool own_socket;        /* receives on the node's own socket (pea_node_direct_active) */
    void (*destroy)(void *impl);
    lcm_t *(*lcm)(void *impl);
    /* Sends bytes of data on channel. hold: may keep them (channel and data untouched
     * until flush) to send several in one system call; otherwise sent before return. */
    int (*publish)(void *impl, const char *channel, const void *data, int bytes, bool hold);
    int (*flush)(void *impl);
    /* pattern: a channel name (exact), or an LCM regex (the whole name must match);
     * queue_capacity: messages liblcm may queue for it (udpm: the socket buffer is the
     * queue). sub: handed back with every message delivered for it. */
    int (*subscribe)(void *impl, const char *pattern, bool exact, int queue_capacity, pea_subscription_t *sub);
    void (*unsubscribe)(void *impl, pea_subscription_t *sub);
    /* Waits up to timeout_us for traffic and delivers it (pea_node_handle_timeout). */
    int (*handle)(void *impl, int64_t timeout_us);
    int (*fileno)(void *impl);
    void (*rx_stats)(const void *impl, pea_node_rx_stats_t *out);
} pea_transport_vtable_t;

typedef struct {
    const pea_transport_vtable_t *vt;
    void *impl;
} pea_transport_t;

/* Resolves cfg->lcm_url as lcm_create(NULL) would (LCM_DEFAULT_URL, then LCM's
 * default), takes pea_direct= out of it, adds recv_buf_size, and creates the transport
 * it names. 0 ok (*out set), else negative with *out zeroed. */
int pea_transport_open(const pea_node_config_t *cfg, pea_transport_deliver_fn deliver, pea_transport_t *out);
void pea_transport_close(pea_transport_t *t);

/* The two implementations, for pea_transport_open. url: resolved as above. */
typedef struct {
    struct in_addr group;
    uint16_t port_be;
    int recv_buf_bytes;
    int ttl;
} pea_udpm_params_t;
/* "udpm://GROUP[:PORT][?k=v&...]" as liblcm reads it (defaults 239.255.76.67:7667,
 * ttl 0). 0: udpm, 1: another provider, -1: malformed. */
int pea_udpm_parse_url(const char *url, pea_udpm_params_t *out);
int pea_transport_udpm_create(const pea_node_config_t *cfg, const char *url, const pea_udpm_params_t *params,
                              pea_transport_deliver_fn deliver, pea_transport_t *out);
int pea_transport_lcm_create(const pea_node_config_t *cfg, const char *url, pea_transport_deliver_fn deliver,
                             pea_transport_t *out);

#endif
