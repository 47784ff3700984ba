/* INI keys of the plant (the presets in config/actuators). Every key carries its unit. */
#include "plant.h"
#include "plant_config.h"

#include <stdio.h>

static const char *const hysteresis_models[] = {"none", "bouc-wen", "mpi", NULL};

typedef plant_config_ini_t plant_ini_t;

#define K(sec, name, type, field) PEA_INI_KEY(sec, name, type, plant_ini_t, plant.field)
static const pea_ini_key_t plant_keys[] = {
    PEA_INI_RANGE_KEY("plant", "sample_period_s", PEA_INI_DOUBLE, plant_ini_t, plant.sample_period_s,
                      PEA_SAMPLE_PERIOD_MIN_S, PEA_SAMPLE_PERIOD_MAX_S),
    PEA_INI_RANGE_KEY("plant", "channels", PEA_INI_INT, plant_ini_t, plant.channels, 1, PLANT_CHANNELS_MAX),
    K("amplifier", "gain", PEA_INI_DOUBLE, amplifier_gain),
    K("amplifier", "bandwidth_Hz", PEA_INI_DOUBLE, amplifier_bandwidth_Hz),
    K("amplifier", "min_V", PEA_INI_DOUBLE, amplifier_min_V),
    K("amplifier", "max_V", PEA_INI_DOUBLE, amplifier_max_V),
    PEA_INI_CHOICE_KEY("hysteresis", "model", plant_ini_t, hysteresis_model, hysteresis_models),
    K("hysteresis", "d_m_per_V", PEA_INI_DOUBLE, bouc_wen.d_m_per_V),
    K("hysteresis", "alpha", PEA_INI_DOUBLE, bouc_wen.alpha),
    K("hysteresis", "beta_per_V", PEA_INI_DOUBLE, bouc_wen.beta_per_V),
    K("hysteresis", "gamma_per_V", PEA_INI_DOUBLE, bouc_wen.gamma_per_V),
    K("hysteresis", "n", PEA_INI_DOUBLE, bouc_wen.n),
    K("hysteresis", "h_scale_m", PEA_INI_DOUBLE, bouc_wen.h_scale_m),
    /* model = mpi: the forward MPI of seed 001 (docs/papers.md), in pea_identify --model mpi's keys */
    PEA_INI_LIST_KEY("mpi", "play_threshold_V", plant_ini_t, plant.mpi.play_threshold, plant.mpi.n_play),
    PEA_INI_LIST_KEY("mpi", "play_weight_m_per_V", plant_ini_t, plant.mpi.play_weight, n_play_weights),
    PEA_INI_LIST_KEY("mpi", "dead_zone_threshold_m", plant_ini_t, plant.mpi.dead_zone_threshold,
                     plant.mpi.n_dead_zone),
    PEA_INI_LIST_KEY("mpi", "dead_zone_weight", plant_ini_t, plant.mpi.dead_zone_weight, n_dead_zone_weights),
    K("dynamics", "mass_kg", PEA_INI_DOUBLE, mass_kg),
    K("dynamics", "damping_N_s_per_m", PEA_INI_DOUBLE, damping_N_s_per_m),
    K("dynamics", "stiffness_N_per_m", PEA_INI_DOUBLE, stiffness_N_per_m),
    K("dynamics", "amplification", PEA_INI_DOUBLE, amplification),
    PEA_INI_LIST_KEY("creep", "gains_m_per_V", plant_ini_t, plant.creep_gain_m_per_V, plant.creep_n),
    PEA_INI_RANGE_LIST_KEY("creep", "time_constants_s", plant_ini_t, plant.creep_time_constant_s,
                           plant.creep_n_time_constants, PEA_SAMPLE_PERIOD_MIN_S, PEA_DURATION_MAX_S),
    K("sensor", "bandwidth_Hz", PEA_INI_DOUBLE, sensor_bandwidth_Hz),
    K("sensor", "offset_m", PEA_INI_DOUBLE, sensor_offset_m),
    K("sensor", "noise_rms_m", PEA_INI_DOUBLE, sensor_noise_rms_m),
    K("sensor", "resolution_m", PEA_INI_DOUBLE, sensor_resolution_m),
    K("sensor", "noise_seed", PEA_INI_UINT64, noise_seed),
    PEA_INI_CHOICE_KEY("solver", "mechanics", plant_ini_t, mechanics, plant_mechanics_names),
    K("solver", "exact_nodes", PEA_INI_INT, exact_nodes),
    K("solver", "relative_tolerance", PEA_INI_DOUBLE, relative_tolerance),
    K("solver", "absolute_tolerance_m", PEA_INI_DOUBLE, absolute_tolerance_m),
    PEA_INI_CHOICE_KEY("solver", "method", plant_ini_t, solver_method, plant_method_names),
    K("solver", "max_order", PEA_INI_INT, max_order),
    K("solver", "stability_limit_detection", PEA_INI_BOOL, stability_limit_detection),
    PEA_INI_CHOICE_KEY("solver", "restart", plant_ini_t, solver_restart, plant_restart_names),
    K("solver", "initial_step_from_previous", PEA_INI_BOOL, initial_step_from_previous),
};
#undef K

void plant_config_to_ini(const plant_config_t *cfg, plant_config_ini_t *ini)
{
    *ini = (plant_ini_t){
        .plant = *cfg,
        .hysteresis_model = !cfg->hysteresis_enabled ? 0 : cfg->hysteresis_model == PLANT_HYSTERESIS_MPI ? 2 : 1,
        .mechanics = (int)cfg->mechanics,
        .n_play_weights = cfg->mpi.n_play,
        .n_dead_zone_weights = cfg->mpi.n_dead_zone,
        .solver_method = (int)cfg->solver_method,
        .solver_restart = (int)cfg->solver_restart,
    };
}

