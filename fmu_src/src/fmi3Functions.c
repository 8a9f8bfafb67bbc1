/*
 * fmi3Functions.c -- the FMI 3.0 co-simulation API over the shared core (cosimulation.c).
 *
 * Every function of fmi3Functions.h is exported, the model-exchange and scheduled-execution
 * entry points included (importers bind them all).  The FMU is co-simulation only, without
 * event mode, clocks, structural parameters, intermediate updates or derivatives: those
 * functions return fmi3Error after a message saying why.  Every function checks the
 * instance's state first.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#include "cosimulation.h"
#include "fmu_variables.h"

#if FMI_VERSION != 3
#error "fmi3Functions.c must be compiled with FMI_VERSION=3"
#endif

/* Where each group of functions may be called (FMI 3.0.1, section 4.2, co-simulation
 * without event mode). */
#define MODES_ALL \
    (ModeInstantiated | ModeInitialization | ModeStep | ModeStepFailed | ModeTerminated | ModeError | ModeFatal)
#define MODES_ANY_BUT_FATAL (MODES_ALL & ~ModeFatal)
#define MODES_GET (ModeInitialization | ModeStep | ModeStepFailed | ModeTerminated | ModeError)
#define MODES_SET (ModeInstantiated | ModeInitialization | ModeStep)
#define MODES_GET_STATE (ModeInstantiated | ModeInitialization | ModeStep | ModeStepFailed | ModeTerminated)

static void fmi3_sink(const ModelInstance *comp, Status status, const char *category, const char *message)
{
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)comp->host.host_logger;
    if (logger != NULL) {
        logger(comp->host.environment, (fmi3Status)status, category, message);
    }
}

/* FMI 3 leaves memory management to the FMU. */
static void *fmi3_allocate(size_t count, size_t size)
{
    return calloc(count, size);
}

static void fmi3_release(void *pointer)
{
    free(pointer);
}

#define INSTANCE(function, modes)                          \
    ModelInstance *comp = (ModelInstance *)instance;       \
    if (comp == NULL) return fmi3Error;                    \
    if (!fmu_allowed(comp, function, modes)) return fmi3Error

#define UNSUPPORTED(function, reason)                      \
    ModelInstance *comp = (ModelInstance *)instance;       \
    if (comp == NULL) return fmi3Error;                    \
    return (fmi3Status)fmu_unsupported(comp, function, reason)

/* ===================================================================== instantiation */

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    INSTANCE("fmi3SetDebugLogging", MODES_ANY_BUT_FATAL);
    return (fmi3Status)fmu_set_debug_logging(comp, loggingOn, nCategories, categories);
}

static void early_error(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage, const char *message)
{
    if (logMessage != NULL) {
        logMessage(environment, fmi3Error, fmu_log_category_names[FMU_LOG_STATUS_ERROR], message);
    }
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    early_error(instanceEnvironment, logMessage,
                "fmi3InstantiateModelExchange: this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    HostCallbacks host;
    ModelInstance *comp;
    (void)visible;
    (void)earlyReturnAllowed;          /* the FMU never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;          /* providesIntermediateUpdate=false: never called */

    if (eventModeUsed) {
        early_error(instanceEnvironment, logMessage,
                    "fmi3InstantiateCoSimulation: eventModeUsed requested, but hasEventMode=false");
        return NULL;
    }
    memset(&host, 0, sizeof host);
    host.allocate = fmi3_allocate;
    host.release = fmi3_release;
    host.sink = fmi3_sink;
    host.environment = instanceEnvironment;
    host.host_logger = (void (*)(void))logMessage;
    comp = fmu_create(&host, 3, instanceName, instantiationToken, resourcePath, false, loggingOn);
    if (comp != NULL && nRequiredIntermediateVariables > 0) {
        fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                "fmi3InstantiateCoSimulation: %zu intermediate variables requested, but this FMU provides no "
                "intermediate updates", nRequiredIntermediateVariables);
    }
    return (fmi3Instance)comp;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    early_error(instanceEnvironment, logMessage,
                "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    fmu_destroy((ModelInstance *)instance);
}

/* ===================================================================== life cycle */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Status status;
    INSTANCE("fmi3EnterInitializationMode", ModeInstantiated);
    (void)toleranceDefined; /* fixed-step internal integration: no tolerance to honour */
    (void)tolerance;
    status = fmu_setup_experiment(comp, startTime, stopTimeDefined, stopTime);
    if (status > StatusWarning) {
        return (fmi3Status)status;
    }
    return (fmi3Status)fmu_enter_initialization(comp);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    INSTANCE("fmi3ExitInitializationMode", ModeInitialization);
    return (fmi3Status)fmu_exit_initialization(comp);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterEventMode", "hasEventMode=false");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    INSTANCE("fmi3Terminate", ModeStep | ModeStepFailed);
    return (fmi3Status)fmu_terminate(comp);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    INSTANCE("fmi3Reset", MODES_ANY_BUT_FATAL);
    return (fmi3Status)fmu_reset(comp);
}

/* ===================================================================== get / set */

