/*
 * cosimulation.c -- the version-independent co-simulation core (see cosimulation.h).
 *
 * Everything that FMI 2 and FMI 3 share lives here once: instance creation, logging,
 * the variable-access rules of the FMI state machine, start values, the communication
 * step bookkeeping and the FMU-state container.  The adapters only translate types and
 * decide in which modes a function may be called.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _WIN32
#include <wchar.h>
#define WIN32_LEAN_AND_MEAN
#define NOMINMAX
#include <windows.h>
#endif

#include "cosimulation.h"
#include "fmu_variables.h"

/* Long enough for a path and a few numbers; longer messages are cut with "...". */
#define MESSAGE_SIZE 2048

/* Relative tolerance for comparing the importer's communication point with the FMU time. */
#define TIME_TOLERANCE 1e-9

/* ===================================================================== logging */

static int category_for_status(Status status)
{
    switch (status) {
    case StatusWarning: return FMU_LOG_STATUS_WARNING;
    case StatusDiscard: return FMU_LOG_STATUS_DISCARD;
    case StatusError:   return FMU_LOG_STATUS_ERROR;
    case StatusFatal:   return FMU_LOG_STATUS_FATAL;
    case StatusOK:
    default:            return FMU_LOG_EVENTS;
    }
}

static void log_message_va(const ModelInstance *comp, Status status, int category,
                           const char *format, va_list args)
{
    char message[MESSAGE_SIZE];
    int n;

    if (comp == NULL || comp->host.sink == NULL || format == NULL) {
        return;
    }
    if (category < 0 || (size_t)category >= fmu_log_category_count) {
        category = category_for_status(status);
    }
    if (status < StatusWarning) {
        if (!comp->logging_on || !(comp->log_category_mask & (1u << (unsigned)category))) {
            return;
        }
    }
    n = vsnprintf(message, sizeof message, format, args);
    if (n < 0) {
        snprintf(message, sizeof message, "(message could not be formatted: %s)", format);
    } else if ((size_t)n >= sizeof message) {
        memcpy(message + sizeof message - 4, "...", 4);
    }
    comp->host.sink(comp, status, fmu_log_category_names[category], message);
}

void fmu_log(const ModelInstance *comp, Status status, int category, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    log_message_va(comp, status, category, format, args);
    va_end(args);
}

Status fmu_result(ModelInstance *comp, Status status)
{
    if (comp == NULL) {
        return status;
    }
    if (status == StatusFatal) {
        comp->mode = ModeFatal;
    } else if (status == StatusError && comp->mode != ModeFatal) {
        comp->mode = ModeError;
    }
    return status;
}

Status fmu_argument_error(ModelInstance *comp, const char *function, const char *format, ...)
{
    char detail[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(detail, sizeof detail, format, args);
    va_end(args);
    fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s: %s", function, detail);
    return fmu_result(comp, StatusError);
}

Status fmu_unsupported(ModelInstance *comp, const char *function, const char *reason)
{
    fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s is not supported by %s: %s", function,
            fmu_model_identifier, reason);
    return fmu_result(comp, StatusError);
}

const char *fmu_mode_name(const ModelInstance *comp, Mode mode)
{
    const bool fmi2 = comp != NULL && comp->fmi_version == 2;
    switch (mode) {
    case ModeInstantiated:   return fmi2 ? "instantiated" : "Instantiated";
    case ModeInitialization: return fmi2 ? "initializationMode" : "Initialization Mode";
    case ModeStep:           return fmi2 ? "stepComplete" : "Step Mode";
    case ModeStepFailed:     return fmi2 ? "stepFailed" : "Step Mode (step discarded)";
    case ModeTerminated:     return fmi2 ? "terminated" : "Terminated";
    case ModeError:          return fmi2 ? "error" : "Error";
    case ModeFatal:          return fmi2 ? "fatal" : "Fatal";
    default:                 return "unknown";
    }
}

bool fmu_allowed(ModelInstance *comp, const char *function, unsigned allowed_modes)
{
    char allowed[256] = "";
    unsigned bit;

    if (comp->mode & allowed_modes) {
        return true;
    }
    for (bit = 1u; bit <= (unsigned)ModeFatal; bit <<= 1) {
        if (allowed_modes & bit) {
            if (allowed[0] != '\0') {
                strncat(allowed, ", ", sizeof allowed - strlen(allowed) - 1);
            }
            strncat(allowed, fmu_mode_name(comp, (Mode)bit), sizeof allowed - strlen(allowed) - 1);
        }
    }
    fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s must not be called in state %s (allowed in: %s)",
            function, fmu_mode_name(comp, comp->mode), allowed[0] ? allowed : "no state");
    fmu_result(comp, StatusError);
    return false;
}

/* ===================================================================== memory */

