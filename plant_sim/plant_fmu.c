/* plant_sim's actuator from a co-simulation FMU (plant_fmu.h). */
#include "plant_fmu.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmu_import.h"

struct plant_fmu {
    fmu_import_t *fmu;
    plant_config_t cfg;              /* sample period and the amplifier's clamp */
    plant_state_t state;
    char message[160];               /* why a step failed, when the FMU said nothing */
    bool failed;                     /* a step failed: never stepped again */
};

/* The truth after a step: the FMU's output is the only state it names. */
static void set_position(plant_fmu_t *p, int64_t k, double y_m)
{
    plant_state_t *st = &p->state;
    st->sample_index = k;
    st->t_s = (double)k * p->cfg.sample_period_s;
    st->position_m = st->sensor_filtered_m = st->measured_m = y_m;
}

plant_fmu_t *plant_fmu_create(const plant_fmu_config_t *fmu, const plant_config_t *plant, char *why,
                              size_t why_bytes)
{
    plant_fmu_t *p = calloc(1, sizeof *p);
    if (!p) {
        snprintf(why, why_bytes, "plant_fmu: out of memory");
        return NULL;
    }
    p->cfg = *plant;
    const fmu_import_config_t ic = {.path = fmu->file, .input = fmu->input, .output = fmu->output,
                                    .step_s = plant->sample_period_s};
    double y_m = NAN;
    p->fmu = fmu_import_create(&ic, why, why_bytes);
    if (!p->fmu)
        goto fail;
    if (fmu_import_output(p->fmu, &y_m) != FMU_IMPORT_OK || !isfinite(y_m)) {
        snprintf(why, why_bytes, "%s: its output '%s' at t = 0 is %s%s%s", fmu->file, fmu->output,
                 isfinite(y_m) ? "unreadable" : "not finite", fmu_import_message(p->fmu)[0] ? ": " : "",
                 fmu_import_message(p->fmu));
        goto fail;
    }
    p->state = (plant_state_t){.amplifier_V = NAN, .stack_m = NAN, .stack_velocity_m_per_s = NAN,
                               .hysteresis_m = NAN,
                               .command_V = plant_amplifier_target_V(plant, 0.0) / plant->amplifier_gain};
    set_position(p, 0, y_m);
    return p;
fail:
    plant_fmu_destroy(p);
    return NULL;
}

void plant_fmu_destroy(plant_fmu_t *p)
{
    if (!p)
        return;
    fmu_import_destroy(p->fmu);
    free(p);
}

int plant_fmu_step(plant_fmu_t *p, double u_V)
{
    if (!isfinite(u_V))
        return PLANT_E_INPUT;
    if (p->failed)
        return PLANT_E_SOLVER;
    const plant_config_t *c = &p->cfg;
    const double asked_V = c->amplifier_gain * u_V, target_V = plant_amplifier_target_V(c, u_V);
    if (target_V < asked_V || target_V > asked_V)
        p->state.clamped_commands++;
    const double command_V = target_V / c->amplifier_gain;
    double y_m;
    if (fmu_import_step(p->fmu, p->state.t_s, command_V, &y_m) != FMU_IMPORT_OK) {
        p->failed = true;
        return PLANT_E_SOLVER;
    }
    if (!isfinite(y_m)) { /* never published: a NaN position is no sample */
        p->failed = true;
        snprintf(p->message, sizeof p->message, "its output is %s after a step of %g V", isnan(y_m) ? "NaN" : "infinite",
                 command_V);
        return PLANT_E_SOLVER;
    }
    p->state.command_V = command_V;
    p->state.solver_steps++;
    set_position(p, p->state.sample_index + 1, y_m);
    return PLANT_OK;
}

const plant_state_t *plant_fmu_state(const plant_fmu_t *p) { return &p->state; }

const char *plant_fmu_message(const plant_fmu_t *p)
{
    return p->message[0] ? p->message : p->fmu ? fmu_import_message(p->fmu) : "";
}
