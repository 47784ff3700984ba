/* plant_fmu: plant_sim's actuator taken from an FMI 2.0 co-simulation FMU instead of
 * the built-in model ([fmu] file; fmi/fmu_import.h steps it). The command, clamped by
 * [amplifier] gain, min_V and max_V as for the built-in model (and counted the same
 * way), is the FMU's input, held over one sample: one doStep of [plant]
 * sample_period_s. Its output is the sensor sample, and PEA_TRUTH's position_m; the
 * states an FMU does not name (amplifier, stack, hysteresis) are NaN.
 *
 * create allocates and can fail (NULL, a one-line reason in why: fmu_import_create's).
 * step neither allocates nor prints: PLANT_OK, PLANT_E_INPUT (a non-finite command,
 * nothing stepped) or PLANT_E_SOLVER (the FMU's doStep failed, or its output is not
 * finite: plant_fmu_message says why; it is not stepped again). */
#ifndef PEA_PLANT_FMU_H
#define PEA_PLANT_FMU_H

#include <stddef.h>

#include "plant.h"

#define PLANT_FMU_PATH_MAX 1024
#define PLANT_FMU_NAME_MAX 128

typedef struct {
    char file[PLANT_FMU_PATH_MAX];   /* the .fmu; "": the built-in model */
    char input[PLANT_FMU_NAME_MAX];  /* the Real input the command goes to (default u_V) */
    char output[PLANT_FMU_NAME_MAX]; /* the Real output read as the position (default measured_m) */
} plant_fmu_config_t;

typedef struct plant_fmu plant_fmu_t;

plant_fmu_t *plant_fmu_create(const plant_fmu_config_t *fmu, const plant_config_t *plant, char *why,
                              size_t why_bytes);
void plant_fmu_destroy(plant_fmu_t *p);
int plant_fmu_step(plant_fmu_t *p, double u_V);
const plant_state_t *plant_fmu_state(const plant_fmu_t *p);
const char *plant_fmu_message(const plant_fmu_t *p);

#endif
