/* logger: records LCM traffic into event logs. Options and wiring only. */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "logger.h"
#include "pea_auth.h"
#include "pea_cli.h"

static volatile sig_atomic_t stop_requested;
static volatile sig_atomic_t rotate_requested;
static void on_stop(int sig) { (void)sig; stop_requested = 1; }
static void on_hup(int sig) { (void)sig; rotate_requested = 1; }

static const char usage[] =
    "Usage: logger [OPTIONS]\n"
    "Records every LCM channel (or those matching --channels) into LCM event logs,\n"
    "counts lost messages (gaps in seq per channel and sender) and its own drops, and\n"
    "publishes and records PEA_LOGGER_STATUS. Each file starts with a metadata event\n"
    "(channel <prefix>LOG_METADATA: git revision, host, options).\n"
    "Signals: SIGINT/SIGTERM drain, write the final status, close; SIGHUP starts a new\n"
    "file. SIGKILL loses at most the last flush interval; the file stays readable.\n"
    "\n"
    "  -o, --output PATTERN     log file name, strftime(3) conversions expanded at each\n"
    "                           open (default out/logs/pea-%Y%m%d-%H%M%S.lcmlog); later\n"
    "                           parts get _001, _002, ... before the extension; the\n"
    "                           folder is created\n"
    "  --channels REGEX         channels to record (default .*)\n"
    "  --exit-after-run         close and exit when plant_sim reports run_complete\n"
    "  --key-file FILE          the rig's key (tools/keygen.sh): heartbeats and events are\n"
    "                           signed, run_complete is taken only when signed and fresh\n"
    "  --flush-interval-s S     write(2) and fdatasync at least every S s (default 0.1)\n"
    "  --max-file-mb MB         start a new file when one reaches MB MiB (default 0: never)\n"
    "  --on-disk-full ACTION    exit: close the file (valid up to its last whole event) and\n"
    "                           exit with status 4 (default); rotate: delete this run's\n"
    "                           oldest file, go on in a new one, count the lost events\n"
    "                           (its events are lost: the logger then exits 5)\n"
    "  --queue-mb MB            write queue between the LCM and writer threads (default 64);\n"
    "                           when full, messages are dropped and counted\n"
    "  --recv-buffer-bytes N    UDP socket receive buffer (default 16777216); root gets it\n"
    "                           whatever net.core.rmem_max says (SO_RCVBUFFORCE), others\n"
    "                           are capped there: the logger warns when it is smaller\n"
    "  --status-period-s S      PEA_LOGGER_STATUS period (default 1)\n"
    "  --git-revision REV       recorded in the metadata (default: git describe of the\n"
    "                           source tree, else \"unknown\")\n"
    PEA_CLI_COMMON_HELP
    "  -h, --help               this text\n"
    "\n"
    "Never recorded, counted in PEA_LOGGER_STATUS and the summary: messages on a channel\n"
    "LCM's log readers reject (empty or over 63 bytes; readers would stop there).\n"
    "\n"
    "Exit status: 0 log closed cleanly with every received message in it, 2 bad usage,\n"
    "3 the log could not be created or written, 4 disk full (the file is valid up to its\n"
    "last whole event), 5 closed cleanly but received messages are missing from the log\n"
    "(queue full, files deleted by --on-disk-full rotate): the summary says how many;\n"
    "6 the log is complete but the run failed: two senders at once on PEA_COMMAND or\n"
    "PEA_SENSOR (the second_sender event).\n";

enum {
    OPT_CHANNELS = PEA_OPT_FIRST_FREE, OPT_EXIT_AFTER_RUN, OPT_FLUSH, OPT_MAX_FILE, OPT_DISK_FULL,
    OPT_QUEUE, OPT_RECV_BUFFER, OPT_STATUS_PERIOD, OPT_GIT, OPT_KEY_FILE,
};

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
    return (dir[0] && mkdir(dir, 0777) != 0 && errno != EEXIST) ? -1 : 0;
}

static void git_describe(char *out, size_t bytes)
{
    snprintf(out, bytes, "unknown");
#ifdef PEA_SOURCE_DIR
    /* --no-optional-locks: never refresh the index of the tree we describe. */
    FILE *p = popen("git --no-optional-locks -C '" PEA_SOURCE_DIR "' describe --always --dirty 2>/dev/null", "r");
    if (!p)
        return;
    char line[128];
    if (fgets(line, sizeof line, p)) {
        line[strcspn(line, "\n")] = '\0';
        if (line[0])
            snprintf(out, bytes, "%s", line);
    }
    pclose(p);
#endif
}

