#include "controller_node.h"

#include "pea_auth.h"
#include "pea_guard.h"
#include "pea_registry.h"
#include "pea_wire.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <pea/pea_command_t.h>
#include <pea/pea_controller_status_t.h>
#include <pea/pea_event_t.h>
#include <pea/pea_param_t.h>
#include <pea/pea_reference_t.h>
#include <pea/pea_sensor_t.h>

_Static_assert(CONTROLLER_CHANNELS_MAX == PEA_CHANNELS_MAX,
               "controller_node.h and pea_wire.h disagree on the channel count");
enum { FAULT_NONE = 0, FAULT_SENSOR_SILENCE = 1, FAULT_NON_FINITE = 2, FAULT_SECOND_SENDER = 3 };
enum { MODE_IDLE = 0 };
/* A sample index more than this far from the expected one is not adopted (a forged or
 * stray datagram) until SAMPLE_RESYNC consecutive ones confirm the jump. */
enum { SAMPLE_WINDOW = 1000, SAMPLE_RESYNC = 3 };
/* sensor_t.status bit 8: the sender paces the loop by simulated time (a lockstep
 * plant waits for its peers), so wall-clock silence is no fault (sensor_t.lcm). */
enum { SENSOR_STATUS_PACED = 8 };
/* Datagrams read without waiting before silence is judged: a controller that was itself
 * stopped finds the samples queued; bounded, so a flood of other traffic cannot defer
 * the judgement for ever. */
enum { SILENCE_DRAIN_MAX = 100000 };
/* A run whose commands sat at one bound for more than this share gets a warning event. */
#define SATURATION_WARN_SHARE 0.01

void controller_node_config_default(controller_node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    control_law_config_t *law = &cfg->law;
    control_law_config_default(law);
    /* PI for the APA230L at 10 kHz, designed here (seed 000's gains, docs/papers.md, are for a
     * continuous-time simulation and do not transfer): with the plant's static gain
     * G = d AF = 1.65e-6 m/V, ki T G = 0.15 per sample (crossover ~240 Hz, far below
     * the 5 kHz amplifier and the 18 kHz resonance) and kp G = 0.05. */
    law->pid.kp_V_per_m = 3.3e4;
    law->pid.ki_V_per_m_s = 9.8e8;
    law->pid.u_min_V = 0.0;
    law->pid.u_max_V = 150.0;
    law->sample_period_s = 1e-4;
    cfg->sensor_timeout_periods = 10000; /* 1 s at 10 kHz */
    cfg->channels = 1;
}

#define C_KEY(sec, name, type, field) PEA_INI_KEY(sec, name, type, controller_node_config_t, field)
#define C_RANGE(sec, name, type, field, lo, hi) \
    PEA_INI_RANGE_KEY(sec, name, type, controller_node_config_t, field, lo, hi)
