/* log_file: the bytes on disk are read back with LCM's own reader
 * (lcm_eventlog_read_next_event); sizes follow LCM's documented framing,
 * 28 bytes + channel + data per event; disk full is injected through the I/O hook. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <lcm/eventlog.h>

#include "log_file.h"
#include "pea_test.h"

static char dir[64];

static int make_dir(void **state)
{
    (void)state;
    snprintf(dir, sizeof dir, "/tmp/test_log_file.XXXXXX");
    return mkdtemp(dir) ? 0 : -1;
}

static int64_t file_bytes(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 ? (int64_t)st.st_size : -1;
}

/* Reads a log with LCM's reader; checks event i carries channel "CH", timestamp
 * 1000 + i and 40 bytes of value i. Returns the count of events. */
static int read_back(const char *path)
{
    lcm_eventlog_t *log = lcm_eventlog_create(path, "r");
    assert_non_null(log);
    int n = 0;
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(log))) {
        assert_int_equal(ev->timestamp, 1000 + n);
        assert_int_equal(ev->channellen, 2);
        assert_memory_equal(ev->channel, "CH", 2);
        assert_int_equal(ev->datalen, 40);
        uint8_t want[40];
        memset(want, n & 0xff, sizeof want);
        assert_memory_equal(ev->data, want, sizeof want);
        lcm_eventlog_free_event(ev);
        n++;
    }
    lcm_eventlog_destroy(log);
    return n;
}

static int write_one(log_file_t *lf, int i)
{
    uint8_t data[40];
    memset(data, i & 0xff, sizeof data);
    return log_file_write(lf, 1000 + i, "CH", data, sizeof data);
}

enum { EVENT_BYTES = 28 + 2 + 40 };

static void events_read_back_with_lcm(void **state)
{
    (void)state;
    char pattern[128];
    snprintf(pattern, sizeof pattern, "%s/plain.lcmlog", dir);
    log_file_config_t cfg;
    log_file_config_default(&cfg);
    cfg.path_pattern = pattern;
    cfg.batch_bytes = 1000; /* several commits in 100 events */
    log_file_t *lf = log_file_create(&cfg, NULL, 0);
    assert_non_null(lf);
    assert_int_equal(log_file_write(lf, 0, "CH", "x", 1), LOG_FILE_E_CLOSED);
    assert_int_equal(log_file_open_next(lf, 0), LOG_FILE_OK);
    assert_string_equal(log_file_path(lf), pattern);
    for (int i = 0; i < 100; i++)
        assert_int_equal(write_one(lf, i), LOG_FILE_OK);
    /* Committed in whole batches of >= 1000 bytes: 15 events = 1050 bytes each. */
    assert_int_equal(log_file_bytes_committed(lf), 6 * 15 * EVENT_BYTES);
    assert_int_equal(log_file_events_pending(lf), 10);
    assert_int_equal(file_bytes(pattern), 6 * 15 * EVENT_BYTES);
    assert_int_equal(log_file_close(lf), LOG_FILE_OK);
    assert_int_equal(file_bytes(pattern), 100 * EVENT_BYTES);
    assert_int_equal(log_file_events_committed(lf), 100);
    assert_int_equal(log_file_payload_bytes_committed(lf), 100 * 40);
    assert_int_equal(read_back(pattern), 100);
    log_file_destroy(lf);
}

/* A file system that takes budget bytes, then writes part of a call and fails. */
typedef struct {
    int64_t budget;
    int64_t taken;
    int syncs;
} disk_t;

static ssize_t small_disk_pwrite(int fd, const void *buf, size_t bytes, off_t offset, void *user)
{
    disk_t *d = user;
    if (d->taken >= d->budget) {
        errno = ENOSPC;
        return -1;
    }
    size_t n = bytes;
    if ((int64_t)n > d->budget - d->taken)
        n = (size_t)(d->budget - d->taken);
    ssize_t w = pwrite(fd, buf, n, offset);
    if (w > 0)
        d->taken += w;
    return w;
}

static int counting_fdatasync(int fd, void *user)
{
    ((disk_t *)user)->syncs++;
    return fdatasync(fd);
}

/* Budget 5000 bytes, batches of 1050 (15 events): 4 batches (4200 bytes) go in,
 * the 5th is written 800 bytes deep, then ENOSPC: the file is cut back to 4200
 * bytes, 60 whole events, and the batch is kept. With 1550 bytes more room the
 * retry writes it (75 events); the next batch fails 500 bytes deep, and close
 * discards it: 15 events lost, the file still 75 whole events. */
