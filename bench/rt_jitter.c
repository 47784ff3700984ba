/* rt_jitter: a periodic loop paced by clock_nanosleep(TIMER_ABSTIME) on absolute
 * deadlines, as plant_sim's real-time mode paces itself: wake-up lateness and the
 * deadline-miss rate at 1 kHz and 10 kHz, with and without SCHED_FIFO + mlockall.
 * Beside each 1 kHz case, in the same run, the hybrid wait of common/pea_wait
 * (sleep to deadline - spin, then spin on the clock) for the spins of SPIN_US.
 * A sample misses its deadline when the loop wakes a whole period late or more
 * (the next sample's deadline has passed). The floor, in the same run: the same loop
 * spinning the whole period, never sleeping (SCHED_OTHER, 1 kHz): what it misses, the
 * machine took from it (a VM descheduled, a host stall), not the wake-up path.
 * All through the run, a stall probe on the other core says how much time the machine
 * took: a thread spinning on the clock records each gap of 100 us or more in which
 * its own CPU-time clock advanced too (the guest believed it ran: the time was taken
 * from the VM, not by the guest's scheduler). It cannot say which misses were the
 * machine's: this VM's cores stall at different moments (seen: the probe explained
 * few of the floor's misses), so the floor is the comparison.
 *
 *   bench_rt_jitter [SECONDS_PER_CASE] [SPIN_US,...]   (default 10, "50,200") */
#include <errno.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

#include "bench_stats.h"
#include "pea_wait.h"

static int64_t clock_ns(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return pea_timespec_ns(&ts);
}

/* The stall probe's findings, read once it has stopped. */
static atomic_bool probe_stop;
static int64_t stalls, stalled_ns, longest_stall_ns;

static void *stall_probe(void *arg)
{
    (void)arg;
    bench_pin_to(1);
    int64_t prev_ns = clock_ns(CLOCK_MONOTONIC), prev_cpu_ns = clock_ns(CLOCK_THREAD_CPUTIME_ID);
    while (!atomic_load_explicit(&probe_stop, memory_order_relaxed)) {
        const int64_t t_ns = clock_ns(CLOCK_MONOTONIC), cpu_ns = clock_ns(CLOCK_THREAD_CPUTIME_ID);
        const int64_t gap_ns = t_ns - prev_ns;
        if (gap_ns >= 100000 && cpu_ns - prev_cpu_ns >= gap_ns * 9 / 10) {
            stalls++;
            stalled_ns += gap_ns;
            longest_stall_ns = gap_ns > longest_stall_ns ? gap_ns : longest_stall_ns;
        }
        prev_ns = t_ns;
        prev_cpu_ns = cpu_ns;
    }
    return NULL;
}

/* Returns the deadline-miss rate in percent. spin_ns < 0: plain clock_nanosleep. */
static double run_case(const char *sched, double rate_Hz, double seconds, int64_t spin_ns, double *late_us)
{
    long period_ns = (long)(1e9 / rate_Hz);
    size_t n = (size_t)(seconds * rate_Hz);
    struct timespec deadline;
    clock_gettime(CLOCK_MONOTONIC, &deadline);
    pea_timespec_add_ns(&deadline, period_ns);
    size_t misses = 0;
    for (size_t i = 0; i < n; i++) {
        int64_t late_ns = pea_wait_until(&deadline, spin_ns > 0 ? spin_ns : 0);
        late_us[i] = (double)late_ns * 1e-3;
        if (late_ns >= period_ns)
            misses++;
        pea_timespec_add_ns(&deadline, period_ns);
    }
    char how[40];
    if (spin_ns > 0)
        snprintf(how, sizeof how, "hybrid, spin %lld us", (long long)(spin_ns / 1000));
    else
        snprintf(how, sizeof how, "clock_nanosleep");
    bench_sort(late_us, n);
    printf("| %-11s | %-20s | %6.0f Hz | %8zu | %8.1f | %8.1f | %8.1f | %9.1f | %8.4f %% |\n", sched, how, rate_Hz,
           n, bench_percentile(late_us, n, 50), bench_percentile(late_us, n, 99),
           bench_percentile(late_us, n, 99.9), late_us[n - 1], 100.0 * (double)misses / (double)n);
    return 100.0 * (double)misses / (double)n;
}

enum { MAX_SPINS = 4 };

/* The 1 kHz cases of one scheduler: plain first, then each spin; the rates in miss[]. */
static void run_1k_cases(const char *sched, double seconds, const int64_t *spins_ns, int n_spins,
                         double *late_us, double *miss)
{
    miss[0] = run_case(sched, 1000.0, seconds, -1, late_us);
    for (int i = 0; i < n_spins; i++)
        miss[1 + i] = run_case(sched, 1000.0, seconds, spins_ns[i], late_us);
}

