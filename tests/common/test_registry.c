/* pea_registry over LCM's memq provider: units from key names, the checks of a set
 * (unknown, fixed, range, loosening while armed, ambiguous), the node's apply and
 * what the list then says, and the tables create refuses. */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>
#include <unistd.h>

#include "pea_test.h"

#include <pea/pea_param_list_t.h>
#include <pea/pea_param_t.h>

#include "pea_registry.h"
#include "pea_wire.h"

typedef struct {
    double gain_V_per_m;
    double max_V;
    double min_V;
    int mode;
    char path[32];
    double other_max_V;
} cfg_t;

static const char *const modes[] = {"a", "b", NULL};
static const pea_ini_key_t keys[] = {
    PEA_INI_RANGE_KEY("law", "gain_V_per_m", PEA_INI_DOUBLE, cfg_t, gain_V_per_m, 0.0, 100.0),
    PEA_INI_KEY("law", "max_V", PEA_INI_DOUBLE, cfg_t, max_V),
    PEA_INI_KEY("law", "min_V", PEA_INI_DOUBLE, cfg_t, min_V),
    PEA_INI_CHOICE_KEY("law", "mode", cfg_t, mode, modes),
    PEA_INI_KEY("law", "path", PEA_INI_STRING, cfg_t, path),
    PEA_INI_KEY("limits", "max_V", PEA_INI_DOUBLE, cfg_t, other_max_V),
};
static const pea_tunable_t tunables[] = {
    {"law", "gain_V_per_m", PEA_TUNE_RUN, "bumpless"},
    {"law", "max_V", PEA_TUNE_TIGHTEN_MAX, "only lowered while armed"},
    {"law", "min_V", PEA_TUNE_TIGHTEN_MIN, "only raised while armed"},
    {"law", "mode", PEA_TUNE_FIXED, "built at start"},
};

static pea_registry_t *make(const cfg_t *c, const pea_tunable_t *t, size_t n_t, char *why, size_t why_bytes)
{
    const pea_registry_block_t block = {keys, sizeof keys / sizeof keys[0], c, sizeof *c};
    return pea_registry_create(&(pea_registry_config_t){.node = "n", .blocks = &block, .n_blocks = 1,
                                                        .tunables = t, .n_tunables = n_t},
                               why, why_bytes);
}

static void units_from_key_names(void **state)
{
    (void)state;
    static const char *const cases[][2] = {
        {"kp_V_per_m", "V/m"}, {"ki_V_per_m_s", "V/(m s)"}, {"beta_per_V", "1/V"}, {"sample_period_s", "s"},
        {"damping_N_s_per_m", "N s/m"}, {"amplification", ""}, {"bitrate_bps", "bps"},
        {"acceleration_gain_V_s2_per_m", "V s2/m"}, {"sensor_timeout_periods", ""}, {"min_m", "m"}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char unit[32];
        pea_ini_unit(cases[i][0], unit, sizeof unit);
        if (strcmp(unit, cases[i][1]) != 0)
            fail_msg("%s: unit '%s', expected '%s'", cases[i][0], unit, cases[i][1]);
    }
}

