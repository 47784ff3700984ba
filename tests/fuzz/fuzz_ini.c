/* The configuration parser (pea_ini and its key tables) on arbitrary text,
 * with a key of every value type. */
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "pea_ini.h"

typedef struct {
    double d;
    int i;
    bool b;
    uint64_t u;
    char s[16];
    int choice;
    double list[4];
    int n_list;
} all_types_t;

static const char *const choices[] = {"none", "bouc-wen", "mpi", NULL};
static const pea_ini_key_t keys[] = {
    PEA_INI_KEY("a", "d", PEA_INI_DOUBLE, all_types_t, d),
    PEA_INI_KEY("a", "i", PEA_INI_INT, all_types_t, i),
    PEA_INI_KEY("a", "b", PEA_INI_BOOL, all_types_t, b),
    PEA_INI_KEY("b", "u", PEA_INI_UINT64, all_types_t, u),
    PEA_INI_KEY("b", "s", PEA_INI_STRING, all_types_t, s),
    PEA_INI_CHOICE_KEY("b", "c", all_types_t, choice, choices),
    PEA_INI_LIST_KEY("b", "l", all_types_t, list, n_list),
};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = malloc(size + 1);
    if (!text)
        return 0;
    memcpy(text, data, size);
    text[size] = '\0';
    all_types_t cfg = {0};
    char why[512];
    pea_ini_load_string(text, "fuzz.ini", keys, sizeof keys / sizeof keys[0], &cfg, why, sizeof why);
    free(text);
    return 0;
}