int main(int argc, char **argv)
{
    double seconds = argc > 1 ? atof(argv[1]) : 10.0;
    const char *spin_list = argc > 2 ? argv[2] : "50,200";
    int64_t spins_ns[MAX_SPINS];
    int n_spins = 0;
    for (const char *p = spin_list; *p && n_spins < MAX_SPINS;) {
        char *end;
        long us = strtol(p, &end, 10);
        if (end == p || us <= 0 || us >= 1000) {
            fprintf(stderr, "usage: %s [SECONDS_PER_CASE > 0] [SPIN_US,... each 1..999]\n", argv[0]);
            return 2;
        }
        spins_ns[n_spins++] = (int64_t)us * 1000;
        p = *end == ',' ? end + 1 : end;
    }
    if (!(seconds > 0.0)) {
        fprintf(stderr, "usage: %s [SECONDS_PER_CASE > 0] [SPIN_US,...]\n", argv[0]);
        return 2;
    }
    double *late_us = malloc((size_t)(seconds * 10000.0 + 1) * sizeof *late_us);
    pthread_t probe;
    const bool probed = sysconf(_SC_NPROCESSORS_ONLN) > 1 && pthread_create(&probe, NULL, stall_probe, NULL) == 0;
    if (probed)
        bench_pin_to(0);
    const int64_t t0_ns = clock_ns(CLOCK_MONOTONIC);
    printf("Periodic loop on absolute deadlines, %.0f s per case: wake-up lateness [us]\n", seconds);
    printf("| %-11s | %-20s | %9s | %8s | %8s | %8s | %8s | %9s | %10s |\n", "scheduler", "wait", "rate",
           "samples", "p50", "p99", "p99.9", "max", "misses");
    printf("|-------------|----------------------|-----------|----------|----------|----------|----------|-----------|"
           "------------|\n");
    double miss_other[1 + MAX_SPINS], miss_fifo[1 + MAX_SPINS];
    const double floor_pct = run_case("SCHED_OTHER", 1000.0, seconds, 999000, late_us); /* never sleeps */
    run_1k_cases("SCHED_OTHER", seconds, spins_ns, n_spins, late_us, miss_other);
    run_case("SCHED_OTHER", 10000.0, seconds, -1, late_us);
    bool fifo = false;
    struct sched_param sp = {.sched_priority = 80};
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
        printf("SCHED_FIFO: not permitted here (%s): no FIFO rows\n", strerror(errno));
    } else {
        fifo = true;
        if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
            printf("mlockall: %s (FIFO rows without locked memory)\n", strerror(errno));
        run_1k_cases("SCHED_FIFO", seconds, spins_ns, n_spins, late_us, miss_fifo);
        run_case("SCHED_FIFO", 10000.0, seconds, -1, late_us);
    }
    char probe_note[128] = "";
    if (probed) {
        atomic_store(&probe_stop, true);
        pthread_join(probe, NULL);
        const double run_ns = (double)(clock_ns(CLOCK_MONOTONIC) - t0_ns);
        printf("stall probe (core 1; the loops on core 0): %lld stalls of the machine of 100 us or more in %.0f s, "
               "%.1f ms in all (%.2f %% of the run), the longest %.1f ms\n", (long long)stalls, run_ns * 1e-9,
               (double)stalled_ns * 1e-6, 100.0 * (double)stalled_ns / run_ns, (double)longest_stall_ns * 1e-6);
        snprintf(probe_note, sizeof probe_note, "; the machine stood still %.2f %% of the time, up to %.0f ms at once",
                 100.0 * (double)stalled_ns / run_ns, (double)longest_stall_ns * 1e-6);
    } else {
        printf("stall probe: not run (one core)\n");
    }
    /* The figure is the plain sleep, as plant_sim paces today; the hybrid rows beside it. */
    printf("summary: deadline misses at 1 kHz, SCHED_OTHER | %.4f %% (floor, a loop that never sleeps: %.4f %%%s) "
           "| <= 0.1 %% | %s\n", miss_other[0], floor_pct, probe_note, miss_other[0] <= 0.1 ? "met" : "MISSED");
    for (int i = 0; i < n_spins; i++)
        printf("summary: deadline misses at 1 kHz, SCHED_OTHER, hybrid wait (spin %lld us) | %.4f %% | <= 0.1 %% | %s\n",
               (long long)(spins_ns[i] / 1000), miss_other[1 + i], miss_other[1 + i] <= 0.1 ? "met" : "MISSED");
    if (fifo)
        printf("summary: deadline misses at 1 kHz, SCHED_FIFO | %.4f %% (floor: %.4f %%) | <= 0.1 %% | %s\n",
               miss_fifo[0], floor_pct, miss_fifo[0] <= 0.1 ? "met" : "MISSED");
    free(late_us);
    return 0;
}
