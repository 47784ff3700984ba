/* emulator: the amplifier and sensor boards in software, speaking the DBC protocol:
 * the pea_plant core (plant_sim/plant.h) behind SETPOINT frames in and SAMPLE,
 * AMP_STATUS and HEARTBEAT frames out. board_emulator (emulator_main.c) paces it with
 * its own clock, as a sensor board's ADC would: one emulator_tick per sample period.
 *
 * Per tick k >= 1 the plant integrates [k-1, k] with the amplifier input held at the
 * newest setpoint received (Enable 0: the amplifier's minimum output), then the sample
 * of t = k T is framed; tick 0 frames the initial state. A setpoint older than
 * setpoint_timeout_s sets the amplifier's "setpoint timeout" fault bit (the voltage is
 * held: being safe is the bridge's job, and the bit lets tests see the bridge stop).
 * That is a board that trusts its bus master. With watchdog_timeout_s > 0 the
 * emulated amplifier has its own watchdog, as a real board's firmware should: no
 * setpoint for that long -> it ramps its input to amplifier_min_V at
 * watchdog_ramp_V_per_s and stays there (Faults bit 4, Enable ignored) until it sees
 * a SETPOINT with Enable 0, i.e. until a bus master restarted disarmed.
 *
 * Frames: struct canfd_frame in dual use (CANFD_FDF marks FD; can.fd selects which
 * the emulator speaks).
 *
 * Allocation only in emulator_create. Return codes: frame counts, or negative. */
#ifndef PEA_EMULATOR_H
#define PEA_EMULATOR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <linux/can.h>

#include "can_protocol.h"
#include "plant.h"

enum { EMULATOR_MAX_FRAMES = 4, EMULATOR_E_PLANT = -3 };

typedef struct {
    can_protocol_config_t can;
    plant_config_t plant;          /* sample_period_s must be 1 / can.rate_Hz[SAMPLE] */
    double setpoint_timeout_s;
    double watchdog_timeout_s;     /* 0: no board watchdog (the voltage is held) */
    double watchdog_ramp_V_per_s;  /* the board watchdog's ramp to amplifier_min_V */
} emulator_config_t;

typedef struct {
    int64_t ticks;
    int64_t setpoints;             /* SETPOINT frames received */
    int64_t setpoint_gaps;         /* missing Counter values */
    int64_t late_ticks;            /* ticks the caller flagged late */
    double input_V;                /* amplifier input applied over the last sample */
    bool enabled;
    int64_t watchdog_trips;        /* board watchdog: times it took the output to safe */
    bool watchdog_tripped;         /* now: ramping or at safe, waiting for Enable 0 */
} emulator_stats_t;

typedef struct emulator emulator_t;

/* NULL on failure (can_protocol_config_check's or the plant's reason, a timeout or
 * sample period out of range, no memory), with a one-line reason in why (may be NULL). */
emulator_t *emulator_create(const emulator_config_t *cfg, char *why, size_t why_bytes);
void emulator_destroy(emulator_t *e);

/* A received frame; only SETPOINT frames matter. */
void emulator_on_frame(emulator_t *e, const struct canfd_frame *f, int64_t now_us);
/* One sample period. late: the caller missed this tick's deadline (Status bit 2).
 * Fills out[] and returns how many frames to send, or EMULATOR_E_PLANT. */
int emulator_tick(emulator_t *e, int64_t now_us, bool late, struct canfd_frame out[EMULATOR_MAX_FRAMES]);

const emulator_stats_t *emulator_stats(const emulator_t *e);
const plant_state_t *emulator_plant_state(const emulator_t *e);

#endif