/* All variables are scalars: one value per value reference. */
static bool check_arrays(ModelInstance *comp, const char *function, const void *vr, size_t nvr,
                         const void *values, size_t nValues)
{
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        fmu_argument_error(comp, function, "valueReferences or values is NULL with nValueReferences = %zu", nvr);
        return false;
    }
    if (nValues != nvr) {
        fmu_argument_error(comp, function, "nValues = %zu but nValueReferences = %zu (all variables are scalars)",
                           nValues, nvr);
        return false;
    }
    return true;
}

#define GET_LOOP(function, type, member)                                              \
    size_t i;                                                                         \
    Status worst = StatusOK;                                                          \
    if (!check_arrays(comp, function, valueReferences, nValueReferences, values, nValues)) \
        return fmi3Error;                                                             \
    for (i = 0; i < nValueReferences; i++) {                                          \
        Value v;                                                                      \
        Status s = fmu_get_value(comp, function, valueReferences[i], type, &v);       \
        if (s > StatusWarning) return (fmi3Status)s;                                  \
        if (s > worst) worst = s;                                                     \
        values[i] = v.member;                                                         \
    }                                                                                 \
    return (fmi3Status)worst

#define SET_LOOP(function, type, member)                                              \
    size_t i;                                                                         \
    Status worst = StatusOK;                                                          \
    if (!check_arrays(comp, function, valueReferences, nValueReferences, values, nValues)) \
        return fmi3Error;                                                             \
    for (i = 0; i < nValueReferences; i++) {                                          \
        Value v;                                                                      \
        Status s;                                                                     \
        v.member = values[i];                                                         \
        s = fmu_set_value(comp, function, valueReferences[i], type, v);               \
        if (s > StatusWarning) return (fmi3Status)s;                                  \
        if (s > worst) worst = s;                                                     \
    }                                                                                 \
    return (fmi3Status)worst

/* For the FMI 3 types no variable of this FMU has (Float32, Int8, ..., Binary, Clock):
 * nothing to get or set, so any value reference is an error. */
static fmi3Status no_such_type(ModelInstance *comp, const char *function, const char *type,
                               const fmi3ValueReference valueReferences[], size_t nValueReferences)
{
    if (nValueReferences == 0) {
        return fmi3OK;
    }
    if (valueReferences == NULL) {
        return (fmi3Status)fmu_argument_error(comp, function, "valueReferences is NULL");
    }
    return (fmi3Status)fmu_argument_error(comp, function, "value reference %u ('%s') is not of type %s",
                                          (unsigned)valueReferences[0], fmu_variable_name(valueReferences[0]),
                                          type);
}

