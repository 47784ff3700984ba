#include "pea_cli.h"

#include <arpa/inet.h>
#include <ctype.h>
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

int pea_cli_check_lcm_url(const char *url, char *why, size_t why_bytes)
{
    static const char udpm[] = "udpm://";
    if (strncmp(url, udpm, sizeof udpm - 1) != 0)
        return strstr(url, "://") ? 0 : (snprintf(why, why_bytes, "no provider:// (e.g. udpm://239.255.76.67:7667)"), -1);
    const char *network = url + sizeof udpm - 1;
    size_t network_len = strcspn(network, "?");
    char addr[64];
    size_t addr_len = strcspn(network, ":?");
    if (addr_len > 0) {
        struct in_addr in;
        snprintf(addr, sizeof addr, "%.*s", (int)(addr_len < sizeof addr ? addr_len : sizeof addr - 1), network);
        if (inet_pton(AF_INET, addr, &in) != 1)
            return snprintf(why, why_bytes, "'%s' is not an IPv4 address", addr), -1;
        if ((ntohl(in.s_addr) >> 28) != 0xE)
            return snprintf(why, why_bytes, "%s is not a multicast address (224.0.0.0 to 239.255.255.255)", addr), -1;
    }
    if (addr_len < network_len) {
        char *end;
        errno = 0;
        long port = strtol(network + addr_len + 1, &end, 10);
        if (end == network + addr_len + 1 || end != network + network_len || errno || port < 1 || port > 65535)
            return snprintf(why, why_bytes, "port '%.*s' is not in 1..65535", (int)(network_len - addr_len - 1),
                            network + addr_len + 1), -1;
    }
    const char *ttl = strstr(network + network_len, "ttl=");
    if (ttl && (ttl[-1] == '?' || ttl[-1] == '&')) {
        char *end;
        errno = 0;
        long v = strtol(ttl + 4, &end, 10);
        if (end == ttl + 4 || (*end && *end != '&') || errno || v < 0 || v > 255)
            return snprintf(why, why_bytes, "ttl must be 0..255"), -1;
    }
    return 0;
}

