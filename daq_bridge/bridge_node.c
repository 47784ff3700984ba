#include "bridge_node.h"

#include <math.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <pea/pea_bridge_status_t.h>
#include <pea/pea_command_t.h>
#include <pea/pea_param_t.h>
#include <pea/pea_sensor_t.h>

#include "bridge.h"
#include "can_socket.h"
#include "pea_cli.h"
#include "pea_guard.h"
#include "pea_registry.h"
#include "pea_wire.h"

/* Frames handled per wake-up before LCM and the tick get their turn (a flood cannot
 * starve commands); the rest wait in the socket buffer. */
enum { RX_DRAIN_MAX = 256 };

typedef struct {
    pea_node_t *node;
    bridge_t *bridge;
    can_socket_t *can;
    pea_auth_t *auth;             /* NULL: no key, unsigned messages accepted */
    const char *arm_refusal;      /* non-NULL: arming is refused, for this reason */
    int64_t run_nonce;            /* this run's: published with every sample, commands answer with it */
    pea_guard_t command_guard, param_guard; /* MAC, run and second-commander checks (pea_guard.h) */
    int rx_buffer_asked_bytes, rx_buffer_granted_bytes;
    pea_registry_t *registry;     /* its parameters: the supervisor's limits tunable (tighten-only armed) */
} app_t;

/* Safer is lower for all four: the limits only tighten while armed. */
static const pea_tunable_t bridge_tunables[] = {
    {"supervisor", "min_V", PEA_TUNE_TIGHTEN_MIN, "clamps the next command; while armed only raised"},
    {"supervisor", "max_V", PEA_TUNE_TIGHTEN_MAX, "clamps the next command; while armed only lowered"},
    {"supervisor", "slew_V_per_s", PEA_TUNE_TIGHTEN_MAX, "limits the next setpoint step; while armed only lowered"},
    {"supervisor", "ramp_V_per_s", PEA_TUNE_TIGHTEN_MAX, "the ramp to safe_V; while armed only lowered"},
    {"supervisor", "safe_V", PEA_TUNE_FIXED, "where every trip ramps to: a change mid-run would move the safe state"},
};

static int apply_param(void *ctx, const pea_ini_key_t *key, double value, char *why, size_t why_bytes)
{
    app_t *app = ctx;
    return bridge_set_supervisor(app->bridge, key->key, value, why, why_bytes);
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
    msg->run_nonce = app->run_nonce;
    PEA_AUTH_PUBLISH(app->node, app->auth, PEA_CH_SENSOR, pea_sensor_t, msg, msg->utime);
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
    if (pea_command_t_decode(rbuf->data, 0, (int)rbuf->data_size, &cmd) < 0) {
        pea_node_count_malformed(app->node); /* published in its heartbeats */
        return;
    }
    const bool ok = pea_guard_check(&app->command_guard, channel, rbuf->data, (int)rbuf->data_size,
                                    cmd.sample_index) == PEA_GUARD_ACCEPT;
    if (pea_guard_second_sender(&app->command_guard)) {
        /* Two commanders: neither is obeyed; safe voltage, and no arming until a restart. */
        if (!app->arm_refusal) {
            app->arm_refusal = "two senders of PEA_COMMAND were seen (second_sender event): restart the bridge "
                               "after stopping one";
            bridge_arm(app->bridge, false);
        }
        return;
    }
    if (ok && cmd.n_voltages != 1) {
        pea_node_count_malformed(app->node); /* another rig's command: not this bridge's one channel */
        return;
    }
    if (ok)
        bridge_on_command(app->bridge, cmd.voltage_V[0], cmd.enable != 0);
}

