/* daq_bridge: LCM <-> SocketCAN, through the safety supervisor. Options and wiring;
 * the logic is bridge.c, the socket can_socket.c. */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include <pea/pea_bridge_status_t.h>
#include <pea/pea_command_t.h>
#include <pea/pea_param_t.h>
#include <pea/pea_sensor_t.h>

#include "bridge.h"
#include "can_socket.h"
#include "node_config.h"
#include "pea_auth.h"
#include "pea_cli.h"
#include "pea_parse.h"
#include "pea_wire.h"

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
    "  --config FILE          INI file (sections can, supervisor, bridge); repeatable;\n"
    "                         [can] fd = true: CAN FD frames at data_bitrate_bps\n"
    "  --interface IF         CAN interface (default: [can] interface, can0)\n"
    "  --print-dbc            write the DBC of the configuration to stdout and exit\n"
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
    "max_bus_load), 3 CAN or LCM failure.\n";

enum { OPT_CONFIG = PEA_OPT_FIRST_FREE, OPT_INTERFACE, OPT_PRINT_DBC, OPT_CHECK_CONFIG, OPT_KEY_FILE,
       OPT_INSECURE, OPT_CAN_RX_BUFFER };

/* Frames handled per wake-up before LCM and the tick get their turn (a flood cannot
 * starve commands); the rest wait in the socket buffer. */
enum { RX_DRAIN_MAX = 256, CAN_RX_BUFFER_DEFAULT_BYTES = 8 << 20 };

typedef struct {
    pea_node_t *node;
    bridge_t *bridge;
    can_socket_t *can;
    pea_auth_t *auth;             /* NULL: no key, unsigned messages accepted */
    const char *arm_refusal;      /* non-NULL: arming is refused, for this reason */
    int64_t rejected_reported;    /* rejections already told in an event */
    int64_t last_reject_event_us; /* monotonic; such events at most once a second */
    int rx_buffer_asked_bytes, rx_buffer_granted_bytes;
} app_t;

static int64_t auth_rejected(const pea_auth_stats_t *st)
{
    return st->too_short + st->unsigned_rejected + st->bad_mac + st->replayed + st->too_many_senders;
}

/* MAC and replay check of a command or param on its raw bytes (pea_auth.h).
 * Rejections are counted by pea_auth (published in the status) and told by an
 * event at most once a second; a sender's new signing session by an event. */
static bool authentic(app_t *app, const lcm_recv_buf_t *rbuf, const char *channel, int32_t source_id)
{
    if (!app->auth)
        return true;
    const int rc = pea_auth_check(app->auth, channel, rbuf->data, (int)rbuf->data_size, pea_wall_us());
    pea_auth_stats_t st;
    pea_auth_stats(app->auth, &st);
    if (rc == PEA_AUTH_NEW_EPOCH)
        pea_node_event(app->node, PEA_SEV_INFO, "sender_session", -1,
                       "%s: sender %d began a signing session (a start or a restart)", channel, (int)source_id);
    if (rc >= 0)
        return true;
    const int64_t now_us = pea_monotonic_us();
    if (auth_rejected(&st) > app->rejected_reported && now_us - app->last_reject_event_us >= 1000000) {
        pea_node_event(app->node, PEA_SEV_WARNING, "command_rejected", -1,
                       "%s rejected (%s); so far %lld unsigned, %lld bad MAC, %lld replayed, %lld short",
                       channel, pea_auth_result_name(rc), (long long)st.unsigned_rejected, (long long)st.bad_mac,
                       (long long)st.replayed, (long long)st.too_short);
        app->rejected_reported = auth_rejected(&st);
        app->last_reject_event_us = now_us;
    }
    return false;
}

/* A CAN interface backed by a device (/sys/class/net/IF/device) is real hardware;
 * vcan, vxcan and slcan-less virtual ones have none. */
static bool interface_is_hardware(const char *ifname)
{
    char path[128];
    struct stat st;
    snprintf(path, sizeof path, "/sys/class/net/%s/device", ifname);
    return stat(path, &st) == 0;
}

static int64_t io_now_us(void *ctx) { (void)ctx; return pea_monotonic_us(); }

