/* The udpm transport: LCM's udpm wire protocol on the node's own sockets, so that any
 * LCM peer (liblcm, lcm-spy, lcm-logger) reads and writes the same datagrams.
 *
 * Sending: a message that fits one datagram is one LC02 datagram on a connected
 * socket, as liblcm writes it (several in one sendmmsg when held for a batch); a
 * longer one goes through liblcm, which fragments it (LC03).
 * Receiving: the node's own multicast socket, read in the caller's thread when it
 * waits (no reader thread, no notify pipe, no LCM queue: the socket buffer is the
 * queue); LC02 dispatched at once, LC03 through pea_udpm_reassembly; a kernel filter
 * (pea_udpm_filter) keeps unsubscribed LC02 channels out of the node's reads. */
#include <arpa/inet.h>
#include <errno.h>
#include <poll.h>
#include <regex.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "pea_transport.h"
#include "pea_udpm_filter.h"
#include "pea_udpm_reassembly.h"
#include "pea_udpm_wire.h"
#include "pea_wait.h"

#define RCVTIMEO_MIN_US 50000 /* a wait this long or longer blocks in the read itself */

typedef enum { MATCH_NAME, MATCH_ALL, MATCH_REGEX } match_t;

/* A subscription as this transport matches it. */
typedef struct {
    pea_subscription_t *sub; /* NULL: a free slot */
    match_t match;
    char channel[PEA_CHANNEL_NAME_MAX]; /* MATCH_NAME */
    regex_t regex;                      /* MATCH_REGEX: "^pattern$", as LCM anchors it */
} udpm_sub_t;

/* The control message of one received datagram: its kernel timestamp. */
typedef union {
    struct cmsghdr align;
    char bytes[CMSG_SPACE(sizeof(struct timeval))];
} rx_control_t;

/* One LC02 datagram of a batch: its header and the three parts' iovecs. */
typedef struct {
    uint8_t header[LCM_SHORT_HEADER_BYTES];
    struct iovec iov[3];
} tx_datagram_t;

#define BATCH_MAX PEA_NODE_BATCH_MAX

typedef struct {
    pea_transport_deliver_fn deliver;
    lcm_t *lcm;                   /* LC03 publishing; pea_node_lcm */
    pea_udpm_params_t params;
    bool kernel_filter;           /* configured */
    bool kernel_timestamps;       /* configured */
    int64_t busy_poll_us;         /* configured; 0: none */
    int fd;                       /* the receive socket; -1 until the first subscription */
    int tx_fd;                    /* LC02 datagrams to group:port */
    uint32_t tx_seqno;            /* LCM's per-sender message number */
    int n_batched;
    tx_datagram_t batch[BATCH_MAX];
    struct mmsghdr batch_msg[BATCH_MAX];
    int64_t rcvtimeo_us;          /* SO_RCVTIMEO now set on fd; 0: none (blocks forever) */
    int rx_batch;                 /* datagrams one recvmmsg may take */
    uint8_t *datagram;            /* rx_batch x (UDP_DATAGRAM_MAX + 1) */
    struct mmsghdr *rx_msg;       /* rx_batch each, allocated at create */
    struct iovec *rx_iov;
    struct sockaddr_in *rx_from;
    rx_control_t *rx_control;
    pea_udpm_reassembly_t frag;
    udpm_sub_t subs[PEA_TRANSPORT_SUBSCRIPTIONS_MAX];
    pea_node_rx_stats_t rx;
} udpm_t;

