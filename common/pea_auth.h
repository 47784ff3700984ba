/* pea_auth: authenticated commands. LCM multicast accepts a datagram from anyone on
 * the LAN, so PEA_COMMAND and PEA_PARAM carry a keyed MAC and the receivers that
 * drive hardware (daq_bridge, plant_sim) accept only messages that are signed with
 * the rig's key and newer than the last one accepted from their sender.
 *
 * Wire form. A signable type ends with three int64 fields: auth_epoch, mac_0, mac_1
 * (command_t, param_t, sensor_t, event_t, heartbeat_t). The MAC is the last 16 bytes of the encoded message:
 *
 *   MAC = BLAKE2b-128(key, channel || 0x00 || encoded[0 .. len - 16))
 *
 * (libsodium crypto_generichash with a 32-byte key and crypto_generichash_BYTES_MIN
 * = 16 bytes of output; BLAKE2b is RFC 7693, keyed mode section 2.5, so Python's
 * hashlib.blake2b(data, key=key, digest_size=16) computes the same value). It covers
 * the LCM fingerprint (the type), utime, seq, source_id, every payload field and
 * auth_epoch, and the channel name (a command signed for one rig's prefix is not
 * valid on another's). A MAC of 16 zero bytes means "unsigned".
 *
 * Replay: per (type, source_id) the receiver keeps the newest accepted
 * (auth_epoch, seq) and accepts a message only when it is lexicographically newer.
 * auth_epoch is the sender's wall clock (us) when it started signing, so a restarted
 * sender (seq from 0 again) is accepted with a newer epoch and reported
 * (PEA_AUTH_NEW_EPOCH); a recorded message replayed later never is. Every type
 * starts utime, seq, source_id (lcmtypes/README.md), so utime is read at byte 8, seq
 * at byte 16 and source_id at byte 24 without decoding.
 *
 * Freshness: a receiver that has just (re)started has no window yet and would take
 * a recorded session as new. Where utime is the receiver's own wall clock (commands
 * answer a sensor sample it stamped: the bridge, plant_sim in real time) or a synced
 * wall clock (params), max_age_us > 0 also rejects a message whose utime is more
 * than max_age_us from now (counted as replayed). Lockstep utime is simulated time:
 * no freshness check there (a simulator drives no hardware).
 *
 * Key: 32 random bytes written as 64 hex digits in a file (tools/keygen.sh) that
 * must be a regular file owned by the user and readable by nobody else (mode 0600
 * or 0400); anything else is refused with the reason.
 *
 * Allocation only in pea_auth_create; sign, verify and check never allocate, print
 * or block. Return codes: 0 ok, positive informational, negative pea_auth_result_t. */
#ifndef PEA_AUTH_H
#define PEA_AUTH_H

#include <stddef.h>
#include <stdint.h>

#include "pea_node.h"

#define PEA_AUTH_KEY_BYTES 32
#define PEA_AUTH_MAC_BYTES 16
/* Distinct (type, source_id) pairs a receiver tracks; more valid senders than this
 * are refused (PEA_AUTH_E_FULL). Forged messages never reach the table. */
#define PEA_AUTH_MAX_SENDERS 32
/* fingerprint 8 + utime 8 + seq 8 + source_id 4, then auth_epoch 8 + MAC 16. */
#define PEA_AUTH_MIN_MESSAGE_BYTES 52

typedef enum {
    PEA_AUTH_OK = 0,
    PEA_AUTH_NEW_EPOCH = 1,   /* accepted: the first message of a sender (re)start */
    PEA_AUTH_E_ARG = -1,
    PEA_AUTH_E_NOMEM = -2,
    PEA_AUTH_E_KEY_FILE = -3, /* missing, unreadable, bad permissions or content */
    PEA_AUTH_E_SHORT = -4,    /* too short to be a signed message */
    PEA_AUTH_E_UNSIGNED = -5, /* MAC all zero */
    PEA_AUTH_E_BAD_MAC = -6,  /* altered, or signed with another key or for another channel */
    PEA_AUTH_E_REPLAY = -7,   /* valid MAC, but (epoch, seq) not newer than the last accepted,
                                 or utime older / newer than max_age_us */
    PEA_AUTH_E_FULL = -8,     /* valid, from more senders than PEA_AUTH_MAX_SENDERS */
    PEA_AUTH_E_CRYPTO = -9,   /* libsodium could not be initialised */
} pea_auth_result_t;

typedef struct {
    const uint8_t *key;  /* PEA_AUTH_KEY_BYTES; copied (and wiped at destroy) */
    int64_t epoch_us;    /* signing epoch; 0: the wall clock at create */
    int64_t max_age_us;  /* receiving: |now - utime| above this is rejected; 0: not checked */
} pea_auth_config_t;

