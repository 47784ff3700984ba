/* rt_jitter: a periodic loop paced by clock_nanosleep(TIMER_ABSTIME) on absolute
 * deadlines, as plant_sim's real-time mode paces itself: wake-up lateness and the
 * deadline-miss rate at 1 kHz and 10 kHz, with and without SCHED_FIFO + mlockall.
 * A sample misses its deadline when the loop wakes a whole period late or more
 * (the next sample's deadline has passed).
 *
 *   bench_rt_jitter [SECONDS_PER_CASE]     (default 10) */
#include <errno.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "bench_stats.h"

static long long ts_ns(const struct timespec *t) { return (long long)t->tv_sec * 1000000000LL + t->tv_nsec; }

static void add_ns(struct timespec *t, long ns)
{
    t->tv_nsec += ns;
    while (t->tv_nsec >= 1000000000L) {
        t->tv_nsec -= 1000000000L;
        t->tv_sec++;
    }
}

/* Returns the deadline-miss rate in percent. */
static double run_case(const char *sched, double rate_Hz, double seconds, double *late_us)
{
    long period_ns = (long)(1e9 / rate_Hz);
    size_t n = (size_t)(seconds * rate_Hz);
    struct timespec deadline, now;
    clock_gettime(CLOCK_MONOTONIC, &deadline);
    add_ns(&deadline, period_ns);
    size_t misses = 0;
    for (size_t i = 0; i < n; i++) {
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, NULL) == EINTR)
            ;
        clock_gettime(CLOCK_MONOTONIC, &now);
        long long late_ns = ts_ns(&now) - ts_ns(&deadline);
        late_us[i] = (double)late_ns * 1e-3;
        if (late_ns >= period_ns)
            misses++;
        add_ns(&deadline, period_ns);
    }
    bench_sort(late_us, n);
    printf("| %-10s | %6.0f Hz | %8zu | %8.1f | %8.1f | %8.1f | %9.1f | %8.4f %% |\n", sched, rate_Hz, n,
           bench_percentile(late_us, n, 50), bench_percentile(late_us, n, 99),
           bench_percentile(late_us, n, 99.9), late_us[n - 1], 100.0 * (double)misses / (double)n);
    return 100.0 * (double)misses / (double)n;
}

int main(int argc, char **argv)
{
    double seconds = argc > 1 ? atof(argv[1]) : 10.0;
    if (!(seconds > 0.0)) {
        fprintf(stderr, "usage: %s [SECONDS_PER_CASE > 0]\n", argv[0]);
        return 2;
    }
    double *late_us = malloc((size_t)(seconds * 10000.0 + 1) * sizeof *late_us);
    printf("Periodic loop, clock_nanosleep on absolute deadlines, %.0f s per case: wake-up lateness [us]\n",
           seconds);
    printf("| %-10s | %9s | %8s | %8s | %8s | %8s | %9s | %10s |\n", "scheduler", "rate", "samples", "p50",
           "p99", "p99.9", "max", "misses");
    printf("|------------|-----------|----------|----------|----------|----------|-----------|------------|\n");
    const double rates[] = {1000.0, 10000.0};
    double miss_other_1k = run_case("SCHED_OTHER", rates[0], seconds, late_us);
    run_case("SCHED_OTHER", rates[1], seconds, late_us);
    double miss_fifo_1k = -1.0;
    struct sched_param sp = {.sched_priority = 80};
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
        printf("SCHED_FIFO: not permitted here (%s): no FIFO rows\n", strerror(errno));
    } else {
        if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
            printf("mlockall: %s (FIFO rows without locked memory)\n", strerror(errno));
        miss_fifo_1k = run_case("SCHED_FIFO", rates[0], seconds, late_us);
        run_case("SCHED_FIFO", rates[1], seconds, late_us);
    }
    printf("summary: deadline misses at 1 kHz, SCHED_OTHER | %.4f %% | <= 0.1 %% | %s\n", miss_other_1k,
           miss_other_1k <= 0.1 ? "met" : "MISSED");
    if (miss_fifo_1k >= 0.0)
        printf("summary: deadline misses at 1 kHz, SCHED_FIFO | %.4f %% | <= 0.1 %% | %s\n", miss_fifo_1k,
               miss_fifo_1k <= 0.1 ? "met" : "MISSED");
    free(late_us);
    return 0;
}
