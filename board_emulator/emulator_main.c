/* board_emulator: the amplifier and sensor boards on a CAN interface, for emulated
 * HIL (docs/architecture.md deployment 2). Options and wiring; the logic is emulator.c
 * (the DBC protocol) and canopen_emulator.c (CiA 401, when the INI has [canopen]).
 * DBC: paced by its own clock, absolute CLOCK_MONOTONIC deadlines every sample period,
 * like a sensor board's ADC, whatever the bridge and controller do.
 * CANopen: paced by the master's SYNC, as a CiA 401 module samples on SYNC. */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "can_socket.h"
#include "canopen_emulator.h"
#include "emulator.h"
#include "node_config.h"
#include "pea_cli.h"
#include "pea_ini.h"
#include "plant_config.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) { (void)sig; stop_requested = 1; }

static const char usage[] =
    "Usage: board_emulator [OPTIONS]\n"
    "Runs the plant_sim actuator core as the amplifier and sensor boards on a CAN\n"
    "interface, speaking config/can/pea.dbc: SETPOINT frames in; SAMPLE frames at\n"
    "[can] sample_rate_Hz, AMP_STATUS and HEARTBEAT frames out (CAN FD frames when\n"
    "[can] fd = true). Paced by its own clock. The amplifier's own watchdog\n"
    "([emulator] watchdog_timeout_s, 0 off): no SETPOINT for that long -> the output\n"
    "ramps to its minimum at watchdog_ramp_V_per_s and stays there until a SETPOINT\n"
    "with Enable 0 arrives (a bus master that restarted disarmed).\n"
    "With a [canopen] section: a CiA 401 module instead (config/canopen/pea_cia401.eds;\n"
    "ao_node and ai_node, one module when equal): NMT, SDO, heartbeat, EMCY; on each\n"
    "SYNC the RPDO's 0x6411 is applied, the plant integrates one [can] sample period\n"
    "and the TPDO carries 0x6401. The board watchdog: no RPDO for watchdog_timeout_s\n"
    "-> EMCY 0x8250 and the ramp, until an NMT start or reset (board_emulator/README.md).\n"
    "\n"
    "  --config FILE          INI with [can] and [emulator] (the bridge's file); repeatable\n"
    "  --plant-config FILE    plant INI (config/actuators/*.ini); repeatable. Its\n"
    "                         sample_period_s is replaced by 1 / [can] sample_rate_Hz\n"
    "  --interface IF         CAN interface (default: [can] interface)\n"
    "  --dbc-table FILE       the [dbc] mapping resolved beforehand (as daq_bridge's)\n"
    "  --duration-s S         stop after S seconds of samples (CANopen: S x rate SYNCs;\n"
    "                         default: until a signal)\n"
    "  --inject-emcy-after-syncs N  CANopen: the AO node raises EMCY --inject-emcy-code\n"
    "                         (default 0xFF00) at the N-th SYNC, for masters' tests\n"
    "  --inject-emcy-code C   its code (0x0001..0xFFFF)\n"
    "  --inject-emcy-for-syncs M  it clears (error reset EMCY) M SYNCs later\n"
    "                         (default 0: at an NMT reset)\n"
    "  -h, --help             this text\n"
    "\n"
    "Exit status: 0 stopped, 2 bad usage or config, 3 CAN or solver failure.\n";

enum { OPT_CONFIG = 0x100, OPT_PLANT_CONFIG, OPT_INTERFACE, OPT_DURATION, OPT_DBC_TABLE, OPT_EMCY_AFTER,
       OPT_EMCY_CODE, OPT_EMCY_FOR };

/* [emulator]: the emulated amplifier's behaviour (config/can/bridge.ini). */
static const pea_ini_key_t emulator_keys[] = {
    PEA_INI_RANGE_KEY("emulator", "setpoint_timeout_s", PEA_INI_DOUBLE, emulator_config_t, setpoint_timeout_s,
                      PEA_TIMEOUT_MIN_S, PEA_TIMEOUT_MAX_S),
    PEA_INI_RANGE_KEY("emulator", "watchdog_timeout_s", PEA_INI_DOUBLE, emulator_config_t, watchdog_timeout_s,
                      0.0, PEA_TIMEOUT_MAX_S),
    PEA_INI_KEY("emulator", "watchdog_ramp_V_per_s", PEA_INI_DOUBLE, emulator_config_t, watchdog_ramp_V_per_s),
};

