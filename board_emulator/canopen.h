/* canopen: one CiA 301 node with the object dictionary of canopen_od.h (the emulated
 * CiA 401 module of config/canopen/pea_cia401.eds): NMT slave, expedited SDO server,
 * one RPDO and one TPDO (communication and mapping objects writable and honoured),
 * SYNC consumer, heartbeat producer (0x1017), EMCY producer (0x1014, 0x1001).
 * The application (canopen_emulator.h) owns the process values: it reads 0x6411 and
 * writes 0x6401 around each SYNC.
 *
 * What the node refuses, by SDO abort (CiA 301 codes, canopen_abort_t): unknown objects
 * and sub-indices, writes to read-only objects, reads of write-only ones, a size other
 * than the object's, a value outside the EDS's limits, a 29-bit or restricted COB-ID,
 * changing the COB-ID of a valid PDO, a transmission type it does not serve (RPDO:
 * 0..240 and 254/255, all applied at the next SYNC; TPDO: 1..240, every n-th SYNC), a
 * mapping entry that is not a PDO-mappable object of the PDO's direction with its own
 * bit length, changing a mapping while the PDO is valid or its sub 0 is not 0, and
 * more than 64 bits mapped. No SDO answer in STOPPED (CiA 301: SDO is not available).
 *
 * Frames are struct canfd_frame in classic use (len <= 8, flags 0), as can_socket has
 * them. Time is injected (now_us, CLOCK_MONOTONIC in board_emulator).
 * Allocation only in canopen_node_create; the rest never allocates, prints or blocks.
 * Functions that produce frames return how many they wrote to out (at most
 * CANOPEN_NODE_MAX_OUT). */
#ifndef PEA_CANOPEN_H
#define PEA_CANOPEN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <linux/can.h>

#include "canopen_od.h"

enum { CANOPEN_NODE_MAX_OUT = 2, CANOPEN_ERRORS_MAX = 4 };

/* Heartbeat / NMT states (CiA 301 7.2.8.3.2.1). */
typedef enum {
    CANOPEN_BOOT_UP = 0x00,
    CANOPEN_STOPPED = 0x04,
    CANOPEN_OPERATIONAL = 0x05,
    CANOPEN_PRE_OPERATIONAL = 0x7F,
} canopen_nmt_state_t;

/* SDO abort codes (CiA 301 7.2.4.3.17) the node uses. */
typedef enum {
    CANOPEN_ABORT_COMMAND = 0x05040001,        /* command specifier not valid or unknown */
    CANOPEN_ABORT_UNSUPPORTED = 0x06010000,    /* unsupported access (a segmented transfer) */
    CANOPEN_ABORT_WRITE_ONLY = 0x06010001,
    CANOPEN_ABORT_READ_ONLY = 0x06010002,
    CANOPEN_ABORT_NO_OBJECT = 0x06020000,
    CANOPEN_ABORT_NOT_MAPPABLE = 0x06040041,
    CANOPEN_ABORT_PDO_LENGTH = 0x06040042,     /* mapped objects exceed the PDO length */
    CANOPEN_ABORT_LENGTH_HIGH = 0x06070012,
    CANOPEN_ABORT_LENGTH_LOW = 0x06070013,
    CANOPEN_ABORT_NO_SUBINDEX = 0x06090011,
    CANOPEN_ABORT_VALUE = 0x06090030,          /* invalid value */
    CANOPEN_ABORT_VALUE_HIGH = 0x06090031,
    CANOPEN_ABORT_VALUE_LOW = 0x06090032,
    CANOPEN_ABORT_STATE = 0x08000022,          /* not now: PDO valid, mapping enabled */
} canopen_abort_t;

/* What a received frame was for the application (canopen_node_on_frame's *events). */
enum {
    CANOPEN_EV_SYNC = 1u << 0,     /* a SYNC of this node's 0x1005, in any state */
    CANOPEN_EV_RPDO = 1u << 1,     /* an RPDO taken (operational, mapped length) */
    CANOPEN_EV_START = 1u << 2,    /* NMT start addressed to this node */
    CANOPEN_EV_RESET = 1u << 3,    /* NMT reset node or communication: done, boot-up sent */
};

typedef struct {
    uint8_t node_id;               /* 1..127 */
    uint32_t sync_cob_id;          /* 0x1005 at boot and after a reset; 0: the EDS default */
} canopen_node_config_t;

typedef struct {
    int64_t nmt_commands, resets;
    int64_t sdo_requests, sdo_aborts;
    int64_t syncs;                 /* SYNC frames received */
    int64_t rpdos, rpdos_ignored;  /* taken; not operational, or shorter than the mapping */
    int64_t rpdos_overwritten;     /* a second RPDO before the SYNC that applies the first */
    int64_t tpdos, heartbeats, emcys;
    int64_t emcys_suppressed;      /* errors raised or cleared in STOPPED (no EMCY there) */
} canopen_node_stats_t;

typedef struct canopen_node canopen_node_t;

/* NULL on failure (node id or SYNC COB-ID out of range, no memory), with a one-line
 * reason in why (may be NULL). */
canopen_node_t *canopen_node_create(const canopen_node_config_t *cfg, char *why, size_t why_bytes);
void canopen_node_destroy(canopen_node_t *n);

/* Initialisation -> pre-operational: every object at its default, the boot-up frame
 * out. At start; the NMT resets do the same (reset communication: 0x1000..0x1FFF only). */
int canopen_node_boot(canopen_node_t *n, int64_t now_us, struct canfd_frame *out);
/* A received frame (NMT, SYNC, SDO request, RPDO). *events: CANOPEN_EV_* bits. */
int canopen_node_on_frame(canopen_node_t *n, const struct canfd_frame *f, int64_t now_us,
                          struct canfd_frame out[CANOPEN_NODE_MAX_OUT], unsigned *events);
/* At a SYNC: the newest RPDO received since the previous SYNC into its mapped objects.
 * true when there was one. */
bool canopen_node_apply_rpdo(canopen_node_t *n);
/* At a SYNC, after the application updated its inputs: the TPDO when operational,
 * valid and this is its n-th SYNC. */
int canopen_node_tpdo(canopen_node_t *n, struct canfd_frame *out);
/* The heartbeat when due; *next_us (may be NULL) is when to call again (INT64_MAX: never). */
int canopen_node_poll(canopen_node_t *n, int64_t now_us, struct canfd_frame *out, int64_t *next_us);
/* Raises (active) or clears an error: EMCY code, register bits (0x1001; bit 0 generic
 * is added while any error is active). An EMCY when an error becomes active, an error
 * reset EMCY (code 0x0000, the register that remains) when one clears; none in STOPPED.
 * At most CANOPEN_ERRORS_MAX at once (more are counted, not sent). */
int canopen_node_error(canopen_node_t *n, uint16_t code, uint8_t register_bits, bool active,
                       struct canfd_frame *out);
bool canopen_node_error_active(const canopen_node_t *n, uint16_t code);

/* The application's side of the dictionary, unchecked: 0 ok, -1 when there is no such object. */
int canopen_node_get(const canopen_node_t *n, uint16_t index, uint8_t sub, uint32_t *raw);
int canopen_node_set(canopen_node_t *n, uint16_t index, uint8_t sub, uint32_t raw);

canopen_nmt_state_t canopen_node_state(const canopen_node_t *n);
const canopen_node_stats_t *canopen_node_stats(const canopen_node_t *n);

#endif