static int io_send(void *ctx, const struct canfd_frame *f)
{
    app_t *app = ctx;
    const int rc = can_socket_send(app->can, f);
    return rc == CAN_SOCKET_TX_FULL ? BRIDGE_TX_FULL : rc < 0 ? BRIDGE_E_IO : BRIDGE_OK;
}

static int io_recv_batch(void *ctx, struct canfd_frame *f, int64_t *rx_utime_us, int max, uint32_t *dropped_total)
{
    app_t *app = ctx;
    const int n = can_socket_recv_batch(app->can, f, rx_utime_us, max, dropped_total);
    return n < 0 ? BRIDGE_E_IO : n;
}

static void out_sensor(void *ctx, pea_sensor_t *msg)
{
    app_t *app = ctx;
    PEA_NODE_PUBLISH(app->node, PEA_CH_SENSOR, pea_sensor_t, msg, msg->utime);
}

static void out_event(void *ctx, int severity, const char *code, int64_t sample_index, const char *text)
{
    app_t *app = ctx;
    pea_node_event(app->node, (int8_t)severity, code, sample_index, "%s", text);
}

static void on_command(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    app_t *app = user;
    pea_command_t cmd; /* fixed-size type: decoding does not allocate */
    if (pea_command_t_decode(rbuf->data, 0, (int)rbuf->data_size, &cmd) < 0)
        return;
    if (!authentic(app, rbuf, channel, cmd.source_id))
        return;
    bridge_on_command(app->bridge, cmd.voltage_V, cmd.enable != 0);
}

static void on_param(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    app_t *app = user;
    pea_param_t p;
    /* Strings: decoded only after pea_wire has checked their lengths. */
    if (PEA_WIRE_DECODE(pea_param_t, rbuf->data, (int)rbuf->data_size, &p) < 0)
        return;
    if (!p.is_ack && strcmp(p.target_node, pea_node_name(app->node)) == 0 && strcmp(p.name, "arm") == 0 &&
        authentic(app, rbuf, channel, p.source_id)) {
        const bool arm = p.value > 0.5;
        int rc;
        if (arm && app->arm_refusal) {
            pea_node_event(app->node, PEA_SEV_WARNING, "arm_refused", -1, "arm refused: %s", app->arm_refusal);
            rc = BRIDGE_E_CONFIG;
        } else {
            rc = bridge_arm(app->bridge, arm);
        }
        pea_param_t ack = {.target_node = p.target_node, .name = p.name, .value = p.value,
                           .request_id = p.request_id, .is_ack = 1, .result = rc < 0 ? rc : 0};
        PEA_NODE_PUBLISH(app->node, PEA_CH_PARAM, pea_param_t, &ack, pea_wall_us());
    }
    pea_param_t_decode_cleanup(&p);
}

static int publish_status(app_t *app)
{
    pea_bridge_status_t st;
    memset(&st, 0, sizeof st);
    bridge_status(app->bridge, &st);
    st.auth_required = app->auth != NULL;
    if (app->auth) {
        pea_auth_stats_t as;
        pea_auth_stats(app->auth, &as);
        st.auth_unsigned = as.unsigned_rejected;
        st.auth_bad_mac = as.bad_mac + as.too_short;
        st.auth_replayed = as.replayed;
    }
    return PEA_NODE_PUBLISH(app->node, PEA_CH_BRIDGE_STATUS, pea_bridge_status_t, &st, pea_wall_us());
}

