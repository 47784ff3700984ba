/* The plant FMU's binary: FMI 2.0 co-simulation around plant_t (plant.h), so an FMU
 * of a preset steps exactly the model plant_sim steps. The configuration comes from
 * resources/plant.ini (plant_config_load), then the parameters set before
 * initialization; the plant is created when initialization needs it. A doStep takes
 * whole samples of sample_period_s with the input held (plant_sim's ZOH). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_variables.h"
#include "plant_config.h"

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEPPING, MODE_TERMINATED, MODE_ERROR } fmu_mode_t;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    char *config_path;
    plant_config_t cfg;
    plant_t *plant;                  /* NULL until initialization needs it */
    double u_V;
    fmu_mode_t mode;
} instance_t;

static void say(instance_t *in, fmi2Status status, const char *fmt, ...)
{
    char text[768];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    if (in->cb.logger)
        in->cb.logger(in->cb.componentEnvironment, in->name, status, status == fmi2OK ? "logAll" : "logError",
                      "%s", text);
}

static fmi2Status fail(instance_t *in, const char *fmt, const char *detail)
{
    say(in, fmi2Error, fmt, detail);
    return fmi2Error;
}

/* "file:///a/b%20c" -> "/a/b c"; NULL when not a file URI. */
static char *uri_to_path(const char *uri)
{
    const char *p = NULL;
    if (!strncmp(uri, "file:///", 8))
        p = uri + 7;
    else if (!strncmp(uri, "file://localhost/", 17))
        p = uri + 16;
    else if (!strncmp(uri, "file:/", 6))
        p = uri + 5;
    if (!p)
        return NULL;
    char *out = malloc(strlen(p) + sizeof "/" FMU_CONFIG_FILE);
    if (!out)
        return NULL;
    char *o = out;
    for (; *p; p++) {
        unsigned hex;
        if (*p == '%' && sscanf(p + 1, "%2x", &hex) == 1) {
            *o++ = (char)hex;
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    if (o > out && o[-1] == '/')
        o--;
    strcpy(o, "/" FMU_CONFIG_FILE);
    return out;
}

static int create_plant(instance_t *in)
{
    char why[512];
    if (in->plant)
        return 0;
    in->plant = plant_create(&in->cfg, why, sizeof why);
    if (!in->plant) {
        fail(in, "plant_create: %s", why);
        return -1;
    }
    return 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    (void)c, (void)on, (void)n, (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)visible, (void)logging;
    instance_t *in = calloc(1, sizeof *in);
    char why[512];
    if (!in)
        return NULL;
    if (functions)
        in->cb = *functions;
    in->name = strdup(name ? name : "pea_plant");
    if (!in->name)
        goto fail;
    if (type != fmi2CoSimulation) {
        say(in, fmi2Error, "this FMU is for co-simulation only");
        goto fail;
    }
    if (!guid || strcmp(guid, FMU_GUID)) {
        say(in, fmi2Error, "GUID %s is not this binary's %s", guid ? guid : "(none)", FMU_GUID);
        goto fail;
    }
    if (!resources || !(in->config_path = uri_to_path(resources))) {
        say(in, fmi2Error, "resource location '%s' is not a file URI", resources ? resources : "(none)");
        goto fail;
    }
    plant_config_default(&in->cfg);
    if (plant_config_load(in->config_path, &in->cfg, why, sizeof why) != 0) {
        say(in, fmi2Error, "%s", why);
        goto fail;
    }
    in->mode = MODE_INSTANTIATED;
    return in;
fail:
    fmi2FreeInstance(in);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c)
{
    instance_t *in = c;
    if (!in)
        return;
    plant_destroy(in->plant);
    free(in->config_path);
    free(in->name);
    free(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start_s, fmi2Boolean stop_defined, fmi2Real stop_s)
{
    instance_t *in = c;
    (void)tolerance_defined, (void)tolerance, (void)stop_defined, (void)stop_s;
    /* The plant's time starts at 0: its sample index k is t / T. */
    if (fabs(start_s) > 0.0)
        return fail(in, "%s", "startTime must be 0");
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ((instance_t *)c)->mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    instance_t *in = c;
    if (create_plant(in) != 0) {
        in->mode = MODE_ERROR;
        return fmi2Error;
    }
    in->mode = MODE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ((instance_t *)c)->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    instance_t *in = c;
    char why[512];
    plant_destroy(in->plant);
    in->plant = NULL;
    in->u_V = 0.0;
    plant_config_default(&in->cfg);
    if (plant_config_load(in->config_path, &in->cfg, why, sizeof why) != 0)
        return fail(in, "%s", why);
    in->mode = MODE_INSTANTIATED;
    return fmi2OK;
}

/* The variable vr refers to, when it has type type; NULL (said) otherwise. */
static const fmu_variable_t *variable(instance_t *in, fmi2ValueReference vr, fmu_type_t type)
{
    if (vr >= fmu_n_variables || fmu_variables[vr].type != type) {
        say(in, fmi2Error, "no %s variable with value reference %u", type == FMU_REAL ? "Real" : "Integer", vr);
        return NULL;
    }
    return &fmu_variables[vr];
}

static fmi2Status get(instance_t *in, const fmi2ValueReference vr[], size_t n, fmu_type_t type, double *out)
{
    for (size_t i = 0; i < n; i++) {
        const fmu_variable_t *v = variable(in, vr[i], type);
        if (!v)
            return fmi2Error;
        if (v->causality == FMU_INPUT) {
            out[i] = in->u_V;
            continue;
        }
        if (v->causality == FMU_OUTPUT && create_plant(in) != 0)
            return fmi2Error;
        out[i] = fmu_variable_get(v, &in->cfg, in->plant ? plant_state(in->plant) : NULL);
    }
    return fmi2OK;
}

static fmi2Status set(instance_t *in, const fmi2ValueReference vr[], size_t n, fmu_type_t type, const double *value)
{
    for (size_t i = 0; i < n; i++) {
        const fmu_variable_t *v = variable(in, vr[i], type);
        if (!v)
            return fmi2Error;
        if (v->causality == FMU_INPUT) {
            in->u_V = value[i];
            continue;
        }
        if (v->causality == FMU_OUTPUT)
            return fail(in, "%s is an output: it cannot be set", v->name);
        if (in->mode != MODE_INSTANTIATED && in->mode != MODE_INITIALIZATION)
            return fail(in, "parameter %s is fixed after initialization", v->name);
        /* A new parameter value rebuilds the plant that initialization may have made. */
        plant_destroy(in->plant);
        in->plant = NULL;
        char *field = (char *)&in->cfg + v->offset;
        if (type == FMU_INTEGER)
            *(int *)(void *)field = (int)value[i];
        else
            *(double *)(void *)field = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    return get(c, vr, n, FMU_REAL, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
    for (size_t i = 0; i < n; i++) {
        double d;
        if (get(c, &vr[i], 1, FMU_INTEGER, &d) != fmi2OK)
            return fmi2Error;
        value[i] = (fmi2Integer)d;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    return set(c, vr, n, FMU_REAL, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[])
{
    for (size_t i = 0; i < n; i++) {
        double d = value[i];
        if (set(c, &vr[i], 1, FMU_INTEGER, &d) != fmi2OK)
            return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status no_such(fmi2Component c, const char *what)
{
    return fail(c, "this FMU has no %s", what);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[])
{
    (void)vr, (void)value;
    return n ? no_such(c, "Boolean variables") : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[])
{
    (void)vr, (void)value;
    return n ? no_such(c, "String variables") : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[])
{
    (void)vr, (void)value;
    return n ? no_such(c, "Boolean variables") : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[])
{
    (void)vr, (void)value;
    return n ? no_such(c, "String variables") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t_s, fmi2Real h_s, fmi2Boolean no_set_prior)
{
    instance_t *in = c;
    (void)no_set_prior;
    if (in->mode != MODE_STEPPING)
        return fail(in, "%s", "doStep outside stepping mode");
    const plant_state_t *st = plant_state(in->plant);
    const double T = in->cfg.sample_period_s;
    const double samples = h_s / T;
    const long long n = llround(samples);
    /* Whole samples only, and from where the plant is: the input is held per sample. */
    if (n < 1 || fabs(samples - (double)n) > 1e-6 || fabs(t_s / T - (double)st->sample_index) > 1e-6) {
        char text[200];
        snprintf(text, sizeof text, "step from %.9g s over %.9g s: the plant is at sample %lld and takes whole "
                 "samples of %.9g s", t_s, h_s, (long long)st->sample_index, T);
        return fail(in, "%s", text);
    }
    for (long long k = 0; k < n; k++) {
        int rc = plant_step(in->plant, in->u_V);
        if (rc != PLANT_OK) {
            in->mode = MODE_ERROR;
            return fail(in, "%s", rc == PLANT_E_INPUT ? "non-finite input u_V" : "the plant's solver failed");
        }
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return no_such(c, "asynchronous steps"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s, (void)value;
    return no_such(c, "asynchronous status");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    (void)s, (void)value;
    return no_such(c, "asynchronous status");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s, (void)value;
    return no_such(c, "asynchronous status");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s, (void)value;
    return no_such(c, "asynchronous status");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s, (void)value;
    return no_such(c, "asynchronous status");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)state;
    return no_such(c, "state saving");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    (void)state;
    return no_such(c, "state saving");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)state;
    return no_such(c, "state saving");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    (void)state, (void)size;
    return no_such(c, "state saving");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    (void)state, (void)bytes, (void)size;
    return no_such(c, "state saving");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    (void)state, (void)bytes, (void)size;
    return no_such(c, "state saving");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                        fmi2Real dz[])
{
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    return no_such(c, "directional derivatives");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)n, (void)order, (void)value;
    return no_such(c, "input derivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)n, (void)order, (void)value;
    return no_such(c, "output derivatives");
}
