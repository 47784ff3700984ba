/* FMI 2.0 co-simulation import through libzip, expat and dlopen (fmu_import.h). */
#include "fmu_import.h"

#include <dlfcn.h>
#include <errno.h>
#include <expat.h>
#include <ftw.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <zip.h>

#include "fmi2Functions.h"

struct fmu_import {
    char dir[64];                    /* the unzipped FMU, removed by destroy */
    void *lib;
    fmi2Component c;
    fmi2CallbackFunctions cb;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2ValueReference input_vr, output_vr;
    double step_s;
    bool failed;
    char message[256];               /* the FMU's last warning or error (its logger) */
};

/* What the parser collects from modelDescription.xml. */
typedef struct {
    const char *input, *output;
    char version[16], guid[128], identifier[128];
    bool cosimulation;
    int depth_in_variable;           /* > 0 inside a ScalarVariable */
    const char *current;             /* NULL, "input" or "output": the variable being read */
    long input_vr, output_vr;        /* -1 until found */
    bool input_real, output_real;
} description_t;

static const char *attr(const char **atts, const char *name)
{
    for (int i = 0; atts[i]; i += 2)
        if (!strcmp(atts[i], name))
            return atts[i + 1];
    return NULL;
}

static void copy(char *dst, size_t n, const char *src) { snprintf(dst, n, "%s", src ? src : ""); }

static void on_start(void *user, const char *el, const char **atts)
{
    description_t *d = user;
    if (!strcmp(el, "fmiModelDescription")) {
        copy(d->version, sizeof d->version, attr(atts, "fmiVersion"));
        copy(d->guid, sizeof d->guid, attr(atts, "guid"));
    } else if (!strcmp(el, "CoSimulation")) {
        d->cosimulation = true;
        copy(d->identifier, sizeof d->identifier, attr(atts, "modelIdentifier"));
    } else if (!strcmp(el, "ScalarVariable")) {
        const char *name = attr(atts, "name"), *vr = attr(atts, "valueReference");
        d->current = NULL;
        if (name && vr && !strcmp(name, d->input)) {
            d->current = "input";
            d->input_vr = strtol(vr, NULL, 10);
        } else if (name && vr && !strcmp(name, d->output)) {
            d->current = "output";
            d->output_vr = strtol(vr, NULL, 10);
        }
    } else if (!strcmp(el, "Real") && d->current) {
        if (!strcmp(d->current, "input"))
            d->input_real = true;
        else
            d->output_real = true;
    }
}

static void on_end(void *user, const char *el)
{
    description_t *d = user;
    if (!strcmp(el, "ScalarVariable"))
        d->current = NULL;
}

static int say(char *why, size_t n, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    if (why)
        vsnprintf(why, n, fmt, ap);
    va_end(ap);
    return -1;
}

/* Every entry of the zip under dir; entries that would leave dir are refused. */
static int unzip(const char *path, const char *dir, char *why, size_t n)
{
    int err = 0;
    zip_t *z = zip_open(path, ZIP_RDONLY, &err);
    if (!z) {
        zip_error_t ze;
        zip_error_init_with_code(&ze, err);
        say(why, n, "%s: not a readable FMU (zip): %s", path, zip_error_strerror(&ze));
        zip_error_fini(&ze);
        return -1;
    }
    int rc = 0;
    zip_int64_t entries = zip_get_num_entries(z, 0);
    char buf[65536], out[4096];
    for (zip_int64_t i = 0; i < entries && rc == 0; i++) {
        const char *name = zip_get_name(z, (zip_uint64_t)i, 0);
        if (!name || name[0] == '/' || strstr(name, "..")) {
            rc = say(why, n, "%s: entry %s leaves the FMU's folder", path, name ? name : "?");
            break;
        }
        snprintf(out, sizeof out, "%s/%s", dir, name);
        for (char *p = out + strlen(dir) + 1; *p; p++)
            if (*p == '/') {
                *p = '\0';
                if (mkdir(out, 0700) != 0 && errno != EEXIST)
                    rc = say(why, n, "%s: %s", out, strerror(errno));
                *p = '/';
            }
        if (rc || name[strlen(name) - 1] == '/')
            continue;
        zip_file_t *zf = zip_fopen_index(z, (zip_uint64_t)i, 0);
        FILE *f = zf ? fopen(out, "wb") : NULL;
        zip_int64_t got;
        while (f && (got = zip_fread(zf, buf, sizeof buf)) > 0)
            if (fwrite(buf, 1, (size_t)got, f) != (size_t)got)
                break;
        if (!zf || !f || ferror(f))
            rc = say(why, n, "%s: cannot unpack %s", path, name);
        if (f && fclose(f) != 0)
            rc = say(why, n, "%s: cannot write %s", path, out);
        if (zf)
            zip_fclose(zf);
    }
    zip_discard(z);
    return rc;
}

static int parse(const char *dir, description_t *d, char *why, size_t n)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    FILE *f = fopen(path, "rb");
    if (!f)
        return say(why, n, "the FMU has no modelDescription.xml");
    XML_Parser p = XML_ParserCreate(NULL);
    int rc = 0;
    if (!p) {
        fclose(f);
        return say(why, n, "no memory for the XML parser");
    }
    XML_SetUserData(p, d);
    XML_SetElementHandler(p, on_start, on_end);
    char buf[65536];
    size_t got;
    do {
        got = fread(buf, 1, sizeof buf, f);
        if (XML_Parse(p, buf, (int)got, got == 0) == XML_STATUS_ERROR) {
            rc = say(why, n, "modelDescription.xml:%lu: %s", (unsigned long)XML_GetCurrentLineNumber(p),
                     XML_ErrorString(XML_GetErrorCode(p)));
            break;
        }
    } while (got > 0);
    XML_ParserFree(p);
    fclose(f);
    return rc;
}