#define NO_SUCH_TYPE_GET(name, ctype, type)                                                     \
    fmi3Status fmi3Get##name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, ctype values[], size_t nValues)           \
    {                                                                                           \
        INSTANCE("fmi3Get" #name, MODES_GET);                                                   \
        (void)values; (void)nValues;                                                            \
        return no_such_type(comp, "fmi3Get" #name, type, valueReferences, nValueReferences);    \
    }

#define NO_SUCH_TYPE_SET(name, ctype, type)                                                     \
    fmi3Status fmi3Set##name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const ctype values[], size_t nValues)     \
    {                                                                                           \
        INSTANCE("fmi3Set" #name, MODES_SET);                                                   \
        (void)values; (void)nValues;                                                            \
        return no_such_type(comp, "fmi3Set" #name, type, valueReferences, nValueReferences);    \
    }

NO_SUCH_TYPE_GET(Float32, fmi3Float32, "Float32")
NO_SUCH_TYPE_GET(Int8, fmi3Int8, "Int8")
NO_SUCH_TYPE_GET(UInt8, fmi3UInt8, "UInt8")
NO_SUCH_TYPE_GET(Int16, fmi3Int16, "Int16")
NO_SUCH_TYPE_GET(UInt16, fmi3UInt16, "UInt16")
NO_SUCH_TYPE_GET(UInt32, fmi3UInt32, "UInt32")
NO_SUCH_TYPE_GET(Int64, fmi3Int64, "Int64")
NO_SUCH_TYPE_GET(UInt64, fmi3UInt64, "UInt64")
NO_SUCH_TYPE_SET(Float32, fmi3Float32, "Float32")
NO_SUCH_TYPE_SET(Int8, fmi3Int8, "Int8")
NO_SUCH_TYPE_SET(UInt8, fmi3UInt8, "UInt8")
NO_SUCH_TYPE_SET(Int16, fmi3Int16, "Int16")
NO_SUCH_TYPE_SET(UInt16, fmi3UInt16, "UInt16")
NO_SUCH_TYPE_SET(UInt32, fmi3UInt32, "UInt32")
NO_SUCH_TYPE_SET(Int64, fmi3Int64, "Int64")
NO_SUCH_TYPE_SET(UInt64, fmi3UInt64, "UInt64")

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    INSTANCE("fmi3GetFloat64", MODES_GET);
    GET_LOOP("fmi3GetFloat64", TypeReal, real);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    INSTANCE("fmi3GetInt32", MODES_GET);
    GET_LOOP("fmi3GetInt32", TypeInteger, integer);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    INSTANCE("fmi3GetBoolean", MODES_GET);
    GET_LOOP("fmi3GetBoolean", TypeBoolean, boolean);
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, fmi3String values[], size_t nValues)
{
    INSTANCE("fmi3GetString", MODES_GET);
    GET_LOOP("fmi3GetString", TypeString, string);
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    INSTANCE("fmi3GetBinary", MODES_GET);
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(comp, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    INSTANCE("fmi3GetClock", MODES_GET);
    (void)values;
    return no_such_type(comp, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    INSTANCE("fmi3SetFloat64", MODES_SET);
    SET_LOOP("fmi3SetFloat64", TypeReal, real);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    INSTANCE("fmi3SetInt32", MODES_SET);
    SET_LOOP("fmi3SetInt32", TypeInteger, integer);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    INSTANCE("fmi3SetBoolean", MODES_SET);
    SET_LOOP("fmi3SetBoolean", TypeBoolean, boolean);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const fmi3String values[], size_t nValues)
{
    INSTANCE("fmi3SetString", MODES_SET);
    SET_LOOP("fmi3SetString", TypeString, string);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues)
{
    INSTANCE("fmi3SetBinary", MODES_SET);
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(comp, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    INSTANCE("fmi3SetClock", MODES_SET);
    (void)values;
    return no_such_type(comp, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

/* ===================================================================== dependencies, derivatives */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies", "dependencies are given in modelDescription.xml only");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    UNSUPPORTED("fmi3GetVariableDependencies", "dependencies are given in modelDescription.xml only");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns;
    (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    UNSUPPORTED("fmi3GetDirectionalDerivative", "providesDirectionalDerivatives=false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns;
    (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    UNSUPPORTED("fmi3GetAdjointDerivative", "providesAdjointDerivatives=false");
}

/* ===================================================================== configuration, clocks */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    UNSUPPORTED("fmi3GetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    UNSUPPORTED("fmi3GetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    UNSUPPORTED("fmi3SetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    UNSUPPORTED("fmi3SetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    UNSUPPORTED("fmi3SetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    UNSUPPORTED("fmi3SetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EvaluateDiscreteStates", "hasEventMode=false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    UNSUPPORTED("fmi3UpdateDiscreteStates", "hasEventMode=false");
}

/* ===================================================================== FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    INSTANCE("fmi3GetFMUState", MODES_GET_STATE);
    return (fmi3Status)fmu_get_fmu_state(comp, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    /* Allowed in Error too: restoring a saved state is the way out of a failed step. */
    INSTANCE("fmi3SetFMUState", MODES_ANY_BUT_FATAL);
    return (fmi3Status)fmu_set_fmu_state(comp, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    INSTANCE("fmi3FreeFMUState", MODES_ALL);
    return (fmi3Status)fmu_free_fmu_state(comp, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    INSTANCE("fmi3SerializedFMUStateSize", MODES_ANY_BUT_FATAL);
    return (fmi3Status)fmu_serialized_size(comp, FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    INSTANCE("fmi3SerializeFMUState", MODES_ANY_BUT_FATAL);
    return (fmi3Status)fmu_serialize(comp, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    INSTANCE("fmi3DeserializeFMUState", MODES_ANY_BUT_FATAL);
    return (fmi3Status)fmu_deserialize(comp, serializedState, size, FMUState);
}

/* ===================================================================== model exchange */

#define NOT_MODEL_EXCHANGE(function) UNSUPPORTED(function, "this is a co-simulation FMU without model exchange")

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    NOT_MODEL_EXCHANGE("fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    NOT_MODEL_EXCHANGE("fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    NOT_MODEL_EXCHANGE("fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    NOT_MODEL_EXCHANGE("fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    NOT_MODEL_EXCHANGE("fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    NOT_MODEL_EXCHANGE("fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    NOT_MODEL_EXCHANGE("fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    NOT_MODEL_EXCHANGE("fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    NOT_MODEL_EXCHANGE("fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    NOT_MODEL_EXCHANGE("fmi3GetNumberOfContinuousStates");
}

/* ===================================================================== co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterStepMode", "hasEventMode=false: exitInitializationMode enters Step Mode directly");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder=0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    Status status;
    INSTANCE("fmi3DoStep", ModeStep);
    (void)noSetFMUStatePriorToCurrentPoint; /* states are self-contained: nothing to drop */
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL ||
        lastSuccessfulTime == NULL) {
        return (fmi3Status)fmu_argument_error(comp, "fmi3DoStep", "an output argument pointer is NULL");
    }
    status = fmu_do_step(comp, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = comp->terminate_requested || status == StatusError || status == StatusFatal;
    *lastSuccessfulTime = comp->last_successful_time;
    return (fmi3Status)status;
}

/* ===================================================================== scheduled execution */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    UNSUPPORTED("fmi3ActivateModelPartition", "this is a co-simulation FMU without scheduled execution");
}
