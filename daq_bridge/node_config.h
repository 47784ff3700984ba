/* node_config: daq_bridge's INI files (config/can/bridge.ini):
 *   [can]        interface, bit rate, bus-load limit, CAN FD (fd, data_bitrate_bps), IDs,
 *                scales, rates (board_emulator reads this section too)
 *   [supervisor] limits, slew, ramp, watchdogs, auto_arm
 *   [bridge]     status_rate_Hz, board_timeout_s, key_file, insecure
 *   [dbc]        file (a DBC, relative to the INI) and the MESSAGE.SIGNAL names that
 *                carry the setpoint, the sample and the optional counters, status and
 *                heartbeats, with gains and offsets (dbc_map.h, daq_bridge/README.md);
 *                without it, the built-in layout of the [can] IDs and scales (pea.dbc)
 *   [canopen]    CiA 401 modules: node ids, EDS files, channels, gains, heartbeat
 *                times, SYNC id (canopen_master.h; the frames come from the EDS
 *                through daq_bridge/canopen_setup.py; excludes [dbc])
 * ([emulator] is board_emulator's own, board_emulator/emulator_main.c.)
 * Keys not in a file keep their value, so files apply in order. IDs are written in
 * hex or decimal ("0x100", "256"). */
#ifndef PEA_DAQ_NODE_CONFIG_H
#define PEA_DAQ_NODE_CONFIG_H

#include <stdbool.h>
#include <stddef.h>

#include "bridge.h"
#include "pea_ini.h"

#define NODE_CONFIG_IFNAME_MAX 16
#define NODE_CONFIG_PATH_MAX 512
#define NODE_CONFIG_FILES_MAX 16
#define NODE_CONFIG_DBC_KEYS 20

typedef struct {
    bridge_config_t bridge;
    char interface[NODE_CONFIG_IFNAME_MAX];
    char id_text[CAN_MSG_COUNT][24];    /* as written in the file; parsed by node_config_resolve */
    double heartbeat_rate_Hz;           /* both boards */
    double status_rate_Hz;              /* PEA_BRIDGE_STATUS publish rate */
    char key_file[NODE_CONFIG_PATH_MAX]; /* PEA_COMMAND/PEA_PARAM key (common/pea_auth.h); "" none */
    bool insecure;                      /* no key: still allow arming real hardware */
    /* [dbc]: the keys as written (dbc_map.py reads them again, with their lines);
     * [0] is file: non-empty means the frames are a DBC mapping. */
    char dbc[NODE_CONFIG_DBC_KEYS][NODE_CONFIG_PATH_MAX];
    char files[NODE_CONFIG_FILES_MAX][NODE_CONFIG_PATH_MAX]; /* the files loaded, in order */
    int n_files;
    /* A [dbc] table resolved beforehand (dbc_map.py's output, --dbc-table): loaded
     * instead of running the resolver, for a host without the project's Python. */
    char dbc_table[NODE_CONFIG_PATH_MAX];
    /* [canopen] keys canopen_setup.py reads again (their values are only checked here). */
    char canopen_eds[2][NODE_CONFIG_PATH_MAX];
    double canopen_gain[4];
    char canopen_sync_id[24];
    int canopen_sdo_timeout_ms;
    /* Set before node_config_resolve when the bridge is going to run: the resolve then
     * configures the nodes over the interface (SDO, read back) in the same single run
     * of canopen_setup.py, and keeps its '# configured' lines here. */
    bool canopen_bus;
    char canopen_summary[1024];
} node_config_t;

void node_config_default(node_config_t *cfg);
/* The key table over node_config_t (the parameter registry lists it). */
const pea_ini_key_t *node_config_keys(size_t *n_keys);
/* 0 ok; -1 with "file:line: why". */
int node_config_load(const char *path, node_config_t *cfg, char *why, size_t why_bytes);
/* [canopen] and [dbc] in the files loaded: -1 with "FILE:LINE: [canopen] and [dbc]
 * (FILE:LINE) exclude each other: ..." in why; 0 when at most one is there. The first
 * check of node_config_resolve; board_emulator calls it alone. */
int node_config_check_layout(const node_config_t *cfg, char *why, size_t why_bytes);
/* Parses the IDs and copies the rates into cfg->bridge, builds the frame table (the
 * built-in layout, or the [dbc] mapping: its amplifier status and heartbeats at the
 * DBC's cycle times where it gives them, or the [canopen] PDOs from the EDS files, no
 * bus yet), then checks everything (bridge_config_check: IDs, signals, value ranges,
 * bus load with CANopen's SYNCs and heartbeats, supervisor). 0 ok; -1 with why. */
int node_config_resolve(node_config_t *cfg, char *why, size_t why_bytes);

#endif
