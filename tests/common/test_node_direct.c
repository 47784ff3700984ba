/* pea_node's direct receive path against stock liblcm on a real udpm group
 * (PEA_TEST_URL, loopback, ttl=0): the bytes a liblcm publisher sends, short and
 * fragmented, arrive unchanged through the node's own socket; what the node must not
 * dispatch (other channels, garbage, oversized messages, fragments with holes) is
 * counted instead; and the node uses liblcm when configured so or the URL says
 * pea_direct=0 (asking for its LCM handle changes nothing). The reference bytes are built here, independently of the code under
 * test, and compared byte for byte. */
#include <arpa/inet.h>
#include <limits.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include "pea_test.h"

#include "pea_node.h"

#ifndef PEA_TEST_URL
#error "PEA_TEST_URL (udpm://GROUP:PORT?ttl=0) comes from tests/common/CMakeLists.txt"
#endif

typedef struct {
    int count;
    size_t size_bytes;
    uint8_t data[300000];
    char channel[64];
    int64_t recv_utime;
} inbox_t;

static void on_message(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    inbox_t *in = user;
    in->count++;
    in->size_bytes = rbuf->data_size;
    if (rbuf->data_size <= sizeof in->data)
        memcpy(in->data, rbuf->data, rbuf->data_size);
    snprintf(in->channel, sizeof in->channel, "%s", channel);
    in->recv_utime = rbuf->recv_utime;
}

/* The tests' node config: the defaults on PEA_TEST_URL, channels DT_*. */
static pea_node_config_t test_config(void)
{
    pea_node_config_t cfg;
    pea_node_config_default(&cfg);
    cfg.node_name = "direct_test";
    cfg.lcm_url = PEA_TEST_URL;
    cfg.channel_prefix = "DT_";
    return cfg;
}

static pea_node_t *create_node(const pea_node_config_t *cfg)
{
    pea_node_t *node = pea_node_create(cfg, NULL, 0);
    assert_non_null(node);
    return node;
}

static pea_node_t *make_node_filtered(const char *url, int max_message_bytes, bool kernel_filter)
{
    pea_node_config_t cfg = test_config();
    cfg.kernel_filter = kernel_filter;
    cfg.lcm_url = url;
    cfg.max_message_bytes = max_message_bytes;
    return create_node(&cfg);
}

static pea_node_t *make_node(const char *url, int max_message_bytes)
{
    return make_node_filtered(url, max_message_bytes, true);
}

/* Handles traffic for up to timeout_us or until want messages arrived. */
static void pump(pea_node_t *node, inbox_t *in, int want, int64_t timeout_us)
{
    int64_t end_us = pea_monotonic_us() + timeout_us;
    while (in->count < want && pea_monotonic_us() < end_us)
        assert_true(pea_node_handle_timeout(node, 20000) >= 0);
}

static void fill_pattern(uint8_t *p, size_t n, unsigned seed)
{
    for (size_t i = 0; i < n; i++)
        p[i] = (uint8_t)((i * 131u + seed) ^ (i >> 8));
}

static void short_message_from_stock_lcm(void **state)
{
    (void)state;
    pea_node_t *node = make_node(PEA_TEST_URL, 0);
    static inbox_t in;
    memset(&in, 0, sizeof in);
    pea_subscription_t *sub = pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &in);
    assert_non_null(sub);
    assert_true(pea_node_direct_active(node));
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    assert_non_null(stock);
    uint8_t payload[77];
    fill_pattern(payload, sizeof payload, 7);
    int64_t before_us = pea_wall_us();
    assert_int_equal(lcm_publish(stock, "DT_SENSOR", payload, sizeof payload), 0);
    assert_int_equal(lcm_publish(stock, "DT_OTHER", payload, sizeof payload), 0);
    pump(node, &in, 1, 2000000);
    pea_node_handle_timeout(node, 50000); /* the other channel's datagram */
    assert_int_equal(in.count, 1);
    assert_int_equal(in.size_bytes, sizeof payload);
    assert_memory_equal(in.data, payload, sizeof payload);
    assert_string_equal(in.channel, "DT_SENSOR");
    assert_true(in.recv_utime >= before_us - 1000 && in.recv_utime <= pea_wall_us() + 1000);
    pea_node_rx_stats_t st;
    pea_node_rx_stats(node, &st);
    assert_int_equal(st.dispatched, 1);
    /* DT_OTHER never reached the node: the kernel's channel filter dropped it. */
    assert_int_equal(st.kernel_filter, 1);
    assert_int_equal(st.datagrams, 1);
    assert_int_equal(st.unsubscribed, 0);
    assert_int_equal(st.bad, 0);
    assert_int_equal(pea_node_unsubscribe(node, sub), PEA_NODE_OK);
    assert_int_equal(pea_node_unsubscribe(node, sub), PEA_NODE_E_ARG);
    assert_int_equal(lcm_publish(stock, "DT_SENSOR", payload, sizeof payload), 0);
    pea_node_handle_timeout(node, 100000);
    assert_int_equal(in.count, 1);
    lcm_destroy(stock);
    pea_node_destroy(node);
}

