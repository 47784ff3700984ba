/* pea_metrics: tracking indicators of a logged run (seed 004, docs/papers.md, Table 5), from the
 * PEA_SENSOR and PEA_REFERENCE events of an LCM event log, paired by sample index. */
#include <getopt.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <lcm/eventlog.h>
#include <pea/pea_reference_t.h>
#include <pea/pea_sensor_t.h>

#include "metrics.h"
#include "pea_parse.h"
#include "pea_wire.h"
#include "reference.h"

static const char usage[] =
    "Usage: pea_metrics [OPTIONS] LOG\n"
    "Prints RMSE, max |e|, IAE, MIAE, RRMSE (seed 004, Table 5) and errors as % of the\n"
    "reference range for the run in the LCM event log LOG, pairing PEA_SENSOR and\n"
    "PEA_REFERENCE samples by sample_index.\n"
    "\n"
    "  --channel-prefix P   channel prefix of the run (default PEA_)\n"
    "  --sensor-channel I   the sensor channel (position_m[I] of PEA_SENSOR and\n"
    "                       PEA_REFERENCE) of a run with several (default 0)\n"
    "  --from-s S           only samples at t >= S seconds (default 0)\n"
    "  --json               one JSON object instead of the table\n"
    "  --per-level FILE     also a per-level table for the staircase reference of FILE's\n"
    "                       [reference] (seed 003's tuning: each high plateau of level j,\n"
    "                       from --plateau-settle-s after its start): mean error (the\n"
    "                       affine error the level's constant is tuned on), RMSE, max |e|\n"
    "  --plateau-settle-s S skip the first S of each plateau (default: half of dwell_s)\n"
    "  --accept-torn        a log LCM's reader stops in before its end (killed logger,\n"
    "                       cut copy, an event LCM rejects): warn and use the events\n"
    "                       before the tear (default: refuse it, exit 2)\n"
    "  -h, --help           this text\n"
    "\n"
    "Exit status: 0 metrics printed, 1 no paired samples, 2 bad usage or a bad log\n"
    "(missing, empty, not an LCM event log, torn without --accept-torn).\n";

typedef struct {
    double *y_m, *r_m, *t_s;
    unsigned char *have; /* bit 1: sensor, bit 2: reference */
    int64_t n;
} samples_t;

static void samples_free(samples_t *s)
{
    free(s->y_m);
    free(s->r_m);
    free(s->t_s);
    free(s->have);
}

static int grow(samples_t *s, int64_t index)
{
    if (index < s->n)
        return 0;
    int64_t n = s->n ? s->n : 1024;
    while (n <= index)
        n *= 2;
    double *y = realloc(s->y_m, (size_t)n * sizeof *y);
    if (y)
        s->y_m = y;
    double *r = realloc(s->r_m, (size_t)n * sizeof *r);
    if (r)
        s->r_m = r;
    double *t = realloc(s->t_s, (size_t)n * sizeof *t);
    if (t)
        s->t_s = t;
    unsigned char *h = realloc(s->have, (size_t)n);
    if (h)
        s->have = h;
    if (!y || !r || !t || !h)
        return -1;
    memset(s->have + s->n, 0, (size_t)(n - s->n));
    s->n = n;
    return 0;
}

