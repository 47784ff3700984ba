/* bridge_emulator_speed: cost of one board_emulator tick (plant step + framing), in
 * process, no socket. board_emulator must finish a tick well inside the sample period
 * to keep its own clock. Usage: bench_bridge_emulator_speed [plant.ini ...]
 * Prints microseconds per tick at the default 1 kHz sample rate of config/can. */
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "emulator.h"
#include "plant_config.h"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    emulator_config_t cfg;
    memset(&cfg, 0, sizeof cfg);
    can_protocol_config_default(&cfg.can);
    plant_config_default(&cfg.plant);
    char why[512];
    for (int i = 1; i < argc; i++)
        if (plant_config_load(argv[i], &cfg.plant, why, sizeof why) != 0) {
            fprintf(stderr, "%s\n", why);
            return 2;
        }
    cfg.plant.sample_period_s = 1.0 / cfg.can.rate_Hz[CAN_MSG_SAMPLE];
    cfg.setpoint_timeout_s = 0.1;
    emulator_t *emu = emulator_create(&cfg, why, sizeof why);
    if (!emu) {
        fprintf(stderr, "emulator_create failed: %s\n", why);
        return 1;
    }
    const int n = 3000;
    struct canfd_frame out[EMULATOR_MAX_FRAMES], sp;
    double t0 = now_s();
    for (int k = 0; k < n; k++) {
        /* A 1 Hz, 0-150 V sine setpoint, as the loop would send. */
        const double u_V = 75.0 - 75.0 * __builtin_cos(2.0 * 3.141592653589793 * k / 1000.0);
        can_setpoint_t s = {.voltage_V = u_V, .counter = (uint8_t)k, .enable = true};
        can_pack_setpoint(&cfg.can, &s, &sp);
        emulator_on_frame(emu, &sp, 0);
        if (emulator_tick(emu, 0, false, out) < 0) {
            fprintf(stderr, "plant failed at tick %d\n", k);
            return 1;
        }
    }
    double dt = now_s() - t0;
    printf("board_emulator tick: %.1f us per %.0f us sample period (%.2f of it), %.1f CVODE steps per sample\n",
           1e6 * dt / n, 1e6 * cfg.plant.sample_period_s, dt / n / cfg.plant.sample_period_s,
           (double)emulator_plant_state(emu)->solver_steps / n);
    emulator_destroy(emu);
    return 0;
}
