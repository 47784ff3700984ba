/* pea_wait: how a loop waits: pacing a periodic loop on absolute CLOCK_MONOTONIC
 * deadlines, and waiting for file descriptors with an optional busy poll.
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
/* us (>= 0) as a relative timespec. */
struct timespec pea_timespec_of_us(int64_t us);

/* The busy poll: calls attempt(ctx) again and again, without sleeping, until it returns
 * non-zero (returned at once, errno as attempt left it) or spin_us of CLOCK_MONOTONIC
 * passed (it is called at least once); then 0, and *spun_us says how long it spun.
 * Every wait with a busy poll spins here. */
int pea_spin(int (*attempt)(void *ctx), void *ctx, int64_t spin_us, int64_t *spun_us);

/* ppoll(fds, n, timeout_us) after a busy poll: first zero-timeout polls for up to
 * spin_us (not past timeout_us), then a sleeping ppoll for the rest. Returns as ppoll
 * does, EINTR as 0 (a timeout: callers loop to their deadline). */
struct pollfd;
int pea_poll(struct pollfd *fds, int n, int64_t timeout_us, int64_t spin_us);

#endif
