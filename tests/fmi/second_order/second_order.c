/* A second-order stage as an FMI 2.0 co-simulation FMU in source form, a plant model
 * that is not ours: fmpy builds its binary (tests/fmi/check_fmu_plant.py) and plant_sim
 * steps it through [fmu] file.
 *
 *   x'' + 2 zeta w x' + w^2 x = w^2 g u,   w = 2 pi natural_frequency_Hz
 *
 * input u_V, output x_m, parameters gain_m_per_V (g), natural_frequency_Hz and
 * damping_ratio (zeta); doStep integrates with the input held by classic Runge-Kutta,
 * substeps_per_step steps per communication step. A non-finite input makes doStep fail. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_U, VR_X, VR_V, VR_GAIN, VR_FN, VR_ZETA, VR_SUBSTEPS, N_VR };

typedef struct {
    double value[N_VR];
    fmi2CallbackFunctions cb;
    char name[64];
} stage_t;

static const double start[N_VR] = {0.0, 0.0, 0.0, 1e-6, 300.0, 0.2, 20.0};

static fmi2Status say(stage_t *s, fmi2Status status, const char *text)
{
    if (s->cb.logger)
        s->cb.logger(s->cb.componentEnvironment, s->name, status, "logStatusError", "%s", text);
    return status;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)resources, (void)visible, (void)logging;
    if (type != fmi2CoSimulation || !guid || strcmp(guid, "{5e0c7d2a-2f1b-4d8e-9a43-second-order}") != 0)
        return NULL;
    stage_t *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    memcpy(s->value, start, sizeof start);
    s->cb = *cb;
    snprintf(s->name, sizeof s->name, "%s", name ? name : "stage");
    return s;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

static void derivative(const stage_t *s, const double y[2], double dy[2])
{
    const double w = 2.0 * M_PI * s->value[VR_FN];
    dy[0] = y[1];
    dy[1] = w * w * (s->value[VR_GAIN] * s->value[VR_U] - y[0]) - 2.0 * s->value[VR_ZETA] * w * y[1];
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    (void)t, (void)no_set_prior;
    stage_t *s = c;
    if (!isfinite(s->value[VR_U]))
        return say(s, fmi2Error, "the input u_V is not finite");
    const int n = (int)s->value[VR_SUBSTEPS];
    const double dt = h / n;
    double y[2] = {s->value[VR_X], s->value[VR_V]};
    for (int i = 0; i < n; i++) {
        double k1[2], k2[2], k3[2], k4[2], tmp[2];
        derivative(s, y, k1);
        for (int j = 0; j < 2; j++)
            tmp[j] = y[j] + 0.5 * dt * k1[j];
        derivative(s, tmp, k2);
        for (int j = 0; j < 2; j++)
            tmp[j] = y[j] + 0.5 * dt * k2[j];
        derivative(s, tmp, k3);
        for (int j = 0; j < 2; j++)
            tmp[j] = y[j] + dt * k3[j];
        derivative(s, tmp, k4);
        for (int j = 0; j < 2; j++)
            y[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    s->value[VR_X] = y[0];
    s->value[VR_V] = y[1];
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VR)
            return say(c, fmi2Error, "no such value reference");
        value[i] = ((stage_t *)c)->value[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VR || vr[i] == VR_X || vr[i] == VR_V)
            return say(c, fmi2Error, "not settable");
        ((stage_t *)c)->value[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_SUBSTEPS)
            return say(c, fmi2Error, "no such Integer");
        value[i] = (fmi2Integer)((stage_t *)c)->value[VR_SUBSTEPS];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[])
{
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_SUBSTEPS || value[i] < 1)
            return say(c, fmi2Error, "substeps_per_step must be >= 1");
        ((stage_t *)c)->value[VR_SUBSTEPS] = value[i];
    }
    return fmi2OK;
}

/* What this stage does not need: accepted where harmless, refused otherwise. */
#define OK(call) \
    fmi2Status call { return fmi2OK; }
#define REFUSED(call) \
    fmi2Status call { return fmi2Error; }
OK(fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]))
OK(fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real t0, fmi2Boolean stop_defined,
                       fmi2Real t1))
OK(fmi2EnterInitializationMode(fmi2Component c))
OK(fmi2ExitInitializationMode(fmi2Component c))
OK(fmi2Terminate(fmi2Component c))
REFUSED(fmi2Reset(fmi2Component c))
REFUSED(fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]))
REFUSED(fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]))
REFUSED(fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]))
REFUSED(fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]))
REFUSED(fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state))
REFUSED(fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state))
REFUSED(fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state))
REFUSED(fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size))
REFUSED(fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size))
REFUSED(fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state))
REFUSED(fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                     const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]))
REFUSED(fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                    const fmi2Integer order[], const fmi2Real value[]))
REFUSED(fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     const fmi2Integer order[], fmi2Real value[]))
REFUSED(fmi2CancelStep(fmi2Component c))
REFUSED(fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value))
REFUSED(fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value))
REFUSED(fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value))
REFUSED(fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value))
REFUSED(fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value))
