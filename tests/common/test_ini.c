/* Table-driven INI loading, through the plant's keys. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "pea_test.h"

#include "plant_config.h"

static char *write_file(const char *text)
{
    static char path[64];
    snprintf(path, sizeof path, "/tmp/pea-test-ini-XXXXXX");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    assert_int_equal(write(fd, text, strlen(text)), (ssize_t)strlen(text));
    close(fd);
    return path;
}

static void loads_keys_and_skips_other_sections(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    char why[300];
    char *path = write_file("[controller]\nkp_V_per_m = 5\n\n[dynamics]\nmass_kg = 0.02\n"
                            "[hysteresis]\nmodel = none\n[sensor]\nnoise_seed = 0x10\n");
    assert_int_equal(plant_config_load(path, &c, why, sizeof why), 0);
    assert_near(c.mass_kg, 0.02, 0.0);
    assert_false(c.hysteresis_enabled);
    assert_int_equal(c.noise_seed, 16);
    assert_near(c.stiffness_N_per_m, 2.0e8, 0.0); /* untouched default */
    unlink(path);
}

static void reports_errors_with_line(void **state)
{
    (void)state;
    plant_config_t c;
    plant_config_default(&c);
    char why[300];
    char *path = write_file("[dynamics]\nmass_kg = 0.02\nmas_kg = 1\n");
    assert_int_equal(plant_config_load(path, &c, why, sizeof why), PLANT_E_CONFIG);
    assert_non_null(strstr(why, ":3: [dynamics] unknown key 'mas_kg'"));
    unlink(path);
    path = write_file("[amplifier]\nmax_V = lots\n");
    assert_int_equal(plant_config_load(path, &c, why, sizeof why), PLANT_E_CONFIG);
    assert_non_null(strstr(why, "expected a finite number, got 'lots'"));
    unlink(path);
    path = write_file("[hysteresis]\nmodel = preisach\n");
    assert_int_equal(plant_config_load(path, &c, why, sizeof why), PLANT_E_CONFIG);
    assert_non_null(strstr(why, "'preisach' is not one of: none bouc-wen"));
    unlink(path);
    assert_int_equal(plant_config_load("/nonexistent/x.ini", &c, why, sizeof why), PLANT_E_CONFIG);
    assert_non_null(strstr(why, "cannot open"));
}

typedef struct {
    double thresholds_V[40];
    int n_thresholds;
    double gain;
} list_cfg_t;

static const pea_ini_key_t list_keys[] = {
    PEA_INI_LIST_KEY("mpi", "thresholds_V", list_cfg_t, thresholds_V, n_thresholds),
    PEA_INI_KEY("mpi", "gain", PEA_INI_DOUBLE, list_cfg_t, gain),
};

