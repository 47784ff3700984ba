#include "dbc_map.h"

#include <errno.h>
#include <math.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

extern char **environ;

static const char *const kind_name[CAN_MSG_COUNT] = {
    [CAN_MSG_SETPOINT] = "setpoint", [CAN_MSG_SAMPLE] = "sample", [CAN_MSG_AMP_STATUS] = "amplifier_status",
    [CAN_MSG_AMP_HEARTBEAT] = "amplifier_heartbeat", [CAN_MSG_SENSOR_HEARTBEAT] = "sensor_heartbeat"};

static int kind_of(const char *name)
{
    for (int k = 1; k < CAN_MSG_COUNT; k++)
        if (strcmp(name, kind_name[k]) == 0)
            return k;
    return -1;
}

static const char *rest_of(const char *line, int at)
{
    while (line[at] == ' ')
        at++;
    return line + at;
}

int dbc_map_parse(const char *text, can_protocol_config_t *cfg, double cycle_ms[CAN_MSG_COUNT], char *why,
                  size_t why_bytes)
{
    for (int k = 1; k < CAN_MSG_COUNT; k++) {
        memset(&cfg->msg[k], 0, sizeof cfg->msg[k]);
        cycle_ms[k] = 0.0;
    }
    cfg->mapped = true;
    int line_no = 0;
    for (const char *line = text; *line; line = strchr(line, '\n') ? strchr(line, '\n') + 1 : line + strlen(line)) {
        line_no++;
        char buf[1024];
        const size_t n = strcspn(line, "\n");
        if (n >= sizeof buf)
            return snprintf(why, why_bytes, "dbc_map: line %d too long", line_no), -1;
        memcpy(buf, line, n);
        buf[n] = '\0';
        char kind[32], name[CAN_NAME_MAX], mux_name[CAN_NAME_MAX];
        unsigned id, ext, fd, len, mux_start, mux_len, mux_be, slot, start, length, be, sgn;
        unsigned long long mux_value;
        double cycle, scale, offset, lo, hi;
        int at = 0;
        if (sscanf(buf, "message %31s %u %u %u %u %lf %63s %u %u %u %llu %63s %n", kind, &id, &ext, &fd, &len, &cycle,
                   name, &mux_start, &mux_len, &mux_be, &mux_value, mux_name, &at) == 12 && at > 0) {
            const int k = kind_of(kind);
            if (k < 0 || len > CANFD_MAX_DLEN)
                return snprintf(why, why_bytes, "dbc_map: line %d: bad message '%s'", line_no, buf), -1;
            can_message_t *m = &cfg->msg[k];
            m->present = true;
            m->id = id;
            m->extended = ext != 0;
            m->fd = fd != 0;
            m->len = (uint8_t)len;
            snprintf(m->name, sizeof m->name, "%s", name);
            snprintf(m->where, sizeof m->where, "%s", rest_of(buf, at));
            cycle_ms[k] = cycle;
            if (mux_len > 0) {
                m->mux = (can_signal_t){.start = (uint16_t)mux_start, .length = (uint8_t)mux_len,
                                        .big_endian = mux_be != 0, .scale = 1.0, .min = NAN, .max = NAN};
                snprintf(m->mux.name, sizeof m->mux.name, "%.31s.%.31s", name, mux_name);
                snprintf(m->mux.where, sizeof m->mux.where, "%s", rest_of(buf, at));
                m->mux_value = mux_value;
            }
        } else if (sscanf(buf, "field %31s %u %u %u %u %u %lf %lf %lf %lf %63s %n", kind, &slot, &start, &length, &be,
                          &sgn, &scale, &offset, &lo, &hi, name, &at) == 11 && at > 0) {
            const int k = kind_of(kind);
            if (k < 0 || slot >= CAN_FIELDS || length < 1 || length > 64 || start > 8 * CANFD_MAX_DLEN ||
                !isfinite(scale) || !(fabs(scale) > 0.0) || !isfinite(offset))
                return snprintf(why, why_bytes, "dbc_map: line %d: bad field '%s'", line_no, buf), -1;
            can_signal_t *s = &cfg->msg[k].field[slot];
            *s = (can_signal_t){.start = (uint16_t)start, .length = (uint8_t)length, .big_endian = be != 0,
                                .is_signed = sgn != 0, .scale = scale, .offset = offset, .min = lo, .max = hi};
            snprintf(s->name, sizeof s->name, "%s", name);
            snprintf(s->where, sizeof s->where, "%s", rest_of(buf, at));
        } else if (buf[0] != '\0' && buf[0] != '#') {   /* '#': a resolver's comment */
            return snprintf(why, why_bytes, "dbc_map: line %d not understood: '%s'", line_no, buf), -1;
        }
    }
    return 0;
}

