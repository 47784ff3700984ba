/* fmu_import: steps any FMI 2.0 co-simulation FMU: unzipped with libzip into a private
 * temporary folder, modelDescription.xml read with expat, the linux64 binary dlopen'ed.
 * One real input and one real output, named by the caller.
 *
 * create allocates and can fail (NULL, a one-line reason in why): not a zip, no
 * modelDescription.xml, fmiVersion not 2.0, no CoSimulation, a named variable missing or
 * not Real, a binary that does not load or lacks an fmi2 function, instantiation or
 * initialization refused. step does not allocate; it returns 0 or FMU_IMPORT_E_STEP (the
 * FMU's doStep or get/set failed), after which the FMU is not stepped again. */
#ifndef PEA_FMU_IMPORT_H
#define PEA_FMU_IMPORT_H

#include <stddef.h>

typedef enum { FMU_IMPORT_OK = 0, FMU_IMPORT_E_STEP = -1 } fmu_import_error_t;

typedef struct {
    const char *path;                /* the .fmu */
    const char *input;               /* the Real input the command voltage goes to */
    const char *output;              /* the Real output read as the position */
    double step_s;                   /* communication step */
} fmu_import_config_t;

typedef struct fmu_import fmu_import_t;

fmu_import_t *fmu_import_create(const fmu_import_config_t *cfg, char *why, size_t why_bytes);
void fmu_import_destroy(fmu_import_t *f);

/* Sets the input to u, steps from t_s over step_s, reads the output into *y. */
int fmu_import_step(fmu_import_t *f, double t_s, double u, double *y);

/* Reads the output into *y without stepping (after create: the initial output). */
int fmu_import_output(fmu_import_t *f, double *y);

/* The FMU's last warning or error ("" when none): why a step failed. */
const char *fmu_import_message(const fmu_import_t *f);

#endif
