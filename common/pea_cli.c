#include "pea_cli.h"

#include <errno.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <unistd.h> /* optind */
#include <stdlib.h>
#include <string.h>

/* "0", "0,2", "1-3,5" -> set; 0, or -1 when it is not such a list. */
static int parse_cpu_list(const char *list, cpu_set_t *set)
{
    CPU_ZERO(set);
    const char *p = list;
    for (;;) {
        char *end;
        errno = 0;
        long first = strtol(p, &end, 10), last = first;
        if (end == p || errno || first < 0 || first >= CPU_SETSIZE)
            return -1;
        if (*end == '-') {
            p = end + 1;
            last = strtol(p, &end, 10);
            if (end == p || errno || last < first || last >= CPU_SETSIZE)
                return -1;
        }
        for (long cpu = first; cpu <= last; cpu++)
            CPU_SET((size_t)cpu, set);
        if (*end != ',')
            return *end == '\0' ? 0 : -1;
        p = end + 1;
    }
}

int pea_cli_common(int opt, const char *arg, pea_node_config_t *cfg)
{
    cpu_set_t cpus;
    int64_t id;
    switch (opt) {
    case PEA_OPT_LCM_URL:
        cfg->lcm_url = arg;
        return 1;
    case PEA_OPT_CHANNEL_PREFIX:
        cfg->channel_prefix = arg;
        return 1;
    case PEA_OPT_SOURCE_ID:
        if (pea_parse_int64(arg, &id) != 0 || id < 0 || id > INT32_MAX) {
            fprintf(stderr, "--source-id: expected an integer 0..%d, got '%s'\n", INT32_MAX, arg);
            return -1;
        }
        cfg->source_id = (int32_t)id;
        return 1;
    case PEA_OPT_BUSY_POLL:
        if (pea_parse_int64(arg, &id) != 0 || id < 0 || id > 10000000) {
            fprintf(stderr, "--busy-poll-us: expected microseconds 0..10000000, got '%s'\n", arg);
            return -1;
        }
        cfg->busy_poll_us = id;
        return 1;
    case PEA_OPT_CPU:
        if (parse_cpu_list(arg, &cpus) != 0) {
            fprintf(stderr, "--cpu: expected a list of cores like 0 or 0,2 or 1-3, got '%s'\n", arg);
            return -1;
        }
        if (sched_setaffinity(0, sizeof cpus, &cpus) != 0) {
            fprintf(stderr, "--cpu %s: %s (this machine has cores 0..%ld)\n", arg, strerror(errno),
                    sysconf(_SC_NPROCESSORS_CONF) - 1);
            return -1;
        }
        return 1;
    default:
        return 0;
    }
}

pea_node_t *pea_cli_create_node(const char *prog, const pea_node_config_t *cfg)
{
    int err = 0;
    pea_node_t *node = pea_node_create(cfg, &err);
    if (!node)
        fprintf(stderr, "%s: cannot start LCM (%s): error %d; is there a multicast route? "
                        "(ip route add 224.0.0.0/4 dev lo; ./hil doctor checks)\n",
                prog, cfg->lcm_url ? cfg->lcm_url : "default URL", err);
    return node;
}

pea_auth_t *pea_cli_auth_from_key_file(const char *prog, const char *key_file, int64_t max_age_us)
{
    char why[512];
    uint8_t key[PEA_AUTH_KEY_BYTES];
    if (pea_auth_key_load(key_file, key, why, sizeof why) != 0) {
        fprintf(stderr, "%s: %s\n", prog, why);
        return NULL;
    }
    pea_auth_config_t cfg;
    pea_auth_config_default(&cfg);
    cfg.key = key;
    cfg.max_age_us = max_age_us;
    int err = 0;
    pea_auth_t *auth = pea_auth_create(&cfg, &err);
    memset(key, 0, sizeof key); /* the handle holds its own copy */
    if (!auth)
        fprintf(stderr, "%s: cannot set up command authentication (%s)\n", prog, pea_auth_result_name(err));
    return auth;
}

void pea_cli_on_stop_signals(void (*handler)(int))
{
    struct sigaction sa = {.sa_handler = handler};
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
}

int pea_cli_usage(int opt, const char *usage, const char *more)
{
    FILE *out = opt == 'h' ? stdout : stderr;
    fputs(usage, out);
    if (more)
        fputs(more, out);
    return opt == 'h' ? 0 : 2;
}

int pea_cli_no_arguments(const char *prog, int argc, char **argv, const char *usage, const char *more)
{
    if (optind >= argc)
        return 0;
    fprintf(stderr, "%s: unexpected argument '%s'\n", prog, argv[optind]);
    return pea_cli_usage('?', usage, more);
}