/* Seed 003: per level of a staircase, the error on its settled high plateaus. */
static int print_per_level(const char *path, double settle_s, const samples_t *s, int64_t first, int64_t last,
                           bool json)
{
    reference_config_t cfg;
    reference_config_default(&cfg);
    char why[512];
    if (reference_config_load(path, &cfg, why, sizeof why) != 0) {
        fprintf(stderr, "pea_metrics: %s\n", why);
        return 2;
    }
    if (cfg.kind != REFERENCE_STAIRCASE) {
        fprintf(stderr, "pea_metrics: --per-level: %s has no staircase [reference]\n", path);
        return 2;
    }
    reference_t *ref = reference_create(&cfg, why, sizeof why);
    if (!ref) {
        fprintf(stderr, "pea_metrics: %s\n", why);
        return 2;
    }
    if (settle_s < 0.0)
        settle_s = 0.5 * cfg.dwell_s;
    enum { MAX_LEVELS = REFERENCE_MAX_LEVELS };
    double sum[MAX_LEVELS] = {0}, sum2[MAX_LEVELS] = {0}, max_abs[MAX_LEVELS] = {0};
    int64_t n[MAX_LEVELS] = {0};
    int n_levels = 0;
    for (int64_t k = first; k <= last; k++) {
        if (s->have[k] != 3)
            continue;
        int high;
        double in_s;
        int j = reference_staircase_at(ref, s->t_s[k], &high, &in_s);
        if (j < 0 || !high || in_s < settle_s)
            continue;
        double e = s->r_m[k] - s->y_m[k];
        sum[j] += e;
        sum2[j] += e * e;
        max_abs[j] = fmax(max_abs[j], fabs(e));
        n[j]++;
        n_levels = j + 1 > n_levels ? j + 1 : n_levels;
    }
    if (json)
        printf("{\"levels\": [");
    else
        printf("Per level (settled high plateaus, from %.3g s into each):\n  %-6s %12s %8s %14s %12s %12s\n",
               settle_s, "level", "amplitude", "samples", "mean error", "RMSE", "max |e|");
    for (int j = 0; j < n_levels; j++) {
        double mean = n[j] ? sum[j] / (double)n[j] : 0.0, rmse = n[j] ? sqrt(sum2[j] / (double)n[j]) : 0.0;
        if (json)
            printf("%s{\"level\": %d, \"amplitude_m\": %.9g, \"samples\": %lld, \"mean_error_m\": %.9g, "
                   "\"rmse_m\": %.9g, \"max_abs_error_m\": %.9g}",
                   j ? ", " : "", j, reference_level_amplitude_m(ref, j), (long long)n[j], mean, rmse,
                   max_abs[j]);
        else
            printf("  %-6d %9.3f um %8lld %11.4f um %9.4f um %9.4f um\n", j,
                   reference_level_amplitude_m(ref, j) * 1e6, (long long)n[j], mean * 1e6, rmse * 1e6,
                   max_abs[j] * 1e6);
    }
    if (json)
        printf("]}\n");
    reference_destroy(ref);
    return 0;
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"channel-prefix", required_argument, NULL, 'p'},
        {"sensor-channel", required_argument, NULL, 'c'},
        {"from-s", required_argument, NULL, 'f'},
        {"json", no_argument, NULL, 'j'},
        {"per-level", required_argument, NULL, 'l'},
        {"plateau-settle-s", required_argument, NULL, 's'},
        {"accept-torn", no_argument, NULL, 't'},
        {"help", no_argument, NULL, 'h'},
        {NULL, 0, NULL, 0},
    };
    const char *prefix = "PEA_";
    int64_t channel = 0;
    double from_s = 0.0;
    bool json = false;
    const char *per_level = NULL;
    double plateau_settle_s = -1.0;
    bool accept_torn = false;
    int opt;
    while ((opt = getopt_long(argc, argv, "h", options, NULL)) != -1) {
        switch (opt) {
        case 'p':
            prefix = optarg;
            break;
        case 'c':
            if (pea_parse_int64(optarg, &channel) != 0 || channel < 0 || channel >= PEA_CHANNELS_MAX) {
                fprintf(stderr, "pea_metrics: --sensor-channel: expected a channel 0..%d, got '%s'\n",
                        PEA_CHANNELS_MAX - 1, optarg);
                return 2;
            }
            break;
        case 'f':
            if (pea_parse_double(optarg, &from_s) != 0) {
                fprintf(stderr, "pea_metrics: --from-s: expected a number, got '%s'\n", optarg);
                return 2;
            }
            break;
        case 'j':
            json = true;
            break;
        case 'l':
            per_level = optarg;
            break;
        case 's':
            if (pea_parse_double(optarg, &plateau_settle_s) != 0 || plateau_settle_s < 0.0) {
                fprintf(stderr, "pea_metrics: --plateau-settle-s: expected a number >= 0, got '%s'\n",
                        optarg);
                return 2;
            }
            break;
        case 't':
            accept_torn = true;
            break;
        case 'h':
            fputs(usage, stdout);
            return 0;
        default:
            fputs(usage, stderr);
            return 2;
        }
    }
    if (optind + 1 != argc) {
        fputs(usage, stderr);
        return 2;
    }
    const char *path = argv[optind];
    char sensor_channel[128], reference_channel[128];
    snprintf(sensor_channel, sizeof sensor_channel, "%sSENSOR", prefix);
    snprintf(reference_channel, sizeof reference_channel, "%sREFERENCE", prefix);

    lcm_eventlog_t *log = lcm_eventlog_create(path, "r");
    if (!log) {
        fprintf(stderr, "pea_metrics: cannot open event log '%s'\n", path);
        return 2;
    }
    samples_t s = {0};
    int64_t max_index = -1, undecodable = 0, events = 0;
    /* LCM's reader returns NULL at the end and at a tear alike: where the last whole
     * event ended tells them apart (lcm_eventlog_t is public: f). */
    off_t end = 0, size = fseeko(log->f, 0, SEEK_END) == 0 ? ftello(log->f) : -1;
    rewind(log->f);
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(log)) != NULL) {
        events++;
        end = ftello(log->f);
        bool is_sensor = strcmp(ev->channel, sensor_channel) == 0;
        bool is_reference = strcmp(ev->channel, reference_channel) == 0;
        if (is_sensor) {
            pea_sensor_t m;
            if (pea_sensor_t_decode(ev->data, 0, ev->datalen, &m) < 0 || m.sample_index < 0 ||
                m.n_positions <= channel || grow(&s, m.sample_index) != 0)
                undecodable++;
            else {
                s.y_m[m.sample_index] = m.position_m[channel];
                s.t_s[m.sample_index] = m.t_s;
                s.have[m.sample_index] |= 1;
                max_index = m.sample_index > max_index ? m.sample_index : max_index;
            }
        } else if (is_reference) {
            pea_reference_t m; /* its arrays are the run's size: checked, allocated, freed */
            if (PEA_WIRE_DECODE(pea_reference_t, ev->data, ev->datalen, &m) < 0) {
                undecodable++;
            } else {
                if (m.sample_index < 0 || m.n_positions <= channel || grow(&s, m.sample_index) != 0) {
                    undecodable++;
                } else {
                    s.r_m[m.sample_index] = m.position_m[channel];
                    s.have[m.sample_index] |= 2;
                    max_index = m.sample_index > max_index ? m.sample_index : max_index;
                }
                pea_reference_t_decode_cleanup(&m);
            }
        }
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(log);
    int log_rc = 0;
    if (size == 0) {
        fprintf(stderr, "pea_metrics: %s: empty file, no events\n", path);
        log_rc = 2;
    } else if (events == 0) {
        fprintf(stderr, "pea_metrics: %s: not an LCM event log (no event in its %lld bytes)\n", path,
                (long long)size);
        log_rc = 2;
    } else if (end != size) {
        if (accept_torn)
            fprintf(stderr, "pea_metrics: warning: %s: torn at byte %lld of %lld (after %lld events); using the %lld "
                    "events before it\n", path, (long long)end, (long long)size, (long long)events, (long long)events);
        else
            fprintf(stderr, "pea_metrics: %s: torn at byte %lld of %lld (after %lld events): LCM's reader stops "
                    "there and the rest is unread; --accept-torn to use the %lld events before it\n", path,
                    (long long)end, (long long)size, (long long)events, (long long)events);
        log_rc = accept_torn ? 0 : 2;
    }
    if (log_rc != 0) {
        samples_free(&s);
        return log_rc;
    }

    int64_t first = -1, last = -1, unpaired = 0;
    for (int64_t k = 0; k <= max_index; k++) {
        if (s.have[k] == 3) {
            if (first < 0)
                first = k;
            last = k;
        } else if (s.have[k]) {
            unpaired++;
        }
    }
    if (first < 0 || last == first) {
        fprintf(stderr, "pea_metrics: '%s' holds no paired %s/%s samples\n", path, sensor_channel,
                reference_channel);
        samples_free(&s);
        return 1;
    }
    double period_s = (s.t_s[last] - s.t_s[first]) / (double)(last - first);
    metrics_t acc;
    metrics_init(&acc, period_s);
    int64_t missing = 0;
    for (int64_t k = first; k <= last; k++) {
        if (s.have[k] != 3) {
            missing++;
            continue;
        }
        if (s.t_s[k] >= from_s)
            metrics_add(&acc, s.r_m[k], s.y_m[k]);
    }
    metrics_result_t r = metrics_result(&acc);
    if (json) {
        printf("{\"samples\": %lld, \"sample_period_s\": %.9g, \"missing_pairs\": %lld, \"unpaired\": %lld, "
               "\"rmse_m\": %.9g, \"max_abs_error_m\": %.9g, \"iae_m_s\": %.9g, \"miae_m_s\": %.9g, "
               "\"rrmse_percent\": %.9g, \"range_m\": %.9g, \"rmse_percent_of_range\": %.9g, "
               "\"max_abs_error_percent_of_range\": %.9g}\n",
               (long long)r.n, period_s, (long long)missing, (long long)unpaired, r.rmse_m, r.max_abs_error_m,
               r.iae_m_s, r.miae_m_s, r.rrmse_percent, r.range_m, r.rmse_percent_of_range,
               r.max_abs_error_percent_of_range);
    } else {
        printf("Tracking metrics: %lld samples at %.1f us from t = %.3f s (%s)\n", (long long)r.n,
               period_s * 1e6, from_s, path);
        printf("  %-10s %16s %14s\n", "indicator", "value", "% of range");
        printf("  %-10s %13.4f um %13.3f %%\n", "RMSE", r.rmse_m * 1e6, r.rmse_percent_of_range);
        printf("  %-10s %13.4f um %13.3f %%\n", "max |e|", r.max_abs_error_m * 1e6,
               r.max_abs_error_percent_of_range);
        printf("  %-10s %11.4f um s\n", "IAE", r.iae_m_s * 1e6);
        printf("  %-10s %11.4g um s\n", "MIAE", r.miae_m_s * 1e6);
        printf("  %-10s %14.4f %%\n", "RRMSE", r.rrmse_percent);
        printf("  %-10s %13.4f um\n", "range", r.range_m * 1e6);
        if (missing || unpaired || undecodable)
            printf("  warning: %lld samples without a sensor/reference pair, %lld undecodable\n",
                   (long long)(missing + unpaired), (long long)undecodable);
    }
    int rc = 0;
    if (per_level)
        rc = print_per_level(per_level, plateau_settle_s, &s, first, last, json);
    samples_free(&s);
    return rc;
}