static void checks_a_set(void **state)
{
    (void)state;
    cfg_t c = {.gain_V_per_m = 2.0, .max_V = 150.0, .min_V = 0.0, .mode = 1, .path = "x.ini", .other_max_V = 9.0};
    char why[400];
    pea_registry_t *reg = make(&c, tunables, sizeof tunables / sizeof tunables[0], why, sizeof why);
    assert_non_null(reg);
    assert_int_equal(pea_registry_count(reg), 6);
    int i = -1;
    assert_int_equal(pea_registry_check(reg, "gain_V_per_m", 5.0, true, &i, why, sizeof why), 0);
    assert_string_equal(pea_registry_key(reg, i)->key, "gain_V_per_m");
    assert_int_equal(pea_registry_check(reg, "law.gain_V_per_m", 5.0, true, &i, why, sizeof why), 0);
    assert_int_equal(pea_registry_check(reg, "nope", 1.0, false, &i, why, sizeof why), PEA_REGISTRY_E_UNKNOWN);
    assert_int_equal(pea_registry_check(reg, "gain_V_per_m", 101.0, false, &i, why, sizeof why),
                     PEA_REGISTRY_E_VALUE);
    assert_non_null(strstr(why, "101 is out of range: must be in [0, 100] V/m"));
    assert_int_equal(pea_registry_check(reg, "gain_V_per_m", NAN, false, &i, why, sizeof why), PEA_REGISTRY_E_VALUE);
    assert_int_equal(pea_registry_check(reg, "mode", 0.0, false, &i, why, sizeof why), PEA_REGISTRY_E_FIXED);
    assert_non_null(strstr(why, "not tunable at run time: built at start"));
    assert_int_equal(pea_registry_check(reg, "path", 0.0, false, &i, why, sizeof why), PEA_REGISTRY_E_FIXED);
    /* Two sections have max_V: the bare name is ambiguous, section.key is not. */
    assert_int_equal(pea_registry_check(reg, "max_V", 100.0, true, &i, why, sizeof why), PEA_REGISTRY_E_AMBIGUOUS);
    assert_int_equal(pea_registry_check(reg, "law.max_V", 100.0, true, &i, why, sizeof why), 0);
    assert_int_equal(pea_registry_check(reg, "law.max_V", 151.0, true, &i, why, sizeof why), PEA_REGISTRY_E_LOOSEN);
    assert_non_null(strstr(why, "151 would loosen the limit (now 150) while armed"));
    assert_int_equal(pea_registry_check(reg, "law.max_V", 151.0, false, &i, why, sizeof why), 0);
    assert_int_equal(pea_registry_check(reg, "min_V", -1.0, true, &i, why, sizeof why), PEA_REGISTRY_E_LOOSEN);
    assert_int_equal(pea_registry_check(reg, "min_V", 1.0, true, &i, why, sizeof why), 0);
    assert_int_equal(pea_registry_check(reg, "limits.max_V", 1.0, false, &i, why, sizeof why), PEA_REGISTRY_E_FIXED);
    pea_registry_destroy(reg);
}

static void refuses_bad_tables(void **state)
{
    (void)state;
    cfg_t c = {0};
    char why[400];
    const pea_tunable_t typo[] = {{"law", "gain_V_per_mm", PEA_TUNE_RUN, "x"}};
    assert_null(make(&c, typo, 1, why, sizeof why));
    assert_non_null(strstr(why, "[law] gain_V_per_mm is not a key of its configuration"));
    const pea_tunable_t text[] = {{"law", "path", PEA_TUNE_RUN, "x"}};
    assert_null(make(&c, text, 1, why, sizeof why));
    assert_non_null(strstr(why, "not a number"));
}

typedef struct {
    int calls, result;
    double last;
} apply_log_t;

static int apply(void *ctx, const pea_ini_key_t *key, double value, char *why, size_t why_bytes)
{
    apply_log_t *log = ctx;
    (void)key;
    log->calls++;
    log->last = value;
    if (log->result != 0)
        snprintf(why, why_bytes, "the law said no");
    return log->result;
}

typedef struct {
    int acks, lists, last_result;
    double listed_gain;
    char listed_unit[16], listed_text[32];
    int8_t listed_tunable;
    int64_t list_request;
} heard_t;

static void on_param(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void)channel;
    heard_t *h = user;
    pea_param_t p;
    if (PEA_WIRE_DECODE(pea_param_t, rbuf->data, (int)rbuf->data_size, &p) < 0)
        return;
    if (p.is_ack)
        h->acks++, h->last_result = p.result;
    pea_param_t_decode_cleanup(&p);
}

static void on_list(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void)channel;
    heard_t *h = user;
    pea_param_list_t m;
    if (PEA_WIRE_DECODE(pea_param_list_t, rbuf->data, (int)rbuf->data_size, &m) < 0)
        return;
    h->lists++;
    h->list_request = m.request_id;
    for (int i = 0; i < m.n; i++)
        if (strcmp(m.name[i], "gain_V_per_m") == 0) {
            h->listed_gain = m.value[i];
            h->listed_tunable = m.tunable[i];
            snprintf(h->listed_unit, sizeof h->listed_unit, "%s", m.unit[i]);
        } else if (strcmp(m.name[i], "mode") == 0) {
            snprintf(h->listed_text, sizeof h->listed_text, "%s", m.text[i]);
        }
    pea_param_list_t_decode_cleanup(&m);
}

