#include "control_law.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "linear_model.h"

const char *const control_mode_names[] = {"fb", "ff", "ff+fb", "mpc", NULL};

void control_law_config_default(control_law_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->mode = CONTROL_MODE_FB;
    cfg->sample_period_s = 1e-4;
    cfg->feedback_decimation = 1;
    pid_config_default(&cfg->pid);
    feedforward_config_default(&cfg->feedforward);
    reference_config_default(&cfg->reference);
    control_law_mpc_config_t *m = &cfg->mpc;
    m->prediction_horizon = 6; /* seed 004 (docs/papers.md) */
    m->control_horizon = 1;    /* seed 004 */
    m->output_weight = 1.0;
    m->move_weight = 0.0; /* seed 004's cost */
    m->slack_weight = 1e4;
    m->input_min = 0.0; /* seed 004: KPZ101 input 0-10 V */
    m->input_max = 10.0;
    m->driver_gain = 15.0; /* seed 004: KPZ101, 0-10 V -> 0-150 V */
    m->max_iterations = 200;
    m->max_move = 0.0; /* none */
    m->disturbance = MPC_NARX_DISTURBANCE_OUTPUT;
}

struct control_law {
    control_law_config_t cfg;
    reference_t *reference;
    feedforward_t *ff;
    pid_controller_t pid;
    mpc_t *mpc;
    linear_model_t model;
    narx_t *narx;         /* with mpc_narx: the NARX MPC (narx_file) instead of mpc */
    mpc_narx_t *mpc_narx;
    lstm_narx_t *lstm;    /* with mpc_lstm: the LSTM NARX MPC (lstm_file) */
    mpc_lstm_t *mpc_lstm;
    bool narx_fresh;      /* history filled from the first measurement of a run */
    double u_fb_held_V;
    int saturated_held;
    reference_point_t last_r; /* the last sample's reference: a feedforward change is judged at it */
    double preview_m[MPC_MAX_PREDICTION];
    mpc_info_t mpc_info;
};

void control_law_destroy(control_law_t *law)
{
    if (!law)
        return;
    reference_destroy(law->reference);
    feedforward_destroy(law->ff);
    mpc_destroy(law->mpc);
    mpc_narx_destroy(law->mpc_narx); /* before the model it borrows */
    narx_destroy(law->narx);
    mpc_lstm_destroy(law->mpc_lstm);
    lstm_narx_destroy(law->lstm);
    free(law);
}

static bool needs_feedforward(const control_law_config_t *c)
{
    return c->mode == CONTROL_MODE_FF || c->mode == CONTROL_MODE_FF_FB ||
           (c->mode == CONTROL_MODE_MPC && c->mpc.hysteresis_inverse);
}

/* The NARX MPC's last step, of either network. */
static void narx_mpc_info(const control_law_t *law, mpc_narx_info_t *ni)
{
    if (law->mpc_lstm)
        mpc_lstm_info(law->mpc_lstm, ni);
    else
        mpc_narx_info(law->mpc_narx, ni);
}

