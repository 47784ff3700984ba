/* dbc_map: a [dbc] section's mapping (any DBC's MESSAGE.SIGNAL names for the setpoint,
 * the sample and the optional counters, status and heartbeats) into the frame table
 * of can_protocol_config_t (msg[], mapped = true).
 *
 * Where the DBC is parsed: by daq_bridge/dbc_map.py with cantools, run once at start
 * (before any socket is open), whose resolved table this loads. A DBC is a large
 * grammar that cantools, a well-kept library, already reads; doing it at start in a
 * child keeps the C side to the arithmetic of the hot path (can_protocol.c packs and
 * unpacks from the table, allocation-free), and leaves no generated file to go stale.
 * The bridge host needs the project's Python (tools/setup.sh) only when a [dbc]
 * section is used; PEA_PYTHON overrides the interpreter found at build time. */
#ifndef PEA_DBC_MAP_H
#define PEA_DBC_MAP_H

#include <stddef.h>

#include "can_protocol.h"

/* Runs the resolver on the INI files (in the order given) and loads its table.
 * cycle_ms[k]: the DBC's cycle time of message k (0: none given). 0 ok; -1 with the
 * resolver's refusal (INI file:line, the DBC's names) in why. */
int dbc_map_resolve(const char *const *configs, int n_configs, can_protocol_config_t *cfg,
                    double cycle_ms[CAN_MSG_COUNT], char *why, size_t why_bytes);

/* Runs a resolver (script_argv: the script and its arguments, NULL-terminated; the
 * interpreter is PEA_PYTHON or the project's) and loads the table it prints; its
 * comment lines ('#') go to comments (may be NULL), joined by "; ". daq_bridge's
 * CANopen set-up (canopen_master.h) prints its table through this too. 0; -1 with
 * the resolver's refusal (its last line) in why. */
int dbc_map_run(const char *const *script_argv, can_protocol_config_t *cfg, double cycle_ms[CAN_MSG_COUNT],
                char *comments, size_t comments_bytes, char *why, size_t why_bytes);

/* Loads a table resolved beforehand, written by `dbc_map.py --config ... > FILE`
 * (daq_bridge and board_emulator --dbc-table FILE: a host without Python). 0; -1. */
int dbc_map_load(const char *path, can_protocol_config_t *cfg, double cycle_ms[CAN_MSG_COUNT], char *why,
                 size_t why_bytes);

/* Loads the resolver's output (dbc_map.py's docstring gives the format; lines that
 * start with '#' are comments). 0 ok; -1. */
int dbc_map_parse(const char *text, can_protocol_config_t *cfg, double cycle_ms[CAN_MSG_COUNT], char *why,
                  size_t why_bytes);

#endif
