#include "plant_node.h"

#include <errno.h>
#include <math.h>
#include <sched.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include <pea/pea_command_t.h>
#include <pea/pea_logger_status_t.h>
#include <pea/pea_plant_truth_t.h>
#include <pea/pea_sensor_t.h>

#include "pea_auth.h"
#include "pea_guard.h"
#include "pea_ini.h"
#include "pea_registry.h"
#include "pea_wait.h"
#include "plant_config.h"
#include "pea_wire.h"

const char *const plant_mode_names[] = {"lockstep", "realtime", NULL};
const char *const plant_timeout_action_names[] = {"hold", "zero", NULL};

void plant_node_config_default(plant_node_config_t *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->duration_s = 5.0;
    snprintf(cfg->wait_for, sizeof cfg->wait_for, "controller");
    cfg->start_timeout_s = 10.0;
    cfg->mode = PLANT_MODE_LOCKSTEP;
    cfg->lockstep_timeout_s = 0.2;
    cfg->lockstep_max_retries = 50;
    cfg->command_timeout_s = 0.1;
    cfg->command_timeout_action = PLANT_TIMEOUT_ZERO;
    cfg->realtime_priority = 0;
    cfg->lock_memory = false;
    snprintf(cfg->fmu.input, sizeof cfg->fmu.input, "u_V");          /* ./hil fmu's names */
    snprintf(cfg->fmu.output, sizeof cfg->fmu.output, "measured_m");
}

#define RK(name, type, field) PEA_INI_KEY("run", name, type, plant_node_config_t, field)
#define RANGED(name, type, field, lo, hi) PEA_INI_RANGE_KEY("run", name, type, plant_node_config_t, field, lo, hi)
static const pea_ini_key_t run_keys[] = {
    RANGED("duration_s", PEA_INI_DOUBLE, duration_s, PEA_SAMPLE_PERIOD_MIN_S, PEA_DURATION_MAX_S),
    RK("wait_for", PEA_INI_STRING, wait_for),
    RANGED("start_timeout_s", PEA_INI_DOUBLE, start_timeout_s, PEA_TIMEOUT_MIN_S, PEA_TIMEOUT_MAX_S),
    PEA_INI_CHOICE_KEY("run", "mode", plant_node_config_t, mode, plant_mode_names),
    RANGED("lockstep_timeout_s", PEA_INI_DOUBLE, lockstep_timeout_s, PEA_TIMEOUT_MIN_S, PEA_TIMEOUT_MAX_S),
    RANGED("lockstep_max_retries", PEA_INI_INT, lockstep_max_retries, 1, 1e6),
    RANGED("command_timeout_s", PEA_INI_DOUBLE, command_timeout_s, PEA_TIMEOUT_MIN_S, PEA_TIMEOUT_MAX_S),
    PEA_INI_CHOICE_KEY("run", "command_timeout_action", plant_node_config_t, command_timeout_action,
                       plant_timeout_action_names),
    RANGED("realtime_priority", PEA_INI_INT, realtime_priority, 0, 99),
    RK("lock_memory", PEA_INI_BOOL, lock_memory),
    PEA_INI_KEY("fmu", "file", PEA_INI_STRING, plant_node_config_t, fmu.file),
    PEA_INI_KEY("fmu", "input", PEA_INI_STRING, plant_node_config_t, fmu.input),
    PEA_INI_KEY("fmu", "output", PEA_INI_STRING, plant_node_config_t, fmu.output),
};
#undef RK
#undef RANGED

int plant_node_config_load(const char *path, plant_node_config_t *cfg, char *why, size_t why_bytes)
{
    char before[sizeof cfg->fmu.file];
    memcpy(before, cfg->fmu.file, sizeof before);
    if (pea_ini_load(path, run_keys, sizeof run_keys / sizeof run_keys[0], cfg, why, why_bytes) != 0)
        return -1;
    if (pea_ini_resolve_path(cfg->fmu.file, sizeof cfg->fmu.file, before, path) != 0) {
        snprintf(why, why_bytes, "%s:%d: [fmu] file: the path is longer than %zu bytes", path,
                 pea_ini_line_of(path, "fmu", "file"), sizeof cfg->fmu.file - 1);
        return -1;
    }
    return 0;
}

const pea_ini_key_t *plant_node_config_keys(size_t *n_keys)
{
    *n_keys = sizeof run_keys / sizeof run_keys[0];
    return run_keys;
}

