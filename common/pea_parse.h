/* Strict number parsing: the whole string, finite. 0 ok, -1 bad. */
#ifndef PEA_PARSE_H
#define PEA_PARSE_H

#include <stdint.h>

int pea_parse_double(const char *s, double *out);
int pea_parse_int64(const char *s, int64_t *out);

#endif
