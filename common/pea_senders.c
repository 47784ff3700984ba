#include "pea_senders.h"

#include <stdint.h>
#include <string.h>

#include "pea_auth.h"

void pea_senders_init(pea_senders_t *s) { memset(s, 0, sizeof *s); }

static int64_t be64(const uint8_t *p)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++)
        v = (v << 8) | p[i];
    return (int64_t)v;
}

bool pea_senders_header(const void *buf, int len, int32_t *source_id, int64_t *epoch, int64_t *seq)
{
    const uint8_t *p = buf;
    if (!buf || len < PEA_AUTH_MIN_MESSAGE_BYTES)
        return false;
    *seq = be64(p + 16);
    *source_id = (int32_t)(((uint32_t)p[24] << 24) | ((uint32_t)p[25] << 16) | ((uint32_t)p[26] << 8) | p[27]);
    *epoch = be64(p + len - PEA_AUTH_MAC_BYTES - 8);
    return true;
}

/* The lane the message continues, -1 none; *repeat when it is a signed lane's old seq. */
static int find_lane(const pea_senders_t *s, int32_t source_id, int64_t epoch, int64_t seq, bool *repeat)
{
    int best = -1;
    *repeat = false;
    for (int i = 0; i < s->n_lanes; i++) {
        const pea_sender_lane_t *l = &s->lane[i];
        if (l->source_id != source_id || l->epoch != epoch)
            continue;
        if (epoch != 0) { /* one lane per signing session */
            *repeat = seq <= l->last_seq;
            return *repeat ? -1 : i;
        }
        const int64_t gap = seq - l->last_seq;
        if (gap <= 0 || gap > PEA_SENDERS_MAX_GAP)
            continue;
        const int64_t best_gap = best < 0 ? INT64_MAX : seq - s->lane[best].last_seq;
        if (gap < best_gap || (gap == best_gap && l->updated > s->lane[best].updated))
            best = i;
    }
    return best;
}

bool pea_senders_observe(pea_senders_t *s, int32_t source_id, int64_t epoch, int64_t seq,
                         const pea_sender_lane_t **a, const pea_sender_lane_t **b)
{
    bool repeat;
    const int64_t now = ++s->clock;
    int i = find_lane(s, source_id, epoch, seq, &repeat);
    if (repeat)
        return false;
    if (i < 0) { /* a new series: a start, a restart, or another sender */
        if (s->n_lanes < PEA_SENDERS_LANES) {
            i = s->n_lanes++;
        } else {
            i = 0;
            for (int j = 1; j < s->n_lanes; j++)
                if (s->lane[j].updated < s->lane[i].updated)
                    i = j;
        }
        s->lane[i] = (pea_sender_lane_t){.source_id = source_id, .epoch = epoch, .last_seq = seq,
                                         .created = now, .updated = now, .messages = 1};
        return false;
    }
    pea_sender_lane_t *x = &s->lane[i];
    const int64_t previous = x->updated;
    x->last_seq = seq;
    x->updated = now;
    x->messages++;
    /* Another lane sent since x's last message: both alive. A lane of one message is a
     * stray datagram (counted by the receiver's other checks), not yet a sender. */
    for (int j = 0; j < s->n_lanes; j++)
        if (j != i && s->lane[j].updated > previous && s->lane[j].messages >= 2) {
            if (a)
                *a = &s->lane[j];
            if (b)
                *b = x;
            return true;
        }
    return false;
}
