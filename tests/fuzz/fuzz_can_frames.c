/* The bridge's receive path on arbitrary CAN frames: classification, every unpack,
 * and bridge_on_frame (counters, error frames, bus state, sample extension), fed
 * frame after frame, with commands and ticks in between, on a simulated clock. Each
 * input is a sequence of 14-byte records: id (4), dlc (1), data (8), action (1).
 * An input of 14 n + 1 bytes runs the bridge on CAN FD ([can] fd) instead: its first
 * byte is skipped and each record becomes a struct canfd_frame (len = dlc & 0x3f, at
 * most 8 bytes of data here; dlc bit 7 sets CANFD_FDF, bit 6 CANFD_BRS, so classic
 * frames on an FD bus come too). Both go through the same unpacks and bridge_on_frame. */
#include <stdint.h>
#include <string.h>

#include "bridge.h"

typedef struct {
    int64_t now_us;
} fake_t;

static int64_t fake_now(void *ctx) { return ((fake_t *)ctx)->now_us; }
static int fake_send(void *ctx, const struct canfd_frame *f)
{
    (void)f;
    return ((fake_t *)ctx)->now_us % 7 == 0 ? BRIDGE_TX_FULL : 0; /* now and then ENOBUFS */
}
static void fake_sensor(void *ctx, pea_sensor_t *msg) { (void)ctx; (void)msg; }
static void fake_event(void *ctx, int severity, const char *code, int64_t k, const char *text)
{
    (void)ctx; (void)severity; (void)code; (void)k; (void)text;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fake_t fake = {.now_us = 1000};
    bridge_config_t cfg;
    bridge_config_default(&cfg);
    const int fd = size % 14 == 1;
    cfg.can.fd = fd;
    can_protocol_builtin_layout(&cfg.can);
    bridge_io_t io = {.ctx = &fake, .now_us = fake_now, .send = fake_send};
    bridge_output_t out = {.ctx = &fake, .sensor = fake_sensor, .event = fake_event};
    bridge_t *b = bridge_create(&cfg, &io, &out, NULL, 0);
    if (!b)
        return 0;
    for (size_t at = fd; at + 14 <= size; at += 14) {
        uint8_t action = data[at + 13];
        can_setpoint_t sp;
        can_sample_t sa;
        can_amp_status_t am;
        can_heartbeat_t hb;
        struct canfd_frame f;
        memset(&f, 0, sizeof f);
        memcpy(&f.can_id, data + at, 4);
        if (fd) {
            f.len = data[at + 4] & 0x3f;
            f.flags = (uint8_t)((data[at + 4] & 0x80 ? CANFD_FDF : 0) | (data[at + 4] & 0x40 ? CANFD_BRS : 0));
        } else {
            f.len = data[at + 4] > CAN_MAX_DLEN ? CAN_MAX_DLEN : data[at + 4];   /* as SocketCAN delivers */
        }
        memcpy(f.data, data + at + 5, 8);
        can_protocol_kind(&cfg.can, &f);
        can_unpack_setpoint(&cfg.can, &f, &sp);
        can_unpack_sample(&cfg.can, &f, &sa);
        can_unpack_amp_status(&cfg.can, &f, &am);
        can_unpack_heartbeat(&cfg.can, &f, &hb);
        bridge_on_frame(b, &f, fake.now_us);
        fake.now_us += action & 0x0f ? 1000 : 100000; /* sometimes a long silence */
        if (action & 0x10)
            bridge_on_command(b, (double)(int8_t)data[at + 5] * 2.0, action & 0x20);
        if (action & 0x40)
            bridge_arm(b, action & 0x80);
        bridge_tick(b);
    }
    bridge_destroy(b);
    return 0;
}
