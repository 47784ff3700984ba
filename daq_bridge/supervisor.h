/* supervisor: the safety layer between the controller's commands and the amplifier
 * (docs/architecture.md, Safety). Pure logic: time comes in as now_us arguments
 * (monotonic microseconds), so tests run it in simulated time.
 *
 * States (bridge_status_t.safety_state):
 *   DISARMED (0)  output = safe_V, Enable 0. Commands are checked and counted, not applied.
 *   ARMED    (1)  output follows the command, clamped to [min_V, max_V] and slew-limited
 *                 to slew_V_per_s; a command with enable = false steers to safe_V.
 *   RAMPING  (2)  watchdog: no valid command for command_timeout_periods, or no sensor
 *                 sample for sensor_timeout_periods, or a disarm request. The output
 *                 moves to safe_V at ramp_V_per_s (a piezo stack is a capacitive load:
 *                 the amplifier current is C dV/dt), then DISARMED.
 *   FAULT    (3)  a non-finite command, or supervisor_fault() (e.g. CAN bus-off). The
 *                 output ramps to safe_V as in RAMPING and stays there.
 *
 * Arming handshake: supervisor_arm(true) moves DISARMED or FAULT to ARMED only when the
 * output is at safe_V, a valid command arrived within the command timeout and a sensor
 * sample within the sensor timeout. Otherwise it refuses with a reason. After any trip
 * the supervisor stays disarmed until the next explicit arm; auto_arm arms once, at
 * start, when the same conditions first hold.
 *
 * Every transition calls on_event (code, text). The slew and ramp steps use
 * dt = min(now - last update, period_s), so a late or bursty caller never makes a
 * step larger than one period's worth.
 *
 * Allocation only in supervisor_create; the other functions do not allocate, print
 * or block. Return codes: 0 ok, positive informational, negative supervisor_error_t. */
#ifndef PEA_SUPERVISOR_H
#define PEA_SUPERVISOR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum { SUP_DISARMED = 0, SUP_ARMED = 1, SUP_RAMPING = 2, SUP_FAULT = 3 } supervisor_state_t;

typedef enum {
    SUP_OK = 0,
    SUP_LIMITED = 1,          /* informational: the command was clamped or slew-limited */
    SUP_IGNORED = 2,          /* informational: not armed, the command was not applied */
    SUP_E_CONFIG = -1,
    SUP_E_NON_FINITE = -3,    /* the command was NaN or infinite: FAULT */
    SUP_E_NO_COMMAND = -4,    /* arm refused: no valid command within the timeout */
    SUP_E_NO_SENSOR = -5,     /* arm refused: no sensor sample within the timeout */
    SUP_E_NOT_SAFE = -6,      /* arm refused: still ramping to safe_V */
} supervisor_error_t;

typedef void (*supervisor_event_fn)(void *ctx, int severity, const char *code, const char *text);

typedef struct {
    double min_V, max_V;          /* setpoint limits */
    double safe_V;                /* in [min_V, max_V] */
    double slew_V_per_s;          /* armed setpoint rate limit */
    double ramp_V_per_s;          /* rate of the ramp to safe_V (<= slew_V_per_s sensible) */
    double period_s;              /* setpoint period T (the watchdog's unit) */
    int command_timeout_periods;  /* N */
    int sensor_timeout_periods;   /* M */
    bool auto_arm;
    supervisor_event_fn on_event; /* may be NULL; severity is a PEA_SEV_* value */
    void *event_ctx;
} supervisor_config_t;

typedef struct {
    int state;                    /* supervisor_state_t */
    double setpoint_V;            /* output after the supervisor */
    bool enable;                  /* the Enable bit to send */
    int64_t limited;              /* commands clamped or slew-limited */
    int64_t ignored;              /* commands received while not armed */
    int64_t non_finite;           /* NaN/Inf commands */
    int64_t trips;                /* transitions to RAMPING or FAULT */
} supervisor_status_t;

/* Defaults: 0-150 V (seed 000's LA75, docs/papers.md), safe 0 V, slew 1.5e4 V/s (15 V per 1 ms
 * period), ramp 1500 V/s (150 V to 0 in 100 ms), T = 1 ms, N = 20, M = 20, no auto-arm.
 * The rates are design choices, not from a paper: the 1 Hz, 200 um tracking of seed
 * 000 needs about 2 pi x 1 Hz x 75 V = 470 V/s, far below either. */
void supervisor_config_default(supervisor_config_t *cfg);
int supervisor_config_check(const supervisor_config_t *cfg, char *why, size_t why_bytes);

typedef struct supervisor supervisor_t;

/* NULL on failure (supervisor_config_check's reason, or no memory), with a one-line
 * reason in why (may be NULL). */
supervisor_t *supervisor_create(const supervisor_config_t *cfg, int64_t now_us, char *why, size_t why_bytes);
void supervisor_destroy(supervisor_t *sup);

/* A command from the controller. 0 applied, SUP_LIMITED applied after limiting,
 * SUP_IGNORED not armed, SUP_E_NON_FINITE (-> FAULT). */
int supervisor_command(supervisor_t *sup, int64_t now_us, double voltage_V, bool enable);
/* A sensor sample arrived. */
void supervisor_sensor(supervisor_t *sup, int64_t now_us);
/* Call once per period: watchdogs, the ramp, auto-arm. Returns the state. */
int supervisor_tick(supervisor_t *sup, int64_t now_us);
/* Arming handshake (arm = true) or a disarm request (false). 0 done, negative: refused. */
int supervisor_arm(supervisor_t *sup, int64_t now_us, bool arm);
/* Changes min_V, max_V, slew_V_per_s or ramp_V_per_s at run time (the next command is
 * limited by them; a setpoint outside new limits moves inside at the slew rate).
 * Whether a change may loosen them is the caller's rule. 0 ok, SUP_E_CONFIG (unknown
 * name, or the result fails supervisor_config_check) with why. No allocation. */
int supervisor_set_parameter(supervisor_t *sup, const char *name, double value, char *why, size_t why_bytes);
/* An external fault (code e.g. "bus_off"): -> FAULT with an event. */
void supervisor_fault(supervisor_t *sup, const char *code, const char *text);

const supervisor_status_t *supervisor_status(const supervisor_t *sup);
const char *supervisor_state_name(int state);
const char *supervisor_error_text(int rc);

#endif