int plant_node_config_check(const plant_node_config_t *c, char *why, size_t why_bytes)
{
    const char *bad = NULL;
    if (!(c->duration_s > 0.0 && isfinite(c->duration_s)))
        bad = "[run] duration_s must be > 0";
    else if (!(c->lockstep_timeout_s > 0.0) || c->lockstep_max_retries < 1)
        bad = "[run] lockstep_timeout_s must be > 0 and lockstep_max_retries >= 1";
    else if (!(c->command_timeout_s > 0.0 && isfinite(c->command_timeout_s)))
        bad = "[run] command_timeout_s must be > 0";
    else if (c->mode < PLANT_MODE_LOCKSTEP || c->mode > PLANT_MODE_REALTIME)
        bad = "[run] mode must be lockstep or realtime";
    else if (c->command_timeout_action < PLANT_TIMEOUT_HOLD || c->command_timeout_action > PLANT_TIMEOUT_ZERO)
        bad = "[run] command_timeout_action must be hold or zero";
    else if (c->realtime_priority < 0 || c->realtime_priority > 99)
        bad = "[run] realtime_priority must be 0 (none) or a SCHED_FIFO priority 1..99";
    if (bad && why && why_bytes > 0)
        snprintf(why, why_bytes, "%s", bad);
    return bad ? -1 : 0;
}

typedef struct {
    int64_t awaited_index;           /* sample_index of the command we wait for */
    bool have_command;
    pea_command_t command;
    int64_t stale_commands;          /* commands for another sample (late duplicates) */
    pea_node_t *node;                /* counts undecodable commands (heartbeat_t.messages_malformed) */
    pea_auth_t *auth;                /* NULL: unsigned commands accepted */
    int64_t run_nonce;               /* this run's: commands must answer with it */
    pea_guard_t guard;               /* MAC, run and second-commander check (pea_guard.h) */
    int n_channels;                  /* N: a command must carry exactly this many voltages */
    int64_t wrong_channels;          /* commands refused: another n_voltages */
} command_inbox_t;

/* Lockstep pacing by the logger (plant_node.h): its PEA_LOGGER_STATUS says how many of
 * this node's sensor messages it has received. */
typedef struct {
    bool active;                     /* lockstep with "logger" in wait_for, until it lags */
    const char *sensor_channel;
    int32_t source_id;
    int64_t received;                /* our PEA_SENSOR messages the logger has counted */
    int64_t published;               /* our PEA_SENSOR messages sent */
    bool unlisted;                   /* its last status lists no stream of ours: it does
                                        not record PEA_SENSOR (its channel regex) */
    pea_guard_t guard;               /* with a key, only the logger's signed status paces us:
                                        a forged "all received" would let the plant outrun it */
} logger_pace_t;

static void on_logger_status(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    logger_pace_t *pace = user;
    pea_logger_status_t st; /* a few per thousand samples, lockstep only: the decode's
                               allocation is harmless here */
    if (PEA_WIRE_DECODE(pea_logger_status_t, rbuf->data, (int)rbuf->data_size, &st) < 0)
        return;
    if (pea_guard_check(&pace->guard, channel, rbuf->data, (int)rbuf->data_size, -1) != PEA_GUARD_ACCEPT) {
        pea_logger_status_t_decode_cleanup(&st);
        return;
    }
    pace->unlisted = true;
    for (int i = 0; i < st.n_streams; i++)
        if (st.stream_source_id[i] == pace->source_id && strcmp(st.channel[i], pace->sensor_channel) == 0) {
            pace->unlisted = false;
            if (st.received[i] > pace->received)
                pace->received = st.received[i];
        }
    pea_logger_status_t_decode_cleanup(&st);
}

static bool names_node(const char *wait_for, const char *name)
{
    char list[PLANT_NODE_WAIT_FOR_MAX];
    snprintf(list, sizeof list, "%s", wait_for);
    char *save = NULL;
    for (char *n = strtok_r(list, ", ", &save); n; n = strtok_r(NULL, ", ", &save))
        if (strcmp(n, name) == 0)
            return true;
    return false;
}

static void on_command(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    command_inbox_t *in = user;
    pea_command_t msg;
    if (pea_command_t_decode(rbuf->data, 0, (int)rbuf->data_size, &msg) < 0) {
        pea_node_count_malformed(in->node);
        return;
    }
    if (pea_guard_check(&in->guard, channel, rbuf->data, (int)rbuf->data_size, in->awaited_index) !=
        PEA_GUARD_ACCEPT)
        return;
    if (msg.n_voltages != in->n_channels) {
        /* A controller for another rig: none of its voltages is known to be this plant's. */
        if (in->wrong_channels++ == 0)
            pea_node_event(in->node, PEA_SEV_ERROR, "command_channels", msg.sample_index,
                           "command with %d voltages refused: this plant has %d actuator channels ([plant] "
                           "channels; the controller's [controller] channels must match)",
                           (int)msg.n_voltages, in->n_channels);
        return;
    }
    if (msg.sample_index != in->awaited_index || in->have_command) {
        in->stale_commands++;
        return;
    }
    in->command = msg;
    in->have_command = true;
}

static bool peers_ready(pea_node_t *node, const char *wait_for)
{
    char list[PLANT_NODE_WAIT_FOR_MAX];
    snprintf(list, sizeof list, "%s", wait_for);
    char *save = NULL;
    for (char *name = strtok_r(list, ", ", &save); name; name = strtok_r(NULL, ", ", &save))
        if (!pea_node_peer_ready(node, name))
            return false;
    return true;
}

