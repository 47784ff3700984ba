/* The NARX unit tests' loader: a network from a weights file of tools/train_narx.py,
 * or the test fails with narx_create's reason. */
#ifndef PEA_NARX_TEST_LOAD_H
#define PEA_NARX_TEST_LOAD_H

#include <stdio.h>

#include "narx.h"
#include "pea_test.h"

static inline narx_t *load(const char *path)
{
    narx_config_t cfg;
    narx_config_default(&cfg);
    snprintf(cfg.weights_file, sizeof cfg.weights_file, "%s", path);
    char why[512] = "";
    narx_t *n = narx_create(&cfg, why, sizeof why);
    if (!n)
        fail_msg("narx_create(%s): %s", path, why);
    return n;
}

#endif
