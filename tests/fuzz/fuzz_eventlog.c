/* The event-log reader our tools use (LCM's lcm_eventlog, as in pea_metrics) on
 * arbitrary file contents, including torn tails. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include <lcm/eventlog.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static char path[64];
    if (!path[0])
        snprintf(path, sizeof path, "/tmp/pea-fuzz-eventlog-%d.lcmlog", (int)getpid());
    FILE *f = fopen(path, "wb");
    if (!f)
        return 0;
    fwrite(data, 1, size, f);
    fclose(f);
    lcm_eventlog_t *log = lcm_eventlog_create(path, "r");
    if (log) {
        lcm_eventlog_event_t *ev;
        for (int i = 0; i < 1000 && (ev = lcm_eventlog_read_next_event(log)) != NULL; i++)
            lcm_eventlog_free_event(ev);
        lcm_eventlog_destroy(log);
    }
    return 0;
}