/* The sample of every channel: st[i] is channel i's state (n of them, all at one k). */
static int publish_sample(pea_node_t *node, const plant_state_t *const *st, int n, const command_inbox_t *in,
                          int64_t utime, int32_t status)
{
    const pea_guard_stats_t *as = &in->guard.stats;
    pea_sensor_t sensor = {
        .sample_index = st[0]->sample_index,
        .t_s = st[0]->t_s,
        .n_positions = (int8_t)n,
        .status = status,
        .run_nonce = in->run_nonce,
    };
    double amplifier_V[PLANT_CHANNELS_MAX], stack_m[PLANT_CHANNELS_MAX];
    double stack_velocity_m_per_s[PLANT_CHANNELS_MAX], hysteresis_m[PLANT_CHANNELS_MAX];
    double position_m[PLANT_CHANNELS_MAX];
    pea_plant_truth_t truth = {
        .sample_index = st[0]->sample_index,
        .t_s = st[0]->t_s,
        .n_voltages = (int8_t)n,
        .amplifier_V = amplifier_V,
        .stack_m = stack_m,
        .stack_velocity_m_per_s = stack_velocity_m_per_s,
        .hysteresis_m = hysteresis_m,
        .n_positions = (int8_t)n,
        .position_m = position_m,
        .auth_required = in->auth != NULL,
        .auth_unsigned = as->unsigned_rejected,
        .auth_bad_mac = as->bad_mac,
        .auth_replayed = as->replayed + as->wrong_run,
    };
    for (int i = 0; i < n; i++) {
        sensor.position_m[i] = st[i]->measured_m;
        amplifier_V[i] = st[i]->amplifier_V;
        stack_m[i] = st[i]->stack_m;
        stack_velocity_m_per_s[i] = st[i]->stack_velocity_m_per_s;
        hysteresis_m[i] = st[i]->hysteresis_m;
        position_m[i] = st[i]->position_m;
        truth.solver_steps += st[i]->solver_steps;
    }
    /* The sensor sample first (the controller waits for it), both in one system call. */
    pea_node_batch_begin(node);
    int rc = PEA_AUTH_PUBLISH(node, in->auth, PEA_CH_SENSOR, pea_sensor_t, &sensor, utime);
    if (rc == 0)
        rc = PEA_NODE_PUBLISH(node, PEA_CH_TRUTH, pea_plant_truth_t, &truth, utime);
    int sent = pea_node_batch_end(node);
    return rc ? rc : sent;
}

/* The loop state both modes share. */
typedef struct {
    const plant_node_config_t *cfg;
    const plant_config_t *plant_cfg;
    pea_node_t *node;
    int n_channels;                  /* [plant] channels: independent copies of the actuator */
    plant_t *plant[PLANT_CHANNELS_MAX]; /* the built-in model per channel, or */
    plant_fmu_t *fmu;                /* the FMU of [fmu] file (one channel) */
    command_inbox_t inbox;
    plant_node_stats_t stats;
    double last_valid_V[PLANT_CHANNELS_MAX]; /* last finite command of each channel, before clamping */
    double safe_V;                   /* the command that drives the amplifier to 0 V */
    const plant_state_t *states[PLANT_CHANNELS_MAX]; /* each channel's, for publish_sample */
    logger_pace_t pace;
    pea_registry_t *registry;        /* its parameters: listed, none tunable */
} loop_t;

_Static_assert(PLANT_CHANNELS_MAX == PEA_CHANNELS_MAX,
               "plant.h and pea_wire.h disagree on the channel count");

/* Channel i's state; channel 0 carries the loop's time and sample index. */
static const plant_state_t *channel_state(const loop_t *L, int i)
{
    return L->fmu ? plant_fmu_state(L->fmu) : plant_state(L->plant[i]);
}

static const plant_state_t *loop_state(const loop_t *L) { return channel_state(L, 0); }

static int publish_loop_sample(loop_t *L, int64_t utime, int32_t status)
{
    for (int i = 0; i < L->n_channels; i++)
        L->states[i] = channel_state(L, i);
    return publish_sample(L->node, L->states, L->n_channels, &L->inbox, utime, status);
}

/* PEA_PARAM: the list on request; a set is answered with the reason it is refused
 * (nothing of a running simulation changes), so no key is needed for it. */
static void on_param(const lcm_recv_buf_t *rbuf, const char *channel, void *user)
{
    (void)channel;
    loop_t *L = user;
    pea_param_t p;
    if (PEA_WIRE_DECODE(pea_param_t, rbuf->data, (int)rbuf->data_size, &p) < 0) {
        pea_node_count_malformed(L->node);
        return;
    }
    if (!pea_registry_list_request(L->registry, &p) && !p.is_ack &&
        strcmp(p.target_node, pea_node_name(L->node)) == 0)
        pea_registry_apply(L->registry, L->node, &p, true, NULL, NULL, loop_state(L)->sample_index);
    pea_param_t_decode_cleanup(&p);
}

/* Lockstep: waits while the logger is more than PLANT_LOGGER_WINDOW_SAMPLES sensor
 * messages behind (its socket buffer would overflow: lost messages). A logger that
 * makes no progress for lockstep_timeout_s * lockstep_max_retries is left behind:
 * a warning event, and the loop goes on at its own pace. 0, or 1 when stopped. */
