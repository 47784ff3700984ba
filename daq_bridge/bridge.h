/* bridge: daq_bridge's logic without sockets. Commands in, setpoint frames out
 * through the supervisor; sample frames in, sensor messages out; amplifier status,
 * heartbeats and error frames into the bus and board state published as
 * bridge_status_t. CAN transmit, the clock and the outputs are injected (bridge_io_t,
 * bridge_output_t), so tests drive it with a fake bus and simulated time.
 *
 * Setpoint frames: one for every command (after the supervisor), and one at every
 * tick in which none was sent (keep-alive, the watchdog ramp, Enable 0 while
 * disarmed). A full transmit queue (ENOBUFS) drops that frame, is counted, and the
 * next period sends the newest value: the loop never waits for the bus.
 *
 * Sample frames: the 16-bit Counter is extended to sample_index (the first frame
 * received is 0); gaps and repeats are counted; t_s = sample_index x sample period;
 * utime is the frame's receive time (kernel timestamp).
 *
 * Receiving: bridge_drain empties the socket through io.recv_batch (recvmmsg, up to
 * BRIDGE_RX_BATCH frames a call) before the caller does its periodic work, so a
 * burst costs one system call per batch rather than one per frame and never waits
 * behind a tick. bridge_on_frame is the same for one frame.
 *
 * Allocation only in bridge_create. Return codes: 0 ok, negative bridge_error_t. */
#ifndef PEA_BRIDGE_H
#define PEA_BRIDGE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <linux/can.h>

#include <pea/pea_bridge_status_t.h>
#include <pea/pea_sensor_t.h>

#include "can_protocol.h"
#include "canopen_master.h"
#include "supervisor.h"

typedef enum {
    BRIDGE_OK = 0,
    BRIDGE_TX_FULL = 1,        /* io.send: the transmit queue is full (ENOBUFS): dropped */
    BRIDGE_E_CONFIG = -1,
    BRIDGE_E_IO = -3,
} bridge_error_t;

/* bridge_status_t.can_state */
enum { BRIDGE_CAN_ACTIVE = 0, BRIDGE_CAN_WARNING = 1, BRIDGE_CAN_PASSIVE = 2, BRIDGE_CAN_BUS_OFF = 3 };

typedef struct {
    void *ctx;
    int64_t (*now_us)(void *ctx);                                 /* monotonic */
    /* Sends a frame, classic or FD (struct canfd_frame in dual use, CANFD_FDF marks FD). */
    int (*send)(void *ctx, const struct canfd_frame *f);          /* 0, BRIDGE_TX_FULL, or < 0 */
    /* Optional; required by bridge_drain. Receives what is waiting, without waiting:
     * up to max frames into f[] with their receive times (wall clock, us), and the
     * socket's running count of dropped frames (SO_RXQ_OVFL). Returns the number of
     * frames (0: none waiting; fewer than max: the socket ran dry), or < 0 on error. */
    int (*recv_batch)(void *ctx, struct canfd_frame *f, int64_t *rx_utime_us, int max,
                      uint32_t *dropped_total);
} bridge_io_t;

/* Frames bridge_drain asks io.recv_batch for at a time (the buffer is the bridge's). */
#define BRIDGE_RX_BATCH 64

typedef struct {
    void *ctx;
    void (*sensor)(void *ctx, pea_sensor_t *msg);                 /* publish PEA_SENSOR */
    void (*event)(void *ctx, int severity, const char *code, int64_t sample_index, const char *text);
} bridge_output_t;

typedef struct {
    can_protocol_config_t can;
    supervisor_config_t supervisor;   /* period_s is set from can.rate_Hz[SETPOINT]; on_event by the bridge */
    double board_timeout_s;           /* a board's heartbeat older than this: event */
    canopen_config_t canopen;         /* enabled: a CANopen master (SYNC, NMT, heartbeats, EMCY) */
} bridge_config_t;

void bridge_config_default(bridge_config_t *cfg);
int bridge_config_check(const bridge_config_t *cfg, char *why, size_t why_bytes);

typedef struct bridge bridge_t;

/* NULL on failure (io without now_us or send, bridge_config_check's reason, no memory),
 * with a one-line reason in why (may be NULL). */
bridge_t *bridge_create(const bridge_config_t *cfg, const bridge_io_t *io, const bridge_output_t *out,
                        char *why, size_t why_bytes);
void bridge_destroy(bridge_t *b);

/* A command from the controller (PEA_COMMAND): through the supervisor, then a frame. */
int bridge_on_command(bridge_t *b, double voltage_V, bool enable);
/* A received CAN frame (data or error frame) and its receive time (wall clock, us):
 * struct canfd_frame in dual use (CANFD_FDF marks FD; error frames are classic). */
void bridge_on_frame(bridge_t *b, const struct canfd_frame *f, int64_t rx_utime_us);
/* Receives and handles the frames waiting on the socket (io.recv_batch), in order,
 * batch after batch until a batch comes back short (the socket is empty) or
 * max_frames were handled (so the caller's LCM and ticks get their turn in a flood).
 * now_us: the caller's clock read of this wake-up, the time of the first batch (its
 * frames were all waiting then); later batches read io.now_us.
 * Returns the frames handled (>= 0), BRIDGE_E_CONFIG without io.recv_batch, or
 * BRIDGE_E_IO when recv_batch failed (the frames before it are handled). */
int bridge_drain(bridge_t *b, int max_frames, int64_t now_us);
/* Frames the socket dropped so far (SO_RXQ_OVFL's running count). */
void bridge_on_rx_overflow(bridge_t *b, uint32_t dropped_total);
/* Once per setpoint period: supervisor watchdogs and ramp, keep-alive frame, boards. */
int bridge_tick(bridge_t *b);
/* supervisor_set_parameter on the bridge's supervisor. */
int bridge_set_supervisor(bridge_t *b, const char *name, double value, char *why, size_t why_bytes);
/* The arming handshake (supervisor_arm); also refused while the bus is off. */
int bridge_arm(bridge_t *b, bool arm);

/* CANopen (cfg.canopen.enabled; else BRIDGE_E_CONFIG): NMT start of the nodes (start
 * true: their heartbeat supervision begins) or pre-operational (false). The SYNC goes
 * out at every bridge_tick, after the period's RPDO. */
int bridge_canopen_nmt(bridge_t *b, bool start);
/* NULL, or the first CANopen fault (node lost, not operational, EMCY): the run lost
 * control and failed. */
const char *bridge_failed_run(const bridge_t *b);
/* NULL without CANopen. */
const canopen_master_status_t *bridge_canopen_status(const bridge_t *b);

/* Fills every field except utime, seq and source_id. boards_silent also has bit 1 for
 * a lost CANopen AO node and bit 2 for a lost AI node. */
void bridge_status(const bridge_t *b, pea_bridge_status_t *st);
const supervisor_status_t *bridge_supervisor(const bridge_t *b);
int64_t bridge_sample_gaps(const bridge_t *b);

#endif