static const pea_ini_key_t controller_keys[] = {
    PEA_INI_CHOICE_KEY("controller", "mode", controller_node_config_t, law.mode, control_mode_names),
    C_RANGE("controller", "sample_period_s", PEA_INI_DOUBLE, law.sample_period_s, PEA_SAMPLE_PERIOD_MIN_S,
            PEA_SAMPLE_PERIOD_MAX_S),
    C_RANGE("controller", "feedback_decimation", PEA_INI_INT, law.feedback_decimation, 1, 1e6),
    /* Gains: negative ones would be positive feedback; the bounds are orders of magnitude
     * above any design here (kp G ~ 0.05, ki T G ~ 0.15 with G ~ 1.65e-6 m/V). */
    C_RANGE("controller", "kp_V_per_m", PEA_INI_DOUBLE, law.pid.kp_V_per_m, 0.0, 1e10),
    C_RANGE("controller", "ki_V_per_m_s", PEA_INI_DOUBLE, law.pid.ki_V_per_m_s, 0.0, 1e14),
    C_RANGE("controller", "kd_V_s_per_m", PEA_INI_DOUBLE, law.pid.kd_V_s_per_m, 0.0, 1e6),
    C_RANGE("controller", "derivative_filter_s", PEA_INI_DOUBLE, law.pid.derivative_filter_s, 0.0,
            PEA_TIMEOUT_MAX_S),
    C_KEY("controller", "u_min_V", PEA_INI_DOUBLE, law.pid.u_min_V),
    C_KEY("controller", "u_max_V", PEA_INI_DOUBLE, law.pid.u_max_V),
    C_RANGE("controller", "sensor_timeout_periods", PEA_INI_INT, sensor_timeout_periods, 1, 1e8),
    C_RANGE("controller", "deadline_us", PEA_INI_DOUBLE, deadline_us, 0.0, 1e6 * PEA_SAMPLE_PERIOD_MAX_S),
    C_RANGE("controller", "channels", PEA_INI_INT, channels, 1, CONTROLLER_CHANNELS_MAX),
    C_RANGE("controller", "channel_time_offset_s", PEA_INI_DOUBLE, channel_time_offset_s, -PEA_DURATION_MAX_S,
            PEA_DURATION_MAX_S),
    PEA_INI_CHOICE_KEY("feedforward", "model", controller_node_config_t, law.feedforward.model,
                       feedforward_model_names),
    C_KEY("feedforward", "params_file", PEA_INI_STRING, law.feedforward.params_file),
    C_RANGE("feedforward", "gain_m_per_V", PEA_INI_DOUBLE, law.feedforward.gain_m_per_V, 1e-12, 1.0),
    C_KEY("feedforward", "amplification", PEA_INI_DOUBLE, law.feedforward.amplification),
    C_KEY("feedforward", "acceleration_gain_V_s2_per_m", PEA_INI_DOUBLE,
          law.feedforward.acceleration_gain_V_s2_per_m),
    C_KEY("mpc", "model_file", PEA_INI_STRING, law.mpc.model_file),
    C_KEY("mpc", "prediction_horizon", PEA_INI_INT, law.mpc.prediction_horizon),
    C_KEY("mpc", "control_horizon", PEA_INI_INT, law.mpc.control_horizon),
    C_KEY("mpc", "output_weight", PEA_INI_DOUBLE, law.mpc.output_weight),
    C_KEY("mpc", "move_weight", PEA_INI_DOUBLE, law.mpc.move_weight),
    C_KEY("mpc", "slack_weight", PEA_INI_DOUBLE, law.mpc.slack_weight),
    C_KEY("mpc", "input_min", PEA_INI_DOUBLE, law.mpc.input_min),
    C_KEY("mpc", "input_max", PEA_INI_DOUBLE, law.mpc.input_max),
    C_KEY("mpc", "driver_gain", PEA_INI_DOUBLE, law.mpc.driver_gain),
    C_KEY("mpc", "output_min_m", PEA_INI_DOUBLE, law.mpc.output_min_m),
    C_KEY("mpc", "output_max_m", PEA_INI_DOUBLE, law.mpc.output_max_m),
    C_KEY("mpc", "hysteresis_inverse", PEA_INI_BOOL, law.mpc.hysteresis_inverse),
    C_KEY("mpc", "max_iterations", PEA_INI_INT, law.mpc.max_iterations),
    C_KEY("mpc", "narx_file", PEA_INI_STRING, law.mpc.narx_file),
    C_KEY("mpc", "lstm_file", PEA_INI_STRING, law.mpc.lstm_file),
    C_KEY("mpc", "max_move", PEA_INI_DOUBLE, law.mpc.max_move),
    PEA_INI_CHOICE_KEY("mpc", "disturbance", controller_node_config_t, law.mpc.disturbance,
                       mpc_narx_disturbance_names),
};

/* What can change while the controller runs, and why the rest cannot (the registry
 * lists every key of the tables above and of [reference]). */
#define MPC_FIXED "the MPC's prediction matrices are condensed and factored at start (mpc_create)"
#define MPC_COST "linear MPC: the cost and its KKT factor rebuilt in place between two samples; the next solve starts cold"
#define MPC_SOFT "linear MPC: a soft output bound, the next solve's; only when both were set at start"
static const pea_tunable_t controller_tunables[] = {
    {"controller", "kp_V_per_m", PEA_TUNE_RUN, "bumpless: the integrator absorbs kp e, u does not jump"},
    {"controller", "ki_V_per_m_s", PEA_TUNE_RUN, "bumpless: the integrator keeps its value, the gain acts on the next errors"},
    {"controller", "kd_V_s_per_m", PEA_TUNE_RUN, "bumpless: the derivative state is rescaled and absorbed"},
    {"controller", "derivative_filter_s", PEA_TUNE_RUN, "the filter's next step uses it"},
    {"controller", "u_min_V", PEA_TUNE_TIGHTEN_MIN, "limits every mode's command; during a run only raised"},
    {"controller", "u_max_V", PEA_TUNE_TIGHTEN_MAX, "limits every mode's command; during a run only lowered"},
    {"controller", "mode", PEA_TUNE_FIXED, "the law's parts (PID, feedforward, MPC) are built at start"},
    {"controller", "sample_period_s", PEA_TUNE_FIXED, "every node of the loop runs at one period: restart them all"},
    {"controller", "feedback_decimation", PEA_TUNE_FIXED, "the PID is discretised with N T at start"},
    {"controller", "channels", PEA_TUNE_FIXED, "one law per channel is built at start; the rig's N is fixed"},
    {"controller", "channel_time_offset_s", PEA_TUNE_FIXED,
     "r_i is a function of t: a new offset would jump it"},
    {"feedforward", "gain_m_per_V", PEA_TUNE_RUN,
     "model linear; in ff+fb bumpless (the PID's integrator takes over the step of u_ff), in ff u moves with it"},
    {"feedforward", "acceleration_gain_V_s2_per_m", PEA_TUNE_RUN,
     "in ff+fb bumpless (the PID's integrator takes over the step of u_ff), in ff u moves with it"},
    {"feedforward", "model", PEA_TUNE_FIXED, "the hysteresis inverse is loaded and allocated at start"},
    {"feedforward", "params_file", PEA_TUNE_FIXED, "the hysteresis inverse is loaded and allocated at start"},
    {"feedforward", "amplification", PEA_TUNE_FIXED, "the Bouc-Wen inverse is built with it at start"},
    {"mpc", "prediction_horizon", PEA_TUNE_FIXED, MPC_FIXED}, {"mpc", "control_horizon", PEA_TUNE_FIXED, MPC_FIXED},
    {"mpc", "output_weight", PEA_TUNE_RUN, MPC_COST}, {"mpc", "move_weight", PEA_TUNE_RUN, MPC_COST},
    {"mpc", "slack_weight", PEA_TUNE_RUN, MPC_COST},
    {"mpc", "input_min", PEA_TUNE_TIGHTEN_MIN, "the MPC's hard input bound, the next solve's; during a run only raised"},
    {"mpc", "input_max", PEA_TUNE_TIGHTEN_MAX, "the MPC's hard input bound, the next solve's; during a run only lowered"},
    {"mpc", "output_min_m", PEA_TUNE_RUN, MPC_SOFT}, {"mpc", "output_max_m", PEA_TUNE_RUN, MPC_SOFT},
    {"reference", "min_m", PEA_TUNE_RUN, "the reference moves at once (a sine's offset and amplitude), the law follows"},
    {"reference", "max_m", PEA_TUNE_RUN, "the reference moves at once (a sine's offset and amplitude), the law follows"},
    {"reference", "frequency_Hz", PEA_TUNE_FIXED, "r is a function of t: a new frequency would jump its phase"},
    {"reference", "kind", PEA_TUNE_FIXED, "the reference's table (CSV, levels) is built at start"},
    {"reference", "csv_path", PEA_TUNE_FIXED, "the CSV is loaded at start"},
    {"reference", "levels_m", PEA_TUNE_FIXED, "the levels are parsed at start"},
};

