/* logger: records LCM traffic into an event log. Options and wiring only. */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "logger.h"
#include "pea_cli.h"

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) { (void)sig; stop_requested = 1; }

static const char usage[] =
    "Usage: logger [OPTIONS]\n"
    "Records every LCM channel (or those matching --channels) into one LCM event log,\n"
    "counts lost messages (gaps in seq per channel and sender), and publishes and\n"
    "records PEA_LOGGER_STATUS. SIGINT/SIGTERM: drain, write the final status, close.\n"
    "\n"
    "  -o, --output FILE      log file (default out/logs/pea-YYYYmmdd-HHMMSS.lcmlog;\n"
    "                         its folder is created)\n"
    "  --channels REGEX       channels to record (default .*)\n"
    "  --exit-after-run       close and exit when plant_sim reports run_complete\n"
    PEA_CLI_COMMON_HELP
    "  -h, --help             this text\n"
    "\n"
    "Exit status: 0 log closed cleanly, 2 bad usage, 3 the log could not be written.\n";

enum { OPT_CHANNELS = PEA_OPT_FIRST_FREE, OPT_EXIT_AFTER_RUN };

/* mkdir -p of the folder holding path. */
static int make_parent_dirs(const char *path)
{
    char dir[LOGGER_PATH_MAX];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (!slash)
        return 0;
    *slash = '\0';
    for (char *p = dir + 1; *p; p++) {
        if (*p != '/')
            continue;
        *p = '\0';
        if (mkdir(dir, 0777) != 0 && errno != EEXIST)
            return -1;
        *p = '/';
    }
    return (mkdir(dir, 0777) != 0 && errno != EEXIST) ? -1 : 0;
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"output", required_argument, NULL, 'o'},
        {"channels", required_argument, NULL, OPT_CHANNELS},
        {"exit-after-run", no_argument, NULL, OPT_EXIT_AFTER_RUN},
        {"help", no_argument, NULL, 'h'},
        PEA_CLI_COMMON_OPTIONS,
        {NULL, 0, NULL, 0},
    };
    logger_config_t cfg;
    pea_node_config_t node_cfg;
    logger_config_default(&cfg);
    pea_node_config_default(&node_cfg);
    node_cfg.node_name = "logger";
    node_cfg.source_id = PEA_SOURCE_LOGGER;
    node_cfg.recv_buffer_bytes = 4 << 20; /* ~20,000 small messages of slack while descheduled */
    int opt, common;
    while ((opt = getopt_long(argc, argv, "ho:", options, NULL)) != -1) {
        if ((common = pea_cli_common(opt, optarg, &node_cfg)) != 0) {
            if (common < 0)
                return 2;
            continue;
        }
        switch (opt) {
        case 'o':
            if (strlen(optarg) >= sizeof cfg.output_path) {
                fprintf(stderr, "logger: --output: path too long\n");
                return 2;
            }
            snprintf(cfg.output_path, sizeof cfg.output_path, "%s", optarg);
            break;
        case OPT_CHANNELS:
            if (strlen(optarg) >= sizeof cfg.channels_regex) {
                fprintf(stderr, "logger: --channels: regex too long\n");
                return 2;
            }
            snprintf(cfg.channels_regex, sizeof cfg.channels_regex, "%s", optarg);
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
        fprintf(stderr, "logger: unexpected argument '%s'\n%s", argv[optind], usage);
        return 2;
    }
    if (!cfg.output_path[0]) {
        time_t now = time(NULL);
        struct tm tm;
        localtime_r(&now, &tm);
        strftime(cfg.output_path, sizeof cfg.output_path, "out/logs/pea-%Y%m%d-%H%M%S.lcmlog", &tm);
    }
    if (make_parent_dirs(cfg.output_path) != 0) {
        fprintf(stderr, "logger: cannot create the folder of '%s': %s\n", cfg.output_path, strerror(errno));
        return 3;
    }
    int err = 0;
    pea_node_t *node = pea_node_create(&node_cfg, &err);
    if (!node) {
        fprintf(stderr, "logger: cannot start LCM (%s): error %d; is there a multicast route? "
                        "(ip route add 224.0.0.0/4 dev lo)\n",
                node_cfg.lcm_url ? node_cfg.lcm_url : "default URL", err);
        return 2;
    }
    struct sigaction sa = {.sa_handler = on_signal};
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    int rc = logger_run(&cfg, node, &stop_requested);
    pea_node_destroy(node);
    return rc < 0 ? 3 : 0;
}
