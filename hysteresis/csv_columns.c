#include "csv_columns.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pea_parse.h"

#define CSV_MAX_FIELDS 256

/* Splits line in place at commas, trimming spaces; returns the field count or -1 if
 * there are more than CSV_MAX_FIELDS. */
static int split_fields(char *line, char **field)
{
    int n = 0;
    line[strcspn(line, "\r\n")] = '\0';
    for (char *p = line;; ++n) {
        if (n == CSV_MAX_FIELDS)
            return -1;
        char *end = strchr(p, ',');
        if (end)
            *end = '\0';
        while (isspace((unsigned char)*p))
            ++p;
        char *tail = p + strlen(p);
        while (tail > p && isspace((unsigned char)tail[-1]))
            *--tail = '\0';
        field[n] = p;
        if (!end)
            return n + 1;
        p = end + 1;
    }
}

static int skip_line(const char *line)
{
    while (isspace((unsigned char)*line))
        ++line;
    return *line == '\0' || *line == '#';
}

int csv_read_columns(const char *path, int n_names, const char *const *names, double **columns,
                     size_t *n_rows, char *why, size_t why_bytes)
{
    FILE *f = fopen(path, "r");
    char *line = NULL;
    size_t line_bytes = 0, rows = 0, capacity = 0, line_no = 0;
    int index[CSV_MAX_FIELDS], n_header = 0, rc = -1;
    char *field[CSV_MAX_FIELDS];
    for (int c = 0; c < n_names; ++c)
        columns[c] = NULL;
    if (!f) {
        snprintf(why, why_bytes, "%s: %s", path, strerror(errno));
        return -1;
    }
    while (getline(&line, &line_bytes, f) >= 0) {
        ++line_no;
        if (skip_line(line))
            continue;
        int n = split_fields(line, field);
        if (n < 0) {
            snprintf(why, why_bytes, "%s:%zu: more than %d columns", path, line_no, CSV_MAX_FIELDS);
            goto done;
        }
        if (n_header == 0) { /* the header: find each requested column */
            n_header = n;
            for (int c = 0; c < n_names; ++c) {
                index[c] = -1;
                for (int i = 0; i < n; ++i)
                    if (strcmp(field[i], names[c]) == 0)
                        index[c] = i;
                if (index[c] < 0) {
                    snprintf(why, why_bytes, "%s:%zu: no column named '%s' in the header", path, line_no,
                             names[c]);
                    goto done;
                }
            }
            continue;
        }
        if (n != n_header) {
            snprintf(why, why_bytes, "%s:%zu: %d fields, the header has %d (truncated row?)", path, line_no,
                     n, n_header);
            goto done;
        }
        if (rows == capacity) {
            capacity = capacity ? 2 * capacity : 1024;
            for (int c = 0; c < n_names; ++c) {
                double *grown = realloc(columns[c], capacity * sizeof *grown);
                if (!grown) {
                    snprintf(why, why_bytes, "%s: out of memory", path);
                    goto done;
                }
                columns[c] = grown;
            }
        }
        for (int c = 0; c < n_names; ++c)
            if (pea_parse_double(field[index[c]], &columns[c][rows]) != 0) {
                snprintf(why, why_bytes, "%s:%zu: column '%s': '%s' is not a finite number", path, line_no,
                         names[c], field[index[c]]);
                goto done;
            }
        ++rows;
    }
    if (ferror(f)) {
        snprintf(why, why_bytes, "%s: read error: %s", path, strerror(errno));
        goto done;
    }
    if (n_header == 0) {
        snprintf(why, why_bytes, "%s: empty file (no header line)", path);
        goto done;
    }
    *n_rows = rows;
    rc = 0;
done:
    if (rc != 0)
        for (int c = 0; c < n_names; ++c) {
            free(columns[c]);
            columns[c] = NULL;
        }
    free(line);
    fclose(f);
    return rc;
}