int controller_node_config_load(const char *path, controller_node_config_t *cfg, char *why, size_t why_bytes)
{
    char ff[512], model[512], narx[512], lstm[512], csv[512];
    snprintf(ff, sizeof ff, "%s", cfg->law.feedforward.params_file);
    snprintf(model, sizeof model, "%s", cfg->law.mpc.model_file);
    snprintf(narx, sizeof narx, "%s", cfg->law.mpc.narx_file);
    snprintf(lstm, sizeof lstm, "%s", cfg->law.mpc.lstm_file);
    snprintf(csv, sizeof csv, "%s", cfg->law.reference.csv_path);
    if (pea_ini_load(path, controller_keys, sizeof controller_keys / sizeof controller_keys[0], cfg, why,
                     why_bytes) != 0 ||
        reference_config_load(path, &cfg->law.reference, why, why_bytes) != 0)
        return -1;
    if (pea_ini_resolve_path(cfg->law.feedforward.params_file, sizeof cfg->law.feedforward.params_file, ff, path) ||
        pea_ini_resolve_path(cfg->law.mpc.model_file, sizeof cfg->law.mpc.model_file, model, path) ||
        pea_ini_resolve_path(cfg->law.mpc.narx_file, sizeof cfg->law.mpc.narx_file, narx, path) ||
        pea_ini_resolve_path(cfg->law.mpc.lstm_file, sizeof cfg->law.mpc.lstm_file, lstm, path) ||
        pea_ini_resolve_path(cfg->law.reference.csv_path, sizeof cfg->law.reference.csv_path, csv, path))
        return snprintf(why, why_bytes, "%s: a path is too long", path), -1;
    return 0;
}

static int check_channels(const controller_node_config_t *cfg, char *why, size_t why_bytes)
{
    if (cfg->channels < 1 || cfg->channels > CONTROLLER_CHANNELS_MAX || !isfinite(cfg->channel_time_offset_s))
        return snprintf(why, why_bytes, "[controller] channels must be 1..%d, channel_time_offset_s finite",
                        CONTROLLER_CHANNELS_MAX), -1;
    return 0;
}

int controller_node_config_check(const controller_node_config_t *cfg, char *why, size_t why_bytes)
{
    if (cfg->sensor_timeout_periods < 1)
        return snprintf(why, why_bytes, "[controller] sensor_timeout_periods must be >= 1"), -1;
    if (!(cfg->deadline_us >= 0.0))
        return snprintf(why, why_bytes, "[controller] deadline_us must be >= 0"), -1;
    if (check_channels(cfg, why, why_bytes) != 0)
        return -1;
    control_law_t *probe = control_law_create(&cfg->law, why, why_bytes);
    if (!probe)
        return -1;
    control_law_destroy(probe);
    return 0;
}

