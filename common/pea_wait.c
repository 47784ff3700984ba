#include "pea_wait.h"

#include <errno.h>
#include <poll.h>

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

struct timespec pea_timespec_of_us(int64_t us)
{
    return (struct timespec){.tv_sec = (time_t)(us / 1000000), .tv_nsec = (long)(us % 1000000) * 1000};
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

static int64_t monotonic_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

int pea_spin(int (*attempt)(void *ctx), void *ctx, int64_t spin_us, int64_t *spun_us)
{
    const int64_t start_us = monotonic_us();
    int64_t now_us = start_us;
    do {
        const int rc = attempt(ctx);
        if (rc != 0)
            return rc;
        now_us = monotonic_us();
    } while (now_us - start_us < spin_us);
    *spun_us = now_us - start_us;
    return 0;
}

typedef struct {
    struct pollfd *fds;
    nfds_t n;
} poll_set_t;

static int poll_now(void *ctx)
{
    const poll_set_t *set = ctx;
    static const struct timespec zero = {0, 0};
    return ppoll(set->fds, set->n, &zero, NULL);
}

int pea_poll(struct pollfd *fds, int n, int64_t timeout_us, int64_t spin_us)
{
    if (timeout_us < 0)
        timeout_us = 0;
    int ready;
    if (spin_us > 0 && timeout_us > 0) {
        poll_set_t set = {fds, (nfds_t)n};
        int64_t spun_us = 0;
        ready = pea_spin(poll_now, &set, timeout_us < spin_us ? timeout_us : spin_us, &spun_us);
        if (ready != 0)
            return ready < 0 && errno == EINTR ? 0 : ready;
        timeout_us -= spun_us;
        if (timeout_us <= 0)
            return 0;
    }
    const struct timespec wait = pea_timespec_of_us(timeout_us);
    ready = ppoll(fds, (nfds_t)n, &wait, NULL);
    return ready < 0 && errno == EINTR ? 0 : ready;
}
