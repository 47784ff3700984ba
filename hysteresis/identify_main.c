/* pea_identify: fits a hysteresis model to (u, y) samples from a CSV file, writes the
 * parameters as an INI file, prints a fit report on stdout and progress on stderr.
 * The logic is in identify.c and csv_columns.c; this file parses options and wires. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "csv_columns.h"
#include "identify.h"
#include "pea_parse.h"

static const char usage[] =
    "usage: pea_identify --model MODEL --csv FILE --out FILE.ini [options]\n"
    "\n"
    "Fits a hysteresis model to slowly sampled (u, y) data and writes its parameters.\n"
    "\n"
    "  --model MODEL        bouc-wen | pi | mpi | memory-pi\n"
    "  --csv FILE           input samples, see FORMAT\n"
    "  --out FILE           INI file to write (bouc-wen: section [hysteresis] with the\n"
    "                       keys plant_sim reads; pi/mpi: [pi]/[mpi]; memory-pi: [memory_pi])\n"
    "  --u-column NAME      input voltage column [V] (default u_V)\n"
    "  --y-column NAME      measured output column [m] (default y_m)\n"
    "  --zero-start         subtract the first y from all y (models start at rest)\n"
    "  --max-evaluations N  per optimizer run (default 20000)\n"
    "  --check-options      check the options and exit (0 valid, 2 not), reading and\n"
    "                       writing nothing: for a tool that does work before the fit\n"
    " bouc-wen:\n"
    "  --amplification AF   output per stack displacement (default 1); only AF*d is\n"
    "                       identifiable, so d is reported for this AF\n"
    "  --exponent N         Bouc-Wen exponent n >= 1, fixed (default 1); for n > 1, h is\n"
    "                       scaled by the hysteresis' size in the data (written as\n"
    "                       h_scale_m), so beta_per_V and gamma_per_V stay per volt\n"
    "  --fit-offset         also fit an output offset (written as [sensor] offset_m)\n"
    " pi, mpi:\n"
    "  --plays N            play operators, thresholds i*(u range)/N (default 10)\n"
    "  --dead-zones M       mpi dead-zone operators (default 4)\n"
    " memory-pi:\n"
    "  --levels N           levels of M(p) (default 4)\n"
    "  --settle N           samples a step must hold before it is used (default 10;\n"
    "                       0 with --joint for a ramp input such as a triangle)\n"
    "  --joint              fit all levels at once by least squares (any input), not\n"
    "                       seed 003's level-by-level procedure on a staircase\n"
    "  --skip N             --joint: leave the first N samples out of the fit (the\n"
    "                       first loading from rest; the plays still run over them)\n"
    "\n"
    "FORMAT: a CSV file. Lines starting with '#' and blank lines are skipped. The first\n"
    "other line is a header of comma-separated column names; each further line has as\n"
    "many comma-separated fields. The two named columns must hold finite numbers, in\n"
    "time order, sampled slowly compared with the actuator's resonance. Example:\n"
    "    t_s,u_V,y_m\n"
    "    0.000,0.0,0.0\n"
    "    0.001,0.0059,8.9e-10\n"
    "\n"
    "Exit status: 0 ok, 1 the fit failed, 2 bad usage or bad input file.\n";

enum {
    OPT_U = 0x100,
    OPT_Y,
    OPT_ZERO,
    OPT_MAXEVAL,
    OPT_AF,
    OPT_EXP,
    OPT_OFFSET,
    OPT_PLAYS,
    OPT_DZ,
    OPT_LEVELS,
    OPT_SETTLE,
    OPT_JOINT,
    OPT_SKIP,
    OPT_CHECK
};

typedef struct {
    const char *model, *csv, *out, *u_column, *y_column;
    int zero_start, fit_offset, max_evaluations, plays, dead_zones, levels, settle, joint, skip, check_only;
    double amplification, exponent;
} options_t;

static int parse_int(const char *s, int lo, int *out)
{
    int64_t v;
    if (pea_parse_int64(s, &v) != 0 || v < lo || v > 1000000000)
        return -1;
    *out = (int)v;
    return 0;
}

static int parse_options(int argc, char **argv, options_t *o)
{
    static const struct option longopts[] = {{"model", required_argument, NULL, 'm'},
                                             {"csv", required_argument, NULL, 'c'},
                                             {"out", required_argument, NULL, 'o'},
                                             {"help", no_argument, NULL, 'h'},
                                             {"u-column", required_argument, NULL, OPT_U},
                                             {"y-column", required_argument, NULL, OPT_Y},
                                             {"zero-start", no_argument, NULL, OPT_ZERO},
                                             {"max-evaluations", required_argument, NULL, OPT_MAXEVAL},
                                             {"amplification", required_argument, NULL, OPT_AF},
                                             {"exponent", required_argument, NULL, OPT_EXP},
                                             {"fit-offset", no_argument, NULL, OPT_OFFSET},
                                             {"plays", required_argument, NULL, OPT_PLAYS},
                                             {"dead-zones", required_argument, NULL, OPT_DZ},
                                             {"levels", required_argument, NULL, OPT_LEVELS},
                                             {"settle", required_argument, NULL, OPT_SETTLE},
                                             {"joint", no_argument, NULL, OPT_JOINT},
                                             {"skip", required_argument, NULL, OPT_SKIP},
                                             {"check-options", no_argument, NULL, OPT_CHECK},
                                             {NULL, 0, NULL, 0}};
    *o = (options_t){.u_column = "u_V",
                     .y_column = "y_m",
                     .max_evaluations = 20000,
                     .plays = 10,
                     .dead_zones = 4,
                     .levels = 4,
                     .settle = 10,
                     .amplification = 1.0,
                     .exponent = 1.0};
    int opt, bad = 0;
    while ((opt = getopt_long(argc, argv, "m:c:o:h", longopts, NULL)) != -1) {
        switch (opt) {
        case 'm':
            o->model = optarg;
            break;
        case 'c':
            o->csv = optarg;
            break;
        case 'o':
            o->out = optarg;
            break;
        case 'h':
            fputs(usage, stdout);
            exit(0);
        case OPT_U:
            o->u_column = optarg;
            break;
        case OPT_Y:
            o->y_column = optarg;
            break;
        case OPT_ZERO:
            o->zero_start = 1;
            break;
        case OPT_OFFSET:
            o->fit_offset = 1;
            break;
        case OPT_MAXEVAL:
            bad |= parse_int(optarg, 1, &o->max_evaluations);
            break;
        case OPT_PLAYS:
            bad |= parse_int(optarg, 1, &o->plays);
            break;
        case OPT_DZ:
            bad |= parse_int(optarg, 1, &o->dead_zones);
            break;
        case OPT_LEVELS:
            bad |= parse_int(optarg, 1, &o->levels);
            break;
        case OPT_SETTLE:
            bad |= parse_int(optarg, 0, &o->settle);
            break;
        case OPT_JOINT:
            o->joint = 1;
            break;
        case OPT_CHECK:
            o->check_only = 1;
            break;
        case OPT_SKIP:
            bad |= parse_int(optarg, 0, &o->skip);
            break;
        case OPT_AF:
            bad |= pea_parse_double(optarg, &o->amplification) || !(o->amplification > 0.0);
            break;
        case OPT_EXP:
            bad |= pea_parse_double(optarg, &o->exponent) || !(o->exponent >= 1.0);
            break;
        default:
            bad = 1;
        }
        if (bad) {
            fprintf(stderr, "pea_identify: bad option or value (%s)\n", argv[optind - 1]);
            return -1;
        }
    }
    if (optind < argc || !o->model || !o->csv || !o->out) {
        fputs("pea_identify: --model, --csv and --out are required (see --help)\n", stderr);
        return -1;
    }
    return 0;
}

static void progress(void *ctx, int evaluations, double rmse_m)
{
    (void)ctx;
    fprintf(stderr, "pea_identify: %d evaluations, RMSE %.4g m\n", evaluations, rmse_m);
}

static void print_report(const options_t *o, size_t n, const identify_report_t *r)
{
    printf("model: %s\nsamples: %zu (from %s)\nRMSE: %.6g m\nmax error: %.6g m\n", o->model, n, o->csv,
           r->rmse_m, r->max_error_m);
    printf("objective evaluations: %d (optimizer status %d)\nbounds hit: %d\n", r->evaluations,
           r->optimizer_status, r->n_bounds_hit);
    printf("%-14s %-16s %-12s %-12s %s\n", "parameter", "value", "lower", "upper", "bound");
    for (int i = 0; i < r->n_params; ++i)
        printf("%-14s %-16.9g %-12.4g %-12.4g %s\n", r->name[i], r->value[i], r->lower[i], r->upper[i],
               r->bound_hit[i] < 0   ? "AT LOWER"
               : r->bound_hit[i] > 0 ? "AT UPPER"
                                     : "-");
}

static void write_list(FILE *f, const char *key, int n, const double *v)
{
    fprintf(f, "%s = ", key);
    for (int i = 0; i < n; ++i)
        fprintf(f, "%s%.12g", i ? ", " : "", v[i]);
    fputc('\n', f);
}

static void write_header(FILE *f, const options_t *o, size_t n, const identify_report_t *r)
{
    time_t now = time(NULL);
    char when[32];
    strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", gmtime(&now));
    fprintf(f, "# Identified by pea_identify --model %s from %s (%zu samples) at %s.\n", o->model, o->csv, n,
            when);
    fprintf(f, "# Fit: RMSE %.6g m, max error %.6g m, %d parameter(s) at a bound.\n", r->rmse_m,
            r->max_error_m, r->n_bounds_hit);
}

/* Runs the chosen identification and writes the INI file f. Returns an identify_error_t. */
static int identify_and_write(const options_t *o, const double *u, const double *y, size_t n, FILE *out,
                              identify_report_t *r)
{
    int err = IDENTIFY_E_ARGS;
    if (strcmp(o->model, "bouc-wen") == 0) {
        identify_bouc_wen_config_t cfg;
        identify_bouc_wen_config_default(&cfg);
        cfg.amplification = o->amplification;
        cfg.initial.n = o->exponent;
        cfg.fit_offset = o->fit_offset;
        cfg.options.max_evaluations = o->max_evaluations;
        cfg.options.progress = progress;
        cfg.options.progress_every = 500;
        bouc_wen_params_t p;
        double offset_m;
        err = identify_bouc_wen(u, y, n, &cfg, &p, &offset_m, r);
        char why[200];
        if (err == IDENTIFY_E_UNPHYSICAL && bouc_wen_params_why(&p, why, sizeof why))
            fprintf(stderr, "pea_identify: the fit gives %s; %s is not written\n", why, o->out);
        if (err)
            return err;
        write_header(out, o, n, r);
        fprintf(out,
                "[hysteresis]\nmodel = bouc-wen\nd_m_per_V = %.12g\nalpha = %.12g\nbeta_per_V = %.12g\n"
                "gamma_per_V = %.12g\nn = %.12g\nh_scale_m = %.12g\n"
                "; the AF assumed (only AF*d is identifiable): the controller's [feedforward]\n"
                "; amplification must equal it\namplification = %.12g\n",
                p.d_m_per_V, p.alpha, p.beta_per_V, p.gamma_per_V, p.n, p.h_scale_m, o->amplification);
        if (o->fit_offset)
            fprintf(out, "\n[sensor]\noffset_m = %.12g\n", offset_m);
    } else if (strcmp(o->model, "pi") == 0 || strcmp(o->model, "mpi") == 0) {
        int mpi = strcmp(o->model, "mpi") == 0;
        identify_pi_config_t cfg;
        identify_pi_config_default(&cfg);
        cfg.n_play = o->plays;
        cfg.n_dead_zone = mpi ? o->dead_zones : 0;
        cfg.options.max_evaluations = o->max_evaluations;
        cfg.options.progress = progress;
        pi_config_t m;
        err = identify_pi(u, y, n, &cfg, &m, r);
        if (err)
            return err;
        write_header(out, o, n, r);
        fprintf(out, "[%s]\n", mpi ? "mpi" : "pi");
        write_list(out, "play_threshold_V", m.n_play, m.play_threshold);
        write_list(out, "play_weight_m_per_V", m.n_play, m.play_weight);
        if (mpi) {
            write_list(out, "dead_zone_threshold_m", m.n_dead_zone, m.dead_zone_threshold);
            write_list(out, "dead_zone_weight", m.n_dead_zone, m.dead_zone_weight);
        }
    } else if (strcmp(o->model, "memory-pi") == 0) {
        identify_memory_pi_config_t cfg;
        identify_memory_pi_config_default(&cfg);
        cfg.n_level = o->levels;
        cfg.settle_samples = o->settle;
        cfg.joint = o->joint;
        cfg.skip_samples = (size_t)o->skip;
        memory_pi_config_t m;
        err = identify_memory_pi(u, y, n, &cfg, &m, r);
        if (err)
            return err;
        write_header(out, o, n, r);
        fprintf(out, "[memory_pi]\n");
        write_list(out, "threshold_V", m.n_level, m.threshold);
        write_list(out, "level_m_per_V", m.n_level, m.level);
    }
    return err;
}

