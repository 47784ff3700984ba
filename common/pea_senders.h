/* pea_senders: who sends on a channel, from the header every pea message starts with
 * (seq, source_id) and, when signed, its auth_epoch. LCM gives no sender address, and
 * two controllers both say source_id 2, so a sender is a series ("lane"):
 *
 *  - signed (epoch != 0): one lane per (source_id, epoch); a seq not above the lane's
 *    last is a replay or a duplicate and changes nothing;
 *  - unsigned (epoch 0): a lane per run of seq a sender counts up, each message going
 *    to the lane of its source it continues most closely (last < seq <= last +
 *    PEA_SENDERS_MAX_GAP, the smallest step; a tie to the most recently active); one
 *    that continues none opens a new lane (a restart, seq from 0 again, or another
 *    sender).
 *
 * A restart leaves its old lane silent. Two senders alive at once show as a lane
 * that sends again after another lane of two or more messages sent since its own
 * last message: reported within the first three messages of the later sender (one
 * stray datagram is not a sender). No allocation. */
#ifndef PEA_SENDERS_H
#define PEA_SENDERS_H

#include <stdbool.h>
#include <stdint.h>

#define PEA_SENDERS_LANES 8
#define PEA_SENDERS_MAX_GAP 4096  /* seqs a lane may skip (lost datagrams) and still continue */

typedef struct {
    int32_t source_id;
    int64_t epoch;
    int64_t last_seq;
    int64_t created, updated;      /* message counts at opening and at the last message */
    int64_t messages;
} pea_sender_lane_t;

typedef struct {
    pea_sender_lane_t lane[PEA_SENDERS_LANES];
    int n_lanes;
    int64_t clock;                 /* messages observed */
} pea_senders_t;

void pea_senders_init(pea_senders_t *s);

/* Observes one message. Returns true when it shows two senders alive at once; *a and
 * *b (may be NULL) are then the two lanes. */
bool pea_senders_observe(pea_senders_t *s, int32_t source_id, int64_t epoch, int64_t seq,
                         const pea_sender_lane_t **a, const pea_sender_lane_t **b);

/* Reads seq (byte 16), source_id (byte 24) and auth_epoch (24 bytes before the end)
 * of an encoded message of a signable type (pea_auth.h). false: too short. */
bool pea_senders_header(const void *buf, int len, int32_t *source_id, int64_t *epoch, int64_t *seq);

#endif
