/* Command-line helpers shared by the node mains: the common options
 * (--lcm-url, --channel-prefix, --source-id, --busy-poll-us, --cpu) and strict number parsing. */
#ifndef PEA_CLI_H
#define PEA_CLI_H

#include <getopt.h>
#include <stdint.h>

#include "pea_auth.h"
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

/* Applies a common option to cfg. Returns 1 when opt was a common option, 0 when it
 * is not, negative (after printing why on stderr) when its value is bad. */
int pea_cli_common(int opt, const char *arg, pea_node_config_t *cfg);

/* The end of a node's option switch (its default case): -h prints the usage (usage,
 * then more unless NULL) on stdout and gives exit code 0, anything else on stderr and 2. */
int pea_cli_usage(int opt, const char *usage, const char *more);
/* After the options: 0 when no argument is left, else prints "PROG: unexpected
 * argument 'X'" and the usage on stderr and gives exit code 2. */
int pea_cli_no_arguments(const char *prog, int argc, char **argv, const char *usage, const char *more);


/* Every node's start-up, said once:
 * the node, or NULL after printing why on stderr (with the multicast-route hint); */
pea_node_t *pea_cli_create_node(const char *prog, const pea_node_config_t *cfg);
/* the signer/verifier from a key file (tools/keygen.sh, mode 0600), or NULL after
 * printing why; max_age_us as in pea_auth_config_t (0: no freshness check); */
pea_auth_t *pea_cli_auth_from_key_file(const char *prog, const char *key_file, int64_t max_age_us);
/* handler on SIGINT and SIGTERM (no SA_RESTART: blocking calls return EINTR). */
void pea_cli_on_stop_signals(void (*handler)(int));

#endif
