/* plant_lockstep: real-time factor of plant_sim + controller over LCM in lockstep
 * (two real processes on this machine, udpm on loopback), next to the same loop
 * in-process. Start-up is taken out by running two durations and using the
 * difference. Usage: bench_plant_lockstep [PORT] (default 7899). */
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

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

/* Wall seconds of one lockstep run of duration_s, or a negative value. */
static double lockstep_run(const char *url, double duration_s, long *steps_out)
{
    char dur[32];
    snprintf(dur, sizeof dur, "%g", duration_s);
    char *ctrl_argv[] = {CONTROLLER, "--exit-after-run", "--lcm-url", (char *)url, NULL};
    char *plant_argv[] = {PLANT_SIM, "--wait-for", "controller", "--duration-s", dur, "--lcm-url", (char *)url, NULL};
    pid_t ctrl, plant;
    posix_spawn_file_actions_t quiet;
    posix_spawn_file_actions_init(&quiet);
    posix_spawn_file_actions_addopen(&quiet, 1, "/dev/null", 1 /* O_WRONLY */, 0);
    if (posix_spawn(&ctrl, CONTROLLER, &quiet, NULL, ctrl_argv, environ) != 0)
        return -1.0;
    double t0 = now_s();
    if (posix_spawn(&plant, PLANT_SIM, &quiet, NULL, plant_argv, environ) != 0) {
        kill(ctrl, SIGTERM);
        waitpid(ctrl, NULL, 0);
        return -1.0;
    }
    int status = 0;
    waitpid(plant, &status, 0);
    double wall = now_s() - t0;
    int cstatus = 0;
    waitpid(ctrl, &cstatus, 0);
    posix_spawn_file_actions_destroy(&quiet);
    (void)steps_out;
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || !WIFEXITED(cstatus) || WEXITSTATUS(cstatus) != 0)
        return -1.0;
    return wall;
}

static double in_process_s(double duration_s)
{
    plant_config_t cfg;
    plant_config_default(&cfg);
    int err;
    plant_t *plant = plant_create(&cfg, &err);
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

int main(int argc, char **argv)
{
    int port = argc > 1 ? atoi(argv[1]) : 7899;
    char url[96];
    snprintf(url, sizeof url, "udpm://239.255.76.67:%d?ttl=0", port);
    const double short_s = 0.5, long_s = 2.0;
    double a = lockstep_run(url, short_s, NULL), b = lockstep_run(url, long_s, NULL);
    if (a < 0.0 || b < 0.0) {
        fprintf(stderr, "plant_lockstep: a run failed (is there a multicast route? "
                        "ip route add 224.0.0.0/4 dev lo)\n");
        return 1;
    }
    double lcm_factor = (long_s - short_s) / (b - a);
    double inproc = in_process_s(long_s);
    printf("plant_sim + controller over LCM lockstep at 10 kHz (%s): %.2f s simulated in %.2f s wall "
           "(difference of a %.1f s and a %.1f s run, so start-up cancels): real-time factor %.2fx; "
           "%.1f us per loop sample\n",
           url, long_s - short_s, b - a, short_s, long_s, lcm_factor,
           1e6 * (b - a) / ((long_s - short_s) * 1e4));
    printf("same loop in-process: real-time factor %.2fx; LCM lockstep / in-process = %.2f\n",
           long_s / inproc, lcm_factor / (long_s / inproc));
    return 0;
}
