/* narx_mpc: seed 004's two MPC variants side by side, in-process on the CVODE plant
 * (no LCM): the NARX MPC (controller/mpc_narx, direct search, Nc = 1) and, given an
 * identified ARX params file, the linear-model MPC of control_law (mpc.h's QP, as
 * config/controllers/seed004_mpc.ini sets it up). Prints seed 004's Table 5/7
 * indicators (IAE, MIAE, RMSE, RRMSE, max |e|) and the wall time of each MPC step
 * (median, p99, max); the machine may be shared, so read ratios, not digits.
 *
 *   bench_narx_mpc --plant INI --narx WEIGHTS [--arx PARAMS] [--reference KIND]
 *                  [--min-um A --max-um B --frequency-Hz F --step-s T] [--duration-s S]
 *                  [--settle-s S] [--max-move-V V] [--disturbance none|output|increment]
 *                  [--disturbance-filter A] [--trace CSV]
 * Defaults: seed 004's first experiment, a 0.1 Hz triangle of 1.4-38 um, 10 s, scored
 * from 0 s. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_stats.h"
#include "control_law.h"
#include "metrics.h"
#include "mpc_narx.h"
#include "plant.h"
#include "plant_config.h"
#include "reference.h"

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
}

typedef struct {
    const char *plant_ini, *narx_file, *arx_file, *trace;
    reference_config_t ref;
    double duration_s, settle_s, max_move_V, disturbance_filter;
    int disturbance;
} options_t;

static void print_result(const char *name, const metrics_t *mt, double *t_us, long n)
{
    metrics_result_t r = metrics_result(mt);
    bench_sort(t_us, (size_t)n);
    printf("  %-10s IAE %8.4f um s  MIAE %.3e um s  RMSE %8.4f um  RRMSE %7.4f %%  max %7.4f um  "
           "step median %7.2f us  p99 %7.2f us  max %8.1f us\n",
           name, r.iae_m_s * 1e6, r.miae_m_s * 1e6, r.rmse_m * 1e6, r.rrmse_percent, r.max_abs_error_m * 1e6,
           bench_percentile(t_us, (size_t)n, 50), bench_percentile(t_us, (size_t)n, 99), t_us[n - 1]);
}

/* One run: variant 0 NARX MPC, 1 ARX MPC. 0 ok. */
static int run(const options_t *o, int variant)
{
    char why[512] = "";
    plant_config_t pc;
    plant_config_default(&pc);
    if (plant_config_load(o->plant_ini, &pc, why, sizeof why) != 0) {
        fprintf(stderr, "%s\n", why);
        return -1;
    }
    plant_t *plant = plant_create(&pc, why, sizeof why);
    reference_t *ref = reference_create(&o->ref, why, sizeof why);
    narx_t *net = NULL;
    mpc_narx_t *nm = NULL;
    control_law_t *law = NULL;
    FILE *trace = NULL;
    const double Ts = pc.sample_period_s;
    const long n = (long)llround(o->duration_s / Ts);
    double *t_us = calloc((size_t)n, sizeof *t_us);
    int rc = -1;
    if (!plant || !ref || !t_us) {
        fprintf(stderr, "narx_mpc: %s\n", why[0] ? why : "plant or memory");
        goto done;
    }
    if (variant == 0) {
        narx_config_t ncfg;
        narx_config_default(&ncfg);
        snprintf(ncfg.weights_file, sizeof ncfg.weights_file, "%s", o->narx_file);
        if (!(net = narx_create(&ncfg, why, sizeof why)))
            goto fail_why;
        mpc_narx_config_t mc;
        mpc_narx_config_default(&mc); /* seed 004 (docs/papers.md): Np 6, Nc 1, 0-10 V, KPZ101 gain 15 */
        mc.max_move = o->max_move_V;
        mc.disturbance = o->disturbance;
        mc.disturbance_filter = o->disturbance_filter;
        mc.output_min = 0.0; /* soft bounds as seed004_mpc.ini: 0..38.5 um of the PK4FYC2 */
        mc.output_max = 38.5e-6;
        if (!(nm = mpc_narx_create(&mc, net, why, sizeof why)))
            goto fail_why;
        mpc_narx_reset(nm, plant_state(plant)->measured_m, 0.0);
    } else {
        control_law_config_t lc;
        control_law_config_default(&lc);
        lc.mode = CONTROL_MODE_MPC;
        lc.sample_period_s = Ts;
        lc.pid.u_min_V = 0.0;
        lc.pid.u_max_V = 150.0;
        lc.reference = o->ref;
        snprintf(lc.mpc.model_file, sizeof lc.mpc.model_file, "%s", o->arx_file);
        lc.mpc.output_min_m = 0.0;
        lc.mpc.output_max_m = 38.5e-6;
        if (!(law = control_law_create(&lc, why, sizeof why)))
            goto fail_why;
    }
    if (o->trace && variant == 0 && !(trace = fopen(o->trace, "w"))) {
        perror(o->trace);
        goto done;
    }
    if (trace)
        fprintf(trace, "t_s,r_m,y_m,u_V,predicted_y1_m\n");
    metrics_t mt;
    metrics_init(&mt, Ts);
    double y = plant_state(plant)->measured_m;
    for (long k = 0; k < n; k++) {
        const double t = (double)k * Ts;
        const double r_now = reference_sample(ref, t).r_m;
        if (t >= o->settle_s)
            metrics_add(&mt, r_now, y);
        double u_V = 0.0, pred = NAN;
        const double t0 = now_us();
        if (variant == 0) {
            double r[MPC_NARX_MAX_PREDICTION], v = 0.0;
            for (int i = 0; i < 6; i++)
                r[i] = reference_sample(ref, t + (i + 1) * Ts).r_m;
            if (mpc_narx_step(nm, y, r, &v) != MPC_NARX_OK) {
                fprintf(stderr, "narx_mpc: mpc_narx_step refused sample %ld\n", k);
                goto done;
            }
            u_V = 15.0 * v;
        } else {
            control_output_t out;
            if (control_law_step(law, k, t, y, &out) != 0) {
                fprintf(stderr, "narx_mpc: control_law_step refused sample %ld\n", k);
                goto done;
            }
            u_V = out.u_V;
        }
        t_us[k] = now_us() - t0;
        if (trace) {
            mpc_narx_info_t info;
            mpc_narx_info(nm, &info);
            pred = info.predicted_m[0];
            fprintf(trace, "%.6f,%.9e,%.9e,%.6f,%.9e\n", t, r_now, y, u_V, pred);
        }
        if (plant_step(plant, u_V) != PLANT_OK) {
            fprintf(stderr, "narx_mpc: plant_step failed at sample %ld\n", k);
            goto done;
        }
        y = plant_state(plant)->measured_m;
    }
    print_result(variant == 0 ? "NARX MPC" : "ARX MPC", &mt, t_us, n);
    rc = 0;
    goto done;
fail_why:
    fprintf(stderr, "narx_mpc: %s\n", why);
done:
    if (trace)
        fclose(trace);
    control_law_destroy(law);
    mpc_narx_destroy(nm);
    narx_destroy(net);
    reference_destroy(ref);
    plant_destroy(plant);
    free(t_us);
    return rc;
}

