/* plant_sim: the simulated actuator as an LCM node. Options and wiring only. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pea_auth.h"
#include "pea_cli.h"
#include "plant_config.h"
#include "plant_node.h"


static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) { (void)sig; stop_requested = 1; }

static const char usage[] =
    "Usage: plant_sim [OPTIONS]\n"
    "Simulates a piezoelectric actuator (amplifier -> Bouc-Wen hysteresis -> stack\n"
    "dynamics -> sensor) integrated with CVODE, over LCM: publishes PEA_SENSOR and\n"
    "PEA_TRUTH, answers PEA_COMMAND, in lockstep with the controller or in real time.\n"
    "Without --config it simulates the embedded default: the APA230L of seed 000.\n"
    "\n"
    "  --config FILE          INI file (sections plant, amplifier, hysteresis, dynamics,\n"
    "                         sensor, solver, run); repeat to apply several in order;\n"
    "                         the options below win over them, whatever the order\n"
    "  --duration-s S         simulated time to run (default 5)\n"
    "  --wait-for LIST        nodes whose heartbeat must be seen before starting,\n"
    "                         comma-separated (default controller; \"\" for none)\n"
    "  --mode MODE            lockstep (default): sensor(k) waits for the command\n"
    "                         answering k; deterministic, as fast as the loop goes.\n"
    "                         realtime: samples on absolute CLOCK_MONOTONIC deadlines\n"
    "                         (clock_nanosleep TIMER_ABSTIME); a command not there by\n"
    "                         the next deadline makes the sample late (counted, sensor\n"
    "                         status bit 2, a late_samples event, the last command held)\n"
    "  --command-timeout-s S  realtime: no valid command for S seconds is a command\n"
    "                         timeout (event command_timeout, sensor status bit 4)\n"
    "                         (default 0.1)\n"
    "  --on-command-timeout A realtime: hold (keep the last command) or zero (drive\n"
    "                         the amplifier to 0 V) during a command timeout (default zero)\n"
    "  --rt-priority N        realtime: ask for SCHED_FIFO priority N (1..99); when not\n"
    "                         permitted it says so and runs with normal scheduling\n"
    "  --mlockall             realtime: lock memory (mlockall); says so when not permitted\n"
    "  --key-file FILE        accept only PEA_COMMAND signed with this key (keyed MAC,\n"
    "                         newer seq per sender, this run's run_nonce; common/\n"
    "                         pea_guard.h) and --wait-for heartbeats signed with it; sign\n"
    "                         samples, events and heartbeats. Rejected ones are counted in\n"
    "                         PEA_TRUTH (auth_*) and run_complete. The file must be mode\n"
    "                         0600 (tools/keygen.sh writes one). With or without a key, a\n"
    "                         second sender of PEA_COMMAND ends the run as failed\n"
    "  --insecure             without --key-file: accept unsigned commands without the\n"
    "                         start-up warning (a simulator drives no hardware)\n"
    "  --print-config         print the resulting configuration and exit\n"
    PEA_CLI_COMMON_HELP
    "  -h, --help             this text\n"
    "\n";
/* The config keys: a second string, each under the 4095 characters C99 guarantees. */
static const char usage_keys[] =
    "Config keys besides the command line ([run] takes the same as above: mode,\n"
    "command_timeout_s, command_timeout_action, realtime_priority, lock_memory):\n"
    "  [plant]     channels (N, 1..8: independent copies of this actuator, channel i\n"
    "              with noise_seed + i; N voltages per command, N positions per sample)\n"
    "  [amplifier] gain (V/V), bandwidth_Hz (first order; 0 ideal), min_V, max_V\n"
    "              (output saturation; commands beyond are clamped and counted)\n"
    "  [hysteresis] model (none|bouc-wen|mpi), d_m_per_V, alpha, beta_per_V, gamma_per_V, n,\n"
    "              h_scale_m (h is scaled by it in the n > 1 terms; default 1e-6)\n"
    "  [mpi]       play_threshold_V, play_weight_m_per_V, dead_zone_threshold_m,\n"
    "              dead_zone_weight: lists (pea_identify --model mpi writes them)\n"
    "  [creep]     gains_m_per_V, time_constants_s: lists of equal length (at most 4);\n"
    "              element i adds c_i' = (g_i va - c_i) / tau_i to the stack (none: empty)\n"
    "  [sensor]    bandwidth_Hz (first order; 0 ideal), offset_m, noise_rms_m,\n"
    "              resolution_m, noise_seed\n"
    "  [solver]    mechanics (exact: linear part by its exact discretization, the default;\n"
    "              cvode: every state by CVODE, the reference), exact_nodes (2..12),\n"
    "              relative_tolerance, absolute_tolerance_m (on the output displacement;\n"
    "              the other states' tolerances follow from it), method (bdf|adams),\n"
    "              max_order, stability_limit_detection, restart (every_sample|\n"
    "              on_change|never), initial_step_from_previous\n"
    "  [fmu]       file: step this FMI 2.0 co-simulation FMU as the actuator instead of\n"
    "              the model above (relative to the INI; ./hil fmu exports ours); input\n"
    "              (default u_V) gets the command, clamped by [amplifier] gain, min_V and\n"
    "              max_V, one doStep of [plant] sample_period_s per sample; output (default\n"
    "              measured_m) is the sensor sample. A missing variable, another FMI\n"
    "              version or a binary that does not load: exit 2; a failed doStep: 3\n"
    "  --print-config shows every key with its value.\n"
    "\n"
    "Exit status: 0 run complete, 1 stopped by a signal, 2 bad usage or config,\n"
    "3 fault during the run (see PEA_EVENT).\n";

