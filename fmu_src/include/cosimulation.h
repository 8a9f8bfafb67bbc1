/*
 * cosimulation.h -- the version-independent co-simulation core used by fmi2Functions.c and
 * fmi3Functions.c.  Models do not call these; they implement model.h.
 *
 * Every core function that returns StatusError or StatusFatal has already logged why and
 * moved the instance to ModeError / ModeFatal (FMI: after Error only reset, free, getters
 * for diagnostics and restoring an FMU state are meaningful).
 */
#ifndef FMU_COSIMULATION_H
#define FMU_COSIMULATION_H

#include "model.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A value of any FMI base type, for the element-wise getters and setters. */
typedef union {
    double real;
    int integer;
    bool boolean;
    const char *string;
} Value;

/* Creates an instance (allocated with host->allocate), checks the name and the token,
 * resolves the resource location (a file URI for FMI 2, a path for FMI 3; NULL allowed),
 * lets the model instantiate and applies the start values.  NULL on failure, after a
 * message to the host's logger. */
ModelInstance *fmu_create(const HostCallbacks *host, int fmi_version, const char *instance_name,
                          const char *token, const char *resource_location,
                          bool location_is_uri, bool logging_on);
void fmu_destroy(ModelInstance *comp);

/* State-machine check: true if comp->mode is in allowed_modes; otherwise logs
 * "<function>: not allowed in <mode> ..." and moves the instance to ModeError. */
bool fmu_allowed(ModelInstance *comp, const char *function, unsigned allowed_modes);

/* Log an error for a function this FMU does not provide, move to ModeError. */
Status fmu_unsupported(ModelInstance *comp, const char *function, const char *reason);

/* Log an error about the arguments of a call, move to ModeError, return StatusError. */
Status fmu_argument_error(ModelInstance *comp, const char *function, const char *format, ...)
    FMU_PRINTF(3, 4);

/* Status bookkeeping: Error/Fatal move the instance to ModeError/ModeFatal. */
Status fmu_result(ModelInstance *comp, Status status);

const char *fmu_mode_name(const ModelInstance *comp, Mode mode);

Status fmu_set_debug_logging(ModelInstance *comp, bool logging_on, size_t n_categories,
                             const char *const categories[]);
Status fmu_setup_experiment(ModelInstance *comp, double start_time, bool stop_time_defined,
                            double stop_time);
Status fmu_enter_initialization(ModelInstance *comp);
Status fmu_exit_initialization(ModelInstance *comp);
Status fmu_terminate(ModelInstance *comp);
Status fmu_reset(ModelInstance *comp);

/* One element: checks existence, type, the causality/variability/mode rules and (Real)
 * finiteness, then calls the model. */
Status fmu_get_value(ModelInstance *comp, const char *function, ValueReference vr,
                     VariableType type, Value *value);
Status fmu_set_value(ModelInstance *comp, const char *function, ValueReference vr,
                     VariableType type, Value value);

/* Checks the communication point and step, calls model_do_step, updates the time and
 * the mode (Discard -> ModeStepFailed for FMI 2). */
Status fmu_do_step(ModelInstance *comp, double current_point, double step_size);

Status fmu_get_fmu_state(ModelInstance *comp, void **state);
Status fmu_set_fmu_state(ModelInstance *comp, const void *state);
Status fmu_free_fmu_state(ModelInstance *comp, void **state);
Status fmu_serialized_size(ModelInstance *comp, const void *state, size_t *size);
Status fmu_serialize(ModelInstance *comp, const void *state, unsigned char *buffer, size_t size);
Status fmu_deserialize(ModelInstance *comp, const unsigned char *buffer, size_t size, void **state);

#ifdef __cplusplus
}
#endif

#endif /* FMU_COSIMULATION_H */