int main(int argc, char **argv)
{
    options_t o = {0};
    reference_config_default(&o.ref);
    o.ref.kind = REFERENCE_TRIANGLE; /* seed 004: triangle 0.1 Hz, 1.4-38 um */
    o.ref.min_m = 1.4e-6;
    o.ref.max_m = 38e-6;
    o.ref.frequency_Hz = 0.1;
    o.duration_s = 10.0;
    o.max_move_V = HUGE_VAL;
    o.disturbance = MPC_NARX_DISTURBANCE_OUTPUT;
    o.disturbance_filter = 1.0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v)
            goto usage;
        if (!strcmp(a, "--plant"))
            o.plant_ini = v;
        else if (!strcmp(a, "--narx"))
            o.narx_file = v;
        else if (!strcmp(a, "--arx"))
            o.arx_file = v;
        else if (!strcmp(a, "--trace"))
            o.trace = v;
        else if (!strcmp(a, "--reference")) {
            int kind = -1;
            for (int j = 0; reference_kind_names[j]; j++)
                if (!strcmp(reference_kind_names[j], v))
                    kind = j;
            if (kind < 0)
                goto usage;
            o.ref.kind = kind;
        } else if (!strcmp(a, "--min-um"))
            o.ref.min_m = 1e-6 * atof(v);
        else if (!strcmp(a, "--max-um"))
            o.ref.max_m = 1e-6 * atof(v);
        else if (!strcmp(a, "--frequency-Hz"))
            o.ref.frequency_Hz = atof(v);
        else if (!strcmp(a, "--step-s"))
            o.ref.step_time_s = atof(v);
        else if (!strcmp(a, "--duration-s"))
            o.duration_s = atof(v);
        else if (!strcmp(a, "--settle-s"))
            o.settle_s = atof(v);
        else if (!strcmp(a, "--max-move-V"))
            o.max_move_V = atof(v);
        else if (!strcmp(a, "--disturbance-filter"))
            o.disturbance_filter = atof(v);
        else if (!strcmp(a, "--disturbance")) {
            int d = -1;
            for (int j = 0; mpc_narx_disturbance_names[j]; j++)
                if (!strcmp(mpc_narx_disturbance_names[j], v))
                    d = j;
            if (d < 0)
                goto usage;
            o.disturbance = d;
        }
        else
            goto usage;
        i++;
    }
    if (!o.plant_ini || !o.narx_file || !(o.duration_s > 0.0))
        goto usage;
    printf("narx_mpc: %s %.3g-%.3g um, %g Hz, %g s on %s (scored from %g s)\n", reference_kind_names[o.ref.kind],
           o.ref.min_m * 1e6, o.ref.max_m * 1e6, o.ref.frequency_Hz, o.duration_s, o.plant_ini, o.settle_s);
    if (run(&o, 0) != 0)
        return 1;
    if (o.arx_file && run(&o, 1) != 0)
        return 1;
    return 0;
usage:
    fprintf(stderr, "usage: %s --plant INI --narx WEIGHTS [--arx PARAMS] [--reference triangle|sine|step]\n"
                    "  [--min-um A] [--max-um B] [--frequency-Hz F] [--step-s T] [--duration-s S] [--settle-s S]\n"
                    "  [--max-move-V V] [--disturbance none|output|increment] [--disturbance-filter A]\n"
                    "  [--trace CSV]\n", argv[0]);
    return 2;
}