void controller_node_config_print(const controller_node_config_t *cfg, FILE *out)
{
    const control_law_config_t *l = &cfg->law;
    fprintf(out,
            "[controller]\nmode = %s\nsample_period_s = %.9g\nfeedback_decimation = %d\n"
            "kp_V_per_m = %.9g\nki_V_per_m_s = %.9g\nkd_V_s_per_m = %.9g\nderivative_filter_s = %.9g\n"
            "u_min_V = %.9g\nu_max_V = %.9g\nsensor_timeout_periods = %d\ndeadline_us = %.9g\nchannels = %d\n"
            "channel_time_offset_s = %.9g\n\n",
            control_mode_names[l->mode], l->sample_period_s, l->feedback_decimation, l->pid.kp_V_per_m,
            l->pid.ki_V_per_m_s, l->pid.kd_V_s_per_m, l->pid.derivative_filter_s, l->pid.u_min_V,
            l->pid.u_max_V, cfg->sensor_timeout_periods, cfg->deadline_us, cfg->channels,
            cfg->channel_time_offset_s);
    fprintf(out,
            "[feedforward]\nmodel = %s\nparams_file = %s\ngain_m_per_V = %.9g\namplification = %.9g\n"
            "acceleration_gain_V_s2_per_m = %.9g\n\n",
            feedforward_model_names[l->feedforward.model], l->feedforward.params_file,
            l->feedforward.gain_m_per_V, l->feedforward.amplification,
            l->feedforward.acceleration_gain_V_s2_per_m);
    const control_law_mpc_config_t *m = &l->mpc;
    fprintf(out,
            "[mpc]\nmodel_file = %s\nprediction_horizon = %d\ncontrol_horizon = %d\noutput_weight = %.9g\n"
            "move_weight = %.9g\nslack_weight = %.9g\ninput_min = %.9g\ninput_max = %.9g\n"
            "driver_gain = %.9g\noutput_min_m = %.9g\noutput_max_m = %.9g\nhysteresis_inverse = %s\n"
            "max_iterations = %d\nnarx_file = %s\nlstm_file = %s\nmax_move = %.9g\ndisturbance = %s\n\n",
            m->model_file, m->prediction_horizon, m->control_horizon, m->output_weight, m->move_weight,
            m->slack_weight, m->input_min, m->input_max, m->driver_gain, m->output_min_m, m->output_max_m,
            m->hysteresis_inverse ? "true" : "false", m->max_iterations, m->narx_file, m->lstm_file, m->max_move,
            mpc_narx_disturbance_names[m->disturbance]);
    const reference_config_t *r = &l->reference;
    fprintf(out,
            "[reference]\nkind = %s\nmin_m = %.9g\nmax_m = %.9g\nfrequency_Hz = %.9g\nstep_time_s = %.9g\n"
            "levels_m = %s\ndwell_s = %.9g\nrepeats = %d\ncsv_path = %s\nend_frequency_Hz = %.9g\n"
            "sweep_s = %.9g\nsweep = %s\n",
            reference_kind_names[r->kind], r->min_m, r->max_m, r->frequency_Hz, r->step_time_s, r->levels_m,
            r->dwell_s, r->repeats, r->csv_path, r->end_frequency_Hz, r->sweep_s,
            r->sweep_linear ? "linear" : "logarithmic");
}

typedef struct {
    const controller_node_config_t *cfg;
    pea_node_t *node;
    pea_auth_t *auth; /* signs PEA_COMMAND, verifies what it acts on; NULL: neither */
    pea_guard_t sensor_guard, event_guard, param_guard;
    pea_registry_t *registry;
    int64_t resync_next, resync_count; /* out-of-window samples in a row, and the next such */
    control_law_t *law[CONTROLLER_CHANNELS_MAX]; /* one per channel, n_channels of them */
    int n_channels;
    int64_t last_index; /* -1: no sample of this run yet */
    pea_command_t last_command;
    int64_t last_sensor_us; /* monotonic */
    int64_t gaps, repeats, stale, deadline_misses;
    int64_t answered, at_min, at_max; /* samples stepped this run, commands clamped at each bound */
    int64_t fault_samples;            /* samples answered with enable = 0 */
    int64_t silence_start_us;         /* monotonic: the last sample before a sensor_silence */
    double max_step_us;
    int32_t fault;
    bool paced;      /* the last sample said the loop is paced by simulated time (lockstep) */
    bool period_bad; /* the plant's period (or channel count) is not this controller's: the run fails */
    bool run_ended;
} controller_t;

static void destroy_laws(controller_t *c)
{
    for (int i = 0; i < CONTROLLER_CHANNELS_MAX; i++)
        control_law_destroy(c->law[i]);
}

static void start_run(controller_t *c)
{
    for (int i = 0; i < c->n_channels; i++)
        if (control_law_reset(c->law[i]) != 0)
            pea_node_event(c->node, PEA_SEV_ERROR, "reset_failed", 0, "could not reset the control law");
    c->last_index = -1;
    c->gaps = c->repeats = c->stale = c->deadline_misses = 0;
    c->answered = c->at_min = c->at_max = c->fault_samples = 0;
    c->max_step_us = 0.0;
    c->fault = FAULT_NONE;
    c->run_ended = false;
    pea_node_set_state(c->node, PEA_STATE_RUNNING);
}

/* Follows a sample index only near the expected one (or 0: a run starts), so one
 * datagram cannot move the loop; SAMPLE_RESYNC consecutive out-of-window samples are
 * a real jump: followed, and a jump back starts the run anew. */
static bool sample_in_window(controller_t *c, int64_t k)
{
    if (c->last_index < 0 || k == 0 || (k >= c->last_index - SAMPLE_WINDOW && k <= c->last_index + 1 + SAMPLE_WINDOW)) {
        c->resync_count = 0;
        return true;
    }
    c->resync_count = k == c->resync_next ? c->resync_count + 1 : 1;
    c->resync_next = k + 1;
    if (c->resync_count < SAMPLE_RESYNC) {
        pea_guard_refuse(&c->sensor_guard, "sample index out of window", k);
        return false;
    }
    pea_node_event(c->node, PEA_SEV_WARNING, "sensor_resync", k,
                   "%d consecutive samples from %lld on, far from the expected %lld: following them",
                   SAMPLE_RESYNC, (long long)(k - SAMPLE_RESYNC + 1), (long long)(c->last_index + 1));
    c->resync_count = 0;
    if (k < c->last_index)
        start_run(c);
    return true;
}