static void disk_full_leaves_whole_events(void **state)
{
    (void)state;
    char pattern[128];
    snprintf(pattern, sizeof pattern, "%s/full.lcmlog", dir);
    disk_t disk = {.budget = 5000};
    log_file_config_t cfg;
    log_file_config_default(&cfg);
    cfg.path_pattern = pattern;
    cfg.batch_bytes = 1000;
    cfg.io = (log_file_io_t){.pwrite = small_disk_pwrite, .fdatasync = counting_fdatasync, .user = &disk};
    log_file_t *lf = log_file_create(&cfg, NULL, 0);
    assert_int_equal(log_file_open_next(lf, 0), LOG_FILE_OK);
    int rc = LOG_FILE_OK, i = 0;
    while (rc == LOG_FILE_OK && i < 1000)
        rc = write_one(lf, i++);
    assert_int_equal(rc, LOG_FILE_E_FULL);
    assert_int_equal(log_file_errno(lf), ENOSPC);
    assert_int_equal(i, 75); /* the 75th write commits the 5th batch */
    assert_int_equal(file_bytes(pattern), 4 * 15 * EVENT_BYTES);
    assert_int_equal(log_file_events_committed(lf), 60);
    assert_int_equal(log_file_events_pending(lf), 15);
    assert_int_equal(log_file_events_lost(lf), 0);
    disk.budget = disk.taken + 15 * EVENT_BYTES + 500;
    assert_int_equal(log_file_commit(lf), LOG_FILE_OK);
    assert_int_equal(file_bytes(pattern), 75 * EVENT_BYTES);
    rc = LOG_FILE_OK;
    while (rc == LOG_FILE_OK && i < 1000)
        rc = write_one(lf, i++);
    assert_int_equal(rc, LOG_FILE_E_FULL);
    assert_int_equal(i, 90);
    assert_int_equal(file_bytes(pattern), 75 * EVENT_BYTES);
    assert_int_equal(log_file_close(lf), LOG_FILE_E_FULL);
    assert_int_equal(log_file_events_lost(lf), 15);
    assert_int_equal(log_file_events_committed(lf), 75);
    assert_int_equal(disk.syncs, 0); /* never reached: every commit before it failed */
    assert_int_equal(read_back(pattern), 75);
    log_file_destroy(lf);
}

static void parts_are_named_rotated_and_deleted(void **state)
{
    (void)state;
    char pattern[128], expect0[160], expect1[160];
    snprintf(pattern, sizeof pattern, "%s/run-%%Y.lcmlog", dir);
    const int64_t t_s = 1767225600; /* 2026-01-01T00:00:00Z: the year is 2025 or 2026 locally */
    time_t t = (time_t)t_s;
    struct tm tm;
    localtime_r(&t, &tm);
    snprintf(expect0, sizeof expect0, "%s/run-%d.lcmlog", dir, tm.tm_year + 1900);
    snprintf(expect1, sizeof expect1, "%s/run-%d_001.lcmlog", dir, tm.tm_year + 1900);
    log_file_config_t cfg;
    log_file_config_default(&cfg);
    cfg.path_pattern = pattern;
    cfg.max_file_bytes = 10 * EVENT_BYTES;
    log_file_t *lf = log_file_create(&cfg, NULL, 0);
    assert_int_equal(log_file_delete_oldest(lf), LOG_FILE_E_ARG);
    assert_int_equal(log_file_open_next(lf, t_s), LOG_FILE_OK);
    assert_string_equal(log_file_path(lf), expect0);
    assert_int_equal(log_file_open_next(lf, t_s), LOG_FILE_E_ARG); /* still open */
    for (int i = 0; i < 9; i++)
        write_one(lf, i);
    assert_false(log_file_wants_rotation(lf));
    write_one(lf, 9);
    assert_true(log_file_wants_rotation(lf));
    assert_int_equal(log_file_delete_oldest(lf), LOG_FILE_E_ARG); /* only the open one */
    assert_int_equal(log_file_close(lf), LOG_FILE_OK);
    assert_int_equal(log_file_open_next(lf, t_s), LOG_FILE_OK);
    assert_string_equal(log_file_path(lf), expect1);
    assert_int_equal(log_file_part(lf), 1);
    assert_int_equal(file_bytes(expect0), 10 * EVENT_BYTES);
    assert_int_equal(log_file_parts_deleted(lf), 0);
    assert_int_equal(log_file_delete_oldest(lf), LOG_FILE_OK);
    assert_int_equal(file_bytes(expect0), -1);
    /* Its 10 events were in the log: counted as deleted, i.e. lost. */
    assert_int_equal(log_file_parts_deleted(lf), 1);
    assert_int_equal(log_file_events_deleted(lf), 10);
    assert_int_equal(log_file_close(lf), LOG_FILE_OK);
    assert_int_equal(file_bytes(expect1), 0);
    log_file_destroy(lf);
    cfg.path_pattern = "";
    char why[200];
    assert_null(log_file_create(&cfg, why, sizeof why));
    assert_string_equal(why, "log_file: bad output name '': 1 to 4079 characters");
    log_file_destroy(NULL);
}

static int remove_dir(void **state)
{
    (void)state;
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    return system(cmd) == 0 ? 0 : -1;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(events_read_back_with_lcm),
        cmocka_unit_test(disk_full_leaves_whole_events),
        cmocka_unit_test(parts_are_named_rotated_and_deleted),
    };
    return cmocka_run_group_tests(tests, make_dir, remove_dir);
}