int dbc_map_load(const char *path, can_protocol_config_t *cfg, double cycle_ms[CAN_MSG_COUNT], char *why,
                 size_t why_bytes)
{
    enum { TABLE_MAX = 64 * 1024 };
    int rc = -1;
    char *text = malloc(TABLE_MAX);
    FILE *f = fopen(path, "r");
    if (!text || !f) {
        snprintf(why, why_bytes, "--dbc-table %s: %s", path, strerror(errno));
        goto done;
    }
    const size_t n = fread(text, 1, TABLE_MAX - 1, f);
    text[n] = '\0';
    rc = dbc_map_parse(text, cfg, cycle_ms, why, why_bytes);
done:
    if (f)
        fclose(f);
    free(text);
    return rc;
}

static const char *python(void)
{
    const char *p = getenv("PEA_PYTHON");
    return p && p[0] ? p : PEA_DBC_MAP_PYTHON;
}

int dbc_map_run(const char *const *script_argv, can_protocol_config_t *cfg, double cycle_ms[CAN_MSG_COUNT],
                char *comments, size_t comments_bytes, char *why, size_t why_bytes)
{
    enum { MAX_ARGS = 48, OUT_MAX = 64 * 1024 };
    int rc = -1, pipe_fd[2] = {-1, -1};
    char *out = NULL;
    posix_spawn_file_actions_t actions;
    bool have_actions = false;
    const char *argv[MAX_ARGS];
    int argc = 0;
    argv[argc++] = python();
    for (int i = 0; script_argv[i]; i++) {
        if (argc >= MAX_ARGS - 1)
            return snprintf(why, why_bytes, "%s: too many arguments", script_argv[0]), -1;
        argv[argc++] = script_argv[i];
    }
    argv[argc] = NULL;
    out = malloc(OUT_MAX);
    if (!out || pipe(pipe_fd) != 0 || posix_spawn_file_actions_init(&actions) != 0) {
        snprintf(why, why_bytes, "cannot start %s: %s", script_argv[0], strerror(errno));
        goto fail;
    }
    have_actions = true;
    /* The child's stdout and stderr: its table, or its refusal. */
    posix_spawn_file_actions_adddup2(&actions, pipe_fd[1], STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&actions, pipe_fd[1], STDERR_FILENO);
    posix_spawn_file_actions_addclose(&actions, pipe_fd[0]);
    pid_t pid;
    const int e = posix_spawnp(&pid, argv[0], &actions, NULL, (char *const *)argv, environ);
    if (e != 0) {
        snprintf(why, why_bytes, "cannot run %s %s: %s (set PEA_PYTHON to the project's Python, "
                 "tools/setup.sh)", argv[0], argv[1], strerror(e));
        goto fail;
    }
    close(pipe_fd[1]);
    pipe_fd[1] = -1;
    size_t used = 0;
    ssize_t got;
    while ((got = read(pipe_fd[0], out + used, OUT_MAX - 1 - used)) > 0 || (got < 0 && errno == EINTR))
        used += got > 0 ? (size_t)got : 0;
    out[used] = '\0';
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
        /* The refusal is its last line (anything the interpreter printed before it
         * comes first). */
        while (used > 0 && out[used - 1] == '\n')
            out[--used] = '\0';
        const char *last = strrchr(out, '\n');
        last = last ? last + 1 : out;
        snprintf(why, why_bytes, "%s", last[0] ? last : "the resolver failed");
        goto fail;
    }
    if (comments && comments_bytes > 0) {
        size_t at = 0;
        comments[0] = '\0';
        for (const char *line = out; *line;) {
            const size_t len = strcspn(line, "\n");
            if (len >= 2 && line[0] == '#' && at < comments_bytes) {   /* "# text" */
                const int n = snprintf(comments + at, comments_bytes - at, "%s%.*s", at ? "; " : "",
                                       (int)(len - 2), line + 2);
                at += n > 0 ? (size_t)n : 0;
            }
            line += len + (line[len] ? 1 : 0);
        }
    }
    rc = dbc_map_parse(out, cfg, cycle_ms, why, why_bytes);
fail:
    if (have_actions)
        posix_spawn_file_actions_destroy(&actions);
    if (pipe_fd[0] >= 0)
        close(pipe_fd[0]);
    if (pipe_fd[1] >= 0)
        close(pipe_fd[1]);
    free(out);
    return rc;
}

int dbc_map_resolve(const char *const *configs, int n_configs, can_protocol_config_t *cfg,
                    double cycle_ms[CAN_MSG_COUNT], char *why, size_t why_bytes)
{
    if (n_configs > 16)
        return snprintf(why, why_bytes, "[dbc] at most 16 --config files"), -1;
    const char *argv[2 + 2 * 16];
    int argc = 0;
    argv[argc++] = PEA_DBC_MAP_SCRIPT;
    for (int i = 0; i < n_configs; i++) {
        argv[argc++] = "--config";
        argv[argc++] = configs[i];
    }
    argv[argc] = NULL;
    return dbc_map_run(argv, cfg, cycle_ms, NULL, 0, why, why_bytes);
}