int pea_cli_common(int opt, const char *arg, pea_node_config_t *cfg)
{
    char why[160];
    cpu_set_t cpus;
    int64_t id;
    switch (opt) {
    case PEA_OPT_LCM_URL:
        if (pea_cli_check_lcm_url(arg, why, sizeof why) != 0) {
            fprintf(stderr, "--lcm-url: bad LCM URL '%s': %s\n", arg, why);
            return -1;
        }
        cfg->lcm_url = arg;
        return 1;
    case PEA_OPT_CHANNEL_PREFIX:
        if (strlen(arg) > PEA_CLI_CHANNEL_PREFIX_MAX) {
            fprintf(stderr, "--channel-prefix: '%s' is %zu characters, at most %d are possible: LCM drops "
                    "channel names longer than 63 bytes, and the longest is %sCONTROLLER_STATUS\n",
                    arg, strlen(arg), PEA_CLI_CHANNEL_PREFIX_MAX, arg);
            return -1;
        }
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
    const char *url = cfg->lcm_url ? cfg->lcm_url : getenv("LCM_DEFAULT_URL");
    char why[160];
    if (url && pea_cli_check_lcm_url(url, why, sizeof why) != 0) {
        fprintf(stderr, "%s: bad LCM URL '%s'%s: %s\n", prog, url, cfg->lcm_url ? "" : " (LCM_DEFAULT_URL)", why);
        return NULL;
    }
    pea_node_t *node = pea_node_create(cfg, why, sizeof why);
    if (!node)
        fprintf(stderr, "%s: cannot start LCM: %s; is there a multicast route? "
                        "(ip route add 224.0.0.0/4 dev lo; ./hil doctor checks)\n",
                prog, why);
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
    pea_auth_t *auth = pea_auth_create(&cfg, why, sizeof why);
    memset(key, 0, sizeof key); /* the handle holds its own copy */
    if (!auth)
        fprintf(stderr, "%s: cannot set up command authentication: %s\n", prog, why);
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

/* The unit an option's name ends with: "--status-period-s" gives "s". */
static const char *option_unit(const char *option)
{
    const char *dash = strrchr(option, '-');
    return dash && dash[1] && strlen(dash + 1) <= 3 ? dash + 1 : "";
}

int pea_cli_number(const char *prog, const char *option, const char *arg, double lo, double hi, double *out)
{
    double v;
    if (pea_parse_double(arg, &v) == 0 && v >= lo && v <= hi) {
        *out = v;
        return 0;
    }
    fprintf(stderr, "%s: %s: expected a number in [%g, %g] %s, got '%s'\n", prog, option, lo, hi,
            option_unit(option), arg);
    return -1;
}

int pea_cli_configs(int argc, char **argv, const char *shortopts, const struct option *options, int config_opt,
                    int (*load)(const char *path, void *user), void *user, pea_cli_sources_t *sources)
{
    int saved_opterr = opterr, opt, rc = 0;
    opterr = 0; /* the node's own pass reports bad options */
    while (rc == 0 && (opt = getopt_long(argc, argv, shortopts, options, NULL)) != -1) {
        if (opt != config_opt)
            continue;
        if (sources->n_configs == PEA_CLI_MAX_CONFIGS) {
            fprintf(stderr, "%s: more than %d --config files\n", argv[0], PEA_CLI_MAX_CONFIGS);
            rc = 2;
            break;
        }
        sources->configs[sources->n_configs++] = optarg;
        rc = load(optarg, user);
    }
    opterr = saved_opterr;
    optind = 0; /* glibc: 0 starts getopt afresh */
    return rc;
}

int pea_cli_set(const char *prog, const char *option, const char *arg, const pea_ini_key_t *keys, size_t n_keys,
                const char *section, const char *key, void *base, pea_cli_sources_t *sources)
{
    char why[400];
    if (pea_ini_set(keys, n_keys, section, key, arg, base, why, sizeof why) != 0) {
        fprintf(stderr, "%s: %s %s: %s\n", prog, option, arg, why);
        return -1;
    }
    for (int i = 0; i < sources->n_set; i++)
        if (strcmp(sources->set[i].section, section) == 0 && strcmp(sources->set[i].key, key) == 0) {
            sources->set[i].option = option;
            return 0;
        }
    if (sources->n_set < PEA_CLI_MAX_SETTINGS) {
        sources->set[sources->n_set].section = section;
        sources->set[sources->n_set].key = key;
        sources->set[sources->n_set++].option = option;
    }
    return 0;
}

/* Where [section] key was set: the option, else "file:line" of the last config that sets
 * it; "" when neither did (a default). */
static void origin_of(const pea_cli_sources_t *sources, const char *section, const char *key, char *where,
                      size_t where_bytes)
{
    where[0] = '\0';
    for (int i = 0; i < sources->n_set; i++)
        if (strcmp(sources->set[i].section, section) == 0 && strcmp(sources->set[i].key, key) == 0) {
            snprintf(where, where_bytes, "command line (%s)", sources->set[i].option);
            return;
        }
    for (int i = sources->n_configs; i-- > 0;) {
        int line = pea_ini_line_of(sources->configs[i], section, key);
        if (line > 0) {
            snprintf(where, where_bytes, "%s:%d", sources->configs[i], line);
            return;
        }
    }
}

void pea_cli_config_error(const char *prog, const char *what, const char *why, const pea_cli_sources_t *sources)
{
    char origins[1024] = "", first[600] = "", section[64] = "";
    int n_origins = 0;
    size_t used = 0;
    for (const char *p = why; *p;) {
        if (*p == '[') {
            size_t len = strspn(p + 1, "abcdefghijklmnopqrstuvwxyz_");
            if (p[1 + len] == ']' && len > 0 && len < sizeof section)
                snprintf(section, sizeof section, "%.*s", (int)len, p + 1);
            p += 1 + len;
            continue;
        }
        if (!(isalpha((unsigned char)*p) || *p == '_') || (p > why && (isalnum((unsigned char)p[-1]) || p[-1] == '_'))) {
            p++;
            continue;
        }
        size_t len = strspn(p, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_");
        char key[64], where[560];
        snprintf(key, sizeof key, "%.*s", (int)(len < sizeof key ? len : sizeof key - 1), p);
        p += len;
        if (!section[0] || !sources)
            continue;
        origin_of(sources, section, key, where, sizeof where);
        if (!where[0])
            continue;
        char entry[700];
        snprintf(entry, sizeof entry, "%s[%s] %s: %s", n_origins ? "; " : "", section, key, where);
        if (strstr(origins, entry + (n_origins ? 2 : 0)))
            continue; /* named twice */
        if (n_origins == 0)
            snprintf(first, sizeof first, "%s", where);
        if (used + strlen(entry) < sizeof origins) {
            memcpy(origins + used, entry, strlen(entry) + 1);
            used += strlen(entry);
        }
        n_origins++;
    }
    if (n_origins == 1)
        fprintf(stderr, "%s: %s: %s: %s\n", prog, first, what, why);
    else if (n_origins > 1)
        fprintf(stderr, "%s: %s: %s (set at %s)\n", prog, what, why, origins);
    else
        fprintf(stderr, "%s: %s: %s\n", prog, what, why);
}
