#include "pea_auth.h"

#include <errno.h>
#include <fcntl.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <sodium.h>

typedef struct {
    int64_t type_hash;   /* the message's LCM fingerprint (bytes 0..7) */
    int32_t source_id;
    int64_t epoch_us;
    int64_t seq;
} sender_t;

struct pea_auth {
    uint8_t key[PEA_AUTH_KEY_BYTES];
    int64_t epoch_us;
    int64_t max_age_us;
    sender_t senders[PEA_AUTH_MAX_SENDERS];
    int n_senders;
    pea_auth_stats_t stats;
};

static int64_t read_be64(const uint8_t *p)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++)
        v = (v << 8) | p[i];
    return (int64_t)v;
}

static int32_t read_be32(const uint8_t *p)
{
    return (int32_t)(((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | p[3]);
}

int pea_auth_key_load(const char *path, uint8_t key[PEA_AUTH_KEY_BYTES], char *why, size_t why_bytes)
{
    char text[160];
    ssize_t got = 0;
    struct stat st;
    int fd = -1;
    if (!path || !path[0]) {
        snprintf(why, why_bytes, "no key file given");
        return PEA_AUTH_E_KEY_FILE;
    }
    do
        fd = open(path, O_RDONLY | O_CLOEXEC);
    while (fd < 0 && errno == EINTR);
    if (fd < 0) {
        int e = errno;
        snprintf(why, why_bytes, "cannot open key file %s: %s (generate one with tools/keygen.sh %s)", path,
                 strerror(e), path);
        return PEA_AUTH_E_KEY_FILE;
    }
    /* The checks are on the open file (fstat), not the name: no race with a swap. */
    int rc = PEA_AUTH_E_KEY_FILE;
    if (fstat(fd, &st) != 0) {
        snprintf(why, why_bytes, "cannot stat key file %s: %s", path, strerror(errno));
        goto done;
    }
    if (!S_ISREG(st.st_mode)) {
        snprintf(why, why_bytes, "key file %s is not a regular file", path);
        goto done;
    }
    if (st.st_uid != geteuid()) {
        snprintf(why, why_bytes, "key file %s belongs to uid %ld, not to this user (uid %ld): refused "
                 "(chown it, or generate one with tools/keygen.sh)", path, (long)st.st_uid, (long)geteuid());
        goto done;
    }
    if (st.st_mode & 0077) {
        snprintf(why, why_bytes, "key file %s has mode %04o: group or others may read it; refused "
                 "(chmod 600 %s)", path, (unsigned)(st.st_mode & 07777), path);
        goto done;
    }
    size_t have = 0;
    while (have < sizeof text - 1) {
        got = read(fd, text + have, sizeof text - 1 - have);
        if (got < 0 && errno == EINTR)
            continue;
        if (got <= 0)
            break;
        have += (size_t)got;
    }
    if (got < 0) {
        snprintf(why, why_bytes, "cannot read key file %s: %s", path, strerror(errno));
        goto done;
    }
    text[have] = '\0';
    while (have > 0 && (text[have - 1] == '\n' || text[have - 1] == '\r' || text[have - 1] == ' '))
        text[--have] = '\0';
    size_t bin_len = 0;
    const char *end = NULL;
    if (have != 2 * PEA_AUTH_KEY_BYTES ||
        sodium_hex2bin(key, PEA_AUTH_KEY_BYTES, text, have, NULL, &bin_len, &end) != 0 ||
        bin_len != PEA_AUTH_KEY_BYTES || end != text + have) {
        snprintf(why, why_bytes, "key file %s: expected %d hexadecimal digits (tools/keygen.sh writes them)",
                 path, 2 * PEA_AUTH_KEY_BYTES);
        sodium_memzero(key, PEA_AUTH_KEY_BYTES);
        goto done;
    }
    rc = PEA_AUTH_OK;
done:
    sodium_memzero(text, sizeof text);
    close(fd);
    return rc;
}

void pea_auth_config_default(pea_auth_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
}

pea_auth_t *pea_auth_create(const pea_auth_config_t *cfg, char *why, size_t why_bytes)
{
    pea_auth_t *a = NULL;
    const char *problem = "a key, epoch_us >= 0 and max_age_us >= 0 are needed";
    if (!cfg || !cfg->key || cfg->epoch_us < 0 || cfg->max_age_us < 0)
        goto fail;
    problem = "libsodium could not be initialised";
    if (sodium_init() < 0)
        goto fail;
    problem = "out of memory";
    a = calloc(1, sizeof *a);
    if (!a)
        goto fail;
    memcpy(a->key, cfg->key, PEA_AUTH_KEY_BYTES);
    a->epoch_us = cfg->epoch_us ? cfg->epoch_us : pea_wall_us();
    a->max_age_us = cfg->max_age_us;
    return a;
fail:
    pea_auth_destroy(a);
    if (why && why_bytes > 0)
        snprintf(why, why_bytes, "pea_auth: %s", problem);
    return NULL;
}

void pea_auth_destroy(pea_auth_t *a)
{
    if (!a)
        return;
    sodium_memzero(a, sizeof *a);
    free(a);
}

int64_t pea_auth_epoch(const pea_auth_t *a) { return a->epoch_us; }
int64_t pea_auth_max_age_us(const pea_auth_t *a) { return a->max_age_us; }

static void compute_mac(const pea_auth_t *a, const char *channel, const uint8_t *buf, int len,
                        uint8_t mac[PEA_AUTH_MAC_BYTES])
{
    crypto_generichash_state h;
    crypto_generichash_init(&h, a->key, PEA_AUTH_KEY_BYTES, PEA_AUTH_MAC_BYTES);
    crypto_generichash_update(&h, (const unsigned char *)channel, strlen(channel) + 1); /* with its NUL */
    crypto_generichash_update(&h, buf, (unsigned long long)(len - PEA_AUTH_MAC_BYTES));
    crypto_generichash_final(&h, mac, PEA_AUTH_MAC_BYTES);
}

int pea_auth_sign(const pea_auth_t *a, const char *channel, void *buf, int len)
{
    if (!a || !channel || !buf)
        return PEA_AUTH_E_ARG;
    if (len < PEA_AUTH_MIN_MESSAGE_BYTES)
        return PEA_AUTH_E_SHORT;
    uint8_t *p = buf;
    compute_mac(a, channel, p, len, p + len - PEA_AUTH_MAC_BYTES);
    return PEA_AUTH_OK;
}

int pea_auth_verify(const pea_auth_t *a, const char *channel, const void *buf, int len)
{
    if (!a || !channel || !buf)
        return PEA_AUTH_E_ARG;
    if (len < PEA_AUTH_MIN_MESSAGE_BYTES)
        return PEA_AUTH_E_SHORT;
    const uint8_t *p = buf;
    const uint8_t *given = p + len - PEA_AUTH_MAC_BYTES;
    static const uint8_t zero[PEA_AUTH_MAC_BYTES];
    if (sodium_memcmp(given, zero, PEA_AUTH_MAC_BYTES) == 0)
        return PEA_AUTH_E_UNSIGNED;
    uint8_t mac[PEA_AUTH_MAC_BYTES];
    compute_mac(a, channel, p, len, mac);
    return crypto_verify_16(mac, given) == 0 ? PEA_AUTH_OK : PEA_AUTH_E_BAD_MAC;
}

int pea_auth_check(pea_auth_t *a, const char *channel, const void *buf, int len, int64_t now_us)
{
    return pea_auth_check_fresh(a, channel, buf, len, now_us, a ? a->max_age_us : 0);
}

int pea_auth_check_fresh(pea_auth_t *a, const char *channel, const void *buf, int len, int64_t now_us,
                         int64_t max_age_us)
{
    int rc = pea_auth_verify(a, channel, buf, len);
    if (rc == PEA_AUTH_E_ARG)
        return rc;
    if (rc != PEA_AUTH_OK) {
        if (rc == PEA_AUTH_E_SHORT)
            a->stats.too_short++;
        else if (rc == PEA_AUTH_E_UNSIGNED)
            a->stats.unsigned_rejected++;
        else
            a->stats.bad_mac++;
        return rc;
    }
    return pea_auth_admit(a, buf, len, now_us, max_age_us);
}

int pea_auth_admit(pea_auth_t *a, const void *buf, int len, int64_t now_us, int64_t max_age_us)
{
    int rc;
    if (!a || !buf || len < PEA_AUTH_MIN_MESSAGE_BYTES)
        return PEA_AUTH_E_ARG;
    const uint8_t *p = buf;
    const int64_t type_hash = read_be64(p);
    if (max_age_us > 0) {
        const int64_t age_us = now_us - read_be64(p + 8);
        if (age_us > max_age_us || age_us < -max_age_us) {
            a->stats.replayed++;
            return PEA_AUTH_E_REPLAY;
        }
    }
    const int64_t seq = read_be64(p + 16);
    const int32_t source_id = read_be32(p + 24);
    const int64_t epoch_us = read_be64(p + len - PEA_AUTH_MAC_BYTES - 8);
    int i = 0;
    while (i < a->n_senders && !(a->senders[i].type_hash == type_hash && a->senders[i].source_id == source_id))
        i++;
    if (i == a->n_senders) {
        if (a->n_senders == PEA_AUTH_MAX_SENDERS) {
            a->stats.too_many_senders++;
            return PEA_AUTH_E_FULL;
        }
        a->senders[i] = (sender_t){.type_hash = type_hash, .source_id = source_id, .epoch_us = epoch_us, .seq = seq};
        a->n_senders++;
        a->stats.accepted++;
        a->stats.new_epochs++;
        return PEA_AUTH_NEW_EPOCH;
    }
    sender_t *s = &a->senders[i];
    if (epoch_us < s->epoch_us || (epoch_us == s->epoch_us && seq <= s->seq)) {
        a->stats.replayed++;
        return PEA_AUTH_E_REPLAY;
    }
    rc = epoch_us > s->epoch_us ? PEA_AUTH_NEW_EPOCH : PEA_AUTH_OK;
    s->epoch_us = epoch_us;
    s->seq = seq;
    a->stats.accepted++;
    if (rc == PEA_AUTH_NEW_EPOCH) {
        a->stats.new_epochs++;
        a->stats.restarts++;
    }
    return rc;
}

void pea_auth_stats(const pea_auth_t *a, pea_auth_stats_t *stats) { *stats = a->stats; }

const char *pea_auth_result_name(int result)
{
    switch (result) {
    case PEA_AUTH_OK: return "ok";
    case PEA_AUTH_NEW_EPOCH: return "new_epoch";
    case PEA_AUTH_E_ARG: return "bad_argument";
    case PEA_AUTH_E_NOMEM: return "out_of_memory";
    case PEA_AUTH_E_KEY_FILE: return "key_file";
    case PEA_AUTH_E_SHORT: return "too_short";
    case PEA_AUTH_E_UNSIGNED: return "unsigned";
    case PEA_AUTH_E_BAD_MAC: return "bad_mac";
    case PEA_AUTH_E_REPLAY: return "replayed";
    case PEA_AUTH_E_FULL: return "too_many_senders";
    case PEA_AUTH_E_CRYPTO: return "crypto_init";
    default: return "unknown";
    }
}
