/* The receivers' authentication path on network input, as daq_bridge, plant_sim and
 * the controller run it: pea_wire's check, then pea_auth_check (MAC, freshness,
 * replay window per sender) on the raw bytes, over a sequence of messages so the
 * sender table fills, rolls epochs and sees replays. The key is fixed (the seeds are
 * signed with it, so the fuzzer starts from accepted messages). Input: records of a
 * selector byte (bit 0: PEA_COMMAND or PEA_PARAM; bits 1-7: a clock step in ms), a
 * length byte, then that many bytes. Checks its promise too: an accepted message is
 * one whose MAC verifies. */
#include <stddef.h>
#include <stdint.h>

#include <pea/pea_command_t.h>
#include <pea/pea_param_t.h>

#include "pea_auth.h"
#include "pea_wire.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static uint8_t key[PEA_AUTH_KEY_BYTES]; /* 0x00, 0x01, ... 0x1f: make_corpus.py signs with it */
    for (int i = 0; i < PEA_AUTH_KEY_BYTES; i++)
        key[i] = (uint8_t)i;
    pea_auth_config_t cfg;
    pea_auth_config_default(&cfg);
    cfg.key = key;
    cfg.epoch_us = 1;
    cfg.max_age_us = 2000000;
    pea_auth_t *auth = pea_auth_create(&cfg, NULL, 0);
    if (!auth)
        __builtin_trap();
    int64_t now_us = 1700000000000000; /* make_corpus.py stamps its seeds at this time */
    size_t at = 0;
    while (at + 2 <= size) {
        const uint8_t sel = data[at], len_in = data[at + 1];
        at += 2;
        size_t len = len_in > size - at ? size - at : len_in;
        const uint8_t *msg = data + at;
        at += len;
        now_us += (int64_t)(sel >> 1) * 1000;
        const int is_param = sel & 1;
        const char *channel = is_param ? "PEA_PARAM" : "PEA_COMMAND";
        const int64_t hash = is_param ? __pea_param_t_get_hash() : __pea_command_t_get_hash();
        if (!pea_wire_is(msg, (int)len, hash))
            continue;
        const int rc = pea_auth_check(auth, channel, msg, (int)len, now_us);
        if (rc >= 0 && pea_auth_verify(auth, channel, msg, (int)len) != 0)
            __builtin_trap(); /* accepted without a valid MAC */
    }
    pea_auth_stats_t st;
    pea_auth_stats(auth, &st);
    pea_auth_destroy(auth);
    return 0;
}