static void fragmented_message_from_stock_lcm(void **state)
{
    (void)state;
    pea_node_t *node = make_node(PEA_TEST_URL "&recv_buf_size=2097152", 250000);
    static inbox_t in;
    memset(&in, 0, sizeof in);
    assert_non_null(pea_node_subscribe(node, PEA_CH_TRUTH, on_message, &in));
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    assert_non_null(stock);
    /* 200,000 bytes: four LC03 fragments of at most 65,487 bytes (liblcm, Linux). */
    static uint8_t big[200000];
    fill_pattern(big, sizeof big, 3);
    assert_int_equal(lcm_publish(stock, "DT_TRUTH", big, sizeof big), 0);
    pump(node, &in, 1, 2000000);
    assert_int_equal(in.count, 1);
    assert_int_equal(in.size_bytes, sizeof big);
    assert_memory_equal(in.data, big, sizeof big);
    /* Larger than max_message_bytes: counted, never dispatched; the next one arrives. */
    static uint8_t huge[260000];
    fill_pattern(huge, sizeof huge, 5);
    assert_int_equal(lcm_publish(stock, "DT_TRUTH", huge, sizeof huge), 0);
    assert_int_equal(lcm_publish(stock, "DT_TRUTH", big, 1000), 0);
    pump(node, &in, 2, 2000000);
    assert_int_equal(in.count, 2);
    assert_int_equal(in.size_bytes, 1000);
    pea_node_rx_stats_t st;
    pea_node_rx_stats(node, &st);
    assert_int_equal(st.fragments_dropped, 1);
    assert_int_equal(st.dispatched, 2);
    lcm_destroy(stock);
    pea_node_destroy(node);
}

/* What a stock LCM subscriber reads of what the node publishes: its own LC02
 * datagram for a message that fits one, liblcm's LC03 fragments for a larger one. */
static void node_publishes_to_stock_lcm(void **state)
{
    (void)state;
    pea_node_t *node = make_node(PEA_TEST_URL, 0);
    static inbox_t in;
    memset(&in, 0, sizeof in);
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    assert_non_null(lcm_subscribe(stock, "DT_COMMAND", on_message, &in));
    int cap;
    uint8_t *buf = pea_node_buffer(node, PEA_CH_COMMAND, &cap);
    fill_pattern(buf, 40, 9);
    assert_int_equal(pea_node_send(node, PEA_CH_COMMAND, 40), 0);
    while (in.count < 1 && lcm_handle_timeout(stock, 500) > 0)
        ;
    assert_int_equal(in.count, 1);
    assert_memory_equal(in.data, buf, 40);
    const int sizes[2] = {5000, 65499 - (int)strlen("DT_COMMAND") - 1}; /* the largest LC02 */
    for (int i = 0; i < 2; i++) {
        fill_pattern(buf, (size_t)sizes[i], 3 + (unsigned)i);
        assert_int_equal(pea_node_send(node, PEA_CH_COMMAND, sizes[i]), 0);
        while (in.count < 2 + i && lcm_handle_timeout(stock, 500) > 0)
            ;
        assert_int_equal(in.count, 2 + i);
        assert_int_equal(in.size_bytes, sizes[i]);
        assert_memory_equal(in.data, buf, (size_t)sizes[i]);
    }
    pea_node_destroy(node); /* a larger one, through liblcm's fragments */
    pea_node_config_t cfg = test_config();
    cfg.publish_buffer_bytes = 200000;
    node = create_node(&cfg);
    buf = pea_node_buffer(node, PEA_CH_COMMAND, &cap);
    fill_pattern(buf, 70000, 5);
    assert_int_equal(pea_node_send(node, PEA_CH_COMMAND, 70000), 0);
    while (in.count < 4 && lcm_handle_timeout(stock, 500) > 0)
        ;
    assert_int_equal(in.count, 4);
    assert_int_equal(in.size_bytes, 70000);
    assert_memory_equal(in.data, buf, 70000);
    lcm_destroy(stock);
    pea_node_destroy(node);
}

/* Messages in the order stock liblcm hands them over, by channel and first byte. */
typedef struct {
    int count;
    char channel[8][64];
    uint8_t first_byte[8];
} ordered_t;

static void on_ordered(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    ordered_t *o = user;
    if (o->count < 8) {
        snprintf(o->channel[o->count], sizeof o->channel[0], "%s", channel);
        o->first_byte[o->count] = rbuf->data_size ? ((const uint8_t *)rbuf->data)[0] : 0;
    }
    o->count++;
}

