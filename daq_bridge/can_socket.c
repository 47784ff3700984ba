#include "can_socket.h"

#include <errno.h>
#include <net/if.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#include <linux/can/error.h>
#include <linux/can/raw.h>

#ifndef SO_RXQ_OVFL
#define SO_RXQ_OVFL 40
#endif

#define CAN_SOCKET_CONTROL_BYTES (CMSG_SPACE(sizeof(struct timeval)) + CMSG_SPACE(sizeof(uint32_t)))

struct can_socket {
    int fd;
    bool can_fd;
    int last_errno;
    uint32_t dropped_total;
    /* can_socket_recv_batch's headers, allocated at open */
    struct mmsghdr msgs[CAN_SOCKET_BATCH_MAX];
    struct iovec iov[CAN_SOCKET_BATCH_MAX];
    char control[CAN_SOCKET_BATCH_MAX][CAN_SOCKET_CONTROL_BYTES];
};

static int fail_errno(char *why, size_t why_bytes, const char *what, const char *ifname)
{
    const int e = errno;
    snprintf(why, why_bytes, "%s on %s: %s", what, ifname, strerror(e));
    return -1;
}

can_socket_t *can_socket_open(const char *ifname, const uint32_t *ids, int n_ids, bool extended, bool fd,
                              char *why, size_t why_bytes)
{
    can_socket_t *s = NULL;
    struct can_filter *filters = NULL;
    if (!ifname || strlen(ifname) >= IFNAMSIZ || n_ids < 0) {
        snprintf(why, why_bytes, "bad interface name");
        goto fail;
    }
    s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(why, why_bytes, "out of memory");
        goto fail;
    }
    s->fd = -1;
    s->fd = socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
    if (s->fd < 0) {
        fail_errno(why, why_bytes, "socket(PF_CAN, SOCK_RAW, CAN_RAW)", ifname);
        goto fail;
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", ifname);
    if (ioctl(s->fd, SIOCGIFINDEX, &ifr) < 0) {
        fail_errno(why, why_bytes, "no CAN interface (SIOCGIFINDEX)", ifname);
        goto fail;
    }
    const int ifindex = ifr.ifr_ifindex;
    if (fd) {
        if (ioctl(s->fd, SIOCGIFMTU, &ifr) < 0) {
            fail_errno(why, why_bytes, "SIOCGIFMTU", ifname);
            goto fail;
        }
        if (ifr.ifr_mtu != (int)CANFD_MTU) {
            snprintf(why, why_bytes, "%s has MTU %d, not CAN FD's %d: set it up for CAN FD "
                     "(ip link set %s type can bitrate B dbitrate D fd on; vcan: ip link set %s mtu 72, "
                     "while down) or set [can] fd = false", ifname, ifr.ifr_mtu, (int)CANFD_MTU, ifname, ifname);
            goto fail;
        }
        const int on = 1;
        if (setsockopt(s->fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) < 0) {
            fail_errno(why, why_bytes, "setsockopt(CAN_RAW_FD_FRAMES)", ifname);
            goto fail;
        }
        s->can_fd = true;
    }
    if (n_ids > 0) {
        filters = calloc((size_t)n_ids, sizeof *filters);
        if (!filters) {
            snprintf(why, why_bytes, "out of memory");
            goto fail;
        }
        for (int i = 0; i < n_ids; i++) {
            const bool ext = extended || (ids[i] & CAN_EFF_FLAG);
            filters[i].can_id = ext ? ((ids[i] & CAN_EFF_MASK) | CAN_EFF_FLAG) : ids[i];
            filters[i].can_mask = (ext ? CAN_EFF_MASK : CAN_SFF_MASK) | CAN_EFF_FLAG | CAN_RTR_FLAG;
        }
        if (setsockopt(s->fd, SOL_CAN_RAW, CAN_RAW_FILTER, filters,
                       (socklen_t)((size_t)n_ids * sizeof *filters)) < 0) {
            fail_errno(why, why_bytes, "setsockopt(CAN_RAW_FILTER)", ifname);
            goto fail;
        }
    }
    const can_err_mask_t err_mask = CAN_ERR_MASK;
    const int one = 1;
    if (setsockopt(s->fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof err_mask) < 0 ||
        setsockopt(s->fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one) < 0 ||
        setsockopt(s->fd, SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one) < 0) {
        fail_errno(why, why_bytes, "setsockopt(CAN_RAW_ERR_FILTER, SO_RXQ_OVFL, SO_TIMESTAMP)", ifname);
        goto fail;
    }
    struct sockaddr_can addr = {.can_family = AF_CAN, .can_ifindex = ifindex};
    if (bind(s->fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        fail_errno(why, why_bytes, "bind", ifname);
        goto fail;
    }
    free(filters);
    return s;
fail:
    free(filters);
    can_socket_close(s);
    return NULL;
}

void can_socket_close(can_socket_t *s)
{
    if (!s)
        return;
    if (s->fd >= 0)
        close(s->fd);
    free(s);
}

int can_socket_fd(const can_socket_t *s) { return s->fd; }
int can_socket_errno(const can_socket_t *s) { return s->last_errno; }

int can_socket_send(can_socket_t *s, const struct canfd_frame *f)
{
    const bool is_fd = (f->flags & CANFD_FDF) != 0;
    if ((is_fd && !s->can_fd) || (!is_fd && f->len > CAN_MAX_DLEN)) {
        s->last_errno = EINVAL;
        return CAN_SOCKET_E_ARG;
    }
    const size_t size = is_fd ? CANFD_MTU : CAN_MTU;
    for (;;) {
        const ssize_t n = write(s->fd, f, size);
        if (n == (ssize_t)size)
            return CAN_SOCKET_OK;
        if (n < 0 && errno == EINTR)
            continue;
        s->last_errno = n < 0 ? errno : EIO;
        if (n < 0 && (errno == ENOBUFS || errno == EAGAIN))
            return CAN_SOCKET_TX_FULL;
        return CAN_SOCKET_E_SYS;
    }
}

/* The frame's size to flags, and its kernel timestamp and the drop count from the
 * control messages. CAN_SOCKET_FRAME, or CAN_SOCKET_E_SYS (EPROTO) for a bad size. */
static int finish_frame(can_socket_t *s, struct msghdr *msg, size_t n, struct canfd_frame *f, int64_t *rx_utime_us)
{
    if (n == CANFD_MTU) {
        f->flags |= CANFD_FDF;     /* kernels before 6.0 do not set it */
    } else if (n == CAN_MTU) {
        f->flags = 0;              /* a struct can_frame: __pad, not flags */
    } else {
        s->last_errno = EPROTO;
        return CAN_SOCKET_E_SYS;
    }
    int64_t t_us = -1;
    for (struct cmsghdr *c = CMSG_FIRSTHDR(msg); c; c = CMSG_NXTHDR(msg, c)) {
        if (c->cmsg_level != SOL_SOCKET)
            continue;
        if (c->cmsg_type == SO_TIMESTAMP) {
            struct timeval tv;
            memcpy(&tv, CMSG_DATA(c), sizeof tv);
            t_us = (int64_t)tv.tv_sec * 1000000 + tv.tv_usec;
        } else if (c->cmsg_type == SO_RXQ_OVFL) {
            memcpy(&s->dropped_total, CMSG_DATA(c), sizeof s->dropped_total);
        }
    }
    if (t_us < 0) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        t_us = (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
    }
    *rx_utime_us = t_us;
    return CAN_SOCKET_FRAME;
}

int can_socket_recv(can_socket_t *s, struct canfd_frame *f, int64_t *rx_utime_us, uint32_t *dropped_total)
{
    struct iovec iov = {.iov_base = f, .iov_len = sizeof *f};
    char control[CAN_SOCKET_CONTROL_BYTES];
    struct msghdr msg = {.msg_iov = &iov, .msg_iovlen = 1, .msg_control = control,
                         .msg_controllen = sizeof control};
    ssize_t n;
    do {
        n = recvmsg(s->fd, &msg, 0);
    } while (n < 0 && errno == EINTR);
    if (n < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK)
            return CAN_SOCKET_NONE;
        s->last_errno = errno;
        return CAN_SOCKET_E_SYS;
    }
    const int rc = finish_frame(s, &msg, (size_t)n, f, rx_utime_us);
    *dropped_total = s->dropped_total;
    return rc;
}