/* [mpc] narx_file or lstm_file: the network and the NARX MPC on it. 0 ok, -1 with why. */
static int create_narx_mpc(control_law_t *law, char *why, size_t why_bytes)
{
    const control_law_mpc_config_t *m = &law->cfg.mpc;
    const bool lstm = m->lstm_file[0] != '\0';
    const char *key = lstm ? "lstm_file" : "narx_file", *file = lstm ? m->lstm_file : m->narx_file;
    if (lstm && m->narx_file[0] != '\0') {
        snprintf(why, why_bytes, "[mpc] narx_file and lstm_file: set one prediction model");
        return -1;
    }
    if (!lstm && m->control_horizon != 1) {
        snprintf(why, why_bytes,
                 "[mpc] narx_file needs control_horizon = 1 (the NARX MPC searches one move, seed 004), "
                 "not %d", m->control_horizon);
        return -1;
    }
    if (m->model_file[0] != '\0' || m->hysteresis_inverse) {
        snprintf(why, why_bytes,
                 "[mpc] %s is the whole prediction model: leave model_file unset and "
                 "hysteresis_inverse false", key);
        return -1;
    }
    if (!(m->driver_gain > 0.0 && isfinite(m->driver_gain))) {
        snprintf(why, why_bytes, "[mpc] driver_gain must be > 0");
        return -1;
    }
    char inner[400] = "";
    double trained_Ts = 0.0;
    if (lstm) {
        lstm_narx_config_t lc;
        lstm_narx_config_default(&lc);
        snprintf(lc.weights_file, sizeof lc.weights_file, "%s", m->lstm_file);
        if (!(law->lstm = lstm_narx_create(&lc, inner, sizeof inner))) {
            snprintf(why, why_bytes, "[mpc] lstm_file: %s", inner);
            return -1;
        }
        lstm_narx_info_t li;
        lstm_narx_get_info(law->lstm, &li);
        trained_Ts = li.sample_period_s;
    } else {
        narx_config_t nc;
        narx_config_default(&nc);
        snprintf(nc.weights_file, sizeof nc.weights_file, "%s", m->narx_file);
        if (!(law->narx = narx_create(&nc, inner, sizeof inner))) {
            snprintf(why, why_bytes, "[mpc] narx_file: %s", inner);
            return -1;
        }
        narx_info_t ni;
        narx_get_info(law->narx, &ni);
        trained_Ts = ni.sample_period_s;
    }
    const double Ts = law->cfg.pid.sample_period_s;
    if (fabs(trained_Ts - Ts) > 1e-9 * Ts) {
        snprintf(why, why_bytes,
                 "[mpc] %s '%s' was trained at %g s, but the MPC runs every %g s "
                 "(sample_period_s * feedback_decimation)",
                 key, file, trained_Ts, Ts);
        return -1;
    }
    mpc_lstm_config_t lmc;
    mpc_lstm_config_default(&lmc);
    mpc_narx_config_t mc;
    mpc_narx_config_default(&mc);
    if (lstm)
        mc = lmc.base; /* its own search defaults */
    mc.prediction_horizon = m->prediction_horizon;
    mc.output_weight = m->output_weight;
    mc.slack_weight = m->slack_weight;
    mc.input_min = m->input_min;
    mc.input_max = m->input_max;
    mc.input_gain = m->driver_gain; /* the network's input is the actuator voltage */
    const bool bounded = m->output_min_m < m->output_max_m;
    mc.output_min = bounded ? m->output_min_m : -HUGE_VAL;
    mc.output_max = bounded ? m->output_max_m : HUGE_VAL;
    if (m->max_move < 0.0) {
        snprintf(why, why_bytes, "[mpc] max_move must be > 0 (or 0: no trust region)");
        return -1;
    }
    mc.max_move = m->max_move > 0.0 ? m->max_move : HUGE_VAL;
    mc.disturbance = m->disturbance;
    if (lstm) {
        lmc.base = mc;
        lmc.control_horizon = m->control_horizon;
        if (!(law->mpc_lstm = mpc_lstm_create(&lmc, law->lstm, inner, sizeof inner))) {
            snprintf(why, why_bytes, "[mpc] with lstm_file '%s': %s", m->lstm_file, inner);
            return -1;
        }
    } else if (!(law->mpc_narx = mpc_narx_create(&mc, law->narx, inner, sizeof inner))) {
        snprintf(why, why_bytes, "[mpc] with narx_file '%s': %s", m->narx_file, inner);
        return -1;
    }
    return 0;
}

