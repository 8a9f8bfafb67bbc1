/*
 * resource_path_driver.c -- a C host for the resource location of an FMU
 * (fmu_src/tests/resource_model: value_1 = the first number of resources/table.txt):
 *
 *   resource_path_driver <binary> <file holding the resource location, UTF-8>
 *
 * instantiates the FMU (FMI 2: fmi2Instantiate with the location as fmuResourceLocation, a
 * URI; FMI 3: fmi3InstantiateCoSimulation with it as resourcePath), initialises it and prints
 * "value_1 = <%.17g>" and "DRIVER OK (FMI <v>)" (and writes value_1 to DRIVER_TRACE, if set).  The location is read from a file, not
 * taken from the command line: a Windows program's narrow argv is in the ANSI code page,
 * which cannot hold every character of a UTF-8 path (tests/test_platforms.py runs the
 * Windows build under Wine with folders such as "Łódź é-ü").
 */
#include <stdio.h>
#include <string.h>

#if FMI_VERSION == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif
#include "fmu_variables.h"

#include "driver_common.h"

#if FMI_VERSION == 3
static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    if (status >= fmi3Error) error_messages++;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category, message);
}
#endif

int main(int argc, char **argv)
{
    char location[4096];
    size_t n;
    FILE *f;
    double value = -1.0;

    if (argc != 3) {
        fprintf(stderr, "usage: %s <binary> <file with the resource location>\n", argv[0]);
        return 2;
    }
    f = fopen(argv[2], "rb");
    if (f == NULL) {
        fprintf(stderr, "cannot read %s\n", argv[2]);
        return 2;
    }
    n = fread(location, 1, sizeof location - 1, f);
    fclose(f);
    location[n] = '\0';
    while (n > 0 && (location[n - 1] == '\n' || location[n - 1] == '\r')) location[--n] = '\0';
    if (!open_library(argv[1])) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], library_error());
        return 1;
    }
    {
#if FMI_VERSION == 2
        fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol("fmi2Instantiate");
        fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol("fmi2SetupExperiment");
        fmi2EnterInitializationModeTYPE *enter = (fmi2EnterInitializationModeTYPE *)symbol("fmi2EnterInitializationMode");
        fmi2ExitInitializationModeTYPE *leave = (fmi2ExitInitializationModeTYPE *)symbol("fmi2ExitInitializationMode");
        fmi2GetRealTYPE *get = (fmi2GetRealTYPE *)symbol("fmi2GetReal");
        fmi2FreeInstanceTYPE *release = (fmi2FreeInstanceTYPE *)symbol("fmi2FreeInstance");
        const fmi2ValueReference vr = VR_value_1;
        fmi2Component c;
        if (failures) return 1;
        c = instantiate("resources", fmi2CoSimulation, FMU_INSTANTIATION_TOKEN, location, &callbacks, fmi2False,
                        fmi2False);
        CHECK(c != NULL);
        if (c != NULL) {
            CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK);
            CHECK(enter(c) == fmi2OK);
            CHECK(leave(c) == fmi2OK);
            CHECK(get(c, &vr, 1, &value) == fmi2OK);
            release(c);
        }
        CHECK(allocations == 0);
#else
        fmi3InstantiateCoSimulationTYPE *instantiate =
            (fmi3InstantiateCoSimulationTYPE *)symbol("fmi3InstantiateCoSimulation");
        fmi3EnterInitializationModeTYPE *enter = (fmi3EnterInitializationModeTYPE *)symbol("fmi3EnterInitializationMode");
        fmi3ExitInitializationModeTYPE *leave = (fmi3ExitInitializationModeTYPE *)symbol("fmi3ExitInitializationMode");
        fmi3GetFloat64TYPE *get = (fmi3GetFloat64TYPE *)symbol("fmi3GetFloat64");
        fmi3FreeInstanceTYPE *release = (fmi3FreeInstanceTYPE *)symbol("fmi3FreeInstance");
        const fmi3ValueReference vr = VR_value_1;
        fmi3Instance c;
        if (failures) return 1;
        c = instantiate("resources", FMU_INSTANTIATION_TOKEN, location, fmi3False, fmi3False, fmi3False, fmi3False,
                        NULL, 0, NULL, log_message, NULL);
        CHECK(c != NULL);
        if (c != NULL) {
            CHECK(enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) == fmi3OK);
            CHECK(leave(c) == fmi3OK);
            CHECK(get(c, &vr, 1, &value, 1) == fmi3OK);
            release(c);
        }
#endif
    }
    close_library();
    trace_open();              /* DRIVER_TRACE: value_1 as a raw double; driver_sin: a sanity check of it */
    trace_values(&value, 1);
    trace_close();
    CHECK(driver_sin(0.0) == 0.0);
    printf("value_1 = %.17g\n", value);
    if (failures == 0 && error_messages == 0) {
        printf("DRIVER OK (FMI %d)\n", FMI_VERSION);
        return 0;
    }
    fprintf(stderr, "%d check(s) failed, %d error message(s)\n", failures, error_messages);
    return 1;
}
