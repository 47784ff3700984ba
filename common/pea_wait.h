/* pea_wait: pacing a periodic loop on absolute CLOCK_MONOTONIC deadlines.
 *
 * pea_wait_until sleeps with clock_nanosleep(TIMER_ABSTIME) to spin_ns before the
 * deadline, then spins on clock_gettime until it: the kernel's wake-up latency
 * (timer slack, the scheduler's wake-up path) is paid before the deadline instead of
 * after it, for at most spin_ns of CPU per period. spin_ns = 0 is the plain sleep.
 * Blocks by design (it is the loop's pacing, not a step); never allocates; retries
 * EINTR. bench_rt_jitter measures both in the same run. */
#ifndef PEA_WAIT_H
#define PEA_WAIT_H

#include <stdint.h>
#include <time.h>

/* Returns how late the caller resumed, in ns (0 or more). */
int64_t pea_wait_until(const struct timespec *deadline, int64_t spin_ns);

/* t += ns (ns may be negative), normalised. */
void pea_timespec_add_ns(struct timespec *t, int64_t ns);
int64_t pea_timespec_ns(const struct timespec *t);

#endif