void *fmu_calloc(const ModelInstance *comp, size_t count, size_t size)
{
    void *pointer;
    if (count == 0 || size == 0) {
        count = 1;
        size = 1;
    }
    if (size > SIZE_MAX / count) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "allocation of %zu x %zu bytes overflows", count, size);
        return NULL;
    }
    pointer = comp->host.allocate(count, size);
    if (pointer == NULL) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "out of memory (%zu bytes requested)", count * size);
        return NULL;
    }
    /* FMI 2 asks the host for calloc semantics; do not depend on it. */
    memset(pointer, 0, count * size);
    return pointer;
}

void fmu_free(const ModelInstance *comp, void *pointer)
{
    if (pointer != NULL) {
        comp->host.release(pointer);
    }
}

static char *duplicate(const ModelInstance *comp, const char *text, size_t extra)
{
    size_t length = strlen(text);
    char *copy = (char *)fmu_calloc(comp, length + 1 + extra, 1);
    if (copy != NULL) {
        memcpy(copy, text, length);
    }
    return copy;
}

/* ===================================================================== variables */

const char *fmu_variable_name(ValueReference vr)
{
    return vr < fmu_variable_count ? fmu_variables[vr].name : "?";
}

Status fmu_no_variable(const ModelInstance *comp, const char *type, ValueReference vr)
{
    fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "no %s variable with value reference %u", type, (unsigned)vr);
    return StatusError;
}

static Status not_settable(const ModelInstance *comp, ValueReference vr)
{
    fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "'%s' (value reference %u) cannot be set",
            fmu_variable_name(vr), (unsigned)vr);
    return StatusError;
}

Status fmu_get_real_field(const ModelInstance *comp, ValueReference vr, const double *field, double *value)
{
    if (field == NULL) return fmu_no_variable(comp, "Real", vr);
    *value = *field;
    return StatusOK;
}

Status fmu_set_real_field(const ModelInstance *comp, ValueReference vr, double *field, double value)
{
    if (field == NULL) return not_settable(comp, vr);
    *field = value;
    return StatusOK;
}

Status fmu_get_integer_field(const ModelInstance *comp, ValueReference vr, const int *field, int *value)
{
    if (field == NULL) return fmu_no_variable(comp, "Integer", vr);
    *value = *field;
    return StatusOK;
}

Status fmu_set_integer_field(const ModelInstance *comp, ValueReference vr, int *field, int value)
{
    if (field == NULL) return not_settable(comp, vr);
    *field = value;
    return StatusOK;
}

static const char *type_name(const ModelInstance *comp, VariableType type)
{
    const bool fmi2 = comp->fmi_version == 2;
    switch (type) {
    case TypeReal:    return fmi2 ? "Real" : "Float64";
    case TypeInteger: return fmi2 ? "Integer" : "Int32";
    case TypeBoolean: return "Boolean";
    case TypeString:  return "String";
    default:          return "?";
    }
}

static const char *causality_name(Causality causality)
{
    static const char *const names[] = {"parameter", "calculatedParameter", "input", "output",
                                        "local", "independent"};
    return (unsigned)causality < sizeof names / sizeof names[0] ? names[causality] : "?";
}

static const char *variability_name(Variability variability)
{
    static const char *const names[] = {"constant", "fixed", "tunable", "discrete", "continuous"};
    return (unsigned)variability < sizeof names / sizeof names[0] ? names[variability] : "?";
}

static const VariableInfo *lookup(ModelInstance *comp, const char *function, ValueReference vr,
                                  VariableType type)
{
    const VariableInfo *info;
    if (vr >= fmu_variable_count) {
        fmu_argument_error(comp, function, "value reference %u does not exist (this FMU has 0..%zu)",
                           (unsigned)vr, fmu_variable_count - 1);
        return NULL;
    }
    info = &fmu_variables[vr];
    if (info->type != type) {
        fmu_argument_error(comp, function, "'%s' (value reference %u) is of type %s, not %s",
                           info->name, (unsigned)vr, type_name(comp, info->type), type_name(comp, type));
        return NULL;
    }
    return info;
}

/* Which variables an importer may set in which state (FMI 2.0 section 3.2.3 / FMI 3.0
 * section 4.2, co-simulation without event mode). */
static bool may_set(const VariableInfo *info, Mode mode)
{
    if (info->variability == VariabilityConstant || info->causality == CausalityIndependent ||
        info->causality == CausalityCalculatedParameter) {
        return false;
    }
    switch (mode) {
    case ModeInstantiated:
        return info->causality == CausalityParameter || info->causality == CausalityInput ||
               info->initial == InitialExact || info->initial == InitialApprox;
    case ModeInitialization:
        return info->causality == CausalityParameter || info->causality == CausalityInput ||
               info->initial == InitialExact;
    case ModeStep:
        return info->causality == CausalityInput ||
               (info->causality == CausalityParameter && info->variability == VariabilityTunable);
    default:
        return false;
    }
}

