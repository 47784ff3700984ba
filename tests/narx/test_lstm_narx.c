/* lstm_narx: the C inference (Eigen) against JAX's own float64 forward pass of the same
 * weights on every sample of the series (tools/train_lstm_narx.py --predictions), one
 * sequence and a batch of them, no allocation in lstm_narx_step, malformed files refused.
 *
 *   test_lstm_narx WEIGHTS PREDICTIONS
 * PREDICTIONS: part,u_V,y_m,y_prev_m,predicted_next_m,measured_next_m from rest. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lstm_narx.h"
#include "pea_test.h"

#include "counting_alloc.h"

static const char *weights_path, *predictions_path;

/* The bound: 1e-6 relative, of the predicted increment y(k+1) - y(k) (the
 * network's output; relative to y itself would be 1e4 times looser), against the
 * increments' RMS so that samples at rest do not divide by ~0. C and XLA sum in a
 * different order, so they differ by rounding, ~1e-13 relative here. */
#define MATCH_RELATIVE 1e-6

typedef struct {
    int n;
    int *part;
    double *u, *y, *y_prev, *predicted;
} series_t;

static void series_read(series_t *s, const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f)
        fail_msg("cannot read %s", path);
    int cap = 1024;
    memset(s, 0, sizeof *s);
    s->part = malloc(sizeof(int) * (size_t)cap);
    s->u = malloc(sizeof(double) * (size_t)cap);
    s->y = malloc(sizeof(double) * (size_t)cap);
    s->y_prev = malloc(sizeof(double) * (size_t)cap);
    s->predicted = malloc(sizeof(double) * (size_t)cap);
    char line[1024];
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '#' || !strncmp(line, "part", 4))
            continue;
        if (s->n == cap) {
            cap *= 2;
            s->part = realloc(s->part, sizeof(int) * (size_t)cap);
            s->u = realloc(s->u, sizeof(double) * (size_t)cap);
            s->y = realloc(s->y, sizeof(double) * (size_t)cap);
            s->y_prev = realloc(s->y_prev, sizeof(double) * (size_t)cap);
            s->predicted = realloc(s->predicted, sizeof(double) * (size_t)cap);
        }
        double measured = 0.0;
        const int i = s->n;
        if (sscanf(line, "%d,%lf,%lf,%lf,%lf,%lf", &s->part[i], &s->u[i], &s->y[i], &s->y_prev[i],
                   &s->predicted[i], &measured) != 6)
            fail_msg("%s: malformed row %d: %s", path, i + 1, line);
        s->n++;
    }
    fclose(f);
}

static void series_free(series_t *s)
{
    free(s->part);
    free(s->u);
    free(s->y);
    free(s->y_prev);
    free(s->predicted);
}

static lstm_narx_t *load(const char *path, int max_batch)
{
    lstm_narx_config_t cfg;
    lstm_narx_config_default(&cfg);
    snprintf(cfg.weights_file, sizeof cfg.weights_file, "%s", path);
    cfg.max_batch = max_batch;
    char why[512] = "";
    lstm_narx_t *n = lstm_narx_create(&cfg, why, sizeof why);
    if (!n)
        fail_msg("lstm_narx_create(%s): %s", path, why);
    return n;
}

/* Runs the series through `batch` copies of one sequence (the copies start from rest like
 * the reference, each fed the same inputs: every column must give the same result). */
static void check_against_jax(int batch)
{
    series_t s;
    series_read(&s, predictions_path);
    lstm_narx_t *n = load(weights_path, batch);
    lstm_narx_info_t in;
    lstm_narx_get_info(n, &in);
    double *state = malloc(sizeof(double) * (size_t)(in.state_size * batch));
    for (int j = 0; j < batch; j++)
        lstm_narx_state_reset(n, state + j * in.state_size);
    double u[8], y[8], yp[8], out[8];
    assert_true(batch <= 8);
    double sum_sq = 0.0, worst = 0.0, worst_test = 0.0;
    int test_rows = 0;
    for (int i = 0; i < s.n; i++)
        sum_sq += (s.predicted[i] - s.y[i]) * (s.predicted[i] - s.y[i]);
    const double rms_increment_m = sqrt(sum_sq / s.n);
    const long before = allocations;
    for (int i = 0; i < s.n; i++) {
        for (int j = 0; j < batch; j++)
            u[j] = s.u[i], y[j] = s.y[i], yp[j] = s.y_prev[i];
        if (lstm_narx_step(n, state, batch, u, y, yp, out) != LSTM_NARX_OK)
            fail_msg("lstm_narx_step refused sample %d", i);
        for (int j = 0; j < batch; j++) {
            const double rel = fabs(out[j] - s.predicted[i]) / rms_increment_m;
            worst = fmax(worst, rel);
            if (s.part[i] == 2)
                worst_test = fmax(worst_test, rel);
        }
        test_rows += s.part[i] == 2;
    }
    assert_int_equal(allocations, before); /* lstm_narx_step does not allocate */
    printf("[ lstm_narx ] %s, batch %d: %d samples (%d test), %d parameters; C vs JAX max |diff| "
           "%.3g (test part %.3g) of the increments' RMS %.3g m (limit %.0e)\n",
           weights_path, batch, s.n, test_rows, (int)in.parameters, worst, worst_test, rms_increment_m,
           MATCH_RELATIVE);
    /* a real series: thousands of samples, a test part, increments that are not ~0 */
    assert_true(s.n >= 1000 && test_rows >= 100);
    assert_true(rms_increment_m > 1e-9);
    assert_true(worst <= MATCH_RELATIVE);
    free(state);
    lstm_narx_destroy(n);
    series_free(&s);
}

