/* bench_bridge_sink: the measuring end of bench/bridge_vcan.py, costing no CPU while
 * it measures. It joins the LCM multicast group on each given port with a large
 * receive buffer (SO_RCVBUFFORCE) and kernel receive timestamps (SO_TIMESTAMP), then
 * sleeps until SIGTERM or SIGINT; only then does it read what the kernel queued and
 * write one line per datagram to OUT:
 *
 *   PORT KERNEL_RECEIVE_US CHANNEL PAYLOAD_HEX
 *
 * The timestamps are taken by the kernel on arrival, so reading late changes
 * nothing; a logger (or any subscriber) that runs during the measurement would take
 * CPU from the processes being measured in a 2-vCPU VM. Only complete LC02 datagrams
 * are written (the bench's messages are small); a last line "dropped PORT N" gives
 * the kernel's drop count of each socket (SO_RXQ_OVFL).
 *
 * usage: bench_bridge_sink OUT GROUP BUFFER_BYTES PORT [PORT...] */
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#ifndef SO_RXQ_OVFL
#define SO_RXQ_OVFL 40
#endif

enum { MAX_PORTS = 4 };

static volatile sig_atomic_t stop;
static void on_signal(int sig) { (void)sig; stop = 1; }

static int die(const char *what)
{
    fprintf(stderr, "bench_bridge_sink: %s: %s\n", what, strerror(errno));
    return 1;
}

int main(int argc, char **argv)
{
    if (argc < 5 || argc - 4 > MAX_PORTS) {
        fprintf(stderr, "usage: bench_bridge_sink OUT GROUP BUFFER_BYTES PORT [PORT...] (at most %d)\n", MAX_PORTS);
        return 2;
    }
    struct sigaction sa = {.sa_handler = on_signal};
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    const int n_ports = argc - 4;
    int fd[MAX_PORTS], port[MAX_PORTS];
    const int rcvbuf = atoi(argv[3]);
    for (int i = 0; i < n_ports; i++) {
        port[i] = atoi(argv[4 + i]);
        fd[i] = socket(AF_INET, SOCK_DGRAM, 0);
        if (fd[i] < 0)
            return die("socket");
        const int one = 1;
        struct sockaddr_in addr = {.sin_family = AF_INET, .sin_port = htons((uint16_t)port[i]),
                                   .sin_addr.s_addr = htonl(INADDR_ANY)};
        struct ip_mreq mreq = {.imr_interface.s_addr = htonl(INADDR_ANY)};
        if (inet_pton(AF_INET, argv[2], &mreq.imr_multiaddr) != 1)
            return die("group address");
        if (setsockopt(fd[i], SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) < 0 ||
            setsockopt(fd[i], SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one) < 0 ||
            setsockopt(fd[i], SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one) < 0 ||
            (setsockopt(fd[i], SOL_SOCKET, SO_RCVBUFFORCE, &rcvbuf, sizeof rcvbuf) < 0 &&
             setsockopt(fd[i], SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf) < 0))
            return die("setsockopt");
        if (bind(fd[i], (struct sockaddr *)&addr, sizeof addr) < 0)
            return die("bind");
        if (setsockopt(fd[i], IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) < 0)
            return die("IP_ADD_MEMBERSHIP");
    }
    FILE *out = fopen(argv[1], "w");
    if (!out)
        return die(argv[1]);
    fprintf(out, "ready\n");
    fflush(out);
    while (!stop)
        pause();
    for (int i = 0; i < n_ports; i++) {
        uint32_t dropped = 0;
        for (;;) {
            unsigned char buf[65536];
            char control[CMSG_SPACE(sizeof(struct timeval)) + CMSG_SPACE(sizeof(uint32_t))];
            struct iovec iov = {.iov_base = buf, .iov_len = sizeof buf};
            struct msghdr msg = {.msg_iov = &iov, .msg_iovlen = 1, .msg_control = control,
                                 .msg_controllen = sizeof control};
            const ssize_t n = recvmsg(fd[i], &msg, MSG_DONTWAIT);
            if (n < 0 && errno == EINTR)
                continue;
            if (n < 0)
                break;
            int64_t t_us = -1;
            for (struct cmsghdr *c = CMSG_FIRSTHDR(&msg); c; c = CMSG_NXTHDR(&msg, c)) {
                if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_TIMESTAMP) {
                    struct timeval tv;
                    memcpy(&tv, CMSG_DATA(c), sizeof tv);
                    t_us = (int64_t)tv.tv_sec * 1000000 + tv.tv_usec;
                } else if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
                    memcpy(&dropped, CMSG_DATA(c), sizeof dropped);
                }
            }
            uint32_t magic;
            if (n < 9 || (memcpy(&magic, buf, 4), ntohl(magic) != 0x4c433032u))
                continue;   /* not a complete LC02 message */
            const void *nul = memchr(buf + 8, 0, (size_t)n - 8);
            if (!nul)
                continue;
            const size_t channel_end = (size_t)((const unsigned char *)nul - buf);
            fprintf(out, "%d %lld %s ", port[i], (long long)t_us, (const char *)buf + 8);
            for (size_t j = channel_end + 1; j < (size_t)n; j++)
                fprintf(out, "%02x", buf[j]);
            fputc('\n', out);
        }
        fprintf(out, "dropped %d %u\n", port[i], dropped);
    }
    return fclose(out) == 0 ? 0 : die("fclose");
}
