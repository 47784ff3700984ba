/* Table-driven INI loading, through the plant's keys. */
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

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(loads_keys_and_skips_other_sections),
        cmocka_unit_test(reports_errors_with_line),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
