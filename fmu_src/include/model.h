/*
 * model.h -- the interface between the shared FMI layer and one model.
 *
 * The FMI layer (src/cosimulation.c, src/fmi2Functions.c, src/fmi3Functions.c) is written
 * once.  It owns the FMI state machine, the host callbacks, logging, argument and state
 * checks, the variable table rules (which variable may be set when), start values and the
 * FMU-state container.  A model (one directory under fmu_src/, e.g. pantograph/) provides
 * config.h + model.c implementing the model_* functions declared at the end of this file.
 *
 * The variable table is generated at build time from the Python description of the model
 * (fmu_builder/build.py writes fmu_variables.h and fmu_variables.c): value
 * references, names, types, causality/variability/initial and start values exist only
 * there, so C and modelDescription.xml cannot disagree.
 *
 * Rules for a model implementation:
 *   - no global or static mutable data: everything lives in the block the model allocates
 *     in model_instantiate() and hangs on comp->model (several instances share one loaded
 *     library);
 *   - allocate with fmu_calloc()/fmu_free() (the host's allocator under FMI 2);
 *   - report every failure through fmu_log() with a message that says what and why, and
 *     return StatusError (or StatusDiscard from model_do_step when the step may be retried
 *     from a restored FMU state) -- never abort, never write to stdout/stderr.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef uint32_t ValueReference;

/* Numerically equal to fmi2Status / fmi3Status for OK .. Fatal. */
typedef enum {
    StatusOK = 0,
    StatusWarning = 1,
    StatusDiscard = 2,
    StatusError = 3,
    StatusFatal = 4
} Status;

/* FMI state-machine states (bit flags so that a function can list where it is allowed). */
typedef enum {
    ModeInstantiated   = 1u << 0,
    ModeInitialization = 1u << 1,
    ModeStep           = 1u << 2, /* FMI 2 stepComplete, FMI 3 Step Mode */
    ModeStepFailed     = 1u << 3, /* FMI 2 after doStep returned Discard */
    ModeTerminated     = 1u << 4,
    ModeError          = 1u << 5,
    ModeFatal          = 1u << 6
} Mode;

/* ------------------------------------------------------------ variable table */

typedef enum { TypeReal, TypeInteger, TypeBoolean, TypeString } VariableType;

typedef enum {
    CausalityParameter,
    CausalityCalculatedParameter,
    CausalityInput,
    CausalityOutput,
    CausalityLocal,
    CausalityIndependent
} Causality;

typedef enum {
    VariabilityConstant,
    VariabilityFixed,
    VariabilityTunable,
    VariabilityDiscrete,
    VariabilityContinuous
} Variability;

typedef enum { InitialNone, InitialExact, InitialApprox, InitialCalculated } Initial;

typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    Variability variability;
    Initial initial;
    bool has_start;
    double start_real;        /* TypeReal */
    int start_integer;        /* TypeInteger, TypeBoolean (0/1) */
    const char *start_string; /* TypeString */
} VariableInfo;

/* Generated (fmu_variables.c).  fmu_variables[vr] describes value reference vr; the
 * independent variable "time" is value reference 0 and is served by the layer. */
extern const VariableInfo fmu_variables[];
extern const size_t fmu_variable_count;
extern const char fmu_model_identifier[];
extern const char fmu_instantiation_token[];
extern const char *const fmu_log_category_names[];
extern const size_t fmu_log_category_count;

/* ------------------------------------------------------------ instance */

struct ModelInstance;

/* How the FMI adapter delivers a formatted message to the host's logger. */
typedef void (*LogSink)(const struct ModelInstance *comp, Status status, const char *category,
                        const char *message);

/* Host services, filled in by the FMI adapter before fmu_create(). */
typedef struct {
    void *(*allocate)(size_t count, size_t size); /* zero-initialising, like calloc */
    void (*release)(void *pointer);
    LogSink sink;
    void *environment;        /* fmi2ComponentEnvironment / fmi3InstanceEnvironment */
    void (*host_logger)(void); /* the host's logger; the sink casts it back to its type */
} HostCallbacks;

typedef struct ModelInstance {
    HostCallbacks host;
    int fmi_version;          /* 2 or 3 */
    char *instance_name;
    char *resource_dir;       /* local directory with a trailing '/', or NULL */

    Mode mode;
    double time;              /* current communication point */
    double start_time;
    bool stop_time_defined;
    double stop_time;
    double last_successful_time;
    bool terminate_requested; /* a model may set it from model_do_step */

    bool logging_on;
    uint32_t log_category_mask; /* bit i: fmu_log_category_names[i] enabled */

    void *model;              /* the model's data, owned by the model */
} ModelInstance;