Status fmu_get_value(ModelInstance *comp, const char *function, ValueReference vr,
                     VariableType type, Value *value)
{
    const VariableInfo *info = lookup(comp, function, vr, type);
    Status status = StatusOK;

    if (info == NULL) {
        return StatusError;
    }
    if (info->causality == CausalityIndependent) {
        value->real = comp->time;
        return StatusOK;
    }
    switch (type) {
    case TypeReal:    status = model_get_real(comp, vr, &value->real); break;
    case TypeInteger: status = model_get_integer(comp, vr, &value->integer); break;
    case TypeBoolean: status = model_get_boolean(comp, vr, &value->boolean); break;
    case TypeString:  status = model_get_string(comp, vr, &value->string); break;
    default:          status = StatusError; break;
    }
    if (status > StatusWarning) {
        fmu_log(comp, status, FMU_LOG_BY_STATUS, "%s: the model could not provide '%s' (value reference %u)",
                function, info->name, (unsigned)vr);
    }
    return fmu_result(comp, status);
}

Status fmu_set_value(ModelInstance *comp, const char *function, ValueReference vr,
                     VariableType type, Value value)
{
    const VariableInfo *info = lookup(comp, function, vr, type);
    Status status = StatusOK;

    if (info == NULL) {
        return StatusError;
    }
    if (!may_set(info, comp->mode)) {
        return fmu_argument_error(comp, function,
                                  "'%s' (value reference %u, causality=%s, variability=%s) cannot be set in state %s",
                                  info->name, (unsigned)vr, causality_name(info->causality),
                                  variability_name(info->variability), fmu_mode_name(comp, comp->mode));
    }
    switch (type) {
    case TypeReal:
        /* A non-finite value would silently poison the state; reject it where it enters. */
        if (!isfinite(value.real)) {
            return fmu_argument_error(comp, function, "value %g for '%s' (value reference %u) is not finite",
                                      value.real, info->name, (unsigned)vr);
        }
        status = model_set_real(comp, vr, value.real);
        break;
    case TypeInteger: status = model_set_integer(comp, vr, value.integer); break;
    case TypeBoolean: status = model_set_boolean(comp, vr, value.boolean); break;
    case TypeString:
        if (value.string == NULL) {
            return fmu_argument_error(comp, function, "NULL string for '%s' (value reference %u)",
                                      info->name, (unsigned)vr);
        }
        status = model_set_string(comp, vr, value.string);
        break;
    default:
        status = StatusError;
        break;
    }
    if (status > StatusWarning) {
        fmu_log(comp, status, FMU_LOG_BY_STATUS, "%s: the model rejected the value of '%s' (value reference %u)",
                function, info->name, (unsigned)vr);
    }
    return fmu_result(comp, status);
}

static Status apply_start_values(ModelInstance *comp)
{
    size_t vr;
    for (vr = 0; vr < fmu_variable_count; vr++) {
        const VariableInfo *info = &fmu_variables[vr];
        Status status = StatusOK;
        if (!info->has_start || info->causality == CausalityIndependent) {
            continue;
        }
        switch (info->type) {
        case TypeReal:    status = model_set_real(comp, (ValueReference)vr, info->start_real); break;
        case TypeInteger: status = model_set_integer(comp, (ValueReference)vr, info->start_integer); break;
        case TypeBoolean: status = model_set_boolean(comp, (ValueReference)vr, info->start_integer != 0); break;
        case TypeString:  status = model_set_string(comp, (ValueReference)vr, info->start_string); break;
        default:          status = StatusError; break;
        }
        if (status > StatusWarning) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                    "the start value of '%s' (value reference %u) was rejected by the model",
                    info->name, (unsigned)vr);
            return StatusError;
        }
    }
    return StatusOK;
}

/* ===================================================================== bounds */

/* Shortest of %.15g / %.17g that reads back as x (1e-12, not 9.9999999999999998e-13). */
static const char *real_text(char buffer[32], double x)
{
    snprintf(buffer, 32, "%.15g", x);
    if (strtod(buffer, NULL) != x) snprintf(buffer, 32, "%.17g", x);
    return buffer;
}

Status fmu_check_substeps(const ModelInstance *comp, ValueReference vr, double internal_step, double step)
{
    const double n = step / internal_step;
    char a[32], b[32], c[32];
    if (!(internal_step > 0.0) || !(n <= FMU_MAX_SUBSTEPS)) {
        fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS,
                "doStep: communicationStepSize = %s s needs %.3g internal steps of %s = %s s, more than "
                "the bound of %.0e per communication step (the step is not done; use communication steps of "
                "at most %s s)", real_text(a, step), n, fmu_variable_name(vr), real_text(b, internal_step),
                FMU_MAX_SUBSTEPS, real_text(c, FMU_MAX_SUBSTEPS * internal_step));
        return StatusDiscard;
    }
    return StatusOK;
}