int pea_udpm_parse_url(const char *url, pea_udpm_params_t *out)
{
    if (strncmp(url, "udpm://", 7) != 0)
        return 1;
    const char *target = url + 7;
    size_t target_len = strcspn(target, "?");
    char addr[64] = "239.255.76.67";
    long port = 7667;
    if (target_len > 0) {
        size_t addr_len = strcspn(target, ":?");
        if (addr_len >= sizeof addr)
            return -1;
        memcpy(addr, target, addr_len);
        addr[addr_len] = '\0';
        if (target[addr_len] == ':') {
            char *end;
            port = strtol(target + addr_len + 1, &end, 0);
            if (end == target + addr_len + 1 || port < 0 || port > 65535)
                return -1;
        }
    }
    if (inet_aton(addr, &out->group) == 0)
        return -1;
    out->port_be = htons((uint16_t)port);
    out->recv_buf_bytes = 0;
    const char *arg = strstr(target, "recv_buf_size=");
    if (arg && arg > target + target_len)
        out->recv_buf_bytes = atoi(arg + strlen("recv_buf_size="));
    out->ttl = 0;
    arg = strstr(target, "ttl=");
    if (arg && arg > target + target_len)
        out->ttl = atoi(arg + strlen("ttl="));
    return out->ttl >= 0 && out->ttl <= 255 ? 0 : -1;
}

/* The receive socket, joined to the group as liblcm joins it: bound to the group
 * address and port, SO_REUSEADDR so every process on the host gets every datagram. */
static int open_rx_socket(udpm_t *t)
{
    int fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (fd < 0)
        return PEA_NODE_E_LCM;
    int one = 1;
    const pea_udpm_params_t *p = &t->params;
    struct sockaddr_in addr = {.sin_family = AF_INET, .sin_port = p->port_be, .sin_addr = p->group};
    struct ip_mreq mreq = {.imr_multiaddr = p->group, .imr_interface.s_addr = htonl(INADDR_ANY)};
    if (setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) != 0 ||
        (t->kernel_timestamps && setsockopt(fd, SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one) != 0) ||
        (p->recv_buf_bytes > 0 && /* past net.core.rmem_max when permitted (CAP_NET_ADMIN) */
         setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &p->recv_buf_bytes, sizeof p->recv_buf_bytes) != 0 &&
         setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &p->recv_buf_bytes, sizeof p->recv_buf_bytes) != 0) ||
        bind(fd, (struct sockaddr *)&addr, sizeof addr) != 0 ||
        setsockopt(fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) != 0) {
        close(fd);
        return PEA_NODE_E_LCM;
    }
    int granted = 0;
    socklen_t len = sizeof granted;
    if (getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &granted, &len) == 0)
        t->rx.recv_buffer_bytes = granted / 2; /* Linux reports twice what it books for data */
    t->fd = fd;
    return PEA_NODE_OK;
}

/* The send socket: LCM's own settings (multicast ttl from the URL, loopback on, so the
 * nodes of this host hear it), connected to group:port so the kernel keeps its route
 * instead of looking it up for every datagram. */
static int open_tx_socket(udpm_t *t)
{
    int fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    const unsigned char ttl_byte = (unsigned char)t->params.ttl, loop = 1;
    if (fd < 0)
        return PEA_NODE_E_LCM;
    const struct sockaddr_in to = {.sin_family = AF_INET, .sin_port = t->params.port_be, .sin_addr = t->params.group};
    if (setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl_byte, sizeof ttl_byte) != 0 ||
        setsockopt(fd, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop) != 0 ||
        connect(fd, (const struct sockaddr *)&to, sizeof to) != 0) {
        close(fd);
        return PEA_NODE_E_LCM;
    }
    t->tx_fd = fd;
    return PEA_NODE_OK;
}

static void destroy(void *impl)
{
    udpm_t *t = impl;
    if (!t)
        return;
    for (int i = 0; i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX; i++)
        if (t->subs[i].sub && t->subs[i].match == MATCH_REGEX)
            regfree(&t->subs[i].regex);
    if (t->lcm)
        lcm_destroy(t->lcm);
    if (t->fd >= 0)
        close(t->fd);
    if (t->tx_fd >= 0)
        close(t->tx_fd);
    free(t->datagram);
    free(t->rx_msg);
    free(t->rx_iov);
    free(t->rx_from);
    free(t->rx_control);
    pea_udpm_reassembly_free(&t->frag);
    free(t);
}

static lcm_t *get_lcm(void *impl) { return ((udpm_t *)impl)->lcm; }

