/* pea_fmu_describe: the model description and the start configuration of the plant
 * FMU for one actuator file (tools/fmu.py packs them with the binary). */
#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "fmu_variables.h"
#include "plant_config.h"

static const char usage[] =
    "Usage: pea_fmu_describe ACTUATOR.ini OUTDIR\n"
    "Writes OUTDIR/modelDescription.xml (FMI 2.0 co-simulation, the preset's values as\n"
    "start values) and OUTDIR/resources/" FMU_CONFIG_FILE " (the whole configuration, read\n"
    "by the FMU at instantiation). Exit 0 ok, 2 bad usage or a bad actuator file.\n";

static const char *const causality_names[] = {"parameter", "input", "output"};

/* text with XML's special characters escaped, for an attribute. */
static void put_escaped(FILE *f, const char *text)
{
    for (; *text; text++)
        switch (*text) {
        case '&': fputs("&amp;", f); break;
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '"': fputs("&quot;", f); break;
        default: fputc(*text, f);
        }
}

static void write_description(FILE *f, const plant_config_t *cfg, const char *source)
{
    plant_state_t zero = {0};
    fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
               "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"pea_plant\" guid=\"%s\"\n", FMU_GUID);
    fputs("  description=\"pea-hil piezo actuator (plant_sim's model) from ", f);
    put_escaped(f, source);
    fprintf(f, "\"\n"
               "  generationTool=\"pea-hil pea_fmu_describe\" variableNamingConvention=\"flat\"\n"
               "  numberOfEventIndicators=\"0\">\n"
               "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\"\n"
               "    canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\"/>\n"
               "  <UnitDefinitions>\n", FMU_MODEL_IDENTIFIER);
    for (size_t i = 0; i < fmu_n_units; i++) {
        const fmu_unit_t *u = &fmu_units[i];
        fprintf(f, "    <Unit name=\"%s\"><BaseUnit", u->name);
        if (u->kg)
            fprintf(f, " kg=\"%d\"", u->kg);
        if (u->m)
            fprintf(f, " m=\"%d\"", u->m);
        if (u->s)
            fprintf(f, " s=\"%d\"", u->s);
        if (u->A)
            fprintf(f, " A=\"%d\"", u->A);
        fprintf(f, "/></Unit>\n");
    }
    fprintf(f, "  </UnitDefinitions>\n"
               "  <DefaultExperiment startTime=\"0\" stepSize=\"%.17g\"/>\n"
               "  <ModelVariables>\n", cfg->sample_period_s);
    for (size_t i = 0; i < fmu_n_variables; i++) {
        const fmu_variable_t *v = &fmu_variables[i];
        fprintf(f, "    <ScalarVariable name=\"%s\" valueReference=\"%zu\" causality=\"%s\" variability=\"%s\"%s\n"
                   "      description=\"%s\">\n",
                v->name, i, causality_names[v->causality],
                v->causality == FMU_PARAMETER ? "fixed" : v->type == FMU_INTEGER ? "discrete" : "continuous",
                v->causality == FMU_PARAMETER ? " initial=\"exact\"" : "", v->description);
        const char *type = v->type == FMU_INTEGER ? "Integer" : "Real";
        fprintf(f, "      <%s", type);
        if (v->unit[0])
            fprintf(f, " unit=\"%s\"", v->unit);
        if (v->causality == FMU_PARAMETER)
            fprintf(f, v->type == FMU_INTEGER ? " start=\"%.0f\"" : " start=\"%.17g\"",
                    fmu_variable_get(v, cfg, &zero));
        else if (v->causality == FMU_INPUT)
            fprintf(f, " start=\"0\"");
        fprintf(f, "/>\n    </ScalarVariable>\n");
    }
    fprintf(f, "  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    /* No output depends directly on the input: each is a state at the step's end. */
    for (size_t i = 0; i < fmu_n_variables; i++)
        if (fmu_variables[i].causality == FMU_OUTPUT)
            fprintf(f, "      <Unknown index=\"%zu\" dependencies=\"\"/>\n", i + 1);
    fprintf(f, "    </Outputs>\n    <InitialUnknowns>\n");
    for (size_t i = 0; i < fmu_n_variables; i++)
        if (fmu_variables[i].causality == FMU_OUTPUT)
            fprintf(f, "      <Unknown index=\"%zu\"/>\n", i + 1);
    fprintf(f, "    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
}

/* Opens dir/name for writing; NULL with a message. */
static FILE *open_out(const char *dir, const char *name)
{
    char path[4096];
    if ((size_t)snprintf(path, sizeof path, "%s/%s", dir, name) >= sizeof path) {
        fprintf(stderr, "pea_fmu_describe: path too long: %s/%s\n", dir, name);
        return NULL;
    }
    FILE *f = fopen(path, "w");
    if (!f)
        fprintf(stderr, "pea_fmu_describe: %s: %s\n", path, strerror(errno));
    return f;
}

int main(int argc, char **argv)
{
    if (argc == 2 && (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help"))) {
        fputs(usage, stdout);
        return 0;
    }
    if (argc != 3) {
        fputs(usage, stderr);
        return 2;
    }
    plant_config_t cfg;
    char why[512];
    plant_config_default(&cfg);
    if (plant_config_load(argv[1], &cfg, why, sizeof why) != 0) {
        fprintf(stderr, "pea_fmu_describe: %s\n", why);
        return 2;
    }
    if (plant_config_check(&cfg, why, sizeof why) != 0) {
        fprintf(stderr, "pea_fmu_describe: %s: invalid plant configuration: %s\n", argv[1], why);
        return 2;
    }
    char resources[4096];
    snprintf(resources, sizeof resources, "%s/resources", argv[2]);
    if (mkdir(resources, 0755) != 0 && errno != EEXIST) {
        fprintf(stderr, "pea_fmu_describe: %s: %s\n", resources, strerror(errno));
        return 2;
    }
    FILE *xml = open_out(argv[2], "modelDescription.xml");
    FILE *ini = xml ? open_out(resources, FMU_CONFIG_FILE) : NULL;
    int rc = 2;
    if (xml && ini) {
        const char *slash = strrchr(argv[1], '/');
        write_description(xml, &cfg, slash ? slash + 1 : argv[1]);
        plant_config_print(ini, &cfg);
        rc = 0;
    }
    if (xml && fclose(xml) != 0)
        rc = 2;
    if (ini && fclose(ini) != 0)
        rc = 2;
    return rc;
}