static int64_t mono_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}


/* Sends what a step produced; 0, or 3 when the socket failed. */
static int send_all(can_socket_t *can, const struct canfd_frame *out, int n, int64_t *tx_full)
{
    for (int i = 0; i < n; i++) {
        const int s = can_socket_send(can, &out[i]);
        if (s == CAN_SOCKET_TX_FULL)
            (*tx_full)++;
        else if (s < 0) {
            fprintf(stderr, "board_emulator: send failed: %s\n", strerror(can_socket_errno(can)));
            return 3;
        }
    }
    return 0;
}

/* CANopen: frames as they come, heartbeats and the watchdog at their times, until
 * max_samples SYNCs or a signal. */
static int run_canopen(can_socket_t *can, canopen_emulator_t *emu, int64_t max_samples)
{
    struct canfd_frame out[CANOPEN_EMULATOR_MAX_OUT];
    int64_t tx_full = 0, next_us = 0;
    int rc = send_all(can, out, canopen_emulator_start(emu, mono_us(), out), &tx_full);
    const canopen_emulator_stats_t *st = canopen_emulator_stats(emu);
    while (rc == 0 && !stop_requested && st->samples < max_samples) {
        const int64_t now_us = mono_us();
        int n = canopen_emulator_poll(emu, now_us, out, &next_us);
        if ((rc = send_all(can, out, n, &tx_full)) != 0)
            break;
        const int64_t wait_us = next_us > now_us ? next_us - now_us : 0;
        const struct timespec timeout = {.tv_sec = wait_us / 1000000, .tv_nsec = (wait_us % 1000000) * 1000};
        struct pollfd pfd = {.fd = can_socket_fd(can), .events = POLLIN};
        const int p = ppoll(&pfd, 1, next_us == INT64_MAX ? NULL : &timeout, NULL);
        if (p < 0 && errno != EINTR) {
            fprintf(stderr, "board_emulator: poll failed: %s\n", strerror(errno));
            rc = 3;
            break;
        }
        struct canfd_frame f;
        int64_t rx_us;
        uint32_t dropped;
        while (rc == 0 && can_socket_recv(can, &f, &rx_us, &dropped) == CAN_SOCKET_FRAME) {
            n = canopen_emulator_on_frame(emu, &f, mono_us(), out);
            if (n < 0) {
                fprintf(stderr, "board_emulator: the plant solver failed at sample %lld\n", (long long)st->samples);
                rc = 3;
            } else {
                rc = send_all(can, out, n, &tx_full);
            }
        }
    }
    canopen_node_stats_t sum = st->node[0];   /* both nodes' frames, when two */
    if (st->n_nodes == 2) {
        const canopen_node_stats_t *ai = &st->node[1];
        sum.tpdos += ai->tpdos, sum.sdo_requests += ai->sdo_requests, sum.sdo_aborts += ai->sdo_aborts;
        sum.heartbeats += ai->heartbeats, sum.emcys += ai->emcys, sum.emcys_suppressed += ai->emcys_suppressed;
    }
    const canopen_node_stats_t *ao = &st->node[0];
    fprintf(stderr, "board_emulator: CANopen: %lld samples (SYNCs); %lld setpoints applied (%lld RPDOs, "
                    "%lld ignored, %lld overwritten before their SYNC), %lld out of range; %lld TPDOs; "
                    "%lld SDO requests (%lld aborted); %lld NMT commands; %lld heartbeats; %lld EMCY "
                    "(%lld suppressed); %lld positions saturated; %lld frames dropped (tx queue full); "
                    "board watchdog tripped %lld times%s\n",
            (long long)st->samples, (long long)st->setpoints, (long long)ao->rpdos, (long long)ao->rpdos_ignored,
            (long long)ao->rpdos_overwritten, (long long)st->out_of_range, (long long)sum.tpdos,
            (long long)sum.sdo_requests, (long long)sum.sdo_aborts, (long long)ao->nmt_commands,
            (long long)sum.heartbeats, (long long)sum.emcys, (long long)sum.emcys_suppressed,
            (long long)st->saturated_samples, (long long)tx_full, (long long)st->watchdog_trips,
            st->watchdog_tripped ? " (still tripped)" : "");
    return rc;
}

