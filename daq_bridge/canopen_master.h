/* canopen_master: the periodic side of daq_bridge as a small CANopen master of CiA 401
 * analog I/O modules ([canopen] section; daq_bridge/README.md, "My board is CANopen").
 * The start-up configuration (EDS/DCF, SDO writes and read-back) is
 * daq_bridge/canopen_setup.py (python-canopen), run once by canopen_master_configure;
 * its frame table makes the RPDO1 of the AO node the SETPOINT message and the TPDO1 of
 * the AI node the SAMPLE message of can_protocol.c. What stays here, allocation-free:
 *
 *   SYNC   (sync_id, 0 bytes) sent by the bridge at every loop tick: the sample clock
 *   NMT    start of the nodes when the run starts, pre-operational at its end
 *   heartbeat consumption (0x700+n): a node silent for heartbeat_timeout_ms, one that
 *          does not report operational within it after the start, or one whose state
 *          leaves operational (stopped by someone else, a reset) is a fault
 *   EMCY   (0x80+n): an error code is a fault with an event carrying it; code 0x0000
 *          (error reset) is an info event
 *
 * Faults and events go out through canopen_master_output_t (the bridge trips its
 * supervisor). Only create allocates. Return codes: 0 ok, negative
 * canopen_master_error_t. */
#ifndef PEA_CANOPEN_MASTER_H
#define PEA_CANOPEN_MASTER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <linux/can.h>

#include "can_protocol.h"

typedef enum { CANOPEN_OK = 0, CANOPEN_E_CONFIG = -1 } canopen_master_error_t;

/* NMT commands (CiA 301) and heartbeat states. */
enum { CANOPEN_NMT_START = 0x01, CANOPEN_NMT_STOP = 0x02, CANOPEN_NMT_PREOPERATIONAL = 0x80,
       CANOPEN_NMT_RESET_NODE = 0x81, CANOPEN_NMT_RESET_COMMUNICATION = 0x82 };
enum { CANOPEN_STATE_BOOTUP = 0x00, CANOPEN_STATE_STOPPED = 0x04, CANOPEN_STATE_OPERATIONAL = 0x05,
       CANOPEN_STATE_PREOPERATIONAL = 0x7F };
enum { CANOPEN_ROLE_AO = 0, CANOPEN_ROLE_AI = 1, CANOPEN_ROLES = 2 };

typedef struct {
    bool enabled;                 /* a [canopen] section names the nodes */
    int node[CANOPEN_ROLES];      /* ao_node, ai_node: 1-127, may be equal (one module with both) */
    int channel[CANOPEN_ROLES];   /* ao_channel (0x6411 sub-index), ai_channel (0x6401 sub-index) */
    uint32_t sync_id;             /* 11-bit COB-ID of SYNC (0x80) */
    int heartbeat_producer_ms;    /* 0x1017 of each node (written by canopen_setup.py) */
    int heartbeat_timeout_ms;     /* consumer: silent this long -> fault */
} canopen_config_t;

void canopen_config_default(canopen_config_t *cfg);
/* Node ids, SYNC id, heartbeat times (the timeout longer than the producer time). */
int canopen_config_check(const canopen_config_t *cfg, char *why, size_t why_bytes);

/* The worst-case wire budget of the SYNC loop at rate_Hz[SETPOINT] (can_protocol.c's
 * can_frame_worst_case_bits): per period a SYNC (0 bytes), the RPDO and the TPDO, plus
 * every node's heartbeat (1 byte) at its producer time. */
typedef struct {
    int sync_bits, rpdo_bits, tpdo_bits, heartbeat_bits;
    int n_nodes;
    double loop_Hz;
    double period_wire_s;         /* SYNC + TPDO + RPDO on the wire: the latency floor of a sample */
    double heartbeat_bits_per_s;
    double bus_load;              /* [-] */
    double max_loop_Hz;           /* the fastest loop within max_bus_load */
} canopen_budget_t;
void canopen_budget(const canopen_config_t *cfg, const can_protocol_config_t *can, canopen_budget_t *b);
/* Sets can->other_frames_per_s / other_bits_per_s to the SYNCs and heartbeats. */
void canopen_add_bus_load(const canopen_config_t *cfg, can_protocol_config_t *can);
/* The budget and the objects as --print-config shows them. */
void canopen_print(const canopen_config_t *cfg, const can_protocol_config_t *can, FILE *out);

void canopen_pack_sync(const canopen_config_t *cfg, struct canfd_frame *f);
void canopen_pack_nmt(uint8_t command, uint8_t node, struct canfd_frame *f);

/* Runs daq_bridge/canopen_setup.py on the INI files: with interface NULL it only checks
 * the EDS files (no bus); else it configures the nodes over that interface by SDO and
 * reads every value back. Loads the frame table into can (mapped). summary (may be
 * NULL) receives the '# configured ...' lines. 0 ok; -1 with the refusal in why. */
int canopen_master_configure(const char *const *configs, int n_configs, const char *interface,
                             can_protocol_config_t *can, char *summary, size_t summary_bytes, char *why,
                             size_t why_bytes);

typedef struct {
    void *ctx;
    void (*event)(void *ctx, int severity, const char *code, const char *text);
    void (*fault)(void *ctx, const char *code, const char *text);   /* lost control: safe, failed run */
} canopen_master_output_t;

typedef struct {
    int64_t heartbeats, emcys;
    int64_t nodes_lost;               /* times a node fell silent beyond the timeout */
    uint16_t last_emcy_code;
    uint8_t state[CANOPEN_ROLES];     /* the newest heartbeat state of each role's node */
    uint8_t lost;                     /* bit per role: node silent beyond the timeout */
    int64_t faults;
    int64_t stalls;                   /* ticks late by half the timeout: that time was not held against the nodes */
} canopen_master_status_t;

typedef struct canopen_master canopen_master_t;

/* NULL on failure (not enabled, canopen_config_check's reason, no memory), with a
 * one-line reason in why (may be NULL). */
canopen_master_t *canopen_master_create(const canopen_config_t *cfg, const canopen_master_output_t *out,
                                        int64_t now_us, char *why, size_t why_bytes);
void canopen_master_destroy(canopen_master_t *m);
/* The NMT frames that start (start true) or stop (pre-operational) the nodes; returns
 * how many were written to f[] (1 or 2). Starting begins the heartbeat supervision. */
int canopen_master_nmt(canopen_master_t *m, bool start, int64_t now_us, struct canfd_frame f[CANOPEN_ROLES]);
/* true when the frame was a heartbeat or EMCY of a configured node (handled here). */
bool canopen_master_on_frame(canopen_master_t *m, const struct canfd_frame *f, int64_t now_us);
/* Heartbeat timeouts; call once per tick. A gap between ticks longer than half the
 * timeout (the bridge itself stalled) is not counted as the nodes' silence. */
void canopen_master_tick(canopen_master_t *m, int64_t now_us);
const canopen_master_status_t *canopen_master_status(const canopen_master_t *m);

#endif
