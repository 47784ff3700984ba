/* Reading plant_config_t from INI files (sections plant, amplifier, hysteresis,
 * dynamics, sensor, solver). Keys not in the file keep their current value, so
 * several files apply in order: a preset, then an experiment's overrides. */
#ifndef PEA_PLANT_CONFIG_H
#define PEA_PLANT_CONFIG_H

#include <stddef.h>
#include <stdio.h>

#include "pea_ini.h"
#include "plant.h"

/* 0 ok; PLANT_E_CONFIG with "file:line: why" in why. Does not check ranges:
 * plant_config_check does. */
int plant_config_load(const char *path, plant_config_t *cfg, char *why, size_t why_bytes);

/* Writes cfg as INI text that plant_config_load reads back to the same values. */
void plant_config_print(FILE *out, const plant_config_t *cfg);

#endif
