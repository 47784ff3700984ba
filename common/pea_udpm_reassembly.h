/* pea_udpm_reassembly: LCM's fragmented (LC03) messages put back together, one at a
 * time, into a buffer allocated once. Internal to pea_node's udpm transport.
 *
 * liblcm sends fragment 0 (which carries the channel) first and the rest in order,
 * each starting where the one before ended. A message is complete only when its
 * fragments tiled it exactly; a fragment out of turn (duplicated, missing, reordered),
 * one not starting where the one before ended, or a last one leaving the message short
 * drops it (fragments_inconsistent): counting arrivals alone would complete a message
 * with holes of an earlier message's bytes. */
#ifndef PEA_UDPM_REASSEMBLY_H
#define PEA_UDPM_REASSEMBLY_H

#include <netinet/in.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "pea_node.h"
#include "pea_udpm_wire.h"

typedef struct {
    bool active;              /* a message is being reassembled */
    struct sockaddr_in from;  /* its sender */
    uint32_t seqno;           /* and LCM message number */
    uint32_t size_bytes;
    uint32_t received_bytes;  /* [0, received_bytes) of it are in */
    uint16_t fragments;
    uint16_t next_fragment;   /* the fragment that must come next */
    char channel[LCM_CHANNEL_MAX + 1];
    uint8_t *data;            /* max_bytes, allocated by _init */
    uint32_t max_bytes;
} pea_udpm_reassembly_t;

/* Allocates the buffer for messages of up to max_bytes. 0 ok, PEA_NODE_E_NOMEM. */
int pea_udpm_reassembly_init(pea_udpm_reassembly_t *r, uint32_t max_bytes);
/* Frees it; safe on a zeroed or half-initialised one. */
void pea_udpm_reassembly_free(pea_udpm_reassembly_t *r);

/* Whether a channel is wanted: a message on another is not reassembled at all. */
typedef bool (*pea_udpm_wanted_fn)(const void *ctx, const char *channel);

/* Takes one LC03 datagram (pkt, size bytes, from its sender). Returns true when it
 * completed a message: then r->channel, r->data and r->size_bytes hold it until the
 * next call. What is refused is counted in rx (bad, unsubscribed, fragments_dropped,
 * fragments_inconsistent). Never allocates. */
bool pea_udpm_reassembly_add(pea_udpm_reassembly_t *r, const uint8_t *pkt, size_t size,
                             const struct sockaddr_in *from, pea_udpm_wanted_fn wanted, const void *ctx,
                             pea_node_rx_stats_t *rx);

/* The channel at p (at most `left` bytes), NUL-terminated within LCM's limit; its
 * length, or -1. */
int pea_udpm_channel_length(const uint8_t *p, size_t left);

#endif