/* The CiA 401 module(s) of [canopen], as node_config.c read it for the bridge (file:
 * the INI that names the nodes). The bridge's resolver (its EDS checks) is not run:
 * the module's frames come from its own dictionary. */
static int main_canopen(const node_config_t *ncfg, const emulator_config_t *ecfg, const char *file,
                        double duration_s, double emcy_after, double emcy_code, double emcy_for)
{
    canopen_config_t co = ncfg->bridge.canopen;
    co.enabled = true;
    char why[512];
    char *end = NULL;
    const unsigned long sync_id = strtoul(ncfg->canopen_sync_id, &end, 0);
    if (end == ncfg->canopen_sync_id || *end != '\0' || sync_id < 1 || sync_id > CAN_SFF_MASK) {
        fprintf(stderr, "board_emulator: %s:%d: [canopen] sync_id: expected an 11-bit COB-ID like 0x80, got '%s'\n",
                file, pea_ini_line_of(file, "canopen", "sync_id"), ncfg->canopen_sync_id);
        return 2;
    }
    co.sync_id = (uint32_t)sync_id;
    if (canopen_config_check(&co, why, sizeof why) != 0) {
        fprintf(stderr, "board_emulator: %s: %s\n", file, why);
        return 2;
    }
    canopen_emulator_config_t cfg = {
        .plant = ecfg->plant, .ao_node = co.node[CANOPEN_ROLE_AO], .ai_node = co.node[CANOPEN_ROLE_AI],
        .ao_channel = co.channel[CANOPEN_ROLE_AO], .ai_channel = co.channel[CANOPEN_ROLE_AI],
        .setpoint_gain = ncfg->canopen_gain[0], .setpoint_offset = ncfg->canopen_gain[1],
        .sample_gain_m = ncfg->canopen_gain[2], .sample_offset_m = ncfg->canopen_gain[3], .sync_cob_id = co.sync_id,
        .watchdog_timeout_s = ecfg->watchdog_timeout_s, .watchdog_ramp_V_per_s = ecfg->watchdog_ramp_V_per_s,
        .inject_emcy_after_syncs = llround(emcy_after), .inject_emcy_code = (uint16_t)emcy_code,
        .inject_emcy_for_syncs = llround(emcy_for)};
    int rc = 3;
    canopen_emulator_t *emu = NULL;
    can_socket_t *can = can_socket_open(ncfg->interface, NULL, 0, false, false, why, sizeof why);
    if (!can) {
        fprintf(stderr, "board_emulator: cannot open CAN: %s\n", why);
        goto done;
    }
    emu = canopen_emulator_create(&cfg, why, sizeof why);
    if (!emu) {
        fprintf(stderr, "board_emulator: %s: %s\n", file, why);
        rc = 2;
        goto done;
    }
    pea_cli_on_stop_signals(on_signal);
    rc = run_canopen(can, emu, duration_s > 0.0 ? llround(duration_s * ncfg->bridge.can.rate_Hz[CAN_MSG_SAMPLE])
                                                : INT64_MAX);
done:
    canopen_emulator_destroy(emu);
    can_socket_close(can);
    return rc;
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, OPT_CONFIG},
        {"plant-config", required_argument, NULL, OPT_PLANT_CONFIG},
        {"interface", required_argument, NULL, OPT_INTERFACE},
        {"duration-s", required_argument, NULL, OPT_DURATION},
        {"dbc-table", required_argument, NULL, OPT_DBC_TABLE},
        {"inject-emcy-after-syncs", required_argument, NULL, OPT_EMCY_AFTER},
        {"inject-emcy-code", required_argument, NULL, OPT_EMCY_CODE},
        {"inject-emcy-for-syncs", required_argument, NULL, OPT_EMCY_FOR},
        {"help", no_argument, NULL, 'h'},
        {NULL, 0, NULL, 0},
    };
    node_config_t ncfg;
    node_config_default(&ncfg);
    emulator_config_t ecfg;
    memset(&ecfg, 0, sizeof ecfg);
    plant_config_default(&ecfg.plant);
    ecfg.setpoint_timeout_s = 0.1;
    ecfg.watchdog_timeout_s = 0.5;      /* design choice: 500 missed 1 kHz setpoints */
    ecfg.watchdog_ramp_V_per_s = 1500.0; /* as [supervisor] ramp_V_per_s */
    const char *canopen_file = NULL;
    double emcy_after = 0.0, emcy_code = 0xFF00, emcy_for = 0.0;
    const char *interface = NULL;
    double duration_s = 0.0;
    char why[768];
    int opt;
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        switch (opt) {
        case OPT_CONFIG:
            if (node_config_load(optarg, &ncfg, why, sizeof why) != 0 ||
                pea_ini_load(optarg, emulator_keys, sizeof emulator_keys / sizeof emulator_keys[0], &ecfg, why,
                             sizeof why) != 0) {
                fprintf(stderr, "board_emulator: %s\n", why);
                return 2;
            }
            if (pea_ini_line_of(optarg, "canopen", "ao_node") > 0)
                canopen_file = optarg;
            break;
        case OPT_PLANT_CONFIG:
            if (plant_config_load(optarg, &ecfg.plant, why, sizeof why) != 0) {
                fprintf(stderr, "board_emulator: %s\n", why);
                return 2;
            }
            break;
        case OPT_INTERFACE:
            interface = optarg;
            break;
        case OPT_DBC_TABLE:
            snprintf(ncfg.dbc_table, sizeof ncfg.dbc_table, "%s", optarg);
            break;
        case OPT_EMCY_AFTER:
        case OPT_EMCY_FOR:
            if (pea_cli_number("board_emulator", opt == OPT_EMCY_AFTER ? "--inject-emcy-after-syncs"
                                                                        : "--inject-emcy-for-syncs",
                               optarg, opt == OPT_EMCY_AFTER ? 1.0 : 0.0, 1e12,
                               opt == OPT_EMCY_AFTER ? &emcy_after : &emcy_for) != 0)
                return 2;
            break;
        case OPT_EMCY_CODE: {
            char *end = NULL;
            const unsigned long c = strtoul(optarg, &end, 0);
            if (end == optarg || *end || c < 1 || c > 0xFFFF) {
                fprintf(stderr, "board_emulator: --inject-emcy-code: expected an EMCY code 0x0001..0xFFFF, "
                                "got '%s'\n", optarg);
                return 2;
            }
            emcy_code = (double)c;
            break;
        }
        case OPT_DURATION:
            if (pea_cli_number("board_emulator", "--duration-s", optarg, PEA_SAMPLE_PERIOD_MIN_S, PEA_DURATION_MAX_S,
                               &duration_s) != 0)
                return 2;
            break;
        default:
            return pea_cli_usage(opt, usage, NULL);
        }
    }
    if (pea_cli_no_arguments("board_emulator", argc, argv, usage, NULL) != 0)
        return 2;
    if (interface)
        snprintf(ncfg.interface, sizeof ncfg.interface, "%s", interface);
    if (node_config_check_layout(&ncfg, why, sizeof why) != 0) {
        fprintf(stderr, "board_emulator: %s\n", why);
        return 2;
    }
    if (!canopen_file && node_config_resolve(&ncfg, why, sizeof why) != 0) {
        fprintf(stderr, "board_emulator: invalid configuration: %s\n", why);
        return 2;
    }
    if (ncfg.interface[0] == '\0') {
        fprintf(stderr, "board_emulator: invalid configuration: [can] interface is empty\n");
        return 2;
    }
    if (!(ecfg.setpoint_timeout_s > 0.0) || !(ecfg.watchdog_timeout_s >= 0.0) ||
        !(ecfg.watchdog_ramp_V_per_s > 0.0)) {
        fprintf(stderr, "board_emulator: invalid configuration: [emulator] setpoint_timeout_s must be > 0, "
                        "watchdog_timeout_s >= 0 (0: off) and watchdog_ramp_V_per_s > 0\n");
        return 2;
    }
    ecfg.can = ncfg.bridge.can;
    ecfg.plant.sample_period_s = 1.0 / ecfg.can.rate_Hz[CAN_MSG_SAMPLE];
    if (plant_config_check(&ecfg.plant, why, sizeof why) != 0) {
        fprintf(stderr, "board_emulator: invalid plant configuration: %s\n", why);
        return 2;
    }

    if (canopen_file)
        return main_canopen(&ncfg, &ecfg, canopen_file, duration_s, emcy_after, emcy_code, emcy_for);

    int rc = 3;
    emulator_t *emu = NULL;
    const uint32_t rx_ids[] = {can_protocol_wire_id(&ecfg.can, CAN_MSG_SETPOINT)};
    can_socket_t *can = can_socket_open(ncfg.interface, rx_ids, 1, false, can_protocol_uses_fd(&ecfg.can), why,
                                        sizeof why);
    if (!can) {
        fprintf(stderr, "board_emulator: cannot open CAN: %s\n", why);
        goto done;
    }
    emu = emulator_create(&ecfg, why, sizeof why);
    if (!emu) {
        fprintf(stderr, "board_emulator: emulator_create failed: %s\n", why);
        goto done;
    }
    pea_cli_on_stop_signals(on_signal);

    const int64_t period_us = llround(1e6 / ecfg.can.rate_Hz[CAN_MSG_SAMPLE]);
    const int64_t n_ticks = duration_s > 0.0 ? llround(duration_s * 1e6 / (double)period_us) + 1 : INT64_MAX;
    int64_t deadline_us = mono_us();
    int64_t tx_full = 0, reanchors = 0, max_late_us = 0;
    rc = 0;
    for (int64_t k = 0; k < n_ticks && !stop_requested; k++) {
        int64_t now_us = mono_us();
        const int64_t late_us = now_us - deadline_us;
        if (late_us > max_late_us)
            max_late_us = late_us;
        struct canfd_frame f;
        int64_t rx_us;
        uint32_t dropped;
        /* The newest setpoint first, even when late (then the wait below is skipped). */
        while (can_socket_recv(can, &f, &rx_us, &dropped) == CAN_SOCKET_FRAME)
            emulator_on_frame(emu, &f, now_us);
        struct canfd_frame out[EMULATOR_MAX_FRAMES];
        const int n = emulator_tick(emu, now_us, late_us > period_us / 2, out);
        if (n < 0) {
            fprintf(stderr, "board_emulator: the plant solver failed at sample %lld\n", (long long)k);
            rc = 3;
            break;
        }
        if ((rc = send_all(can, out, n, &tx_full)) != 0)
            goto done;
        deadline_us += period_us;
        if (now_us - deadline_us > 10 * period_us) {
            deadline_us = now_us + period_us; /* far behind: re-anchor instead of bursting */
            reanchors++;
        }
        /* Until the next deadline: take setpoint frames as they come. */
        while (!stop_requested && (now_us = mono_us()) < deadline_us) {
            struct pollfd pfd = {.fd = can_socket_fd(can), .events = POLLIN};
            const int64_t wait_us = deadline_us - now_us;
            const struct timespec timeout = {.tv_sec = wait_us / 1000000, .tv_nsec = (wait_us % 1000000) * 1000};
            const int p = ppoll(&pfd, 1, &timeout, NULL);
            if (p < 0 && errno != EINTR) {
                rc = 3;
                goto done;
            }
            if (p <= 0)
                continue;
            while (can_socket_recv(can, &f, &rx_us, &dropped) == CAN_SOCKET_FRAME)
                emulator_on_frame(emu, &f, mono_us());
        }
    }
    const emulator_stats_t *st = emulator_stats(emu);
    fprintf(stderr, "board_emulator: %lld samples at %lld us; %lld late (max %.1f ms), %lld re-anchored; "
                    "%lld setpoints received (%lld counter gaps); %lld frames dropped (tx queue full); "
                    "board watchdog tripped %lld times%s\n",
            (long long)st->ticks, (long long)period_us, (long long)st->late_ticks, 1e-3 * (double)max_late_us,
            (long long)reanchors, (long long)st->setpoints, (long long)st->setpoint_gaps, (long long)tx_full,
            (long long)st->watchdog_trips, st->watchdog_tripped ? " (still tripped)" : "");
done:
    emulator_destroy(emu);
    can_socket_close(can);
    return rc;
}