static int parse_positive(const char *name, const char *arg, double *out)
{
    if (pea_parse_double(arg, out) != 0 || !(*out > 0)) {
        fprintf(stderr, "logger: %s: expected a positive number, got '%s'\n", name, arg);
        return -1;
    }
    return 0;
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"output", required_argument, NULL, 'o'},
        {"channels", required_argument, NULL, OPT_CHANNELS},
        {"exit-after-run", no_argument, NULL, OPT_EXIT_AFTER_RUN},
        {"flush-interval-s", required_argument, NULL, OPT_FLUSH},
        {"max-file-mb", required_argument, NULL, OPT_MAX_FILE},
        {"on-disk-full", required_argument, NULL, OPT_DISK_FULL},
        {"queue-mb", required_argument, NULL, OPT_QUEUE},
        {"recv-buffer-bytes", required_argument, NULL, OPT_RECV_BUFFER},
        {"status-period-s", required_argument, NULL, OPT_STATUS_PERIOD},
        {"git-revision", required_argument, NULL, OPT_GIT},
        {"key-file", required_argument, NULL, OPT_KEY_FILE},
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
    /* Slack while descheduled: 16 MiB of socket buffer hold ~13,000 small datagrams (at
     * their ~1.2 KiB kernel truesize). A lockstep plant keeps within 1,000 samples (~5,000
     * datagrams) of what this logger has counted (plant_node.h); real-time traffic at
     * 10 kHz (~50,000 messages/s) fills it in ~0.25 s of a stalled logger. */
    node_cfg.recv_buffer_bytes = 16 << 20;
    node_cfg.kernel_timestamps = true; /* each event's time is the kernel's receive time */
    node_cfg.receive_batch = 64;       /* what is queued, in one system call */
    char git[128] = "";
    const char *key_file = NULL;
    double v;
    int opt, common;
    while ((opt = getopt_long(argc, argv, "ho:", options, NULL)) != -1) {
        if ((common = pea_cli_common(opt, optarg, &node_cfg)) != 0) {
            if (common < 0)
                return 2;
            continue;
        }
        switch (opt) {
        case 'o':
        case OPT_CHANNELS: {
            char *dst = opt == 'o' ? cfg.output_path : cfg.channels_regex;
            size_t cap = opt == 'o' ? sizeof cfg.output_path : sizeof cfg.channels_regex;
            if (!optarg[0]) {
                fprintf(stderr, "logger: %s: expected %s, got an empty string\n",
                        opt == 'o' ? "--output" : "--channels", opt == 'o' ? "a file name" : "a regex");
                return 2;
            }
            if (strlen(optarg) >= cap) {
                fprintf(stderr, "logger: %s: too long\n", opt == 'o' ? "--output" : "--channels");
                return 2;
            }
            snprintf(dst, cap, "%s", optarg);
            break;
        }
        case OPT_EXIT_AFTER_RUN:
            cfg.exit_after_run = true;
            break;
        case OPT_FLUSH: /* beyond a minute, SIGKILL loses more than a short run */
            if (pea_cli_number("logger", "--flush-interval-s", optarg, PEA_STATUS_PERIOD_MIN_S, 60.0,
                               &cfg.flush_interval_s) != 0)
                return 2;
            break;
        case OPT_STATUS_PERIOD:
            if (pea_cli_number("logger", "--status-period-s", optarg, PEA_STATUS_PERIOD_MIN_S,
                               PEA_STATUS_PERIOD_MAX_S, &cfg.status_period_s) != 0)
                return 2;
            break;
        case OPT_MAX_FILE:
            if (pea_parse_double(optarg, &v) != 0 || v < 0 || v > 1e9) {
                fprintf(stderr, "logger: --max-file-mb: expected a number >= 0, got '%s'\n", optarg);
                return 2;
            }
            cfg.max_file_bytes = (int64_t)(v * 1048576.0);
            break;
        case OPT_QUEUE:
            if (parse_positive("--queue-mb", optarg, &v) != 0)
                return 2;
            if (v > 4095) {
                fprintf(stderr, "logger: --queue-mb: at most 4095\n");
                return 2;
            }
            cfg.write_queue_bytes = (size_t)(v * 1048576.0);
            break;
        case OPT_RECV_BUFFER:
            if (pea_parse_double(optarg, &v) != 0 || v < 0 || v > 1 << 30) {
                fprintf(stderr, "logger: --recv-buffer-bytes: expected 0..%d, got '%s'\n", 1 << 30, optarg);
                return 2;
            }
            node_cfg.recv_buffer_bytes = (int)v;
            break;
        case OPT_DISK_FULL:
            if (strcmp(optarg, "exit") == 0)
                cfg.on_disk_full = LOGGER_DISK_FULL_EXIT;
            else if (strcmp(optarg, "rotate") == 0)
                cfg.on_disk_full = LOGGER_DISK_FULL_ROTATE;
            else {
                fprintf(stderr, "logger: --on-disk-full: expected exit or rotate, got '%s'\n", optarg);
                return 2;
            }
            break;
        case OPT_GIT:
            snprintf(git, sizeof git, "%s", optarg);
            break;
        case OPT_KEY_FILE:
            key_file = optarg;
            break;
        default:
            return pea_cli_usage(opt, usage, NULL);
        }
    }
    if (pea_cli_no_arguments("logger", argc, argv, usage, NULL) != 0)
        return 2;
    /* The folder of the first file (the pattern expanded now). */
    char first[LOGGER_PATH_MAX];
    time_t now = time(NULL);
    struct tm tm;
    localtime_r(&now, &tm);
    if (strftime(first, sizeof first, cfg.output_path, &tm) == 0) {
        fprintf(stderr, "logger: --output '%s' expands to an empty or too long file name\n", cfg.output_path);
        return 2;
    }
    if (make_parent_dirs(first) != 0) {
        fprintf(stderr, "logger: cannot create the folder of '%s': %s\n", cfg.output_path, strerror(errno));
        return 3;
    }
    /* Metadata: revision, host, the command line. */
    if (!git[0])
        git_describe(git, sizeof git);
    char host[256] = "unknown";
    gethostname(host, sizeof host - 1);
    char command_line[2048] = "";
    for (int i = 0, at = 0; i < argc && at < (int)sizeof command_line - 1; i++)
        at += snprintf(command_line + at, sizeof command_line - (size_t)at, "%s%s", i ? " " : "", argv[i]);
    cfg.git_revision = git;
    cfg.host = host;
    cfg.command_line = command_line;
    cfg.lcm_url = node_cfg.lcm_url ? node_cfg.lcm_url : getenv("LCM_DEFAULT_URL");
    cfg.recv_buffer_bytes = node_cfg.recv_buffer_bytes;
    cfg.rmem_max_bytes = logger_read_rmem_max("/proc/sys/net/core/rmem_max");
    if (geteuid() != 0 && cfg.rmem_max_bytes >= 0 && cfg.rmem_max_bytes < cfg.recv_buffer_bytes)
        fprintf(stderr,
                "logger: WARNING: socket receive buffer of %d bytes requested, but net.core.rmem_max is %lld:\n"
                "  the kernel caps the buffer there, and a burst larger than that while the logger is\n"
                "  descheduled is dropped silently by the kernel (it shows as seq gaps). Raise the cap:\n"
                "  sysctl -w net.core.rmem_max=%d\n",
                cfg.recv_buffer_bytes, (long long)cfg.rmem_max_bytes, cfg.recv_buffer_bytes);
    /* Events carry the sender's wall clock: older than 2 s is a recording. */
    if (key_file && !(cfg.auth = pea_cli_auth_from_key_file("logger", key_file, 2000000)))
        return 2;
    pea_node_t *node = pea_cli_create_node("logger", &node_cfg);
    if (!node) {
        pea_auth_destroy(cfg.auth);
        return 2;
    }
    pea_cli_on_stop_signals(on_stop);
    struct sigaction hup = {.sa_handler = on_hup};
    sigaction(SIGHUP, &hup, NULL);
    logger_signals_t signals = {.stop = &stop_requested, .rotate = &rotate_requested};
    int rc = logger_run(&cfg, node, &signals);
    pea_node_destroy(node);
    pea_auth_destroy(cfg.auth);
    if (rc == LOGGER_OK)
        return 0;
    return rc == LOGGER_E_DISK_FULL ? 4 : rc == LOGGER_E_LOST ? 5 : rc == LOGGER_E_ARG ? 2
           : rc == LOGGER_E_TWO_SENDERS ? 6 : 3;
}
