/* loop_latency: the sensor -> controller -> command round trip over LCM udpm on
 * loopback, against a raw UDP multicast ping-pong of the same message sizes (the
 * floor), measured in the same run, as distributions and their ratio.
 *
 *   bench_loop_latency CONTROLLER_BINARY [SAMPLES] [PORT_BASE]
 *
 * LCM: this program plays the plant through pea_node, as plant_sim does: publishes
 * PEA_SENSOR(k) and waits for the PEA_COMMAND answering k from the real controller
 * process. Twice: both ends receiving through liblcm (URL pea_direct=0: its reader
 * thread and notify pipe), then pea_node's defaults (direct receive where the node
 * uses it); the summary is the defaults'.
 * Floor: a forked echo process answers each datagram of sensor size with one of
 * command size, over two multicast groups, with plain sockets.
 * Each path five ways. Both ends sleeping in their reads, pinned to one core: back to
 * back (the next sensor as soon as the command is in; the controller's later publishes
 * of that sample, reference and status, run on the same core before the plant's next
 * round trip can start), then paced at the 10 kHz sample rate (a sensor every 100 us,
 * as the loop runs). Sleeping on a core each, back to back: what waking a sleeping
 * core costs this machine, paid by floor and loop alike (~50 us in this VM; ~8 us with
 * guest halt polling on, /sys/module/haltpoll/parameters/guest_halt_poll_ns, printed
 * at the start). Then both ends busy-polling (--busy-poll-us; the floor's echo spinning
 * on non-blocking reads), each on a core of its own, back to back and paced: the
 * lowest latency each can reach here (liblcm's reader thread cannot busy-poll: no row).
 * Ports PORT_BASE .. PORT_BASE + 11 (default 27210). */
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <lcm/lcm.h>
#include <pea/pea_command_t.h>
#include <pea/pea_sensor_t.h>

#include "pea_node.h"

#include "bench_stats.h"

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static const char *const group_ping = "239.255.76.91", *const group_pong = "239.255.76.92";
static int port_ping = 27210, port_pong = 27211;

static int mcast_receiver(const char *group, int port)
{
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    struct sockaddr_in addr = {.sin_family = AF_INET, .sin_port = htons((uint16_t)port),
                               .sin_addr.s_addr = htonl(INADDR_ANY)};
    if (bind(fd, (struct sockaddr *)&addr, sizeof addr) != 0)
        return -1;
    struct ip_mreq mreq = {.imr_interface.s_addr = htonl(INADDR_ANY)};
    inet_pton(AF_INET, group, &mreq.imr_multiaddr);
    if (setsockopt(fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) != 0)
        return -1;
    return fd;
}

static int mcast_sender(void)
{
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    unsigned char ttl = 0, loop = 1;
    setsockopt(fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl);
    setsockopt(fd, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof loop);
    return fd;
}

static struct sockaddr_in group_addr(const char *group, int port)
{
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons((uint16_t)port)};
    inet_pton(AF_INET, group, &a.sin_addr);
    return a;
}

/* Message sizes as LCM sends them: header + channel + payload. */
static size_t sensor_bytes, command_bytes;