static void on_sensor(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    controller_t *c = user;
    pea_sensor_t s;
    if (pea_sensor_t_decode(rbuf->data, 0, (int)rbuf->data_size, &s) < 0) {
        pea_node_count_malformed(c->node); /* published in its heartbeats */
        return;
    }
    if (pea_guard_check(&c->sensor_guard, channel, rbuf->data, (int)rbuf->data_size, c->last_index) !=
            PEA_GUARD_ACCEPT ||
        !sample_in_window(c, s.sample_index))
        return;
    c->last_sensor_us = pea_monotonic_us();
    c->paced = (s.status & SENSOR_STATUS_PACED) != 0;
    if (pea_guard_second_sender(&c->sensor_guard)) {
        /* Two senders of samples (a second plant, a stray peer): neither can be trusted
         * to be the plant. The sample is answered with the safe command (enable 0) and
         * the main loop ends the run as failed (the guard told it: second_sender). */
        c->fault = FAULT_SECOND_SENDER;
        pea_node_set_state(c->node, PEA_STATE_FAULT);
        c->last_command = (pea_command_t){.sample_index = s.sample_index, .n_voltages = (int8_t)c->n_channels,
                                          .enable = 0, .run_nonce = s.run_nonce};
        for (int i = 0; i < c->n_channels; i++)
            c->last_command.voltage_V[i] = control_law_safe_voltage(c->law[i]);
        PEA_AUTH_PUBLISH(c->node, c->auth, PEA_CH_COMMAND, pea_command_t, &c->last_command, s.utime);
        return;
    }
    if (c->period_bad)
        return; /* the run has failed; the main loop ends this node */
    if (s.n_positions != c->n_channels) {
        /* Another rig's sample: which position is which channel's is unknown. */
        c->period_bad = true;
        pea_node_event(c->node, PEA_SEV_FATAL, "channels_mismatch", s.sample_index,
                       "sample %lld carries %d positions, but this controller has %d channels: set the same "
                       "[controller] channels as the plant's (plant_sim [plant] channels; daq_bridge has 1)",
                       (long long)s.sample_index, (int)s.n_positions, c->n_channels);
        return;
    }
    if (s.sample_index == c->last_index) {
        /* The plant re-sent k: answer again, do not step the law twice. */
        c->repeats++;
        PEA_AUTH_PUBLISH(c->node, c->auth, PEA_CH_COMMAND, pea_command_t, &c->last_command, c->last_command.utime);
        return;
    }
    if (s.sample_index == 0 && c->last_index != 0)
        start_run(c); /* a new run: fresh integrator, observers, counters and fault state */
    else if (c->last_index == -1)
        pea_node_set_state(c->node, PEA_STATE_RUNNING); /* joined a run under way */
    if (s.sample_index < c->last_index) {
        c->stale++;
        return;
    }
    if (c->last_index >= 0 && s.sample_index > c->last_index + 1)
        c->gaps += s.sample_index - c->last_index - 1;
    c->last_index = s.sample_index;

    int64_t t0_us = pea_monotonic_us();
    const double T = c->cfg->law.sample_period_s;
    if (fabs(s.t_s - (double)s.sample_index * T) > 0.5 * T) {
        /* A law designed for another period (gains, filters, the reference's clock)
         * does not control this plant: nothing is sent, the run fails. */
        c->period_bad = true;
        pea_node_event(c->node, PEA_SEV_FATAL, "period_mismatch", s.sample_index,
                       "sample %lld at t = %g s is a sample period of %g s, but this controller's "
                       "sample_period_s is %g s: set the same period on every node",
                       (long long)s.sample_index, s.t_s, s.t_s / (double)s.sample_index, T);
        return;
    }
    if (c->fault == FAULT_SENSOR_SILENCE) {
        /* Re-arm: the law goes on from its state at the last sample before the silence
         * (integrator, feedforward memory), so the first command continues from the
         * last one sent: bumpless. */
        c->fault = FAULT_NONE;
        pea_node_set_state(c->node, PEA_STATE_RUNNING);
        pea_node_event(c->node, PEA_SEV_WARNING, "sensor_resumed", s.sample_index,
                       "sensor samples back after %.3f s of silence: re-armed at sample %lld, the law "
                       "continuing from its state before the silence",
                       (double)(c->last_sensor_us - c->silence_start_us) * 1e-6, (long long)s.sample_index);
    }
    control_output_t outs[CONTROLLER_CHANNELS_MAX] = {{0}};
    const int n = c->n_channels;
    bool enable = c->fault == FAULT_NONE;
    for (int i = 0; i < n && enable; i++) {
        const double t_i_s = s.t_s + (double)i * c->cfg->channel_time_offset_s; /* law i's clock */
        if (control_law_step(c->law[i], s.sample_index, t_i_s, s.position_m[i], &outs[i]) != 0) {
            pea_node_event(c->node, PEA_SEV_ERROR, "non_finite_sensor", s.sample_index,
                           "sensor value %g (channel %d) is not finite: commanding stops", s.position_m[i],
                           i);
            c->fault = FAULT_NON_FINITE;
            enable = false;
        }
    }
    if (enable) {
        c->answered += n;
        /* Clamped: the law's limit cut the command; with a PID, the command sits at a
         * bound while the error asks beyond it (its anti-windup limited it); without
         * one, it sits at u_max (a hysteresis inverse clamps inside itself). A
         * feedforward's command at u_min is the rest level an open-loop excitation asks
         * for, not a clamp. */
        const control_mode_t mode = c->cfg->law.mode;
        const bool pid = mode == CONTROL_MODE_FB || mode == CONTROL_MODE_FF_FB;
        const double u_min = c->cfg->law.pid.u_min_V, u_max = c->cfg->law.pid.u_max_V;
        for (int i = 0; i < n; i++) {
            const control_output_t *o = &outs[i];
            c->at_min += o->saturated < 0 || (pid && o->u_V <= u_min && o->error_m < 0.0);
            c->at_max += o->saturated > 0 || (o->u_V >= u_max && (!pid || o->error_m > 0.0));
        }
    } else {
        c->fault_samples += n;
        for (int i = 0; i < n; i++) {
            double r_m = outs[i].r_m, e_m = outs[i].error_m;
            memset(&outs[i], 0, sizeof outs[i]);
            outs[i].r_m = r_m;
            outs[i].error_m = e_m;
            outs[i].u_V = control_law_safe_voltage(c->law[i]);
        }
    }
    c->last_command = (pea_command_t){.sample_index = s.sample_index, .n_voltages = (int8_t)n,
                                      .enable = enable, .run_nonce = s.run_nonce};
    for (int i = 0; i < n; i++)
        c->last_command.voltage_V[i] = outs[i].u_V;
    pea_node_batch_begin(c->node); /* command, reference and status: one system call */
    PEA_AUTH_PUBLISH(c->node, c->auth, PEA_CH_COMMAND, pea_command_t, &c->last_command, s.utime);
    int64_t t1_us = pea_monotonic_us();
    double step_us = (double)(t1_us - t0_us);
    if (c->cfg->deadline_us > 0.0 && step_us > c->cfg->deadline_us)
        c->deadline_misses++;
    c->max_step_us = fmax(c->max_step_us, step_us);

    /* The MPC's last solve (as the mpc_summary event counts them); -1: not an MPC. */
    mpc_info_t mi = {.status = -1};
    if (c->cfg->law.mode == CONTROL_MODE_MPC)
        control_law_mpc_info(c->law[0], &mi);
    double r_m[CONTROLLER_CHANNELS_MAX], dr_m_per_s[CONTROLLER_CHANNELS_MAX], u_ff_V[CONTROLLER_CHANNELS_MAX],
        u_fb_V[CONTROLLER_CHANNELS_MAX], u_V[CONTROLLER_CHANNELS_MAX], error_m[CONTROLLER_CHANNELS_MAX];
    pea_reference_t ref = {.sample_index = s.sample_index, .n_positions = (int8_t)n, .position_m = r_m,
                           .velocity_m_per_s = dr_m_per_s};
    pea_controller_status_t st = {
        .sample_index = s.sample_index,
        .n_voltages = (int8_t)n,
        .u_ff_V = u_ff_V,
        .u_fb_V = u_fb_V,
        .u_V = u_V,
        .n_positions = (int8_t)n,
        .error_m = error_m,
        .step_time_us = step_us,
        .deadline_misses = c->deadline_misses,
        .sensor_gaps = c->gaps,
        .mode = enable ? control_law_status_mode(c->law[0]) : MODE_IDLE,
        .fault = c->fault,
        .solver_iterations = mi.iterations,
        .solver_status = (int8_t)mi.status,
    };
    for (int i = 0; i < n; i++) {
        r_m[i] = outs[i].r_m;
        dr_m_per_s[i] = outs[i].dr_m_per_s;
        u_ff_V[i] = outs[i].u_ff_V;
        u_fb_V[i] = outs[i].u_fb_V;
        u_V[i] = outs[i].u_V;
        error_m[i] = outs[i].error_m;
    }
    PEA_NODE_PUBLISH(c->node, PEA_CH_REFERENCE, pea_reference_t, &ref, s.utime);
    PEA_NODE_PUBLISH(c->node, PEA_CH_CONTROLLER_STATUS, pea_controller_status_t, &st, s.utime);
    pea_node_batch_end(c->node);
}

