/* Reading plant_config_t from INI files (sections plant, amplifier, hysteresis,
 * dynamics, sensor, solver). Keys not in the file keep their current value, so
 * several files apply in order: a preset, then an experiment's overrides. */
#ifndef PEA_PLANT_CONFIG_H
#define PEA_PLANT_CONFIG_H

#include <stddef.h>
#include <stdio.h>

#include "pea_ini.h"
#include "plant.h"

/* plant_config_t as its INI keys see it (choices as indices, list lengths). */
typedef struct {
    plant_config_t plant;
    int hysteresis_model;            /* index into "none", "bouc-wen", "mpi" */
    int mechanics;                   /* index into plant_mechanics_names */
    int n_play_weights;              /* must equal plant.mpi.n_play */
    int n_dead_zone_weights;         /* must equal plant.mpi.n_dead_zone */
    int solver_method;               /* index into plant_method_names */
    int solver_restart;              /* index into plant_restart_names */
} plant_config_ini_t;

void plant_config_to_ini(const plant_config_t *cfg, plant_config_ini_t *ini);
/* The key table over plant_config_ini_t (the parameter registry lists it). */
const pea_ini_key_t *plant_config_keys(size_t *n_keys);

/* 0 ok; PLANT_E_CONFIG with "file:line: why" in why. Does not check ranges:
 * plant_config_check does. */
int plant_config_load(const char *path, plant_config_t *cfg, char *why, size_t why_bytes);

/* Writes cfg as INI text that plant_config_load reads back to the same values. */
void plant_config_print(FILE *out, const plant_config_t *cfg);

#endif
