/* pea_udpm_filter: the kernel socket filter (classic BPF) of a node's udpm socket,
 * compiled from the channels it subscribed. Internal to pea_node's udpm transport.
 *
 * The program reads the datagram from its UDP header (an LC02 message: magic at byte 8,
 * seqno at 12, the channel and its NUL from 16). It accepts what is not LC02 (fragments
 * are judged by the node), and LC02 whose channel, NUL included, is one of `channels`;
 * it drops the rest, so a node is never woken for channels it does not read (its own
 * looped-back publishes among them). Each channel's length is checked before its bytes
 * are loaded, so a short datagram never aborts the program. */
#ifndef PEA_UDPM_FILTER_H
#define PEA_UDPM_FILTER_H

#include <linux/filter.h>
#include <stdbool.h>

#include "pea_node.h"

#define PEA_UDPM_FILTER_CHANNELS_MAX PEA_NODE_SUBSCRIPTIONS_MAX
#define PEA_UDPM_FILTER_MAX_INSNS \
    (3 + PEA_UDPM_FILTER_CHANNELS_MAX * (2 + 2 * (PEA_CHANNEL_NAME_MAX / 4 + 2) + 1) + 1)

/* Writes the program into prog and returns its length. n_channels at most
 * PEA_UDPM_FILTER_CHANNELS_MAX, each name shorter than PEA_CHANNEL_NAME_MAX; accept_all:
 * the program that accepts everything (a subscription to every channel, or to a
 * regex). Pure: no system call. */
int pea_udpm_filter_compile(const char *const *channels, int n_channels, bool accept_all,
                            struct sock_filter prog[PEA_UDPM_FILTER_MAX_INSNS]);

#endif
