#include "node_config.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "canopen_master.h"
#include "dbc_map.h"
#include "pea_ini.h"

void node_config_default(node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    bridge_config_default(&cfg->bridge);
    snprintf(cfg->interface, sizeof cfg->interface, "can0");
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        snprintf(cfg->id_text[k], sizeof cfg->id_text[k], "0x%X", cfg->bridge.can.id[k]);
    cfg->heartbeat_rate_Hz = cfg->bridge.can.rate_Hz[CAN_MSG_AMP_HEARTBEAT];
    cfg->status_rate_Hz = 10.0;
    snprintf(cfg->canopen_sync_id, sizeof cfg->canopen_sync_id, "0x%X", cfg->bridge.canopen.sync_id);
}

#define CAN_KEY(name, type, field) PEA_INI_KEY("can", name, type, node_config_t, field)
#define CAN_RATE(name, field) \
    PEA_INI_RANGE_KEY("can", name, PEA_INI_DOUBLE, node_config_t, field, PEA_RATE_MIN_HZ, PEA_RATE_MAX_HZ)
#define SUP_KEY(name, type, field) PEA_INI_KEY("supervisor", name, type, node_config_t, bridge.supervisor.field)
static const pea_ini_key_t keys[] = {
    CAN_KEY("interface", PEA_INI_STRING, interface),
    CAN_KEY("bitrate_bps", PEA_INI_DOUBLE, bridge.can.bitrate_bps),
    CAN_KEY("max_bus_load", PEA_INI_DOUBLE, bridge.can.max_bus_load),
    CAN_KEY("fd", PEA_INI_BOOL, bridge.can.fd),
    CAN_KEY("data_bitrate_bps", PEA_INI_DOUBLE, bridge.can.data_bitrate_bps),
    CAN_KEY("extended_ids", PEA_INI_BOOL, bridge.can.extended_ids),
    CAN_KEY("setpoint_id", PEA_INI_STRING, id_text[CAN_MSG_SETPOINT]),
    CAN_KEY("sample_id", PEA_INI_STRING, id_text[CAN_MSG_SAMPLE]),
    CAN_KEY("amplifier_status_id", PEA_INI_STRING, id_text[CAN_MSG_AMP_STATUS]),
    CAN_KEY("amplifier_heartbeat_id", PEA_INI_STRING, id_text[CAN_MSG_AMP_HEARTBEAT]),
    CAN_KEY("sensor_heartbeat_id", PEA_INI_STRING, id_text[CAN_MSG_SENSOR_HEARTBEAT]),
    CAN_KEY("voltage_scale_V", PEA_INI_DOUBLE, bridge.can.voltage_scale_V),
    CAN_KEY("displacement_scale_m", PEA_INI_DOUBLE, bridge.can.displacement_scale_m),
    CAN_RATE("setpoint_rate_Hz", bridge.can.rate_Hz[CAN_MSG_SETPOINT]),
    CAN_RATE("sample_rate_Hz", bridge.can.rate_Hz[CAN_MSG_SAMPLE]),
    CAN_RATE("amplifier_status_rate_Hz", bridge.can.rate_Hz[CAN_MSG_AMP_STATUS]),
    CAN_RATE("heartbeat_rate_Hz", heartbeat_rate_Hz),
    SUP_KEY("min_V", PEA_INI_DOUBLE, min_V),
    SUP_KEY("max_V", PEA_INI_DOUBLE, max_V),
    SUP_KEY("safe_V", PEA_INI_DOUBLE, safe_V),
    SUP_KEY("slew_V_per_s", PEA_INI_DOUBLE, slew_V_per_s),
    SUP_KEY("ramp_V_per_s", PEA_INI_DOUBLE, ramp_V_per_s),
    SUP_KEY("command_timeout_periods", PEA_INI_INT, command_timeout_periods),
    SUP_KEY("sensor_timeout_periods", PEA_INI_INT, sensor_timeout_periods),
    SUP_KEY("auto_arm", PEA_INI_BOOL, auto_arm),
    PEA_INI_RANGE_KEY("bridge", "status_rate_Hz", PEA_INI_DOUBLE, node_config_t, status_rate_Hz,
                      1.0 / PEA_STATUS_PERIOD_MAX_S, 1.0 / PEA_STATUS_PERIOD_MIN_S),
    PEA_INI_RANGE_KEY("bridge", "board_timeout_s", PEA_INI_DOUBLE, node_config_t, bridge.board_timeout_s,
                      PEA_TIMEOUT_MIN_S, PEA_TIMEOUT_MAX_S),
    PEA_INI_KEY("bridge", "key_file", PEA_INI_STRING, node_config_t, key_file),
    PEA_INI_KEY("bridge", "insecure", PEA_INI_BOOL, node_config_t, insecure),
#define DBC_KEY(i, name) PEA_INI_KEY("dbc", name, PEA_INI_STRING, node_config_t, dbc[i])
    DBC_KEY(0, "file"), DBC_KEY(1, "setpoint"), DBC_KEY(2, "setpoint_gain"), DBC_KEY(3, "setpoint_offset"),
    DBC_KEY(4, "setpoint_counter"), DBC_KEY(5, "enable"), DBC_KEY(6, "sample"), DBC_KEY(7, "sample_gain_m"),
    DBC_KEY(8, "sample_offset_m"), DBC_KEY(9, "counter"), DBC_KEY(10, "status"), DBC_KEY(11, "amplifier_output"),
    DBC_KEY(12, "amplifier_counter"), DBC_KEY(13, "amplifier_faults"), DBC_KEY(14, "amplifier_heartbeat"),
    DBC_KEY(15, "amplifier_heartbeat_state"), DBC_KEY(16, "amplifier_heartbeat_uptime"),
    DBC_KEY(17, "sensor_heartbeat"), DBC_KEY(18, "sensor_heartbeat_state"), DBC_KEY(19, "sensor_heartbeat_uptime"),
#define CO_KEY(name, type, field) PEA_INI_KEY("canopen", name, type, node_config_t, field)
    CO_KEY("ao_node", PEA_INI_INT, bridge.canopen.node[CANOPEN_ROLE_AO]),
    CO_KEY("ai_node", PEA_INI_INT, bridge.canopen.node[CANOPEN_ROLE_AI]),
    CO_KEY("ao_channel", PEA_INI_INT, bridge.canopen.channel[CANOPEN_ROLE_AO]),
    CO_KEY("ai_channel", PEA_INI_INT, bridge.canopen.channel[CANOPEN_ROLE_AI]),
    CO_KEY("ao_eds", PEA_INI_STRING, canopen_eds[0]), CO_KEY("ai_eds", PEA_INI_STRING, canopen_eds[1]),
    CO_KEY("setpoint_gain", PEA_INI_DOUBLE, canopen_gain[0]), CO_KEY("setpoint_offset", PEA_INI_DOUBLE, canopen_gain[1]),
    CO_KEY("sample_gain_m", PEA_INI_DOUBLE, canopen_gain[2]), CO_KEY("sample_offset_m", PEA_INI_DOUBLE, canopen_gain[3]),
    CO_KEY("heartbeat_producer_ms", PEA_INI_INT, bridge.canopen.heartbeat_producer_ms),
    CO_KEY("heartbeat_timeout_ms", PEA_INI_INT, bridge.canopen.heartbeat_timeout_ms),
    CO_KEY("sync_id", PEA_INI_STRING, canopen_sync_id),
    /* canopen_setup.py's SDO response timeout (1000 ms; the vcan tests widen it for a TCG VM). */
    PEA_INI_RANGE_KEY("canopen", "sdo_timeout_ms", PEA_INI_INT, node_config_t, canopen_sdo_timeout_ms, 1, 600000),
};

