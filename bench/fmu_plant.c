/* fmu_plant: the plant as an FMU (fmi/fmu_import, what plant_sim's [fmu] file steps)
 * against the built-in plant_t, in-process, the same run: the demo's PI loop on the
 * 1 Hz, 200 um sine of seed 000 at the preset's rate, best of three each; real-time
 * factors, their ratio, and the largest difference of the two positions (the FMU of
 * ./hil fmu is plant_t behind the FMI functions: 0 expected).
 * Usage: bench_fmu_plant PLANT.fmu ACTUATOR.ini (bench/fmu_plant.py exports the FMU). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmu_import.h"
#include "pid.h"
#include "plant.h"
#include "plant_config.h"
#include "reference.h"

enum { N_SAMPLES = 20000 };

static double wall_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* One closed-loop run; fmu NULL: the built-in plant. Wall seconds, or -1. */
static double run(const plant_config_t *cfg, const char *fmu_path, double *y_m)
{
    char why[1024];
    plant_t *plant = NULL;
    fmu_import_t *fmu = NULL;
    if (fmu_path)
        fmu = fmu_import_create(&(fmu_import_config_t){.path = fmu_path, .input = "u_V", .output = "measured_m",
                                                         .step_s = cfg->sample_period_s}, why, sizeof why);
    else
        plant = plant_create(cfg, why, sizeof why);
    if (!plant && !fmu)
        return fprintf(stderr, "fmu_plant: %s\n", why), -1.0;
    pid_config_t pc;
    pid_config_default(&pc);
    pc.kp_V_per_m = 3.3e4; /* the demo's gains (config/experiments/seed000_pi_demo.ini) */
    pc.ki_V_per_m_s = 9.8e8;
    pc.sample_period_s = cfg->sample_period_s;
    pid_controller_t pid;
    pid_init(&pid, &pc);
    reference_config_t ref;
    reference_config_default(&ref);
    double y = 0.0, r, dr, t0 = wall_s();
    int rc = 0;
    if (fmu)
        rc = fmu_import_output(fmu, &y);
    else
        y = plant_state(plant)->measured_m;
    for (int k = 0; k < N_SAMPLES && rc == 0; k++) {
        reference_eval(&ref, k * cfg->sample_period_s, &r, &dr);
        double u = fmin(fmax(pid_step(&pid, r - y, 0.0).u_V, 0.0), 150.0);
        if (fmu) {
            rc = fmu_import_step(fmu, k * cfg->sample_period_s, u, &y);
        } else {
            rc = plant_step(plant, u);
            y = plant_state(plant)->measured_m;
        }
        y_m[k] = y;
    }
    double elapsed = wall_s() - t0;
    if (rc != 0)
        fprintf(stderr, "fmu_plant: step failed: %s\n", fmu ? fmu_import_message(fmu) : "plant_step");
    fmu_import_destroy(fmu);
    plant_destroy(plant);
    return rc == 0 ? elapsed : -1.0;
}

int main(int argc, char **argv)
{
    if (argc != 3)
        return fprintf(stderr, "usage: bench_fmu_plant PLANT.fmu ACTUATOR.ini\n"), 2;
    plant_config_t cfg;
    plant_config_default(&cfg);
    char why[512];
    if (plant_config_load(argv[2], &cfg, why, sizeof why) != 0)
        return fprintf(stderr, "fmu_plant: %s\n", why), 2;
    static double y_builtin[N_SAMPLES], y_fmu[N_SAMPLES];
    double best[2] = {INFINITY, INFINITY};
    for (int i = 0; i < 3; i++) /* interleaved, so a busy moment hits both alike */
        for (int m = 0; m < 2; m++) {
            double s = run(&cfg, m ? argv[1] : NULL, m ? y_fmu : y_builtin);
            if (s < 0)
                return 1;
            best[m] = fmin(best[m], s);
        }
    double worst = 0.0;
    for (int k = 0; k < N_SAMPLES; k++)
        worst = fmax(worst, fabs(y_fmu[k] - y_builtin[k]));
    const double sim_s = N_SAMPLES * cfg.sample_period_s;
    const double rtf_builtin = sim_s / best[0], rtf_fmu = sim_s / best[1];
    printf("built-in plant_t: %d samples of %g s, real-time factor %.1fx (%.2f us/sample)\n", N_SAMPLES,
           cfg.sample_period_s, rtf_builtin, best[0] / N_SAMPLES * 1e6);
    printf("the same as an FMU (fmu_import): real-time factor %.1fx (%.2f us/sample), %.3fx the built-in's "
           "time; max |y_fmu - y_builtin| = %.3g m\n", rtf_fmu, best[1] / N_SAMPLES * 1e6, best[1] / best[0], worst);
    printf("summary: plant as FMU (plant_sim [fmu] file), in-process, closed loop | %.0fx real time, %.2fx the "
           "built-in plant's time (%.0fx, same run); outputs equal to %.2g m | >= 50x (the built-in plant's) | %s\n",
           rtf_fmu, best[1] / best[0], rtf_builtin, worst,
           rtf_fmu >= 50 ? "met" : "MISSED");
    return 0;
}