/* ------------------------------------------------------------ services of the layer */

#if defined(__GNUC__)
#define FMU_PRINTF(fmt_index, first_arg) __attribute__((format(printf, fmt_index, first_arg)))
#else
#define FMU_PRINTF(fmt_index, first_arg)
#endif

/* Category argument of fmu_log(): pick logEvents / logStatusWarning / logStatusDiscard /
 * logStatusError / logStatusFatal from the status. */
#define FMU_LOG_BY_STATUS (-1)

/* printf-like; category is FMU_LOG_BY_STATUS or an index into fmu_log_category_names
 * (FMU_LOG_* in the generated fmu_variables.h).  Messages with status >= Warning always
 * reach the host (an importer must be able to see why a call failed); OK messages only
 * when debug logging is on for that category. */
void fmu_log(const ModelInstance *comp, Status status, int category, const char *format, ...)
    FMU_PRINTF(4, 5);

/* Zeroed allocation / release through the host's allocator (FMI 2) or calloc (FMI 3).
 * fmu_calloc logs and returns NULL on failure or size overflow. */
void *fmu_calloc(const ModelInstance *comp, size_t count, size_t size);
void fmu_free(const ModelInstance *comp, void *pointer);

/* Whether a value reference is one of a group of the variable table (FMU_GROUP_<g>_FIRST /
 * _COUNT in fmu_variables.h). */
static inline bool fmu_in_group(ValueReference vr, ValueReference first, int count)
{
    return vr >= first && vr < first + (ValueReference)count;
}

/* The life-cycle and state callbacks of a model whose whole data is one flat struct Type
 * (no pointers inside): allocated zeroed at instantiation, zeroed on reset, nothing to do on
 * entering initialization, the FMU state a plain copy of it.  Such a model states
 * FMU_FLAT_MODEL_DATA(Type) once (it needs <string.h>) and writes model_state_restore, which
 * checks the importer's bytes, and its own callbacks. */
#define FMU_FLAT_MODEL_DATA(Type)                                                                  \
    Status model_instantiate(ModelInstance *comp)                                                  \
    {                                                                                              \
        comp->model = fmu_calloc(comp, 1, sizeof(Type));                                           \
        return comp->model != NULL ? StatusOK : StatusError;                                       \
    }                                                                                              \
    void model_free(ModelInstance *comp)                                                           \
    {                                                                                              \
        fmu_free(comp, comp->model);                                                               \
        comp->model = NULL;                                                                        \
    }                                                                                              \
    Status model_reset(ModelInstance *comp)                                                        \
    {                                                                                              \
        memset(comp->model, 0, sizeof(Type));                                                      \
        return StatusOK;                                                                           \
    }                                                                                              \
    Status model_enter_initialization(ModelInstance *comp)                                         \
    {                                                                                              \
        (void)comp;                                                                                \
        return StatusOK;                                                                           \
    }                                                                                              \
    size_t model_state_size(const ModelInstance *comp)                                             \
    {                                                                                              \
        (void)comp;                                                                                \
        return sizeof(Type);                                                                       \
    }                                                                                              \
    void model_state_save(const ModelInstance *comp, void *buffer)                                 \
    {                                                                                              \
        memcpy(buffer, comp->model, sizeof(Type));                                                 \
    }

/* Name of a variable for messages ("?" for an unknown value reference). */
const char *fmu_variable_name(ValueReference vr);

/* Get/set helpers for models that map a value reference to a field of their data
 * (field == NULL: the model has no such variable of that type, or it cannot be set); they
 * log the reason and return StatusError, so every model words these errors alike. */
Status fmu_get_real_field(const ModelInstance *comp, ValueReference vr, const double *field, double *value);
Status fmu_set_real_field(const ModelInstance *comp, ValueReference vr, double *field, double value);
Status fmu_get_integer_field(const ModelInstance *comp, ValueReference vr, const int *field, int *value);
Status fmu_set_integer_field(const ModelInstance *comp, ValueReference vr, int *field, int value);
/* "no <type> variable with value reference vr" (StatusError) */
Status fmu_no_variable(const ModelInstance *comp, const char *type, ValueReference vr);

/* Resource bound of one doStep: a communication step may need at most this many internal
 * (sub-)steps.  More would block the importer for minutes or hours (internal_step = 1e-12 s
 * and a 1 ms step: 1e9 sub-steps), so the step is refused instead. */
#define FMU_MAX_SUBSTEPS 1e6

/* doStep: StatusOK if a communication step of `step` seconds needs at most
 * FMU_MAX_SUBSTEPS internal steps of `internal_step` seconds (the parameter with value
 * reference vr); otherwise logs the values and the bound and returns StatusDiscard (the
 * step is not done, the state is unchanged: a smaller communication step may be tried). */