const pea_ini_key_t *node_config_keys(size_t *n_keys)
{
    *n_keys = sizeof keys / sizeof keys[0];
    return keys;
}

int node_config_load(const char *path, node_config_t *cfg, char *why, size_t why_bytes)
{
    if (cfg->n_files >= NODE_CONFIG_FILES_MAX || strlen(path) >= NODE_CONFIG_PATH_MAX)
        return snprintf(why, why_bytes, "%s: at most %d configuration files of paths below %d bytes", path,
                        NODE_CONFIG_FILES_MAX, NODE_CONFIG_PATH_MAX), -1;
    if (pea_ini_load(path, keys, sizeof keys / sizeof keys[0], cfg, why, why_bytes) != 0)
        return -1;
    snprintf(cfg->files[cfg->n_files++], NODE_CONFIG_PATH_MAX, "%s", path);
    return 0;
}

int node_config_check_layout(const node_config_t *cfg, char *why, size_t why_bytes)
{
    const char *co = NULL, *dbc = NULL;
    const char *co_key = "ao_node";
    for (int i = 0; i < cfg->n_files; i++) {
        const char *f = cfg->files[i];
        if (!co && (pea_ini_line_of(f, "canopen", "ao_node") > 0 || pea_ini_line_of(f, "canopen", "ai_node") > 0)) {
            co = f;
            co_key = pea_ini_line_of(f, "canopen", "ao_node") > 0 ? "ao_node" : "ai_node";
        }
        if (!dbc && pea_ini_line_of(f, "dbc", "file") > 0)
            dbc = f;
    }
    if (!co || !dbc)
        return 0;
    return snprintf(why, why_bytes, "%s:%d: [canopen] and [dbc] (%s:%d) exclude each other: a board speaks one or "
                    "the other (a CANopen module's frames come from its EDS)", co, pea_ini_line_of(co, "canopen", co_key),
                    dbc, pea_ini_line_of(dbc, "dbc", "file")), -1;
}

