/* plant_lockstep: real-time factor of plant_sim + controller + logger over LCM in
 * lockstep (three real processes on this machine, udpm on loopback, the logger writing
 * every message to a file, the plant keeping pace with it), next to the same loop
 * in-process. The loop's wall time is the logger's own: the kernel receive times it
 * logged for plant_sim's run_start and run_complete events (start-up, which waits for
 * heartbeats, varies by up to a second from run to run and is left out). Three runs,
 * the median. Twice in the same run: every node receiving through liblcm (URL
 * pea_direct=0), then pea_node's defaults; the figure is the defaults'. plant_sim and
 * the controller share core 0, the logger has core 1 (--cpu; see lockstep_run). Each
 * log is read before it is deleted: the sensor and command messages it misses (seq
 * gaps, samples short of the run) are counted and printed, for "nothing lost".
 * Usage: bench_plant_lockstep [PORT] (default 27230; uses PORT, PORT+1). */
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <lcm/lcm.h>
#include <pea/pea_command_t.h>
#include <pea/pea_event_t.h>
#include <pea/pea_sensor_t.h>

#include "pid.h"
#include "plant.h"
#include "reference.h"

extern char **environ;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Waits up to timeout_s for pid; true when it exited with status 0. A process still
 * running then is killed and counted as failed (a node that missed run_complete). */
static int exited_ok(pid_t pid, double timeout_s)
{
    int status = 0;
    double end_s = now_s() + timeout_s;
    for (;;) {
        pid_t got = waitpid(pid, &status, WNOHANG);
        if (got == pid)
            return WIFEXITED(status) && WEXITSTATUS(status) == 0;
        if (got < 0)
            return 0;
        if (now_s() > end_s) {
            fprintf(stderr, "plant_lockstep: pid %ld still running %.0f s after the plant: killed\n",
                    (long)pid, timeout_s);
            kill(pid, SIGKILL);
            waitpid(pid, NULL, 0);
            return 0;
        }
        usleep(2000);
    }
}

/* One channel's messages in a log: count, and the seqs missing between the first
 * and the last. */
typedef struct {
    int64_t count, first_seq, last_seq;
} seq_count_t;

static void count_seq(seq_count_t *c, int64_t seq)
{
    if (c->count++ == 0)
        c->first_seq = seq;
    c->last_seq = seq;
}

static int64_t missing(const seq_count_t *c, int64_t expected)
{
    int64_t span = c->count ? c->last_seq - c->first_seq + 1 : 0;
    int64_t gaps = span - c->count; /* seq is +1 per publish: holes, or repeats if negative */
    return (gaps > 0 ? gaps : -gaps) + (expected > span ? expected - span : 0);
}

/* Seconds from plant_sim's run_start to its run_complete event in the log (their
 * receive times), or a negative value; *lost: the sensor and command messages the log
 * misses of the n_samples the run published. */
static double loop_wall_s(const char *log_path, int64_t n_samples, int64_t *lost)
{
    lcm_eventlog_t *log = lcm_eventlog_create(log_path, "r");
    if (!log)
        return -1.0;
    int64_t start_us = -1, end_us = -1;
    seq_count_t sensor = {0, 0, 0}, command = {0, 0, 0};
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(log)) != NULL) {
        pea_event_t e;
        pea_sensor_t sm;
        pea_command_t cm;
        if (strcmp(ev->channel, "PEA_SENSOR") == 0 && pea_sensor_t_decode(ev->data, 0, (int)ev->datalen, &sm) >= 0)
            count_seq(&sensor, sm.seq);
        else if (strcmp(ev->channel, "PEA_COMMAND") == 0 &&
                 pea_command_t_decode(ev->data, 0, (int)ev->datalen, &cm) >= 0)
            count_seq(&command, cm.seq);
        else if (strcmp(ev->channel, "PEA_EVENT") == 0 && pea_event_t_decode(ev->data, 0, (int)ev->datalen, &e) >= 0) {
            if (strcmp(e.node, "plant_sim") == 0 && strcmp(e.code, "run_start") == 0)
                start_us = ev->timestamp;
            else if (strcmp(e.node, "plant_sim") == 0 && strcmp(e.code, "run_complete") == 0)
                end_us = ev->timestamp;
            pea_event_t_decode_cleanup(&e);
        }
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(log);
    *lost = missing(&sensor, n_samples) + missing(&command, n_samples);
    return start_us >= 0 && end_us > start_us ? 1e-6 * (double)(end_us - start_us) : -1.0;
}