static int wait_for_logger(loop_t *L, int64_t k, volatile sig_atomic_t *stop)
{
    logger_pace_t *p = &L->pace;
    if (!p->active || p->published - p->received <= PLANT_LOGGER_WINDOW_SAMPLES)
        return 0;
    const int64_t patience_us = (int64_t)(L->cfg->lockstep_timeout_s * 1e6) * L->cfg->lockstep_max_retries;
    int64_t received = p->received, since_us = pea_monotonic_us();
    while (p->published - p->received > PLANT_LOGGER_WINDOW_SAMPLES) {
        if (*stop)
            return 1;
        if (p->unlisted) { /* a window of samples later it still lists none: not recorded */
            p->active = false;
            pea_node_event(L->node, PEA_SEV_INFO, "logger_not_pacing", k,
                           "the logger does not record %s: the run goes on without waiting for it",
                           p->sensor_channel);
            return 0;
        }
        const int64_t now_us = pea_monotonic_us();
        if (p->received != received) {
            received = p->received;
            since_us = now_us;
        } else if (now_us - since_us > patience_us) {
            p->active = false;
            pea_node_event(L->node, PEA_SEV_WARNING, "logger_lagging", k,
                           "the logger counted no sensor message for %.1f s (%lld behind): the run goes on "
                           "without waiting for it", (double)patience_us * 1e-6,
                           (long long)(p->published - p->received));
            return 0;
        }
        L->stats.logger_waits++;
        if (pea_node_handle_timeout(L->node, 10000) < 0)
            return 0;
    }
    return 0;
}

/* The commands to integrate with, from the inbox, into u_V[channel]: disabled -> safe,
 * NaN -> refused (that channel holds its last valid one). valid: every channel's was. */
static void take_command(loop_t *L, int64_t k, double *u_V, bool *valid)
{
    const pea_command_t *c = &L->inbox.command;
    *valid = true;
    for (int i = 0; i < L->n_channels; i++) {
        u_V[i] = c->enable ? c->voltage_V[i] : L->safe_V;
        if (!isfinite(u_V[i])) {
            *valid = false;
            if (L->stats.refused_commands++ == 0)
                pea_node_event(L->node, PEA_SEV_ERROR, "command_refused", k,
                               "non-finite command refused (channel %d); holding %.3f V", i,
                               L->last_valid_V[i]);
            u_V[i] = L->last_valid_V[i];
            continue;
        }
        double asked = L->plant_cfg->amplifier_gain * u_V[i];
        if ((asked < L->plant_cfg->amplifier_min_V || asked > L->plant_cfg->amplifier_max_V) &&
            channel_state(L, i)->clamped_commands == 0)
            pea_node_event(L->node, PEA_SEV_WARNING, "command_clamped", k,
                           "command %.3f V (channel %d) outside the amplifier range [%g, %g] V: clamped "
                           "(counted)",
                           u_V[i], i, L->plant_cfg->amplifier_min_V, L->plant_cfg->amplifier_max_V);
        L->last_valid_V[i] = u_V[i];
    }
}

/* Steps every channel with its u_V[channel]. */
static int step_plant(loop_t *L, const double *u_V, int64_t k)
{
    for (int i = 0; i < L->n_channels; i++) {
        const double asked_V = L->plant_cfg->amplifier_gain * u_V[i];
        L->stats.clamped_low += asked_V < L->plant_cfg->amplifier_min_V;
        L->stats.clamped_high += asked_V > L->plant_cfg->amplifier_max_V;
        const int step_rc = L->fmu ? plant_fmu_step(L->fmu, u_V[i]) : plant_step(L->plant[i], u_V[i]);
        if (step_rc != PLANT_OK) {
            if (L->fmu)
                pea_node_event(L->node, PEA_SEV_FATAL, "fmu_step_failed", k,
                               "the FMU's doStep failed at sample %lld: %s", (long long)k,
                               plant_fmu_message(L->fmu)[0] ? plant_fmu_message(L->fmu) : "no message");
            else
                pea_node_event(L->node, PEA_SEV_FATAL, "solver_failed", k,
                               "CVODE failed at sample %lld (channel %d)", (long long)k, i);
            return -1;
        }
    }
    L->stats.samples++;
    return 0;
}

/* Two commanders answer this plant (pea_guard.h): the loop is not under control, the
 * run ends as failed (the guard's second_sender event says who). */
static bool commander_lost(const loop_t *L) { return pea_guard_second_sender(&L->inbox.guard); }

