/* Command-line helpers shared by the node mains: the common options
 * (--lcm-url, --channel-prefix, --source-id, --busy-poll-us, --cpu) and strict number parsing. */
#ifndef PEA_CLI_H
#define PEA_CLI_H

#include <getopt.h>
#include <stdint.h>

#include "pea_auth.h"
#include "pea_ini.h"
#include "pea_node.h"
#include "pea_parse.h"

enum { PEA_OPT_LCM_URL = 0x100, PEA_OPT_CHANNEL_PREFIX, PEA_OPT_SOURCE_ID, PEA_OPT_BUSY_POLL, PEA_OPT_CPU, PEA_OPT_FIRST_FREE };

#define PEA_CLI_COMMON_OPTIONS                                             \
    {"lcm-url", required_argument, NULL, PEA_OPT_LCM_URL},                 \
    {"channel-prefix", required_argument, NULL, PEA_OPT_CHANNEL_PREFIX},   \
    {"source-id", required_argument, NULL, PEA_OPT_SOURCE_ID},             \
    {"busy-poll-us", required_argument, NULL, PEA_OPT_BUSY_POLL},          \
    {"cpu", required_argument, NULL, PEA_OPT_CPU}

#define PEA_CLI_COMMON_HELP                                                              \
    "  --lcm-url URL          LCM provider (default: $LCM_DEFAULT_URL, then LCM's own\n" \
    "                         default udpm://239.255.76.67:7667?ttl=0; across hosts\n"  \
    "                         use ...?ttl=1)\n"                                          \
    "  --channel-prefix P     channel names are P + SENSOR, COMMAND, ... (default PEA_;\n" \
    "                         several rigs on one network use one prefix each)\n"      \
    "  --source-id N          sender id put in every message (default: per node)\n"    \
    "  --busy-poll-us N       each wait reads without sleeping for up to N us first\n" \
    "                         (default 0: sleeps); spares a core's wake-up, costs the\n" \
    "                         core: for a latency-bound loop, each node on its own core\n" \
    "  --cpu LIST             run on these cores only (0, 0,2 or 1-3; default: any)\n"

/* The longest channel name is the prefix + "CONTROLLER_STATUS"; LCM drops a channel
 * name longer than 63 bytes, so a longer prefix is refused. */
#define PEA_CLI_CHANNEL_PREFIX_MAX (63 - 17)

/* 0 when url is an LCM URL a node can open, else -1 with why ("port 99999 is not in
 * 1..65535"): udpm://ADDR:PORT?ttl=N needs an IPv4 multicast ADDR, PORT 1..65535 and
 * ttl 0..255; other providers (memq://, file://...) are left to LCM. */
int pea_cli_check_lcm_url(const char *url, char *why, size_t why_bytes);

/* Applies a common option to cfg. Returns 1 when opt was a common option, 0 when it
 * is not, negative (after printing why on stderr) when its value is bad. */
int pea_cli_common(int opt, const char *arg, pea_node_config_t *cfg);

/* The end of a node's option switch (its default case): -h prints the usage (usage,
 * then more unless NULL) on stdout and gives exit code 0, anything else on stderr and 2. */
int pea_cli_usage(int opt, const char *usage, const char *more);
/* After the options: 0 when no argument is left, else prints "PROG: unexpected
 * argument 'X'" and the usage on stderr and gives exit code 2. */
int pea_cli_no_arguments(const char *prog, int argc, char **argv, const char *usage, const char *more);

/* A number option in [lo, hi] (the unit is the option's last word: --status-period-s,
 * s): 0, or -1 after printing "PROG: OPTION: expected a number in [lo, hi] UNIT, got 'X'". */
int pea_cli_number(const char *prog, const char *option, const char *arg, double lo, double hi, double *out);

/* --config files are read before every other option, so that the command line wins
 * whatever the order ("--duration-s 1 --config x.ini": 1 s even when x.ini sets
 * duration_s). pea_cli_configs runs getopt over argv for config_opt alone, calls
 * load(path, user) for each in order (and records it in sources), then resets getopt
 * for the node's own pass, which skips config_opt. 0, or load's first non-zero. */
#define PEA_CLI_MAX_CONFIGS 32
#define PEA_CLI_MAX_SETTINGS 32
typedef struct {
    const char *configs[PEA_CLI_MAX_CONFIGS]; /* the --config paths (argv's strings), in order */
    int n_configs;
    struct {
        const char *section, *key, *option;
    } set[PEA_CLI_MAX_SETTINGS];              /* keys the command line set, and by which option */
    int n_set;
} pea_cli_sources_t;
int pea_cli_configs(int argc, char **argv, const char *shortopts, const struct option *options, int config_opt,
                    int (*load)(const char *path, void *user), void *user, pea_cli_sources_t *sources);
/* Sets [section] key of a table from an option's argument, with the table's checks,
 * and records that the command line set it. 0, or -1 after printing why. */
int pea_cli_set(const char *prog, const char *option, const char *arg, const pea_ini_key_t *keys, size_t n_keys,
                const char *section, const char *key, void *base, pea_cli_sources_t *sources);
/* Prints "PROG: WHAT: why" on stderr with where the keys why names ("[section] key")
 * were set: "file:line" of the last config that sets each, or the option that did. */
void pea_cli_config_error(const char *prog, const char *what, const char *why, const pea_cli_sources_t *sources);

/* Every node's start-up, said once:
 * the node, or NULL after printing why on stderr (with the multicast-route hint); */
pea_node_t *pea_cli_create_node(const char *prog, const pea_node_config_t *cfg);
/* the signer/verifier from a key file (tools/keygen.sh, mode 0600), or NULL after
 * printing why; max_age_us as in pea_auth_config_t (0: no freshness check); */
pea_auth_t *pea_cli_auth_from_key_file(const char *prog, const char *key_file, int64_t max_age_us);
/* handler on SIGINT and SIGTERM (no SA_RESTART: blocking calls return EINTR). */
void pea_cli_on_stop_signals(void (*handler)(int));

#endif
