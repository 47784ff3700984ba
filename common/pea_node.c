#include "pea_node.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <linux/filter.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <pea/pea_event_t.h>
#include <pea/pea_heartbeat_t.h>

#include "pea_wire.h"

#define PEA_MAX_PEERS 16
#define PEA_MAX_SUBSCRIPTIONS 32

/* LCM's udpm wire format (liblcm lcm_udpm.c, udpm_util.h): big-endian headers. */
#define LCM_MAGIC_SHORT 0x4c433032u /* "LC02": header, channel NUL, payload */
#define LCM_MAGIC_LONG 0x4c433033u  /* "LC03": one fragment of a larger message */
#define LCM_SHORT_HEADER_BYTES 8    /* magic, seqno */
#define LCM_LONG_HEADER_BYTES 20    /* magic, seqno, size, offset, fragment no, count */
#define LCM_CHANNEL_MAX 63          /* LCM_MAX_CHANNEL_NAME_LENGTH */
#define UDP_DATAGRAM_MAX 65536
#define LCM_SHORT_MESSAGE_MAX_BYTES 65499 /* channel, NUL, payload; liblcm 1.5 udpm_util.h on Linux */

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

static void put_be32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)(v >> 16);
    p[2] = (uint8_t)(v >> 8);
    p[3] = (uint8_t)v;
}

typedef struct {
    char name[PEA_NODE_NAME_MAX];
    int8_t state;
} peer_t;

static void handle_heartbeat(pea_node_t *node, const pea_heartbeat_t *msg);

/* A subscription of the direct path. Handed out as an lcm_subscription_t pointer
 * (opaque to callers); pea_node_unsubscribe tells the two kinds apart by address. */
typedef struct {
    char channel[PEA_CHANNEL_NAME_MAX];
    lcm_msg_handler_t handler;
    void *user;
    bool active;
    bool all;     /* every channel (pea_node_subscribe_all) */
} direct_sub_t;

/* The control message of one received datagram: its kernel timestamp. */
typedef union {
    struct cmsghdr align;
    char bytes[CMSG_SPACE(sizeof(struct timeval))];
} rx_control_t;

/* One LC02 datagram of direct publishing: its header and the three parts' iovecs. */
typedef struct {
    uint8_t header[LCM_SHORT_HEADER_BYTES];
    struct iovec iov[3];
} tx_datagram_t;

/* The one LC03 message being reassembled: keyed by sender and its LCM seqno. */
typedef struct {
    bool active;
    struct sockaddr_in from;
    uint32_t seqno;
    uint32_t size_bytes;
    uint32_t received_bytes;  /* the message's first bytes, [0, received_bytes), are in */
    uint16_t fragments;
    uint16_t next_fragment;   /* the fragment that must come next */
    char channel[LCM_CHANNEL_MAX + 1];
    uint8_t *data; /* max_message_bytes, allocated at create */
} reassembly_t;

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
    /* direct receive */
    bool direct;                  /* configured and the URL is udpm */
    bool lcm_exposed;             /* pea_node_lcm was called: liblcm receives too */
    bool kernel_filter;           /* configured */
    bool kernel_timestamps;       /* configured */
    int64_t busy_poll_us;         /* configured; 0: none */
    int fd;                       /* the node's multicast socket; -1 until the first direct subscription */
    struct in_addr group;
    uint16_t port_be;
    int recv_buf_bytes;
    int tx_fd;                    /* direct publish: LC02 datagrams to group:port; -1: liblcm */
    uint32_t tx_seqno;            /* LCM's per-sender message number */
    bool batching;                /* between pea_node_batch_begin and _end */
    bool tx_failed;               /* a flush in pea_node_buffer failed: the next send says so */
    int n_batched;
    tx_datagram_t batch[PEA_NODE_BATCH_MAX];
    struct mmsghdr batch_msg[PEA_NODE_BATCH_MAX];
    int64_t rcvtimeo_us;          /* SO_RCVTIMEO now set on fd; 0: none (blocks forever) */
    uint8_t *datagram;            /* rx_batch x (UDP_DATAGRAM_MAX + 1) */
    int rx_batch;                 /* datagrams one recvmmsg may take */
    struct mmsghdr *rx_msg;       /* rx_batch each, allocated at create */
    struct iovec *rx_iov;
    struct sockaddr_in *rx_from;
    rx_control_t *rx_control;
    int max_message_bytes;
    reassembly_t frag;
    direct_sub_t subs[PEA_MAX_SUBSCRIPTIONS];
    pea_node_rx_stats_t rx;
};

void pea_node_config_default(pea_node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->node_name = "node";
    cfg->source_id = PEA_SOURCE_TOOL;
    cfg->direct_receive = true;
    cfg->kernel_filter = true;
}