static void drain(pea_node_t *node)
{
    while (pea_node_handle_timeout(node, 0) > 0) {
    }
}

static void applies_and_lists(void **state)
{
    (void)state;
    pea_node_config_t nc;
    pea_node_config_default(&nc);
    nc.node_name = "n";
    nc.source_id = 9;
    nc.lcm_url = "memq://";
    pea_node_t *node = pea_node_create(&nc, NULL, 0);
    assert_non_null(node);
    heard_t heard = {0};
    assert_non_null(pea_node_subscribe(node, PEA_CH_PARAM, on_param, &heard));
    assert_non_null(pea_node_subscribe(node, PEA_CH_PARAM_LIST, on_list, &heard));
    cfg_t c = {.gain_V_per_m = 2.0, .max_V = 150.0, .mode = 1};
    char why[400];
    pea_registry_t *reg = make(&c, tunables, sizeof tunables / sizeof tunables[0], why, sizeof why);
    assert_non_null(reg);

    assert_int_equal(pea_registry_tick(reg, node, NULL), 1); /* the list at start */
    assert_int_equal(pea_registry_tick(reg, node, NULL), 0); /* nothing new */
    drain(node);
    assert_int_equal(heard.lists, 1);
    assert_near(heard.listed_gain, 2.0, 0.0);
    assert_int_equal(heard.listed_tunable, 1);
    assert_string_equal(heard.listed_unit, "V/m");
    assert_string_equal(heard.listed_text, "b");

    apply_log_t log = {0};
    pea_param_t set = {.target_node = "n", .name = "gain_V_per_m", .value = 7.5, .request_id = 3};
    assert_false(pea_registry_list_request(reg, &set));
    assert_int_equal(pea_registry_apply(reg, node, &set, true, apply, &log, -1), 0);
    assert_int_equal(log.calls, 1);
    assert_near(pea_registry_value(reg, 0), 7.5, 0.0);
    assert_near(c.gain_V_per_m, 2.0, 0.0); /* the registry's copy changed, not the caller's */

    log.result = -2; /* the node refuses: nothing stored */
    set.value = 9.0;
    assert_int_equal(pea_registry_apply(reg, node, &set, true, apply, &log, -1), -2);
    assert_near(pea_registry_value(reg, 0), 7.5, 0.0);
    set.value = 500.0; /* out of range: the node's apply is never asked */
    assert_int_equal(pea_registry_apply(reg, node, &set, true, apply, &log, -1), PEA_REGISTRY_E_VALUE);
    assert_int_equal(log.calls, 2);
    drain(node);
    assert_int_equal(heard.acks, 3);
    assert_int_equal(heard.last_result, PEA_REGISTRY_E_VALUE);

    /* The change is listed (after the minimum period), then a request is answered with its id. */
    usleep(PEA_REGISTRY_MIN_PERIOD_US + 10000);
    assert_int_equal(pea_registry_tick(reg, node, NULL), 1);
    drain(node);
    assert_near(heard.listed_gain, 7.5, 0.0);
    pea_param_t ask = {.target_node = "*", .name = "", .request_id = 77};
    assert_true(pea_registry_list_request(reg, &ask));
    assert_int_equal(pea_registry_tick(reg, node, NULL), 0); /* too soon after the last */
    usleep(PEA_REGISTRY_MIN_PERIOD_US + 10000);
    assert_int_equal(pea_registry_tick(reg, node, NULL), 1);
    drain(node);
    assert_int_equal(heard.lists, 3);
    assert_int_equal(heard.list_request, 77);
    pea_param_t other = {.target_node = "m", .name = "", .request_id = 78};
    assert_false(pea_registry_list_request(reg, &other));
    pea_registry_destroy(reg);
    pea_node_destroy(node);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(units_from_key_names),
        cmocka_unit_test(checks_a_set),
        cmocka_unit_test(refuses_bad_tables),
        cmocka_unit_test(applies_and_lists),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