Status fmu_check_internal_step(const ModelInstance *comp, ValueReference vr, double internal_step,
                               double minimum, double default_step)
{
    char a[32], b[32], c[32];
    if (!(internal_step >= minimum)) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "%s = %s s: below the minimum %s s (a communication step of %s s, the default "
                "experiment step, would need %.3g internal steps; the bound is %.0e per communication step)",
                fmu_variable_name(vr), real_text(a, internal_step), real_text(b, minimum), real_text(c, default_step),
                default_step / internal_step, FMU_MAX_SUBSTEPS);
        return StatusError;
    }
    return StatusOK;
}

bool fmu_all_finite(const void *p, size_t n)
{
    const unsigned char *bytes = (const unsigned char *)p;
    size_t i;
    for (i = 0; i < n; i++) {
        double x;
        memcpy(&x, bytes + i * sizeof x, sizeof x);
        if (!isfinite(x)) return false;
    }
    return true;
}

/* ===================================================================== resources */

static int hex_digit(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static bool equals_ignoring_case(const char *a, size_t length, const char *b)
{
    size_t i;
    if (strlen(b) != length) return false;
    for (i = 0; i < length; i++) {
        char x = a[i], y = b[i];
        if (x >= 'A' && x <= 'Z') x = (char)(x - 'A' + 'a');
        if (y >= 'A' && y <= 'Z') y = (char)(y - 'A' + 'a');
        if (x != y) return false;
    }
    return true;
}

/* file:///dir/a%20b/resources, file:/dir/..., file://localhost/dir/... -> "/dir/a b/resources/".
 * Anything else: a warning and NULL (a model that needs resources reports the error). */
static char *uri_to_path(ModelInstance *comp, const char *uri)
{
    const char *p;
    char *path, *out;

    if (strncmp(uri, "file:", 5) != 0) {
        fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                "resource location '%s' is not a file URI: resources are not available", uri);
        return NULL;
    }
    p = uri + 5;
    if (p[0] == '/' && p[1] == '/') {
        const char *authority = p + 2;
        const char *end = strchr(authority, '/');
        size_t length = end ? (size_t)(end - authority) : strlen(authority);
        if (length > 0 && !equals_ignoring_case(authority, length, "localhost")) {
            fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                    "resource location '%s' names a remote host: resources are not available", uri);
            return NULL;
        }
        p = authority + length;
    }
    if (p[0] != '/') {
        fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                "resource location '%s' is not an absolute file URI: resources are not available", uri);
        return NULL;
    }
    path = (char *)fmu_calloc(comp, strlen(p) + 2, 1);
    if (path == NULL) {
        return NULL;
    }
    for (out = path; *p != '\0'; p++) {
        if (*p == '%') {
            int high = hex_digit(p[1]);
            int low = high < 0 ? -1 : hex_digit(p[2]);
            if (low < 0 || (high == 0 && low == 0)) {
                fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                        "resource location '%s' has an invalid percent escape: resources are not available", uri);
                fmu_free(comp, path);
                return NULL;
            }
            *out++ = (char)(high * 16 + low);
            p += 2;
        } else {
            *out++ = *p;
        }
    }
    if (out == path || out[-1] != '/') {
        *out++ = '/';
    }
    *out = '\0';
#ifdef _WIN32
    /* file:///C:/dir or file:///C%3A/dir -> "C:/dir" (a Windows path has no leading slash
     * before the drive; checked after decoding, the colon may be percent-encoded) */
    if (((path[1] >= 'A' && path[1] <= 'Z') || (path[1] >= 'a' && path[1] <= 'z')) && path[2] == ':') {
        memmove(path, path + 1, strlen(path));
    }
#endif
    return path;
}

/* fopen(path, "rb") of a UTF-8 path.  A decoded FMI 2 URI is UTF-8 (RFC 3986 percent-encodes
 * UTF-8) and an FMI 3 resourcePath is UTF-8; Windows' narrow fopen reads the ANSI code page,
 * so there the path is widened and opened with _wfopen.  A path that is not valid UTF-8
 * (an importer passing an ANSI path) is opened as it is. */
static FILE *open_for_reading(const ModelInstance *comp, const char *path)
{
#ifdef _WIN32
    int n = MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, path, -1, NULL, 0);
    if (n > 0) {
        FILE *file = NULL;
        wchar_t *wide = (wchar_t *)fmu_calloc(comp, (size_t)n, sizeof(wchar_t));
        if (wide == NULL) {
            return NULL;
        }
        if (MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, path, -1, wide, n) == n) {
            file = _wfopen(wide, L"rb");
        }
        fmu_free(comp, wide);
        return file;
    }
#else
    (void)comp;
#endif
    return fopen(path, "rb");
}

static char *directory_path(ModelInstance *comp, const char *path)
{
    size_t length = strlen(path);
    char *copy = duplicate(comp, path, 1);
    if (copy != NULL && (length == 0 || copy[length - 1] != '/')) {
        copy[length] = '/';
    }
    return copy;
}