/* "udpm://GROUP[:PORT][?k=v&...]" -> group, port, recv_buf_size, ttl, as liblcm reads
 * them (defaults 239.255.76.67:7667, ttl 0). 0: udpm, 1: another provider, -1: malformed. */
static int parse_udpm_url(const char *url, struct in_addr *group, uint16_t *port_be, int *recv_buf, int *ttl)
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
    if (inet_aton(addr, group) == 0)
        return -1;
    *port_be = htons((uint16_t)port);
    *recv_buf = 0;
    const char *arg = strstr(target, "recv_buf_size=");
    if (arg && arg > target + target_len)
        *recv_buf = atoi(arg + strlen("recv_buf_size="));
    *ttl = 0;
    arg = strstr(target, "ttl=");
    if (arg && arg > target + target_len)
        *ttl = atoi(arg + strlen("ttl="));
    return *ttl >= 0 && *ttl <= 255 ? 0 : -1;
}

/* Copies url without its "pea_direct=0|1" argument, which sets *direct (a per-process
 * switch for comparisons and field diagnosis through every node's --lcm-url). */
static int strip_direct_option(const char *url, char *out, size_t out_size, bool *direct)
{
    if (strlen(url) >= out_size)
        return -1;
    const char *query = strchr(url, '?');
    size_t head = query ? (size_t)(query - url) : strlen(url);
    memcpy(out, url, head);
    out[head] = '\0';
    if (!query)
        return 0;
    char sep = '?';
    for (const char *arg = query + 1; *arg;) {
        size_t len = strcspn(arg, "&,");
        if (len > 0 && strncmp(arg, "pea_direct=", 11) == 0) {
            if (len != 12 || (arg[11] != '0' && arg[11] != '1'))
                return -1;
            *direct = arg[11] == '1';
        } else if (len > 0) {
            size_t at = strlen(out);
            out[at] = sep;
            memcpy(out + at + 1, arg, len);
            out[at + 1 + len] = '\0';
            sep = '&';
        }
        arg += len;
        if (*arg)
            arg++;
    }
    return 0;
}

/* The node's own receive socket, joined to the group as liblcm joins it: bound to the
 * group address and port, SO_REUSEADDR so every process on the host gets every
 * datagram, kernel receive timestamps for recv_utime. */
static int open_direct_socket(pea_node_t *node)
{
    int fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (fd < 0)
        return PEA_NODE_E_LCM;
    int one = 1;
    struct sockaddr_in addr = {.sin_family = AF_INET, .sin_port = node->port_be, .sin_addr = node->group};
    struct ip_mreq mreq = {.imr_multiaddr = node->group, .imr_interface.s_addr = htonl(INADDR_ANY)};
    if (setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) != 0 ||
        (node->kernel_timestamps && setsockopt(fd, SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one) != 0) ||
        (node->recv_buf_bytes > 0 && /* past net.core.rmem_max when permitted (CAP_NET_ADMIN) */
         setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &node->recv_buf_bytes, sizeof node->recv_buf_bytes) != 0 &&
         setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &node->recv_buf_bytes, sizeof node->recv_buf_bytes) != 0) ||
        bind(fd, (struct sockaddr *)&addr, sizeof addr) != 0 ||
        setsockopt(fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) != 0) {
        close(fd);
        return PEA_NODE_E_LCM;
    }
    int granted = 0;
    socklen_t len = sizeof granted;
    if (getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &granted, &len) == 0)
        node->rx.recv_buffer_bytes = granted / 2; /* Linux reports twice what it books for data */
    node->fd = fd;
    return PEA_NODE_OK;
}

/* The socket of direct publishing: LCM's own settings (multicast ttl from the URL,
 * loopback on, so the nodes of this host hear it), connected to group:port so the
 * kernel keeps its route instead of looking it up for every datagram. */