static void report_run(controller_t *c)
{
    /* Samples clamped at each bound: a reference the actuator cannot reach, or a
     * feedforward model that disagrees with the plant, shows as a run at one bound. */
    const controller_node_config_t *cfg = c->cfg;
    const int64_t n = c->answered + c->fault_samples;
    const double share = n > 0 ? (double)(c->at_min > c->at_max ? c->at_min : c->at_max) / (double)n : 0.0;
    pea_node_event(c->node, share > SATURATION_WARN_SHARE ? PEA_SEV_WARNING : PEA_SEV_INFO, "saturation",
                   c->last_index,
                   "%lld of %lld samples clamped: %lld at the lower bound (u_min_V %g V), %lld at the upper "
                   "bound (u_max_V %g V); %lld answered in fault%s",
                   (long long)(c->at_min + c->at_max), (long long)n, (long long)c->at_min,
                   cfg->law.pid.u_min_V, (long long)c->at_max, cfg->law.pid.u_max_V,
                   (long long)c->fault_samples,
                   share > SATURATION_WARN_SHARE
                       ? ": the reference may be beyond what the actuator reaches, or the feedforward's "
                         "model disagrees with the plant"
                       : "");
    mpc_info_t mi;
    control_law_mpc_info(c->law[0], &mi);
    if (c->cfg->law.mode == CONTROL_MODE_MPC)
        pea_node_event(c->node, PEA_SEV_INFO, "mpc_summary", c->last_index,
                       "MPC: %lld solves, %lld by ADMM, %lld at max_iterations; max step %.1f us; "
                       "%lld deadline misses",
                       mi.solves, mi.admm_solves, mi.max_iteration_solves, c->max_step_us,
                       (long long)c->deadline_misses);
}