/* A resource larger than this is refused (the catenary's is a few MB for a 10-span
 * section at 0.25 m elements). */
#define MAX_RESOURCE_SIZE ((size_t)1 << 30)

/* Open a resource for reading: the path from the resource location, fopen'd as UTF-8;
 * NULL and logged if it cannot be.  The returned path is fmu_free'd by the caller. */
static FILE *open_resource(const ModelInstance *comp, const char *file_name, char **path_out)
{
    char *path;
    FILE *file;
    *path_out = NULL;
    if (comp->resource_dir == NULL) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "resource '%s' needed but the importer gave no usable resource location", file_name);
        return NULL;
    }
    path = (char *)fmu_calloc(comp, strlen(comp->resource_dir) + strlen(file_name) + 1, 1);
    if (path == NULL) {
        return NULL;
    }
    strcpy(path, comp->resource_dir);
    strcat(path, file_name);
    file = open_for_reading(comp, path);
    if (file == NULL) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "cannot open resource file '%s'", path);
        fmu_free(comp, path);
        return NULL;
    }
    *path_out = path;
    return file;
}

/* Read in growing chunks, without trusting fseek/ftell: for a directory in place of the
 * file ftell reports 2^63 - 1 on ext4 (an allocation of 8 EiB was attempted), for a pipe
 * nothing. */
char *fmu_read_resource(const ModelInstance *comp, const char *file_name, size_t *size)
{
    char *path, *buffer = NULL;
    size_t capacity = 1u << 16, length = 0;
    FILE *file = open_resource(comp, file_name, &path);
    bool ok = true;

    if (file == NULL) {
        return NULL;
    }
    buffer = (char *)fmu_calloc(comp, capacity + 1, 1);
    ok = buffer != NULL;
    while (ok) {
        size_t n;
        if (length == capacity) {
            char *bigger;
            if (capacity >= MAX_RESOURCE_SIZE) {
                fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "resource file '%s' is larger than %zu bytes", path,
                        MAX_RESOURCE_SIZE);
                ok = false;
                break;
            }
            bigger = (char *)fmu_calloc(comp, 2 * capacity + 1, 1);
            if (bigger == NULL) {
                ok = false;
                break;
            }
            memcpy(bigger, buffer, length);
            fmu_free(comp, buffer);
            buffer = bigger;
            capacity *= 2;
        }
        n = fread(buffer + length, 1, capacity - length, file);
        length += n;
        if (n == 0) {
            if (ferror(file)) {
                fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "cannot read resource file '%s' (a directory?)", path);
                ok = false;
            }
            break;
        }
    }
    fclose(file);
    fmu_free(comp, path);
    if (!ok) {
        fmu_free(comp, buffer);
        return NULL;
    }
    buffer[length] = '\0';
    if (size != NULL) {
        *size = length;
    }
    return buffer;
}

/* The size is counted by reading the file once through a small buffer (fseek/ftell are
 * not trusted, as above), then the file is rewound for the caller. */
FILE *fmu_open_resource(const ModelInstance *comp, const char *file_name, size_t *size)
{
    char *path, chunk[1 << 14];
    size_t length = 0, n;
    FILE *file = open_resource(comp, file_name, &path);
    if (file == NULL) {
        return NULL;
    }
    while ((n = fread(chunk, 1, sizeof chunk, file)) > 0 && length <= MAX_RESOURCE_SIZE) {
        length += n;
    }
    if (ferror(file) || length > MAX_RESOURCE_SIZE || fseek(file, 0L, SEEK_SET) != 0) {
        if (length > MAX_RESOURCE_SIZE) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "resource file '%s' is larger than %zu bytes", path,
                    MAX_RESOURCE_SIZE);
        } else {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "cannot read resource file '%s' (a directory?)", path);
        }
        fclose(file);
        fmu_free(comp, path);
        return NULL;
    }
    fmu_free(comp, path);
    *size = length;
    return file;
}

/* ===================================================================== life cycle */