static int open_tx_socket(pea_node_t *node, int ttl)
{
    int fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    const unsigned char ttl_byte = (unsigned char)ttl, loop = 1;
    if (fd < 0)
        return PEA_NODE_E_LCM;
    const struct sockaddr_in to = {.sin_family = AF_INET, .sin_port = node->port_be, .sin_addr = node->group};
    if (setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl_byte, sizeof ttl_byte) != 0 ||
        setsockopt(fd, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop) != 0 ||
        connect(fd, (const struct sockaddr *)&to, sizeof to) != 0) {
        close(fd);
        return PEA_NODE_E_LCM;
    }
    node->tx_fd = fd;
    return PEA_NODE_OK;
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
        strlen(prefix) + 20 >= PEA_CHANNEL_NAME_MAX || cfg->publish_buffer_bytes < 0 ||
        cfg->busy_poll_us < 0)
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
    /* The URL as lcm_create(NULL) would resolve it, spelled out: a receive buffer size
     * is added to it, pea_direct= taken out of it (liblcm warns on unknown arguments). */
    const char *url = cfg->lcm_url;
    if (!url || !url[0])
        url = getenv("LCM_DEFAULT_URL");
    if (!url || !url[0])
        url = "udpm://239.255.76.67:7667";
    char url_buffer[512];
    bool direct = cfg->direct_receive;
    rc = PEA_NODE_E_ARG;
    if (strip_direct_option(url, url_buffer, sizeof url_buffer, &direct) != 0)
        goto fail;
    rc = PEA_NODE_E_LCM;
    size_t used = strlen(url_buffer);
    if (cfg->recv_buffer_bytes > 0 && strncmp(url_buffer, "udpm://", 7) == 0 &&
        !strstr(url_buffer, "recv_buf_size=")) {
        int n = snprintf(url_buffer + used, sizeof url_buffer - used, "%crecv_buf_size=%d",
                         strchr(url_buffer, '?') ? '&' : '?', cfg->recv_buffer_bytes);
        if (n < 0 || (size_t)n >= sizeof url_buffer - used)
            goto fail;
    }
    node->fd = -1;
    node->tx_fd = -1;
    node->lcm = lcm_create(url_buffer);
    if (!node->lcm)
        goto fail;
    node->kernel_filter = cfg->kernel_filter;
    node->kernel_timestamps = cfg->kernel_timestamps;
    node->busy_poll_us = cfg->busy_poll_us;
    int ttl = 0;
    node->direct = direct && parse_udpm_url(url_buffer, &node->group, &node->port_be, &node->recv_buf_bytes, &ttl) == 0;
    if (node->direct) {
        if (open_tx_socket(node, ttl) != 0)
            goto fail;
        rc = PEA_NODE_E_ARG;
        if (cfg->max_message_bytes < 0)
            goto fail;
        rc = PEA_NODE_E_NOMEM;
        node->max_message_bytes = cfg->max_message_bytes ? cfg->max_message_bytes : 256 * 1024;
        node->rx_batch = cfg->receive_batch > 1 ? (cfg->receive_batch < PEA_NODE_DRAIN_MAX ? cfg->receive_batch
                                                                                          : PEA_NODE_DRAIN_MAX) : 1;
        const size_t n = (size_t)node->rx_batch;
        node->datagram = malloc(n * (UDP_DATAGRAM_MAX + 1));
        node->rx_msg = calloc(n, sizeof *node->rx_msg);
        node->rx_iov = calloc(n, sizeof *node->rx_iov);
        node->rx_from = calloc(n, sizeof *node->rx_from);
        node->rx_control = calloc(n, sizeof *node->rx_control);
        node->frag.data = malloc((size_t)node->max_message_bytes);
        if (!node->datagram || !node->rx_msg || !node->rx_iov || !node->rx_from || !node->rx_control ||
            !node->frag.data)
            goto fail;
    }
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
    if (node->fd >= 0)
        close(node->fd);
    if (node->tx_fd >= 0)
        close(node->tx_fd);
    for (int ch = 0; ch < PEA_CH_COUNT; ch++)
        free(node->buffer[ch]);
    free(node->datagram);
    free(node->rx_msg);
    free(node->rx_iov);
    free(node->rx_from);
    free(node->rx_control);
    free(node->frag.data);
    free(node);
}

lcm_t *pea_node_lcm(pea_node_t *node)
{
    node->lcm_exposed = true;
    return node->lcm;
}

bool pea_node_direct_active(const pea_node_t *node) { return node->fd >= 0; }

int pea_node_fileno(pea_node_t *node)
{
    if (node->direct && !node->lcm_exposed)
        return node->fd;
    return lcm_get_fileno(node->lcm);
}
void pea_node_rx_stats(const pea_node_t *node, pea_node_rx_stats_t *out) { *out = node->rx; }
const char *pea_node_channel(const pea_node_t *node, pea_channel_t ch) { return node->channel[ch]; }
const char *pea_node_name(const pea_node_t *node) { return node->name; }
int32_t pea_node_source_id(const pea_node_t *node) { return node->source_id; }

static int flush_batch(pea_node_t *node);

void *pea_node_buffer(pea_node_t *node, pea_channel_t ch, int *capacity_bytes)
{
    /* A channel already in the batch goes out before its buffer is written again. */
    for (int i = 0; i < node->n_batched; i++)
        if (node->batch[i].iov[2].iov_base == node->buffer[ch]) {
            node->tx_failed |= flush_batch(node) != 0;
            break;
        }
    *capacity_bytes = node->buffer_bytes;
    return node->buffer[ch];
}

int64_t pea_node_next_seq(pea_node_t *node, pea_channel_t ch) { return node->seq[ch]++; }

