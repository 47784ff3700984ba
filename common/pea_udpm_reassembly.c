#include "pea_udpm_reassembly.h"

#include <stdlib.h>
#include <string.h>

int pea_udpm_reassembly_init(pea_udpm_reassembly_t *r, uint32_t max_bytes)
{
    memset(r, 0, sizeof *r);
    r->max_bytes = max_bytes;
    r->data = malloc(max_bytes ? max_bytes : 1);
    return r->data ? PEA_NODE_OK : PEA_NODE_E_NOMEM;
}

void pea_udpm_reassembly_free(pea_udpm_reassembly_t *r)
{
    free(r->data);
    r->data = NULL;
}

int pea_udpm_channel_length(const uint8_t *p, size_t left)
{
    size_t limit = left < LCM_CHANNEL_MAX + 1 ? left : LCM_CHANNEL_MAX + 1;
    const uint8_t *nul = memchr(p, 0, limit);
    return nul ? (int)(nul - p) : -1;
}

bool pea_udpm_reassembly_add(pea_udpm_reassembly_t *r, const uint8_t *pkt, size_t size,
                             const struct sockaddr_in *from, pea_udpm_wanted_fn wanted, const void *ctx,
                             pea_node_rx_stats_t *rx)
{
    if (size < LCM_LONG_HEADER_BYTES) {
        rx->bad++;
        return false;
    }
    const uint32_t seqno = pea_be32(pkt + 4), msg_bytes = pea_be32(pkt + 8), offset = pea_be32(pkt + 12);
    const uint16_t fragment_no = pea_be16(pkt + 16), fragments = pea_be16(pkt + 18);
    const uint8_t *data = pkt + LCM_LONG_HEADER_BYTES;
    size_t data_bytes = size - LCM_LONG_HEADER_BYTES;
    const bool same_message = r->active && r->seqno == seqno && r->from.sin_addr.s_addr == from->sin_addr.s_addr &&
                              r->from.sin_port == from->sin_port;
    if (same_message && fragment_no != r->next_fragment) {
        r->active = false; /* a duplicate, a gap or a reordering: a hole or an overlap */
        rx->fragments_inconsistent++;
        return false;
    }
    if (fragment_no == 0) {
        const int n = pea_udpm_channel_length(data, data_bytes);
        if (n < 0 || fragments == 0 || offset != 0) {
            rx->bad++;
            return false;
        }
        if (r->active)
            rx->fragments_dropped++; /* the previous message never completed */
        r->active = false;
        if (!wanted(ctx, (const char *)data)) {
            rx->unsubscribed++;
            return false;
        }
        if (msg_bytes > r->max_bytes) {
            rx->fragments_dropped++;
            return false;
        }
        memcpy(r->channel, data, (size_t)n + 1);
        data += n + 1;
        data_bytes -= (size_t)n + 1;
        r->active = true;
        r->from = *from;
        r->seqno = seqno;
        r->size_bytes = msg_bytes;
        r->fragments = fragments;
        r->next_fragment = 0;
        r->received_bytes = 0;
    } else if (!same_message) {
        return false; /* a fragment of a message not being reassembled (unsubscribed, or lost its start) */
    }
    if (msg_bytes != r->size_bytes || fragments != r->fragments || (uint64_t)offset + data_bytes > r->size_bytes) {
        r->active = false;
        rx->bad++;
        return false;
    }
    if (offset != r->received_bytes) {
        r->active = false;
        rx->fragments_inconsistent++;
        return false;
    }
    memcpy(r->data + offset, data, data_bytes);
    r->received_bytes += (uint32_t)data_bytes;
    if (++r->next_fragment < r->fragments)
        return false;
    r->active = false;
    if (r->received_bytes != r->size_bytes) {
        rx->fragments_inconsistent++;
        return false;
    }
    return true;
}
