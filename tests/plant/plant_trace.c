/* plant_trace: runs the plant of an INI preset open loop on a fixed input with minor
 * loops, u(t) = 50 - 45 cos(2 pi t) + 5 sin(2 pi 9 t) [V] of the amplifier range
 * (scaled to max_V / 100), for 2 s, and prints t_s,va_V,h_m,stack_m per sample as CSV
 * for check_mpi.py. usage: plant_trace PRESET.ini exact|cvode */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant.h"
#include "plant_config.h"

int main(int argc, char **argv)
{
    if (argc != 3)
        return fprintf(stderr, "usage: plant_trace PRESET.ini exact|cvode\n"), 2;
    plant_config_t c;
    char why[256];
    plant_config_default(&c);
    if (plant_config_load(argv[1], &c, why, sizeof why) != 0)
        return fprintf(stderr, "%s\n", why), 2;
    c.mechanics = strcmp(argv[2], "cvode") == 0 ? PLANT_MECHANICS_CVODE : PLANT_MECHANICS_EXACT;
    plant_t *p = plant_create(&c, why, sizeof why);
    if (!p)
        return fprintf(stderr, "plant_create: %s\n", why), 1;
    printf("t_s,va_V,h_m,stack_m\n");
    const int n = (int)(2.0 / c.sample_period_s);
    const double scale = c.amplifier_max_V / 100.0;
    for (int k = 0; k < n; k++) {
        double t = k * c.sample_period_s;
        double u = scale * (50.0 - 45.0 * cos(2.0 * M_PI * t) + 5.0 * sin(2.0 * M_PI * 9.0 * t));
        if (plant_step(p, u) != PLANT_OK)
            return fprintf(stderr, "plant_step failed at %d\n", k), 1;
        const plant_state_t *st = plant_state(p);
        printf("%.9f,%.17g,%.17g,%.17g\n", st->t_s, st->amplifier_V, st->hysteresis_m, st->stack_m);
    }
    plant_destroy(p);
    return 0;
}