/* Wall seconds of the loop of one lockstep run of duration_s, or a negative value;
 * *lost as loop_wall_s. */
static double lockstep_run(const char *url, double duration_s, int64_t *lost)
{
    char dur[32], log_path[64];
    snprintf(dur, sizeof dur, "%g", duration_s);
    snprintf(log_path, sizeof log_path, "/tmp/bench_plant_lockstep-%ld.lcmlog", (long)getpid());
    /* plant_sim and the controller hand each sample to each other: one core for both
     * (a sleeping core's wake-up costs ~50 us here, and unpinned the scheduler split
     * them in about one run in four: 1.6x real time instead of 4.5x), the logger on
     * the other. One core only: no --cpu (each list ends "--cpu", N, NULL). */
    char *logger_argv[] = {LOGGER, "-o", log_path, "--exit-after-run", "--lcm-url", (char *)url, "--cpu", "1", NULL};
    char *ctrl_argv[] = {CONTROLLER, "--exit-after-run", "--lcm-url", (char *)url, "--cpu", "0", NULL};
    char *plant_argv[] = {PLANT_SIM, "--wait-for", "controller,logger", "--duration-s", dur,
                          "--lcm-url", (char *)url, "--insecure", "--cpu", "0", NULL};
    if (sysconf(_SC_NPROCESSORS_ONLN) < 2) {
        logger_argv[sizeof logger_argv / sizeof *logger_argv - 3] = NULL;
        ctrl_argv[sizeof ctrl_argv / sizeof *ctrl_argv - 3] = NULL;
        plant_argv[sizeof plant_argv / sizeof *plant_argv - 3] = NULL;
    }
    pid_t logger = -1, ctrl = -1, plant = -1;
    posix_spawn_file_actions_t quiet;
    posix_spawn_file_actions_init(&quiet);
    posix_spawn_file_actions_addopen(&quiet, 1, "/dev/null", 1 /* O_WRONLY */, 0);
    posix_spawn_file_actions_t silent; /* the logger's summary goes to stderr */
    posix_spawn_file_actions_init(&silent);
    posix_spawn_file_actions_addopen(&silent, 1, "/dev/null", 1 /* O_WRONLY */, 0);
    posix_spawn_file_actions_addopen(&silent, 2, "/dev/null", 1 /* O_WRONLY */, 0);
    double wall = -1.0;
    if (posix_spawn(&logger, LOGGER, &silent, NULL, logger_argv, environ) != 0)
        goto done;
    if (posix_spawn(&ctrl, CONTROLLER, &quiet, NULL, ctrl_argv, environ) != 0)
        goto done;
    if (posix_spawn(&plant, PLANT_SIM, &quiet, NULL, plant_argv, environ) != 0)
        goto done;
    int plant_ok = exited_ok(plant, 600.0);
    plant = -1;
    int ctrl_ok = exited_ok(ctrl, 10.0), logger_ok = exited_ok(logger, 10.0);
    ctrl = logger = -1;
    if (plant_ok && ctrl_ok && logger_ok)
        wall = loop_wall_s(log_path, llround(duration_s * 1e4), lost);
done:
    if (ctrl > 0) {
        kill(ctrl, SIGTERM);
        waitpid(ctrl, NULL, 0);
    }
    if (logger > 0) {
        kill(logger, SIGTERM);
        waitpid(logger, NULL, 0);
    }
    posix_spawn_file_actions_destroy(&quiet);
    posix_spawn_file_actions_destroy(&silent);
    unlink(log_path);
    return wall;
}