control_law_t *control_law_create(const control_law_config_t *cfg, char *why, size_t why_bytes)
{
    control_law_t *law = calloc(1, sizeof *law);
    if (!law) {
        snprintf(why, why_bytes, "out of memory");
        return NULL;
    }
    law->cfg = *cfg;
    control_law_config_t *c = &law->cfg;
    if (c->mode < CONTROL_MODE_FB || c->mode > CONTROL_MODE_MPC || !(c->sample_period_s > 0.0) ||
        c->feedback_decimation < 1) {
        snprintf(why, why_bytes, "[controller]: needs a mode, sample_period_s > 0, feedback_decimation >= 1");
        goto fail;
    }
    c->pid.sample_period_s = c->sample_period_s * c->feedback_decimation;
    if (pid_init(&law->pid, &c->pid) != 0) {
        snprintf(why, why_bytes,
                 "[controller]: gains must be finite, derivative_filter_s >= 0, u_min_V < u_max_V");
        goto fail;
    }
    if (!(law->reference = reference_create(&c->reference, why, why_bytes)))
        goto fail;
    if (needs_feedforward(c)) {
        feedforward_config_t *f = &c->feedforward;
        f->u_min_V = c->pid.u_min_V;
        f->u_max_V = c->pid.u_max_V;
        bool has_model = f->model != FEEDFORWARD_NONE && f->model != FEEDFORWARD_LINEAR;
        if (has_model && f->params_file[0] == '\0') {
            snprintf(why, why_bytes, "[feedforward] model = %s needs params_file (written by pea_identify)",
                     feedforward_model_names[f->model]);
            goto fail;
        }
        if (has_model && feedforward_params_load(f->params_file, f, why, why_bytes) != 0)
            goto fail;
        if (c->mode == CONTROL_MODE_MPC && f->model == FEEDFORWARD_NONE) {
            snprintf(why, why_bytes, "[mpc] hysteresis_inverse needs a [feedforward] model");
            goto fail;
        }
        if (!(law->ff = feedforward_create(f, why, why_bytes)))
            goto fail;
    }
    if (c->mode == CONTROL_MODE_MPC && (c->mpc.narx_file[0] != '\0' || c->mpc.lstm_file[0] != '\0')) {
        if (create_narx_mpc(law, why, why_bytes) != 0)
            goto fail;
    } else if (c->mode == CONTROL_MODE_MPC) {
        const control_law_mpc_config_t *m = &c->mpc;
        if (m->model_file[0] == '\0') {
            snprintf(why, why_bytes, "[mpc] needs model_file (a [model] params file)");
            goto fail;
        }
        if (linear_model_load(m->model_file, &law->model, why, why_bytes) != 0)
            goto fail;
        double Ts = c->pid.sample_period_s;
        if (fabs(law->model.sample_period_s - Ts) > 1e-9 * Ts) {
            snprintf(why, why_bytes,
                     "[mpc] model_file '%s' is for %g s, but the MPC runs every %g s "
                     "(sample_period_s * feedback_decimation)",
                     m->model_file, law->model.sample_period_s, Ts);
            goto fail;
        }
        if (!(m->driver_gain > 0.0 && isfinite(m->driver_gain))) {
            snprintf(why, why_bytes, "[mpc] driver_gain must be > 0");
            goto fail;
        }
        /* The model maps the commanded actuator voltage (what the log holds) to y; the
         * MPC decides the driver input u_d = u / driver_gain. */
        if (!m->hysteresis_inverse)
            for (int i = 0; i < law->model.n_state; i++)
                law->model.B[i] *= m->driver_gain;
        mpc_config_t mc;
        mpc_config_default(&mc);
        mc.n_state = law->model.n_state;
        mc.A = law->model.A;
        mc.B = law->model.B;
        mc.C = law->model.C;
        mc.prediction_horizon = m->prediction_horizon;
        mc.control_horizon = m->control_horizon;
        mc.output_weight = m->output_weight;
        mc.move_weight = m->move_weight;
        mc.slack_weight = m->slack_weight;
        mc.input_min = m->input_min;
        mc.input_max = m->input_max;
        mc.input_reference = m->hysteresis_inverse ? 1e-6 : 1.0; /* weights per um or per V */
        bool bounded = m->output_min_m < m->output_max_m;
        mc.output_min = bounded ? m->output_min_m : -HUGE_VAL;
        mc.output_max = bounded ? m->output_max_m : HUGE_VAL;
        mc.max_iterations = m->max_iterations;
        char mpc_why[200];
        if (!(law->mpc = mpc_create(&mc, mpc_why, sizeof mpc_why))) {
            snprintf(why, why_bytes, "[mpc]: %s", mpc_why);
            goto fail;
        }
    }
    control_law_reset(law);
    return law;
fail:
    control_law_destroy(law);
    return NULL;
}

int control_law_reset(control_law_t *law)
{
    pid_reset(&law->pid);
    law->u_fb_held_V = 0.0;
    law->saturated_held = 0;
    if (law->ff)
        feedforward_reset(law->ff); /* the hysteresis inverse from its virgin state again */
    if (law->mpc) {
        double u0 = law->cfg.mpc.hysteresis_inverse ? 0.0 : law->cfg.pid.u_min_V / law->cfg.mpc.driver_gain;
        mpc_reset(law->mpc, NULL, u0);
    }
    law->narx_fresh = true; /* the NARX history from the run's first measurement */
    return 0;
}

/* The driver input the MPC starts a run from: the command floor. */
static double mpc_start_input(const control_law_t *law)
{
    return law->cfg.pid.u_min_V / law->cfg.mpc.driver_gain;
}

static double clamp(double u, double lo, double hi, int *saturated)
{
    *saturated = u > hi ? 1 : (u < lo ? -1 : 0);
    return fmin(fmax(u, lo), hi);
}