/* One datagram: a blocking recv, or (spin) non-blocking reads until one is there. */
static ssize_t receive(int fd, char *buf, size_t size, bool spin)
{
    if (!spin)
        return recv(fd, buf, size, 0);
    ssize_t n;
    while ((n = recv(fd, buf, size, MSG_DONTWAIT)) < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
        ;
    return n;
}

static void echo_process(bool spin)
{
    int rx = mcast_receiver(group_ping, port_ping), tx = mcast_sender();
    struct sockaddr_in to = group_addr(group_pong, port_pong);
    char buf[2048] = {0};
    for (;;) {
        ssize_t n = receive(rx, buf, sizeof buf, spin);
        if (n <= 0)
            continue;
        if (buf[0] == 'q')
            _exit(0);
        sendto(tx, buf, command_bytes, 0, (struct sockaddr *)&to, sizeof to);
    }
}

/* Waits (sleep, then spin for the last 50 us) until start + k * period; no wait when
 * period_us is 0. */
static void pace(double start_us, int64_t k, double period_us)
{
    if (period_us <= 0)
        return;
    const double at = start_us + (double)k * period_us;
    const double sleep_us = at - now_us() - 50.0;
    if (sleep_us > 0)
        usleep((useconds_t)sleep_us);
    while (now_us() < at)
        ;
}

/* How a path runs: the pace of its sensors, and whether both ends busy-poll, each on a
 * core of its own (else both sleep in their reads, on one core). */
typedef struct {
    double period_us;
    bool busy_poll;
    bool core_each; /* the echo or controller on core 1, else on core 0 with this program */
} pass_t;

/* Busy-polling ends spin up to this long per wait: longer than any wait of a pass. */
enum { BUSY_POLL_US = 200000 };

static int other_cpu(const pass_t *p) { return p->core_each ? 1 : 0; }

static int udp_floor(double *rtt_us, int n, const pass_t *p)
{
    pid_t child = fork();
    if (child == 0) {
        bench_pin_to(other_cpu(p));
        echo_process(p->busy_poll);
    }
    int rx = mcast_receiver(group_pong, port_pong), tx = mcast_sender();
    struct sockaddr_in to = group_addr(group_ping, port_ping);
    char buf[2048] = {0};
    usleep(200000);
    int got = 0;
    const double start_us = now_us();
    for (int i = 0; i < n + 100; i++) {
        buf[0] = 'p';
        pace(start_us, i, p->period_us);
        double t0 = now_us();
        sendto(tx, buf, sensor_bytes, 0, (struct sockaddr *)&to, sizeof to);
        struct pollfd pfd = {.fd = rx, .events = POLLIN};
        if (!p->busy_poll && poll(&pfd, 1, 1000) != 1)
            continue; /* lost: not counted */
        receive(rx, buf, sizeof buf, p->busy_poll);
        if (i >= 100) /* warm-up */
            rtt_us[got++] = now_us() - t0;
    }
    buf[0] = 'q';
    sendto(tx, buf, 1, 0, (struct sockaddr *)&to, sizeof to);
    waitpid(child, NULL, 0);
    return got;
}

typedef struct {
    int64_t awaited;
    int answered;
} inbox_t;

static void on_command(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void)channel;
    inbox_t *in = user;
    pea_command_t msg;
    if (pea_command_t_decode(rbuf->data, 0, (int)rbuf->data_size, &msg) >= 0 && msg.sample_index == in->awaited)
        in->answered = 1;
}

/* Round trips through pea_node against the controller binary on url. */
static int lcm_round_trip(const char *controller, const char *url, double *rtt_us, int n, const pass_t *p)
{
    pid_t child = fork();
    if (child == 0) {
        bench_pin_to(other_cpu(p));
        char busy_poll_us[24];
        snprintf(busy_poll_us, sizeof busy_poll_us, "%d", p->busy_poll ? BUSY_POLL_US : 0);
        execl(controller, controller, "--lcm-url", url, "--busy-poll-us", busy_poll_us, (char *)NULL);
        _exit(127);
    }
    pea_node_config_t cfg;
    pea_node_config_default(&cfg);
    cfg.node_name = "bench_plant";
    cfg.source_id = PEA_SOURCE_PLANT;
    cfg.lcm_url = url;
    cfg.busy_poll_us = p->busy_poll ? BUSY_POLL_US : 0;
    pea_node_t *node = pea_node_create(&cfg, NULL, 0);
    if (!node)
        return -1;
    inbox_t in = {0};
    pea_node_subscribe(node, PEA_CH_COMMAND, on_command, &in);
    usleep(500000);
    int got = 0;
    const double start_us = now_us();
    for (int64_t k = 0; k < n + 100; k++) {
        pea_sensor_t s = {.sample_index = k, .t_s = (double)k * 1e-4, .n_positions = 1,
                          .position_m = {20e-6}};
        in.awaited = k;
        in.answered = 0;
        pace(start_us, k, p->period_us);
        double t0 = now_us();
        PEA_NODE_PUBLISH(node, PEA_CH_SENSOR, pea_sensor_t, &s, k * 100);
        double deadline = t0 + 1e6;
        while (!in.answered && now_us() < deadline)
            pea_node_handle_timeout(node, 100000);
        if (in.answered && k >= 100)
            rtt_us[got++] = now_us() - t0;
    }
    pea_node_destroy(node);
    kill(child, SIGTERM);
    waitpid(child, NULL, 0);
    return got;
}

