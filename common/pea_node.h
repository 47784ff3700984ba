/* pea_node: what every pea-hil node shares: clock, channel names, publishing with
 * seq and source_id from a buffer allocated once, subscriptions and their handlers,
 * heartbeats and events.
 *
 * Messages travel through one transport, chosen at create from the URL
 * (common/pea_transport.h): on a udpm URL (unless it says pea_direct=0) the node
 * speaks LCM's wire format on its own sockets (pea_transport_udpm.c: short messages
 * as single LC02 datagrams, optionally batched into one sendmmsg, longer ones through
 * liblcm's LC03 fragments; receiving in the caller's thread, see direct_receive
 * below); on any other URL liblcm does everything (pea_transport_lcm.c). Any LCM peer
 * (liblcm, lcm-spy, lcm-logger) reads and writes the same datagrams.
 *
 * Ownership: pea_node_create allocates every buffer; publishing never allocates.
 * Return codes: 0 ok, negative pea_node_error_t. */
#ifndef PEA_NODE_H
#define PEA_NODE_H

#include <stdbool.h>
#include <stdint.h>
#include <lcm/lcm.h>

typedef enum {
    PEA_NODE_OK = 0,
    PEA_NODE_E_ARG = -1,      /* bad argument or config */
    PEA_NODE_E_NOMEM = -2,
    PEA_NODE_E_LCM = -3,      /* lcm_create, a socket call or lcm_publish failed */
    PEA_NODE_E_ENCODE = -4,   /* message larger than the channel's buffer */
} pea_node_error_t;

/* Well-known sender ids (lcmtypes/README.md). */
enum { PEA_SOURCE_PLANT = 1, PEA_SOURCE_CONTROLLER = 2, PEA_SOURCE_BRIDGE = 3,
       PEA_SOURCE_LOGGER = 4, PEA_SOURCE_TOOL = 5 };

/* Heartbeat states (heartbeat_t.state). */
enum { PEA_STATE_STARTING = 0, PEA_STATE_READY = 1, PEA_STATE_RUNNING = 2,
       PEA_STATE_STOPPING = 3, PEA_STATE_FAULT = 4 };

/* Event severities (event_t.severity). */
enum { PEA_SEV_INFO = 0, PEA_SEV_WARNING = 1, PEA_SEV_ERROR = 2, PEA_SEV_FATAL = 3 };

/* The channels of docs/architecture.md, named prefix + suffix (default prefix "PEA_"). */
typedef enum {
    PEA_CH_SENSOR, PEA_CH_COMMAND, PEA_CH_REFERENCE, PEA_CH_TRUTH,
    PEA_CH_CONTROLLER_STATUS, PEA_CH_BRIDGE_STATUS, PEA_CH_HEARTBEAT, PEA_CH_PARAM,
    PEA_CH_EVENT, PEA_CH_LOGGER_STATUS, PEA_CH_PARAM_LIST, PEA_CH_COUNT
} pea_channel_t;

#define PEA_CHANNEL_NAME_MAX 96
#define PEA_NODE_NAME_MAX 32

typedef struct {
    const char *node_name;      /* e.g. "plant_sim"; copied */
    int32_t source_id;
    const char *lcm_url;        /* NULL: LCM_DEFAULT_URL, then LCM's own default */
    const char *channel_prefix; /* NULL: "PEA_" */
    int publish_buffer_bytes;   /* per channel; 0: 64 KiB */
    int recv_buffer_bytes;      /* udpm socket receive buffer; 0: LCM's default. Added to
                                   the URL as recv_buf_size unless the URL sets it. The
                                   kernel caps it at net.core.rmem_max. */
    bool direct_receive;        /* default true. udpm URLs only: pea_node_subscribe'd
                                   channels are read from the node's own multicast socket
                                   in pea_node_handle_timeout and dispatched at once, in
                                   the caller's thread (no LCM reader thread, no notify
                                   pipe, no LCM queue: the socket buffer is the queue).
                                   Same wire format as liblcm (LC02, fragmented LC03), so
                                   stock LCM peers see no difference. It also turns on
                                   the direct publishing above; false (or pea_direct=0
                                   in the URL): liblcm does both. */
    int max_message_bytes;      /* direct receive: largest fragmented (LC03) message it
                                   reassembles, allocated at create; 0: 256 KiB. Larger
                                   ones are counted (pea_node_rx_stats) and dropped. */
    bool kernel_filter;         /* default true. direct receive: a socket filter (classic
                                   BPF) drops short (LC02) messages on channels this node
                                   did not subscribe, its own looped-back publishes among
                                   them, in the kernel: no wake-up, no read for them.
                                   Fragments (LC03) always pass. Rebuilt at every
                                   subscribe / unsubscribe; without it (refused by the
                                   kernel, or false) the node reads and counts them. */
    int receive_batch;          /* direct receive: datagrams one pea_node_handle_timeout
                                   may take in one recvmmsg (the first waited for, the
                                   rest already queued), at most PEA_NODE_DRAIN_MAX; 0 or
                                   1: one. 64 KiB of buffer each, allocated at create. For
                                   a node that takes every channel (the logger). */
    bool kernel_timestamps;     /* default false. direct receive: recv_utime is the kernel's
                                   receive time (SO_TIMESTAMP) instead of the wall clock
                                   read when the datagram is taken; for the logger, whose
                                   events carry it. A control loop does not need it. */
    int64_t busy_poll_us;       /* default 0. direct receive: a wait first reads without
                                   sleeping, again and again, for up to this long, then
                                   sleeps for the rest. On a core of its own it spares the
                                   wake-up of a sleeping core (tens of us in a VM) at the
                                   cost of that core; for the plant and controller of a
                                   latency-bound loop (--busy-poll-us). Through liblcm,
                                   the wait for its notify pipe spins likewise. */
} pea_node_config_t;

