/* controller: the control law as an LCM node. Options and wiring only. */
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller_node.h"
#include "pea_cli.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

static const char usage[] =
    "Usage: controller [OPTIONS]\n"
    "Closes the loop over LCM: for every PEA_SENSOR sample it evaluates the reference,\n"
    "runs the control law and publishes PEA_COMMAND, PEA_REFERENCE and\n"
    "PEA_CONTROLLER_STATUS (u_ff, u_fb, u, error, step time, deadline misses, mode, fault).\n"
    "Without --config it runs the embedded default: PI tracking of seed 000's 1 Hz sine\n"
    "of 200 um on the APA230L at 10 kHz.\n"
    "\n"
    "  --config FILE          INI file; repeatable, later files override earlier ones.\n"
    "                         Sections (unknown keys in them are errors):\n"
    "                         [controller] mode = fb | ff | ff+fb | mpc, sample_period_s,\n"
    "                           feedback_decimation (multirate: feedback every N samples),\n"
    "                           kp_V_per_m, ki_V_per_m_s, kd_V_s_per_m, derivative_filter_s,\n"
    "                           u_min_V, u_max_V, sensor_timeout_periods, deadline_us,\n"
    "                           channels (N, 1..8: one copy of the law per sensor and\n"
    "                           actuator channel; the plant's must match),\n"
    "                           channel_time_offset_s (law i tracks r(t + i offset))\n"
    "                         [feedforward] model = none | linear | bouc-wen | pi | mpi |\n"
    "                           memory-pi, params_file (as pea_identify writes it),\n"
    "                           gain_m_per_V (linear), amplification (bouc-wen),\n"
    "                           acceleration_gain_V_s2_per_m\n"
    "                         [mpc] model_file ([model] kind = arx | state-space),\n"
    "                           prediction_horizon, control_horizon, output_weight,\n"
    "                           move_weight, slack_weight, input_min, input_max,\n"
    "                           driver_gain, output_min_m, output_max_m,\n"
    "                           hysteresis_inverse, max_iterations,\n"
    "                           narx_file (NARX weights from tools/train_narx.py;\n"
    "                           control_horizon 1), lstm_file (seed 004's LSTM NARX\n"
    "                           from tools/train_lstm_narx.py; any control_horizon),\n"
    "                           max_move (driver V per sample,\n"
    "                           0: none), disturbance = none | output | increment\n"
    "                         [reference] kind = sine | triangle | step | staircase | csv |\n"
    "                           chirp, min_m, max_m, frequency_Hz, step_time_s, levels_m,\n"
    "                           dwell_s, repeats, csv_path, end_frequency_Hz, sweep_s,\n"
    "                           sweep = logarithmic | linear (chirp: frequency_Hz to\n"
    "                           end_frequency_Hz over sweep_s, for ./hil frf)\n"
    "                         Relative paths are relative to the INI file's folder.\n"
    "  --print-config         print the resulting configuration and exit\n"
    "  --exit-after-run       exit when plant_sim reports run_complete\n"
    "  --key-file FILE        sign every PEA_COMMAND with this key (tools/keygen.sh makes\n"
    "                         one; mode 0600); plant_sim and daq_bridge given the same\n"
    "                         key accept only signed, fresh commands; sensor samples,\n"
    "                         run_complete, heartbeats and PEA_PARAM requests to this\n"
    "                         controller must then be signed too (./hil param signs)\n" PEA_CLI_COMMON_HELP
    "  -h, --help             this text\n"
    "\n";
/* The rest of --help (one string may hold 4095 characters in C11). */
static const char usage_more[] =
    "\n"
    "Run-time parameters: ./hil param list controller shows every key with its unit,\n"
    "value, range and whether it is tunable (PEA_PARAM_LIST); a PEA_PARAM message with\n"
    "target_node = controller and a tunable name (the PID's gains and filter, the\n"
    "feedforward's gain_m_per_V and acceleration_gain_V_s2_per_m, the reference's min_m\n"
    "and max_m; u_min_V, u_max_V only tightened during a run) is applied bumplessly and\n"
    "acknowledged (is_ack = true, result 0, or negative with a param_refused event).\n"
    "\n"
    "Exit status: 0 stopped (signal or end of run), 2 bad usage or config, 3 fault.\n";

enum { OPT_CONFIG = PEA_OPT_FIRST_FREE, OPT_EXIT_AFTER_RUN, OPT_PRINT_CONFIG, OPT_KEY_FILE };

static int load_config(const char *path, void *user)
{
    char why[512];
    if (controller_node_config_load(path, user, why, sizeof why) != 0) {
        fprintf(stderr, "controller: %s\n", why);
        return 2;
    }
    return 0;
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, OPT_CONFIG},
        {"exit-after-run", no_argument, NULL, OPT_EXIT_AFTER_RUN},
        {"print-config", no_argument, NULL, OPT_PRINT_CONFIG},
        {"key-file", required_argument, NULL, OPT_KEY_FILE},
        {"help", no_argument, NULL, 'h'},
        PEA_CLI_COMMON_OPTIONS,
        {NULL, 0, NULL, 0},
    };
    controller_node_config_t cfg;
    pea_node_config_t node_cfg;
    controller_node_config_default(&cfg);
    pea_node_config_default(&node_cfg);
    node_cfg.node_name = "controller";
    node_cfg.source_id = PEA_SOURCE_CONTROLLER;
    /* Room for a stall of this process under a flood (another host's traffic, forged
     * commands): ~3,400 small datagrams instead of the kernel's default ~170. */
    node_cfg.recv_buffer_bytes = 4 << 20;
    char why[512];
    const char *key_file = NULL;
    int opt, common;
    bool print_config = false;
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
            break; /* read first (pea_cli_configs) */
        case OPT_EXIT_AFTER_RUN:
            cfg.exit_after_run = true;
            break;
        case OPT_PRINT_CONFIG:
            print_config = true;
            break;
        case OPT_KEY_FILE:
            key_file = optarg;
            break;
        default:
            return pea_cli_usage(opt, usage, usage_more);
        }
    }
    if (pea_cli_no_arguments("controller", argc, argv, usage, usage_more) != 0)
        return 2;
    if (controller_node_config_check(&cfg, why, sizeof why) != 0) {
        pea_cli_config_error("controller", "invalid configuration", why, &sources);
        return 2;
    }
    if (print_config) {
        controller_node_config_print(&cfg, stdout);
        return 0;
    }
    pea_auth_t *auth = NULL;
    /* Param requests carry the sender's wall clock (hosts NTP-synced): older than 2 s is
     * a replayed recording (pea_auth.h, Freshness). */
    if (key_file && !(auth = pea_cli_auth_from_key_file("controller", key_file, 2000000)))
        return 2;
    pea_node_t *node = pea_cli_create_node("controller", &node_cfg);
    if (!node) {
        pea_auth_destroy(auth);
        return 2;
    }
    pea_cli_on_stop_signals(on_signal);
    int rc = controller_node_run_auth(&cfg, node, auth, &stop_requested);
    pea_node_destroy(node);
    pea_auth_destroy(auth);
    return rc < 0 ? 3 : 0;
}
