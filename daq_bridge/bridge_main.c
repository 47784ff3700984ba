/* daq_bridge: LCM <-> SocketCAN, through the safety supervisor. Options and
 * configuration; the node is bridge_node.c, the logic bridge.c, the socket can_socket.c. */
#include <signal.h>
#include <stdio.h>
#include <string.h>

#include "bridge_node.h"
#include "node_config.h"
#include "pea_cli.h"
#include "pea_parse.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) { (void)sig; stop_requested = 1; }

static const char usage[] =
    "Usage: daq_bridge [OPTIONS]\n"
    "Bridges the control loop to CAN boards: PEA_COMMAND -> safety supervisor -> SETPOINT\n"
    "frames; SAMPLE frames -> PEA_SENSOR; amplifier status, error frames and counters ->\n"
    "PEA_BRIDGE_STATUS. The frame layout is config/can/pea.dbc; see daq_bridge/README.md.\n"
    "\n"
    "Arming: the bridge starts disarmed (Enable 0, safe voltage). Publish PEA_PARAM with\n"
    "target_node \"daq_bridge\", name \"arm\", value 1 (0 disarms); it answers with an\n"
    "acknowledgement (is_ack, result 0 armed, negative refused) and a PEA_EVENT. After a\n"
    "watchdog trip or a fault it stays disarmed until armed again ([supervisor] auto_arm\n"
    "arms once at start).\n"
    "\n"
    "Authentication: with a key (--key-file, or [bridge] key_file) PEA_COMMAND and the\n"
    "arm/disarm PEA_PARAM are accepted only when signed with it (keyed MAC over the\n"
    "message and its channel) and newer than the last from their sender (auth_epoch,\n"
    "seq); unsigned, altered and replayed ones are dropped and counted in\n"
    "PEA_BRIDGE_STATUS (auth_unsigned, auth_bad_mac, auth_replayed). Without a key the\n"
    "bridge refuses to arm an interface backed by a device (real hardware; virtual\n"
    "ones such as vcan are allowed, with a warning) unless --insecure is given.\n"
    "\n"
    "  --config FILE          INI file (sections can, supervisor, bridge, dbc, canopen);\n"
    "                         repeatable;\n"
    "                         [can] fd = true: CAN FD frames at data_bitrate_bps;\n"
    "                         [dbc] file = BOARD.dbc maps the setpoint, sample and the\n"
    "                         optional signals to any DBC's MESSAGE.SIGNAL names\n"
    "                         (README: \"My board has a DBC\"); [canopen]: the bridge\n"
    "                         is the CANopen master of CiA 401 modules (\"My board is\n"
    "                         CANopen\")\n"
    "  --interface IF         CAN interface (default: [can] interface, can0)\n"
    "  --print-dbc            write the DBC of the configuration to stdout and exit\n"
    "                         (the built-in layout; a [dbc] mapping's DBC is the board's)\n"
    "  --dbc-table FILE       the [dbc] mapping resolved beforehand (daq_bridge/dbc_map.py\n"
    "                         --config ... > FILE), for a host without the project's Python\n"
    "  --print-config         print the resolved frame table (IDs, lengths, rates, each\n"
    "                         signal's bits, byte order, sign, scale, offset, range and\n"
    "                         the INI line that mapped it) and the bus load, and exit\n"
    "  --check-config         print the bus load of the configuration and exit\n"
    "  --key-file FILE        command key (mode 0600; tools/keygen.sh writes one)\n"
    "  --insecure             no key: accept unsigned commands, even on real hardware\n"
    "  --can-rx-buffer-bytes N  CAN socket receive buffer to ask for (default 8 MiB: a\n"
    "                         burst waits there instead of being dropped; SO_RCVBUFFORCE\n"
    "                         as root, else capped by net.core.rmem_max); the granted\n"
    "                         size is in the bridge_start event\n"
    PEA_CLI_COMMON_HELP
    "  -h, --help             this text\n"
    "\n"
    "Exit status: 0 stopped by a signal, 2 bad usage or config (e.g. bus load above\n"
    "max_bus_load, a CANopen set-up refused), 3 CAN or LCM failure, 4 the run failed: two senders of PEA_COMMAND\n"
    "were heard (safe, arming refused from then on), 5 the run failed: a CANopen\n"
    "node was lost, left operational or sent an EMCY (safe).\n";

enum { CAN_RX_BUFFER_DEFAULT_BYTES = 8 << 20 };

enum { OPT_CONFIG = PEA_OPT_FIRST_FREE, OPT_INTERFACE, OPT_PRINT_DBC, OPT_PRINT_CONFIG, OPT_DBC_TABLE, OPT_CHECK_CONFIG, OPT_KEY_FILE,
       OPT_INSECURE, OPT_CAN_RX_BUFFER };

