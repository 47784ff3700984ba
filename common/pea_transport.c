#include "pea_transport.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Copies url without its "pea_direct=0|1" argument, which sets *direct (a per-process
 * switch for comparisons and field diagnosis through every node's --lcm-url). */
static int strip_direct_option(const char *url, char *out, size_t out_size, bool *direct)
{
    if (strlen(url) >= out_size)
        return -1;
    const char *query = strchr(url, '?');
    size_t head = query ? (size_t)(query - url) : strlen(url);
    memcpy(out, url, head);
    out[head] = '\0';
    if (!query)
        return 0;
    char sep = '?';
    for (const char *arg = query + 1; *arg;) {
        size_t len = strcspn(arg, "&,");
        if (len > 0 && strncmp(arg, "pea_direct=", 11) == 0) {
            if (len != 12 || (arg[11] != '0' && arg[11] != '1'))
                return -1;
            *direct = arg[11] == '1';
        } else if (len > 0) {
            size_t at = strlen(out);
            out[at] = sep;
            memcpy(out + at + 1, arg, len);
            out[at + 1 + len] = '\0';
            sep = '&';
        }
        arg += len;
        if (*arg)
            arg++;
    }
    return 0;
}

int pea_transport_open(const pea_node_config_t *cfg, pea_transport_deliver_fn deliver, pea_transport_t *out)
{
    *out = (pea_transport_t){0};
    /* The URL as lcm_create(NULL) would resolve it, spelled out: a receive buffer size
     * is added to it, pea_direct= taken out of it (liblcm warns on unknown arguments). */
    const char *url = cfg->lcm_url;
    if (!url || !url[0])
        url = getenv("LCM_DEFAULT_URL");
    if (!url || !url[0])
        url = "udpm://239.255.76.67:7667";
    char url_buffer[512];
    bool direct = cfg->direct_receive;
    if (strip_direct_option(url, url_buffer, sizeof url_buffer, &direct) != 0)
        return PEA_NODE_E_ARG;
    size_t used = strlen(url_buffer);
    if (cfg->recv_buffer_bytes > 0 && strncmp(url_buffer, "udpm://", 7) == 0 &&
        !strstr(url_buffer, "recv_buf_size=")) {
        int n = snprintf(url_buffer + used, sizeof url_buffer - used, "%crecv_buf_size=%d",
                         strchr(url_buffer, '?') ? '&' : '?', cfg->recv_buffer_bytes);
        if (n < 0 || (size_t)n >= sizeof url_buffer - used)
            return PEA_NODE_E_LCM;
    }
    pea_udpm_params_t params;
    if (direct && pea_udpm_parse_url(url_buffer, &params) == 0)
        return pea_transport_udpm_create(cfg, url_buffer, &params, deliver, out);
    return pea_transport_lcm_create(cfg, url_buffer, deliver, out);
}

void pea_transport_close(pea_transport_t *t)
{
    if (t->vt)
        t->vt->destroy(t->impl);
    *t = (pea_transport_t){0};
}
