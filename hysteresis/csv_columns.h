/* Reads named numeric columns from a CSV file (for pea_identify).
 *
 * Format: lines starting with '#' and blank lines are skipped; the first other line
 * is the header, comma-separated column names (spaces around names ignored); every
 * following line is a row with as many comma-separated fields as the header. Only
 * the requested columns are parsed, each must be a finite number (strtod syntax).
 *
 * Allocates columns[i] (n_rows values each, release with free()). On error nothing is
 * left allocated. Returns 0, or -1 with "path:line: why" in why. */
#ifndef PEA_CSV_COLUMNS_H
#define PEA_CSV_COLUMNS_H

#include <stddef.h>

int csv_read_columns(const char *path, int n_names, const char *const *names, double **columns,
                     size_t *n_rows, char *why, size_t why_bytes);

#endif
