/* controller_step: wall time of one control step, in-process, per law.
 *
 *   MPC (Np, Nc) = (6, 1): seed 004's horizons, median (target <= 10 us)
 *   MPC (Np, Nc) = (20, 5): p99 (target <= 100 us), with soft output bounds and a
 *                  reference that leaves them, so the ADMM path runs
 *   PID, and the feedforward inverses (Bouc-Wen, MPI, M(p)), median and p99
 * Each step is timed alone (clock_gettime, CLOCK_MONOTONIC; its own cost, measured
 * here too, is included); the machine may be shared, so read ratios, not digits. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "feedforward.h"
#include "mpc.h"
#include "pid.h"
#include "reference.h"

enum { N = 20000 };

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void report(const char *what, double *t, int n, const char *target)
{
    qsort(t, (size_t)n, sizeof *t, cmp);
    printf("  %-34s median %8.3f us   p99 %8.3f us   max %8.1f us   %s\n", what, t[n / 2], t[(int)(0.99 * n)],
           t[n - 1], target);
}

/* The APA230L at 1 kHz seen through a KPZ101-like driver (gain 15): an ARX(1,1) of
 * the kind tools/identify_from_log.py fits (a = 0.19, b = 1.24 um/V). */
static const double A1[1] = {0.19}, B1[1] = {1.24e-6 * 15.0}, C1[1] = {1.0};

static double mpc_bench(int np, int nc, bool soft, double *t, long long *admm, long long *at_max, int *max_it)
{
    mpc_config_t m;
    mpc_config_default(&m);
    m.n_state = 1;
    m.A = A1;
    m.B = B1;
    m.C = C1;
    m.prediction_horizon = np;
    m.control_horizon = nc;
    m.move_weight = nc > 1 ? 0.01 : 0.0;
    if (soft) {
        m.output_min = 0.0;
        m.output_max = 200e-6;
    }
    mpc_t *mpc = mpc_create(&m, NULL, 0);
    if (!mpc)
        return -1.0;
    double r[MPC_MAX_PREDICTION], u = 0.0, y = 0.0, x = 0.0;
    for (int k = 0; k < N; k++) {
        for (int i = 0; i < np; i++) {
            double s = (double)(k + i + 1) * 1e-3;
            /* 1 Hz sine 20-220 um, with 10 ms excursions to 240 um every 0.25 s */
            r[i] = 120e-6 - 100e-6 * cos(2.0 * M_PI * s) + (fmod(s, 0.25) < 0.01 ? 120e-6 : 0.0);
        }
        double t0 = now_us();
        mpc_step(mpc, y, r, &u);
        t[k] = now_us() - t0;
        mpc_info_t it;
        mpc_info(mpc, &it);
        *max_it = it.iterations > *max_it ? it.iterations : *max_it;
        x = A1[0] * x + B1[0] * u;
        y = x + 2e-6 * sin(0.37 * (double)k); /* a disturbance the model does not know */
    }
    mpc_info_t info;
    mpc_info(mpc, &info);
    *admm = info.admm_solves;
    *at_max = info.max_iteration_solves;
    mpc_destroy(mpc);
    return 0.0;
}

