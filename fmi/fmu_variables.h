/* fmu_variables: the variables of the plant FMU, one table that both the FMU binary
 * (pea_plant_fmu.c: value references) and its description (fmu_describe.c:
 * modelDescription.xml) read, so the two cannot disagree. A variable's value reference
 * is its index in the table. Nothing here allocates. */
#ifndef PEA_FMU_VARIABLES_H
#define PEA_FMU_VARIABLES_H

#include <stdbool.h>
#include <stddef.h>

#include "plant.h"

/* The FMU's modelIdentifier (the binary's name) and the GUID of this variable layout:
 * change the GUID whenever the table changes. */
#define FMU_MODEL_IDENTIFIER "pea_plant"
#define FMU_GUID "{5f0c7e1a-2b3d-4c5e-9f60-7a8b9c0d1e26}"
/* The configuration the FMU starts from, under resources/ (plant_config_print's text). */
#define FMU_CONFIG_FILE "plant.ini"

typedef enum { FMU_PARAMETER, FMU_INPUT, FMU_OUTPUT } fmu_causality_t;
typedef enum { FMU_REAL, FMU_INTEGER } fmu_type_t;

typedef struct {
    const char *name;
    fmu_causality_t causality;
    fmu_type_t type;
    const char *unit;         /* a name of fmu_units[], "" for none */
    size_t offset;            /* parameter: in plant_config_t; output: in plant_state_t
                                 (Real: double, Integer: int); input: unused */
    const char *description;
} fmu_variable_t;

extern const fmu_variable_t fmu_variables[];
extern const size_t fmu_n_variables;

/* The value reference of the one input (the command voltage). */
#define FMU_VR_COMMAND 0u

/* SI base-unit exponents of every unit a variable names (modelDescription's
 * UnitDefinitions). */
typedef struct {
    const char *name;
    int kg, m, s, A;
} fmu_unit_t;

extern const fmu_unit_t fmu_units[];
extern const size_t fmu_n_units;

/* The value of a parameter or output as a double (Integer ones converted). */
double fmu_variable_get(const fmu_variable_t *v, const plant_config_t *cfg, const plant_state_t *state);

#endif
