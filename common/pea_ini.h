/* pea_ini: INI files read through a table of keys, so each module lists its keys
 * once: section, key, type, range, and where the value goes in the module's config.
 *
 * Syntax: [section] lines, key = value lines, comments from ';' or '#' at the
 * start of a line or after whitespace; lines of any length. A file may hold the
 * sections of several nodes (one experiment file for all): sections of other nodes
 * are skipped, but a typo must not silently keep a default, so these are errors,
 * each with file:line: a section that is neither the table's nor one of the
 * project's (pea_ini_project_sections), an unknown key in a section of the table,
 * a key set twice in one file (in any section), a NUL byte, a number outside the
 * key's range. */
#ifndef PEA_INI_H
#define PEA_INI_H

#include <math.h>
#include <stddef.h>

typedef enum { PEA_INI_DOUBLE, PEA_INI_INT, PEA_INI_BOOL, PEA_INI_UINT64, PEA_INI_STRING,
               PEA_INI_CHOICE, PEA_INI_DOUBLE_LIST } pea_ini_type_t;

typedef struct {
    const char *section;
    const char *key;
    pea_ini_type_t type;
    size_t offset;            /* offsetof(config struct, field) */
    size_t size;              /* STRING: capacity of the char array; DOUBLE_LIST: of the double array */
    const char *const *choices; /* CHOICE: NULL-terminated names; the field is an int index */
    size_t count_offset;      /* DOUBLE_LIST: offsetof the int that receives the number of values */
    double min, max;          /* DOUBLE, DOUBLE_LIST, INT: every value in [min, max], in the unit
                                 the key's name ends with */
} pea_ini_key_t;

#define PEA_INI_KEY(sec, name, type, cfg_type, field) \
    {sec, name, type, offsetof(cfg_type, field), sizeof(((cfg_type *)0)->field), NULL, 0, -HUGE_VAL, HUGE_VAL}
/* A number whose physical range is known (a period, a duration, a rate): values outside
 * [lo, hi] are refused with the range in the message. */
#define PEA_INI_RANGE_KEY(sec, name, type, cfg_type, field, lo, hi) \
    {sec, name, type, offsetof(cfg_type, field), sizeof(((cfg_type *)0)->field), NULL, 0, lo, hi}
#define PEA_INI_CHOICE_KEY(sec, name, cfg_type, field, names) \
    {sec, name, PEA_INI_CHOICE, offsetof(cfg_type, field), sizeof(int), names, 0, -HUGE_VAL, HUGE_VAL}
/* "key = 1.5, 2, 3e-6": a double array field and an int field for its length. */
#define PEA_INI_LIST_KEY(sec, name, cfg_type, array_field, count_field)                    \
    {sec, name, PEA_INI_DOUBLE_LIST, offsetof(cfg_type, array_field),                       \
     sizeof(((cfg_type *)0)->array_field), NULL, offsetof(cfg_type, count_field), -HUGE_VAL, HUGE_VAL}
#define PEA_INI_RANGE_LIST_KEY(sec, name, cfg_type, array_field, count_field, lo, hi)      \
    {sec, name, PEA_INI_DOUBLE_LIST, offsetof(cfg_type, array_field),                       \
     sizeof(((cfg_type *)0)->array_field), NULL, offsetof(cfg_type, count_field), lo, hi}

/* Physical ranges of the numbers every node checks, in its INI keys and its options
 * alike: wider than any rig here, narrow enough that a typo (1e-300, 1e300) is caught
 * instead of spinning a core or ending a run after 0 samples. */
#define PEA_SAMPLE_PERIOD_MIN_S 1e-6 /* 1 MHz: beyond any loop over a network */
#define PEA_SAMPLE_PERIOD_MAX_S 1.0
#define PEA_DURATION_MAX_S 1e6       /* 11.6 days */
#define PEA_TIMEOUT_MIN_S 1e-6
#define PEA_TIMEOUT_MAX_S 3600.0
#define PEA_STATUS_PERIOD_MIN_S 1e-3 /* status messages at most 1 kHz */
#define PEA_STATUS_PERIOD_MAX_S 3600.0
#define PEA_RATE_MIN_HZ (1.0 / PEA_TIMEOUT_MAX_S)
#define PEA_RATE_MAX_HZ (1.0 / PEA_SAMPLE_PERIOD_MIN_S)

/* Every section some node or tool of the project reads, NULL-terminated: a file given
 * to all nodes may hold any of them, and no other. */
extern const char *const pea_ini_project_sections[];

/* Loads path into base. 0 ok; -1 with a message "file:line: why" in why. */
int pea_ini_load(const char *path, const pea_ini_key_t *keys, size_t n_keys, void *base,
                 char *why, size_t why_bytes);
/* The same from a NUL-terminated string; name stands for the file in messages. */
int pea_ini_load_string(const char *text, const char *name, const pea_ini_key_t *keys, size_t n_keys,
                        void *base, char *why, size_t why_bytes);
/* Sets [section] key from text (a command-line option) with the checks a file gets.
 * 0 ok; -1 with "[section] key: why" in why (also when the table has no such key). */
int pea_ini_set(const pea_ini_key_t *keys, size_t n_keys, const char *section, const char *key,
                const char *value, void *base, char *why, size_t why_bytes);
/* The unit a key's name ends with, for people: "V/(m s)" from "ki_V_per_m_s", "1/V"
 * from "beta_per_V"; "" when it ends with none. */
void pea_ini_unit(const char *key, char *out, size_t out_bytes);
/* The line of path that sets [section] key: >0, or 0 when none does (or path is unreadable). */
int pea_ini_line_of(const char *path, const char *section, const char *key);
/* A path key that ini_path set (field differs from before, its value before the load),
 * relative and non-empty, is taken from ini_path's folder: field becomes that folder +
 * "/" + field. 0 ok (or nothing to do); -1 when the result does not fit in size bytes
 * (field unchanged). */
int pea_ini_resolve_path(char *field, size_t size, const char *before, const char *ini_path);

#endif