/* What pea_auth_check decided, since create. */
typedef struct {
    int64_t accepted;
    int64_t new_epochs;  /* accepted messages that began a sender session */
    int64_t restarts;    /* ... of a sender already known: it restarted (or a second one has the key) */
    int64_t too_short;
    int64_t unsigned_rejected;
    int64_t bad_mac;
    int64_t replayed;    /* includes stale (max_age_us) */
    int64_t too_many_senders;
} pea_auth_stats_t;

typedef struct pea_auth pea_auth_t;

/* Reads a key file (see above). 0 ok; PEA_AUTH_E_KEY_FILE with a sentence in why
 * (what is wrong and how to fix it). */
int pea_auth_key_load(const char *path, uint8_t key[PEA_AUTH_KEY_BYTES], char *why, size_t why_bytes);

void pea_auth_config_default(pea_auth_config_t *cfg);
/* NULL on failure (no key, a negative time, libsodium, memory), with a one-line reason in
 * why (may be NULL). */
pea_auth_t *pea_auth_create(const pea_auth_config_t *cfg, char *why, size_t why_bytes);
void pea_auth_destroy(pea_auth_t *auth);

/* The epoch a sender puts in auth_epoch. */
int64_t pea_auth_epoch(const pea_auth_t *auth);
/* max_age_us of the configuration. */
int64_t pea_auth_max_age_us(const pea_auth_t *auth);

/* Writes the MAC into the last PEA_AUTH_MAC_BYTES of an encoded message (its
 * auth_epoch already set). 0 or PEA_AUTH_E_ARG / PEA_AUTH_E_SHORT. */
int pea_auth_sign(const pea_auth_t *auth, const char *channel, void *buf, int len);

/* The MAC alone, no state: 0, PEA_AUTH_E_SHORT, _UNSIGNED or _BAD_MAC. Constant time
 * in the MAC comparison. */
int pea_auth_verify(const pea_auth_t *auth, const char *channel, const void *buf, int len);

/* The receiver's whole decision: MAC, freshness (max_age_us, against now_us, wall
 * clock), then the replay window of the sender, counted in the stats. 0 or
 * PEA_AUTH_NEW_EPOCH: accept; negative: reject. Call it on the raw received bytes
 * after pea_wire has found them well formed, before using them. */
int pea_auth_check(pea_auth_t *auth, const char *channel, const void *buf, int len, int64_t now_us);

/* The same with the freshness bound given per call (a receiver checks channels whose
 * utime is a wall clock and channels whose utime is simulated time: 0). */
int pea_auth_check_fresh(pea_auth_t *auth, const char *channel, const void *buf, int len, int64_t now_us,
                         int64_t max_age_us);

/* The second half of the check alone, for a message pea_auth_verify passed (a
 * receiver that checks more between the two, pea_guard.h): freshness and the replay
 * window, counted in the stats. */
int pea_auth_admit(pea_auth_t *auth, const void *buf, int len, int64_t now_us, int64_t max_age_us);

void pea_auth_stats(const pea_auth_t *auth, pea_auth_stats_t *stats);

/* Short name of a result: "ok", "unsigned", "bad_mac", "replayed", ... */
const char *pea_auth_result_name(int result);

/* PEA_NODE_PUBLISH for a signable type: fills utime, seq, source_id and auth_epoch,
 * encodes, signs when auth is not NULL (else sends it unsigned: MAC zero), publishes.
 * No allocation. Evaluates to an int return code (pea_node_error_t). */
#define PEA_AUTH_PUBLISH(node, auth, ch, type, msg, utime_us)                               \
    __extension__({                                                                         \
        int pea_cap_;                                                                       \
        void *pea_buf_ = pea_node_buffer((node), (ch), &pea_cap_);                          \
        const pea_auth_t *pea_auth_ = (auth);                                               \
        (msg)->utime = (utime_us);                                                          \
        (msg)->seq = pea_node_next_seq((node), (ch));                                       \
        (msg)->source_id = pea_node_source_id(node);                                        \
        (msg)->auth_epoch = pea_auth_ ? pea_auth_epoch(pea_auth_) : 0;                      \
        (msg)->mac_0 = (msg)->mac_1 = 0;                                                    \
        int pea_n_ = type##_encode(pea_buf_, 0, pea_cap_, (msg));                           \
        if (pea_n_ > 0 && pea_auth_ &&                                                      \
            pea_auth_sign(pea_auth_, pea_node_channel((node), (ch)), pea_buf_, pea_n_) != 0) \
            pea_n_ = -1;                                                                    \
        pea_node_send((node), (ch), pea_n_);                                                \
    })

#endif
