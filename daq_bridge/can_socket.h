/* can_socket: a SocketCAN raw socket as the bridge and the board emulator use it.
 *
 * Open: non-blocking, bound to one interface, receive filters for the given IDs only,
 * every error class enabled (CAN_RAW_ERR_FILTER = CAN_ERR_MASK), dropped-frame count
 * (SO_RXQ_OVFL) and kernel receive timestamps (SO_TIMESTAMP) in each recvmsg.
 * fd: CAN FD frames too (CAN_RAW_FD_FRAMES); the interface must have the CAN FD MTU
 * (72), else open fails saying how to set it. Frames are struct canfd_frame in the
 * kernel's dual use: send writes a classic frame (CAN_MTU) unless CANFD_FDF is set;
 * recv sets CANFD_FDF on an FD frame and clears flags on a classic one.
 * Send never blocks: a full queue (ENOBUFS, or EAGAIN) returns CAN_SOCKET_TX_FULL.
 *
 * Allocation only in can_socket_open. Return codes: 0 ok, positive informational,
 * negative error (errno at the failing call is kept in can_socket_errno). */
#ifndef PEA_CAN_SOCKET_H
#define PEA_CAN_SOCKET_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <linux/can.h>

enum { CAN_SOCKET_OK = 0, CAN_SOCKET_TX_FULL = 1, CAN_SOCKET_NONE = 0, CAN_SOCKET_FRAME = 1,
       CAN_SOCKET_E_SYS = -1, CAN_SOCKET_E_ARG = -2 };

typedef struct can_socket can_socket_t;

/* ids: the 11- or 29-bit IDs to receive (extended: all 29-bit; else an ID with
 * CAN_EFF_FLAG set is a 29-bit one). n_ids = 0: receive all.
 * Returns NULL with "why" filled on failure. */
can_socket_t *can_socket_open(const char *ifname, const uint32_t *ids, int n_ids, bool extended, bool fd,
                              char *why, size_t why_bytes);
void can_socket_close(can_socket_t *s);
int can_socket_fd(const can_socket_t *s);

/* 0 sent, CAN_SOCKET_TX_FULL (dropped: queue full), CAN_SOCKET_E_SYS. Retries EINTR. */
int can_socket_send(can_socket_t *s, const struct canfd_frame *f);
/* CAN_SOCKET_FRAME with *f, *rx_utime_us (kernel receive time, wall clock) and
 * *dropped_total (SO_RXQ_OVFL's running count) filled; CAN_SOCKET_NONE when nothing is
 * waiting; CAN_SOCKET_E_SYS. Retries EINTR. */
int can_socket_recv(can_socket_t *s, struct canfd_frame *f, int64_t *rx_utime_us, uint32_t *dropped_total);
/* What is waiting, in one recvmmsg (MSG_DONTWAIT): up to max (at most
 * CAN_SOCKET_BATCH_MAX) frames into f[] with their kernel receive times, and
 * *dropped_total as in can_socket_recv. Returns the number of frames, 0 when nothing
 * is waiting (fewer than max: the socket was empty after them), or CAN_SOCKET_E_SYS.
 * A frame of an unexpected size fails the call (EPROTO) after the frames before it. */
#define CAN_SOCKET_BATCH_MAX 64
int can_socket_recv_batch(can_socket_t *s, struct canfd_frame *f, int64_t *rx_utime_us, int max,
                          uint32_t *dropped_total);
/* Asks for a receive buffer of `bytes` (SO_RCVBUFFORCE, which needs CAP_NET_ADMIN,
 * else SO_RCVBUF, capped by net.core.rmem_max) and stores in *granted_bytes what the
 * kernel granted (getsockopt: it doubles the request for its bookkeeping). Frames that
 * arrive while the buffer is full are dropped by the kernel (counted, SO_RXQ_OVFL).
 * 0 ok (granted may be less than asked), CAN_SOCKET_E_SYS. */
int can_socket_set_rx_buffer(can_socket_t *s, int bytes, int *granted_bytes);
int can_socket_errno(const can_socket_t *s);

#endif