/* Sends the batched datagrams in one sendmmsg (more if it sends fewer). A datagram the
 * kernel refuses (a firewall's drop: EPERM) is skipped, the others still go. */
static int flush(void *impl)
{
    udpm_t *t = impl;
    for (int i = 0; i < t->n_batched; i++)
        t->batch_msg[i] = (struct mmsghdr){.msg_hdr = {.msg_iov = t->batch[i].iov, .msg_iovlen = 3}};
    int sent = 0, rc = PEA_NODE_OK;
    while (sent < t->n_batched) {
        int n = sendmmsg(t->tx_fd, t->batch_msg + sent, (unsigned)(t->n_batched - sent), 0);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            rc = PEA_NODE_E_LCM;
            n = 1;
        }
        sent += n;
    }
    t->n_batched = 0;
    return rc;
}

static int publish(void *impl, const char *channel, const void *data, int bytes, bool hold)
{
    udpm_t *t = impl;
    const size_t channel_bytes = strlen(channel) + 1;
    if (channel_bytes + (size_t)bytes > LCM_SHORT_MESSAGE_MAX_BYTES) {
        if (flush(t) != 0) /* what was batched before goes first */
            return PEA_NODE_E_LCM;
        return lcm_publish(t->lcm, channel, data, (unsigned)bytes) == 0 ? PEA_NODE_OK : PEA_NODE_E_LCM;
    }
    if (t->n_batched == BATCH_MAX && flush(t) != 0)
        return PEA_NODE_E_LCM;
    tx_datagram_t *d = &t->batch[t->n_batched++];
    pea_put_be32(d->header, LCM_MAGIC_SHORT);
    pea_put_be32(d->header + 4, t->tx_seqno++);
    d->iov[0] = (struct iovec){d->header, sizeof d->header};
    d->iov[1] = (struct iovec){(void *)channel, channel_bytes};
    d->iov[2] = (struct iovec){(void *)data, (size_t)bytes};
    return hold ? PEA_NODE_OK : flush(t);
}

static bool matches(const udpm_sub_t *s, const char *channel)
{
    switch (s->match) {
    case MATCH_ALL:
        return true;
    case MATCH_NAME:
        return strcmp(s->channel, channel) == 0;
    case MATCH_REGEX:
        return regexec(&s->regex, channel, 0, NULL, 0) == 0;
    }
    return false;
}

static bool wanted(const void *ctx, const char *channel)
{
    const udpm_t *t = ctx;
    for (int i = 0; i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX; i++)
        if (t->subs[i].sub && matches(&t->subs[i], channel))
            return true;
    return false;
}

/* Rebuilt at every subscribe / unsubscribe: not on the real-time path. */
static void update_filter(udpm_t *t)
{
    if (t->fd < 0 || !t->kernel_filter)
        return;
    const char *names[PEA_TRANSPORT_SUBSCRIPTIONS_MAX];
    int n_names = 0;
    bool accept_all = false;
    for (int i = 0; i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX; i++) {
        if (!t->subs[i].sub)
            continue;
        if (t->subs[i].match == MATCH_NAME)
            names[n_names++] = t->subs[i].channel;
        else
            accept_all = true;
    }
    struct sock_filter prog[PEA_UDPM_FILTER_MAX_INSNS];
    const int n = pea_udpm_filter_compile(names, n_names, accept_all, prog);
    struct sock_fprog fprog = {.len = (unsigned short)n, .filter = prog};
    t->rx.kernel_filter = setsockopt(t->fd, SOL_SOCKET, SO_ATTACH_FILTER, &fprog, sizeof fprog) == 0;
}

/* exact: pattern is one channel's name. Otherwise ".*" takes every channel, a plain
 * name (no regex syntax) one, anything else is an LCM regex, matched whole (POSIX
 * extended syntax; liblcm's GRegex reads the common ones alike). */