static double in_process_s(double duration_s)
{
    plant_config_t cfg;
    plant_config_default(&cfg);
    plant_t *plant = plant_create(&cfg, NULL, 0);
    pid_config_t pc;
    pid_config_default(&pc);
    pc.kp_V_per_m = 3.3e4;
    pc.ki_V_per_m_s = 9.8e8;
    pc.sample_period_s = cfg.sample_period_s;
    pid_controller_t pid;
    pid_init(&pid, &pc);
    reference_config_t ref;
    reference_config_default(&ref);
    long n = lround(duration_s / cfg.sample_period_s);
    double t0 = now_s();
    for (long k = 0; k < n; k++) {
        double r, dr;
        reference_eval(&ref, plant_state(plant)->t_s, &r, &dr);
        plant_step(plant, pid_step(&pid, r - plant_state(plant)->measured_m, 0.0).u_V);
    }
    double wall = now_s() - t0;
    plant_destroy(plant);
    return wall;
}

static int compare_doubles(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Real-time factor of the median of three runs of duration_s; negative on failure.
 * *lost: the messages the three logs miss, together. */
static double lockstep_factor(const char *url, double duration_s, double *wall_s, int64_t *lost)
{
    double walls[3];
    *lost = 0;
    for (int i = 0; i < 3; i++) {
        int64_t run_lost = 0;
        if ((walls[i] = lockstep_run(url, duration_s, &run_lost)) < 0.0)
            return -1.0;
        *lost += run_lost;
    }
    qsort(walls, 3, sizeof walls[0], compare_doubles);
    *wall_s = walls[1];
    return duration_s / walls[1];
}

int main(int argc, char **argv)
{
    int port = argc > 1 ? atoi(argv[1]) : 27230;
    char url_lcm[112], url[96];
    snprintf(url_lcm, sizeof url_lcm, "udpm://239.255.76.67:%d?ttl=0&pea_direct=0", port);
    snprintf(url, sizeof url, "udpm://239.255.76.67:%d?ttl=0", port + 1);
    const double long_s = 2.0;
    double wall_lcm = 0.0, wall = 0.0;
    int64_t lost_lcm = 0, lost = 0;
    double factor_lcm = lockstep_factor(url_lcm, long_s, &wall_lcm, &lost_lcm);
    double factor = lockstep_factor(url, long_s, &wall, &lost);
    if (factor_lcm < 0.0 || factor < 0.0) {
        fprintf(stderr, "plant_lockstep: a run failed (is there a multicast route? "
                        "ip route add 224.0.0.0/4 dev lo)\n");
        return 1;
    }
    double inproc = long_s / in_process_s(long_s);
    const double samples = long_s * 1e4;
    printf("plant_sim + controller + logger over LCM lockstep at 10 kHz, liblcm receive (%s): "
           "real-time factor %.2fx (%.1f us per loop sample)\n",
           url_lcm, factor_lcm, 1e6 * wall_lcm / samples);
    printf("plant_sim + controller + logger over LCM lockstep at 10 kHz (%s): %.2f s simulated in %.3f s wall "
           "(run_start to run_complete as logged, median of 3): real-time factor %.2fx; "
           "%.1f us per loop sample\n",
           url, long_s, wall, factor, 1e6 * wall / samples);
    printf("same loop in-process: real-time factor %.2fx; LCM lockstep / in-process = %.2f\n", inproc,
           factor / inproc);
    printf("logged: %lld sensor and command messages missing in 3 runs of %.0f samples (defaults), %lld "
           "(liblcm receive)\n", (long long)lost, samples, (long long)lost_lcm);
    return 0;
}