static void on_param(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    app_t *app = user;
    pea_param_t p;
    /* Strings: decoded only after pea_wire has checked their lengths. */
    if (PEA_WIRE_DECODE(pea_param_t, rbuf->data, (int)rbuf->data_size, &p) < 0) {
        pea_node_count_malformed(app->node);
        return;
    }
    const bool mine = !pea_registry_list_request(app->registry, &p) && !p.is_ack &&
                      strcmp(p.target_node, pea_node_name(app->node)) == 0;
    const bool accepted =
        mine && pea_guard_check(&app->param_guard, channel, rbuf->data, (int)rbuf->data_size, -1) == PEA_GUARD_ACCEPT;
    if (accepted && strcmp(p.name, "arm") != 0)
        pea_registry_apply(app->registry, app->node, &p, bridge_supervisor(app->bridge)->state != SUP_DISARMED,
                           apply_param, app, -1);
    else if (accepted) {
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
    const pea_guard_stats_t *c = &app->command_guard.stats, *p = &app->param_guard.stats;
    st.auth_unsigned = c->unsigned_rejected + p->unsigned_rejected;
    st.auth_bad_mac = c->bad_mac + p->bad_mac;
    st.auth_replayed = c->replayed + c->wrong_run + p->replayed;
    return PEA_NODE_PUBLISH(app->node, PEA_CH_BRIDGE_STATUS, pea_bridge_status_t, &st, pea_wall_us());
}

static int run(const node_config_t *cfg, app_t *app, volatile sig_atomic_t *stop_requested)
{
    pea_subscription_t *cmd_sub = pea_node_subscribe(app->node, PEA_CH_COMMAND, on_command, app);
    pea_subscription_t *param_sub = pea_node_subscribe(app->node, PEA_CH_PARAM, on_param, app);
    if (!cmd_sub || !param_sub || pea_node_track_peers(app->node) != 0)
        return -1;
    pea_node_set_state(app->node, PEA_STATE_RUNNING);
    pea_node_heartbeat(app->node, PEA_STATE_RUNNING);
    pea_node_event(app->node, app->rx_buffer_granted_bytes < app->rx_buffer_asked_bytes ? PEA_SEV_WARNING
                                                                                        : PEA_SEV_INFO,
                   "bridge_start", -1,
                   "on %s (%s): bus load %.1f %% (limit %.0f %%), setpoints %g Hz, disarmed; CAN receive "
                   "buffer %d bytes granted for %d asked%s",
                   cfg->interface, can_protocol_uses_fd(&cfg->bridge.can) ? "CAN FD" : "classic CAN",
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
    const bool canopen = cfg->bridge.canopen.enabled;
    if (canopen)
        bridge_canopen_nmt(app->bridge, true);
    /* CANopen at a stop: the AO is driven to the safe voltage (the supervisor's ramp,
     * RPDO and SYNC every period) before the nodes leave operational. */
    bool stopping = false, stop_begun = false;
    int64_t stop_ticks_left = 0;   /* the ramp's ticks and a margin: a bound that a slow host cannot shorten */
    const supervisor_config_t *sup = &cfg->bridge.supervisor;
    /* One clock read per wake-up: frames first (drained in batches, bridge_drain), then
     * LCM, then the tick and the status when due. Nothing here waits but the poll. */
    for (;;) {
        if (*stop_requested && !stopping) {
            if (!canopen || stop_begun)
                break;
            stopping = stop_begun = true;
            bridge_arm(app->bridge, false);
            const double from_V = fabs(bridge_supervisor(app->bridge)->setpoint_V - sup->safe_V);
            stop_ticks_left = (int64_t)ceil(from_V / (sup->ramp_V_per_s * 1e-6 * (double)period_us)) + 10;
        }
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
            const supervisor_status_t *ss = bridge_supervisor(app->bridge);
            if (stopping && ((ss->state != SUP_RAMPING && fabs(ss->setpoint_V - sup->safe_V) < 1e-9) ||
                             --stop_ticks_left <= 0))
                stopping = false;   /* this tick's RPDO and SYNC applied the safe voltage */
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
            pea_registry_tick(app->registry, app->node, app->auth);
            next_heartbeat_check_us = now_us + heartbeat_period_us / 20;
        }
    }
    if (canopen)
        bridge_canopen_nmt(app->bridge, false);
    publish_status(app);
    pea_node_heartbeat(app->node, PEA_STATE_STOPPING);
    pea_node_unsubscribe(app->node, cmd_sub);
    pea_node_unsubscribe(app->node, param_sub);
    return rc;
}

int bridge_node_run(const node_config_t *cfg, const pea_node_config_t *node_cfg, pea_auth_t *auth, bool insecure,
                    int rx_buffer_bytes, volatile sig_atomic_t *stop_requested)
{
    app_t app = {.auth = auth, .run_nonce = pea_guard_new_run_nonce()};
    bridge_config_t bcfg = cfg->bridge;
    char why[512];
    int rc = 3;
    const can_protocol_config_t *pc = &cfg->bridge.can;
    const canopen_config_t *co = &cfg->bridge.canopen;
    uint32_t rx_ids[CAN_MSG_COUNT + 2 * CANOPEN_ROLES];
    int n_ids = 0;
    for (int k = CAN_MSG_SAMPLE; k < CAN_MSG_COUNT; k++)   /* what the boards send */
        if (pc->msg[k].present)
            rx_ids[n_ids++] = can_protocol_wire_id(pc, (can_msg_kind_t)k);
    for (int r = 0; co->enabled && r < CANOPEN_ROLES; r++)  /* heartbeats and EMCY */
        if (r == 0 || co->node[1] != co->node[0]) {
            rx_ids[n_ids++] = 0x700u + (uint32_t)co->node[r];
            rx_ids[n_ids++] = 0x080u + (uint32_t)co->node[r];
        }
    app.can = can_socket_open(cfg->interface, rx_ids, n_ids, false, can_protocol_uses_fd(pc), why, sizeof why);
    if (!app.can) {
        fprintf(stderr, "daq_bridge: cannot open CAN: %s (set it up: daq_bridge/README.md)\n", why);
        goto done;
    }
    app.rx_buffer_asked_bytes = rx_buffer_bytes;
    if (can_socket_set_rx_buffer(app.can, app.rx_buffer_asked_bytes, &app.rx_buffer_granted_bytes) != 0) {
        fprintf(stderr, "daq_bridge: setting the CAN receive buffer: %s\n", strerror(can_socket_errno(app.can)));
        goto done;
    }
    if (!(app.node = pea_cli_create_node("daq_bridge", node_cfg)))
        goto done;
    pea_node_set_auth(app.node, app.auth);
    /* Commands answer a sample this bridge stamped with its own clock and nonce; params
     * carry the sender's wall clock (pea_auth_max_age_us: 2 s). */
    const int64_t max_age_us = app.auth ? pea_auth_max_age_us(app.auth) : 0;
    pea_guard_init(&app.command_guard, &(pea_guard_config_t){
        .node = app.node, .auth = app.auth, .what = "command", .reject_code = "command_rejected",
        .max_age_us = max_age_us, .run_nonce = &app.run_nonce, .single_sender = true});
    pea_guard_init(&app.param_guard, &(pea_guard_config_t){
        .node = app.node, .auth = app.auth, .what = "param request", .reject_code = "command_rejected",
        .max_age_us = max_age_us});
    char refusal[200];
    if (!auth && !insecure && interface_is_hardware(cfg->interface)) {
        snprintf(refusal, sizeof refusal, "%s is real hardware and there is no key: start daq_bridge with "
                 "--key-file FILE (tools/keygen.sh), or --insecure to accept unsigned commands", cfg->interface);
        app.arm_refusal = refusal;
        bcfg.supervisor.auto_arm = false;
        fprintf(stderr, "daq_bridge: arming refused: %s\n", refusal);
    }
    const bridge_io_t io = {.ctx = &app, .now_us = io_now_us, .send = io_send, .recv_batch = io_recv_batch};
    const bridge_output_t out = {.ctx = &app, .sensor = out_sensor, .event = out_event};
    app.bridge = bridge_create(&bcfg, &io, &out, why, sizeof why);
    if (!app.bridge) {
        fprintf(stderr, "daq_bridge: bridge_create failed: %s\n", why);
        goto done;
    }
    size_t n_keys = 0;
    const pea_ini_key_t *keys = node_config_keys(&n_keys);
    const pea_registry_block_t block = {keys, n_keys, cfg, sizeof *cfg};
    if (!(app.registry = pea_registry_create(
              &(pea_registry_config_t){.node = pea_node_name(app.node), .blocks = &block, .n_blocks = 1,
                                       .tunables = bridge_tunables,
                                       .n_tunables = sizeof bridge_tunables / sizeof bridge_tunables[0]},
              why, sizeof why))) {
        fprintf(stderr, "daq_bridge: %s\n", why);
        goto done;
    }
    if (co->enabled)
        pea_node_event(app.node, PEA_SEV_INFO, "canopen_configured", -1, "%s", cfg->canopen_summary);
    if (!app.auth)
        pea_node_event(app.node, PEA_SEV_WARNING, "commands_unsigned", -1,
                       "no key: PEA_COMMAND and PEA_PARAM are accepted unsigned from anyone on the network%s",
                       app.arm_refusal ? "; arming refused (real hardware)" : "");
    rc = run(cfg, &app, stop_requested) < 0 ? 3 : pea_guard_second_sender(&app.command_guard) ? 4
         : bridge_failed_run(app.bridge) ? 5 : 0;
    if (rc == 4)
        fprintf(stderr, "daq_bridge: the run failed: two senders of PEA_COMMAND (the second_sender event); "
                        "the amplifier was sent to safe and arming refused\n");
    if (rc == 5)
        fprintf(stderr, "daq_bridge: the run failed: %s (%lld CANopen faults; the amplifier was sent to safe)\n",
                bridge_failed_run(app.bridge), (long long)bridge_canopen_status(app.bridge)->faults);
done:
    pea_registry_destroy(app.registry);
    bridge_destroy(app.bridge);
    pea_node_destroy(app.node);
    can_socket_close(app.can);
    pea_auth_destroy(app.auth);
    return rc;
}