/* Lockstep: 0 done, 1 stopped, negative fault. */
static int run_lockstep(loop_t *L, int64_t n_samples, volatile sig_atomic_t *stop)
{
    const int64_t timeout_us = (int64_t)(L->cfg->lockstep_timeout_s * 1e6);
    for (int64_t k = 0; k < n_samples; k++) {
        L->inbox.awaited_index = k;
        L->inbox.have_command = false;
        int64_t utime = llround(loop_state(L)->t_s * 1e6); /* simulated: deterministic */
        if (wait_for_logger(L, k, stop) != 0)
            return 1;
        if (publish_loop_sample(L, utime, PLANT_STATUS_PACED) != 0)
            return -1;
        L->pace.published++;
        int tries = 0;
        int64_t sent_us = pea_monotonic_us();
        while (!L->inbox.have_command) {
            if (*stop)
                return 1;
            if (commander_lost(L))
                return -1;
            int64_t left_us = sent_us + timeout_us - pea_monotonic_us();
            if (left_us <= 0) {
                if (++tries > L->cfg->lockstep_max_retries) {
                    pea_node_event(L->node, PEA_SEV_FATAL, "lockstep_timeout", k,
                                   "no command for sample %lld after %d re-sends", (long long)k, tries - 1);
                    return -1;
                }
                L->stats.resends++;
                if (publish_loop_sample(L, utime, PLANT_STATUS_PACED) != 0)
                    return -1;
                L->pace.published++;
                sent_us = pea_monotonic_us();
                continue;
            }
            if (pea_node_handle_timeout(L->node, left_us) < 0)
                return -1;
        }
        bool valid;
        double u_V[PLANT_CHANNELS_MAX];
        if (commander_lost(L))
            return -1;
        take_command(L, k, u_V, &valid);
        if (step_plant(L, u_V, k) != 0)
            return -1;
        pea_node_heartbeat_tick(L->node, 1000000);
        pea_registry_tick(L->registry, L->node, L->inbox.auth);
    }
    return 0;
}

static int64_t timespec_us(const struct timespec *t) { return pea_timespec_ns(t) / 1000; }

/* Asks for SCHED_FIFO and locked memory as configured; says what it got. */
static void realtime_setup(const plant_node_config_t *cfg, pea_node_t *node)
{
    if (cfg->realtime_priority > 0) {
        struct sched_param sp = {.sched_priority = cfg->realtime_priority};
        if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0) {
            pea_node_event(node, PEA_SEV_INFO, "realtime_priority", -1, "SCHED_FIFO priority %d: granted",
                           cfg->realtime_priority);
        } else {
            int e = errno;
            fprintf(stderr, "plant_sim: SCHED_FIFO priority %d: not permitted (%s); running with normal "
                            "scheduling (needs root, CAP_SYS_NICE or an rtprio limit)\n",
                    cfg->realtime_priority, strerror(e));
            pea_node_event(node, PEA_SEV_WARNING, "realtime_priority", -1,
                           "SCHED_FIFO priority %d: not permitted (%s); normal scheduling",
                           cfg->realtime_priority, strerror(e));
        }
    }
    if (cfg->lock_memory) {
        if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
            pea_node_event(node, PEA_SEV_INFO, "memory_locked", -1, "mlockall: granted");
        } else {
            int e = errno;
            fprintf(stderr, "plant_sim: mlockall: not permitted (%s); memory may be paged "
                            "(raise RLIMIT_MEMLOCK: ulimit -l, or run with CAP_IPC_LOCK)\n", strerror(e));
            pea_node_event(node, PEA_SEV_WARNING, "memory_locked", -1, "mlockall: not permitted (%s)", strerror(e));
        }
    }
}

