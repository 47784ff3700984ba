/* LCM's udpm wire format (liblcm lcm_udpm.c, udpm_util.h): the datagrams every LCM peer
 * reads and writes, big-endian headers. Internal to pea_node's udpm transport. */
#ifndef PEA_UDPM_WIRE_H
#define PEA_UDPM_WIRE_H

#include <stdint.h>

#define LCM_MAGIC_SHORT 0x4c433032u /* "LC02": header, channel NUL, payload */
#define LCM_MAGIC_LONG 0x4c433033u  /* "LC03": one fragment of a larger message */
#define LCM_SHORT_HEADER_BYTES 8    /* magic, seqno */
#define LCM_LONG_HEADER_BYTES 20    /* magic, seqno, size, offset, fragment no, count */
#define LCM_CHANNEL_MAX 63          /* LCM_MAX_CHANNEL_NAME_LENGTH */
#define UDP_DATAGRAM_MAX 65536
#define LCM_SHORT_MESSAGE_MAX_BYTES 65499 /* channel, NUL, payload; liblcm 1.5 udpm_util.h on Linux */

static inline uint32_t pea_be32(const uint8_t *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | (uint32_t)p[3];
}
static inline uint16_t pea_be16(const uint8_t *p) { return (uint16_t)(p[0] << 8 | p[1]); }
static inline void pea_put_be32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)(v >> 16);
    p[2] = (uint8_t)(v >> 8);
    p[3] = (uint8_t)v;
}

#endif