int can_socket_recv_batch(can_socket_t *s, struct canfd_frame *f, int64_t *rx_utime_us, int max,
                          uint32_t *dropped_total)
{
    if (max <= 0)
        return 0;
    if (max > CAN_SOCKET_BATCH_MAX)
        max = CAN_SOCKET_BATCH_MAX;
    for (int i = 0; i < max; i++) {
        s->iov[i] = (struct iovec){.iov_base = &f[i], .iov_len = sizeof f[i]};
        s->msgs[i].msg_hdr = (struct msghdr){.msg_iov = &s->iov[i], .msg_iovlen = 1,
                                             .msg_control = s->control[i],
                                             .msg_controllen = sizeof s->control[i]};
        s->msgs[i].msg_len = 0;
    }
    int n;
    do {
        n = recvmmsg(s->fd, s->msgs, (unsigned)max, MSG_DONTWAIT, NULL);
    } while (n < 0 && errno == EINTR);
    if (n < 0) {
        *dropped_total = s->dropped_total;
        if (errno == EAGAIN || errno == EWOULDBLOCK)
            return 0;
        s->last_errno = errno;
        return CAN_SOCKET_E_SYS;
    }
    for (int i = 0; i < n; i++) {
        if (finish_frame(s, &s->msgs[i].msg_hdr, s->msgs[i].msg_len, &f[i], &rx_utime_us[i]) != CAN_SOCKET_FRAME) {
            *dropped_total = s->dropped_total;
            return i > 0 ? i : CAN_SOCKET_E_SYS;
        }
    }
    *dropped_total = s->dropped_total;
    return n;
}

int can_socket_set_rx_buffer(can_socket_t *s, int bytes, int *granted_bytes)
{
    if (setsockopt(s->fd, SOL_SOCKET, SO_RCVBUFFORCE, &bytes, sizeof bytes) != 0 &&
        setsockopt(s->fd, SOL_SOCKET, SO_RCVBUF, &bytes, sizeof bytes) != 0) {
        s->last_errno = errno;
        return CAN_SOCKET_E_SYS;
    }
    int granted = 0;
    socklen_t len = sizeof granted;
    if (getsockopt(s->fd, SOL_SOCKET, SO_RCVBUF, &granted, &len) != 0) {
        s->last_errno = errno;
        return CAN_SOCKET_E_SYS;
    }
    *granted_bytes = granted;
    return CAN_SOCKET_OK;
}