int pea_node_send(pea_node_t *node, pea_channel_t ch, int encoded_bytes)
{
    if (encoded_bytes < 0)
        return PEA_NODE_E_ENCODE;
    const size_t channel_bytes = strlen(node->channel[ch]) + 1;
    if (node->tx_fd >= 0 && channel_bytes + (size_t)encoded_bytes <= LCM_SHORT_MESSAGE_MAX_BYTES) {
        /* One LC02 datagram, written as liblcm writes it; one system call, or a place in
         * the batch. */
        if (node->tx_failed) { /* pea_node_buffer's flush, for a channel batched twice */
            node->tx_failed = false;
            return PEA_NODE_E_LCM;
        }
        if (node->n_batched == PEA_NODE_BATCH_MAX && flush_batch(node) != 0)
            return PEA_NODE_E_LCM;
        tx_datagram_t *d = &node->batch[node->n_batched];
        put_be32(d->header, LCM_MAGIC_SHORT);
        put_be32(d->header + 4, node->tx_seqno++);
        d->iov[0] = (struct iovec){d->header, sizeof d->header};
        d->iov[1] = (struct iovec){node->channel[ch], channel_bytes};
        d->iov[2] = (struct iovec){node->buffer[ch], (size_t)encoded_bytes};
        node->n_batched++;
        return node->batching ? PEA_NODE_OK : flush_batch(node);
    }
    if (flush_batch(node) != 0) /* what was batched before goes first */
        return PEA_NODE_E_LCM;
    if (lcm_publish(node->lcm, node->channel[ch], node->buffer[ch], (unsigned)encoded_bytes) != 0)
        return PEA_NODE_E_LCM;
    return PEA_NODE_OK;
}

/* Sends the batched datagrams in one sendmmsg (more if it sends fewer). A datagram the
 * kernel refuses (a firewall's drop: EPERM) is skipped, the others still go. */
static int flush_batch(pea_node_t *node)
{
    for (int i = 0; i < node->n_batched; i++)
        node->batch_msg[i] = (struct mmsghdr){.msg_hdr = {.msg_iov = node->batch[i].iov, .msg_iovlen = 3}};
    int sent = 0, rc = PEA_NODE_OK;
    while (sent < node->n_batched) {
        int n = sendmmsg(node->tx_fd, node->batch_msg + sent, (unsigned)(node->n_batched - sent), 0);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            rc = PEA_NODE_E_LCM;
            n = 1;
        }
        sent += n;
    }
    node->n_batched = 0;
    return rc;
}

void pea_node_batch_begin(pea_node_t *node) { node->batching = true; }

int pea_node_batch_end(pea_node_t *node)
{
    node->batching = false;
    return flush_batch(node);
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

/* The channel filter of the direct socket, classic BPF over the datagram from its UDP
 * header (an LC02 message: magic at byte 8, seqno at 12, the channel and its NUL from
 * 16): accept what is not LC02, and LC02 whose channel, NUL included, is one of the
 * active subscriptions' (the length checked first, so a short datagram never aborts
 * the program); drop the rest. Words and halfwords load big-endian, as the bytes
 * stand. Called at every subscribe / unsubscribe: not on the real-time path. */
#define FILTER_MAX_INSNS (3 + PEA_MAX_SUBSCRIPTIONS * (2 + 2 * (PEA_CHANNEL_NAME_MAX / 4 + 2) + 1) + 1)
static void update_filter(pea_node_t *node)
{
    if (node->fd < 0 || !node->kernel_filter)
        return;
    struct sock_filter prog[FILTER_MAX_INSNS];
    int n = 0;
    prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_W | BPF_ABS, 8);
    prog[n++] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, LCM_MAGIC_SHORT, 1, 0);
    prog[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, 0xffffffffu);
    for (int i = 0; i < PEA_MAX_SUBSCRIPTIONS; i++)
        if (node->subs[i].active && node->subs[i].all)
            n = 0; /* one subscription takes everything: the program is "accept" */
    for (int i = 0; i < PEA_MAX_SUBSCRIPTIONS && n > 0; i++) {
        const direct_sub_t *d = &node->subs[i];
        if (!d->active)
            continue;
        const uint8_t *c = (const uint8_t *)d->channel;
        const int bytes = (int)strlen(d->channel) + 1; /* with its NUL */
        const int words = bytes / 4, rem = bytes % 4;
        const int block = 2 + 2 * words + (rem == 3 ? 4 : rem ? 2 : 0) + 1;
        const int start = n;
        /* jf of the instruction at n: to the next block, start + block */
#define JF_NEXT ((uint8_t)(start + block - (n + 1)))
        prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_W | BPF_LEN, 0);
        prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JGE | BPF_K, (uint32_t)(16 + bytes), 0, JF_NEXT);
        n++;
        int at = 0;
        for (int w = 0; w < words; w++, at += 4) {
            prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_W | BPF_ABS, (uint32_t)(16 + at));
            const uint32_t k = (uint32_t)c[at] << 24 | (uint32_t)c[at + 1] << 16 | (uint32_t)c[at + 2] << 8 | c[at + 3];
            prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, k, 0, JF_NEXT);
            n++;
        }
        if (rem >= 2) {
            prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_H | BPF_ABS, (uint32_t)(16 + at));
            prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, (uint32_t)c[at] << 8 | c[at + 1], 0,
                                                   JF_NEXT);
            n++;
            at += 2;
        }
        if (rem % 2) {
            prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_B | BPF_ABS, (uint32_t)(16 + at));
            prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, c[at], 0, JF_NEXT);
            n++;
        }
