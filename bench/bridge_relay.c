/* bench_bridge_relay: the least a CAN -> LCM process can do, as a floor for
 * daq_bridge in bench/bridge_vcan.py: a blocking read of one CAN frame, then one
 * LCM datagram (LC02: magic, seq, channel, payload = the frame's 8 data bytes) sent
 * to the multicast group. No poll, no timers, no threads, no decoding.
 *
 * usage: bench_bridge_relay IFACE CAN_ID GROUP PORT CHANNEL
 * Runs until killed; exits 1 on a set-up or I/O error (message on stderr). */
#include <arpa/inet.h>
#include <errno.h>
#include <net/if.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <linux/can.h>
#include <linux/can/raw.h>

static int die(const char *what)
{
    fprintf(stderr, "bench_bridge_relay: %s: %s\n", what, strerror(errno));
    return 1;
}

int main(int argc, char **argv)
{
    if (argc != 6) {
        fprintf(stderr, "usage: bench_bridge_relay IFACE CAN_ID GROUP PORT CHANNEL\n");
        return 2;
    }
    const int can = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (can < 0)
        return die("socket(PF_CAN)");
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", argv[1]);
    if (ioctl(can, SIOCGIFINDEX, &ifr) < 0)
        return die("SIOCGIFINDEX");
    const struct can_filter filter = {.can_id = (canid_t)strtoul(argv[2], NULL, 0),
                                      .can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG};
    const int rcvbuf = 8 << 20;
    if (setsockopt(can, SOL_CAN_RAW, CAN_RAW_FILTER, &filter, sizeof filter) < 0 ||
        (setsockopt(can, SOL_SOCKET, SO_RCVBUFFORCE, &rcvbuf, sizeof rcvbuf) < 0 &&
         setsockopt(can, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf) < 0))
        return die("setsockopt(CAN)");
    struct sockaddr_can can_addr = {.can_family = AF_CAN, .can_ifindex = ifr.ifr_ifindex};
    if (bind(can, (struct sockaddr *)&can_addr, sizeof can_addr) < 0)
        return die("bind(CAN)");
    const int udp = socket(AF_INET, SOCK_DGRAM, 0);
    if (udp < 0)
        return die("socket(UDP)");
    const unsigned char ttl = 0;
    if (setsockopt(udp, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl) < 0)
        return die("IP_MULTICAST_TTL");
    struct sockaddr_in to = {.sin_family = AF_INET, .sin_port = htons((uint16_t)atoi(argv[4]))};
    if (inet_pton(AF_INET, argv[3], &to.sin_addr) != 1)
        return die("group address");
    unsigned char pkt[128];
    const size_t channel_bytes = strlen(argv[5]) + 1;
    if (channel_bytes > 64)
        return die("channel name too long");
    const uint32_t magic = htonl(0x4c433032); /* "LC02": a complete, unfragmented message */
    memcpy(pkt, &magic, 4);
    memcpy(pkt + 8, argv[5], channel_bytes);
    uint32_t seq = 0;
    for (;;) {
        struct can_frame f;
        const ssize_t n = read(can, &f, sizeof f);
        if (n < 0 && errno == EINTR)
            continue;
        if (n != (ssize_t)sizeof f)
            return die("read(CAN)");
        const uint32_t seq_be = htonl(seq++);
        memcpy(pkt + 4, &seq_be, 4);
        memcpy(pkt + 8 + channel_bytes, f.data, 8);
        if (sendto(udp, pkt, 8 + channel_bytes + 8, 0, (struct sockaddr *)&to, sizeof to) < 0 && errno != ENOBUFS)
            return die("sendto");
    }
}
