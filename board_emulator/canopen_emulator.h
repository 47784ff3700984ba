/* canopen_emulator: the plant (pea_plant core, plant_sim/plant.h) behind one or two
 * emulated CiA 401 modules (canopen.h): the AO node's 0x6411:ao_channel drives the
 * amplifier, the AI node's 0x6401:ai_channel carries the sensor's position; one node
 * does both when ao_node == ai_node. Unwired channels of a second node read 0 and go
 * nowhere, as on a real module; its PDOs run as configured (a master may invalidate them).
 *
 * The SYNC is the sample clock (board_emulator/README.md): on each SYNC
 *   1. the AO node's newest RPDO since the previous SYNC is applied (canopen_node_apply_rpdo),
 *      raw counts -> volts: u_V = (raw - setpoint_offset) / setpoint_gain;
 *   2. the plant integrates one sample period with that input held;
 *   3. the position goes into 0x6401: raw = (measured_m - sample_offset_m) / sample_gain_m,
 *      rounded, saturated to INT16 (counted), and each operational node sends its TPDO.
 * No SYNC, no sample: nothing integrates between SYNCs, whatever the wall clock does.
 *
 * Faults, each an EMCY of the AO node (and an error reset EMCY when it clears):
 *   0x8250 RPDO timeout: the board watchdog. Operational, after a first RPDO, no RPDO
 *          for watchdog_timeout_s (wall time, checked in poll): with 0x6443 error mode 1
 *          the input ramps to the amplifier's minimum at watchdog_ramp_V_per_s and stays
 *          there (mode 0 holds it), RPDOs ignored, until an NMT start or reset of the node.
 *   0x3300 output voltage: a setpoint beyond the amplifier's input range (its output
 *          limits over its gain); clamped to the range; clears with the next one in range.
 *   inject_emcy_code: injected after inject_emcy_after_syncs SYNCs, for masters' tests;
 *          clears after inject_emcy_for_syncs more SYNCs (0: at an NMT reset).
 *
 * Allocation only in canopen_emulator_create. Functions that produce frames return how
 * many (<= CANOPEN_EMULATOR_MAX_OUT), or CANOPEN_EMULATOR_E_PLANT when the solver failed. */
#ifndef PEA_CANOPEN_EMULATOR_H
#define PEA_CANOPEN_EMULATOR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <linux/can.h>

#include "canopen.h"
#include "plant.h"

enum { CANOPEN_EMULATOR_MAX_OUT = 8, CANOPEN_EMULATOR_E_PLANT = -3 };

/* EMCY codes (CiA 301 table 21) and the 0x1001 bits they set. */
enum { CANOPEN_EMCY_RPDO_TIMEOUT = 0x8250, CANOPEN_EMCY_OUTPUT_VOLTAGE = 0x3300,
       CANOPEN_REG_VOLTAGE = 0x04, CANOPEN_REG_COMMUNICATION = 0x10, CANOPEN_REG_MANUFACTURER = 0x80 };

typedef struct {
    plant_config_t plant;            /* sample_period_s = the SYNC period */
    int ao_node, ai_node;            /* 1..127 */
    int ao_channel, ai_channel;      /* sub-indices of 0x6411 / 0x6401 */
    double setpoint_gain, setpoint_offset;  /* AO raw = volts * gain + offset */
    double sample_gain_m, sample_offset_m;  /* position_m = AI raw * gain + offset */
    uint32_t sync_cob_id;            /* 0x1005 of both nodes at boot; 0: the EDS's */
    double watchdog_timeout_s;       /* 0: no board watchdog */
    double watchdog_ramp_V_per_s;
    int64_t inject_emcy_after_syncs; /* 0: no injection */
    uint16_t inject_emcy_code;
    int64_t inject_emcy_for_syncs;
} canopen_emulator_config_t;

typedef struct {
    int64_t samples;                 /* SYNCs that integrated the plant */
    int64_t setpoints;               /* RPDOs applied at a SYNC */
    int64_t out_of_range;            /* setpoints clamped into the amplifier's range */
    int64_t saturated_samples;       /* positions beyond INT16 */
    int64_t watchdog_trips;
    bool watchdog_tripped;
    double input_V;                  /* amplifier input over the last sample */
    int n_nodes;                     /* 1: one module has both channels */
    canopen_node_stats_t node[2];    /* [0] AO node, [1] AI node (when n_nodes is 2) */
} canopen_emulator_stats_t;

typedef struct canopen_emulator canopen_emulator_t;

/* NULL on failure (an invalid configuration, a channel the module does not have, the
 * plant's reason, no memory), with a one-line reason in why (may be NULL). */
canopen_emulator_t *canopen_emulator_create(const canopen_emulator_config_t *cfg, char *why, size_t why_bytes);
void canopen_emulator_destroy(canopen_emulator_t *e);

/* Power on: each node boots (its boot-up frame). */
int canopen_emulator_start(canopen_emulator_t *e, int64_t now_us, struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT]);
/* A received frame. */
int canopen_emulator_on_frame(canopen_emulator_t *e, const struct canfd_frame *f, int64_t now_us,
                              struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT]);
/* Heartbeats and the board watchdog; *next_us: when to call again. */
int canopen_emulator_poll(canopen_emulator_t *e, int64_t now_us, struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT],
                          int64_t *next_us);

const canopen_emulator_stats_t *canopen_emulator_stats(const canopen_emulator_t *e);
const plant_state_t *canopen_emulator_plant_state(const canopen_emulator_t *e);

#endif