int control_law_step(control_law_t *law, int64_t k, double t_s, double y_m, control_output_t *out)
{
    const control_law_config_t *c = &law->cfg;
    reference_point_t r = reference_sample(law->reference, t_s);
    law->last_r = r;
    memset(out, 0, sizeof *out);
    out->r_m = r.r_m;
    out->dr_m_per_s = r.dr_m_per_s;
    out->error_m = r.r_m - y_m;
    if (!isfinite(out->error_m))
        return -1;
    const bool slow = k % c->feedback_decimation == 0;
    out->feedback_ran = slow && c->mode != CONTROL_MODE_FF;
    double u_ff = 0.0;
    if (c->mode == CONTROL_MODE_FF || c->mode == CONTROL_MODE_FF_FB)
        feedforward_step(law->ff, &r, &u_ff);
    out->u_ff_V = u_ff;
    switch (c->mode) {
    case CONTROL_MODE_FF:
        out->u_V = clamp(u_ff, c->pid.u_min_V, c->pid.u_max_V, &out->saturated);
        break;
    case CONTROL_MODE_FB:
    case CONTROL_MODE_FF_FB:
        if (slow) {
            pid_output_t o = pid_step(&law->pid, out->error_m, u_ff);
            law->u_fb_held_V = o.u_fb_V;
        }
        out->u_V = clamp(u_ff + law->u_fb_held_V, c->pid.u_min_V, c->pid.u_max_V, &out->saturated);
        break;
    case CONTROL_MODE_MPC:
        if (slow && (law->mpc_narx || law->mpc_lstm)) {
            const int np = c->mpc.prediction_horizon;
            const double Ts = c->pid.sample_period_s;
            for (int i = 0; i < np; i++)
                law->preview_m[i] = reference_sample(law->reference, t_s + (double)(i + 1) * Ts).r_m;
            if (law->narx_fresh) {
                if (law->mpc_lstm)
                    mpc_lstm_reset(law->mpc_lstm, y_m, mpc_start_input(law));
                else
                    mpc_narx_reset(law->mpc_narx, y_m, mpc_start_input(law));
                law->narx_fresh = false;
            }
            double v = 0.0;
            if ((law->mpc_lstm ? mpc_lstm_step(law->mpc_lstm, y_m, law->preview_m, &v)
                               : mpc_narx_step(law->mpc_narx, y_m, law->preview_m, &v)) != MPC_NARX_OK)
                return -1;
            mpc_narx_info_t ni;
            narx_mpc_info(law, &ni);
            out->mpc_iterations = ni.evaluations;
            law->u_fb_held_V = c->mpc.driver_gain * v;
        } else if (slow) {
            const int np = mpc_prediction_horizon(law->mpc);
            const double Ts = c->pid.sample_period_s;
            for (int i = 0; i < np; i++)
                law->preview_m[i] = reference_sample(law->reference, t_s + (double)(i + 1) * Ts).r_m;
            double v = 0.0;
            if (mpc_step(law->mpc, y_m, law->preview_m, &v) != MPC_OK)
                return -1;
            mpc_info(law->mpc, &law->mpc_info);
            out->mpc_iterations = law->mpc_info.iterations;
            double u = 0.0;
            if (c->mpc.hysteresis_inverse)
                feedforward_invert(law->ff, v, &u);
            else
                u = c->mpc.driver_gain * v;
            law->u_fb_held_V = u;
        }
        out->u_V = clamp(law->u_fb_held_V, c->pid.u_min_V, c->pid.u_max_V, &out->saturated);
        break;
    default:
        return -1;
    }
    out->u_fb_V = out->u_V - out->u_ff_V;
    return 0;
}

/* The [mpc] keys the linear MPC takes at run time: a weight (mpc_set_weight) or a
 * bound (mpc_set_bounds; the soft output ones only when set at start). */
typedef enum { MPC_KEY_WEIGHT, MPC_KEY_INPUT_BOUND, MPC_KEY_OUTPUT_BOUND } mpc_key_kind_t;
static const struct {
    const char *name;
    size_t offset; /* in control_law_mpc_config_t */
    mpc_key_kind_t kind;
} mpc_keys[] = {
    {"output_weight", offsetof(control_law_mpc_config_t, output_weight), MPC_KEY_WEIGHT},
    {"move_weight", offsetof(control_law_mpc_config_t, move_weight), MPC_KEY_WEIGHT},
    {"slack_weight", offsetof(control_law_mpc_config_t, slack_weight), MPC_KEY_WEIGHT},
    {"input_min", offsetof(control_law_mpc_config_t, input_min), MPC_KEY_INPUT_BOUND},
    {"input_max", offsetof(control_law_mpc_config_t, input_max), MPC_KEY_INPUT_BOUND},
    {"output_min_m", offsetof(control_law_mpc_config_t, output_min_m), MPC_KEY_OUTPUT_BOUND},
    {"output_max_m", offsetof(control_law_mpc_config_t, output_max_m), MPC_KEY_OUTPUT_BOUND},
};