/* Keeps the FMU's last warning or error for the caller's message: nothing is printed
 * or allocated, the FMU may call this inside a step. */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    fmu_import_t *f = env;
    (void)name, (void)category;
    if (status < fmi2Warning || !f)
        return;
    va_list ap;
    va_start(ap, message);
    vsnprintf(f->message, sizeof f->message, message, ap);
    va_end(ap);
}

#define LOAD(var, sym)                                                                  \
    do {                                                                                \
        *(void **)(&(var)) = dlsym(f->lib, sym);                                        \
        if (!(var)) {                                                                   \
            say(why, why_bytes, "%s: the binary has no %s", cfg->path, sym);            \
            goto fail;                                                                  \
        }                                                                               \
    } while (0)

fmu_import_t *fmu_import_create(const fmu_import_config_t *cfg, char *why, size_t why_bytes)
{
    fmu_import_t *f = calloc(1, sizeof *f);
    if (!f) {
        say(why, why_bytes, "no memory");
        return NULL;
    }
    snprintf(f->dir, sizeof f->dir, "/tmp/pea-fmu-XXXXXX");
    if (!mkdtemp(f->dir)) {
        f->dir[0] = '\0';
        say(why, why_bytes, "mkdtemp: %s", strerror(errno));
        goto fail;
    }
    if (unzip(cfg->path, f->dir, why, why_bytes) != 0)
        goto fail;
    description_t d = {.input = cfg->input, .output = cfg->output, .input_vr = -1, .output_vr = -1};
    char inner[512];
    if (parse(f->dir, &d, inner, sizeof inner) != 0) {
        say(why, why_bytes, "%s: %s", cfg->path, inner);
        goto fail;
    }
    if (strcmp(d.version, "2.0")) {
        say(why, why_bytes, "%s: fmiVersion '%s', this import reads FMI 2.0", cfg->path, d.version);
        goto fail;
    }
    if (!d.cosimulation) {
        say(why, why_bytes, "%s: not a co-simulation FMU (no <CoSimulation>)", cfg->path);
        goto fail;
    }
    if (d.input_vr < 0 || !d.input_real) {
        say(why, why_bytes, "%s: no Real variable '%s' (the input)", cfg->path, cfg->input);
        goto fail;
    }
    if (d.output_vr < 0 || !d.output_real) {
        say(why, why_bytes, "%s: no Real variable '%s' (the output)", cfg->path, cfg->output);
        goto fail;
    }
    f->input_vr = (fmi2ValueReference)d.input_vr;
    f->output_vr = (fmi2ValueReference)d.output_vr;
    char lib[4096];
    snprintf(lib, sizeof lib, "%s/binaries/linux64/%s.so", f->dir, d.identifier);
    f->lib = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) {
        say(why, why_bytes, "%s: the binary binaries/linux64/%s.so does not load: %s", cfg->path, d.identifier,
            dlerror());
        goto fail;
    }
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(setup, "fmi2SetupExperiment");
    LOAD(enter, "fmi2EnterInitializationMode");
    LOAD(exit_init, "fmi2ExitInitializationMode");
    LOAD(f->free_instance, "fmi2FreeInstance");
    LOAD(f->terminate, "fmi2Terminate");
    LOAD(f->set_real, "fmi2SetReal");
    LOAD(f->get_real, "fmi2GetReal");
    LOAD(f->do_step, "fmi2DoStep");
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", f->dir);
    f->cb = (fmi2CallbackFunctions){.logger = logger, .allocateMemory = calloc, .freeMemory = free,
                                    .componentEnvironment = f};
    f->c = instantiate("plant", fmi2CoSimulation, d.guid, uri, &f->cb, fmi2False, fmi2False);
    if (!f->c) {
        say(why, why_bytes, "%s: fmi2Instantiate refused: %s", cfg->path, f->message);
        goto fail;
    }
    if (setup(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning || enter(f->c) > fmi2Warning ||
        exit_init(f->c) > fmi2Warning) {
        say(why, why_bytes, "%s: the FMU's initialization failed: %s", cfg->path, f->message);
        goto fail;
    }
    f->step_s = cfg->step_s;
    return f;
fail:
    fmu_import_destroy(f);
    return NULL;
}

static int remove_entry(const char *path, const struct stat *st, int type, struct FTW *ftw)
{
    (void)st, (void)type, (void)ftw;
    return remove(path);
}

void fmu_import_destroy(fmu_import_t *f)
{
    if (!f)
        return;
    if (f->c) {
        if (!f->failed)
            f->terminate(f->c);
        f->free_instance(f->c);
    }
    if (f->lib)
        dlclose(f->lib);
    if (f->dir[0])
        nftw(f->dir, remove_entry, 16, FTW_DEPTH | FTW_PHYS);
    free(f);
}

int fmu_import_step(fmu_import_t *f, double t_s, double u, double *y)
{
    if (f->failed || f->set_real(f->c, &f->input_vr, 1, &u) > fmi2Warning ||
        f->do_step(f->c, t_s, f->step_s, fmi2True) > fmi2Warning ||
        f->get_real(f->c, &f->output_vr, 1, y) > fmi2Warning) {
        f->failed = true;
        return FMU_IMPORT_E_STEP;
    }
    return FMU_IMPORT_OK;
}

int fmu_import_output(fmu_import_t *f, double *y)
{
    if (f->failed || f->get_real(f->c, &f->output_vr, 1, y) > fmi2Warning) {
        f->failed = true;
        return FMU_IMPORT_E_STEP;
    }
    return FMU_IMPORT_OK;
}

const char *fmu_import_message(const fmu_import_t *f) { return f->message; }
