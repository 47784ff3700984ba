/* plant_sim: the simulated actuator as an LCM node. Options and wiring only. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pea_cli.h"
#include "plant_config.h"
#include "plant_node.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) { (void)sig; stop_requested = 1; }

static const char usage[] =
    "Usage: plant_sim [OPTIONS]\n"
    "Simulates a piezoelectric actuator (amplifier -> Bouc-Wen hysteresis -> stack\n"
    "dynamics -> sensor) integrated with CVODE, in lockstep with the controller over\n"
    "LCM: publishes PEA_SENSOR and PEA_TRUTH, answers PEA_COMMAND.\n"
    "Without --config it simulates the embedded default: the APA230L of seed 000.\n"
    "\n"
    "  --config FILE          INI file (sections plant, amplifier, hysteresis, dynamics,\n"
    "                         sensor, solver, run); repeat to apply several in order\n"
    "  --duration-s S         simulated time to run (default 5)\n"
    "  --wait-for LIST        nodes whose heartbeat must be seen before starting,\n"
    "                         comma-separated (default controller; \"\" for none)\n"
    "  --mode lockstep        timing mode (lockstep is the one this version has)\n"
    "  --print-config         print the resulting plant configuration and exit\n"
    PEA_CLI_COMMON_HELP
    "  -h, --help             this text\n"
    "\n"
    "Exit status: 0 run complete, 1 stopped by a signal, 2 bad usage or config,\n"
    "3 fault during the run (see PEA_EVENT).\n";

enum { OPT_CONFIG = PEA_OPT_FIRST_FREE, OPT_DURATION, OPT_WAIT_FOR, OPT_MODE, OPT_PRINT };

static const pea_ini_key_t run_keys[] = {
    PEA_INI_KEY("run", "duration_s", PEA_INI_DOUBLE, plant_node_config_t, duration_s),
    PEA_INI_KEY("run", "wait_for", PEA_INI_STRING, plant_node_config_t, wait_for),
    PEA_INI_KEY("run", "start_timeout_s", PEA_INI_DOUBLE, plant_node_config_t, start_timeout_s),
    PEA_INI_KEY("run", "lockstep_timeout_s", PEA_INI_DOUBLE, plant_node_config_t, lockstep_timeout_s),
    PEA_INI_KEY("run", "lockstep_max_retries", PEA_INI_INT, plant_node_config_t, lockstep_max_retries),
};

static void print_config(const plant_config_t *c, const plant_node_config_t *r)
{
    printf("[plant]\nsample_period_s = %.9g\n", c->sample_period_s);
    printf("[amplifier]\nbandwidth_Hz = %.9g\nmin_V = %.9g\nmax_V = %.9g\n",
           c->amplifier_bandwidth_Hz, c->amplifier_min_V, c->amplifier_max_V);
    printf("[hysteresis]\nmodel = %s\nd_m_per_V = %.9g\nalpha = %.9g\nbeta_per_V = %.9g\n"
           "gamma_per_V = %.9g\nn = %.9g\n", c->hysteresis_enabled ? "bouc-wen" : "none",
           c->bouc_wen.d_m_per_V, c->bouc_wen.alpha, c->bouc_wen.beta_per_V,
           c->bouc_wen.gamma_per_V, c->bouc_wen.n);
    printf("[dynamics]\nmass_kg = %.9g\ndamping_N_s_per_m = %.9g\nstiffness_N_per_m = %.9g\n"
           "amplification = %.9g\n", c->mass_kg, c->damping_N_s_per_m, c->stiffness_N_per_m,
           c->amplification);
    printf("[sensor]\noffset_m = %.9g\nnoise_rms_m = %.9g\nresolution_m = %.9g\nnoise_seed = %llu\n",
           c->sensor_offset_m, c->sensor_noise_rms_m, c->sensor_resolution_m,
           (unsigned long long)c->noise_seed);
    printf("[solver]\nrelative_tolerance = %.9g\nmax_order = %d\n", c->relative_tolerance, c->max_order);
    printf("[run]\nduration_s = %.9g\nwait_for = %s\n", r->duration_s, r->wait_for);
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, OPT_CONFIG},
        {"duration-s", required_argument, NULL, OPT_DURATION},
        {"wait-for", required_argument, NULL, OPT_WAIT_FOR},
        {"mode", required_argument, NULL, OPT_MODE},
        {"print-config", no_argument, NULL, OPT_PRINT},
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
    bool print_only = false;
    char why[512];
    int opt, common;
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        if ((common = pea_cli_common(opt, optarg, &node_cfg)) != 0) {
            if (common < 0)
                return 2;
            continue;
        }
        switch (opt) {
        case OPT_CONFIG:
            if (plant_config_load(optarg, &plant_cfg, why, sizeof why) != 0 ||
                pea_ini_load(optarg, run_keys, sizeof run_keys / sizeof run_keys[0], &run_cfg, why, sizeof why) != 0) {
                fprintf(stderr, "plant_sim: %s\n", why);
                return 2;
            }
            break;
        case OPT_DURATION:
            if (pea_parse_double(optarg, &run_cfg.duration_s) != 0 || !(run_cfg.duration_s > 0.0)) {
                fprintf(stderr, "plant_sim: --duration-s: expected a positive number, got '%s'\n", optarg);
                return 2;
            }
            break;
        case OPT_WAIT_FOR:
            if (strlen(optarg) >= sizeof run_cfg.wait_for) {
                fprintf(stderr, "plant_sim: --wait-for: list too long\n");
                return 2;
            }
            snprintf(run_cfg.wait_for, sizeof run_cfg.wait_for, "%s", optarg);
            break;
        case OPT_MODE:
            if (strcmp(optarg, "lockstep") != 0) {
                fprintf(stderr, "plant_sim: --mode %s: this version runs lockstep only "
                                "(real time is tracked in the plant_sim issue)\n", optarg);
                return 2;
            }
            break;
        case OPT_PRINT:
            print_only = true;
            break;
        case 'h':
            fputs(usage, stdout);
            return 0;
        default:
            fputs(usage, stderr);
            return 2;
        }
    }
    if (optind < argc) {
        fprintf(stderr, "plant_sim: unexpected argument '%s'\n%s", argv[optind], usage);
        return 2;
    }
    if (plant_config_check(&plant_cfg, why, sizeof why) != 0) {
        fprintf(stderr, "plant_sim: invalid plant configuration: %s\n", why);
        return 2;
    }
    if (print_only) {
        print_config(&plant_cfg, &run_cfg);
        return 0;
    }
    int err = 0;
    pea_node_t *node = pea_node_create(&node_cfg, &err);
    if (!node) {
        fprintf(stderr, "plant_sim: cannot start LCM (%s): error %d; is there a multicast route? "
                        "(ip route add 224.0.0.0/4 dev lo)\n",
                node_cfg.lcm_url ? node_cfg.lcm_url : "default URL", err);
        return 2;
    }
    struct sigaction sa = {.sa_handler = on_signal};
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    int rc = plant_node_run(&run_cfg, &plant_cfg, node, &stop_requested);
    pea_node_destroy(node);
    if (rc < 0) {
        fprintf(stderr, "plant_sim: the run ended with a fault (see PEA_EVENT in the log)\n");
        return 3;
    }
    return rc;
}