static void publish_byte(pea_node_t *node, pea_channel_t ch, uint8_t b)
{
    int cap;
    uint8_t *buf = pea_node_buffer(node, ch, &cap);
    memset(buf, b, 16);
    assert_int_equal(pea_node_send(node, ch, 16), 0);
}

/* A batch leaves at its end, in order; a channel batched a second time sends what was
 * batched before its buffer is reused, so no message is overwritten. */
static void batch_leaves_at_end_in_order(void **state)
{
    (void)state;
    pea_node_t *node = make_node(PEA_TEST_URL, 0);
    static ordered_t got;
    memset(&got, 0, sizeof got);
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    assert_non_null(lcm_subscribe(stock, "DT_.*", on_ordered, &got));
    pea_node_batch_begin(node);
    publish_byte(node, PEA_CH_COMMAND, 1);
    publish_byte(node, PEA_CH_REFERENCE, 2);
    publish_byte(node, PEA_CH_CONTROLLER_STATUS, 3);
    while (lcm_handle_timeout(stock, 100) > 0)
        ;
    assert_int_equal(got.count, 0); /* nothing before the end */
    publish_byte(node, PEA_CH_COMMAND, 4); /* the command again: the three go first */
    while (got.count < 3 && lcm_handle_timeout(stock, 2000) > 0)
        ;
    assert_int_equal(got.count, 3);
    assert_int_equal(pea_node_batch_end(node), 0);
    while (got.count < 4 && lcm_handle_timeout(stock, 2000) > 0)
        ;
    assert_int_equal(got.count, 4);
    const char *want[4] = {"DT_COMMAND", "DT_REFERENCE", "DT_CONTROLLER_STATUS", "DT_COMMAND"};
    for (int i = 0; i < 4; i++) {
        assert_string_equal(got.channel[i], want[i]);
        assert_int_equal(got.first_byte[i], i + 1);
    }
    publish_byte(node, PEA_CH_SENSOR, 5); /* outside a batch: at once */
    while (got.count < 5 && lcm_handle_timeout(stock, 2000) > 0)
        ;
    assert_int_equal(got.count, 5);
    lcm_destroy(stock);
    pea_node_destroy(node);
}

/* The calling thread's voluntary context switches: each time it slept. */
static long sleeps(void)
{
    struct rusage ru;
    getrusage(RUSAGE_THREAD, &ru);
    return ru.ru_nvcsw;
}

/* A spinning wait's path is deterministic: it sleeps every time or never. On a loaded
 * machine the kernel can still block any thread for a moment (a page under migration
 * or compaction; CI saw one voluntary switch in a 20 ms spin at load 15), so a wait that
 * must not sleep is judged by the fewest switches of up to SPIN_TRIES tries: one that
 * sleeps on its own path sleeps in all of them. */
enum { SPIN_TRIES = 3 };

/* busy_poll_us: a wait within the busy poll never sleeps (no voluntary context switch;
 * a preempted spin is not one), one longer than it sleeps out the rest, and what comes
 * during the spin is taken and dispatched; the plain node sleeps; pea_node_poll does
 * the same on any fd. A negative value is refused. */