typedef struct pea_node pea_node_t;

/* The largest receive_batch. */
#define PEA_NODE_DRAIN_MAX 64

void pea_node_config_default(pea_node_config_t *cfg);
/* Creates the LCM handle. Returns NULL and prints nothing on failure, with a one-line
 * reason in why (may be NULL). */
pea_node_t *pea_node_create(const pea_node_config_t *cfg, char *why, size_t why_bytes);
void pea_node_destroy(pea_node_t *node);

/* The node's LCM handle (the udpm transport publishes its fragmented messages through
 * it), for a caller that wants liblcm's own API, lcm-gen's typed subscribe among it.
 * Asking for it changes nothing. What is subscribed on it directly is liblcm's to
 * receive: pea_node_handle_timeout services it when liblcm is the node's transport
 * (pea_node_direct_active false: memq, file, pea_direct=0); on the udpm transport the
 * caller services it (lcm_handle). A node receiving through pea_node never needs it. */
lcm_t *pea_node_lcm(pea_node_t *node);
const char *pea_node_channel(const pea_node_t *node, pea_channel_t ch);
const char *pea_node_name(const pea_node_t *node);
int32_t pea_node_source_id(const pea_node_t *node);

/* The per-channel encode buffer, its capacity and the next seq (post-incremented by
 * pea_node_send). Used through PEA_NODE_PUBLISH. */
void *pea_node_buffer(pea_node_t *node, pea_channel_t ch, int *capacity_bytes);
int64_t pea_node_next_seq(pea_node_t *node, pea_channel_t ch);
/* Publishes encoded_bytes of the channel's buffer; negative encoded_bytes -> E_ENCODE. */
int pea_node_send(pea_node_t *node, pea_channel_t ch, int encoded_bytes);

/* Batching (direct publishing only; otherwise sends go out at once): the publishes
 * between pea_node_batch_begin and pea_node_batch_end leave in one sendmmsg, in order,
 * at the end (or earlier when the batch is full or a channel comes twice). A sample's
 * messages in one system call: the first is on the wire as soon as alone. */
#define PEA_NODE_BATCH_MAX 8
void pea_node_batch_begin(pea_node_t *node);
int pea_node_batch_end(pea_node_t *node);

/* Fills utime, seq and source_id, encodes into the channel buffer and publishes.
 * No allocation. Evaluates to an int return code. */