int main(int argc, char **argv)
{
    options_t o;
    if (parse_options(argc, argv, &o) != 0)
        return 2;
    if (strcmp(o.model, "bouc-wen") && strcmp(o.model, "pi") && strcmp(o.model, "mpi") &&
        strcmp(o.model, "memory-pi")) {
        fprintf(stderr, "pea_identify: unknown model '%s' (bouc-wen, pi, mpi, memory-pi)\n", o.model);
        return 2;
    }
    if (o.check_only)
        return 0;
    const char *names[2] = {o.u_column, o.y_column};
    double *col[2];
    size_t n = 0;
    char why[512];
    if (csv_read_columns(o.csv, 2, names, col, &n, why, sizeof why) != 0) {
        fprintf(stderr, "pea_identify: %s\n", why);
        return 2;
    }
    if (o.zero_start)
        for (size_t i = n; i-- > 0;)
            col[1][i] -= col[1][0];
    fprintf(stderr, "pea_identify: %zu samples from %s, fitting %s\n", n, o.csv, o.model);

    int status = 1;
    identify_report_t report;
    char tmp_path[4096];
    snprintf(tmp_path, sizeof tmp_path, "%s.tmp", o.out);
    FILE *out = fopen(tmp_path, "w");
    if (!out) {
        perror(tmp_path);
        goto done;
    }
    int err = identify_and_write(&o, col[0], col[1], n, out, &report);
    int write_failed = fclose(out) != 0;
    if (err) {
        fprintf(stderr, "pea_identify: %s", identify_strerror(err));
        if (err == IDENTIFY_E_TOO_FEW)
            fprintf(stderr, " (%zu samples)", n);
        if (err == IDENTIFY_E_NOT_EXCITING && strcmp(o.model, "memory-pi") == 0)
            fprintf(stderr, " (level %d is never reached on a settled step)", report.bad_level);
        fputc('\n', stderr);
        remove(tmp_path);
        goto done;
    }
    if (write_failed || rename(tmp_path, o.out) != 0) {
        perror(o.out);
        remove(tmp_path);
        goto done;
    }
    print_report(&o, n, &report);
    status = 0;
done:
    free(col[0]);
    free(col[1]);
    return status;
}
