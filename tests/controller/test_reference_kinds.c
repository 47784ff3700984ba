/* Staircase and CSV references at chosen instants, by hand. */
#include "pea_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "reference.h"

static void staircase_plateaus(void **state)
{
    (void)state;
    reference_config_t c;
    reference_config_default(&c);
    c.kind = REFERENCE_STAIRCASE;
    c.min_m = 1e-6;
    snprintf(c.levels_m, sizeof c.levels_m, "2e-6, 5e-6 10e-6");
    c.dwell_s = 0.5;
    c.repeats = 2;
    char why[256];
    reference_t *r = reference_create(&c, why, sizeof why);
    assert_non_null(r);
    /* plateaus of 0.5 s: [low, high] x 2 per level: level j spans 2 s from 2 j s.
     * t = 0.2: low; 0.7: 1 + 2 um; 1.7: 1 + 2 (second cycle); 2.6: 1 + 5; 4.9: 1 + 10;
     * 5.9: low, 6.1: after the last level: low. */
    const double t[] = {0.2, 0.7, 1.2, 1.7, 2.6, 4.9, 5.9, 6.1};
    const double want[] = {1e-6, 3e-6, 1e-6, 3e-6, 6e-6, 11e-6, 11e-6, 1e-6};
    const int level[] = {0, 0, 0, 0, 1, 2, 2, -1};
    for (int i = 0; i < 8; i++) {
        reference_point_t p = reference_sample(r, t[i]);
        assert_near(p.r_m, want[i], 1e-18);
        assert_near(p.dr_m_per_s, 0.0, 0.0);
        assert_int_equal(reference_level_index(r, t[i]), level[i]);
        double rr, dr;
        reference_eval(&c, t[i], &rr, &dr); /* the pure form agrees */
        assert_near(rr, want[i], 1e-18);
    }
    reference_destroy(r);
    snprintf(c.levels_m, sizeof c.levels_m, "2e-6, oops");
    assert_int_equal(reference_config_check(&c), -1);
    assert_null(reference_create(&c, why, sizeof why));
    c.levels_m[0] = '\0';
    assert_int_equal(reference_config_check(&c), -1);
}

static void csv_interpolates(void **state)
{
    (void)state;
    char path[] = "/tmp/pea_test_reference_XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    FILE *f = fdopen(fd, "w");
    fputs("t_s,r_m\n0, 1e-6\n0.5, 3e-6\n# a comment\n1.5 2e-6\n", f);
    fclose(f);
    reference_config_t c;
    reference_config_default(&c);
    c.kind = REFERENCE_CSV;
    snprintf(c.csv_path, sizeof c.csv_path, "%s", path);
    char why[256];
    reference_t *r = reference_create(&c, why, sizeof why);
    assert_non_null(r);
    /* 0.25: halfway 1 -> 3 um: 2 um, slope 4 um/s; 1.0: halfway 3 -> 2: 2.5 um, -1 um/s;
     * before and after the table: held. */
    reference_point_t p = reference_sample(r, 0.25);
    assert_near(p.r_m, 2e-6, 1e-18);
    assert_near(p.dr_m_per_s, 4e-6, 1e-18);
    p = reference_sample(r, 1.0);
    assert_near(p.r_m, 2.5e-6, 1e-18);
    assert_near(p.dr_m_per_s, -1e-6, 1e-18);
    assert_near(reference_sample(r, -1.0).r_m, 1e-6, 0.0);
    assert_near(reference_sample(r, 9.0).r_m, 2e-6, 0.0);
    reference_destroy(r);
    /* Time going backwards is refused with the line. */
    f = fopen(path, "w");
    fputs("0 1e-6\n1 2e-6\n0.5 3e-6\n", f);
    fclose(f);
    assert_null(reference_create(&c, why, sizeof why));
    assert_non_null(strstr(why, ":3:"));
    unlink(path);
    assert_null(reference_create(&c, why, sizeof why)); /* missing file */
    assert_non_null(strstr(why, "csv_path"));
}

static void sine_acceleration(void **state)
{
    (void)state;
    reference_config_t c;
    reference_config_default(&c); /* 20..220 um, 1 Hz: r'' = 100e-6 w^2 cos(w t) */
    char why[64];
    reference_t *r = reference_create(&c, why, sizeof why);
    double w = 2.0 * M_PI;
    assert_near(reference_sample(r, 0.0).ddr_m_per_s2, 100e-6 * w * w, 1e-15);
    assert_near(reference_sample(r, 0.5).ddr_m_per_s2, -100e-6 * w * w, 1e-15);
    reference_destroy(r);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(staircase_plateaus),
        cmocka_unit_test(csv_interpolates),
        cmocka_unit_test(sine_acceleration),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