ModelInstance *fmu_create(const HostCallbacks *host, int fmi_version, const char *instance_name,
                          const char *token, const char *resource_location,
                          bool location_is_uri, bool logging_on)
{
    ModelInstance *comp;

    if (host == NULL || host->allocate == NULL || host->release == NULL) {
        return NULL;
    }
    comp = (ModelInstance *)host->allocate(1, sizeof *comp);
    if (comp == NULL) {
        return NULL;
    }
    memset(comp, 0, sizeof *comp);
    comp->host = *host;
    comp->fmi_version = fmi_version;
    comp->mode = ModeInstantiated;
    comp->logging_on = logging_on;
    comp->log_category_mask = 0xFFFFFFFFu;

    if (instance_name == NULL || instance_name[0] == '\0') {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "instantiate: instanceName must be a non-empty string");
        fmu_destroy(comp);
        return NULL;
    }
    comp->instance_name = duplicate(comp, instance_name, 0);
    if (comp->instance_name == NULL) {
        fmu_destroy(comp);
        return NULL;
    }
    if (token == NULL || strcmp(token, fmu_instantiation_token) != 0) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "instantiate: token '%s' does not match this binary's '%s' "
                "(modelDescription.xml and binary are from different builds)",
                token ? token : "(null)", fmu_instantiation_token);
        fmu_destroy(comp);
        return NULL;
    }
    if (resource_location != NULL && resource_location[0] != '\0') {
        comp->resource_dir = location_is_uri ? uri_to_path(comp, resource_location)
                                             : directory_path(comp, resource_location);
    }
    if (model_instantiate(comp) > StatusWarning || apply_start_values(comp) > StatusWarning) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "instantiate: the model could not be instantiated");
        fmu_destroy(comp);
        return NULL;
    }
    fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "instantiated %s (FMI %d), resources in '%s'",
            fmu_model_identifier, fmi_version, comp->resource_dir ? comp->resource_dir : "(none)");
    return comp;
}

void fmu_destroy(ModelInstance *comp)
{
    void (*release)(void *);
    if (comp == NULL) {
        return;
    }
    if (comp->model != NULL) {
        model_free(comp);
    }
    release = comp->host.release;
    if (comp->resource_dir != NULL) release(comp->resource_dir);
    if (comp->instance_name != NULL) release(comp->instance_name);
    release(comp);
}

Status fmu_set_debug_logging(ModelInstance *comp, bool logging_on, size_t n_categories,
                             const char *const categories[])
{
    size_t i, j;
    uint32_t mask = 0;

    if (n_categories > 0 && categories == NULL) {
        return fmu_argument_error(comp, "setDebugLogging", "categories is NULL but nCategories = %zu", n_categories);
    }
    for (i = 0; i < n_categories; i++) {
        for (j = 0; j < fmu_log_category_count; j++) {
            if (categories[i] != NULL && strcmp(categories[i], fmu_log_category_names[j]) == 0) {
                break;
            }
        }
        if (j == fmu_log_category_count) {
            return fmu_argument_error(comp, "setDebugLogging", "unknown log category '%s'",
                                      categories[i] ? categories[i] : "(null)");
        }
        mask |= 1u << j;
    }
    comp->logging_on = logging_on;
    if (n_categories == 0) {
        comp->log_category_mask = 0xFFFFFFFFu;
    } else if (logging_on) {
        comp->log_category_mask = mask;
    } else {
        comp->log_category_mask &= ~mask;
    }
    return StatusOK;
}

Status fmu_setup_experiment(ModelInstance *comp, double start_time, bool stop_time_defined,
                            double stop_time)
{
    if (!isfinite(start_time)) {
        return fmu_argument_error(comp, "setupExperiment", "startTime = %g is not finite", start_time);
    }
    if (stop_time_defined && !(stop_time >= start_time)) {
        return fmu_argument_error(comp, "setupExperiment", "stopTime = %g is before startTime = %g",
                                  stop_time, start_time);
    }
    comp->start_time = start_time;
    comp->time = start_time;
    comp->stop_time_defined = stop_time_defined;
    comp->stop_time = stop_time_defined ? stop_time : 0.0; /* an undefined stopTime may be any bits */
    return StatusOK;
}

Status fmu_enter_initialization(ModelInstance *comp)
{
    Status status = model_enter_initialization(comp);
    if (status <= StatusWarning) {
        comp->mode = ModeInitialization;
        fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "entered initialization mode at t = %.17g", comp->time);
    }
    return fmu_result(comp, status);
}

Status fmu_exit_initialization(ModelInstance *comp)
{
    Status status = model_exit_initialization(comp);
    if (status <= StatusWarning) {
        comp->mode = ModeStep;
        comp->last_successful_time = comp->time;
        fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "initialized at t = %.17g", comp->time);
    } else {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "exitInitializationMode: initialization failed");
    }
    return fmu_result(comp, status);
}

Status fmu_terminate(ModelInstance *comp)
{
    Status status = model_terminate(comp);
    if (status <= StatusWarning) {
        comp->mode = ModeTerminated;
    }
    return fmu_result(comp, status);
}

Status fmu_reset(ModelInstance *comp)
{
    Status status = model_reset(comp);
    if (status <= StatusWarning) {
        comp->time = 0.0;
        comp->start_time = 0.0;
        comp->stop_time_defined = false;
        comp->stop_time = 0.0;
        comp->last_successful_time = 0.0;
        comp->terminate_requested = false;
        comp->mode = ModeInstantiated;
        status = apply_start_values(comp);
    }
    return fmu_result(comp, status);
}

/* ===================================================================== step */