static int load_config(const char *path, void *cfg)
{
    char why[768];
    if (node_config_load(path, cfg, why, sizeof why) != 0) {
        fprintf(stderr, "daq_bridge: %s\n", why);
        return 2;
    }
    return 0;
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, OPT_CONFIG},
        {"interface", required_argument, NULL, OPT_INTERFACE},
        {"print-dbc", no_argument, NULL, OPT_PRINT_DBC},
        {"print-config", no_argument, NULL, OPT_PRINT_CONFIG},
        {"dbc-table", required_argument, NULL, OPT_DBC_TABLE},
        {"check-config", no_argument, NULL, OPT_CHECK_CONFIG},
        {"key-file", required_argument, NULL, OPT_KEY_FILE},
        {"insecure", no_argument, NULL, OPT_INSECURE},
        {"can-rx-buffer-bytes", required_argument, NULL, OPT_CAN_RX_BUFFER},
        {"help", no_argument, NULL, 'h'},
        PEA_CLI_COMMON_OPTIONS,
        {NULL, 0, NULL, 0},
    };
    node_config_t cfg;
    node_config_default(&cfg);
    pea_node_config_t node_cfg;
    pea_node_config_default(&node_cfg);
    node_cfg.node_name = "daq_bridge";
    node_cfg.source_id = PEA_SOURCE_BRIDGE;
    const char *interface = NULL, *key_file = NULL;
    bool insecure = false;
    int64_t rx_buffer_bytes = CAN_RX_BUFFER_DEFAULT_BYTES;
    bool print_dbc = false, print_config = false, check_only = false;
    char why[768];
    int opt, common;
    pea_cli_sources_t sources = {0};
    if (pea_cli_configs(argc, argv, "h", options, OPT_CONFIG, load_config, &cfg, &sources) != 0)
        return 2;
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        if ((common = pea_cli_common(opt, optarg, &node_cfg)) != 0) {
            if (common < 0)
                return 2;
            continue;
        }
        switch (opt) {
        case OPT_CONFIG:
            break; /* read first (pea_cli_configs): the command line wins */
        case OPT_INTERFACE:
            interface = optarg;
            break;
        case OPT_PRINT_DBC:
            print_dbc = true;
            break;
        case OPT_PRINT_CONFIG:
            print_config = true;
            break;
        case OPT_DBC_TABLE:
            snprintf(cfg.dbc_table, sizeof cfg.dbc_table, "%s", optarg);
            break;
        case OPT_CHECK_CONFIG:
            check_only = true;
            break;
        case OPT_KEY_FILE:
            key_file = optarg;
            break;
        case OPT_INSECURE:
            insecure = true;
            break;
        case OPT_CAN_RX_BUFFER:
            if (pea_parse_int64(optarg, &rx_buffer_bytes) != 0 || rx_buffer_bytes < 1024 ||
                rx_buffer_bytes > (1L << 30)) {
                fprintf(stderr, "daq_bridge: --can-rx-buffer-bytes: want 1024 .. 2^30 bytes, got '%s'\n", optarg);
                return 2;
            }
            break;
        default:
            return pea_cli_usage(opt, usage, NULL);
        }
    }
    if (pea_cli_no_arguments("daq_bridge", argc, argv, usage, NULL) != 0)
        return 2;
    if (interface) {
        if (strlen(interface) >= sizeof cfg.interface) {
            fprintf(stderr, "daq_bridge: --interface: name too long\n");
            return 2;
        }
        snprintf(cfg.interface, sizeof cfg.interface, "%s", interface);
    }
    cfg.canopen_bus = !print_dbc && !print_config && !check_only;   /* running: configure the nodes */
    if (node_config_resolve(&cfg, why, sizeof why) != 0) {
        pea_cli_config_error("daq_bridge", "invalid configuration", why, &sources);
        return 2;
    }
    if (print_dbc && cfg.bridge.can.mapped) {
        fprintf(stderr, "daq_bridge: --print-dbc: the frames are mapped to %s ([dbc] file); that is their DBC\n",
                cfg.dbc[0]);
        return 2;
    }
    if (print_dbc)
        return can_protocol_write_dbc(&cfg.bridge.can, stdout) == 0 ? 0 : 3;
    if (print_config) {
        can_protocol_print_layout(&cfg.bridge.can, cfg.bridge.canopen.enabled ? "CANopen CiA 401 PDOs of [canopen]"
                                                                                : NULL, stdout);
        if (cfg.bridge.canopen.enabled)
            canopen_print(&cfg.bridge.canopen, &cfg.bridge.can, stdout);
        return 0;
    }
    if (check_only) {
        if (can_protocol_uses_fd(&cfg.bridge.can))
            printf("daq_bridge: configuration ok: CAN FD, bus load %.1f %% of %.0f/%.0f bit/s (limit %.0f %%)\n",
                   100.0 * can_protocol_bus_load(&cfg.bridge.can), cfg.bridge.can.bitrate_bps,
                   cfg.bridge.can.data_bitrate_bps, 100.0 * cfg.bridge.can.max_bus_load);
        else
            printf("daq_bridge: configuration ok: bus load %.1f %% of %.0f bit/s (limit %.0f %%)\n",
                   100.0 * can_protocol_bus_load(&cfg.bridge.can), cfg.bridge.can.bitrate_bps,
                   100.0 * cfg.bridge.can.max_bus_load);
        return 0;
    }

    pea_auth_t *auth = NULL;
    if (!key_file && cfg.key_file[0])
        key_file = cfg.key_file;
    insecure = insecure || cfg.insecure;
    if (key_file && insecure) {
        fprintf(stderr, "daq_bridge: a key file and --insecure exclude each other\n");
        return 2;
    }
    /* Commands carry the bridge's own receive time of the sample they answer, params
     * the sender's wall clock (hosts NTP-synced): older than 2 s is a replayed
     * recording (pea_auth.h, Freshness). */
    if (key_file && !(auth = pea_cli_auth_from_key_file("daq_bridge", key_file, 2000000)))
        return 2;
    pea_cli_on_stop_signals(on_signal);
    return bridge_node_run(&cfg, &node_cfg, auth, insecure, (int)rx_buffer_bytes, &stop_requested);
}
