/* INI keys of the plant (the presets in config/actuators). Every key carries its unit. */
#include "plant.h"
#include "plant_config.h"

#include <stdio.h>

static const char *const hysteresis_models[] = {"none", "bouc-wen", NULL};

typedef struct {
    plant_config_t plant;
    int hysteresis_model;
} plant_ini_t;

#define K(sec, name, type, field) PEA_INI_KEY(sec, name, type, plant_ini_t, plant.field)
static const pea_ini_key_t plant_keys[] = {
    K("plant", "sample_period_s", PEA_INI_DOUBLE, sample_period_s),
    K("amplifier", "bandwidth_Hz", PEA_INI_DOUBLE, amplifier_bandwidth_Hz),
    K("amplifier", "min_V", PEA_INI_DOUBLE, amplifier_min_V),
    K("amplifier", "max_V", PEA_INI_DOUBLE, amplifier_max_V),
    PEA_INI_CHOICE_KEY("hysteresis", "model", plant_ini_t, hysteresis_model, hysteresis_models),
    K("hysteresis", "d_m_per_V", PEA_INI_DOUBLE, bouc_wen.d_m_per_V),
    K("hysteresis", "alpha", PEA_INI_DOUBLE, bouc_wen.alpha),
    K("hysteresis", "beta_per_V", PEA_INI_DOUBLE, bouc_wen.beta_per_V),
    K("hysteresis", "gamma_per_V", PEA_INI_DOUBLE, bouc_wen.gamma_per_V),
    K("hysteresis", "n", PEA_INI_DOUBLE, bouc_wen.n),
    K("dynamics", "mass_kg", PEA_INI_DOUBLE, mass_kg),
    K("dynamics", "damping_N_s_per_m", PEA_INI_DOUBLE, damping_N_s_per_m),
    K("dynamics", "stiffness_N_per_m", PEA_INI_DOUBLE, stiffness_N_per_m),
    K("dynamics", "amplification", PEA_INI_DOUBLE, amplification),
    K("sensor", "offset_m", PEA_INI_DOUBLE, sensor_offset_m),
    K("sensor", "noise_rms_m", PEA_INI_DOUBLE, sensor_noise_rms_m),
    K("sensor", "resolution_m", PEA_INI_DOUBLE, sensor_resolution_m),
    K("sensor", "noise_seed", PEA_INI_UINT64, noise_seed),
    K("solver", "relative_tolerance", PEA_INI_DOUBLE, relative_tolerance),
    K("solver", "max_order", PEA_INI_INT, max_order),
};
#undef K

int plant_config_load(const char *path, plant_config_t *cfg, char *why, size_t why_bytes)
{
    plant_ini_t ini = {.plant = *cfg, .hysteresis_model = cfg->hysteresis_enabled ? 1 : 0};
    if (pea_ini_load(path, plant_keys, sizeof plant_keys / sizeof plant_keys[0], &ini, why, why_bytes) != 0)
        return PLANT_E_CONFIG;
    ini.plant.hysteresis_enabled = ini.hysteresis_model == 1;
    *cfg = ini.plant;
    return PLANT_OK;
}