enum { OPT_CONFIG = PEA_OPT_FIRST_FREE, OPT_DURATION, OPT_WAIT_FOR, OPT_MODE, OPT_TIMEOUT,
       OPT_TIMEOUT_ACTION, OPT_PRIORITY, OPT_MLOCKALL, OPT_PRINT, OPT_KEY_FILE, OPT_INSECURE };

/* One --config file: the plant's sections and [run]. */
typedef struct {
    plant_config_t *plant;
    plant_node_config_t *run;
} configs_t;

static int load_config(const char *path, void *user)
{
    configs_t *c = user;
    char why[512];
    if (plant_config_load(path, c->plant, why, sizeof why) != 0 ||
        plant_node_config_load(path, c->run, why, sizeof why) != 0) {
        fprintf(stderr, "plant_sim: %s\n", why);
        return 2;
    }
    return 0;
}

static void print_config(const plant_config_t *c, const plant_node_config_t *r)
{
    plant_config_print(stdout, c);
    printf("[run]\nduration_s = %.9g\nwait_for = %s\nmode = %s\ncommand_timeout_s = %.9g\n"
           "command_timeout_action = %s\nrealtime_priority = %d\nlock_memory = %s\n",
           r->duration_s, r->wait_for, plant_mode_names[r->mode], r->command_timeout_s,
           plant_timeout_action_names[r->command_timeout_action], r->realtime_priority,
           r->lock_memory ? "true" : "false");
    if (r->fmu.file[0])
        printf("[fmu]\nfile = %s\ninput = %s\noutput = %s\n", r->fmu.file, r->fmu.input, r->fmu.output);
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, OPT_CONFIG},
        {"duration-s", required_argument, NULL, OPT_DURATION},
        {"wait-for", required_argument, NULL, OPT_WAIT_FOR},
        {"mode", required_argument, NULL, OPT_MODE},
        {"command-timeout-s", required_argument, NULL, OPT_TIMEOUT},
        {"on-command-timeout", required_argument, NULL, OPT_TIMEOUT_ACTION},
        {"rt-priority", required_argument, NULL, OPT_PRIORITY},
        {"mlockall", no_argument, NULL, OPT_MLOCKALL},
        {"print-config", no_argument, NULL, OPT_PRINT},
        {"key-file", required_argument, NULL, OPT_KEY_FILE},
        {"insecure", no_argument, NULL, OPT_INSECURE},
        {"help", no_argument, NULL, 'h'},
        PEA_CLI_COMMON_OPTIONS,
        {NULL, 0, NULL, 0},
    };
    plant_config_t plant_cfg;
    plant_node_config_t run_cfg;
    pea_node_config_t node_cfg;
    plant_config_default(&plant_cfg);
    plant_node_config_default(&run_cfg);
    pea_node_config_default(&node_cfg);
    node_cfg.node_name = "plant_sim";
    node_cfg.source_id = PEA_SOURCE_PLANT;
    /* Room for a stall of this process under a flood (another host's traffic, forged
     * commands): ~3,400 small datagrams instead of the kernel's default ~170. */
    node_cfg.recv_buffer_bytes = 4 << 20;
    bool print_only = false, insecure = false;
    const char *key_file = NULL;
    char why[512];
    int opt, common;
    pea_cli_sources_t sources = {0};
    configs_t configs = {&plant_cfg, &run_cfg};
    if (pea_cli_configs(argc, argv, "h", options, OPT_CONFIG, load_config, &configs, &sources) != 0)
        return 2;
    size_t n_run_keys;
    const pea_ini_key_t *run_keys = plant_node_config_keys(&n_run_keys);
    /* Options that set [run] keys: the key, and the value of an option without one. */
    static const struct {
        int opt;
        const char *option, *key, *value;
    } run_options[] = {
        {OPT_DURATION, "--duration-s", "duration_s", NULL},
        {OPT_WAIT_FOR, "--wait-for", "wait_for", NULL},
        {OPT_MODE, "--mode", "mode", NULL},
        {OPT_TIMEOUT, "--command-timeout-s", "command_timeout_s", NULL},
        {OPT_TIMEOUT_ACTION, "--on-command-timeout", "command_timeout_action", NULL},
        {OPT_PRIORITY, "--rt-priority", "realtime_priority", NULL},
        {OPT_MLOCKALL, "--mlockall", "lock_memory", "true"},
    };
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        if ((common = pea_cli_common(opt, optarg, &node_cfg)) != 0) {
            if (common < 0)
                return 2;
            continue;
        }
        bool is_run_option = false;
        for (size_t i = 0; i < sizeof run_options / sizeof run_options[0]; i++)
            if (run_options[i].opt == opt) {
                const char *value = run_options[i].value ? run_options[i].value : optarg;
                if (pea_cli_set("plant_sim", run_options[i].option, value, run_keys, n_run_keys, "run",
                                run_options[i].key, &run_cfg, &sources) != 0)
                    return 2;
                is_run_option = true;
            }
        if (is_run_option)
            continue;
        switch (opt) {
        case OPT_CONFIG:
            break; /* read first (pea_cli_configs): the command line wins */
        case OPT_PRINT:
            print_only = true;
            break;
        case OPT_KEY_FILE:
            key_file = optarg;
            break;
        case OPT_INSECURE:
            insecure = true;
            break;
        default:
            return pea_cli_usage(opt, usage, usage_keys);
        }
    }
    if (pea_cli_no_arguments("plant_sim", argc, argv, usage, usage_keys) != 0)
        return 2;
    if (plant_config_check(&plant_cfg, why, sizeof why) != 0) {
        pea_cli_config_error("plant_sim", "invalid plant configuration", why, &sources);
        return 2;
    }
    if (plant_node_config_check(&run_cfg, why, sizeof why) != 0) {
        pea_cli_config_error("plant_sim", "invalid run configuration", why, &sources);
        return 2;
    }
    if (run_cfg.duration_s < plant_cfg.sample_period_s) {
        snprintf(why, sizeof why, "[run] duration_s %g s is shorter than one sample ([plant] sample_period_s "
                 "%g s): the run would have no sample", run_cfg.duration_s, plant_cfg.sample_period_s);
        pea_cli_config_error("plant_sim", "invalid run configuration", why, &sources);
        return 2;
    }
    if (print_only) {
        print_config(&plant_cfg, &run_cfg);
        return 0;
    }
    if (run_cfg.fmu.file[0]) { /* a bad FMU is bad configuration: said before anything starts */
        char fmu_why[PLANT_FMU_PATH_MAX + 400];
        plant_fmu_t *probe = plant_fmu_create(&run_cfg.fmu, &plant_cfg, fmu_why, sizeof fmu_why);
        if (!probe) {
            fprintf(stderr, "plant_sim: [fmu] %s\n", fmu_why);
            return 2;
        }
        plant_fmu_destroy(probe);
    }
    if (key_file && insecure) {
        fprintf(stderr, "plant_sim: --key-file and --insecure exclude each other\n");
        return 2;
    }
    /* Real time: a command carries the plant's own wall-clock stamp of the sample it
     * answers, so an old recording is stale after 2 s (pea_auth.h, Freshness).
     * Lockstep stamps simulated time: the replay window alone. */
    pea_auth_t *auth = NULL;
    if (key_file && !(auth = pea_cli_auth_from_key_file("plant_sim", key_file,
                                                        run_cfg.mode == PLANT_MODE_REALTIME ? 2000000 : 0)))
        return 2;
    pea_node_t *node = pea_cli_create_node("plant_sim", &node_cfg);
    if (!node) {
        pea_auth_destroy(auth);
        return 2;
    }
    if (!auth && !insecure)
        pea_node_event(node, PEA_SEV_WARNING, "commands_unsigned", -1,
                       "no --key-file: PEA_COMMAND is accepted unsigned from anyone on the network "
                       "(fine for a simulation; --insecure silences this)");
    pea_cli_on_stop_signals(on_signal);
    plant_node_stats_t stats;
    pea_auth_stats_t auth_stats;
    int rc = plant_node_run_auth(&run_cfg, &plant_cfg, node, auth, &stop_requested, &stats, &auth_stats);
    pea_node_destroy(node);
    pea_auth_destroy(auth);
    if (auth)
        fprintf(stderr, "plant_sim: %lld signed commands accepted; rejected: %lld unsigned, %lld bad MAC, "
                "%lld replayed, %lld short\n", (long long)auth_stats.accepted,
                (long long)auth_stats.unsigned_rejected, (long long)auth_stats.bad_mac,
                (long long)auth_stats.replayed, (long long)auth_stats.too_short);
    if (run_cfg.mode == PLANT_MODE_REALTIME)
        fprintf(stderr, "plant_sim: %lld samples, %lld late, %lld overruns, %lld command timeouts\n",
                (long long)stats.samples, (long long)stats.late_samples, (long long)stats.overruns,
                (long long)stats.command_timeouts);
    if (rc < 0) {
        fprintf(stderr, "plant_sim: the run ended with a fault (see PEA_EVENT in the log)\n");
        return 3;
    }
    return rc;
}
