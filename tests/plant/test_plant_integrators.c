/* The integrator is chosen once at create: an exact-mode plant never creates CVODE
 * (CVodeCreate is wrapped at link time, -Wl,--wrap, and its calls counted), a CVODE
 * plant creates it once, and both run the same model from the same start. */
#include "pea_test.h"

#include "plant.h"

static int cvode_creates;

void *__real_CVodeCreate(int lmm, void *sunctx);
void *__wrap_CVodeCreate(int lmm, void *sunctx);
void *__wrap_CVodeCreate(int lmm, void *sunctx)
{
    cvode_creates++;
    return __real_CVodeCreate(lmm, sunctx);
}

static plant_t *create_and_run(plant_mechanics_t mechanics, double *position_m)
{
    plant_config_t c;
    plant_config_default(&c);
    c.mechanics = mechanics;
    plant_t *p = plant_create(&c, NULL, 0);
    assert_non_null(p);
    for (int k = 0; k < 100; k++)
        assert_int_equal(plant_step(p, 100.0), PLANT_OK);
    *position_m = plant_state(p)->position_m;
    return p;
}

static void exact_mode_never_creates_cvode(void **state)
{
    (void)state;
    double exact_m, cvode_m;
    cvode_creates = 0;
    plant_t *p = create_and_run(PLANT_MECHANICS_EXACT, &exact_m);
    assert_int_equal(cvode_creates, 0);
    plant_solver_stats_t s;
    plant_solver_stats(p, &s);
    assert_int_equal(s.restarts, 0);
    assert_int_equal(s.rhs_evals, 0);
    plant_destroy(p);
    p = create_and_run(PLANT_MECHANICS_CVODE, &cvode_m);
    assert_int_equal(cvode_creates, 1);
    plant_solver_stats(p, &s);
    assert_true(s.rhs_evals > 0);
    plant_destroy(p);
    /* 10 ms after a 100 V step, near 150 um: the same model (measured 2.5 nm apart at
     * CVODE's default tolerances; test_plant_exact compares them at tight ones) */
    assert_true(exact_m > 1e-4);
    assert_near(exact_m, cvode_m, 5e-9);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(exact_mode_never_creates_cvode),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