Status fmu_check_substeps(const ModelInstance *comp, ValueReference vr, double internal_step, double step);

/* exitInitializationMode: StatusOK if internal_step (value reference vr) is at least
 * `minimum` (the model's stated minimum, chosen so that a communication step of the default
 * experiment's stepSize `default_step` stays within FMU_MAX_SUBSTEPS); otherwise logs and
 * returns StatusError. */
Status fmu_check_internal_step(const ModelInstance *comp, ValueReference vr, double internal_step,
                               double minimum, double default_step);

/* True if all n doubles at p (possibly unaligned importer bytes) are finite. */
bool fmu_all_finite(const void *p, size_t n);

/* Read a whole resource file into a NUL-terminated buffer (fmu_free it).  Returns NULL
 * and logs why if comp->resource_dir is unknown or the file cannot be read. */
char *fmu_read_resource(const ModelInstance *comp, const char *file_name, size_t *size);

/* Open a resource file to be read in pieces (fread; fclose it): *size is its length in
 * bytes.  NULL and logged as fmu_read_resource. */
FILE *fmu_open_resource(const ModelInstance *comp, const char *file_name, size_t *size);

/* ------------------------------------------------------------ implemented by each model */

/* Allocate the model data (comp->model) and load what the model needs from
 * comp->resource_dir.  Called once per instance; the layer then applies the start values
 * of the variable table through model_set_*().  On failure return StatusError with a
 * message; the layer then calls model_free(). */
Status model_instantiate(ModelInstance *comp);

/* Release everything model_instantiate allocated.  Must cope with a partial instantiate. */
void model_free(ModelInstance *comp);

/* Back to the state right after model_instantiate (resources may be kept); the layer
 * re-applies the start values afterwards. */
Status model_reset(ModelInstance *comp);

/* Entered initialization mode.  While in initialization mode, model_get_*() of outputs
 * must return values consistent with the current parameters and inputs (an importer may
 * iterate an initial equilibrium). */
Status model_enter_initialization(ModelInstance *comp);

/* Validate all parameters (message names the variable, value and allowed range) and
 * compute the initial state from the parameters and inputs. */
Status model_exit_initialization(ModelInstance *comp);

/* Called by fmi2Terminate / fmi3Terminate. */
Status model_terminate(ModelInstance *comp);

/* Variable access by value reference.  The layer has already checked that vr exists, has
 * the right type, may be accessed in the current mode, and that Real values are finite;
 * the model may still reject a value (StatusError + message).  Strings returned by
 * model_get_string must stay valid until the next call on this instance; model_set_string
 * must copy. */
Status model_get_real(ModelInstance *comp, ValueReference vr, double *value);
Status model_set_real(ModelInstance *comp, ValueReference vr, double value);
Status model_get_integer(ModelInstance *comp, ValueReference vr, int *value);
Status model_set_integer(ModelInstance *comp, ValueReference vr, int value);
Status model_get_boolean(ModelInstance *comp, ValueReference vr, bool *value);
Status model_set_boolean(ModelInstance *comp, ValueReference vr, bool value);
Status model_get_string(ModelInstance *comp, ValueReference vr, const char **value);
Status model_set_string(ModelInstance *comp, ValueReference vr, const char *value);

/* Advance from comp->time by the communication step h (> 0, finite), inputs held
 * constant; the model does its own internal sub-stepping.  StatusDiscard means "not done,
 * state unchanged"; StatusError means the instance is unusable (say why). */
Status model_do_step(ModelInstance *comp, double h);

/* FMU state: the model writes everything that determines its continuation (parameters,
 * inputs, state, caches that influence results) into a flat byte image of
 * model_state_size() bytes; model_state_restore() must reproduce a bit-identical
 * continuation.  The size may depend on the loaded resource but not on the time.
 *
 * model_state_restore() gets importer-supplied bytes (a deserialized state may have been
 * altered: the layer has checked the header, sizes and the token, not the payload) and the
 * state-machine state recorded with them (`mode`: after initialization the parameters must
 * be valid).  It must check the payload (finite values, counts within the compiled sizes,
 * consistency) BEFORE changing anything, and reject a bad one with StatusError and a
 * message, leaving the instance as it was. */
size_t model_state_size(const ModelInstance *comp);
void model_state_save(const ModelInstance *comp, void *buffer);
Status model_state_restore(ModelInstance *comp, const void *buffer, Mode mode);

#ifdef __cplusplus
}
#endif

#endif /* FMU_MODEL_H */