static void busy_poll_spins_then_sleeps(void **state)
{
    (void)state;
    pea_node_config_t cfg = test_config();
    cfg.busy_poll_us = 30000;
    pea_node_t *spinning = create_node(&cfg);
    pea_node_t *sleeping = make_node(PEA_TEST_URL, 0);
    static inbox_t in;
    memset(&in, 0, sizeof in);
    assert_non_null(pea_node_subscribe(spinning, PEA_CH_SENSOR, on_message, &in));
    assert_non_null(pea_node_subscribe(sleeping, PEA_CH_SENSOR, on_message, &in));
    const struct {
        pea_node_t *node;
        int64_t wait_us;
        bool sleeps;
    } cases[] = {{spinning, 20000, false}, {spinning, 200000, true}, {sleeping, 20000, true}};
    for (int i = 0; i < 3; i++) {
        long slept = LONG_MAX;
        for (int try = 0; try < (cases[i].sleeps ? 1 : SPIN_TRIES) && slept != 0; try++) {
            const long sleeps0 = sleeps();
            const int64_t t0_us = pea_monotonic_us();
            assert_int_equal(pea_node_handle_timeout(cases[i].node, cases[i].wait_us), 0);
            const int64_t waited_us = pea_monotonic_us() - t0_us;
            slept = sleeps() - sleeps0;
            print_message("wait of %lld us (busy poll %s): %lld us, %ld sleeps\n", (long long)cases[i].wait_us,
                          cases[i].node == spinning ? "30 ms" : "none", (long long)waited_us, slept);
            assert_true(waited_us >= cases[i].wait_us * 4 / 10);
        }
        assert_true(cases[i].sleeps ? slept >= 1 : slept == 0);
    }
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    const uint8_t payload[3] = {7, 8, 9};
    long slept = LONG_MAX;
    for (int try = 0; try < SPIN_TRIES && slept != 0; try++) {
        assert_int_equal(lcm_publish(stock, "DT_SENSOR", payload, sizeof payload), 0);
        memset(&in, 0, sizeof in);
        const long sleeps0 = sleeps();
        assert_int_equal(pea_node_handle_timeout(spinning, 20000), 1);
        slept = sleeps() - sleeps0;
        assert_int_equal(in.count, 1);
        assert_int_equal(in.size_bytes, sizeof payload);
        assert_memory_equal(in.data, payload, sizeof payload);
    }
    assert_int_equal(slept, 0);
    lcm_destroy(stock);
    /* pea_node_poll, for a loop that polls fds of its own (daq_bridge): the same. */
    int pipe_fd[2];
    assert_int_equal(pipe(pipe_fd), 0);
    struct pollfd pfd = {.fd = pipe_fd[0], .events = POLLIN};
    slept = LONG_MAX;
    for (int try = 0; try < SPIN_TRIES && slept != 0; try++) {
        const long sleeps0 = sleeps();
        assert_int_equal(pea_node_poll(spinning, &pfd, 1, 20000), 0);
        slept = sleeps() - sleeps0;
    }
    assert_int_equal(slept, 0);
    long sleeps0_poll = sleeps();
    assert_int_equal(pea_node_poll(sleeping, &pfd, 1, 20000), 0);
    assert_true(sleeps() - sleeps0_poll >= 1);
    assert_int_equal(write(pipe_fd[1], "x", 1), 1);
    slept = LONG_MAX;
    for (int try = 0; try < SPIN_TRIES && slept != 0; try++) {
        const long sleeps0 = sleeps();
        assert_int_equal(pea_node_poll(spinning, &pfd, 1, 20000), 1);
        assert_true(pfd.revents & POLLIN);
        slept = sleeps() - sleeps0;
    }
    assert_int_equal(slept, 0);
    close(pipe_fd[0]);
    close(pipe_fd[1]);
    pea_node_destroy(spinning);
    pea_node_destroy(sleeping);
    cfg.busy_poll_us = -1;
    char why[200];
    assert_null(pea_node_create(&cfg, why, sizeof why));
    assert_non_null(strstr(why, "busy_poll_us >= 0"));
}

/* receive_batch: one call takes what is queued, up to the batch, in order. */
static void receive_batch_takes_what_is_queued(void **state)
{
    (void)state;
    pea_node_config_t cfg = test_config();
    cfg.receive_batch = 8;
    pea_node_t *node = create_node(&cfg);
    static ordered_t got;
    memset(&got, 0, sizeof got);
    assert_non_null(pea_node_subscribe_all(node, ".*", on_ordered, &got, 0));
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    for (uint8_t i = 0; i < 12; i++)
        assert_int_equal(lcm_publish(stock, "DT_SENSOR", &i, 1), 0);
    usleep(100000); /* all twelve queued */
    assert_int_equal(pea_node_handle_timeout(node, 100000), 1);
    assert_int_equal(got.count, 8);
    assert_int_equal(pea_node_handle_timeout(node, 100000), 1);
    assert_int_equal(got.count, 12);
    for (int i = 0; i < 8; i++)
        assert_int_equal(got.first_byte[i], i);
    lcm_destroy(stock);
    pea_node_destroy(node);
}

/* A wait with nothing to read waits in the kernel (not a spin returning at once):
 * at least 40 % of what was asked, the direct path's rounding of its receive timeout. */
static void empty_wait_waits(void **state)
{
    (void)state;
    pea_node_t *node = make_node(PEA_TEST_URL, 0);
    static inbox_t in;
    memset(&in, 0, sizeof in);
    assert_non_null(pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &in));
    const int64_t asked_us[3] = {30000, 70000, 20000};
    for (int i = 0; i < 3; i++) {
        const int64_t t0_us = pea_monotonic_us();
        assert_int_equal(pea_node_handle_timeout(node, asked_us[i]), 0);
        assert_true(pea_monotonic_us() - t0_us >= asked_us[i] * 4 / 10);
    }
    assert_int_equal(in.count, 0);
    pea_node_destroy(node);
}

/* recv_utime: the kernel's receive time when asked (the logger), else the time the
 * datagram is taken. A datagram left queued for 50 ms tells them apart. */
