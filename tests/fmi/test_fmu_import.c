/* fmu_import against the exported FMU of apa230l: stepped with the same commands as the
 * built-in plant_t, every position equals it; each bad FMU (made by make_bad_fmus.py)
 * gives NULL and its reason, a failing doStep E_STEP, never a crash.
 * Usage: test_fmu_import DIR ACTUATOR.ini (DIR holds apa.fmu and the bad ones). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pea_test.h"
#include "fmu_import.h"
#include "plant_config.h"

static const char *dir, *actuator;

static fmu_import_t *open_fmu(const char *name, char *why, size_t n)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    fmu_import_config_t cfg = {.path = path, .input = "u_V", .output = "position_m", .step_s = 1e-4};
    return fmu_import_create(&cfg, why, n);
}

static void fmu_equals_built_in_plant(void **state)
{
    (void)state;
    char why[512] = "";
    plant_config_t cfg;
    plant_config_default(&cfg);
    assert_int_equal(plant_config_load(actuator, &cfg, why, sizeof why), 0);
    plant_t *plant = plant_create(&cfg, why, sizeof why);
    fmu_import_t *f = open_fmu("apa.fmu", why, sizeof why);
    if (!f)
        fail_msg("%s", why);
    assert_non_null(plant);
    double worst = 0.0;
    const int n = 5000;
    for (int k = 0; k < n; k++) {
        double t = k * cfg.sample_period_s;
        double u = k < 1000 ? 40.0 : k < 2000 ? 110.0 : 75.0 + 50.0 * sin(2.0 * M_PI * 10.0 * t);
        double y;
        assert_int_equal(fmu_import_step(f, t, u, &y), FMU_IMPORT_OK);
        assert_int_equal(plant_step(plant, u), PLANT_OK);
        worst = fmax(worst, fabs(y - plant_state(plant)->position_m));
    }
    printf("max |FMU - plant_t| position over %d samples: %g m (span ~%.1f um)\n", n, worst,
           plant_state(plant)->position_m * 1e6);
    assert_true(worst <= 1e-15);
    assert_true(plant_state(plant)->position_m > 1e-5);
    fmu_import_destroy(f);
    plant_destroy(plant);
}

static void bad(const char *name, const char *reason)
{
    char why[512] = "";
    fmu_import_t *f = open_fmu(name, why, sizeof why);
    printf("%s: %s\n", name, why);
    assert_null(f);
    if (!strstr(why, reason))
        fail_msg("%s: '%s' does not say '%s'", name, why, reason);
}

static void bad_fmus_are_refused(void **state)
{
    (void)state;
    bad("version3.fmu", "fmiVersion '3.0'");
    bad("no_output.fmu", "no Real variable 'position_m' (the output)");
    bad("bad_binary.fmu", "does not load");
    bad("not_a_zip.fmu", "not a readable FMU");
    bad("missing.fmu", "not a readable FMU");
}

static void failing_do_step_stops(void **state)
{
    (void)state;
    char why[512] = "";
    fmu_import_t *f = open_fmu("apa.fmu", why, sizeof why);
    assert_non_null(f);
    double y = 0.0;
    assert_int_equal(fmu_import_step(f, 0.0, 10.0, &y), FMU_IMPORT_OK);
    /* The plant FMU refuses a non-finite input in doStep (fmi2Error). */
    assert_int_equal(fmu_import_step(f, 1e-4, NAN, &y), FMU_IMPORT_E_STEP);
    assert_string_equal(fmu_import_message(f), "non-finite input u_V");
    assert_int_equal(fmu_import_step(f, 2e-4, 10.0, &y), FMU_IMPORT_E_STEP);
    fmu_import_destroy(f);
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: test_fmu_import DIR ACTUATOR.ini\n");
        return 2;
    }
    dir = argv[1];
    actuator = argv[2];
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(fmu_equals_built_in_plant),
        cmocka_unit_test(bad_fmus_are_refused),
        cmocka_unit_test(failing_do_step_stops),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