static int run(const node_config_t *cfg, app_t *app)
{
    lcm_subscription_t *cmd_sub = pea_node_subscribe(app->node, PEA_CH_COMMAND, on_command, app);
    lcm_subscription_t *param_sub = pea_node_subscribe(app->node, PEA_CH_PARAM, on_param, app);
    if (!cmd_sub || !param_sub || pea_node_track_peers(app->node) != 0)
        return -1;
    pea_node_set_state(app->node, PEA_STATE_RUNNING);
    pea_node_heartbeat(app->node, PEA_STATE_RUNNING);
    pea_node_event(app->node, app->rx_buffer_granted_bytes < app->rx_buffer_asked_bytes ? PEA_SEV_WARNING
                                                                                        : PEA_SEV_INFO,
                   "bridge_start", -1,
                   "on %s (%s): bus load %.1f %% (limit %.0f %%), setpoints %g Hz, disarmed; CAN receive "
                   "buffer %d bytes granted for %d asked%s",
                   cfg->interface, cfg->bridge.can.fd ? "CAN FD" : "classic CAN",
                   100.0 * can_protocol_bus_load(&cfg->bridge.can),
                   100.0 * cfg->bridge.can.max_bus_load, cfg->bridge.can.rate_Hz[CAN_MSG_SETPOINT],
                   app->rx_buffer_granted_bytes, app->rx_buffer_asked_bytes,
                   app->rx_buffer_granted_bytes < app->rx_buffer_asked_bytes
                       ? " (capped: run as root or raise net.core.rmem_max)" : "");
    const int64_t period_us = llround(1e6 / cfg->bridge.can.rate_Hz[CAN_MSG_SETPOINT]);
    const int64_t status_period_us = llround(1e6 / cfg->status_rate_Hz);
    const int64_t heartbeat_period_us = 1000000;
    int64_t now_us = pea_monotonic_us();
    int64_t next_tick_us = now_us + period_us;
    int64_t next_status_us = now_us;
    int64_t next_heartbeat_check_us = now_us;
    int8_t last_can_state = -1, last_safety = -1;
    int rc = 0;
    /* One clock read per wake-up: frames first (drained in batches, bridge_drain), then
     * LCM, then the tick and the status when due. Nothing here waits but the poll. */
    while (!stop_requested) {
        struct pollfd pfd[2] = {{.fd = can_socket_fd(app->can), .events = POLLIN},
                                {.fd = pea_node_fileno(app->node), .events = POLLIN}};
        /* a ppoll; with --busy-poll-us, zero-timeout ones first */
        const int n = pea_node_poll(app->node, pfd, 2, next_tick_us - now_us);
        if (n < 0) {
            rc = -1;
            break;
        }
        now_us = pea_monotonic_us();
        if (n > 0 && (pfd[0].revents & POLLIN) && bridge_drain(app->bridge, RX_DRAIN_MAX, now_us) < 0) {
            fprintf(stderr, "daq_bridge: CAN receive failed: %s\n", strerror(can_socket_errno(app->can)));
            rc = -1;
            break;
        }
        int got = 0;
        for (int i = 0; n > 0 && (pfd[1].revents & POLLIN) && i < RX_DRAIN_MAX; i++) /* what is queued */
            if ((got = pea_node_handle_timeout(app->node, 0)) <= 0)
                break;
        if (got < 0) {
            rc = -1;
            break;
        }
        if (now_us >= next_tick_us) {
            bridge_tick(app->bridge);
            next_tick_us += period_us;
            if (now_us - next_tick_us > 10 * period_us)
                next_tick_us = now_us + period_us; /* stalled: re-anchor rather than burst */
        }
        pea_bridge_status_t st;
        bridge_status(app->bridge, &st);
        if (now_us >= next_status_us || st.can_state != last_can_state || st.safety_state != last_safety) {
            publish_status(app);
            last_can_state = st.can_state;
            last_safety = st.safety_state;
            next_status_us = now_us + status_period_us;
        }
        if (now_us >= next_heartbeat_check_us) {   /* it reads the clock itself: not every wake-up */
            pea_node_heartbeat_tick(app->node, heartbeat_period_us);
            next_heartbeat_check_us = now_us + heartbeat_period_us / 20;
        }
    }
    publish_status(app);
    pea_node_heartbeat(app->node, PEA_STATE_STOPPING);
    pea_node_unsubscribe(app->node, cmd_sub);
    pea_node_unsubscribe(app->node, param_sub);
    return rc;
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, OPT_CONFIG},
        {"interface", required_argument, NULL, OPT_INTERFACE},
        {"print-dbc", no_argument, NULL, OPT_PRINT_DBC},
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
    bool print_dbc = false, check_only = false;
    char why[768];
    int opt, common;
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        if ((common = pea_cli_common(opt, optarg, &node_cfg)) != 0) {
            if (common < 0)
                return 2;
            continue;
        }
        switch (opt) {
        case OPT_CONFIG:
            if (node_config_load(optarg, &cfg, why, sizeof why) != 0) {
                fprintf(stderr, "daq_bridge: %s\n", why);
                return 2;
            }
            break;
        case OPT_INTERFACE:
            interface = optarg;
            break;
        case OPT_PRINT_DBC:
            print_dbc = true;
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
    if (node_config_resolve(&cfg, why, sizeof why) != 0) {
        fprintf(stderr, "daq_bridge: invalid configuration: %s\n", why);
        return 2;
    }
    if (print_dbc)
        return can_protocol_write_dbc(&cfg.bridge.can, stdout) == 0 ? 0 : 3;
    if (check_only) {
        if (cfg.bridge.can.fd)
            printf("daq_bridge: configuration ok: CAN FD, bus load %.1f %% of %.0f/%.0f bit/s (limit %.0f %%)\n",
                   100.0 * can_protocol_bus_load(&cfg.bridge.can), cfg.bridge.can.bitrate_bps,
                   cfg.bridge.can.data_bitrate_bps, 100.0 * cfg.bridge.can.max_bus_load);
        else
            printf("daq_bridge: configuration ok: bus load %.1f %% of %.0f bit/s (limit %.0f %%)\n",
                   100.0 * can_protocol_bus_load(&cfg.bridge.can), cfg.bridge.can.bitrate_bps,
                   100.0 * cfg.bridge.can.max_bus_load);
        return 0;
    }

    app_t app = {.last_reject_event_us = INT64_MIN / 2};
    int rc = 3, err = 0;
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
    if (key_file && !(app.auth = pea_cli_auth_from_key_file("daq_bridge", key_file, 2000000)))
        return 2;
    const can_protocol_config_t *pc = &cfg.bridge.can;
    const uint32_t rx_ids[] = {pc->id[CAN_MSG_SAMPLE], pc->id[CAN_MSG_AMP_STATUS],
                               pc->id[CAN_MSG_AMP_HEARTBEAT], pc->id[CAN_MSG_SENSOR_HEARTBEAT]};
    app.can = can_socket_open(cfg.interface, rx_ids, 4, pc->extended_ids, pc->fd, why, sizeof why);
    if (!app.can) {
        fprintf(stderr, "daq_bridge: cannot open CAN: %s (set it up: daq_bridge/README.md)\n", why);
        goto done;
    }
    app.rx_buffer_asked_bytes = (int)rx_buffer_bytes;
    if (can_socket_set_rx_buffer(app.can, app.rx_buffer_asked_bytes, &app.rx_buffer_granted_bytes) != 0) {
        fprintf(stderr, "daq_bridge: setting the CAN receive buffer: %s\n", strerror(can_socket_errno(app.can)));
        goto done;
    }
    if (!(app.node = pea_cli_create_node("daq_bridge", &node_cfg)))
        goto done;
    char refusal[200];
    if (!app.auth && !insecure && interface_is_hardware(cfg.interface)) {
        snprintf(refusal, sizeof refusal, "%s is real hardware and there is no key: start daq_bridge with "
                 "--key-file FILE (tools/keygen.sh), or --insecure to accept unsigned commands", cfg.interface);
        app.arm_refusal = refusal;
        cfg.bridge.supervisor.auto_arm = false;
        fprintf(stderr, "daq_bridge: arming refused: %s\n", refusal);
    }
    const bridge_io_t io = {.ctx = &app, .now_us = io_now_us, .send = io_send, .recv_batch = io_recv_batch};
    const bridge_output_t out = {.ctx = &app, .sensor = out_sensor, .event = out_event};
    app.bridge = bridge_create(&cfg.bridge, &io, &out, &err);
    if (!app.bridge) {
        fprintf(stderr, "daq_bridge: bridge_create failed (%d)\n", err);
        goto done;
    }
    pea_cli_on_stop_signals(on_signal);
    if (!app.auth)
        pea_node_event(app.node, PEA_SEV_WARNING, "commands_unsigned", -1,
                       "no key: PEA_COMMAND and PEA_PARAM are accepted unsigned from anyone on the network%s",
                       app.arm_refusal ? "; arming refused (real hardware)" : "");
    rc = run(&cfg, &app) < 0 ? 3 : 0;
done:
    bridge_destroy(app.bridge);
    pea_node_destroy(app.node);
    can_socket_close(app.can);
    pea_auth_destroy(app.auth);
    return rc;
}