/* Real time: 0 done, 1 stopped, negative fault. */
static int run_realtime(loop_t *L, int64_t n_samples, volatile sig_atomic_t *stop)
{
    const plant_node_config_t *cfg = L->cfg;
    const int64_t period_ns = llround(L->plant_cfg->sample_period_s * 1e9);
    /* The timeout in samples this plant ran, not in wall time: a plant stopped for a
     * while (a stall of its own) finds the controller's answer to its next sample
     * within the window as usual, and must not take its own pause for silence. */
    const int64_t timeout_samples = llround(cfg->command_timeout_s / L->plant_cfg->sample_period_s);
    const int64_t stall_us = (int64_t)(cfg->command_timeout_s * 1e6);
    struct timespec deadline, next;
    clock_gettime(CLOCK_MONOTONIC, &deadline);
    pea_timespec_add_ns(&deadline, 1000000);     /* sample 0 one millisecond from now */
    int64_t samples_without_command = 0;
    int64_t last_late_event_us = 0, late_reported = 0;
    bool late = false, timed_out = false;
    for (int64_t k = 0; k < n_samples; k++) {
        if (*stop)
            return 1;
        pea_wait_until(&deadline, 0);
        const int64_t behind_us = pea_monotonic_us() - timespec_us(&deadline);
        if (behind_us > stall_us) {
            /* This plant stood still (stopped, or the machine took its core) for longer
             * than the controller is given: catching up would race through the missed
             * samples with half windows. The simulated plant stood still with it, so
             * the schedule starts again from now. */
            L->stats.stalls++;
            pea_node_event(L->node, PEA_SEV_WARNING, "plant_stalled", k,
                           "plant_sim itself stood still for %.3f s before sample %lld: deadlines start again "
                           "from now (%lld such stalls)", (double)behind_us * 1e-6, (long long)k,
                           (long long)L->stats.stalls);
            clock_gettime(CLOCK_MONOTONIC, &deadline);
        }
        next = deadline;
        pea_timespec_add_ns(&next, period_ns);
        int64_t next_us = timespec_us(&next);
        if (pea_monotonic_us() > next_us)
            L->stats.overruns++;          /* the plant itself is behind by a whole period */
        int32_t status = (late ? PLANT_STATUS_LATE : 0) | (timed_out ? PLANT_STATUS_COMMAND_TIMEOUT : 0);
        L->inbox.awaited_index = k;
        L->inbox.have_command = false;
        if (publish_loop_sample(L, pea_wall_us(), status) != 0)
            return -1;
        /* The command window closes at the next deadline, but stays open at least half
         * a period after publishing: a plant that is itself behind (an overrun) must
         * not count the controller late. */
        int64_t now_us = pea_monotonic_us();
        int64_t window_end_us = now_us + period_ns / 2000 > next_us ? now_us + period_ns / 2000 : next_us;
        while (!L->inbox.have_command && (now_us = pea_monotonic_us()) < window_end_us)
            if (pea_node_handle_timeout(L->node, window_end_us - now_us) < 0)
                return -1;
        if (commander_lost(L))
            return -1;
        double u_V[PLANT_CHANNELS_MAX];      /* late or timed out: hold, unless zero below */
        memcpy(u_V, L->last_valid_V, sizeof u_V);
        late = !L->inbox.have_command;
        now_us = pea_monotonic_us();
        bool valid = false;
        if (!late) {
            take_command(L, k, u_V, &valid);
            if (valid) {
                samples_without_command = 0;
                if (timed_out) {
                    timed_out = false;
                    pea_node_event(L->node, PEA_SEV_INFO, "command_resumed", k,
                                   "commands are back after %lld samples of command timeout",
                                   (long long)L->stats.timeout_samples);
                }
            }
        }
        if (late)
            L->stats.late_samples++;
        if (!valid)
            samples_without_command++;
        if (!timed_out && samples_without_command >= (timeout_samples > 0 ? timeout_samples : 1)) {
            timed_out = true;
            L->stats.command_timeouts++;
            pea_node_event(L->node, PEA_SEV_WARNING, "command_timeout", k,
                           "no valid command for %.3f s: %s", cfg->command_timeout_s,
                           cfg->command_timeout_action == PLANT_TIMEOUT_HOLD ? "holding the last command"
                                                                             : "going to 0 V");
        }
        if (timed_out) {
            L->stats.timeout_samples++;
            if (cfg->command_timeout_action == PLANT_TIMEOUT_ZERO)
                for (int i = 0; i < L->n_channels; i++)
                    u_V[i] = L->safe_V;
        }
        if (step_plant(L, u_V, k) != 0)
            return -1;
        if (L->stats.late_samples > late_reported && now_us - last_late_event_us >= 1000000) {
            pea_node_event(L->node, PEA_SEV_WARNING, "late_samples", k,
                           "%lld late samples so far (command not there by the next deadline)",
                           (long long)L->stats.late_samples);
            late_reported = L->stats.late_samples;
            last_late_event_us = now_us;
        }
        pea_node_heartbeat_tick(L->node, 1000000);
        pea_registry_tick(L->registry, L->node, L->inbox.auth);
        deadline = next;
    }
    pea_wait_until(&deadline, 0);
    return 0;
}

int plant_node_run(const plant_node_config_t *cfg, const plant_config_t *plant_cfg,
                   pea_node_t *node, volatile sig_atomic_t *stop, plant_node_stats_t *stats_out)
{
    return plant_node_run_auth(cfg, plant_cfg, node, NULL, stop, stats_out, NULL);
}

