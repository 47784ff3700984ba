/* lstm_mpc: the wall time of one step of the MPC over seed 004's LSTM NARX network
 * (controller/mpc_lstm, docs/papers.md seed 004: Np 6, Nc 1; and larger Nc) against the
 * 1 ms sample period, in-process on the CVODE plant (PK4FYC2 preset) tracking seed 004's
 * 0.1 Hz triangle. The search does a fixed amount of work per step (mpc_lstm.h: the
 * rollouts per step depend on Nc, grid_points, zoom_levels and sweeps, not on the
 * weights), so a network of random weights of the given sizes times the same as a
 * trained one; --weights times a trained file instead.
 *
 *   bench_lstm_mpc --plant INI [--net D1,D2:H ...] [--nc N ...] [--weights FILE]
 *                  [--samples N] [--budget-us US]
 * Defaults: --net 200,200:100 (seed 004), 64,64:32, 32,32:16, 16,16:8, --nc 1 --nc 3,
 * 3000 samples, budget 1000 us. Prints per case the median, p99 and max step time, the
 * rollouts per step, and a "summary:" line per case for ./hil bench. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "bench_stats.h"
#include "lstm_narx.h"
#include "mpc_lstm.h"
#include "plant.h"
#include "plant_config.h"
#include "reference.h"

#define MAX_CASES 8

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
}

/* xorshift64 and Box-Muller: random weights, reproducible */
static uint64_t rng_state = 0x9e3779b97f4a7c15ULL;
static double uniform01(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return ((double)(rng_state >> 11) + 0.5) / 9007199254740992.0;
}
static double normal(void)
{
    return sqrt(-2.0 * log(uniform01())) * cos(6.283185307179586 * uniform01());
}

static void write_values(FILE *f, long n, double sd)
{
    for (long i = 0; i < n; i++)
        fprintf(f, "%.17g%c", sd * normal(), i + 1 == n ? '\n' : ' ');
}

/* A weights file of lstm_narx.h's format with random weights of the given sizes. */
static int write_random_net(const char *path, const int *dense, int n_dense, int units)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    fprintf(f, "lstm_narx 1\nsample_period_s 0.001\ninputs 3\ndense_layers %d\ndense_sizes", n_dense);
    for (int l = 0; l < n_dense; l++)
        fprintf(f, " %d", dense[l]);
    /* the inputs' scales of the identification data: 0-150 V, ~ +-40 um/s .. 4 mm/s */
    fprintf(f, "\nlstm_units %d\ninput_mean 75 0 20e-6\ninput_scale 43 4e-3 11e-6\noutput_mean 0\noutput_scale 4e-8\n", units);
    int prev = 3;
    for (int l = 0; l < n_dense; l++) {
        fprintf(f, "W %d\n", l + 1);
        write_values(f, (long)dense[l] * prev, 1.0 / sqrt(prev));
        fprintf(f, "b %d ", l + 1);
        write_values(f, dense[l], 0.0);
        prev = dense[l];
    }
    fprintf(f, "lstm_W\n");
    write_values(f, 4L * units * prev, 1.0 / sqrt(units));
    fprintf(f, "lstm_U\n");
    write_values(f, 4L * units * units, 1.0 / sqrt(units));
    fprintf(f, "lstm_b ");
    write_values(f, 4L * units, 0.0);
    fprintf(f, "out_W ");
    write_values(f, units, 1.0 / sqrt(units));
    fprintf(f, "out_b 0\n");
    return fclose(f) == 0 ? 0 : -1;
}

/* One case: the MPC in closed loop for `samples`; 0 ok. */
static int run_case(const char *plant_ini, const char *weights, const char *label, int nc, long samples,
                    double budget_us)
{
    char why[512] = "";
    plant_config_t pc;
    plant_config_default(&pc);
    if (plant_config_load(plant_ini, &pc, why, sizeof why) != 0) {
        fprintf(stderr, "lstm_mpc: %s\n", why);
        return -1;
    }
    reference_config_t rc;
    reference_config_default(&rc);
    rc.kind = REFERENCE_TRIANGLE; /* seed 004: 0.1 Hz, 1.4-38 um */
    rc.min_m = 1.4e-6;
    rc.max_m = 38e-6;
    rc.frequency_Hz = 0.1;
    mpc_lstm_config_t mc;
    mpc_lstm_config_default(&mc);
    mc.control_horizon = nc;
    mc.base.max_move = 1.0; /* as the seed004_lstm_mpc experiments */
    mc.base.output_min = 0.0;
    mc.base.output_max = 40e-6;
    lstm_narx_config_t lc;
    lstm_narx_config_default(&lc);
    snprintf(lc.weights_file, sizeof lc.weights_file, "%s", weights);
    lc.max_batch = mc.base.grid_points;
    plant_t *plant = plant_create(&pc, why, sizeof why);
    reference_t *ref = plant ? reference_create(&rc, why, sizeof why) : NULL;
    lstm_narx_t *net = ref ? lstm_narx_create(&lc, why, sizeof why) : NULL;
    mpc_lstm_t *mpc = net ? mpc_lstm_create(&mc, net, why, sizeof why) : NULL;
    double *t_us = calloc((size_t)samples, sizeof *t_us);
    int ok = -1;
    if (!mpc || !t_us) {
        fprintf(stderr, "lstm_mpc: %s\n", why[0] ? why : "out of memory");
        goto done;
    }
    lstm_narx_info_t ni;
    lstm_narx_get_info(net, &ni);
    const double Ts = 1e-3;
    double y = plant_state(plant)->measured_m;
    mpc_lstm_reset(mpc, y, 0.0);
    long evaluations = 0;
    for (long k = 0; k < samples; k++) {
        double r[MPC_NARX_MAX_PREDICTION], v = 0.0;
        for (int i = 0; i < mc.base.prediction_horizon; i++)
            r[i] = reference_sample(ref, (double)(k + i + 1) * Ts).r_m;
        const double t0 = now_us();
        if (mpc_lstm_step(mpc, y, r, &v) != MPC_NARX_OK) {
            fprintf(stderr, "lstm_mpc: step refused at sample %ld\n", k);
            goto done;
        }
        t_us[k] = now_us() - t0;
        mpc_narx_info_t info;
        mpc_lstm_info(mpc, &info);
        evaluations += info.evaluations;
        if (plant_step(plant, mc.base.input_gain * v) != PLANT_OK) {
            fprintf(stderr, "lstm_mpc: plant_step failed at sample %ld\n", k);
            goto done;
        }
        y = plant_state(plant)->measured_m;
    }
    bench_sort(t_us, (size_t)samples);
    const double med = bench_percentile(t_us, (size_t)samples, 50), p99 = bench_percentile(t_us, (size_t)samples, 99);
    printf("  %-34s Np %d Nc %d: %ld parameters, %.1f rollouts/step; step median %8.1f us  p99 %8.1f us  "
           "max %8.1f us\n",
           label, mc.base.prediction_horizon, nc, ni.parameters, (double)evaluations / (double)samples, med, p99,
           t_us[samples - 1]);
    printf("summary: LSTM NARX MPC step (%s, Np %d, Nc %d), p99 | %.0f us (median %.0f us; %.1fx the budget) | "
           "<= %.0f us | %s\n",
           label, mc.base.prediction_horizon, nc, p99, med, p99 / budget_us, budget_us,
           p99 <= budget_us ? "met" : "MISSED");
    ok = 0;
done:
    free(t_us);
    mpc_lstm_destroy(mpc);
    lstm_narx_destroy(net);
    reference_destroy(ref);
    plant_destroy(plant);
    return ok;
}