static void lists_and_long_lines(void **state)
{
    (void)state;
    /* 40 values on one line of ~800 characters: beyond inih's old 200-character limit. */
    char text[2048] = "# identified\n[mpi]\nthresholds_V = ";
    for (int i = 0; i < 40; i++) {
        char item[32];
        snprintf(item, sizeof item, "%s%.12g", i ? ", " : "", 3.75 * i + 1e-9);
        strcat(text, item);
    }
    strcat(text, "   ; 40 plays\ngain=2\n");
    assert_true(strlen(text) > 600);
    list_cfg_t c = {0};
    char why[300];
    assert_int_equal(pea_ini_load_string(text, "t.ini", list_keys, 2, &c, why, sizeof why), 0);
    assert_int_equal(c.n_thresholds, 40);
    assert_near(c.thresholds_V[39], 3.75 * 39 + 1e-9, 1e-12);
    assert_near(c.gain, 2.0, 0.0);
    /* One value too many, an empty item, a word: each refused with the line. */
    assert_int_equal(pea_ini_load_string("[mpi]\ngain = 1\nthresholds_V = 1,,2\n", "t.ini", list_keys, 2, &c,
                                         why, sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:3: [mpi] thresholds_V: expected numbers separated by commas"));
    assert_int_equal(pea_ini_load_string("[mpi]\nthresholds_V = 1, x\n", "t.ini", list_keys, 2, &c, why,
                                         sizeof why), -1);
    assert_non_null(strstr(why, "got 'x'"));
    char many[1024] = "[mpi]\nthresholds_V = 0";
    for (int i = 0; i < 40; i++)
        strcat(many, ", 1");
    assert_int_equal(pea_ini_load_string(many, "t.ini", list_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "more than 40 values"));
    /* Syntax errors name their line. */
    assert_int_equal(pea_ini_load_string("[mpi\n", "t.ini", list_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:1: a section line must be [name]"));
    assert_int_equal(pea_ini_load_string("gain = 1\n", "t.ini", list_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "before any [section]"));
    assert_int_equal(pea_ini_load_string("[mpi]\n\njust words\n", "t.ini", list_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:3: expected key = value"));
}

typedef struct {
    double period_s;
    double taus_s[4];
    int n_taus;
} ranged_cfg_t;

static const pea_ini_key_t ranged_keys[] = {
    PEA_INI_RANGE_KEY("plant", "period_s", PEA_INI_DOUBLE, ranged_cfg_t, period_s, 1e-6, 1.0),
    PEA_INI_RANGE_LIST_KEY("creep", "taus_s", ranged_cfg_t, taus_s, n_taus, 1e-3, HUGE_VAL),
};

/* A typo must not be skipped: an unknown section, a key set twice, a NUL byte, a
 * value outside its range are errors with the line; another node's section is not. */
static void refuses_what_would_pass_silently(void **state)
{
    (void)state;
    ranged_cfg_t c = {0};
    char why[600];
    assert_int_equal(pea_ini_load_string("[plant]\nperiod_s = 1e-3\n[controller]\nkp_V_per_m = 5\n[run]\nx = 1\n",
                                         "t.ini", ranged_keys, 2, &c, why, sizeof why), 0);
    assert_near(c.period_s, 1e-3, 0.0);
    assert_int_equal(pea_ini_load_string("[plant]\nperiod_s = 1e-3\n\n[controler]\nkp_V_per_m = 5\n", "t.ini",
                                         ranged_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:4: unknown section [controler]; the sections are: plant amplifier"));
    assert_int_equal(pea_ini_load_string("[sensors]\n", "t.ini", ranged_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:1: unknown section [sensors]"));
    /* Twice in one file, also in another node's section (each node reads the whole file). */
    assert_int_equal(pea_ini_load_string("[plant]\nperiod_s = 1e-3\n; later\nperiod_s = 2e-3\n", "t.ini",
                                         ranged_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:4: [plant] period_s is set twice (first on line 2)"));
    assert_int_equal(pea_ini_load_string("[controller]\nmode = fb\n[plant]\n[controller]\nmode = ff\n", "t.ini",
                                         ranged_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:5: [controller] mode is set twice (first on line 2)"));
    /* Ranges, with the unit of the key's name. */
    c.period_s = 1e-3;
    assert_int_equal(pea_ini_load_string("[plant]\nperiod_s = 1e-300\n", "t.ini", ranged_keys, 2, &c, why,
                                         sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:2: [plant] period_s: 1e-300 is out of range: must be in [1e-06, 1] s"));
    assert_near(c.period_s, 1e-3, 0.0);
    assert_int_equal(pea_ini_load_string("[creep]\ntaus_s = 1, 1e-4\n", "t.ini", ranged_keys, 2, &c, why,
                                         sizeof why), -1);
    assert_non_null(strstr(why, "t.ini:2: [creep] taus_s: 0.0001 is out of range: must be >= 0.001 s"));
    /* The command line gets the same checks. */
    assert_int_equal(pea_ini_set(ranged_keys, 2, "plant", "period_s", "2e-4", &c, why, sizeof why), 0);
    assert_near(c.period_s, 2e-4, 0.0);
    assert_int_equal(pea_ini_set(ranged_keys, 2, "plant", "period_s", "10", &c, why, sizeof why), -1);
    assert_non_null(strstr(why, "[plant] period_s: 10 is out of range: must be in [1e-06, 1] s"));
    /* Text after a NUL byte would be skipped by a C-string reader: the file is refused. */
    static const char with_nul[] = "[plant]\nperiod_s = 1e-3\n\0[sensors]\n";
    char *path = write_file("");
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(with_nul, 1, sizeof with_nul - 1, f), sizeof with_nul - 1);
    fclose(f);
    assert_int_equal(pea_ini_load(path, ranged_keys, 2, &c, why, sizeof why), -1);
    assert_non_null(strstr(why, ":3: a NUL byte"));
    unlink(path);
    /* Where a key was set, for messages about it. */
    path = write_file("[run]\nduration_s = 1\n[plant]\n\nperiod_s = 1e-3  ; here\n");
    assert_int_equal(pea_ini_line_of(path, "plant", "period_s"), 5);
    assert_int_equal(pea_ini_line_of(path, "run", "period_s"), 0);
    unlink(path);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(loads_keys_and_skips_other_sections),
        cmocka_unit_test(reports_errors_with_line),
        cmocka_unit_test(lists_and_long_lines),
        cmocka_unit_test(refuses_what_would_pass_silently),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