int node_config_resolve(node_config_t *cfg, char *why, size_t why_bytes)
{
    if (node_config_check_layout(cfg, why, why_bytes) != 0)
        return -1;
    static const char *const key_of[CAN_MSG_COUNT] = {
        [CAN_MSG_SETPOINT] = "setpoint_id", [CAN_MSG_SAMPLE] = "sample_id",
        [CAN_MSG_AMP_STATUS] = "amplifier_status_id", [CAN_MSG_AMP_HEARTBEAT] = "amplifier_heartbeat_id",
        [CAN_MSG_SENSOR_HEARTBEAT] = "sensor_heartbeat_id"};
    for (int k = 1; k < CAN_MSG_COUNT; k++) {
        char *end = NULL;
        errno = 0;
        const unsigned long v = strtoul(cfg->id_text[k], &end, 0);
        if (errno != 0 || end == cfg->id_text[k] || *end != '\0' || v > CAN_EFF_MASK)
            return snprintf(why, why_bytes, "[can] %s: expected a CAN ID like 0x100, got '%s'", key_of[k],
                            cfg->id_text[k]), -1;
        cfg->bridge.can.id[k] = (uint32_t)v;
    }
    cfg->bridge.can.rate_Hz[CAN_MSG_AMP_HEARTBEAT] = cfg->heartbeat_rate_Hz;
    cfg->bridge.can.rate_Hz[CAN_MSG_SENSOR_HEARTBEAT] = cfg->heartbeat_rate_Hz;
    canopen_config_t *co = &cfg->bridge.canopen;
    co->enabled = co->node[CANOPEN_ROLE_AO] != 0 || co->node[CANOPEN_ROLE_AI] != 0;
    if (co->enabled) {
        char *end = NULL;
        errno = 0;
        const unsigned long sync = strtoul(cfg->canopen_sync_id, &end, 0);
        if (errno != 0 || end == cfg->canopen_sync_id || *end != '\0' || sync > CAN_SFF_MASK)
            return snprintf(why, why_bytes, "[canopen] sync_id: expected an 11-bit COB-ID like 0x80, got '%s'",
                            cfg->canopen_sync_id), -1;
        co->sync_id = (uint32_t)sync;
        if (canopen_config_check(co, why, why_bytes) != 0)
            return -1;
        /* The SYNC is the sample clock: one TPDO answers each, one RPDO per period. */
        const double *rate_Hz = cfg->bridge.can.rate_Hz;
        if (fabs(rate_Hz[CAN_MSG_SAMPLE] - rate_Hz[CAN_MSG_SETPOINT]) > 1e-9 * rate_Hz[CAN_MSG_SETPOINT])
            return snprintf(why, why_bytes, "[canopen]: the SYNC is the sample clock: [can] sample_rate_Hz (%g) "
                            "must equal setpoint_rate_Hz (%g), the SYNC rate", cfg->bridge.can.rate_Hz[CAN_MSG_SAMPLE],
                            cfg->bridge.can.rate_Hz[CAN_MSG_SETPOINT]), -1;
        const char *files[NODE_CONFIG_FILES_MAX];
        for (int i = 0; i < cfg->n_files; i++)
            files[i] = cfg->files[i];
        /* The EDS files, and the nodes by SDO when the bridge is about to run (before
         * its socket opens: the SDO traffic is the set-up's own). */
        char refusal[768];
        if (canopen_master_configure(files, cfg->n_files, cfg->canopen_bus ? cfg->interface : NULL, &cfg->bridge.can,
                                     cfg->canopen_summary, sizeof cfg->canopen_summary, refusal,
                                     sizeof refusal) != 0)
            return snprintf(why, why_bytes, "%s%s", cfg->canopen_bus ? "CANopen set-up refused: " : "", refusal), -1;
        canopen_add_bus_load(co, &cfg->bridge.can);
        canopen_budget_t b;
        canopen_budget(co, &cfg->bridge.can, &b);
        if (b.bus_load > cfg->bridge.can.max_bus_load)
            return snprintf(why, why_bytes, "[canopen] the SYNC loop at %g Hz loads the bus %.1f %% (per period SYNC "
                            "%d + TPDO %d + RPDO %d worst-case bits, heartbeats %.0f bit/s), above max_bus_load "
                            "%.0f %%: at %.0f bit/s it runs at most %.0f Hz; lower [can] setpoint_rate_Hz and "
                            "sample_rate_Hz or raise the bit rate", b.loop_Hz, 100.0 * b.bus_load, b.sync_bits,
                            b.tpdo_bits, b.rpdo_bits, b.heartbeat_bits_per_s, 100.0 * cfg->bridge.can.max_bus_load,
                            cfg->bridge.can.bitrate_bps, b.max_loop_Hz), -1;
    } else if (cfg->dbc[0][0]) {
        const char *files[NODE_CONFIG_FILES_MAX];
        for (int i = 0; i < cfg->n_files; i++)
            files[i] = cfg->files[i];
        double cycle_ms[CAN_MSG_COUNT];
        if (cfg->dbc_table[0] ? dbc_map_load(cfg->dbc_table, &cfg->bridge.can, cycle_ms, why, why_bytes) != 0
                              : dbc_map_resolve(files, cfg->n_files, &cfg->bridge.can, cycle_ms, why, why_bytes) != 0)
            return -1;
        /* The boards' own messages come at the rate their firmware has (the DBC's cycle
         * time); the loop's two at the configured rates. */
        for (int k = CAN_MSG_AMP_STATUS; k < CAN_MSG_COUNT; k++)
            if (cycle_ms[k] > 0.0)
                cfg->bridge.can.rate_Hz[k] = 1000.0 / cycle_ms[k];
    } else {
        can_protocol_builtin_layout(&cfg->bridge.can);
    }
    if (cfg->interface[0] == '\0')
        return snprintf(why, why_bytes, "[can] interface is empty"), -1;
    if (!(cfg->status_rate_Hz > 0.0))
        return snprintf(why, why_bytes, "[bridge] status_rate_Hz must be > 0"), -1;
    return bridge_config_check(&cfg->bridge, why, why_bytes) == 0 ? 0 : -1;
}