/* Sets mpc_keys[i] on the running MPC and, when it took it, in cfg. */
static int set_mpc_key(control_law_t *law, size_t i, double value)
{
    control_law_mpc_config_t m = law->cfg.mpc;
    *(double *)((char *)&m + mpc_keys[i].offset) = value;
    const bool bounded = law->cfg.mpc.output_min_m < law->cfg.mpc.output_max_m; /* soft bounds set at start */
    int rc = MPC_E_CONFIG;
    if (mpc_keys[i].kind == MPC_KEY_WEIGHT)
        rc = mpc_set_weight(law->mpc, mpc_keys[i].name, value);
    else if (mpc_keys[i].kind == MPC_KEY_INPUT_BOUND || bounded)
        rc = mpc_set_bounds(law->mpc, m.input_min, m.input_max, bounded ? m.output_min_m : -HUGE_VAL,
                            bounded ? m.output_max_m : HUGE_VAL);
    if (rc != MPC_OK)
        return PID_E_VALUE;
    law->cfg.mpc = m;
    return PID_OK;
}

int control_law_set_parameter(control_law_t *law, const char *name, double value)
{
    control_law_config_t *c = &law->cfg;
    if (strcmp(name, "gain_m_per_V") == 0 || strcmp(name, "acceleration_gain_V_s2_per_m") == 0) {
        double delta_u_V = 0.0;
        if (!law->ff || c->mode == CONTROL_MODE_MPC)
            return PID_E_UNKNOWN; /* this mode has no feedforward term */
        if (feedforward_set_parameter(law->ff, name, value, &law->last_r, &delta_u_V) != FEEDFORWARD_OK)
            return PID_E_VALUE;
        if (c->mode == CONTROL_MODE_FF_FB) {
            /* Bumpless: the feedback takes over the step of u_ff at the last reference,
             * so u = u_ff + u_fb is unchanged there; the integrator then works it off. */
            law->pid.integral_V -= delta_u_V;
            law->u_fb_held_V -= delta_u_V;
        }
        return PID_OK;
    }
    for (size_t i = 0; i < sizeof mpc_keys / sizeof mpc_keys[0]; i++)
        if (!strcmp(name, mpc_keys[i].name))
            return law->mpc ? set_mpc_key(law, i, value) : PID_E_UNKNOWN;
    if (strcmp(name, "min_m") == 0 || strcmp(name, "max_m") == 0)
        return reference_set_parameter(law->reference, name, value) == 0 ? PID_OK : PID_E_VALUE;
    const int rc = pid_set_parameter(&law->pid, name, value);
    if (rc == PID_OK) {
        /* The limits clamp every mode's command (control_law_step reads them from cfg). */
        c->pid.u_min_V = law->pid.cfg.u_min_V;
        c->pid.u_max_V = law->pid.cfg.u_max_V;
        if (law->ff)
            feedforward_set_limits(law->ff, c->pid.u_min_V, c->pid.u_max_V);
    }
    return rc;
}

int8_t control_law_status_mode(const control_law_t *law)
{
    static const int8_t codes[] = {1, 2, 3, 4};
    return codes[law->cfg.mode];
}

double control_law_safe_voltage(const control_law_t *law)
{
    return law->cfg.pid.u_min_V;
}

void control_law_mpc_info(const control_law_t *law, mpc_info_t *info)
{
    memset(info, 0, sizeof *info);
    if (law->mpc) {
        mpc_info(law->mpc, info);
    } else if (law->mpc_narx || law->mpc_lstm) {
        mpc_narx_info_t ni;
        narx_mpc_info(law, &ni);
        info->status = MPC_SOLVED;
        info->iterations = ni.evaluations;
        info->slack = ni.slack;
        info->input_at_bound = ni.input_at_bound;
        info->solves = ni.steps;
    }
}

int control_law_mpc_narx_info(const control_law_t *law, mpc_narx_info_t *info)
{
    if (!law->mpc_narx && !law->mpc_lstm) {
        memset(info, 0, sizeof *info);
        return -1;
    }
    narx_mpc_info(law, info);
    return 0;
}
