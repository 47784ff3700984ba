/* The plant FMU's variables: the command input, the true states as outputs, and the
 * scalar keys of the actuator presets as parameters (the lists, [mpi] and [creep], and
 * the model choices stay in resources/plant.ini: a list has no FMI 2.0 scalar). */
#include "fmu_variables.h"

#define P(name, unit, field, text) {name, FMU_PARAMETER, FMU_REAL, unit, offsetof(plant_config_t, field), text}
#define O(name, unit, field, text) {name, FMU_OUTPUT, FMU_REAL, unit, offsetof(plant_state_t, field), text}

const fmu_variable_t fmu_variables[] = {
    {"u_V", FMU_INPUT, FMU_REAL, "V", 0, "command voltage, held over each sample (ZOH)"},
    O("position_m", "m", position_m, "true output displacement AF x, before the sensor"),
    O("amplifier_V", "V", amplifier_V, "amplifier output voltage (across the stack)"),
    O("stack_m", "m", stack_m, "stack displacement x"),
    O("stack_velocity_m_per_s", "m/s", stack_velocity_m_per_s, "stack velocity x'"),
    O("hysteresis_m", "m", hysteresis_m, "hysteresis state h"),
    O("sensor_filtered_m", "m", sensor_filtered_m, "sensor's low-passed displacement"),
    O("measured_m", "m", measured_m, "sensor output: offset, noise, quantisation"),
    O("command_V", "V", command_V, "command held over the last sample, after clamping"),
    P("sample_period_s", "s", sample_period_s, "[plant] sample period; doStep takes whole samples"),
    P("amplifier_gain", "V/V", amplifier_gain, "[amplifier] gain"),
    P("amplifier_bandwidth_Hz", "Hz", amplifier_bandwidth_Hz, "[amplifier] bandwidth_Hz (0: ideal)"),
    P("amplifier_min_V", "V", amplifier_min_V, "[amplifier] min_V"),
    P("amplifier_max_V", "V", amplifier_max_V, "[amplifier] max_V"),
    P("hysteresis_d_m_per_V", "m/V", bouc_wen.d_m_per_V, "[hysteresis] d_m_per_V"),
    P("hysteresis_alpha", "", bouc_wen.alpha, "[hysteresis] alpha"),
    P("hysteresis_beta_per_V", "1/V", bouc_wen.beta_per_V, "[hysteresis] beta_per_V"),
    P("hysteresis_gamma_per_V", "1/V", bouc_wen.gamma_per_V, "[hysteresis] gamma_per_V"),
    P("hysteresis_n", "", bouc_wen.n, "[hysteresis] n"),
    P("hysteresis_h_scale_m", "m", bouc_wen.h_scale_m, "[hysteresis] h_scale_m (scales h in the n > 1 terms)"),
    P("mass_kg", "kg", mass_kg, "[dynamics] mass_kg"),
    P("damping_N_s_per_m", "N.s/m", damping_N_s_per_m, "[dynamics] damping_N_s_per_m"),
    P("stiffness_N_per_m", "N/m", stiffness_N_per_m, "[dynamics] stiffness_N_per_m"),
    P("amplification", "m/m", amplification, "[dynamics] amplification"),
    P("sensor_bandwidth_Hz", "Hz", sensor_bandwidth_Hz, "[sensor] bandwidth_Hz (0: ideal)"),
    P("sensor_offset_m", "m", sensor_offset_m, "[sensor] offset_m"),
    P("sensor_noise_rms_m", "m", sensor_noise_rms_m, "[sensor] noise_rms_m"),
    P("sensor_resolution_m", "m", sensor_resolution_m, "[sensor] resolution_m"),
    P("relative_tolerance", "", relative_tolerance, "[solver] relative_tolerance (CVODE)"),
    P("absolute_tolerance_m", "m", absolute_tolerance_m, "[solver] absolute_tolerance_m"),
    {"exact_nodes", FMU_PARAMETER, FMU_INTEGER, "", offsetof(plant_config_t, exact_nodes),
     "[solver] exact_nodes (2..12)"},
};
const size_t fmu_n_variables = sizeof fmu_variables / sizeof fmu_variables[0];

const fmu_unit_t fmu_units[] = {
    {"V", 1, 2, -3, -1},    {"m", 0, 1, 0, 0},     {"m/s", 0, 1, -1, 0}, {"s", 0, 0, 1, 0},
    {"V/V", 0, 0, 0, 0},    {"Hz", 0, 0, -1, 0},   {"m/V", -1, -1, 3, 1}, {"1/V", -1, -2, 3, 1},
    {"kg", 1, 0, 0, 0},     {"N.s/m", 1, 0, -1, 0}, {"N/m", 1, 0, -2, 0}, {"m/m", 0, 0, 0, 0},
};
const size_t fmu_n_units = sizeof fmu_units / sizeof fmu_units[0];

double fmu_variable_get(const fmu_variable_t *v, const plant_config_t *cfg, const plant_state_t *state)
{
    const char *base = v->causality == FMU_PARAMETER ? (const char *)cfg : (const char *)state;
    if (v->type == FMU_INTEGER)
        return (double)*(const int *)(const void *)(base + v->offset);
    return *(const double *)(const void *)(base + v->offset);
}