static void receive_time_kernel_or_taken(void **state)
{
    (void)state;
    for (int kernel = 0; kernel < 2; kernel++) {
        pea_node_config_t cfg = test_config();
        cfg.kernel_timestamps = kernel;
        pea_node_t *node = create_node(&cfg);
        static inbox_t in;
        memset(&in, 0, sizeof in);
        assert_non_null(pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &in));
        lcm_t *stock = lcm_create(PEA_TEST_URL);
        /* The kernel turns receive timestamping on in deferred work after the node's
         * socket asks for it: datagrams before that carry no kernel time. So up to 20
         * tries for the kernel's time; one try shows the time taken. */
        bool kernel_time = false;
        for (int attempt = 0; attempt < (kernel ? 20 : 1) && !kernel_time; attempt++) {
            uint8_t payload[8] = {0};
            in.count = 0;
            const int64_t sent_us = pea_wall_us();
            assert_int_equal(lcm_publish(stock, "DT_SENSOR", payload, sizeof payload), 0);
            usleep(50000);
            const int64_t taken_us = pea_wall_us();
            pump(node, &in, 1, 2000000);
            assert_int_equal(in.count, 1);
            assert_true(in.recv_utime >= sent_us - 1000);
            kernel_time = in.recv_utime < taken_us - 25000;
            if (!kernel)
                assert_true(in.recv_utime >= taken_us);
        }
        assert_int_equal(kernel_time, kernel);
        lcm_destroy(stock);
        pea_node_destroy(node);
    }
}

/* Datagrams liblcm would discard must be discarded and counted, not dispatched. */
/* The node's own parser (kernel filter off, so everything reaches it), then the same
 * datagrams with the filter: of the garbage only what is not LC02 passes it (the node
 * counts it bad); the 3-byte one is too short to load the magic and the unterminated
 * LC02 channel is nobody's, so the kernel drops both. */
/* A plain UDP socket towards PEA_TEST_URL's group and port, for hand-made datagrams. */
static int open_sender(struct sockaddr_in *to)
{
    struct in_addr group;
    int port = 0;
    char addr[32];
    assert_int_equal(sscanf(PEA_TEST_URL, "udpm://%31[0-9.]:%d", addr, &port), 2);
    assert_int_equal(inet_aton(addr, &group), 1);
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    assert_true(fd >= 0);
    unsigned char ttl = 0;
    setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl);
    *to = (struct sockaddr_in){.sin_family = AF_INET, .sin_port = htons((uint16_t)port), .sin_addr = group};
    return fd;
}

static void send_garbage_then_good(pea_node_t *node, inbox_t *in)
{
    memset(in, 0, sizeof *in);
    assert_non_null(pea_node_subscribe(node, PEA_CH_SENSOR, on_message, in));
    struct sockaddr_in to;
    int fd = open_sender(&to);
    uint8_t pkt[128] = {'L', 'C', '0', '2', 0, 0, 0, 1};
    memset(pkt + 8, 'A', 100); /* channel never terminated within 64 bytes */
    const size_t sizes[] = {3, 108, 20};
    sendto(fd, pkt, sizes[0], 0, (struct sockaddr *)&to, sizeof to);
    sendto(fd, pkt, sizes[1], 0, (struct sockaddr *)&to, sizeof to);
    memcpy(pkt, "XX02", 4); /* bad magic */
    sendto(fd, pkt, sizes[2], 0, (struct sockaddr *)&to, sizeof to);
    uint8_t frag[24] = {'L', 'C', '0', '3'}; /* fragment 0 without a channel terminator */
    memset(frag + 20, 'B', 4);
    frag[19] = 1;
    sendto(fd, frag, sizeof frag, 0, (struct sockaddr *)&to, sizeof to);
    /* then a good one, built by hand: LC02, seqno, "DT_SENSOR\0", 3 bytes */
    uint8_t good[8 + 10 + 3] = {'L', 'C', '0', '2', 0, 0, 0, 2, 'D', 'T', '_', 'S', 'E', 'N', 'S', 'O', 'R', 0, 1, 2, 3};
    sendto(fd, good, sizeof good, 0, (struct sockaddr *)&to, sizeof to);
    pump(node, in, 1, 2000000);
    assert_int_equal(in->count, 1);
    assert_int_equal(in->size_bytes, 3);
    assert_int_equal(in->data[2], 3);
    close(fd);
}

static void garbage_is_counted(void **state)
{
    (void)state;
    static inbox_t in;
    pea_node_t *node = make_node_filtered(PEA_TEST_URL, 0, false);
    send_garbage_then_good(node, &in);
    pea_node_rx_stats_t st;
    pea_node_rx_stats(node, &st);
    assert_int_equal(st.kernel_filter, 0);
    assert_int_equal(st.bad, 4);
    assert_int_equal(st.datagrams, 5);
    pea_node_destroy(node);

    node = make_node_filtered(PEA_TEST_URL, 0, true);
    send_garbage_then_good(node, &in);
    pea_node_rx_stats(node, &st);
    assert_int_equal(st.kernel_filter, 1);
    assert_int_equal(st.bad, 2);      /* XX02, the LC03 fragment */
    assert_int_equal(st.datagrams, 3);
    pea_node_destroy(node);
}

