/* can_vectors: the hand-written pack/unpack, exposed for check_dbc.py.
 *   can_vectors pack [fd]    < lines "MESSAGE sig=value ..."  -> lines "ID#HEX"
 *   can_vectors unpack [fd]  < lines "ID#HEX"                 -> lines "MESSAGE sig=value ..."
 * Values are printed with %.17g so the check compares exactly. Default config; with
 * "fd", [can] fd = true (config/can/bridge_fd.ini): frames are written and read in
 * candump's CAN FD form "ID##F" + HEX, F the flags nibble (1 = BRS). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "can_protocol.h"

static double field(const char *line, const char *name)
{
    char key[40];
    snprintf(key, sizeof key, " %s=", name);
    const char *p = strstr(line, key);
    return p ? strtod(p + strlen(key), NULL) : 0.0;
}

static void print_frame(const struct canfd_frame *f)
{
    if (f->flags & CANFD_FDF)
        printf("%03X##%X", f->can_id & CAN_SFF_MASK, f->flags & (CANFD_BRS | CANFD_ESI));
    else
        printf("%03X#", f->can_id & CAN_SFF_MASK);
    for (int i = 0; i < f->len; i++)
        printf("%02X", f->data[i]);
    printf("\n");
}

int main(int argc, char **argv)
{
    if (argc < 2 || argc > 3 || (strcmp(argv[1], "pack") != 0 && strcmp(argv[1], "unpack") != 0) ||
        (argc == 3 && strcmp(argv[2], "fd") != 0)) {
        fprintf(stderr, "usage: can_vectors pack|unpack [fd] < lines\n");
        return 2;
    }
    can_protocol_config_t cfg;
    can_protocol_config_default(&cfg);
    cfg.fd = argc == 3;
    can_protocol_builtin_layout(&cfg);
    const bool pack = strcmp(argv[1], "pack") == 0;
    char line[512];
    while (fgets(line, sizeof line, stdin)) {
        struct canfd_frame f;
        if (pack) {
            int rc = -1;
            if (strncmp(line, "SETPOINT ", 9) == 0) {
                can_setpoint_t m = {field(line, "Voltage"), (uint8_t)field(line, "Counter"), field(line, "Enable") > 0.5};
                rc = can_pack_setpoint(&cfg, &m, &f);
            } else if (strncmp(line, "SAMPLE ", 7) == 0) {
                can_sample_t m = {field(line, "Displacement"), (uint16_t)field(line, "Counter"),
                                  (uint8_t)field(line, "Status")};
                rc = can_pack_sample(&cfg, &m, &f);
            } else if (strncmp(line, "AMP_STATUS ", 11) == 0) {
                can_amp_status_t m = {field(line, "OutputVoltage"), (uint8_t)field(line, "Counter"),
                                      (uint8_t)field(line, "Faults")};
                rc = can_pack_amp_status(&cfg, &m, &f);
            } else if (strncmp(line, "AMP_HEARTBEAT ", 14) == 0 || strncmp(line, "SENSOR_HEARTBEAT ", 17) == 0) {
                can_heartbeat_t m = {(uint8_t)field(line, "State"), (uint8_t)field(line, "Counter"),
                                     (uint16_t)field(line, "Uptime")};
                rc = can_pack_heartbeat(&cfg, line[0] == 'A' ? CAN_MSG_AMP_HEARTBEAT : CAN_MSG_SENSOR_HEARTBEAT, &m, &f);
            }
            if (rc != 0)
                printf("REFUSED\n");
            else
                print_frame(&f);
            continue;
        }
        unsigned id;
        char hex[2 * CANFD_MAX_DLEN + 2] = {0};
        memset(&f, 0, sizeof f);
        const char *hash = strchr(line, '#');
        if (!hash || sscanf(line, "%x", &id) != 1)
            continue;
        if (hash[1] == '#') {   /* ID##F<hex>: CAN FD, flags nibble */
            unsigned flags;
            if (sscanf(hash + 2, "%1x%128s", &flags, hex) != 2)
                continue;
            f.flags = (uint8_t)(CANFD_FDF | flags);
        } else if (sscanf(hash + 1, "%128s", hex) != 1) {
            continue;
        }
        f.can_id = id;
        f.len = (uint8_t)(strlen(hex) / 2);
        for (int i = 0; i < f.len; i++) {
            unsigned byte;
            sscanf(hex + 2 * i, "%2x", &byte);
            f.data[i] = (uint8_t)byte;
        }
        can_setpoint_t sp;
        can_sample_t sa;
        can_amp_status_t am;
        can_heartbeat_t hb;
        switch (can_protocol_kind(&cfg, &f)) {
        case CAN_MSG_SETPOINT:
            can_unpack_setpoint(&cfg, &f, &sp);
            printf("SETPOINT Voltage=%.17g Counter=%u Enable=%d\n", sp.voltage_V, sp.counter, sp.enable);
            break;
        case CAN_MSG_SAMPLE:
            can_unpack_sample(&cfg, &f, &sa);
            printf("SAMPLE Displacement=%.17g Counter=%u Status=%u\n", sa.displacement_m, sa.counter, sa.status);
            break;
        case CAN_MSG_AMP_STATUS:
            can_unpack_amp_status(&cfg, &f, &am);
            printf("AMP_STATUS OutputVoltage=%.17g Counter=%u Faults=%u\n", am.output_V, am.counter, am.faults);
            break;
        case CAN_MSG_AMP_HEARTBEAT:
        case CAN_MSG_SENSOR_HEARTBEAT:
            can_unpack_heartbeat(&cfg, &f, &hb);
            printf("%s State=%u Counter=%u Uptime=%u\n", (id & 0xF) == 1 ? "AMP_HEARTBEAT" : "SENSOR_HEARTBEAT",
                   hb.state, hb.counter, hb.uptime_s);
            break;
        default:
            printf("UNKNOWN\n");
        }
    }
    return 0;
}