static void on_event(const lcm_recv_buf_t *rbuf, const char *channel, const pea_event_t *ev, void *user)
{
    controller_t *c = user;
    if (strcmp(ev->node, "plant_sim") == 0 && strcmp(ev->code, "run_complete") == 0 &&
        pea_guard_check(&c->event_guard, channel, rbuf->data, (int)rbuf->data_size, c->last_index) ==
            PEA_GUARD_ACCEPT) {
        report_run(c);
        c->run_ended = true;
        c->last_index = -1;
        pea_node_set_state(c->node, PEA_STATE_READY);
    }
}

/* With a key, a request must be signed and fresh (pea_guard.h): a forged or replayed
 * one is neither applied nor answered, only counted, with an event at most every
 * second. Without a key (a simulation) every request is taken. */
static int apply_param(void *user, const pea_ini_key_t *key, double value, char *why, size_t why_bytes)
{
    controller_t *c = user;
    if (!strcmp(key->section, "mpc") && (c->cfg->law.mpc.narx_file[0] || c->cfg->law.mpc.lstm_file[0])) {
        snprintf(why, why_bytes, "[mpc] %s: the NARX MPC (narx_file, lstm_file) takes its weights and bounds at start",
                 key->key);
        return PID_E_VALUE;
    }
    /* Every copy takes it, or (a value one refuses) none beyond the first that refused:
     * the copies are built alike, so one refuses what all refuse. */
    int rc = 0;
    for (int i = 0; i < c->n_channels && rc == 0; i++)
        rc = control_law_set_parameter(c->law[i], key->key, value);
    if (rc == PID_E_UNKNOWN)
        snprintf(why, why_bytes, "[%s] %s is not used in mode %s", key->section, key->key,
                 control_mode_names[c->cfg->law.mode]);
    else if (rc != 0)
        snprintf(why, why_bytes, "[%s] %s = %.9g: the law refused it (u_min_V < u_max_V, finite gains, "
                 "derivative_filter_s >= 0, gain_m_per_V > 0 with model linear; [mpc] weights >= 0 that still "
                 "weigh the error, slack_weight > 0, input_min < input_max, output bounds only when set at start "
                 "and min < max)", key->section, key->key, value);
    return rc;
}

static void on_param(const lcm_recv_buf_t *rbuf, const char *channel, const pea_param_t *p, void *user)
{
    controller_t *c = user;
    if (pea_registry_list_request(c->registry, p) || p->is_ack || strcmp(p->target_node, pea_node_name(c->node)) != 0)
        return;
    if (pea_guard_check(&c->param_guard, channel, rbuf->data, (int)rbuf->data_size, c->last_index) !=
        PEA_GUARD_ACCEPT)
        return;
    /* In a run the limits only tighten: a looser one could let the command out of what
     * the run was started with. */
    pea_registry_apply(c->registry, c->node, p, c->last_index >= 0, apply_param, c, c->last_index);
}

/* Events and parameter changes carry strings: decoded only after pea_wire has
 * checked their lengths (lcm-gen's decoder trusts them; tests/fuzz). */
static void on_event_raw(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    pea_event_t ev;
    if (PEA_WIRE_DECODE(pea_event_t, rbuf->data, (int)rbuf->data_size, &ev) < 0)
        return;
    on_event(rbuf, channel, &ev, user);
    pea_event_t_decode_cleanup(&ev);
}

static void on_param_raw(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    pea_param_t p;
    if (PEA_WIRE_DECODE(pea_param_t, rbuf->data, (int)rbuf->data_size, &p) < 0)
        return;
    on_param(rbuf, channel, &p, user);
    pea_param_t_decode_cleanup(&p);
}

int controller_node_run(const controller_node_config_t *cfg, pea_node_t *node, volatile sig_atomic_t *stop)
{
    return controller_node_run_auth(cfg, node, NULL, stop);
}