Status fmu_do_step(ModelInstance *comp, double current_point, double step_size)
{
    const double tolerance = TIME_TOLERANCE * fmax(1.0, fabs(comp->time));
    Status status;

    if (!isfinite(step_size) || !(step_size > 0.0)) {
        return fmu_argument_error(comp, "doStep", "communicationStepSize = %g must be finite and > 0", step_size);
    }
    if (!isfinite(current_point + step_size)) {
        return fmu_argument_error(comp, "doStep", "currentCommunicationPoint + communicationStepSize = %.17g + %.17g "
                                  "is not finite", current_point, step_size);
    }
    if (!isfinite(current_point) || fabs(current_point - comp->time) > tolerance) {
        return fmu_argument_error(comp, "doStep",
                                  "currentCommunicationPoint = %.17g but the FMU is at t = %.17g "
                                  "(steps must be contiguous; restore an FMU state to go back)",
                                  current_point, comp->time);
    }
    if (comp->stop_time_defined && current_point + step_size > comp->stop_time + tolerance) {
        return fmu_argument_error(comp, "doStep", "the step to t = %.17g goes beyond stopTime = %.17g",
                                  current_point + step_size, comp->stop_time);
    }
    /* Take the importer's time, so that rounding differences below the tolerance do not
     * accumulate between the two clocks. */
    comp->time = current_point;
    status = model_do_step(comp, step_size);
    if (status <= StatusWarning) {
        comp->time = current_point + step_size;
        comp->last_successful_time = comp->time;
    } else if (status == StatusDiscard) {
        comp->last_successful_time = comp->time;
        fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS, "doStep: step from t = %.17g discarded", current_point);
        if (comp->fmi_version == 2) {
            comp->mode = ModeStepFailed;
        }
    } else {
        fmu_log(comp, status, FMU_LOG_BY_STATUS, "doStep: step from t = %.17g failed", current_point);
    }
    return fmu_result(comp, status);
}

/* ===================================================================== FMU state */

/* A state is one flat, self-describing block: this header, then the model's image.  The
 * serialized form is the block itself, so serialize/deserialize are copies plus checks. */
typedef struct {
    uint32_t magic;
    uint32_t format_version;
    uint64_t total_size;
    uint64_t token_hash;    /* rejects states of another model or build */
    uint64_t model_size;
    double time;
    double start_time;
    double stop_time;
    double last_successful_time;
    int32_t mode;
    int32_t stop_time_defined;
    int32_t terminate_requested;
    int32_t fmi_version;
} StateHeader;

#define STATE_MAGIC 0x53554D46u /* "FMUS" */
#define STATE_FORMAT_VERSION 1u

static uint64_t token_hash(void)
{
    /* FNV-1a, 64 bit */
    uint64_t hash = UINT64_C(14695981039346656037);
    const unsigned char *p;
    for (p = (const unsigned char *)fmu_instantiation_token; *p != '\0'; p++) {
        hash ^= *p;
        hash *= UINT64_C(1099511628211);
    }
    return hash;
}

/* Checks a header read from an importer-supplied buffer against this instance. */
static bool state_header_valid(ModelInstance *comp, const char *function, const StateHeader *header,
                               size_t size)
{
    const uint32_t restorable = ModeInstantiated | ModeInitialization | ModeStep | ModeStepFailed |
                                ModeTerminated;
    const char *problem = NULL;

    if (size < sizeof(StateHeader)) problem = "it is too small";
    else if (header->magic != STATE_MAGIC) problem = "it is not an FMU state of this FMU";
    else if (header->format_version != STATE_FORMAT_VERSION) problem = "its format version differs";
    else if (header->token_hash != token_hash()) problem = "it belongs to another model or build";
    else if (header->fmi_version != comp->fmi_version) problem = "it was made by another FMI version";
    else if (header->total_size != size) problem = "its size does not match its header";
    else if (header->model_size != model_state_size(comp)) problem = "its model part has a different size";
    else if (header->mode <= 0 || ((uint32_t)header->mode & ~restorable) != 0 ||
             (header->mode & (header->mode - 1)) != 0) problem = "its recorded state-machine state is invalid";
    else if (!isfinite(header->time) || !isfinite(header->start_time) || !isfinite(header->last_successful_time) ||
             (header->stop_time_defined && (isnan(header->stop_time) || header->stop_time < header->start_time)))
        problem = "its recorded times are not finite or inconsistent";
    else if ((header->stop_time_defined != 0 && header->stop_time_defined != 1) ||
             (header->terminate_requested != 0 && header->terminate_requested != 1))
        problem = "its recorded flags are invalid";
    if (problem != NULL) {
        fmu_argument_error(comp, function, "cannot use the FMU state: %s", problem);
        return false;
    }
    return true;
}