int main(void)
{
    double *t = malloc(N * sizeof *t);
    if (!t)
        return 1;
    printf("controller_step: %d steps per case\n", N);
    for (int k = 0; k < N; k++) {
        double t0 = now_us();
        t[k] = now_us() - t0;
    }
    report("clock_gettime pair (floor)", t, N, "");

    long long admm = 0, at_max = 0;
    int max_it = 0;
    mpc_bench(6, 1, false, t, &admm, &at_max, &max_it);
    report("MPC (6,1), input bounds", t, N, "");
    char target[96];
    mpc_bench(6, 1, true, t, &admm, &at_max, &max_it);
    qsort(t, N, sizeof *t, cmp); /* the verdict from this run's own median */
    double med = t[N / 2];
    snprintf(target, sizeof target, "target median <= 10 us: %s (%.2fx)", med <= 10.0 ? "met" : "MISSED",
             med / 10.0);
    report("MPC (6,1), + soft output bounds", t, N, target);
    printf("  %-34s %lld of %d solves by ADMM, %lld stopped at max_iterations, most iterations %d\n", "",
           admm, N, at_max, max_it);
    max_it = 0;
    mpc_bench(20, 5, true, t, &admm, &at_max, &max_it);
    qsort(t, N, sizeof *t, cmp);
    double p99 = t[(int)(0.99 * N)];
    snprintf(target, sizeof target, "target p99 <= 100 us: %s (%.2fx)", p99 <= 100.0 ? "met" : "MISSED",
             p99 / 100.0);
    report("MPC (20,5), soft output bounds", t, N, target);
    printf("  %-34s %lld of %d solves by ADMM, %lld stopped at max_iterations, most iterations %d\n", "",
           admm, N, at_max, max_it);
    max_it = 0;

    pid_config_t pc;
    pid_config_default(&pc);
    pc.kp_V_per_m = 3.3e4;
    pc.ki_V_per_m_s = 9.8e8;
    pc.kd_V_s_per_m = 1.0;
    pc.derivative_filter_s = 1e-4;
    pid_controller_t pid;
    pid_init(&pid, &pc);
    double acc = 0.0;
    for (int k = 0; k < N; k++) {
        double e = 1e-6 * sin(1e-3 * k);
        double t0 = now_us();
        acc += pid_step(&pid, e, 0.0).u_V;
        t[k] = now_us() - t0;
    }
    report("PID", t, N, "");

    const int models[] = {FEEDFORWARD_BOUC_WEN, FEEDFORWARD_MPI, FEEDFORWARD_MEMORY_PI};
    for (int mi = 0; mi < 3; mi++) {
        feedforward_config_t f;
        feedforward_config_default(&f);
        f.model = models[mi];
        /* timing only: seed-000 (docs/papers.md) Table 1 for Bouc-Wen; a 7-play, 3-dead-zone MPI and a
         * 4-level M(p) of the sizes identification produces for the APA230L */
        bouc_wen_params_apa230l(&f.bouc_wen);
        f.amplification = 11.5;
        f.pi.n_play = 7;
        for (int i = 0; i < 7; i++) {
            f.pi.play_threshold[i] = 150.0 * i / 7.0;
            f.pi.play_weight[i] = i ? 2e-7 : 1.2e-6;
        }
        f.pi.n_dead_zone = 3;
        for (int j = 0; j < 3; j++) {
            f.pi.dead_zone_threshold[j] = 70e-6 * j;
            f.pi.dead_zone_weight[j] = j ? -0.02 : 1.0;
        }
        f.memory_pi.n_level = 4;
        for (int i = 0; i < 4; i++) {
            f.memory_pi.threshold[i] = 150.0 * i / 4.0;
            f.memory_pi.level[i] = 1.4e-6 + 0.08e-6 * i;
        }
        char why[256];
        feedforward_t *ff = feedforward_create(&f, why, sizeof why);
        if (!ff) {
            printf("  %s: %s\n", feedforward_model_names[f.model], why);
            continue;
        }
        for (int k = 0; k < N; k++) {
            double s = k * 1e-4;
            reference_point_t r = {.r_m = 120e-6 - 100e-6 * cos(2.0 * M_PI * s)};
            double u;
            double t0 = now_us();
            feedforward_step(ff, &r, &u);
            t[k] = now_us() - t0;
            acc += u;
        }
        char what[64];
        snprintf(what, sizeof what, "FF %s", feedforward_model_names[f.model]);
        report(what, t, N, "");
        feedforward_destroy(ff);
    }
    printf("  (checksum %.3g)\n", acc);
    free(t);
    return 0;
}