#define PEA_NODE_PUBLISH(node, ch, type, msg, utime_us)                              \
    __extension__({                                                                  \
        int pea_cap_;                                                                \
        void *pea_buf_ = pea_node_buffer((node), (ch), &pea_cap_);                   \
        (msg)->utime = (utime_us);                                                   \
        (msg)->seq = pea_node_next_seq((node), (ch));                                \
        (msg)->source_id = pea_node_source_id(node);                                 \
        pea_node_send((node), (ch), type##_encode(pea_buf_, 0, pea_cap_, (msg)));    \
    })

/* A subscription of pea_node_subscribe or _subscribe_all: the node's, whatever the
 * transport (not an lcm_subscription_t). At most PEA_NODE_SUBSCRIPTIONS_MAX at once. */
typedef struct pea_subscription pea_subscription_t;
#define PEA_NODE_SUBSCRIPTIONS_MAX 32

/* Subscribes to one of the node's channels (that exact name). Through liblcm with a
 * queue of PEA_NODE_QUEUE_CAPACITY messages instead of LCM's 30, so a burst (a flood
 * from another host, a stall of this process) is dispatched late rather than silently
 * dropped inside LCM. NULL when the table is full or the transport refused. */
#define PEA_NODE_QUEUE_CAPACITY 1024
pea_subscription_t *pea_node_subscribe(pea_node_t *node, pea_channel_t ch, lcm_msg_handler_t handler, void *user);
/* Releases a subscription. 0 ok, E_ARG if sub is not one of this node's active ones.
 * Safe inside a handler. */
int pea_node_unsubscribe(pea_node_t *node, pea_subscription_t *sub);

/* Subscribes to the channels matching an LCM regex, matched whole (the logger's
 * "record these"; at most PEA_NODE_PATTERN_MAX characters). On the udpm transport ".*"
 * takes every channel (the kernel filter then accepts all), a plain channel name (no
 * regex syntax) is one exact channel, and any other regex is matched by the node
 * (POSIX extended syntax; the kernel filter then accepts all); through liblcm, with a
 * queue of queue_capacity messages. Release with pea_node_unsubscribe. */
#define PEA_NODE_PATTERN_MAX 255
pea_subscription_t *pea_node_subscribe_all(pea_node_t *node, const char *regex, lcm_msg_handler_t handler,
                                           void *user, int queue_capacity);

/* Direct receive: what the node's socket read. */
typedef struct {
    int64_t datagrams;          /* read from the socket */
    int64_t dispatched;         /* messages handed to at least one handler */
    int64_t unsubscribed;       /* complete messages on channels nobody here subscribed */
    int64_t bad;                /* too short, bad magic, channel not terminated, bad fragment */
    int64_t fragments_dropped;  /* LC03 messages not reassembled (too large,
                                   superseded by another message) */
    int64_t fragments_inconsistent; /* LC03 messages dropped because their fragments did not
                                   tile them: one out of turn (duplicated, missing,
                                   reordered), one not starting where the one before
                                   ended, or the last leaving the message short */
    int kernel_filter;          /* 1: the channel filter is attached (unsubscribed short
                                   messages never reach the node, so are not counted) */
    int recv_buffer_bytes;      /* the socket receive buffer the kernel granted (data
                                   bytes; 0 before the socket exists) */
} pea_node_rx_stats_t;
/* True when the node's subscriptions are served by its own socket: the udpm transport,
 * once something is subscribed. */
bool pea_node_direct_active(const pea_node_t *node);
void pea_node_rx_stats(const pea_node_t *node, pea_node_rx_stats_t *out);

/* Wall clock in microseconds (CLOCK_REALTIME) and monotonic microseconds. */
int64_t pea_wall_us(void);
int64_t pea_monotonic_us(void);

/* Heartbeat and event publishing (wall-clock utime). A heartbeat carries the
 * transport's malformed-datagram counters (pea_node_rx_stats: bad,
 * fragments_inconsistent) and the messages counted by pea_node_count_malformed, so
 * they are on the network and in the log. */
int pea_node_heartbeat(pea_node_t *node, int8_t state);
/* Counts one message on this node's channels that its handler could not decode
 * (heartbeat_t.messages_malformed). Never allocates; callable in a handler. */
void pea_node_count_malformed(pea_node_t *node);
int pea_node_event(pea_node_t *node, int8_t severity, const char *code,
                   int64_t sample_index, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));

/* Peers: the node records the newest heartbeat state of every node it hears and
 * answers a peer's STARTING heartbeat at once, so a starting node learns who is up
 * without waiting a heartbeat period. Call pea_node_track_peers once after create. */
int pea_node_track_peers(pea_node_t *node);
/* With a key (pea_auth.h; NULL: none): the node signs its heartbeats and events, and
 * takes a peer's heartbeat only when signed with the key and fresh (pea_guard.h), so
 * a forged or replayed one never counts as a peer that is up. Before track_peers. */
struct pea_auth;
void pea_node_set_auth(pea_node_t *node, struct pea_auth *auth);
/* True when a heartbeat from `name` in a state >= READY has been received and the
 * peer answered this node's own hello (heartbeat_t.answers_nonce: a recording of an
 * earlier run never does; a peer that does not echo, 0, counts only without a key). */
bool pea_node_peer_ready(const pea_node_t *node, const char *name);
/* Sets the state this node reports in its heartbeats. */
void pea_node_set_state(pea_node_t *node, int8_t state);
/* Publishes a heartbeat when period_us has passed since the last one. */
int pea_node_heartbeat_tick(pea_node_t *node, int64_t period_us);

/* The file descriptor to poll for this node's traffic, for a caller with a poll loop
 * of its own (daq_bridge: CAN and LCM): the udpm transport's socket (its first
 * subscription opens it), else liblcm's. When it is readable, call
 * pea_node_handle_timeout(node, 0) until it returns 0. -1: a udpm node without a
 * subscription yet. */
int pea_node_fileno(pea_node_t *node);

/* ppoll(fds, n, timeout_us) for such a loop, the node's busy_poll_us honoured
 * (pea_poll: first zero-timeout polls, again and again, for up to busy_poll_us, not past
 * timeout_us, then a sleeping ppoll for the rest). Returns as ppoll does (EINTR: 0). */
struct pollfd;
int pea_node_poll(const pea_node_t *node, struct pollfd *fds, int n, int64_t timeout_us);

/* Waits up to timeout_us for LCM traffic and dispatches it: on the udpm transport one
 * datagram per call (the one queued, else the first to come; up to receive_batch when
 * configured), through liblcm one message of its queue. Returns 1 when traffic was
 * handled, 0 on timeout (or EINTR), negative on error. Never allocates. The udpm
 * transport may return 0 before timeout_us (after 40 % of it at the least): wait in a
 * loop to a deadline; a wait of 50 ms or more may end a kernel tick (a few ms) late, a
 * shorter one is precise. */
int pea_node_handle_timeout(pea_node_t *node, int64_t timeout_us);

#endif