#undef JF_NEXT
        prog[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, 0xffffffffu);
    }
    const uint32_t last = n == 0 ? 0xffffffffu : 0; /* accept all, or drop what no block took */
    prog[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, last);
    struct sock_fprog fprog = {.len = (unsigned short)n, .filter = prog};
    node->rx.kernel_filter = setsockopt(node->fd, SOL_SOCKET, SO_ATTACH_FILTER, &fprog, sizeof fprog) == 0;
}

/* A direct subscription to channel (NULL: every channel); NULL when the table is full
 * or the socket cannot be opened. */
static lcm_subscription_t *direct_add(pea_node_t *node, const char *channel, lcm_msg_handler_t handler, void *user)
{
    int i = 0;
    while (i < PEA_MAX_SUBSCRIPTIONS && node->subs[i].active)
        i++;
    if (i == PEA_MAX_SUBSCRIPTIONS || (node->fd < 0 && open_direct_socket(node) != 0))
        return NULL;
    direct_sub_t *d = &node->subs[i];
    snprintf(d->channel, sizeof d->channel, "%s", channel ? channel : "");
    d->all = channel == NULL;
    d->handler = handler;
    d->user = user;
    d->active = true;
    update_filter(node);
    return (lcm_subscription_t *)(void *)d;
}

static lcm_subscription_t *lcm_add(pea_node_t *node, const char *regex, lcm_msg_handler_t handler, void *user,
                                   int queue_capacity)
{
    lcm_subscription_t *sub = lcm_subscribe(node->lcm, regex, handler, user);
    if (sub)
        lcm_subscription_set_queue_capacity(sub, queue_capacity);
    return sub;
}

lcm_subscription_t *pea_node_subscribe(pea_node_t *node, pea_channel_t ch,
                                       lcm_msg_handler_t handler, void *user)
{
    if (node->direct && !node->lcm_exposed)
        return direct_add(node, node->channel[ch], handler, user);
    return lcm_add(node, node->channel[ch], handler, user, PEA_NODE_QUEUE_CAPACITY);
}

lcm_subscription_t *pea_node_subscribe_all(pea_node_t *node, const char *regex, lcm_msg_handler_t handler,
                                           void *user, int queue_capacity)
{
    if (node->direct && !node->lcm_exposed && strcmp(regex, ".*") == 0)
        return direct_add(node, NULL, handler, user);
    /* A plain channel name (no regex syntax) is one exact channel: direct too. */
    if (node->direct && !node->lcm_exposed && strlen(regex) < PEA_CHANNEL_NAME_MAX &&
        strpbrk(regex, ".*+?[](){}|^$\\") == NULL)
        return direct_add(node, regex, handler, user);
    node->lcm_exposed = true; /* liblcm receives for it: pea_node_handle_timeout serves both */
    return lcm_add(node, regex, handler, user, queue_capacity);
}

