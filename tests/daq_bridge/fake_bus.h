/* The bridge's tests on a fake bus and a simulated clock (test_bridge.c and
 * canopen/test_canopen_master.c): what the bridge sent, the sensor messages and the
 * events it gave, and the bridge_io_t / bridge_output_t over them. */
#ifndef PEA_TEST_FAKE_BUS_H
#define PEA_TEST_FAKE_BUS_H

#include <stdbool.h>
#include <stdio.h>
#include <string.h>

#include "bridge.h"

typedef struct {
    int64_t now_us;
    struct canfd_frame sent[64];
    int n_sent;
    int refuse;                 /* send returns BRIDGE_TX_FULL while > 0 */
    pea_sensor_t sensor[8];
    int n_sensor;               /* the first 8 are kept */
    int n_sensor_total;         /* every sensor message */
    pea_sensor_t last_sensor;
    int index_not_next;         /* messages whose sample_index is not the previous + 1 */
    char codes[16][32];
    char texts[16][200];
    int sev[16];
    int n_events;
} fake_t;

static inline int64_t fake_now(void *ctx) { return ((fake_t *)ctx)->now_us; }
static inline int fake_send(void *ctx, const struct canfd_frame *f)
{
    fake_t *k = ctx;
    if (k->refuse > 0) {
        k->refuse--;
        return BRIDGE_TX_FULL;
    }
    if (k->n_sent < 64)
        k->sent[k->n_sent++] = *f;
    return BRIDGE_OK;
}
static inline void fake_sensor(void *ctx, pea_sensor_t *m)
{
    fake_t *k = ctx;
    if (k->n_sensor < 8)
        k->sensor[k->n_sensor++] = *m;
    if (k->n_sensor_total > 0 && m->sample_index != k->last_sensor.sample_index + 1)
        k->index_not_next++;
    k->n_sensor_total++;
    k->last_sensor = *m;
}
static inline void fake_event(void *ctx, int sev, const char *code, int64_t k_, const char *text)
{
    (void)k_;
    fake_t *k = ctx;
    if (k->n_events < 16) {
        snprintf(k->codes[k->n_events], sizeof k->codes[0], "%s", code);
        snprintf(k->texts[k->n_events], sizeof k->texts[0], "%s", text);
        k->sev[k->n_events++] = sev;
    }
}
/* The index of the first event with this code, or -1. */
static inline int fake_find_event(const fake_t *k, const char *code)
{
    for (int i = 0; i < k->n_events; i++)
        if (!strcmp(k->codes[i], code))
            return i;
    return -1;
}

/* A bridge on the fake bus: setup fills cfg before fake_bridge_start creates it. */
typedef struct {
    fake_t fake;
    bridge_t *b;
    bridge_config_t cfg;
} fx_t;

static inline bridge_t *fake_bridge_start(fx_t *x)
{
    bridge_io_t io = {.ctx = &x->fake, .now_us = fake_now, .send = fake_send};
    bridge_output_t out = {.ctx = &x->fake, .sensor = fake_sensor, .event = fake_event};
    return x->b = bridge_create(&x->cfg, &io, &out, NULL, 0);
}

#endif
