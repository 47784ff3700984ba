/* Distribution figures shared by the benchmarks: sort once, read percentiles. */
#ifndef PEA_BENCH_STATS_H
#define PEA_BENCH_STATS_H

#include <stdlib.h>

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

#endif
