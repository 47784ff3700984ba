#include "pea_wait.h"

#include <errno.h>

int64_t pea_timespec_ns(const struct timespec *t) { return (int64_t)t->tv_sec * 1000000000 + t->tv_nsec; }

void pea_timespec_add_ns(struct timespec *t, int64_t ns)
{
    int64_t total = (int64_t)t->tv_nsec + ns;
    t->tv_sec += (time_t)(total / 1000000000);
    total %= 1000000000;
    if (total < 0) {
        total += 1000000000;
        t->tv_sec--;
    }
    t->tv_nsec = (long)total;
}

int64_t pea_wait_until(const struct timespec *deadline, int64_t spin_ns)
{
    const int64_t deadline_ns = pea_timespec_ns(deadline);
    struct timespec wake = *deadline;
    if (spin_ns > 0)
        pea_timespec_add_ns(&wake, -spin_ns);
    int rc;
    while ((rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake, NULL)) == EINTR)
        ;
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    while (pea_timespec_ns(&now) < deadline_ns)
        clock_gettime(CLOCK_MONOTONIC, &now);
    (void)rc; /* EINVAL is impossible for a normalised timespec on CLOCK_MONOTONIC */
    return pea_timespec_ns(&now) - deadline_ns;
}