const pea_ini_key_t *plant_config_keys(size_t *n_keys)
{
    *n_keys = sizeof plant_keys / sizeof plant_keys[0];
    return plant_keys;
}

int plant_config_load(const char *path, plant_config_t *cfg, char *why, size_t why_bytes)
{
    plant_ini_t ini;
    plant_config_to_ini(cfg, &ini);
    if (pea_ini_load(path, plant_keys, sizeof plant_keys / sizeof plant_keys[0], &ini, why, why_bytes) != 0)
        return PLANT_E_CONFIG;
    if (ini.n_play_weights != ini.plant.mpi.n_play || ini.n_dead_zone_weights != ini.plant.mpi.n_dead_zone) {
        snprintf(why, why_bytes, "%s: [mpi] needs as many play_weight_m_per_V as play_threshold_V and as many "
                 "dead_zone_weight as dead_zone_threshold_m", path);
        return PLANT_E_CONFIG;
    }
    ini.plant.hysteresis_enabled = ini.hysteresis_model != 0;
    if (ini.hysteresis_model != 0)
        ini.plant.hysteresis_model = ini.hysteresis_model == 2 ? PLANT_HYSTERESIS_MPI : PLANT_HYSTERESIS_BOUC_WEN;
    ini.plant.mechanics = (plant_mechanics_t)ini.mechanics;
    ini.plant.solver_method = (plant_method_t)ini.solver_method;
    ini.plant.solver_restart = (plant_restart_t)ini.solver_restart;
    *cfg = ini.plant;
    return PLANT_OK;
}

static void print_list(FILE *out, const char *key, int n, const double *v)
{
    fprintf(out, "%s =", key);
    for (int i = 0; i < n; i++)
        fprintf(out, "%s %.17g", i ? "," : "", v[i]);
    fprintf(out, "\n");
}

void plant_config_print(FILE *out, const plant_config_t *c)
{
    fprintf(out, "[plant]\nsample_period_s = %.9g\nchannels = %d\n", c->sample_period_s, c->channels);
    fprintf(out, "[amplifier]\ngain = %.9g\nbandwidth_Hz = %.9g\nmin_V = %.9g\nmax_V = %.9g\n",
            c->amplifier_gain, c->amplifier_bandwidth_Hz, c->amplifier_min_V, c->amplifier_max_V);
    fprintf(out, "[hysteresis]\nmodel = %s\nd_m_per_V = %.9g\nalpha = %.9g\nbeta_per_V = %.9g\n"
                 "gamma_per_V = %.9g\nn = %.9g\nh_scale_m = %.9g\n",
            hysteresis_models[!c->hysteresis_enabled ? 0 : c->hysteresis_model == PLANT_HYSTERESIS_MPI ? 2 : 1],
            c->bouc_wen.d_m_per_V, c->bouc_wen.alpha, c->bouc_wen.beta_per_V,
            c->bouc_wen.gamma_per_V, c->bouc_wen.n, c->bouc_wen.h_scale_m);
    fprintf(out, "[dynamics]\nmass_kg = %.9g\ndamping_N_s_per_m = %.9g\nstiffness_N_per_m = %.9g\n"
                 "amplification = %.9g\n", c->mass_kg, c->damping_N_s_per_m, c->stiffness_N_per_m,
            c->amplification);
    fprintf(out, "[mpi]\n");
    print_list(out, "play_threshold_V", c->mpi.n_play, c->mpi.play_threshold);
    print_list(out, "play_weight_m_per_V", c->mpi.n_play, c->mpi.play_weight);
    print_list(out, "dead_zone_threshold_m", c->mpi.n_dead_zone, c->mpi.dead_zone_threshold);
    print_list(out, "dead_zone_weight", c->mpi.n_dead_zone, c->mpi.dead_zone_weight);
    fprintf(out, "[creep]\ngains_m_per_V =");
    for (int i = 0; i < c->creep_n; i++)
        fprintf(out, "%s %.9g", i ? "," : "", c->creep_gain_m_per_V[i]);
    fprintf(out, "\ntime_constants_s =");
    for (int i = 0; i < c->creep_n_time_constants; i++)
        fprintf(out, "%s %.9g", i ? "," : "", c->creep_time_constant_s[i]);
    fprintf(out, "\n");
    fprintf(out, "[sensor]\nbandwidth_Hz = %.9g\noffset_m = %.9g\nnoise_rms_m = %.9g\nresolution_m = %.9g\n"
                 "noise_seed = %llu\n", c->sensor_bandwidth_Hz, c->sensor_offset_m, c->sensor_noise_rms_m,
            c->sensor_resolution_m, (unsigned long long)c->noise_seed);
    fprintf(out, "[solver]\nmechanics = %s\nexact_nodes = %d\n", plant_mechanics_names[c->mechanics],
            c->exact_nodes);
    fprintf(out, "relative_tolerance = %.9g\nabsolute_tolerance_m = %.9g\nmethod = %s\n"
                 "max_order = %d\nstability_limit_detection = %s\nrestart = %s\n"
                 "initial_step_from_previous = %s\n",
            c->relative_tolerance, c->absolute_tolerance_m, plant_method_names[c->solver_method],
            c->max_order, c->stability_limit_detection ? "true" : "false",
            plant_restart_names[c->solver_restart], c->initial_step_from_previous ? "true" : "false");
}