/* One LC03 fragment as liblcm frames it (lcm_udpm.c: magic, message seqno, message
 * size, this fragment's offset, its number, the message's fragment count, all
 * big-endian; fragment 0 carries the channel and its NUL before the data): bytes
 * [offset, offset + n) of a message whose byte i is i * 7 + seqno. */
static void send_fragment(int fd, const struct sockaddr_in *to, uint32_t seqno, uint32_t msg_bytes, uint32_t offset,
                          uint16_t fragment_no, uint16_t fragments, uint32_t n)
{
    static uint8_t pkt[20 + 64 + 4000];
    const uint32_t words[4] = {htonl(0x4c433033u), htonl(seqno), htonl(msg_bytes), htonl(offset)};
    const uint16_t halves[2] = {htons(fragment_no), htons(fragments)};
    memcpy(pkt, words, sizeof words);
    memcpy(pkt + 16, halves, sizeof halves);
    size_t at = 20;
    if (fragment_no == 0) {
        memcpy(pkt + at, "DT_EVENT", 9);
        at += 9;
    }
    assert_true(at + n <= sizeof pkt);
    for (uint32_t i = 0; i < n; i++)
        pkt[at + i] = (uint8_t)((offset + i) * 7 + seqno);
    assert_int_equal(sendto(fd, pkt, at + n, 0, (const struct sockaddr *)to, sizeof *to), (ssize_t)(at + n));
}

/* Issue 17.6: fragments that do not tile their message exactly never complete it.
 * A first message fills the reassembly buffer with its bytes; then, each on a message
 * of its own, a fragment claiming to be the whole 100,000-byte message but carrying 10
 * bytes, a duplicated fragment, an overlapping one and a last one leaving the message
 * short: before, each was dispatched with the first message's bytes in its holes.
 * Each is dropped and counted; a well-formed message after them arrives intact. */
static void inconsistent_fragments_are_dropped(void **state)
{
    (void)state;
    pea_node_t *node = make_node(PEA_TEST_URL "&recv_buf_size=2097152", 0);
    static inbox_t in;
    memset(&in, 0, sizeof in);
    assert_non_null(pea_node_subscribe(node, PEA_CH_EVENT, on_message, &in));
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    assert_non_null(stock);
    static uint8_t first[100000];
    fill_pattern(first, sizeof first, 11);
    assert_int_equal(lcm_publish(stock, "DT_EVENT", first, sizeof first), 0);
    pump(node, &in, 1, 2000000);
    assert_int_equal(in.count, 1);
    assert_memory_equal(in.data, first, sizeof first);
    struct sockaddr_in to;
    const int fd = open_sender(&to);
    send_fragment(fd, &to, 1, 100000, 0, 0, 1, 10);          /* "one fragment" of 100,000 bytes, 10 in it */
    send_fragment(fd, &to, 2, 3000, 0, 0, 3, 1000);          /* fragments 0, 1, 1 of 3 */
    send_fragment(fd, &to, 2, 3000, 1000, 1, 3, 1000);
    send_fragment(fd, &to, 2, 3000, 1000, 1, 3, 1000);
    send_fragment(fd, &to, 3, 2000, 0, 0, 2, 1000);          /* fragment 1 overlaps fragment 0 */
    send_fragment(fd, &to, 3, 2000, 500, 1, 2, 1000);
    send_fragment(fd, &to, 4, 2000, 0, 0, 2, 1000);          /* the last fragment 500 bytes short */
    send_fragment(fd, &to, 4, 2000, 1000, 1, 2, 500);
    send_fragment(fd, &to, 5, 2000, 0, 0, 2, 1000);          /* well formed */
    send_fragment(fd, &to, 5, 2000, 1000, 1, 2, 1000);
    pump(node, &in, 2, 2000000);
    pea_node_handle_timeout(node, 50000);
    assert_int_equal(in.count, 2);
    assert_int_equal(in.size_bytes, 2000);
    for (uint32_t i = 0; i < 2000; i++)
        assert_int_equal(in.data[i], (uint8_t)(i * 7 + 5));
    pea_node_rx_stats_t st;
    pea_node_rx_stats(node, &st);
    print_message("inconsistent fragment sets dropped: %lld, dispatched: %lld\n",
                  (long long)st.fragments_inconsistent, (long long)st.dispatched);
    assert_int_equal(st.fragments_inconsistent, 4);
    assert_int_equal(st.dispatched, 2);
    assert_int_equal(st.bad, 0);
    close(fd);
    lcm_destroy(stock);
    pea_node_destroy(node);
}