int controller_node_run_auth(const controller_node_config_t *cfg, pea_node_t *node, pea_auth_t *auth,
                             volatile sig_atomic_t *stop)
{
    char why[512];
    controller_t c = {.cfg = cfg, .node = node, .auth = auth, .last_index = -1};
    /* Sensor samples stamp simulated time in lockstep: no freshness bound, the replay
     * window alone; events and params carry the sender's wall clock. */
    const int64_t max_age_us = auth ? pea_auth_max_age_us(auth) : 0;
    pea_guard_init(&c.sensor_guard, &(pea_guard_config_t){.node = node, .auth = auth, .what = "sensor sample",
                                                          .reject_code = "sensor_rejected", .single_sender = true});
    pea_guard_init(&c.event_guard, &(pea_guard_config_t){.node = node, .auth = auth, .what = "event",
                                                         .reject_code = "event_rejected", .max_age_us = max_age_us});
    pea_guard_init(&c.param_guard, &(pea_guard_config_t){
        .node = node, .auth = auth, .what = "param request (./hil param signs with ~/.config/pea-hil/command.key)",
        .reject_code = "param_rejected", .max_age_us = max_age_us});
    pea_node_set_auth(node, auth);
    c.n_channels = cfg->channels;
    if (check_channels(cfg, why, sizeof why) != 0) {
        pea_node_event(node, PEA_SEV_FATAL, "bad_config", -1, "%s", why);
        return -1;
    }
    for (int i = 0; i < c.n_channels; i++)
        if (!(c.law[i] = control_law_create(&cfg->law, why, sizeof why))) {
            pea_node_event(node, PEA_SEV_FATAL, "bad_config", -1, "%s", why);
            destroy_laws(&c);
            return -1;
        }
    size_t n_reference_keys = 0;
    const pea_ini_key_t *reference_keys = reference_config_keys(&n_reference_keys);
    const pea_registry_block_t blocks[] = {
        {controller_keys, sizeof controller_keys / sizeof controller_keys[0], cfg, sizeof *cfg},
        {reference_keys, n_reference_keys, &cfg->law.reference, sizeof cfg->law.reference}};
    if (!(c.registry = pea_registry_create(
              &(pea_registry_config_t){.node = pea_node_name(node), .blocks = blocks, .n_blocks = 2,
                                       .tunables = controller_tunables,
                                       .n_tunables = sizeof controller_tunables / sizeof controller_tunables[0]},
              why, sizeof why))) {
        pea_node_event(node, PEA_SEV_FATAL, "bad_config", -1, "%s", why);
        destroy_laws(&c);
        return -1;
    }
    pea_subscription_t *sensor_sub = pea_node_subscribe(node, PEA_CH_SENSOR, on_sensor, &c);
    pea_subscription_t *event_sub = pea_node_subscribe(node, PEA_CH_EVENT, on_event_raw, &c);
    pea_subscription_t *param_sub = pea_node_subscribe(node, PEA_CH_PARAM, on_param_raw, &c);
    int rc = 0;
    if (!sensor_sub || !event_sub || !param_sub || pea_node_track_peers(node) != 0) {
        rc = -1;
        goto done;
    }
    pea_node_set_state(node, PEA_STATE_READY);
    pea_node_heartbeat(node, PEA_STATE_READY);
    c.last_sensor_us = pea_monotonic_us();
    const int64_t timeout_us =
        (int64_t)((double)cfg->sensor_timeout_periods * cfg->law.sample_period_s * 1e6);
    while (!*stop) {
        if (pea_node_handle_timeout(node, 100000) < 0) {
            rc = -1;
            break;
        }
        pea_node_heartbeat_tick(node, 1000000);
        pea_registry_tick(c.registry, node, auth);
        if (c.run_ended && cfg->exit_after_run)
            break;
        if (c.period_bad || c.fault == FAULT_SECOND_SENDER) {
            rc = -1;
            break;
        }
        /* Lockstep: the plant paces the loop and judges a silent controller itself
         * (lockstep_timeout); here wall time says nothing. */
        bool in_run = c.last_index >= 0 && c.fault == FAULT_NONE && !c.paced;
        for (int n = 0; in_run && pea_monotonic_us() - c.last_sensor_us > timeout_us && n < SILENCE_DRAIN_MAX; n++)
            if (pea_node_handle_timeout(node, 0) <= 0)
                break;
        in_run = c.last_index >= 0 && c.fault == FAULT_NONE && !c.paced;
        if (in_run && pea_monotonic_us() - c.last_sensor_us > timeout_us) {
            c.fault = FAULT_SENSOR_SILENCE;
            c.silence_start_us = c.last_sensor_us;
            pea_node_set_state(node, PEA_STATE_FAULT);
            pea_node_event(node, PEA_SEV_ERROR, "sensor_silence", c.last_index,
                           "no sensor sample for %d periods (%.3f s) after sample %lld: commanding stops "
                           "until samples come back",
                           cfg->sensor_timeout_periods, (double)timeout_us * 1e-6, (long long)c.last_index);
        }
    }
    pea_node_heartbeat(node, PEA_STATE_STOPPING);
done:
    if (sensor_sub)
        pea_node_unsubscribe(node, sensor_sub);
    if (event_sub)
        pea_node_unsubscribe(node, event_sub);
    if (param_sub)
        pea_node_unsubscribe(node, param_sub);
    destroy_laws(&c);
    pea_registry_destroy(c.registry);
    return rc;
}
