/* pea_guard: the one check a node runs on a received message before acting on it
 * (daq_bridge and plant_sim on commands, the controller on sensor samples, events
 * and params, the logger on run_complete, every node on the heartbeats of
 * --wait-for), so the rule and its reporting live here once:
 *
 *  - with a key (pea_auth): a valid MAC, newer than the last from its sender, and
 *    fresh when the channel's utime is a wall clock (max_age_us);
 *  - run binding (run_nonce set): the message's run_nonce, the int64 just before
 *    auth_epoch (command_t), must be the receiver's own run's. With a key it must
 *    match exactly; without one, 0 (a peer that does not know run nonces) passes and
 *    any other value is a recording of another run: refused. A fresh plant or bridge
 *    draws a new nonce, so no recording is ever accepted by a new run, whatever the
 *    clocks say;
 *  - one sender (single_sender): the (source_id, auth_epoch, seq) series that pass
 *    the above are followed (pea_senders.h); when two are alive at once (each sent
 *    again after the other did) the guard tells it once, by a second_sender event,
 *    and from then on pea_guard_second_sender is true: the caller goes to safe and
 *    ends the run as failed.
 *
 * Rejections are counted here by reason and told by an event (reject_code) at most
 * once a second. Embedded in its owner, no allocation; check never prints or blocks
 * beyond that rate-limited event. */
#ifndef PEA_GUARD_H
#define PEA_GUARD_H

#include <stdbool.h>
#include <stdint.h>

#include "pea_auth.h"
#include "pea_node.h"
#include "pea_senders.h"

typedef struct {
    pea_node_t *node;          /* publishes the events; NULL: none */
    pea_auth_t *auth;          /* NULL: unkeyed, no MAC required */
    const char *what;          /* in event texts: "command", "sensor sample", ... */
    const char *reject_code;   /* event code of rejections, e.g. "command_rejected"; NULL: none */
    int64_t max_age_us;        /* with a key: |wall clock - utime| above it is stale; 0: utime
                                  is not a wall clock (lockstep sensor samples) */
    const int64_t *run_nonce;  /* the receiver's current run nonce; NULL: not run-bound */
    bool single_sender;        /* the channel must have one sender: detect a second */
} pea_guard_config_t;

typedef struct {
    int64_t accepted;
    int64_t unsigned_rejected;
    int64_t bad_mac;           /* includes too short to carry a MAC */
    int64_t replayed;          /* not newer than the last from its sender, or stale */
    int64_t wrong_run;         /* run_nonce of another run: a recording, or a peer of another run */
    int64_t refused;           /* rejected by the caller (pea_guard_refuse), e.g. out of window */
    int64_t too_many_senders;
    int64_t sessions;          /* accepted messages that began a sender's signing session */
} pea_guard_stats_t;

typedef struct {
    pea_guard_config_t cfg;
    pea_guard_stats_t stats;
    pea_senders_t senders;
    bool second_sender;
    int64_t rejected_reported, last_event_us;
} pea_guard_t;

enum { PEA_GUARD_ACCEPT = 0, PEA_GUARD_REJECT = -1 };

void pea_guard_init(pea_guard_t *g, const pea_guard_config_t *cfg);

/* PEA_GUARD_ACCEPT or PEA_GUARD_REJECT for the raw bytes of a message pea_wire found
 * well formed; sample_index goes into the events. */
int pea_guard_check(pea_guard_t *g, const char *channel, const void *buf, int len, int64_t sample_index);

/* A rejection the caller decided (its own rule, e.g. a sample index out of window):
 * counted in stats.refused and told like the others, reason in the event. */
void pea_guard_refuse(pea_guard_t *g, const char *reason, int64_t sample_index);

/* True once two senders have been seen alive on the channel (single_sender). */
bool pea_guard_second_sender(const pea_guard_t *g);

/* A new run nonce: 64 random bits (getrandom, never waiting for entropy: then the
 * clocks, pid and a counter), never 0. */
int64_t pea_guard_new_run_nonce(void);

/* Rejections of every kind so far. */
int64_t pea_guard_rejected(const pea_guard_t *g);

#endif
