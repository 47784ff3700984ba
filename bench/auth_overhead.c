/* auth_overhead: what authenticating a command costs, per message, in-process.
 *
 *   encode       pea_command_t_encode alone (the unsigned publish path's work)
 *   encode+sign  the same plus pea_auth_sign (keyed BLAKE2b-128 over channel + 110 bytes)
 *   verify       pea_auth_verify (MAC recomputed, constant-time compare)
 *   check        pea_auth_check (verify + the per-sender replay window), on fresh seqs
 *   reject       pea_auth_check of a forged message (bad MAC): what a flood costs
 * Batches of B messages are timed (CLOCK_MONOTONIC) and divided by B, so the clock's
 * own cost is amortised; median and p99 over the batches. The machine may be shared:
 * read the ratios to encode, not the digits. usage: bench_auth_overhead [batches] */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <pea/pea_command_t.h>

#include "bench_stats.h"
#include "pea_auth.h"

enum { BATCH = 1000 };

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

typedef enum { ENCODE, ENCODE_SIGN, VERIFY, CHECK, REJECT, N_CASES } bench_case_t;
static const char *const names[N_CASES] = {"encode", "encode+sign", "verify", "check (verify+replay)",
                                           "reject forged"};

static volatile int sink;

int main(int argc, char **argv)
{
    int batches = argc > 1 ? atoi(argv[1]) : 2000;
    if (batches < 10)
        batches = 10;
    uint8_t key[PEA_AUTH_KEY_BYTES];
    for (int i = 0; i < PEA_AUTH_KEY_BYTES; i++)
        key[i] = (uint8_t)(i * 7 + 1);
    pea_auth_config_t cfg;
    pea_auth_config_default(&cfg);
    cfg.key = key;
    pea_auth_t *signer = pea_auth_create(&cfg, NULL, 0);
    pea_auth_t *rx = pea_auth_create(&cfg, NULL, 0);
    double *per_msg[N_CASES];
    for (int c = 0; c < N_CASES; c++)
        per_msg[c] = malloc(sizeof(double) * (size_t)batches);
    if (!signer || !rx) {
        fprintf(stderr, "bench_auth_overhead: pea_auth_create failed\n");
        return 1;
    }
    static uint8_t bufs[BATCH][256];
    int len = 0;
    pea_command_t m = {.source_id = 2, .n_voltages = 1, .voltage_V = {42.0}, .enable = 1,
                       .auth_epoch = pea_auth_epoch(signer)};
    int64_t seq = 0;
    for (int b = 0; b < batches; b++) {
        double t0 = now_ns();
        for (int i = 0; i < BATCH; i++) {
            m.seq = seq + i;
            m.sample_index = seq + i;
            len = pea_command_t_encode(bufs[i], 0, 256, &m);
        }
        double t1 = now_ns();
        for (int i = 0; i < BATCH; i++) {
            m.seq = seq + i;
            m.sample_index = seq + i;
            len = pea_command_t_encode(bufs[i], 0, 256, &m);
            pea_auth_sign(signer, "PEA_COMMAND", bufs[i], len);
        }
        double t2 = now_ns();
        int ok = 0;
        for (int i = 0; i < BATCH; i++)
            ok += pea_auth_verify(rx, "PEA_COMMAND", bufs[i], len) == 0;
        double t3 = now_ns();
        for (int i = 0; i < BATCH; i++)
            ok += pea_auth_check(rx, "PEA_COMMAND", bufs[i], len, 0) >= 0;
        double t4 = now_ns();
        for (int i = 0; i < BATCH; i++)
            bufs[i][40] ^= 1;
        double t5 = now_ns();
        for (int i = 0; i < BATCH; i++)
            ok += pea_auth_check(rx, "PEA_COMMAND", bufs[i], len, 0) >= 0;
        double t6 = now_ns();
        if (ok != 2 * BATCH) {
            fprintf(stderr, "bench_auth_overhead: %d accepted of %d (expected %d)\n", ok, 3 * BATCH, 2 * BATCH);
            return 1;
        }
        sink = ok;
        seq += BATCH;
        per_msg[ENCODE][b] = (t1 - t0) / BATCH;
        per_msg[ENCODE_SIGN][b] = (t2 - t1) / BATCH;
        per_msg[VERIFY][b] = (t3 - t2) / BATCH;
        per_msg[CHECK][b] = (t4 - t3) / BATCH;
        per_msg[REJECT][b] = (t6 - t5) / BATCH;
    }
    pea_auth_stats_t st;
    pea_auth_stats(rx, &st);
    printf("Command authentication cost per message: pea_command_t, %d bytes encoded (the MAC covers\n"
           "the channel and the first %d; it is the last 16), %d batches of %d; %lld accepted, %lld forged rejected\n",
           len, len - PEA_AUTH_MAC_BYTES, batches, BATCH, (long long)st.accepted, (long long)st.bad_mac);
    double med[N_CASES];
    for (int c = 0; c < N_CASES; c++) {
        bench_sort(per_msg[c], (size_t)batches);
        med[c] = bench_percentile(per_msg[c], (size_t)batches, 50);
    }
    printf("  %-24s %10s %10s %14s\n", "", "median ns", "p99 ns", "x encode");
    for (int c = 0; c < N_CASES; c++)
        printf("  %-24s %10.1f %10.1f %14.2f\n", names[c], med[c],
               bench_percentile(per_msg[c], (size_t)batches, 99), med[c] / med[ENCODE]);
    printf("  sign alone %.1f ns = %.2f x encode; sender + receiver %.1f ns per command\n",
           med[ENCODE_SIGN] - med[ENCODE], (med[ENCODE_SIGN] - med[ENCODE]) / med[ENCODE],
           med[ENCODE_SIGN] - med[ENCODE] + med[CHECK]);
    printf("  at 10 kHz that is %.3f %% of one core for signing and %.3f %% for checking\n",
           (med[ENCODE_SIGN] - med[ENCODE]) * 1e4 / 1e9 * 100, med[CHECK] * 1e4 / 1e9 * 100);
    for (int c = 0; c < N_CASES; c++)
        free(per_msg[c]);
    pea_auth_destroy(signer);
    pea_auth_destroy(rx);
    return 0;
}