static int subscribe(void *impl, const char *pattern, bool exact, int queue_capacity, pea_subscription_t *sub)
{
    (void)queue_capacity; /* the socket buffer is the queue */
    udpm_t *t = impl;
    int i = 0;
    while (i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX && t->subs[i].sub)
        i++;
    if (i == PEA_TRANSPORT_SUBSCRIPTIONS_MAX)
        return PEA_NODE_E_ARG;
    udpm_sub_t *s = &t->subs[i];
    if (!exact && strcmp(pattern, ".*") == 0) {
        s->match = MATCH_ALL;
    } else if (strlen(pattern) < sizeof s->channel && (exact || strpbrk(pattern, ".*+?[](){}|^$\\") == NULL)) {
        s->match = MATCH_NAME;
        memcpy(s->channel, pattern, strlen(pattern) + 1);
    } else {
        char anchored[PEA_NODE_PATTERN_MAX + 3];
        if (strlen(pattern) > PEA_NODE_PATTERN_MAX)
            return PEA_NODE_E_ARG;
        snprintf(anchored, sizeof anchored, "^%s$", pattern);
        if (regcomp(&s->regex, anchored, REG_EXTENDED | REG_NOSUB) != 0)
            return PEA_NODE_E_ARG;
        s->match = MATCH_REGEX;
    }
    if (t->fd < 0 && open_rx_socket(t) != 0) {
        if (s->match == MATCH_REGEX)
            regfree(&s->regex);
        return PEA_NODE_E_LCM;
    }
    s->sub = sub;
    update_filter(t);
    return PEA_NODE_OK;
}

static void unsubscribe(void *impl, pea_subscription_t *sub)
{
    udpm_t *t = impl;
    for (int i = 0; i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX; i++)
        if (t->subs[i].sub == sub) {
            if (t->subs[i].match == MATCH_REGEX)
                regfree(&t->subs[i].regex);
            t->subs[i].sub = NULL;
        }
    update_filter(t);
}

/* Hands one complete message to every subscription it matches. A handler may
 * unsubscribe (itself or another): the table never moves. */
static void dispatch(udpm_t *t, const char *channel, uint8_t *data, uint32_t size_bytes, int64_t recv_utime)
{
    lcm_recv_buf_t rbuf = {.data = data, .data_size = size_bytes, .recv_utime = recv_utime, .lcm = t->lcm};
    bool any = false;
    for (int i = 0; i < PEA_TRANSPORT_SUBSCRIPTIONS_MAX; i++) {
        udpm_sub_t *s = &t->subs[i];
        if (s->sub && matches(s, channel)) {
            any = true;
            t->deliver(s->sub, &rbuf, channel);
        }
    }
    if (any)
        t->rx.dispatched++;
    else
        t->rx.unsubscribed++;
}

static void on_datagram(udpm_t *t, uint8_t *pkt, size_t size, const struct sockaddr_in *from, int64_t recv_utime)
{
    t->rx.datagrams++;
    if (size < LCM_SHORT_HEADER_BYTES) {
        t->rx.bad++;
        return;
    }
    const uint32_t magic = pea_be32(pkt);
    if (magic == LCM_MAGIC_SHORT) {
        int n = pea_udpm_channel_length(pkt + LCM_SHORT_HEADER_BYTES, size - LCM_SHORT_HEADER_BYTES);
        if (n < 0) {
            t->rx.bad++;
            return;
        }
        size_t offset = LCM_SHORT_HEADER_BYTES + (size_t)n + 1;
        dispatch(t, (const char *)pkt + LCM_SHORT_HEADER_BYTES, pkt + offset, (uint32_t)(size - offset), recv_utime);
    } else if (magic == LCM_MAGIC_LONG) {
        if (pea_udpm_reassembly_add(&t->frag, pkt, size, from, wanted, t, &t->rx))
            dispatch(t, t->frag.channel, t->frag.data, t->frag.size_bytes, recv_utime);
    } else {
        t->rx.bad++;
    }
}