static int usage(const char *argv0)
{
    fprintf(stderr,
            "usage: %s --plant INI [--net D1,D2:H ...] [--nc N ...] [--weights FILE] [--samples N]\n"
            "          [--budget-us US]\n"
            "  --net      dense widths and LSTM units of a random network (repeatable; default\n"
            "             200,200:100 (seed 004), 64,64:32, 32,32:16, 16,16:8)\n"
            "  --nc       control horizons (repeatable; default 1 (seed 004) and 3)\n"
            "  --weights  a trained weights file (tools/train_lstm_narx.py) instead of random ones\n"
            "  --samples  MPC steps per case (default 3000); --budget-us the target (default 1000)\n",
            argv0);
    return 2;
}

int main(int argc, char **argv)
{
    const char *plant_ini = NULL, *weights = NULL, *nets[MAX_CASES];
    int n_nets = 0, ncs[MAX_CASES], n_ncs = 0;
    long samples = 3000;
    double budget_us = 1000.0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h"))
            return usage(argv[0]), 0;
        if (!v)
            return usage(argv[0]);
        if (!strcmp(a, "--plant"))
            plant_ini = v;
        else if (!strcmp(a, "--weights"))
            weights = v;
        else if (!strcmp(a, "--net") && n_nets < MAX_CASES)
            nets[n_nets++] = v;
        else if (!strcmp(a, "--nc") && n_ncs < MAX_CASES)
            ncs[n_ncs++] = atoi(v);
        else if (!strcmp(a, "--samples"))
            samples = atol(v);
        else if (!strcmp(a, "--budget-us"))
            budget_us = atof(v);
        else
            return usage(argv[0]);
        i++;
    }
    if (!plant_ini || samples < 10 || !(budget_us > 0.0))
        return usage(argv[0]);
    if (!n_nets) {
        nets[n_nets++] = "200,200:100";
        nets[n_nets++] = "64,64:32";
        nets[n_nets++] = "32,32:16";
        nets[n_nets++] = "16,16:8";
    }
    if (!n_ncs) {
        ncs[n_ncs++] = 1;
        ncs[n_ncs++] = 3;
    }
    printf("lstm_mpc: MPC over the LSTM NARX network on %s, seed 004's 0.1 Hz triangle, %ld steps per case, "
           "budget %.0f us (Ts = 1 ms)\n", plant_ini, samples, budget_us);
    char path[] = "/tmp/bench_lstm_mpc_XXXXXX";
    int fd = mkstemp(path);
    if (fd < 0) {
        perror("lstm_mpc: mkstemp");
        return 1;
    }
    close(fd);
    int rc = 0;
    for (int c = 0; c < (weights ? 1 : n_nets) && rc == 0; c++) {
        char label[96];
        if (!weights) {
            int dense[LSTM_NARX_MAX_DENSE], n_dense = 0, units = 0;
            const char *p = nets[c];
            while (*p && *p != ':' && n_dense < LSTM_NARX_MAX_DENSE) {
                char *end = NULL;
                dense[n_dense++] = (int)strtol(p, &end, 10);
                p = *end == ',' ? end + 1 : end;
            }
            if (*p != ':' || (units = atoi(p + 1)) < 1 || write_random_net(path, dense, n_dense, units) != 0) {
                fprintf(stderr, "lstm_mpc: --net %s: expected D1,D2:H\n", nets[c]);
                rc = 2;
                break;
            }
            snprintf(label, sizeof label, "dense %.*s + LSTM %d", (int)(strchr(nets[c], ':') - nets[c]), nets[c],
                     units);
        } else {
            snprintf(label, sizeof label, "%s", weights);
        }
        for (int j = 0; j < n_ncs && rc == 0; j++)
            if (run_case(plant_ini, weights ? weights : path, label, ncs[j], samples, budget_us) != 0)
                rc = 1;
    }
    unlink(path);
    return rc;
}