static void test_one_sequence_matches_jax(void **st)
{
    (void)st;
    check_against_jax(1);
}

static void test_batch_matches_jax(void **st)
{
    (void)st;
    check_against_jax(3);
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

/* Each malformed file refused at create with a reason naming what is wrong. */
static void test_malformed_refused(void **st)
{
    (void)st;
    static const struct {
        const char *text, *reason;
    } cases[] = {
        {"narx 1\n", "expected 'lstm_narx'"},
        {"lstm_narx 1\nsample_period_s 1e-3\ninputs 4\n", "inputs must be"},
        {"lstm_narx 2\n", "format version"},
        {"lstm_narx 1\nsample_period_s 1e-3\ninputs 2\ndense_layers 9\n", "dense_layers"},
        {"lstm_narx 1\nsample_period_s 1e-3\ninputs 2\ndense_layers 0\ndense_sizes\nlstm_units 1\n"
         "input_mean 0 0\ninput_scale 1 0\noutput_mean 0\noutput_scale 1\n",
         "must be > 0"},
        {"lstm_narx 1\nsample_period_s 1e-3\ninputs 2\ndense_layers 0\ndense_sizes\nlstm_units 1\n"
         "input_mean 0 0\ninput_scale 1 1\noutput_mean 0\noutput_scale 1\nlstm_W 1 2 3 4 5 6 7\n",
         "file ends early"},
        {"lstm_narx 1\nsample_period_s 1e-3\ninputs 2\ndense_layers 0\ndense_sizes\nlstm_units 1\n"
         "input_mean 0 0\ninput_scale 1 1\noutput_mean 0\noutput_scale 1\nlstm_W 1 2 3 4 5 6 7 nan\n",
         "not a finite number"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        write_file("malformed_lstm.txt", cases[i].text);
        lstm_narx_config_t cfg;
        lstm_narx_config_default(&cfg);
        snprintf(cfg.weights_file, sizeof cfg.weights_file, "malformed_lstm.txt");
        char why[512] = "";
        lstm_narx_t *n = lstm_narx_create(&cfg, why, sizeof why);
        if (n || !strstr(why, cases[i].reason))
            fail_msg("case %zu: expected a refusal with '%s', got '%s'", i, cases[i].reason, why);
    }
    lstm_narx_config_t cfg;
    lstm_narx_config_default(&cfg);
    snprintf(cfg.weights_file, sizeof cfg.weights_file, "no/such/file.txt");
    char why[512] = "";
    assert_null(lstm_narx_create(&cfg, why, sizeof why));
    assert_non_null(strstr(why, "no/such/file.txt: cannot read"));
}

/* A bad batch and a non-finite input are refused by the step. */
static void test_step_refuses(void **st)
{
    (void)st;
    lstm_narx_t *n = load(weights_path, 2);
    lstm_narx_info_t in;
    lstm_narx_get_info(n, &in);
    double state[2 * 2 * LSTM_NARX_MAX_WIDTH] = {0};
    double u[2] = {1.0, NAN}, y[2] = {0.0, 0.0}, yp[2] = {0.0, 0.0}, out[2];
    assert_int_equal(lstm_narx_step(n, state, 3, u, y, yp, out), LSTM_NARX_E_CONFIG);
    assert_int_equal(lstm_narx_step(n, state, 0, u, y, yp, out), LSTM_NARX_E_CONFIG);
    assert_int_equal(lstm_narx_step(n, state, 2, u, y, yp, out), LSTM_NARX_E_INPUT);
    assert_int_equal(lstm_narx_step(n, state, 1, u, y, yp, out), LSTM_NARX_OK);
    lstm_narx_destroy(n);
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s WEIGHTS PREDICTIONS\n", argv[0]);
        return 2;
    }
    weights_path = argv[1];
    predictions_path = argv[2];
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_one_sequence_matches_jax),
        cmocka_unit_test(test_batch_matches_jax),
        cmocka_unit_test(test_malformed_refused),
        cmocka_unit_test(test_step_refuses),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