/* Points the receive vectors at the datagram buffers again (recvmmsg shortens them). */
static void prepare_rx(udpm_t *t)
{
    for (int i = 0; i < t->rx_batch; i++) {
        t->rx_iov[i] = (struct iovec){.iov_base = t->datagram + (size_t)i * (UDP_DATAGRAM_MAX + 1),
                                      .iov_len = UDP_DATAGRAM_MAX};
        t->rx_msg[i].msg_hdr = (struct msghdr){
            .msg_name = &t->rx_from[i], .msg_namelen = sizeof t->rx_from[i], .msg_iov = &t->rx_iov[i],
            .msg_iovlen = 1, .msg_control = t->rx_control[i].bytes, .msg_controllen = sizeof t->rx_control[i].bytes};
    }
}

/* Dispatches the n datagrams recvmmsg took, each with its receive time. */
static void dispatch_rx(udpm_t *t, int n)
{
    const int64_t taken_us = t->kernel_timestamps ? 0 : pea_wall_us();
    for (int i = 0; i < n; i++) {
        struct msghdr *msg = &t->rx_msg[i].msg_hdr;
        int64_t recv_utime = taken_us;
        for (struct cmsghdr *c = CMSG_FIRSTHDR(msg); c; c = CMSG_NXTHDR(msg, c))
            if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMP) {
                struct timeval tv;
                memcpy(&tv, CMSG_DATA(c), sizeof tv);
                recv_utime = (int64_t)tv.tv_sec * 1000000 + tv.tv_usec;
            }
        if (recv_utime == 0)
            recv_utime = pea_wall_us();
        on_datagram(t, t->rx_iov[i].iov_base, t->rx_msg[i].msg_len, &t->rx_from[i], recv_utime);
    }
}

/* One read without waiting, for the busy poll: the count taken, 0 when none, negative. */
static int read_now(void *ctx)
{
    udpm_t *t = ctx;
    const int n = recvmmsg(t->fd, t->rx_msg, (unsigned)t->rx_batch, MSG_DONTWAIT, NULL);
    if (n >= 0)
        return n;
    return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR ? 0 : PEA_NODE_E_LCM;
}

/* timeout_us rounded down to 1, 2 or 5 times a power of ten (>= 40 % of it): the
 * receive timeout a long wait sets, so that the next wait, asking for a little less,
 * finds it already set. */
static int64_t timeout_step_us(int64_t timeout_us)
{
    int64_t decade = 1;
    while (decade <= timeout_us / 10)
        decade *= 10;
    return timeout_us >= 5 * decade ? 5 * decade : timeout_us >= 2 * decade ? 2 * decade : decade;
}

/* Up to rx_batch datagrams in one recvmmsg: with timeout_us 0 only those already
 * queued. With busy_poll_us, first the busy poll (pea_spin of reads that do not wait).
 * A wait of RCVTIMEO_MIN_US or more blocks in the call itself (one system call a wait)
 * for up to timeout_step_us(timeout_us) (SO_RCVTIMEO, set when that changes; the kernel
 * rounds it up to its tick, a few ms, harmless at that length), the rest already queued
 * (MSG_WAITFORONE). A shorter wait, a deadline's, is a ppoll (precise to the
 * microsecond) and then the read. Returning before timeout_us is allowed: callers loop
 * to their deadline. The count read and dispatched, 0: none (or a signal came),
 * negative: error. */
static int read_datagrams(udpm_t *t, int64_t timeout_us)
{
    if (t->busy_poll_us > 0 && timeout_us > 0) {
        prepare_rx(t); /* a read that finds nothing writes nothing into them */
        int64_t spun_us = 0;
        const int n = pea_spin(read_now, t, timeout_us < t->busy_poll_us ? timeout_us : t->busy_poll_us, &spun_us);
        if (n > 0)
            dispatch_rx(t, n);
        timeout_us -= spun_us;
        if (n != 0 || timeout_us <= 0)
            return n;
    }
    const bool block = timeout_us >= RCVTIMEO_MIN_US;
    const int64_t step_us = block ? timeout_step_us(timeout_us) : 0;
    if (block && step_us != t->rcvtimeo_us) {
        const struct timeval tv = {.tv_sec = (time_t)(step_us / 1000000), .tv_usec = (suseconds_t)(step_us % 1000000)};
        if (setsockopt(t->fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv) != 0)
            return PEA_NODE_E_LCM;
        t->rcvtimeo_us = step_us;
    }
    if (!block && timeout_us > 0) {
        struct pollfd one = {.fd = t->fd, .events = POLLIN};
        const int ready = pea_poll(&one, 1, timeout_us, 0);
        if (ready <= 0)
            return ready == 0 ? 0 : PEA_NODE_E_LCM;
    }
    prepare_rx(t);
    const int n = recvmmsg(t->fd, t->rx_msg, (unsigned)t->rx_batch, block ? MSG_WAITFORONE : MSG_DONTWAIT, NULL);
    if (n < 0)
        return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR ? 0 : PEA_NODE_E_LCM;
    dispatch_rx(t, n);
    return n;
}