/* The kernel filter on channel names of every length mod 4 (the NUL included: "DT_"
 * + SENSOR 10 bytes, COMMAND 11, HEARTBEAT 13; "DT4_" + COMMAND 12): each subscribed
 * channel arrives, near misses (last byte changed, one byte longer, one shorter) are
 * dropped before the node reads them. */
static void kernel_filter_matches_whole_names(void **state)
{
    (void)state;
    static const char *const prefixes[] = {"DT_", "DT4_"};
    for (int pi = 0; pi < 2; pi++) {
        pea_node_config_t cfg;
        pea_node_config_default(&cfg);
        cfg.node_name = "direct_filter_test";
        cfg.lcm_url = PEA_TEST_URL;
        cfg.channel_prefix = prefixes[pi];
        pea_node_t *node = pea_node_create(&cfg, NULL, 0);
        assert_non_null(node);
        static inbox_t in;
        memset(&in, 0, sizeof in);
        const pea_channel_t chans[] = {PEA_CH_SENSOR, PEA_CH_COMMAND, PEA_CH_HEARTBEAT};
        for (int i = 0; i < 3; i++)
            assert_non_null(pea_node_subscribe(node, chans[i], on_message, &in));
        lcm_t *stock = lcm_create(PEA_TEST_URL);
        assert_non_null(stock);
        uint8_t payload[9] = {1, 2, 3, 4, 5, 6, 7, 8, 9};
        int sent = 0;
        for (int i = 0; i < 3; i++) {
            char name[64], miss[64];
            snprintf(name, sizeof name, "%s", pea_node_channel(node, chans[i]));
            const size_t len = strlen(name);
            snprintf(miss, sizeof miss, "%s", name);
            miss[len - 1] ^= 1; /* last byte changed */
            assert_int_equal(lcm_publish(stock, miss, payload, sizeof payload), 0);
            snprintf(miss, sizeof miss, "%sX", name); /* one longer */
            assert_int_equal(lcm_publish(stock, miss, payload, sizeof payload), 0);
            snprintf(miss, sizeof miss, "%.*s", (int)len - 1, name); /* one shorter */
            assert_int_equal(lcm_publish(stock, miss, payload, sizeof payload), 0);
            assert_int_equal(lcm_publish(stock, name, payload, sizeof payload), 0);
            sent++;
        }
        pump(node, &in, sent, 2000000);
        pea_node_handle_timeout(node, 50000);
        pea_node_rx_stats_t st;
        pea_node_rx_stats(node, &st);
        assert_int_equal(in.count, sent);
        assert_int_equal(st.kernel_filter, 1);
        assert_int_equal(st.datagrams, sent);
        assert_int_equal(st.unsubscribed, 0);
        lcm_destroy(stock);
        pea_node_destroy(node);
    }
}

/* The logger's subscription: ".*" takes every channel through the node's socket (the
 * kernel filter then accepts all), beside an exact one, which still gets its own. */
static void subscribe_all_takes_every_channel(void **state)
{
    (void)state;
    pea_node_t *node = make_node(PEA_TEST_URL, 0);
    static inbox_t all, sensor;
    memset(&all, 0, sizeof all);
    memset(&sensor, 0, sizeof sensor);
    pea_subscription_t *sub = pea_node_subscribe_all(node, ".*", on_message, &all, 1000);
    assert_non_null(sub);
    assert_non_null(pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &sensor));
    assert_true(pea_node_direct_active(node));
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    assert_non_null(stock);
    uint8_t payload[5] = {5, 4, 3, 2, 1};
    static const char *const names[] = {"DT_SENSOR", "ANYTHING", "X"};
    for (int i = 0; i < 3; i++)
        assert_int_equal(lcm_publish(stock, names[i], payload, sizeof payload), 0);
    pump(node, &all, 3, 2000000);
    assert_int_equal(all.count, 3);
    assert_string_equal(all.channel, "X");
    assert_int_equal(sensor.count, 1);
    pea_node_rx_stats_t st;
    pea_node_rx_stats(node, &st);
    assert_int_equal(st.datagrams, 3);
    assert_int_equal(st.dispatched, 3);
    assert_true(st.recv_buffer_bytes > 0);
    assert_int_equal(pea_node_unsubscribe(node, sub), PEA_NODE_OK);
    /* Any other regex is matched whole by the node, on its own socket too (the kernel
     * filter then accepts all: OTHER is read and counted as nobody's). */
    static inbox_t some;
    memset(&some, 0, sizeof some);
    pea_subscription_t *regex_sub = pea_node_subscribe_all(node, "ANY(THING|WHERE)", on_message, &some, 1000);
    assert_non_null(regex_sub);
    static const char *const more[] = {"ANYTHING", "OTHER", "ANYWHERE", "ANYTHINGS", "XANYWHERE"};
    for (int i = 0; i < 5; i++)
        assert_int_equal(lcm_publish(stock, more[i], payload, sizeof payload), 0);
    pump(node, &some, 2, 2000000);
    pea_node_handle_timeout(node, 50000);
    pea_node_handle_timeout(node, 50000);
    assert_int_equal(some.count, 2);
    assert_string_equal(some.channel, "ANYWHERE");
    assert_int_equal(sensor.count, 1);
    pea_node_rx_stats(node, &st);
    assert_int_equal(st.datagrams, 3 + 5);
    assert_int_equal(st.dispatched, 3 + 2);
    assert_int_equal(st.unsubscribed, 3);
    assert_int_equal(pea_node_unsubscribe(node, regex_sub), PEA_NODE_OK);
    assert_null(pea_node_subscribe_all(node, "BAD(", on_message, &some, 1000)); /* not a regex */
    lcm_destroy(stock);
    pea_node_destroy(node);
}