static void print_row(const char *name, double *v, int n, double floor_p50)
{
    bench_sort(v, (size_t)n);
    double p50 = bench_percentile(v, (size_t)n, 50);
    printf("| %-62s | %6d | %8.1f | %8.1f | %8.1f | %8.1f | %5.2fx |\n", name, n, p50,
           bench_percentile(v, (size_t)n, 99), bench_percentile(v, (size_t)n, 99.9), v[n - 1],
           floor_p50 > 0 ? p50 / floor_p50 : 1.0);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: %s CONTROLLER_BINARY [SAMPLES]\n", argv[0]);
        return 2;
    }
    int n = argc > 2 ? atoi(argv[2]) : 20000;
    int port_base = argc > 3 ? atoi(argv[3]) : 27210;
    if (n < 100 || port_base < 1024 || port_base > 65000) {
        fprintf(stderr, "SAMPLES must be >= 100, PORT_BASE in 1024..65000\n");
        return 2;
    }
    bench_pin_to(0);
    port_ping = port_base;
    port_pong = port_base + 1;
    /* LCM short message: 8-byte header + channel + NUL + payload. */
    pea_sensor_t s = {0};
    pea_command_t c = {0};
    sensor_bytes = 8 + strlen("PEA_SENSOR") + 1 + (size_t)pea_sensor_t_encoded_size(&s);
    command_bytes = 8 + strlen("PEA_COMMAND") + 1 + (size_t)pea_command_t_encoded_size(&c);
    double *floor_us = calloc((size_t)n + 100, sizeof *floor_us);
    double *liblcm_us = calloc((size_t)n + 100, sizeof *liblcm_us);
    double *lcm_us = calloc((size_t)n + 100, sizeof *lcm_us);
    printf("Loop round trip on loopback, %zu-byte sensor / %zu-byte command datagrams [us]\n",
           sensor_bytes, command_bytes);
    FILE *halt_poll = fopen("/sys/module/haltpoll/parameters/guest_halt_poll_ns", "r");
    long halt_poll_ns = -1;
    if (halt_poll) {
        if (fscanf(halt_poll, "%ld", &halt_poll_ns) != 1)
            halt_poll_ns = -1;
        fclose(halt_poll);
        printf("guest halt polling (cpuidle haltpoll): %ld ns\n", halt_poll_ns);
    }
    printf("| %-62s | %6s | %8s | %8s | %8s | %8s | %6s |\n", "path", "n", "p50", "p99", "p99.9", "max",
           "p50/floor");
    printf("|%s|\n", "----------------------------------------------------------------|--------|----------|----------|----------|----------|--------");
    /* Sleeping ends on one core (back to back: the target's figure; paced), then each
     * end busy-polling on a core of its own (liblcm's reader thread cannot: no row). */
    const pass_t passes[] = {{0.0, false, false}, {100.0, false, false}, {0.0, false, true},
                             {0.0, true, true}, {100.0, true, true}};
    const char *const how[] = {", back to back", ", paced 10 kHz", ", sleeping, a core each, back to back",
                               ", busy-poll, back to back", ", busy-poll, paced 10 kHz"};
    enum { N_PASSES = sizeof passes / sizeof passes[0] };
    double ratio[N_PASSES] = {0};
    for (int pass = 0; pass < N_PASSES; pass++) {
        const pass_t *p = &passes[pass];
        if (p->core_each && sysconf(_SC_NPROCESSORS_ONLN) < 2) {
            printf("%s: skipped, one core only\n", how[pass] + 2);
            continue;
        }
        char url_lcm[96], url_default[96];
        snprintf(url_lcm, sizeof url_lcm, "udpm://239.255.76.93:%d?ttl=0&pea_direct=0", port_base + 2 + 2 * pass);
        snprintf(url_default, sizeof url_default, "udpm://239.255.76.93:%d?ttl=0", port_base + 3 + 2 * pass);
        int n_floor = udp_floor(floor_us, n, p);
        int n_liblcm = p->busy_poll ? -1 : lcm_round_trip(argv[1], url_lcm, liblcm_us, n, p);
        int n_lcm = lcm_round_trip(argv[1], url_default, lcm_us, n, p);
        if (n_floor < 100 || n_lcm < 100 || (n_liblcm < 100 && !p->busy_poll)) {
            fprintf(stderr, "too few round trips%s (floor %d, liblcm %d, defaults %d)\n", how[pass], n_floor,
                    n_liblcm, n_lcm);
            return 1;
        }
        char name[96];
        bench_sort(floor_us, (size_t)n_floor);
        double floor_p50 = bench_percentile(floor_us, (size_t)n_floor, 50);
        snprintf(name, sizeof name, "raw UDP ping-pong (floor)%s", how[pass]);
        print_row(name, floor_us, n_floor, floor_p50);
        if (n_liblcm > 0) {
            snprintf(name, sizeof name, "LCM, liblcm receive%s", how[pass]);
            print_row(name, liblcm_us, n_liblcm, floor_p50);
        }
        snprintf(name, sizeof name, "LCM, pea_node%s", how[pass]);
        print_row(name, lcm_us, n_lcm, floor_p50);
        double lcm_p50 = bench_percentile(lcm_us, (size_t)n_lcm, 50);
        ratio[pass] = lcm_p50 / floor_p50;
        printf("summary: loop round trip p50 / UDP floor%s | %.1f us / %.1f us = %.2fx | <= 1.5x | %s\n", how[pass],
               lcm_p50, floor_p50, ratio[pass], ratio[pass] <= 1.5 ? "met" : "MISSED");
    }
    free(floor_us);
    free(liblcm_us);
    free(lcm_us);
    return 0;
}
