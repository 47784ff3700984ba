/* What the benchmarks share: distribution figures (sort once, read percentiles) and
 * pinning to a core. */
#ifndef PEA_BENCH_STATS_H
#define PEA_BENCH_STATS_H

#include <sched.h>
#include <stdlib.h>
#include <unistd.h>

static int bench_compare_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Sorts v in place; percentile p in [0, 100] by nearest rank. */
static inline void bench_sort(double *v, size_t n) { qsort(v, n, sizeof *v, bench_compare_double); }
static inline double bench_percentile(const double *sorted, size_t n, double p)
{
    size_t i = (size_t)(p / 100.0 * (double)(n - 1) + 0.5);
    return sorted[i < n ? i : n - 1];
}

/* Pins the calling thread to cpu when the machine has more than one. */
static inline void bench_pin_to(int cpu)
{
    if (sysconf(_SC_NPROCESSORS_ONLN) < 2)
        return;
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET((size_t)cpu, &set);
    sched_setaffinity(0, sizeof set, &set);
}

#endif
