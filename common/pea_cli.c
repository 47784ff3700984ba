#include "pea_cli.h"

#include <stdio.h>
#include <stdlib.h>

int pea_cli_common(int opt, const char *arg, pea_node_config_t *cfg)
{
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
    default:
        return 0;
    }
}
