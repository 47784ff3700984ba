/* Publishes PEA_SENSOR-sized messages (an encoded pea_sensor_t, 56 bytes) at a
 * fixed rate for bench/logger_rate.py: seq 0..count-1, paced in 1 ms slices by
 * clock_nanosleep(TIMER_ABSTIME). Prints the achieved rate on stdout. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <lcm/lcm.h>
#include <pea/pea_sensor_t.h>

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: bench_logger_publisher URL CHANNEL RATE_HZ COUNT\n");
        return 2;
    }
    const char *url = argv[1], *channel = argv[2];
    double rate_hz = atof(argv[3]);
    long count = atol(argv[4]);
    if (!(rate_hz > 0) || count < 1)
        return 2;
    lcm_t *lcm = lcm_create(url);
    if (!lcm)
        return 3;
    uint8_t buf[256];
    pea_sensor_t m = {.source_id = 5};
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    const double slice_s = 1e-3;
    double t0 = now_s(), owed = 0.0;
    long sent = 0;
    while (sent < count) {
        owed += rate_hz * slice_s;
        for (; owed >= 1.0 && sent < count; owed -= 1.0, sent++) {
            m.seq = sent;
            m.sample_index = sent;
            m.utime = (int64_t)(now_s() * 1e6);
            int n = pea_sensor_t_encode(buf, 0, sizeof buf, &m);
            if (n < 0 || lcm_publish(lcm, channel, buf, (unsigned)n) != 0) {
                fprintf(stderr, "publish failed at %ld\n", sent);
                lcm_destroy(lcm);
                return 3;
            }
        }
        next.tv_nsec += 1000000;
        if (next.tv_nsec >= 1000000000) {
            next.tv_nsec -= 1000000000;
            next.tv_sec++;
        }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
    }
    double elapsed_s = now_s() - t0;
    printf("%ld %.0f\n", sent, (double)sent / elapsed_s);
    lcm_destroy(lcm);
    return 0;
}
