#include "pea_guard.h"

#include <stdio.h>
#include <string.h>
#include <sys/random.h>
#include <time.h>
#include <unistd.h>

void pea_guard_init(pea_guard_t *g, const pea_guard_config_t *cfg)
{
    memset(g, 0, sizeof *g);
    g->cfg = *cfg;
    pea_senders_init(&g->senders);
    g->last_event_us = INT64_MIN / 2;
}

int64_t pea_guard_rejected(const pea_guard_t *g)
{
    const pea_guard_stats_t *s = &g->stats;
    return s->unsigned_rejected + s->bad_mac + s->replayed + s->wrong_run + s->refused + s->too_many_senders;
}

bool pea_guard_second_sender(const pea_guard_t *g) { return g->second_sender; }

int64_t pea_guard_new_run_nonce(void)
{
    /* A nonce must be unique, not secret (it is published): never wait for the entropy
     * pool (a freshly booted VM may not fill it for tens of seconds); without it, the
     * clocks, the pid and a counter. */
    static uint64_t counter;
    uint64_t v = 0;
    if (getrandom(&v, sizeof v, GRND_NONBLOCK) != (ssize_t)sizeof v) {
        struct timespec wall, mono;
        clock_gettime(CLOCK_REALTIME, &wall);
        clock_gettime(CLOCK_MONOTONIC, &mono);
        v = ((uint64_t)wall.tv_sec * 1000000000u + (uint64_t)wall.tv_nsec) ^
            ((uint64_t)mono.tv_nsec << 20) ^ ((uint64_t)getpid() << 44) ^ (++counter * 0x9E3779B97F4A7C15u);
    }
    return v ? (int64_t)v : 1;
}

static int64_t be64_at(const uint8_t *p)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++)
        v = (v << 8) | p[i];
    return (int64_t)v;
}

/* At most one rejection event a second, with the counts so far. */
static void tell_rejection(pea_guard_t *g, const char *channel, const char *reason, int64_t sample_index)
{
    const int64_t now_us = pea_monotonic_us();
    if (!g->cfg.node || !g->cfg.reject_code || pea_guard_rejected(g) <= g->rejected_reported || now_us - g->last_event_us < 1000000)
        return;
    const pea_guard_stats_t *s = &g->stats;
    pea_node_event(g->cfg.node, PEA_SEV_WARNING, g->cfg.reject_code, sample_index,
                   "%s%s%s rejected (%s); so far %lld unsigned, %lld bad MAC, %lld replayed, %lld of another "
                   "run, %lld refused", channel, channel[0] ? " " : "", g->cfg.what, reason, (long long)s->unsigned_rejected,
                   (long long)s->bad_mac, (long long)s->replayed, (long long)s->wrong_run, (long long)s->refused);
    g->rejected_reported = pea_guard_rejected(g);
    g->last_event_us = now_us;
}

void pea_guard_refuse(pea_guard_t *g, const char *reason, int64_t sample_index)
{
    g->stats.refused++;
    tell_rejection(g, "", reason, sample_index);
}

static void follow_sender(pea_guard_t *g, const char *channel, const void *buf, int len, int64_t sample_index)
{
    int32_t source_id;
    int64_t epoch, seq;
    const pea_sender_lane_t *a = NULL, *b = NULL;
    if (!g->cfg.single_sender || !pea_senders_header(buf, len, &source_id, &epoch, &seq) ||
        !pea_senders_observe(&g->senders, source_id, epoch, seq, &a, &b) || g->second_sender)
        return;
    g->second_sender = true;
    if (g->cfg.node)
        pea_node_event(g->cfg.node, PEA_SEV_FATAL, "second_sender", sample_index,
                       "two senders on %s: source %d (epoch %lld, %lld messages, seq %lld) and source %d "
                       "(epoch %lld, %lld messages, seq %lld) both send; a channel with two %s senders "
                       "is not under control: fault",
                       channel, (int)a->source_id, (long long)a->epoch, (long long)a->messages,
                       (long long)a->last_seq, (int)b->source_id, (long long)b->epoch, (long long)b->messages,
                       (long long)b->last_seq, g->cfg.what);
}

int pea_guard_check(pea_guard_t *g, const char *channel, const void *buf, int len, int64_t sample_index)
{
    const pea_guard_config_t *c = &g->cfg;
    int rc = PEA_AUTH_OK;
    if (c->auth) {
        rc = pea_auth_verify(c->auth, channel, buf, len);
        if (rc == PEA_AUTH_E_SHORT || rc == PEA_AUTH_E_BAD_MAC || rc == PEA_AUTH_E_ARG) {
            g->stats.bad_mac++;
            tell_rejection(g, channel, pea_auth_result_name(rc), sample_index);
            return PEA_GUARD_REJECT;
        }
        if (rc == PEA_AUTH_E_UNSIGNED) {
            g->stats.unsigned_rejected++;
            tell_rejection(g, channel, "unsigned", sample_index);
            return PEA_GUARD_REJECT;
        }
    }
    /* The MAC is valid (or there is no key): is it for this run? */
    if (c->run_nonce && len >= PEA_AUTH_MIN_MESSAGE_BYTES + 8) {
        const int64_t nonce = be64_at((const uint8_t *)buf + len - PEA_AUTH_MAC_BYTES - 16);
        if (nonce != *c->run_nonce && (c->auth || nonce != 0)) {
            g->stats.wrong_run++;
            tell_rejection(g, channel, "another run's (a recording?)", sample_index);
            return PEA_GUARD_REJECT;
        }
    }
    /* This run's and authentic, though perhaps replayed: whose is it? A second sender
     * with the key shows here too, as a session the replay window rejects. */
    follow_sender(g, channel, buf, len, sample_index);
    pea_auth_stats_t before = {0}, after = {0};
    if (c->auth) {
        pea_auth_stats(c->auth, &before);
        rc = pea_auth_admit(c->auth, buf, len, pea_wall_us(), c->max_age_us);
        pea_auth_stats(c->auth, &after);
    }
    if (rc == PEA_AUTH_E_REPLAY) {
        g->stats.replayed++;
        tell_rejection(g, channel, "replayed", sample_index);
        return PEA_GUARD_REJECT;
    }
    if (rc == PEA_AUTH_E_FULL) {
        g->stats.too_many_senders++;
        tell_rejection(g, channel, "too many senders", sample_index);
        return PEA_GUARD_REJECT;
    }
    if (rc == PEA_AUTH_NEW_EPOCH) {
        g->stats.sessions++;
        int32_t source_id = 0;
        int64_t epoch = 0, seq = 0;
        if (after.restarts > before.restarts && c->node && pea_senders_header(buf, len, &source_id, &epoch, &seq))
            pea_node_event(c->node, PEA_SEV_WARNING, "sender_restarted", sample_index,
                           "%s: %s sender %d began a new signing session (it restarted); accepted", channel,
                           c->what, (int)source_id);
    }
    g->stats.accepted++;
    return PEA_GUARD_ACCEPT;
}