int pea_node_unsubscribe(pea_node_t *node, lcm_subscription_t *sub)
{
    for (int i = 0; i < PEA_MAX_SUBSCRIPTIONS; i++) {
        if ((void *)sub == (void *)&node->subs[i]) {
            if (!node->subs[i].active)
                return PEA_NODE_E_ARG;
            node->subs[i].active = false;
            update_filter(node);
            return PEA_NODE_OK;
        }
    }
    return sub && lcm_unsubscribe(node->lcm, sub) == 0 ? PEA_NODE_OK : PEA_NODE_E_ARG;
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

/* Hands one complete message to every direct subscription of its channel. A handler
 * may unsubscribe (itself or another): the table never moves. */
static void dispatch(pea_node_t *node, const char *channel, uint8_t *data, uint32_t size_bytes,
                     int64_t recv_utime)
{
    lcm_recv_buf_t rbuf = {.data = data, .data_size = size_bytes, .recv_utime = recv_utime, .lcm = node->lcm};
    bool any = false;
    for (int i = 0; i < PEA_MAX_SUBSCRIPTIONS; i++) {
        direct_sub_t *d = &node->subs[i];
        if (d->active && (d->all || strcmp(d->channel, channel) == 0)) {
            any = true;
            d->handler(&rbuf, channel, d->user);
        }
    }
    if (any)
        node->rx.dispatched++;
    else
        node->rx.unsubscribed++;
}

static bool subscribed(const pea_node_t *node, const char *channel)
{
    for (int i = 0; i < PEA_MAX_SUBSCRIPTIONS; i++)
        if (node->subs[i].active && (node->subs[i].all || strcmp(node->subs[i].channel, channel) == 0))
            return true;
    return false;
}

static uint32_t be32(const uint8_t *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | (uint32_t)p[3];
}
static uint16_t be16(const uint8_t *p) { return (uint16_t)(p[0] << 8 | p[1]); }

/* The channel at p (at most `left` bytes), NUL-terminated within LCM's limit; its
 * length, or -1. */
static int channel_length(const uint8_t *p, size_t left)
{
    size_t limit = left < LCM_CHANNEL_MAX + 1 ? left : LCM_CHANNEL_MAX + 1;
    const uint8_t *nul = memchr(p, 0, limit);
    return nul ? (int)(nul - p) : -1;
}

/* One LC03 fragment. liblcm sends fragment 0 (which carries the channel) first and
 * the rest in order, each starting where the one before ended; one message is
 * reassembled at a time, and only for a channel subscribed here, so the buffer is never
 * spent on traffic nobody reads. A message is dispatched only when its fragments tiled
 * it exactly: a fragment out of turn (duplicated, missing, reordered) or not starting
 * where the one before ended, or a last one leaving the message short, drops it
 * (counted in fragments_inconsistent): counting arrivals alone let a duplicate or a
 * frame claiming fewer fragments complete a message with holes of stale bytes. */
static void on_fragment(pea_node_t *node, uint8_t *pkt, size_t size, const struct sockaddr_in *from,
                        int64_t recv_utime)
{
    reassembly_t *f = &node->frag;
    if (size < LCM_LONG_HEADER_BYTES) {
        node->rx.bad++;
        return;
    }
    const uint32_t seqno = be32(pkt + 4), msg_bytes = be32(pkt + 8), offset = be32(pkt + 12);
    const uint16_t fragment_no = be16(pkt + 16), fragments = be16(pkt + 18);
    uint8_t *data = pkt + LCM_LONG_HEADER_BYTES;
    size_t data_bytes = size - LCM_LONG_HEADER_BYTES;
    const bool same_message = f->active && f->seqno == seqno && f->from.sin_addr.s_addr == from->sin_addr.s_addr &&
                              f->from.sin_port == from->sin_port;
    if (same_message && fragment_no != f->next_fragment) {
        f->active = false; /* a duplicate, a gap or a reordering: the message has a hole or an overlap */
        node->rx.fragments_inconsistent++;
        return;
    }
    if (fragment_no == 0) {
        int n = channel_length(data, data_bytes);
        if (n < 0 || fragments == 0 || offset != 0) {
            node->rx.bad++;
            return;
        }
        if (f->active)
            node->rx.fragments_dropped++; /* the previous message never completed */
        f->active = false;
        if (!subscribed(node, (const char *)data)) {
            node->rx.unsubscribed++;
            return;
        }
        if (msg_bytes > (uint32_t)node->max_message_bytes) {
            node->rx.fragments_dropped++;
            return;
        }
        memcpy(f->channel, data, (size_t)n + 1);
        data += n + 1;
        data_bytes -= (size_t)n + 1;
        f->active = true;
        f->from = *from;
        f->seqno = seqno;
        f->size_bytes = msg_bytes;
        f->fragments = fragments;
        f->next_fragment = 0;
        f->received_bytes = 0;
    } else if (!same_message) {
        return; /* a fragment of a message not being reassembled (unsubscribed, or lost its start) */
    }
    if (msg_bytes != f->size_bytes || fragments != f->fragments || (uint64_t)offset + data_bytes > f->size_bytes) {
        f->active = false;
        node->rx.bad++;
        return;
    }
    if (offset != f->received_bytes) {
        f->active = false;
        node->rx.fragments_inconsistent++;
        return;
    }
    memcpy(f->data + offset, data, data_bytes);
    f->received_bytes += (uint32_t)data_bytes;
    if (++f->next_fragment == f->fragments) {
        f->active = false;
        if (f->received_bytes != f->size_bytes) {
            node->rx.fragments_inconsistent++;
            return;
        }
        dispatch(node, f->channel, f->data, f->size_bytes, recv_utime);
    }
}

static void on_datagram(pea_node_t *node, uint8_t *pkt, size_t size, const struct sockaddr_in *from,
                        int64_t recv_utime)
{
    node->rx.datagrams++;
    if (size < LCM_SHORT_HEADER_BYTES) {
        node->rx.bad++;
        return;
    }
    const uint32_t magic = be32(pkt);
    if (magic == LCM_MAGIC_SHORT) {
        int n = channel_length(pkt + LCM_SHORT_HEADER_BYTES, size - LCM_SHORT_HEADER_BYTES);
        if (n < 0) {
            node->rx.bad++;
            return;
        }
        size_t offset = LCM_SHORT_HEADER_BYTES + (size_t)n + 1;
        dispatch(node, (const char *)pkt + LCM_SHORT_HEADER_BYTES, pkt + offset, (uint32_t)(size - offset),
                 recv_utime);
    } else if (magic == LCM_MAGIC_LONG) {
        on_fragment(node, pkt, size, from, recv_utime);
    } else {
        node->rx.bad++;
    }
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

static struct timespec timespec_of_us(int64_t us)
{
    return (struct timespec){.tv_sec = (time_t)(us / 1000000), .tv_nsec = (long)(us % 1000000) * 1000};
}

/* Points the receive vectors at the datagram buffers again (recvmmsg shortens them). */
static void prepare_rx(pea_node_t *node)
{
    for (int i = 0; i < node->rx_batch; i++) {
        node->rx_iov[i] = (struct iovec){.iov_base = node->datagram + (size_t)i * (UDP_DATAGRAM_MAX + 1),
                                         .iov_len = UDP_DATAGRAM_MAX};
        node->rx_msg[i].msg_hdr = (struct msghdr){
            .msg_name = &node->rx_from[i], .msg_namelen = sizeof node->rx_from[i], .msg_iov = &node->rx_iov[i],
            .msg_iovlen = 1, .msg_control = node->rx_control[i].bytes,
            .msg_controllen = sizeof node->rx_control[i].bytes};
    }
}

/* Dispatches the n datagrams recvmmsg took, each with its receive time. */
static void dispatch_rx(pea_node_t *node, int n)
{
    const int64_t taken_us = node->kernel_timestamps ? 0 : pea_wall_us();
    for (int i = 0; i < n; i++) {
        struct msghdr *msg = &node->rx_msg[i].msg_hdr;
        int64_t recv_utime = taken_us;
        for (struct cmsghdr *c = CMSG_FIRSTHDR(msg); c; c = CMSG_NXTHDR(msg, c))
            if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMP) {
                struct timeval tv;
                memcpy(&tv, CMSG_DATA(c), sizeof tv);
                recv_utime = (int64_t)tv.tv_sec * 1000000 + tv.tv_usec;
            }
        if (recv_utime == 0)
            recv_utime = pea_wall_us();
        on_datagram(node, node->rx_iov[i].iov_base, node->rx_msg[i].msg_len, &node->rx_from[i], recv_utime);
    }
}

/* busy_poll_us: reads without waiting, again and again, for up to that long (and not
 * past timeout_us); what it took (> 0), 0 when nothing came (*timeout_us then reduced
 * by the time spun), or negative. */
static int busy_poll(pea_node_t *node, int64_t *timeout_us)
{
    const int64_t start_us = pea_monotonic_us();
    const int64_t spin_us = *timeout_us < node->busy_poll_us ? *timeout_us : node->busy_poll_us;
    int64_t now_us = start_us;
    prepare_rx(node); /* a read that finds nothing writes nothing into them */
    do {
        const int n = recvmmsg(node->fd, node->rx_msg, (unsigned)node->rx_batch, MSG_DONTWAIT, NULL);
        if (n > 0)
            return n;
        if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
            return PEA_NODE_E_LCM;
        now_us = pea_monotonic_us();
    } while (now_us - start_us < spin_us);
    *timeout_us -= now_us - start_us;
    return 0;
}

/* Up to rx_batch datagrams in one recvmmsg: with timeout_us 0 only those already
 * queued. With busy_poll_us, first a busy poll (above). A wait of RCVTIMEO_MIN_US or
 * more blocks in the call itself (one system call a wait) for up to
 * timeout_step_us(timeout_us) (SO_RCVTIMEO, set when that changes; the kernel rounds
 * it up to its tick, a few ms, harmless at that length), the rest already queued
 * (MSG_WAITFORONE). A shorter wait, a deadline's, is a ppoll (precise to the
 * microsecond) and then the read. Returning before timeout_us is allowed: callers
 * loop to their deadline. The count read and dispatched, 0: none (or a signal came),
 * negative: error. */
#define RCVTIMEO_MIN_US 50000
static int read_datagrams(pea_node_t *node, int64_t timeout_us)
{
    if (node->busy_poll_us > 0 && timeout_us > 0) {
        const int n = busy_poll(node, &timeout_us);
        if (n > 0)
            dispatch_rx(node, n);
        if (n != 0 || timeout_us <= 0)
            return n;
    }
    const bool block = timeout_us >= RCVTIMEO_MIN_US;
    const int64_t step_us = block ? timeout_step_us(timeout_us) : 0;
    if (block && step_us != node->rcvtimeo_us) {
        const struct timeval tv = {.tv_sec = (time_t)(step_us / 1000000),
                                   .tv_usec = (suseconds_t)(step_us % 1000000)};
        if (setsockopt(node->fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv) != 0)
            return PEA_NODE_E_LCM;
        node->rcvtimeo_us = step_us;
    }
    if (!block && timeout_us > 0) {
        const struct timespec wait = timespec_of_us(timeout_us);
        struct pollfd one = {.fd = node->fd, .events = POLLIN};
        const int ready = ppoll(&one, 1, &wait, NULL);
        if (ready <= 0)
            return ready == 0 || errno == EINTR ? 0 : PEA_NODE_E_LCM;
    }
    prepare_rx(node);
    const int n = recvmmsg(node->fd, node->rx_msg, (unsigned)node->rx_batch, block ? MSG_WAITFORONE : MSG_DONTWAIT,
                           NULL);
    if (n < 0)
        return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR ? 0 : PEA_NODE_E_LCM;
    dispatch_rx(node, n);
    return n;
}

/* Every datagram already queued, up to PEA_NODE_DRAIN_MAX: count read, or negative. */
static int drain_direct(pea_node_t *node)
{
    int count = 0;
    while (count < PEA_NODE_DRAIN_MAX) {
        int rc = read_datagrams(node, 0);
        if (rc < 0)
            return rc;
        if (rc == 0)
            break;
        count += rc;
    }
    return count;
}

int pea_node_poll(const pea_node_t *node, struct pollfd *fds, int n, int64_t timeout_us)
{
    if (timeout_us < 0)
        timeout_us = 0;
    const struct timespec zero = {0, 0};
    int ready = 0;
    if (node->busy_poll_us > 0 && timeout_us > 0) {
        const int64_t start_us = pea_monotonic_us();
        const int64_t spin_us = timeout_us < node->busy_poll_us ? timeout_us : node->busy_poll_us;
        int64_t now_us = start_us;
        do {
            ready = ppoll(fds, (nfds_t)n, &zero, NULL);
            if (ready != 0)
                return ready < 0 && errno == EINTR ? 0 : ready;
            now_us = pea_monotonic_us();
        } while (now_us - start_us < spin_us);
        timeout_us -= now_us - start_us;
        if (timeout_us <= 0)
            return 0;
    }
    const struct timespec wait = timespec_of_us(timeout_us);
    ready = ppoll(fds, (nfds_t)n, &wait, NULL);
    return ready < 0 && errno == EINTR ? 0 : ready;
}

int pea_node_handle_timeout(pea_node_t *node, int64_t timeout_us)
{
    const bool direct = node->fd >= 0;
    /* A direct node that never exposed its LCM handle has nothing for liblcm to
     * receive: asking for LCM's fd would start its reader thread for nothing. */
    const bool via_lcm = !node->direct || node->lcm_exposed;
    if (direct && !via_lcm) {
        /* One datagram a call (or a batch: receive_batch), waited for in the read
         * itself; no drain ending in EAGAIN. Callers loop until what they wait for came. */
        const int rc = read_datagrams(node, timeout_us);
        return rc > 0 ? 1 : rc;
    }
    struct pollfd pfd[2];
    int n_fds = 0, lcm_slot = -1;
    if (direct)
        pfd[n_fds++] = (struct pollfd){.fd = node->fd, .events = POLLIN};
    if (via_lcm) {
        lcm_slot = n_fds;
        pfd[n_fds++] = (struct pollfd){.fd = lcm_get_fileno(node->lcm), .events = POLLIN};
    }
    if (timeout_us < 0)
        timeout_us = 0;
    const struct timespec timeout = timespec_of_us(timeout_us);
    int n = ppoll(pfd, (nfds_t)n_fds, &timeout, NULL);
    if (n < 0)
        return errno == EINTR ? 0 : PEA_NODE_E_LCM;
    if (n == 0)
        return 0;
    int handled = 0;
    if (direct && (pfd[0].revents & POLLIN)) {
        int got = drain_direct(node);
        if (got < 0)
            return got;
        handled |= got > 0;
    }
    if (lcm_slot >= 0 && (pfd[lcm_slot].revents & POLLIN)) {
        if (lcm_handle(node->lcm) != 0)
            return PEA_NODE_E_LCM;
        handled = 1;
    }
    return handled;
}