Status fmu_get_fmu_state(ModelInstance *comp, void **state)
{
    const size_t model_size = model_state_size(comp);
    const size_t total = sizeof(StateHeader) + model_size;
    StateHeader *header;

    if (state == NULL) {
        return fmu_argument_error(comp, "getFMUState", "FMUState pointer is NULL");
    }
    header = (StateHeader *)*state;
    if (header != NULL && (header->magic != STATE_MAGIC || header->total_size != total)) {
        /* An existing state of the wrong shape cannot be overwritten in place. */
        fmu_free(comp, header);
        header = NULL;
        *state = NULL;
    }
    if (header == NULL) {
        header = (StateHeader *)fmu_calloc(comp, 1, total);
        if (header == NULL) {
            return fmu_result(comp, StatusError);
        }
    }
    header->magic = STATE_MAGIC;
    header->format_version = STATE_FORMAT_VERSION;
    header->total_size = total;
    header->token_hash = token_hash();
    header->model_size = model_size;
    header->time = comp->time;
    header->start_time = comp->start_time;
    header->stop_time = comp->stop_time;
    header->last_successful_time = comp->last_successful_time;
    header->mode = (int32_t)comp->mode;
    header->stop_time_defined = comp->stop_time_defined;
    header->terminate_requested = comp->terminate_requested;
    header->fmi_version = comp->fmi_version;
    model_state_save(comp, (unsigned char *)header + sizeof(StateHeader));
    *state = header;
    return StatusOK;
}

Status fmu_set_fmu_state(ModelInstance *comp, const void *state)
{
    const StateHeader *header = (const StateHeader *)state;
    Status status;

    if (state == NULL) {
        return fmu_argument_error(comp, "setFMUState", "FMUState is NULL");
    }
    if (!state_header_valid(comp, "setFMUState", header, (size_t)header->total_size)) {
        return StatusError;
    }
    status = model_state_restore(comp, (const unsigned char *)state + sizeof(StateHeader), (Mode)header->mode);
    if (status > StatusWarning) {
        fmu_log(comp, status, FMU_LOG_BY_STATUS, "setFMUState: the model could not restore its state");
        return fmu_result(comp, status);
    }
    comp->time = header->time;
    comp->start_time = header->start_time;
    comp->stop_time = header->stop_time;
    comp->last_successful_time = header->last_successful_time;
    comp->stop_time_defined = header->stop_time_defined != 0;
    comp->terminate_requested = header->terminate_requested != 0;
    comp->mode = (Mode)header->mode;
    return status;
}

Status fmu_free_fmu_state(ModelInstance *comp, void **state)
{
    if (state == NULL) {
        return fmu_argument_error(comp, "freeFMUState", "FMUState pointer is NULL");
    }
    fmu_free(comp, *state);
    *state = NULL;
    return StatusOK;
}

Status fmu_serialized_size(ModelInstance *comp, const void *state, size_t *size)
{
    const StateHeader *header = (const StateHeader *)state;
    if (state == NULL || size == NULL) {
        return fmu_argument_error(comp, "serializedFMUStateSize", "FMUState or size is NULL");
    }
    if (header->magic != STATE_MAGIC) {
        return fmu_argument_error(comp, "serializedFMUStateSize", "not an FMU state of this FMU");
    }
    *size = (size_t)header->total_size;
    return StatusOK;
}

Status fmu_serialize(ModelInstance *comp, const void *state, unsigned char *buffer, size_t size)
{
    const StateHeader *header = (const StateHeader *)state;
    if (state == NULL || buffer == NULL) {
        return fmu_argument_error(comp, "serializeFMUState", "FMUState or buffer is NULL");
    }
    if (header->magic != STATE_MAGIC) {
        return fmu_argument_error(comp, "serializeFMUState", "not an FMU state of this FMU");
    }
    if (size < header->total_size) {
        return fmu_argument_error(comp, "serializeFMUState", "buffer of %zu bytes is too small (%zu needed)",
                                  size, (size_t)header->total_size);
    }
    memcpy(buffer, state, (size_t)header->total_size);
    return StatusOK;
}

Status fmu_deserialize(ModelInstance *comp, const unsigned char *buffer, size_t size, void **state)
{
    StateHeader header;
    void *copy;

    if (buffer == NULL || state == NULL) {
        return fmu_argument_error(comp, "deserializeFMUState", "buffer or FMUState pointer is NULL");
    }
    memset(&header, 0, sizeof header);
    /* The buffer need not be aligned: read the header through a copy. */
    memcpy(&header, buffer, size < sizeof header ? size : sizeof header);
    if (!state_header_valid(comp, "deserializeFMUState", &header, size)) {
        return StatusError;
    }
    copy = fmu_calloc(comp, 1, size);
    if (copy == NULL) {
        return fmu_result(comp, StatusError);
    }
    memcpy(copy, buffer, size);
    /* *state is an output only (FMI 2.0.4 / 3.0: "constructs a copy"): whatever it held on
     * entry is not ours to free. */
    *state = copy;
    return StatusOK;
}