/* One datagram a call (or a batch: receive_batch), waited for in the read itself; no
 * drain ending in EAGAIN. Callers loop until what they wait for came. */
static int handle(void *impl, int64_t timeout_us)
{
    udpm_t *t = impl;
    if (t->fd < 0) /* nothing subscribed yet: nothing to read, only the wait */
        return pea_poll(NULL, 0, timeout_us, 0) < 0 ? PEA_NODE_E_LCM : 0;
    const int rc = read_datagrams(t, timeout_us);
    return rc > 0 ? 1 : rc;
}

static int get_fileno(void *impl) { return ((udpm_t *)impl)->fd; }

static void rx_stats(const void *impl, pea_node_rx_stats_t *out) { *out = ((const udpm_t *)impl)->rx; }

static const pea_transport_vtable_t udpm_vtable = {
    .name = "udpm", .own_socket = true, .destroy = destroy, .lcm = get_lcm, .publish = publish,
    .flush = flush, .subscribe = subscribe, .unsubscribe = unsubscribe, .handle = handle,
    .fileno = get_fileno, .rx_stats = rx_stats,
};

int pea_transport_udpm_create(const pea_node_config_t *cfg, const char *url, const pea_udpm_params_t *params,
                              pea_transport_deliver_fn deliver, pea_transport_t *out)
{
    int rc = PEA_NODE_E_NOMEM;
    udpm_t *t = calloc(1, sizeof *t);
    if (!t)
        goto fail;
    t->fd = -1;
    t->tx_fd = -1;
    t->deliver = deliver;
    t->params = *params;
    t->kernel_filter = cfg->kernel_filter;
    t->kernel_timestamps = cfg->kernel_timestamps;
    t->busy_poll_us = cfg->busy_poll_us;
    rc = PEA_NODE_E_LCM;
    t->lcm = lcm_create(url);
    if (!t->lcm || open_tx_socket(t) != 0)
        goto fail;
    rc = PEA_NODE_E_ARG;
    if (cfg->max_message_bytes < 0)
        goto fail;
    rc = PEA_NODE_E_NOMEM;
    t->rx_batch = cfg->receive_batch > 1 ? (cfg->receive_batch < PEA_NODE_DRAIN_MAX ? cfg->receive_batch
                                                                                   : PEA_NODE_DRAIN_MAX) : 1;
    const size_t n = (size_t)t->rx_batch;
    t->datagram = malloc(n * (UDP_DATAGRAM_MAX + 1));
    t->rx_msg = calloc(n, sizeof *t->rx_msg);
    t->rx_iov = calloc(n, sizeof *t->rx_iov);
    t->rx_from = calloc(n, sizeof *t->rx_from);
    t->rx_control = calloc(n, sizeof *t->rx_control);
    if (!t->datagram || !t->rx_msg || !t->rx_iov || !t->rx_from || !t->rx_control ||
        pea_udpm_reassembly_init(&t->frag, cfg->max_message_bytes ? (uint32_t)cfg->max_message_bytes
                                                                  : 256 * 1024) != 0)
        goto fail;
    *out = (pea_transport_t){&udpm_vtable, t};
    return PEA_NODE_OK;
fail:
    destroy(t);
    return rc;
}
