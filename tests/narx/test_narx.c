/* narx: the C inference against the training tool's own predictions, a hand-computed
 * network, malformed weights files, and no allocation in narx_predict.
 *
 *   test_narx WEIGHTS PREDICTIONS [WEIGHTS PREDICTIONS ...]
 * where each PREDICTIONS file is tools/train_narx.py --predictions output for WEIGHTS
 * (one row per held-out sample: Np future u, nu past u, ny past y, Np predicted y). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "narx.h"
#include "pea_test.h"

#include "counting_alloc.h"
#include "narx_test_load.h"

static int n_cases;
static char **case_args;

/* Agreement with numpy to 1e-9 um (1e-15 m): the two compute the same sums in a
 * different order, so they differ by rounding (~1e-16 relative), far below this. */
#define MATCH_M 1e-15

static void test_matches_training_tool(void **state)
{
    (void)state;
    for (int c = 0; c < n_cases; c++) {
        narx_t *n = load(case_args[2 * c]);
        narx_info_t in;
        narx_get_info(n, &in);
        FILE *f = fopen(case_args[2 * c + 1], "r");
        assert_non_null(f);
        const int np = in.horizon, nu = in.n_past_u, ny = in.n_past_y, cols = 2 * np + nu + ny;
        double row[4 * NARX_MAX_HORIZON + 2 * NARX_MAX_HISTORY], y[NARX_MAX_HORIZON];
        char line[65536];
        int rows = 0;
        double worst = 0.0, y_span_lo = 1.0, y_span_hi = -1.0;
        while (fgets(line, sizeof line, f)) {
            if (line[0] == '#')
                continue;
            char *p = line;
            for (int j = 0; j < cols; j++) {
                char *end = NULL;
                row[j] = strtod(p, &end);
                assert_true(end != p);
                p = *end == ',' ? end + 1 : end;
            }
            const long before = allocations;
            assert_int_equal(narx_predict(n, row + np + nu, row + np, row, y), NARX_OK);
            assert_int_equal(allocations, before); /* narx_predict does not allocate */
            for (int i = 0; i < np; i++) {
                const double expected = row[np + nu + ny + i];
                assert_near(y[i], expected, MATCH_M);
                worst = fmax(worst, fabs(y[i] - expected));
                y_span_lo = fmin(y_span_lo, expected);
                y_span_hi = fmax(y_span_hi, expected);
            }
            rows++;
        }
        fclose(f);
        /* enough held-out rows, over a displacement range of micrometres: the check
         * covers real predictions, not a constant */
        assert_true(rows >= 100);
        assert_true(y_span_hi - y_span_lo > 1e-6);
        printf("[ narx ] %s: %d rows x %d outputs, C vs numpy max |diff| %.3g m (limit %.0e m)\n",
               case_args[2 * c], rows, np, worst, MATCH_M);
        narx_destroy(n);
    }
}

/* A network written by hand and evaluated by hand: ny = 2 (with the derivative),
 * nu = 1, Np = 1, one hidden tanh neuron. */
static const char *hand_net =
    "# hand-written\n"
    "narx 1\nsample_period_s 0.5\nn_past_y 2\nn_past_u 1\nhorizon 1\nderivative_input 1\n"
    "layers 2\nsizes 5 1 1   # 1 future u, 1 past u, 2 past y, derivative\n"
    "input_mean 1 0 0 0 0\ninput_scale 2 1 1 1 4\n"
    "output_mean 0.25\noutput_scale 3\n"
    "W 1\n0.5 -1 2 0 1\nb 1 0.1\n"
    "W 2\n-2\nb 2 0.5\n";

static void write_text(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

static void test_hand_computed(void **state)
{
    (void)state;
    write_text("narx_hand.txt", hand_net);
    narx_t *n = load("narx_hand.txt");
    narx_info_t in;
    narx_get_info(n, &in);
    assert_int_equal(in.parameters, 5 + 1 + 1 + 1);
    const double past_y[2] = {3.0, 1.0}, past_u[1] = {-0.5}, future_u[1] = {2.0};
    double y = 0.0;
    assert_int_equal(narx_predict(n, past_y, past_u, future_u, &y), NARX_OK);
    /* x = ((2-1)/2, -0.5, 3, 1, ((3-1)/0.5)/4) = (0.5, -0.5, 3, 1, 1)
     * a = 0.5*0.5 + (-1)(-0.5) + 2*3 + 0 + 1*1 + 0.1 = 7.85; z = -2 tanh(7.85) + 0.5
     * y = y(k) + 0.25 + 3 z */
    const double z = -2.0 * tanh(7.85) + 0.5;
    assert_near(y, 3.0 + 0.25 + 3.0 * z, 1e-14);
    const double bad_y[2] = {NAN, 1.0};
    assert_int_equal(narx_predict(n, bad_y, past_u, future_u, &y), NARX_E_INPUT);
    narx_destroy(n);
}

static void expect_refused(const char *text, const char *why_contains)
{
    write_text("narx_bad.txt", text);
    narx_config_t cfg;
    narx_config_default(&cfg);
    snprintf(cfg.weights_file, sizeof cfg.weights_file, "narx_bad.txt");
    char why[512] = "";
    narx_t *n = narx_create(&cfg, why, sizeof why);
    if (n)
        fail_msg("accepted a bad file (expected: %s):\n%s", why_contains, text);
    if (!strstr(why, why_contains))
        fail_msg("reason '%s' lacks '%s'", why, why_contains);
}

static char *replaced(const char *text, const char *from, const char *to)
{
    static char out[4096];
    const char *at = strstr(text, from);
    assert_non_null(at);
    snprintf(out, sizeof out, "%.*s%s%s", (int)(at - text), text, to, at + strlen(from));
    return out;
}

static void test_malformed_refused(void **state)
{
    (void)state;
    expect_refused(replaced(hand_net, "narx 1", "narx 2"), "narx must be");
    expect_refused(replaced(hand_net, "sizes 5 1 1", "sizes 4 1 1"), "sizes");
    expect_refused(replaced(hand_net, "b 2 0.5\n", ""), "expected 'b'");
    expect_refused(replaced(hand_net, "-2\n", "nan\n"), "finite number");
    expect_refused(replaced(hand_net, "input_scale 2", "input_scale 0"), "input_scale");
    expect_refused(replaced(hand_net, "b 2 0.5\n", "b 2 0.5 7\n"), "unexpected text");
    expect_refused(replaced(hand_net, "n_past_y 2", "n_past_y 1"), "derivative_input needs");
    narx_config_t cfg;
    narx_config_default(&cfg);
    char why[256] = "";
    assert_null(narx_create(&cfg, why, sizeof why));
    snprintf(cfg.weights_file, sizeof cfg.weights_file, "/nonexistent/narx.txt");
    assert_null(narx_create(&cfg, why, sizeof why));
    assert_non_null(strstr(why, "No such file"));
    narx_destroy(NULL);
}

int main(int argc, char **argv)
{
    if (argc < 3 || (argc - 1) % 2 != 0) {
        fprintf(stderr, "usage: %s WEIGHTS PREDICTIONS [WEIGHTS PREDICTIONS ...]\n", argv[0]);
        return 2;
    }
    n_cases = (argc - 1) / 2;
    case_args = argv + 1;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_matches_training_tool),
        cmocka_unit_test(test_hand_computed),
        cmocka_unit_test(test_malformed_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