static void falls_back_to_liblcm(void **state)
{
    (void)state;
    static inbox_t in;
    lcm_t *stock = lcm_create(PEA_TEST_URL);
    uint8_t payload[16];
    fill_pattern(payload, sizeof payload, 1);
    /* Asking for the LCM handle changes nothing: the node still reads its own socket. */
    pea_node_t *node = make_node(PEA_TEST_URL, 0);
    memset(&in, 0, sizeof in);
    assert_non_null(pea_node_lcm(node));
    pea_subscription_t *sub = pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &in);
    assert_non_null(sub);
    assert_true(pea_node_direct_active(node));
    assert_int_equal(lcm_publish(stock, "DT_SENSOR", payload, sizeof payload), 0);
    pump(node, &in, 1, 2000000);
    assert_int_equal(in.count, 1);
    pea_node_rx_stats_t st;
    pea_node_rx_stats(node, &st);
    assert_int_equal(st.dispatched, 1);
    pea_node_destroy(node);
    /* direct_receive = false: liblcm, whose subscriptions pea_node_handle_timeout serves. */
    pea_node_config_t cfg = test_config();
    cfg.direct_receive = false;
    node = create_node(&cfg);
    memset(&in, 0, sizeof in);
    sub = pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &in);
    assert_non_null(sub);
    assert_false(pea_node_direct_active(node));
    assert_true(pea_node_fileno(node) >= 0);
    assert_int_equal(lcm_publish(stock, "DT_SENSOR", payload, sizeof payload), 0);
    pump(node, &in, 1, 2000000);
    assert_int_equal(in.count, 1);
    assert_int_equal(pea_node_unsubscribe(node, sub), PEA_NODE_OK);
    assert_int_equal(pea_node_unsubscribe(node, sub), PEA_NODE_E_ARG);
    pea_node_destroy(node);
    /* pea_direct=0 in the URL: off, and taken out before liblcm sees it. */
    node = make_node(PEA_TEST_URL "&pea_direct=0", 0);
    memset(&in, 0, sizeof in);
    sub = pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &in);
    assert_non_null(sub);
    assert_false(pea_node_direct_active(node));
    assert_int_equal(lcm_publish(stock, "DT_SENSOR", payload, sizeof payload), 0);
    pump(node, &in, 1, 2000000);
    assert_int_equal(in.count, 1);
    assert_int_equal(pea_node_unsubscribe(node, sub), PEA_NODE_OK);
    pea_node_destroy(node);
    /* A malformed switch is a configuration error. */
    pea_node_config_default(&cfg);
    cfg.lcm_url = PEA_TEST_URL "&pea_direct=yes";
    char why[200];
    assert_null(pea_node_create(&cfg, why, sizeof why));
    assert_string_equal(why, "pea_node: LCM URL " PEA_TEST_URL "&pea_direct=yes: a malformed option");
    /* memq: nothing to read directly; liblcm as before. */
    node = make_node("memq://", 0);
    memset(&in, 0, sizeof in);
    assert_non_null(pea_node_subscribe(node, PEA_CH_SENSOR, on_message, &in));
    assert_false(pea_node_direct_active(node));
    lcm_destroy(stock);
    pea_node_destroy(node);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(short_message_from_stock_lcm),
        cmocka_unit_test(fragmented_message_from_stock_lcm),
        cmocka_unit_test(node_publishes_to_stock_lcm),
        cmocka_unit_test(batch_leaves_at_end_in_order),
        cmocka_unit_test(receive_time_kernel_or_taken),
        cmocka_unit_test(empty_wait_waits),
        cmocka_unit_test(receive_batch_takes_what_is_queued),
        cmocka_unit_test(busy_poll_spins_then_sleeps),
        cmocka_unit_test(garbage_is_counted),
        cmocka_unit_test(inconsistent_fragments_are_dropped),
        cmocka_unit_test(kernel_filter_matches_whole_names),
        cmocka_unit_test(subscribe_all_takes_every_channel),
        cmocka_unit_test(falls_back_to_liblcm),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
