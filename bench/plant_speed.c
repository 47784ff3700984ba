/* plant_speed: real-time factor of the plant core in-process (no LCM), driven by
 * the demo's PI loop so the solver sees the same inputs as in a closed-loop run.
 * Prints simulated seconds per wall second and CVODE steps per sample. */
#include <stdio.h>
#include <time.h>

#include "pid.h"
#include "plant.h"
#include "reference.h"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(void)
{
    plant_config_t cfg;
    plant_config_default(&cfg);
    int err;
    plant_t *plant = plant_create(&cfg, &err);
    if (!plant) {
        fprintf(stderr, "plant_create failed: %d\n", err);
        return 1;
    }
    pid_config_t pc;
    pid_config_default(&pc);
    pc.kp_V_per_m = 3.3e4;
    pc.ki_V_per_m_s = 9.8e8;
    pc.sample_period_s = cfg.sample_period_s;
    pid_controller_t pid;
    pid_init(&pid, &pc);
    reference_config_t ref;
    reference_config_default(&ref);
    const double duration_s = 2.0;
    const long n = (long)(duration_s / cfg.sample_period_s);
    double t0 = now_s();
    for (long k = 0; k < n; k++) {
        const plant_state_t *st = plant_state(plant);
        double r, dr;
        reference_eval(&ref, st->t_s, &r, &dr);
        pid_output_t out = pid_step(&pid, r - st->measured_m, 0.0);
        if (plant_step(plant, out.u_V) != 0) {
            fprintf(stderr, "plant_step failed at %ld\n", k);
            return 1;
        }
    }
    double wall_s = now_s() - t0;
    printf("plant in-process: %.2f s simulated at %.0f Hz in %.3f s wall: real-time factor %.1fx; "
           "%.2f CVODE steps per sample; %.2f us per sample\n",
           duration_s, 1.0 / cfg.sample_period_s, wall_s, duration_s / wall_s,
           (double)plant_state(plant)->solver_steps / (double)n, 1e6 * wall_s / (double)n);
    plant_destroy(plant);
    return 0;
}
