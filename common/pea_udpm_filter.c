#include "pea_udpm_filter.h"

#include <stdint.h>
#include <string.h>

#include "pea_udpm_wire.h"

/* Words and halfwords load big-endian, as the bytes stand. */
int pea_udpm_filter_compile(const char *const *channels, int n_channels, bool accept_all,
                            struct sock_filter prog[PEA_UDPM_FILTER_MAX_INSNS])
{
    int n = 0;
    if (!accept_all) {
        prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_W | BPF_ABS, 8);
        prog[n++] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, LCM_MAGIC_SHORT, 1, 0);
        prog[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, 0xffffffffu);
    }
    for (int i = 0; i < n_channels && !accept_all; i++) {
        const uint8_t *c = (const uint8_t *)channels[i];
        const int bytes = (int)strlen(channels[i]) + 1; /* with its NUL */
        const int words = bytes / 4, rem = bytes % 4;
        const int block = 2 + 2 * words + (rem == 3 ? 4 : rem ? 2 : 0) + 1;
        const int start = n;
        /* jf of the instruction at n: to the next block, start + block */
#define JF_NEXT ((uint8_t)(start + block - (n + 1)))
        prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_W | BPF_LEN, 0);
        prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JGE | BPF_K, (uint32_t)(16 + bytes), 0, JF_NEXT);
        n++;
        int at = 0;
        for (int w = 0; w < words; w++, at += 4) {
            prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_W | BPF_ABS, (uint32_t)(16 + at));
            const uint32_t k = (uint32_t)c[at] << 24 | (uint32_t)c[at + 1] << 16 | (uint32_t)c[at + 2] << 8 | c[at + 3];
            prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, k, 0, JF_NEXT);
            n++;
        }
        if (rem >= 2) {
            prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_H | BPF_ABS, (uint32_t)(16 + at));
            prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, (uint32_t)c[at] << 8 | c[at + 1], 0,
                                                   JF_NEXT);
            n++;
            at += 2;
        }
        if (rem % 2) {
            prog[n++] = (struct sock_filter)BPF_STMT(BPF_LD | BPF_B | BPF_ABS, (uint32_t)(16 + at));
            prog[n] = (struct sock_filter)BPF_JUMP(BPF_JMP | BPF_JEQ | BPF_K, c[at], 0, JF_NEXT);
            n++;
        }
#undef JF_NEXT
        prog[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, 0xffffffffu);
    }
    const uint32_t last = n == 0 ? 0xffffffffu : 0; /* accept all, or drop what no block took */
    prog[n++] = (struct sock_filter)BPF_STMT(BPF_RET | BPF_K, last);
    return n;
}