int plant_node_run_auth(const plant_node_config_t *cfg, const plant_config_t *plant_cfg, pea_node_t *node,
                        pea_auth_t *auth, volatile sig_atomic_t *stop, plant_node_stats_t *stats_out,
                        pea_auth_stats_t *auth_stats)
{
    int rc = -1;
    pea_subscription_t *sub = NULL, *param_sub = NULL;
    char why[PLANT_FMU_PATH_MAX + 400];
    loop_t L = {.cfg = cfg, .plant_cfg = plant_cfg, .node = node};
    L.inbox.auth = auth;
    L.inbox.node = node;
    L.inbox.run_nonce = pea_guard_new_run_nonce();
    const pea_guard_config_t guard = {.node = node, .auth = auth, .what = "command",
                                      .reject_code = "command_rejected",
                                      .max_age_us = auth ? pea_auth_max_age_us(auth) : 0,
                                      .run_nonce = &L.inbox.run_nonce, .single_sender = true};
    pea_guard_init(&L.inbox.guard, &guard);
    pea_node_set_auth(node, auth);

    if (plant_node_config_check(cfg, why, sizeof why) != 0) {
        pea_node_event(node, PEA_SEV_FATAL, "bad_config", -1, "%s", why);
        return -1;
    }
    L.n_channels = L.inbox.n_channels = plant_cfg->channels;
    if (L.n_channels < 1 || L.n_channels > PLANT_CHANNELS_MAX || (cfg->fmu.file[0] && L.n_channels != 1)) {
        pea_node_event(node, PEA_SEV_FATAL, "bad_config", -1,
                       "[plant] channels = %d: 1..%d, and 1 with an [fmu] file (the FMU is one actuator)",
                       L.n_channels, PLANT_CHANNELS_MAX);
        return -1;
    }
    bool created = true;
    if (cfg->fmu.file[0]) {
        created = (L.fmu = plant_fmu_create(&cfg->fmu, plant_cfg, why, sizeof why)) != NULL;
    } else {
        for (int i = 0; i < L.n_channels && created; i++) {
            plant_config_t channel_cfg = *plant_cfg;
            channel_cfg.noise_seed = plant_cfg->noise_seed + (uint64_t)i; /* independent noise per channel */
            created = (L.plant[i] = plant_create(&channel_cfg, why, sizeof why)) != NULL;
        }
    }
    if (!created) {
        pea_node_event(node, PEA_SEV_FATAL, "plant_create_failed", -1, "%s failed: %s",
                       cfg->fmu.file[0] ? "loading the FMU" : "plant_create", why);
        for (int i = 0; i < L.n_channels; i++)
            plant_destroy(L.plant[i]);
        return -1;
    }
    L.safe_V = fmin(fmax(0.0, plant_cfg->amplifier_min_V), plant_cfg->amplifier_max_V) / plant_cfg->amplifier_gain;
    for (int i = 0; i < L.n_channels; i++)
        L.last_valid_V[i] = channel_state(&L, i)->command_V;
    size_t n_run_keys = 0, n_plant_keys = 0;
    const pea_ini_key_t *run_keys_table = plant_node_config_keys(&n_run_keys);
    const pea_ini_key_t *plant_keys_table = plant_config_keys(&n_plant_keys);
    plant_config_ini_t plant_ini;
    plant_config_to_ini(plant_cfg, &plant_ini);
    const pea_registry_block_t blocks[] = {{run_keys_table, n_run_keys, cfg, sizeof *cfg},
                                           {plant_keys_table, n_plant_keys, &plant_ini, sizeof plant_ini}};
    L.registry = pea_registry_create(
        &(pea_registry_config_t){.node = pea_node_name(node), .blocks = blocks, .n_blocks = 2,
                                 .fixed_note = "the simulated actuator is built at start: restart plant_sim"},
        why, sizeof why);
    if (!L.registry) {
        pea_node_event(node, PEA_SEV_FATAL, "bad_config", -1, "%s", why);
        goto done;
    }
    sub = pea_node_subscribe(node, PEA_CH_COMMAND, on_command, &L.inbox);
    param_sub = pea_node_subscribe(node, PEA_CH_PARAM, on_param, &L);
    if (!sub || !param_sub || pea_node_track_peers(node) != 0)
        goto done;
    L.pace = (logger_pace_t){.active = cfg->mode == PLANT_MODE_LOCKSTEP && names_node(cfg->wait_for, "logger"),
                             .sensor_channel = pea_node_channel(node, PEA_CH_SENSOR),
                             .source_id = pea_node_source_id(node)};
    pea_guard_init(&L.pace.guard, &(pea_guard_config_t){.node = node, .auth = auth, .what = "logger status",
                                                        .reject_code = "logger_status_rejected",
                                                        .max_age_us = auth ? pea_auth_max_age_us(auth) : 0});
    if (L.pace.active && !pea_node_subscribe(node, PEA_CH_LOGGER_STATUS, on_logger_status, &L.pace))
        goto done;

    /* Start-up: announce ourselves, wait for the nodes the run needs. */
    pea_node_set_state(node, PEA_STATE_STARTING);
    int64_t deadline_us = pea_monotonic_us() + (int64_t)(cfg->start_timeout_s * 1e6);
    while (!peers_ready(node, cfg->wait_for)) {
        if (*stop)
            goto stopped;
        if (pea_monotonic_us() > deadline_us) {
            pea_node_event(node, PEA_SEV_FATAL, "start_timeout", -1,
                           "nodes '%s' not ready after %.1f s", cfg->wait_for, cfg->start_timeout_s);
            goto done;
        }
        pea_node_heartbeat_tick(node, 200000);
        pea_registry_tick(L.registry, node, auth);
        if (pea_node_handle_timeout(node, 50000) < 0)
            goto done;
    }
    if (cfg->mode == PLANT_MODE_REALTIME)
        realtime_setup(cfg, node);
    pea_node_set_state(node, PEA_STATE_RUNNING);
    pea_node_heartbeat(node, PEA_STATE_RUNNING);

    const int64_t n_samples = llround(cfg->duration_s / plant_cfg->sample_period_s);
    pea_node_event(node, PEA_SEV_INFO, "run_start", 0, "%s run of %lld samples, T = %g s",
                   plant_mode_names[cfg->mode], (long long)n_samples, plant_cfg->sample_period_s);
    int loop_rc = cfg->mode == PLANT_MODE_REALTIME ? run_realtime(&L, n_samples, stop)
                                                   : run_lockstep(&L, n_samples, stop);
    if (loop_rc < 0)
        goto done;
    if (loop_rc > 0)
        goto stopped;
    /* The final state, answered by nobody. */
    publish_loop_sample(&L, cfg->mode == PLANT_MODE_REALTIME ? pea_wall_us() : llround(loop_state(&L)->t_s * 1e6),
                        0);
    plant_solver_stats_t ss = {.steps = loop_state(&L)->solver_steps}; /* an FMU: its doSteps */
    int64_t clamped_commands = L.fmu ? loop_state(&L)->clamped_commands : 0;
    for (int i = 0; i < L.n_channels && L.plant[i]; i++) {
        plant_solver_stats_t cs;
        plant_solver_stats(L.plant[i], &cs);
        if (i == 0) {
            ss = cs;
        } else {
            ss.steps += cs.steps;
            ss.restarts += cs.restarts;
        }
        clamped_commands += channel_state(&L, i)->clamped_commands;
    }
    char auth_text[240] = "commands unsigned (no key)";
    const pea_guard_stats_t *as = &L.inbox.guard.stats;
    if (auth)
        snprintf(auth_text, sizeof auth_text,
                 "%lld signed commands accepted, %lld rejected (%lld unsigned, %lld bad MAC, %lld replayed, "
                 "%lld of another run), %lld sender sessions", (long long)as->accepted,
                 (long long)pea_guard_rejected(&L.inbox.guard), (long long)as->unsigned_rejected,
                 (long long)as->bad_mac, (long long)as->replayed, (long long)as->wrong_run,
                 (long long)as->sessions);
    else if (as->wrong_run > 0)
        snprintf(auth_text, sizeof auth_text, "commands unsigned (no key); %lld of another run refused",
                 (long long)as->wrong_run);
    L.stats.stale_commands = L.inbox.stale_commands;
    const int64_t clamped = L.stats.clamped_low + L.stats.clamped_high;
    const int64_t channel_samples = n_samples * L.n_channels; /* the clamps count per channel */
    pea_node_event(node, (double)clamped > 0.01 * (double)channel_samples ? PEA_SEV_WARNING : PEA_SEV_INFO,
                   "saturation", n_samples,
                   "%lld of %lld samples clamped: %lld at the lower bound (amplifier_min_V %g V), %lld at the "
                   "upper bound (amplifier_max_V %g V)", (long long)clamped, (long long)channel_samples,
                   (long long)L.stats.clamped_low, plant_cfg->amplifier_min_V, (long long)L.stats.clamped_high,
                   plant_cfg->amplifier_max_V);
    pea_node_event(node, PEA_SEV_INFO, "run_complete", n_samples,
                   "%lld samples; %lld solver steps (%.2f per sample, %lld restarts); %lld clamped, "
                   "%lld refused, %lld stale commands; %lld re-sends, %lld waits for the logger; %lld late "
                   "samples, %lld overruns, %lld stalls of its own, %lld command timeouts (%lld samples); %s",
                   (long long)n_samples, (long long)ss.steps,
                   (double)ss.steps / (double)(n_samples > 0 ? n_samples : 1), (long long)ss.restarts,
                   (long long)clamped_commands, (long long)L.stats.refused_commands,
                   (long long)L.stats.stale_commands, (long long)L.stats.resends,
                   (long long)L.stats.logger_waits, (long long)L.stats.late_samples, (long long)L.stats.overruns,
                   (long long)L.stats.stalls, (long long)L.stats.command_timeouts, (long long)L.stats.timeout_samples, auth_text);
    rc = 0;
    goto done;
stopped:
    pea_node_event(node, PEA_SEV_WARNING, "stopped", loop_state(&L)->sample_index, "stopped by a signal");
    rc = 1;
done:
    pea_node_set_state(node, rc < 0 ? PEA_STATE_FAULT : PEA_STATE_STOPPING);
    pea_node_heartbeat(node, rc < 0 ? PEA_STATE_FAULT : PEA_STATE_STOPPING);
    if (sub)
        pea_node_unsubscribe(node, sub);
    if (param_sub)
        pea_node_unsubscribe(node, param_sub);
    pea_registry_destroy(L.registry);
    L.stats.stale_commands = L.inbox.stale_commands;
    if (stats_out)
        *stats_out = L.stats;
    if (auth_stats) {
        const pea_guard_stats_t *gs = &L.inbox.guard.stats;
        *auth_stats = (pea_auth_stats_t){.accepted = gs->accepted, .new_epochs = gs->sessions,
                                         .unsigned_rejected = gs->unsigned_rejected, .bad_mac = gs->bad_mac,
                                         .replayed = gs->replayed + gs->wrong_run,
                                         .too_many_senders = gs->too_many_senders};
    }
    for (int i = 0; i < L.n_channels; i++)
        plant_destroy(L.plant[i]);
    plant_fmu_destroy(L.fmu);
    return rc;
}
