/* controller: the control law as an LCM node. Options and wiring only. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller_node.h"
#include "pea_cli.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) { (void)sig; stop_requested = 1; }

static const char usage[] =
    "Usage: controller [OPTIONS]\n"
    "Closes the loop over LCM: for every PEA_SENSOR sample it evaluates the reference,\n"
    "runs the PI law and publishes PEA_COMMAND, PEA_REFERENCE and PEA_CONTROLLER_STATUS.\n"
    "Without --config it runs the embedded default: PI tracking of seed 000's 1 Hz sine\n"
    "of 200 um on the APA230L at 10 kHz.\n"
    "\n"
    "  --config FILE          INI file (sections controller, reference); repeatable\n"
    "  --exit-after-run       exit when plant_sim reports run_complete\n"
    PEA_CLI_COMMON_HELP
    "  -h, --help             this text\n"
    "\n"
    "Exit status: 0 stopped (signal or end of run), 2 bad usage or config, 3 fault.\n";

enum { OPT_CONFIG = PEA_OPT_FIRST_FREE, OPT_EXIT_AFTER_RUN };

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, OPT_CONFIG},
        {"exit-after-run", no_argument, NULL, OPT_EXIT_AFTER_RUN},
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
            if (controller_node_config_load(optarg, &cfg, why, sizeof why) != 0) {
                fprintf(stderr, "controller: %s\n", why);
                return 2;
            }
            break;
        case OPT_EXIT_AFTER_RUN:
            cfg.exit_after_run = true;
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
        fprintf(stderr, "controller: unexpected argument '%s'\n%s", argv[optind], usage);
        return 2;
    }
    if (controller_node_config_check(&cfg, why, sizeof why) != 0) {
        fprintf(stderr, "controller: invalid configuration: %s\n", why);
        return 2;
    }
    int err = 0;
    pea_node_t *node = pea_node_create(&node_cfg, &err);
    if (!node) {
        fprintf(stderr, "controller: cannot start LCM (%s): error %d; is there a multicast route? "
                        "(ip route add 224.0.0.0/4 dev lo)\n",
                node_cfg.lcm_url ? node_cfg.lcm_url : "default URL", err);
        return 2;
    }
    struct sigaction sa = {.sa_handler = on_signal};
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    int rc = controller_node_run(&cfg, node, &stop_requested);
    pea_node_destroy(node);
    return rc < 0 ? 3 : 0;
}
