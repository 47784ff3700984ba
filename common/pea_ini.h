/* pea_ini: INI files read through a table of keys, so each module lists its keys
 * once: section, key, type, and where the value goes in the module's config.
 *
 * Syntax: [section] lines, key = value lines, comments from ';' or '#' at the
 * start of a line or after whitespace; lines of any length. A file may hold the
 * sections of several nodes (one experiment file for all): sections a table does
 * not mention are skipped, but an unknown key inside a known section is an error
 * (a typo must not silently keep a default). A key may repeat: the last one wins. */
#ifndef PEA_INI_H
#define PEA_INI_H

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
} pea_ini_key_t;

#define PEA_INI_KEY(sec, name, type, cfg_type, field) \
    {sec, name, type, offsetof(cfg_type, field), sizeof(((cfg_type *)0)->field), NULL, 0}
#define PEA_INI_CHOICE_KEY(sec, name, cfg_type, field, names) \
    {sec, name, PEA_INI_CHOICE, offsetof(cfg_type, field), sizeof(int), names, 0}
/* "key = 1.5, 2, 3e-6": a double array field and an int field for its length. */
#define PEA_INI_LIST_KEY(sec, name, cfg_type, array_field, count_field)                    \
    {sec, name, PEA_INI_DOUBLE_LIST, offsetof(cfg_type, array_field),                       \
     sizeof(((cfg_type *)0)->array_field), NULL, offsetof(cfg_type, count_field)}

/* Loads path into base. 0 ok; -1 with a message "file:line: why" in why. */
int pea_ini_load(const char *path, const pea_ini_key_t *keys, size_t n_keys, void *base,
                 char *why, size_t why_bytes);
/* The same from a NUL-terminated string; name stands for the file in messages. */
int pea_ini_load_string(const char *text, const char *name, const pea_ini_key_t *keys, size_t n_keys,
                        void *base, char *why, size_t why_bytes);

#endif
