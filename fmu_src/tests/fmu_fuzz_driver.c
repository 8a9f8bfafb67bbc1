/*
 * fmu_fuzz_driver.c -- a fuzzer host for the FMUs of this project (any model built by
 * fmu_builder/build.py, FMI 2.0 or 3.0 co-simulation), for an ASan/UBSan build of
 * the FMU binary.  Compile with -DFMI_VERSION=2 or 3, -fsanitize=address,undefined and the
 * standard FMI headers on the include path (scripts/fuzz_fmus.py does all this).
 *
 *   fmu_fuzz_driver <binary.so> <unzipped FMU dir> <variable table> <work dir>
 *                   <master seed> <first sequence> <count> [--verbose] [--seq-seed S]
 *
 * The variable table (written by scripts/fuzz_fmus.py from the model's table) has lines
 *   token <instantiation token> | resource <file name in resources/ or -> |
 *   step <default communication step> | category <log category name> |
 *   var <vr> <R|I|B|S> <causality> <lo> <hi> <start> <name> |
 *   preset <name> <vr>=<value> <vr>=<value> ...
 * where [lo, hi] is a plausible range of the variable (the generator also draws extreme
 * values: NaN, +-inf, +-1e308, denormals, 0, -0, INT_MIN, ...).  A preset is a set of
 * parameter values that only make sense together (a Newmark scheme, a step and a stiffness
 * just below, at and above its stability limit; a valid speed profile): before
 * initialization the generator sets a whole preset now and then (sometimes with one value
 * scaled), then goes on at random.
 *
 * Sequence i of a run has its own seed, derived from (master seed, i); with --seq-seed the
 * driver runs that one sequence only (print every call with --verbose): a failing sequence
 * is reproduced from the seed printed for it.  A sequence is a random program of FMI calls
 * on up to three interleaved instances: instantiate (good, mutated, missing or
 * non-file resources, bad token, bad name), setup/enter/exit initialization, set/get of
 * random value references with random and extreme values, doStep with random, zero,
 * negative, tiny, huge or non-finite step sizes and communication points, get/set/free
 * FMU states (also across instances), serialize + mutate + deserialize, terminate, reset,
 * setDebugLogging, status queries and unsupported functions, freeInstance.  A generator
 * biased towards calls allowed in the state the driver believes the instance is in gets
 * deep into Step Mode; a share of calls is drawn without regard to the state.
 *
 * Properties checked (each violation is printed as "FINDING seq=<i> seed=<s> ..."):
 *   - every status other than OK comes with a log message of at least that status
 *     (instantiate returning NULL: an Error message);
 *   - Float64/Real values returned with OK or Warning are finite: every value a get returns,
 *     and all Real outputs, read after every call that returned OK or Warning and left the
 *     instance in Step Mode, stepFailed or Terminated (doStep, exitInitializationMode,
 *     set*, setFMUstate, terminate);
 *   - a discarded doStep leaves the outputs bit for bit as they were;
 *   - FMI 2: after the sequence, every block allocated through the host callbacks has been
 *     returned (freeInstance releases everything, after any failure);
 *   - LeakSanitizer finds no leak after the sequence (both FMI versions);
 *   - AddressSanitizer / UBSan reports and crashes abort the process: the driver prints
 *     "BEGIN seq=<i> seed=<s>" before each sequence, so the caller knows which one it was;
 *   - a sequence taking longer than SEQUENCE_SECONDS is reported as a hang (SIGALRM).
 * freeInstance is never called twice on an instance (undefined behaviour for an importer).
 * The last line is "DONE sequences=<n> findings=<k> calls=<c>".
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#if FMI_VERSION == 2
#include "fmi2Functions.h"
#elif FMI_VERSION == 3
#include "fmi3Functions.h"
#else
#error "compile with -DFMI_VERSION=2 or 3"
#endif

#if defined(__has_include)
#if __has_include(<sanitizer/lsan_interface.h>)
#include <sanitizer/lsan_interface.h>
#define HAVE_LSAN 1
#endif
#endif

#define MAX_VARS 512
#define MAX_INSTANCES 3
#define MAX_STATES 4
#define MAX_CATEGORIES 32
#define MAX_PRESETS 32
#define MAX_PRESET_VALUES 64
#define SEQUENCE_SECONDS 60

/* ===================================================================== random */

static uint64_t rng;

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

static uint64_t next(void) { return splitmix64(&rng); }
static unsigned below(unsigned n) { return n ? (unsigned)(next() % n) : 0u; }
static double uniform(void) { return (double)(next() >> 11) * (1.0 / 9007199254740992.0); }
static int chance(double p) { return uniform() < p; }

static uint64_t sequence_seed(uint64_t master, uint64_t index)
{
    uint64_t x = master * UINT64_C(0xD1B54A32D192ED03) + index;
    splitmix64(&x);
    return splitmix64(&x);
}

/* ===================================================================== the model */

typedef struct {
    unsigned vr;
    char type;            /* R I B S */
    char causality[24];
    double lo, hi, start;
    char name[96];
} Var;

static Var vars[MAX_VARS];
static int n_vars;
static char token[256];
static char resource_name[256];
static char *categories[MAX_CATEGORIES];
static int n_categories;
static double default_step = 1e-3;
static char *resource_text;       /* the good resource, for mutation */
static size_t resource_size;
static char fmu_dir[4096], work_dir[4096];

static int verbose;
/* per sequence: how often the generator ignores the rules (wrong state, wrong type, extreme value) */
static double chaos;
static uint64_t current_seq, current_seed;
static long findings, calls, steps_ok, steps_discarded, restores_ok;
static long steps_error, presets_set, output_checks;

typedef struct {
    char name[64];
    int n;
    int var[MAX_PRESET_VALUES];      /* index into vars */
    double value[MAX_PRESET_VALUES];
} Preset;

static Preset presets[MAX_PRESETS];
static int n_presets;

#define SAY(...) do { if (verbose) { printf(__VA_ARGS__); fflush(stdout); } } while (0)

static void finding(const char *kind, const char *function, const char *format, ...)
{
    va_list args;
    printf("FINDING seq=%llu seed=%llu kind=%s call=%s: ", (unsigned long long)current_seq,
           (unsigned long long)current_seed, kind, function);
    va_start(args, format);
    vprintf(format, args);
    va_end(args);
    printf("\n");
    fflush(stdout);
    findings++;
}

/* ===================================================================== logging */

static int max_message_status = -1; /* highest status logged since the call began */
static long message_count;

static void note_message(int status, const char *category, const char *message)
{
    if (status > max_message_status) max_message_status = status;
    message_count++;
    if (message == NULL || message[0] == '\0') finding("empty-message", "logger", "status %d, category %s", status,
                                                       category ? category : "(null)");
    if (verbose) printf("    [log %d %s] %s\n", status, category ? category : "(null)", message ? message : "(null)");
}

static void begin_call(const char *function)
{
    max_message_status = -1;
    calls++;
    SAY("  %s\n", function);
}

/* status as an int 0..4; instantiate failures are passed as 3 */
static void end_call(const char *function, int status)
{
    if (status != 0 && max_message_status < status) {
        finding("silent-status", function, "returned status %d with %s", status,
                max_message_status < 0 ? "no log message" : "only lower-status messages");
    }
    if (status == 4) finding("fatal", function, "returned Fatal");
    SAY("    -> %d\n", status);
}

/* ===================================================================== FMI binding */

static void *library;

static void *symbol(const char *name)
{
    void *p = dlsym(library, name);
    if (p == NULL) {
        fprintf(stderr, "missing symbol %s\n", name);
        exit(2);
    }
    return p;
}

#if FMI_VERSION == 2
typedef fmi2Component Handle;
typedef fmi2FMUstate StateHandle;
static long allocations;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[8192];
    va_list args;
    (void)env; (void)name;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    note_message((int)status, category, text);
}

static void *counting_calloc(size_t n, size_t size)
{
    void *p = calloc(n, size);
    if (p != NULL) allocations++;
    return p;
}

static void counting_free(void *p)
{
    if (p != NULL) allocations--;
    free(p);
}

static const fmi2CallbackFunctions callbacks = {logger, counting_calloc, counting_free, NULL, NULL};

#define F(name) static fmi2##name##TYPE *p_##name
F(Instantiate); F(FreeInstance); F(SetupExperiment); F(EnterInitializationMode); F(ExitInitializationMode);
F(Terminate); F(Reset); F(GetReal); F(GetInteger); F(GetBoolean); F(GetString); F(SetReal); F(SetInteger);
F(SetBoolean); F(SetString); F(DoStep); F(GetFMUstate); F(SetFMUstate); F(FreeFMUstate);
F(SerializedFMUstateSize); F(SerializeFMUstate); F(DeSerializeFMUstate); F(SetDebugLogging);
F(GetRealStatus); F(GetBooleanStatus); F(GetStatus); F(GetIntegerStatus); F(GetStringStatus);
F(GetDirectionalDerivative); F(SetRealInputDerivatives); F(GetRealOutputDerivatives); F(CancelStep);
F(EnterEventMode); F(SetTime); F(GetDerivatives);
#undef F
#define B(name) p_##name = (fmi2##name##TYPE *)symbol("fmi2" #name)
static void bind(void)
{
    B(Instantiate); B(FreeInstance); B(SetupExperiment); B(EnterInitializationMode); B(ExitInitializationMode);
    B(Terminate); B(Reset); B(GetReal); B(GetInteger); B(GetBoolean); B(GetString); B(SetReal); B(SetInteger);
    B(SetBoolean); B(SetString); B(DoStep); B(GetFMUstate); B(SetFMUstate); B(FreeFMUstate);
    B(SerializedFMUstateSize); B(SerializeFMUstate); B(DeSerializeFMUstate); B(SetDebugLogging);
    B(GetRealStatus); B(GetBooleanStatus); B(GetStatus); B(GetIntegerStatus); B(GetStringStatus);
    B(GetDirectionalDerivative); B(SetRealInputDerivatives); B(GetRealOutputDerivatives); B(CancelStep);
    B(EnterEventMode); B(SetTime); B(GetDerivatives);
}
#undef B
#else
typedef fmi3Instance Handle;
typedef fmi3FMUState StateHandle;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    note_message((int)status, category, message);
}

#define F(name) static fmi3##name##TYPE *p_##name
F(InstantiateCoSimulation); F(InstantiateModelExchange); F(FreeInstance); F(EnterInitializationMode);
F(ExitInitializationMode); F(Terminate); F(Reset); F(GetFloat64); F(GetInt32); F(GetBoolean); F(GetString);
F(SetFloat64); F(SetInt32); F(SetBoolean); F(SetString); F(DoStep); F(GetFMUState); F(SetFMUState);
F(FreeFMUState); F(SerializedFMUStateSize); F(SerializeFMUState); F(DeserializeFMUState); F(SetDebugLogging);
F(GetFloat32); F(SetUInt64); F(GetBinary); F(EnterEventMode); F(EnterStepMode); F(GetClock);
F(GetDirectionalDerivative); F(EnterConfigurationMode); F(UpdateDiscreteStates); F(GetOutputDerivatives);
#undef F
#define B(name) p_##name = (fmi3##name##TYPE *)symbol("fmi3" #name)
static void bind(void)
{
    B(InstantiateCoSimulation); B(InstantiateModelExchange); B(FreeInstance); B(EnterInitializationMode);
    B(ExitInitializationMode); B(Terminate); B(Reset); B(GetFloat64); B(GetInt32); B(GetBoolean); B(GetString);
    B(SetFloat64); B(SetInt32); B(SetBoolean); B(SetString); B(DoStep); B(GetFMUState); B(SetFMUState);
    B(FreeFMUState); B(SerializedFMUStateSize); B(SerializeFMUState); B(DeserializeFMUState); B(SetDebugLogging);
    B(GetFloat32); B(SetUInt64); B(GetBinary); B(EnterEventMode); B(EnterStepMode); B(GetClock);
    B(GetDirectionalDerivative); B(EnterConfigurationMode); B(UpdateDiscreteStates); B(GetOutputDerivatives);
}
#undef B
#endif

/* ===================================================================== driver's view of an instance */

enum { S_INSTANTIATED, S_INIT, S_STEP, S_STEPFAILED, S_TERMINATED, S_ERROR };

typedef struct {
    StateHandle handle;
    double time;          /* the time the state was taken at (driver's belief) */
    int mode;
} SavedState;

typedef struct {
    Handle handle;
    int mode;             /* the driver's belief */
    double time;          /* the driver's belief of the FMU time */
    SavedState states[MAX_STATES];
    int n_states;
} Instance;

static Instance instances[MAX_INSTANCES];
static int n_instances;

static const char *mode_name(int mode)
{
    static const char *const names[] = {"Instantiated", "Initialization Mode", "Step Mode", "stepFailed",
                                        "Terminated", "Error"};
    return mode >= 0 && mode <= S_ERROR ? names[mode] : "?";
}

static void after_status(Instance *in, int status)
{
    if (status >= 3) in->mode = S_ERROR;
}

/* ===================================================================== values */

static double extreme_real(void)
{
    static const double table[] = {0.0, -0.0, 1.0, -1.0, 1e308, -1e308, DBL_MAX, -DBL_MAX, 4.9406564584124654e-324,
                                   -4.9406564584124654e-324, 2.2250738585072014e-308, 1e-300, 1e-12, 1e12, 1e-7,
                                   1e-9, 1e-320, 0.5, 2.0, 1e6};
    const unsigned k = below(sizeof table / sizeof table[0] + 3);
    if (k == sizeof table / sizeof table[0]) return NAN;
    if (k == sizeof table / sizeof table[0] + 1) return INFINITY;
    if (k == sizeof table / sizeof table[0] + 2) return -INFINITY;
    return table[k];
}

static double plausible_real(const Var *v)
{
    const double r = uniform();
    if (v->start != 0.0 && chance(0.7)) return v->start * (0.5 + r);
    return v->lo + (v->hi - v->lo) * r;
}

static double random_real(const Var *v, double extreme_share)
{
    if (chance(extreme_share)) return extreme_real();
    if (v != NULL) return plausible_real(v);
    return (uniform() - 0.5) * 200.0;
}

static int random_int(const Var *v)
{
    static const int table[] = {INT_MIN, INT_MAX, -1, 0, 1, 2, 3, 4, 5, 100, -100000};
    if (v != NULL && !chance(chaos * 3.0)) {
        const int lo = (int)fmax(-1e6, v->lo), hi = (int)fmin(1e6, v->hi);
        if (chance(0.1)) return chance(0.5) ? lo - 1 : hi + 1;
        return lo + (int)below((unsigned)(hi - lo + 1));
    }
    return table[below(sizeof table / sizeof table[0])];
}

static const char *random_string(void)
{
    static const char *const table[] = {"", "x", "%s%s%n", "#r1#", "a very long string .........................."};
    return table[below(sizeof table / sizeof table[0])];
}

/* A value reference: mostly an existing variable of the type (of the causality if given). */
static unsigned pick_vr(char type, const char *causality, const Var **var)
{
    int candidates[MAX_VARS], n = 0, i;
    const int wild = chance(chaos * 0.5);
    *var = NULL;
    if (chance(chaos * 0.2)) return chance(0.5) ? (unsigned)n_vars + below(5) : (unsigned)below(UINT32_MAX);
    for (i = 0; i < n_vars; i++) {
        if (wild || (vars[i].type == type && (causality == NULL || strstr(causality, vars[i].causality))))
            candidates[n++] = i;
    }
    for (i = 0; n == 0 && i < n_vars; i++) if (vars[i].type == type) candidates[n++] = i;   /* any causality */
    if (n == 0) return (unsigned)below((unsigned)n_vars + 2);
    i = candidates[below((unsigned)n)];
    *var = &vars[i];
    return vars[i].vr;
}

/* A type for a set/get: Real mostly, else a type the model has (any type now and then). */
static char pick_type(const char *causality)
{
    static const char all[] = "RIBS";
    int i;
    if (chance(chaos)) return all[below(4)];
    if (chance(0.7)) return 'R';
    for (i = 0; i < 8; i++) {
        const Var *v = &vars[below((unsigned)n_vars)];
        if (causality == NULL || strstr(causality, v->causality)) return v->type;
    }
    return 'R';
}

/* ===================================================================== resources */

static char *make_location(const char *dir)
{
    static char buffer[2][4200];
    static int which;
    char *out = buffer[which ^= 1];
#if FMI_VERSION == 2
    snprintf(out, 4200, "file://%s", dir);
#else
    snprintf(out, 4200, "%s/", dir);
#endif
    return out;
}

static void write_file(const char *path, const char *data, size_t size)
{
    FILE *f = fopen(path, "wb");
    if (f == NULL) {
        fprintf(stderr, "cannot write %s: %s\n", path, strerror(errno));
        exit(2);
    }
    if (size > 0 && fwrite(data, 1, size, f) != size) exit(2);
    fclose(f);
}

/* A mutated copy of the good resource in <work>/mut/resources; its location. */
static const char *mutated_resource(void)
{
    static char dir[4300], path[4600];
    static const char *const tokens[] = {"nan", "inf", "-inf", "1e308", "-1e308", "0", "-0", "1e-320",
                                         "99999999999999999999", "-1", "abc", "", "2147483648", "-2147483649",
                                         "0x10", "1e", " ", "\n"};
    char *text;
    size_t size = resource_size, cap = resource_size * 2 + 256, i;
    unsigned kind = below(9);

    snprintf(dir, sizeof dir, "%s/mut", work_dir);
    mkdir(dir, 0755);
    snprintf(dir, sizeof dir, "%s/mut/resources", work_dir);
    mkdir(dir, 0755);
    snprintf(path, sizeof path, "%s/%s", dir, resource_name);
    unlink(path);
    rmdir(path);
    if (kind == 7) { /* missing file */
        SAY("  (resource: missing)\n");
        return make_location(dir);
    }
    if (kind == 8) { /* a directory where the file should be */
        mkdir(path, 0755);
        SAY("  (resource: a directory)\n");
        return make_location(dir);
    }
    text = (char *)malloc(cap);
    memcpy(text, resource_text, resource_size);
    switch (kind) {
    case 0: /* truncated */
        size = below((unsigned)resource_size + 1);
        break;
    case 1: /* bytes flipped */
        for (i = 0, kind = 1 + below(6); i < kind && size > 0; i++) text[below((unsigned)size)] ^= (char)(1u << below(8));
        break;
    case 2: /* bytes replaced by random characters */
        for (i = 0, kind = 1 + below(6); i < kind && size > 0; i++) text[below((unsigned)size)] = "0123456789.-+eE \n#x"[below(19)];
        break;
    case 3:
    case 4: { /* a number token replaced */
        int repeats = 1 + (int)below(3);
        while (repeats-- > 0 && size > 0) {
            size_t at = below((unsigned)size), start, end;
            const char *t = tokens[below(sizeof tokens / sizeof tokens[0])];
            size_t len = strlen(t);
            while (at < size && !(text[at] >= '0' && text[at] <= '9')) at++;
            if (at >= size) break;
            start = at;
            while (start > 0 && strchr("0123456789.-+eE", text[start - 1])) start--;
            end = at;
            while (end < size && strchr("0123456789.-+eE", text[end])) end++;
            if (size - (end - start) + len >= cap) break;
            memmove(text + start + len, text + end, size - end);
            memcpy(text + start, t, len);
            size = size - (end - start) + len;
        }
        break;
    }
    case 5: { /* a line duplicated or deleted */
        size_t at = below((unsigned)size), start = at, end = at;
        while (start > 0 && text[start - 1] != '\n') start--;
        while (end < size && text[end] != '\n') end++;
        if (end < size) end++;
        if (chance(0.5)) {
            memmove(text + start, text + end, size - end);
            size -= end - start;
        } else if (size + (end - start) < cap) {
            memmove(text + end + (end - start), text + end, size - end);
            memcpy(text + end, text + start, end - start);
            size += end - start;
        }
        break;
    }
    default: /* empty */
        size = 0;
        break;
    }
    write_file(path, text, size);
    free(text);
    SAY("  (resource: mutation %u, %zu bytes)\n", kind, size);
    return make_location(dir);
}

/* ===================================================================== calls */

static void check_outputs(Instance *in, const char *after);

static Instance *pick_instance(void)
{
    return n_instances ? &instances[below((unsigned)n_instances)] : NULL;
}

static void op_instantiate(void)
{
    char good_dir[4200];
    const char *location, *name = "fuzz", *tok = token;
    Instance *in;
    Handle h;
    int logging = (int)below(2);
    unsigned variant = chance(chaos * 2.0) ? below(100) : 99;

    if (n_instances >= MAX_INSTANCES) return;
    snprintf(good_dir, sizeof good_dir, "%s/resources", fmu_dir);
    location = make_location(good_dir);
    if (resource_text != NULL && chance(0.1)) location = mutated_resource();
    else if (variant < 10) location = make_location(good_dir);
    else if (variant < 14) location = NULL;
    else if (variant < 17) location = chance(0.5) ? "http://example.com/resources/" : "relative/dir";
    else if (variant < 19) location = "file:///no/such/dir%zz/";
    else if (variant < 22) tok = chance(0.5) ? "{00000000-0000-0000-0000-000000000000}" : "";
    else if (variant < 24) name = "";
    else if (variant < 26) name = "%s%n%x #r1# %%";
    else if (variant < 28) {
        static char long_name[6000];
        memset(long_name, 'n', sizeof long_name - 1);
        name = long_name;
    } else if (variant < 30) {
        static char long_dir[6000];
        memset(long_dir, 'd', sizeof long_dir - 1);
        memcpy(long_dir, "file:///", 8);
        location = long_dir;
    } else if (variant < 32) location = chance(0.5) ? "file:" : "file://";
    else if (variant < 34) location = "";
    begin_call("instantiate");
#if FMI_VERSION == 2
    h = p_Instantiate(name, chance(chaos * 0.3) ? fmi2ModelExchange : fmi2CoSimulation, tok, location, &callbacks,
                      fmi2False, logging ? fmi2True : fmi2False);
#else
    if (chance(chaos * 0.3)) {
        h = p_InstantiateModelExchange(name, tok, location, fmi3False, logging, NULL, logger);
    } else {
        fmi3ValueReference required[1] = {1};
        h = p_InstantiateCoSimulation(name, tok, location, fmi3False, logging, chance(chaos * 0.3), chance(0.5),
                                      required, chance(chaos) ? 1 : 0, NULL, logger, NULL);
    }
#endif
    end_call("instantiate", h == NULL ? 3 : 0);
    if (h == NULL) return;
    in = &instances[n_instances++];
    memset(in, 0, sizeof *in);
    in->handle = h;
    in->mode = S_INSTANTIATED;
}

static int free_state_of(Instance *in, int k)
{
    int status;
    begin_call("freeFMUstate");
#if FMI_VERSION == 2
    status = (int)p_FreeFMUstate(in->handle, &in->states[k].handle);
#else
    status = (int)p_FreeFMUState(in->handle, &in->states[k].handle);
#endif
    end_call("freeFMUstate", status);
    if (status == 0) {
        if (in->states[k].handle != NULL) finding("state-not-cleared", "freeFMUstate", "state pointer not set to NULL");
        in->states[k] = in->states[--in->n_states];
    } else {
        after_status(in, status);
    }
    return status;
}

static void op_free_instance(Instance *in)
{
    int k;
    /* an importer frees its FMU states first (they are its memory) */
    for (k = in->n_states - 1; k >= 0; k--) {
        if (free_state_of(in, k) != 0) {
            finding("state-not-freeable", "freeFMUstate", "a state could not be freed before freeInstance");
            in->states[k] = in->states[--in->n_states];
        }
    }
    begin_call("freeInstance");
    p_FreeInstance(in->handle);
    end_call("freeInstance", 0);
    *in = instances[--n_instances];
}

static double random_time(void)
{
    if (chance(chaos * 2.0)) return extreme_real();
    if (chance(0.7)) return 0.0;
    return uniform() * 10.0;
}

static void op_enter_init(Instance *in)
{
    const double start = random_time();
    const int stop_defined = chance(0.3);
    const double stop = chance(1.0 - chaos * 3.0) ? start + 0.01 + uniform() * 2.0 : random_time();
    int status;
#if FMI_VERSION == 2
    begin_call("setupExperiment");
    status = (int)p_SetupExperiment(in->handle, (fmi2Boolean)below(2), uniform(), start,
                                    stop_defined ? fmi2True : fmi2False, stop);
    end_call("setupExperiment", status);
    after_status(in, status);
    if (status >= 3 || chance(0.1)) return;
    begin_call("enterInitializationMode");
    status = (int)p_EnterInitializationMode(in->handle);
    end_call("enterInitializationMode", status);
#else
    begin_call("enterInitializationMode");
    status = (int)p_EnterInitializationMode(in->handle, (fmi3Boolean)below(2), uniform(), start, stop_defined, stop);
    end_call("enterInitializationMode", status);
#endif
    after_status(in, status);
    if (status <= 1) {
        in->mode = S_INIT;
        in->time = start;
    }
}

static void op_exit_init(Instance *in)
{
    int status;
    begin_call("exitInitializationMode");
    status = (int)p_ExitInitializationMode(in->handle);
    end_call("exitInitializationMode", status);
    after_status(in, status);
    if (status <= 1) {
        in->mode = S_STEP;
        check_outputs(in, "exitInitializationMode");
    }
}

static void op_set(Instance *in, char type)
{
    unsigned vrs[4];
    const Var *vs[4];
    size_t n = 1 + below(3), i;
    int status;
    const char *causality = in->mode == S_STEP ? "input" : (chance(0.5) ? "input" : "parameter");
    if (chance(0.05)) n = 0;
    for (i = 0; i < n; i++) vrs[i] = pick_vr(type, causality, &vs[i]);
    switch (type) {
    case 'R': {
        double values[4];
        const double extreme = chance(0.5) ? 0.0 : chaos * 2.0;
        for (i = 0; i < n; i++) values[i] = random_real(vs[i], extreme);
        begin_call("setReal");
#if FMI_VERSION == 2
        status = (int)p_SetReal(in->handle, vrs, n, values);
#else
        status = (int)p_SetFloat64(in->handle, vrs, n, values, chance(0.03) ? n + 1 : n);
#endif
        if (verbose) for (i = 0; i < n; i++) printf("    vr %u = %.17g\n", vrs[i], values[i]);
        end_call("setReal", status);
        break;
    }
    case 'I': {
        int values[4];
        for (i = 0; i < n; i++) values[i] = random_int(vs[i]);
        begin_call("setInteger");
#if FMI_VERSION == 2
        status = (int)p_SetInteger(in->handle, vrs, n, values);
#else
        status = (int)p_SetInt32(in->handle, vrs, n, values, n);
#endif
        if (verbose) for (i = 0; i < n; i++) printf("    vr %u = %d\n", vrs[i], values[i]);
        end_call("setInteger", status);
        break;
    }
    case 'B': {
#if FMI_VERSION == 2
        fmi2Boolean values[4];
        for (i = 0; i < n; i++) values[i] = (fmi2Boolean)below(3);
        begin_call("setBoolean");
        status = (int)p_SetBoolean(in->handle, vrs, n, values);
#else
        fmi3Boolean values[4];
        for (i = 0; i < n; i++) values[i] = below(2);
        begin_call("setBoolean");
        status = (int)p_SetBoolean(in->handle, vrs, n, values, n);
#endif
        end_call("setBoolean", status);
        break;
    }
    default: {
        const char *values[4];
        for (i = 0; i < n; i++) values[i] = chance(0.1) ? NULL : random_string();
        begin_call("setString");
#if FMI_VERSION == 2
        status = (int)p_SetString(in->handle, vrs, n, values);
#else
        status = (int)p_SetString(in->handle, vrs, n, values, n);
#endif
        end_call("setString", status);
        break;
    }
    }
    after_status(in, status);
    if (status <= 1) check_outputs(in, "a set");
}

static void op_get(Instance *in, char type)
{
    unsigned vrs[6];
    const Var *vs[6];
    size_t n = 1 + below(5), i;
    int status;
    for (i = 0; i < n; i++) vrs[i] = pick_vr(type, chance(0.7) ? "output" : NULL, &vs[i]);
    switch (type) {
    case 'R': {
        double values[6];
        begin_call("getReal");
#if FMI_VERSION == 2
        status = (int)p_GetReal(in->handle, vrs, n, values);
#else
        status = (int)p_GetFloat64(in->handle, vrs, n, values, n);
#endif
        end_call("getReal", status);
        if (status <= 1) {
            for (i = 0; i < n; i++) {
                if (!isfinite(values[i]))
                    finding("nonfinite-output", "getReal", "vr %u (%s) = %g with status %d (in %s)", vrs[i],
                            vs[i] ? vs[i]->name : "?", values[i], status, mode_name(in->mode));
                SAY("    vr %u = %.17g\n", vrs[i], values[i]);
            }
        }
        break;
    }
    case 'I': {
        int values[6];
        begin_call("getInteger");
#if FMI_VERSION == 2
        status = (int)p_GetInteger(in->handle, vrs, n, values);
#else
        status = (int)p_GetInt32(in->handle, vrs, n, values, n);
#endif
        end_call("getInteger", status);
        break;
    }
    case 'B': {
#if FMI_VERSION == 2
        fmi2Boolean values[6];
        begin_call("getBoolean");
        status = (int)p_GetBoolean(in->handle, vrs, n, values);
#else
        fmi3Boolean values[6];
        begin_call("getBoolean");
        status = (int)p_GetBoolean(in->handle, vrs, n, values, n);
#endif
        end_call("getBoolean", status);
        break;
    }
    default: {
        const char *values[6];
        begin_call("getString");
#if FMI_VERSION == 2
        status = (int)p_GetString(in->handle, vrs, n, values);
#else
        status = (int)p_GetString(in->handle, vrs, n, values, n);
#endif
        end_call("getString", status);
        if (status <= 1) for (i = 0; i < n; i++) if (values[i] != NULL) (void)strlen(values[i]);
        break;
    }
    }
    after_status(in, status);
}

static double random_step(void)
{
    const unsigned k = chance(1.0 - 5.0 * chaos) ? below(75) : below(100);
    if (k < 55) return default_step * (double)(1 + below(3));
    if (k < 75) return default_step * (0.05 + 4.0 * uniform());
    if (k < 80) return 1e-6 * (1.0 + uniform());
    if (k < 84) return 0.0;
    if (k < 87) return -default_step;
    if (k < 89) return 4.9406564584124654e-324;
    if (k < 91) return 1e-300;
    if (k < 93) return 1e308;
    if (k < 95) return 1e4;                   /* beyond the sub-step bound for internal steps < 1e-2 s */
    if (k < 97) return NAN;
    if (k < 98) return INFINITY;
    return default_step * 50.0;
}

/* All Real outputs (for the "Discard leaves the state as it was" property), each checked to be
 * finite if the read returned OK or Warning; `after`: the call whose result they are.  Status. */
static int get_outputs(Instance *in, double *values, unsigned *vrs, size_t *n, const char *after)
{
    int i, status;
    size_t j;
    *n = 0;
    for (i = 0; i < n_vars && *n < 64; i++)
        if (vars[i].type == 'R' && strcmp(vars[i].causality, "output") == 0) vrs[(*n)++] = vars[i].vr;
    begin_call("getReal(outputs)");
#if FMI_VERSION == 2
    status = (int)p_GetReal(in->handle, vrs, *n, values);
#else
    status = (int)p_GetFloat64(in->handle, vrs, *n, values, *n);
#endif
    end_call("getReal(outputs)", status);
    after_status(in, status);
    output_checks++;
    if (status <= 1) {
        for (j = 0; j < *n; j++) {
            if (!isfinite(values[j])) {
                const Var *v = NULL;
                for (i = 0; i < n_vars; i++) if (vars[i].vr == vrs[j]) v = &vars[i];
                finding("nonfinite-output", "getReal(outputs)", "vr %u (%s) = %g with status %d, read after %s",
                        vrs[j], v ? v->name : "?", values[j], status, after);
                break;                 /* one finding per read */
            }
        }
    }
    return status;
}

/* After a call that returned OK or Warning: all Real outputs, where the instance is in a
 * state whose outputs an importer reads (Step Mode, stepFailed, Terminated).  Not in
 * Initialization Mode: there a read may refuse parameters not set yet (with Error) and
 * change the course of the sequence; the random gets check that state. */
static void check_outputs(Instance *in, const char *after)
{
    double values[64];
    unsigned vrs[64];
    size_t n;
    if (in->mode == S_STEP || in->mode == S_STEPFAILED || in->mode == S_TERMINATED)
        get_outputs(in, values, vrs, &n, after);
}

static void op_do_step(Instance *in)
{
    double before[64], after[64];
    unsigned vrs[64];
    size_t n_out = 0, i;
    int before_status = 9;
    const double dt = random_step();
    double t = in->time;
    int status;
    if (chance(chaos * 0.3)) t = chance(0.5) ? t + 1.0 : extreme_real();
    if (in->mode == S_STEP) before_status = get_outputs(in, before, vrs, &n_out, "the previous calls");
    begin_call("doStep");
    SAY("    t = %.17g, h = %.17g\n", t, dt);
#if FMI_VERSION == 2
    status = (int)p_DoStep(in->handle, t, dt, (fmi2Boolean)below(2));
#else
    {
        fmi3Boolean event = true, terminate = true, early = true;
        fmi3Float64 last = NAN;
        status = (int)p_DoStep(in->handle, t, dt, below(2), &event, &terminate, &early, &last);
        if (status <= 2 && (!isfinite(last) || early || event))
            finding("doStep-outputs", "doStep", "output arguments not set (status %d)", status);
    }
#endif
    end_call("doStep", status);
    after_status(in, status);
    if (status <= 1) in->time = t + dt;
    if (status <= 1) steps_ok++;
    if (status == 2) steps_discarded++;
    if (status == 3) steps_error++;
#if FMI_VERSION == 2
    if (status == 2) in->mode = S_STEPFAILED;
#endif
    if (status <= 1) check_outputs(in, "doStep");
    if (status == 2 && before_status <= 1) {
        const int after_status_ = get_outputs(in, after, vrs, &n_out, "a discarded doStep");
        if (after_status_ <= 1) {
            for (i = 0; i < n_out; i++)
                if (memcmp(&before[i], &after[i], sizeof(double)) != 0) {
                    finding("discard-changed-outputs", "doStep", "vr %u: %.17g before, %.17g after the discarded step",
                            vrs[i], before[i], after[i]);
                    break;
                }
        } else {
            finding("getter-after-discard", "getReal", "outputs not readable after a discarded step (status %d)",
                    after_status_);
        }
    }
}

static void op_get_state(Instance *in)
{
    StateHandle state = NULL;
    int k = -1, status;
    if (in->n_states > 0 && chance(0.3)) k = (int)below((unsigned)in->n_states); /* overwrite in place */
    else if (in->n_states >= MAX_STATES) return;
    if (k >= 0) state = in->states[k].handle;
    begin_call("getFMUstate");
#if FMI_VERSION == 2
    status = (int)p_GetFMUstate(in->handle, &state);
#else
    status = (int)p_GetFMUState(in->handle, &state);
#endif
    end_call("getFMUstate", status);
    after_status(in, status);
    if (k >= 0) {
        /* on failure the FMU may have freed the old one (state set to NULL) or kept it */
        if (state == NULL) in->states[k] = in->states[--in->n_states];
        else { in->states[k].handle = state; if (status <= 1) { in->states[k].time = in->time; in->states[k].mode = in->mode; } }
    } else if (status <= 1 && state != NULL) {
        in->states[in->n_states].handle = state;
        in->states[in->n_states].time = in->time;
        in->states[in->n_states].mode = in->mode;
        in->n_states++;
    } else if (state != NULL) {
        finding("state-leak", "getFMUstate", "failed but returned a state (status %d)", status);
    }
}

static void op_set_state(Instance *in)
{
    Instance *owner = pick_instance();
    SavedState *s;
    int status;
    if (owner == NULL || owner->n_states == 0) return;
    s = &owner->states[below((unsigned)owner->n_states)];
    begin_call("setFMUstate");
#if FMI_VERSION == 2
    status = (int)p_SetFMUstate(in->handle, s->handle);
#else
    status = (int)p_SetFMUState(in->handle, s->handle);
#endif
    end_call("setFMUstate", status);
    after_status(in, status);
    if (status <= 1) {
        in->time = s->time;
        in->mode = s->mode;
        check_outputs(in, "setFMUstate");
    }
}

static void mutate_bytes(unsigned char *b, size_t size)
{
    const unsigned kind = below(5);
    size_t i, n;
    if (size == 0) return;
    switch (kind) {
    case 0:
        for (i = 0, n = 1 + below(4); i < n; i++) b[below((unsigned)size)] ^= (unsigned char)(1u << below(8));
        break;
    case 1: /* a double somewhere replaced by an extreme one */
        for (i = 0, n = 1 + below(3); i < n; i++) {
            double x = extreme_real();
            size_t at = size >= 8 ? 8 * below((unsigned)(size / 8)) : 0;
            if (at + 8 <= size) memcpy(b + at, &x, 8);
        }
        break;
    case 2: /* an int32 somewhere replaced */
        for (i = 0, n = 1 + below(3); i < n; i++) {
            int x = random_int(NULL);
            size_t at = size >= 4 ? 4 * below((unsigned)(size / 4)) : 0;
            if (at + 4 <= size) memcpy(b + at, &x, 4);
        }
        break;
    case 3: /* random bytes in a region */
        for (i = below((unsigned)size), n = i + 1 + below(64); i < size && i < n; i++) b[i] = (unsigned char)next();
        break;
    default: /* unchanged (size mutations are done by the caller) */
        break;
    }
}

static void op_serialize(Instance *in)
{
    SavedState *s;
    size_t size = 0, use;
    unsigned char *buffer;
    StateHandle copy = NULL;
    int status;
    if (in->n_states == 0) return;
    s = &in->states[below((unsigned)in->n_states)];
    begin_call("serializedFMUstateSize");
#if FMI_VERSION == 2
    status = (int)p_SerializedFMUstateSize(in->handle, s->handle, &size);
#else
    status = (int)p_SerializedFMUStateSize(in->handle, s->handle, &size);
#endif
    end_call("serializedFMUstateSize", status);
    after_status(in, status);
    if (status > 1 || size > (1u << 28)) return;
    buffer = (unsigned char *)malloc(size + 64);
    use = size;
    if (chance(0.05)) use = size > 0 ? below((unsigned)size) : 0;     /* too small a buffer */
    begin_call("serializeFMUstate");
#if FMI_VERSION == 2
    status = (int)p_SerializeFMUstate(in->handle, s->handle, (fmi2Byte *)buffer, use);
#else
    status = (int)p_SerializeFMUState(in->handle, s->handle, buffer, use);
#endif
    end_call("serializeFMUstate", status);
    after_status(in, status);
    if (status > 1) { free(buffer); return; }
    if (chance(0.6)) mutate_bytes(buffer, size);
    if (chance(0.1)) use = below((unsigned)size + 1);                 /* truncated */
    else if (chance(0.05)) { memset(buffer + size, 0, 64); use = size + below(64); }  /* extended */
    else use = size;
    if (in->n_states < MAX_STATES) {
        Instance *target = chance(0.7) ? in : pick_instance();
        begin_call("deserializeFMUstate");
#if FMI_VERSION == 2
        status = (int)p_DeSerializeFMUstate(target->handle, (const fmi2Byte *)buffer, use, &copy);
#else
        status = (int)p_DeserializeFMUState(target->handle, buffer, use, &copy);
#endif
        end_call("deserializeFMUstate", status);
        after_status(target, status);
        if (status <= 1 && copy != NULL && target->n_states < MAX_STATES) {
            SavedState *d = &target->states[target->n_states++];
            d->handle = copy;
            d->time = s->time;
            d->mode = s->mode;
            if (chance(0.7)) {
                begin_call("setFMUstate(deserialized)");
#if FMI_VERSION == 2
                status = (int)p_SetFMUstate(target->handle, copy);
#else
                status = (int)p_SetFMUState(target->handle, copy);
#endif
                end_call("setFMUstate(deserialized)", status);
                after_status(target, status);
                if (status <= 1) {
                    target->time = s->time;
                    target->mode = s->mode;
                    restores_ok++;
                    check_outputs(target, "setFMUstate of a deserialized state");
                }
            }
        } else if (status <= 1 && copy != NULL) {
            /* no room: free it again */
            begin_call("freeFMUstate(deserialized)");
#if FMI_VERSION == 2
            status = (int)p_FreeFMUstate(target->handle, &copy);
#else
            status = (int)p_FreeFMUState(target->handle, &copy);
#endif
            end_call("freeFMUstate(deserialized)", status);
            after_status(target, status);
        } else if (status > 1 && copy != NULL) {
            finding("state-leak", "deserializeFMUstate", "failed (status %d) but returned a state", status);
        }
    }
    free(buffer);
}

static void op_free_state(Instance *in)
{
    if (in->n_states > 0) free_state_of(in, (int)below((unsigned)in->n_states));
}

static void op_terminate(Instance *in)
{
    int status;
    begin_call("terminate");
    status = (int)p_Terminate(in->handle);
    end_call("terminate", status);
    after_status(in, status);
    if (status <= 1) {
        in->mode = S_TERMINATED;
        check_outputs(in, "terminate");
    }
}

static void op_reset(Instance *in)
{
    int status;
    begin_call("reset");
    status = (int)p_Reset(in->handle);
    end_call("reset", status);
    after_status(in, status);
    if (status <= 1) { in->mode = S_INSTANTIATED; in->time = 0.0; }
}

/* A whole preset of parameter values (sometimes one Real of it scaled: just across a limit, or
 * far), in one setReal and one setInteger call. */
static void op_preset(Instance *in)
{
    static const double factors[] = {1.0 - 1e-9, 1.0 + 1e-9, 0.5, 2.0, 10.0, 1e3, -1.0, 0.0};
    const Preset *p = &presets[below((unsigned)n_presets)];
    unsigned rvr[MAX_PRESET_VALUES], ivr[MAX_PRESET_VALUES];
    double rv[MAX_PRESET_VALUES];
    int iv[MAX_PRESET_VALUES], k;
    size_t nr = 0, ni = 0, i;
    int status = 0;
    for (k = 0; k < p->n; k++) {
        const Var *v = &vars[p->var[k]];
        if (v->type == 'R') { rvr[nr] = v->vr; rv[nr++] = p->value[k]; }
        else { ivr[ni] = v->vr; iv[ni++] = (int)p->value[k]; }
    }
    if (nr > 0 && chance(0.3)) rv[below((unsigned)nr)] *= factors[below(sizeof factors / sizeof factors[0])];
    SAY("  (preset %s)\n", p->name);
    if (nr > 0) {
        begin_call("setReal(preset)");
#if FMI_VERSION == 2
        status = (int)p_SetReal(in->handle, rvr, nr, rv);
#else
        status = (int)p_SetFloat64(in->handle, rvr, nr, rv, nr);
#endif
        if (verbose) for (i = 0; i < nr; i++) printf("    vr %u = %.17g\n", rvr[i], rv[i]);
        end_call("setReal(preset)", status);
        after_status(in, status);
    }
    if (ni > 0 && status <= 1) {
        begin_call("setInteger(preset)");
#if FMI_VERSION == 2
        status = (int)p_SetInteger(in->handle, ivr, ni, iv);
#else
        status = (int)p_SetInt32(in->handle, ivr, ni, iv, ni);
#endif
        if (verbose) for (i = 0; i < ni; i++) printf("    vr %u = %d\n", ivr[i], iv[i]);
        end_call("setInteger(preset)", status);
        after_status(in, status);
    }
    if (status <= 1) presets_set++;
}

static void op_debug_logging(Instance *in)
{
    const char *list[4];
    size_t n = below(4), i;
    int status;
    for (i = 0; i < n; i++)
        list[i] = (n_categories > 0 && !chance(chaos * 3.0)) ? categories[below((unsigned)n_categories)] : "noSuchCategory";
    begin_call("setDebugLogging");
    status = (int)p_SetDebugLogging(in->handle, below(2), n, n ? list : NULL);
    end_call("setDebugLogging", status);
    after_status(in, status);
}

/* Arguments an importer must not pass, but might: NULL arrays and pointers. */
static void op_nulls(Instance *in)
{
    int status;
    const unsigned k = below(7);
    unsigned vr = 1;
    size_t size = 0;
    const char *name = "nulls";
    begin_call("nulls");
#if FMI_VERSION == 2
    fmi2Real r = 0.0;
    switch (k) {
    case 0: name = "getReal(NULL vr)"; status = (int)p_GetReal(in->handle, NULL, 2, &r); break;
    case 1: name = "setReal(NULL values)"; status = (int)p_SetReal(in->handle, &vr, 1, NULL); break;
    case 2: name = "getFMUstate(NULL)"; status = (int)p_GetFMUstate(in->handle, NULL); break;
    case 3: name = "serializedFMUstateSize(NULL)"; status = (int)p_SerializedFMUstateSize(in->handle, NULL, &size); break;
    case 4: name = "deSerializeFMUstate(NULL)"; {
        fmi2FMUstate st = NULL;
        status = (int)p_DeSerializeFMUstate(in->handle, NULL, 100, &st);
        if (st != NULL) p_FreeFMUstate(in->handle, &st);
        break;
    }
    case 5: name = "setFMUstate(NULL)"; status = (int)p_SetFMUstate(in->handle, NULL); break;
    default: name = "getRealStatus(NULL)"; status = (int)p_GetRealStatus(in->handle, fmi2LastSuccessfulTime, NULL); break;
    }
#else
    fmi3Float64 r = 0.0;
    switch (k) {
    case 0: name = "getFloat64(NULL vr)"; status = (int)p_GetFloat64(in->handle, NULL, 2, &r, 2); break;
    case 1: name = "setFloat64(NULL values)"; status = (int)p_SetFloat64(in->handle, &vr, 1, NULL, 1); break;
    case 2: name = "getFMUState(NULL)"; status = (int)p_GetFMUState(in->handle, NULL); break;
    case 3: name = "serializedFMUStateSize(NULL)"; status = (int)p_SerializedFMUStateSize(in->handle, NULL, &size); break;
    case 4: name = "deserializeFMUState(NULL)"; {
        fmi3FMUState st = NULL;
        status = (int)p_DeserializeFMUState(in->handle, NULL, 100, &st);
        if (st != NULL) p_FreeFMUState(in->handle, &st);
        break;
    }
    case 5: name = "setFMUState(NULL)"; status = (int)p_SetFMUState(in->handle, NULL); break;
    default: {
        fmi3Boolean a = false;
        fmi3Float64 last = 0.0;
        name = "doStep(NULL outputs)";
        status = (int)p_DoStep(in->handle, in->time, default_step, false, NULL, &a, &a, &last);
        break;
    }
    }
#endif
    end_call(name, status);
    after_status(in, status);
}

static void op_misc(Instance *in)
{
    int status;
    const unsigned k = below(8);
#if FMI_VERSION == 2
    fmi2Real r = 0.0;
    fmi2Boolean b = 0;
    fmi2Status st;
    fmi2Integer i = 0;
    fmi2String s = NULL;
    fmi2ValueReference vr = 1;
    fmi2Integer order = 1;
    const char *name = "status";
    begin_call("misc");
    switch (k) {
    case 0: name = "getRealStatus"; status = (int)p_GetRealStatus(in->handle, (fmi2StatusKind)below(4), &r); break;
    case 1: name = "getBooleanStatus"; status = (int)p_GetBooleanStatus(in->handle, (fmi2StatusKind)below(4), &b); break;
    case 2: name = "getStatus"; status = (int)p_GetStatus(in->handle, fmi2DoStepStatus, &st); break;
    case 3: name = "getIntegerStatus"; status = (int)p_GetIntegerStatus(in->handle, fmi2DoStepStatus, &i); break;
    case 4: name = "getStringStatus"; status = (int)p_GetStringStatus(in->handle, fmi2PendingStatus, &s); break;
    case 5: name = "setRealInputDerivatives"; status = (int)p_SetRealInputDerivatives(in->handle, &vr, 1, &order, &r); break;
    case 6: name = "cancelStep"; status = (int)p_CancelStep(in->handle); break;
    default: name = "setTime"; status = (int)p_SetTime(in->handle, 1.0); break;
    }
    end_call(name, status);
    if (k == 0 && status <= 1 && !isfinite(r)) finding("nonfinite-output", name, "lastSuccessfulTime = %g", r);
#else
    fmi3ValueReference vr = 1;
    fmi3Float32 f = 0;
    fmi3UInt64 u = 0;
    size_t size = 0;
    fmi3Binary bin = NULL;
    fmi3Clock clock = 0;
    const char *name = "misc";
    begin_call("misc");
    switch (k) {
    case 0: name = "getFloat32"; status = (int)p_GetFloat32(in->handle, &vr, 1, &f, 1); break;
    case 1: name = "setUInt64"; status = (int)p_SetUInt64(in->handle, &vr, below(2), &u, 1); break;
    case 2: name = "getBinary"; status = (int)p_GetBinary(in->handle, &vr, 1, &size, &bin, 1); break;
    case 3: name = "enterEventMode"; status = (int)p_EnterEventMode(in->handle); break;
    case 4: name = "enterStepMode"; status = (int)p_EnterStepMode(in->handle); break;
    case 5: name = "getClock"; status = (int)p_GetClock(in->handle, &vr, 1, &clock); break;
    case 6: name = "enterConfigurationMode"; status = (int)p_EnterConfigurationMode(in->handle); break;
    default: {
        fmi3Boolean a, b, c, d, e;
        fmi3Float64 t;
        name = "updateDiscreteStates";
        status = (int)p_UpdateDiscreteStates(in->handle, &a, &b, &c, &d, &e, &t);
        break;
    }
    }
    end_call(name, status);
#endif
    after_status(in, status);
}

/* One call: mostly what the driver believes is allowed, sometimes anything. */
static void step_once(void)
{
    Instance *in = pick_instance();
    const int any = chance(chaos);
    unsigned k;
    if (in == NULL || (n_instances < MAX_INSTANCES && chance(0.04))) { op_instantiate(); return; }
    if (chance(0.02)) { op_free_instance(in); return; }
    /* (no draw for a model without presets: its sequences stay those of the same seeds before) */
    if (n_presets > 0 && (in->mode == S_INSTANTIATED || in->mode == S_INIT) && chance(0.2)) { op_preset(in); return; }
    if (any) {
        k = below(21);
    } else {
        switch (in->mode) {
        case S_INSTANTIATED: { static const unsigned m[] = {2, 2, 2, 4, 4, 5, 0, 13}; k = m[below(8)]; break; }
        case S_INIT: { static const unsigned m[] = {3, 3, 4, 4, 5, 6, 7, 7, 8, 11}; k = m[below(10)]; break; }
        case S_STEP: { static const unsigned m[] = {1, 1, 1, 1, 1, 1, 1, 1, 1, 4, 4, 4, 5, 6, 6, 6, 7, 8, 9, 10, 11,
                                                    12, 14, 15};
                       k = m[below(24)]; break; }
        case S_STEPFAILED: { static const unsigned m[] = {6, 6, 9, 10, 11, 12, 15, 16}; k = m[below(8)]; break; }
        case S_TERMINATED: { static const unsigned m[] = {6, 9, 10, 11, 12}; k = m[below(5)]; break; }
        default: { static const unsigned m[] = {6, 7, 10, 10, 12, 12, 12, 12}; k = m[below(8)]; break; }
        }
    }
    switch (k) {
    case 0: op_enter_init(in); break;              /* (also from wrong states) */
    case 1: op_do_step(in); break;
    case 2: op_enter_init(in); break;
    case 3: op_exit_init(in); break;
    case 4: op_set(in, pick_type(in->mode == S_STEP ? "input" : "input parameter")); break;
    case 5: op_set(in, pick_type(in->mode == S_STEP ? "input" : "parameter")); break;
    case 6: op_get(in, pick_type("output")); break;
    case 7: op_get(in, 'R'); break;
    case 8: op_get(in, pick_type(NULL)); break;
    case 9: op_get_state(in); break;
    case 10: op_set_state(in); break;
    case 11: op_serialize(in); break;
    case 12: op_reset(in); break;
    case 13: op_debug_logging(in); break;
    case 14: op_free_state(in); break;
    case 15: op_terminate(in); break;
    case 16: op_misc(in); break;
    case 17: op_free_instance(in); break;
    case 18: op_exit_init(in); break;
    case 20: op_nulls(in); break;
    default: op_get_state(in); break;
    }
}

/* Returns 0, or 1 after LeakSanitizer found a leak: the leaked blocks stay unreachable, so
 * every later check in this process would report them again; the caller stops the batch
 * (the Python driver goes on with the next sequence in a new process). */
static int run_sequence(uint64_t index, uint64_t seed)
{
    int length, i;
#if FMI_VERSION == 2
    const long allocations_before = allocations;
#endif
    current_seq = index;
    current_seed = seed;
    rng = seed;
    {
        const unsigned c = below(10);
        chaos = c < 4 ? 0.01 : (c < 8 ? 0.06 : 0.2);
    }
    /* drawn from the sequence's own seed (it used to be drawn before the reseeding, from what
     * the previous sequence left: a replay then ran a sequence of another length) */
    length = 5 + (int)below(120);
    printf("BEGIN seq=%llu seed=%llu\n", (unsigned long long)index, (unsigned long long)seed);
    fflush(stdout);
    alarm(SEQUENCE_SECONDS);
    for (i = 0; i < length; i++) step_once();
    while (n_instances > 0) op_free_instance(&instances[n_instances - 1]);
    alarm(0);
#if FMI_VERSION == 2
    if (allocations != allocations_before)
        finding("leak", "freeInstance", "%ld blocks allocated through the host callbacks not returned",
                allocations - allocations_before);
    allocations = allocations_before;
#endif
#ifdef HAVE_LSAN
    if (__lsan_do_recoverable_leak_check() != 0) {
        finding("leak", "freeInstance", "LeakSanitizer found a leak (report on stderr)");
        return 1;
    }
#endif
    return 0;
}

/* ===================================================================== main */

static void on_alarm(int sig)
{
    char text[160];
    int n = snprintf(text, sizeof text, "FINDING seq=%llu seed=%llu kind=hang call=-: no progress in %d s\n",
                     (unsigned long long)current_seq, (unsigned long long)current_seed, SEQUENCE_SECONDS);
    (void)sig;
    if (n > 0) { ssize_t w = write(1, text, (size_t)n); (void)w; }
    _exit(3);
}

/* " <name> <vr>=<value> ..." (after the var lines: the value references must be known). */
static void read_preset(char *text)
{
    Preset *p = &presets[n_presets];
    char *item = strtok(text, " ");
    if (item == NULL) return;
    snprintf(p->name, sizeof p->name, "%s", item);
    p->n = 0;
    while ((item = strtok(NULL, " ")) != NULL && p->n < MAX_PRESET_VALUES) {
        unsigned vr;
        double value;
        int i;
        if (sscanf(item, "%u=%lf", &vr, &value) != 2) {
            fprintf(stderr, "preset %s: cannot read '%s'\n", p->name, item);
            exit(2);
        }
        for (i = 0; i < n_vars && vars[i].vr != vr; i++) {}
        if (i == n_vars || (vars[i].type != 'R' && vars[i].type != 'I')) {
            fprintf(stderr, "preset %s: no Real or Integer variable with value reference %u\n", p->name, vr);
            exit(2);
        }
        p->var[p->n] = i;
        p->value[p->n++] = value;
    }
    if (p->n > 0) n_presets++;
}

static void read_table(const char *path)
{
    char line[8192];
    FILE *f = fopen(path, "r");
    if (f == NULL) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    while (fgets(line, sizeof line, f)) {
        char word[64];
        line[strcspn(line, "\n")] = '\0';
        if (sscanf(line, "%63s", word) != 1) continue;
        if (strcmp(word, "token") == 0) sscanf(line, "token %255s", token);
        else if (strcmp(word, "resource") == 0) sscanf(line, "resource %255s", resource_name);
        else if (strcmp(word, "step") == 0) sscanf(line, "step %lf", &default_step);
        else if (strcmp(word, "category") == 0 && n_categories < MAX_CATEGORIES) {
            char name[256];
            if (sscanf(line, "category %255s", name) == 1) categories[n_categories++] = strdup(name);
        } else if (strcmp(word, "preset") == 0 && n_presets < MAX_PRESETS) {
            read_preset(line + strlen("preset"));
        } else if (strcmp(word, "var") == 0 && n_vars < MAX_VARS) {
            Var *v = &vars[n_vars];
            char type[8];
            if (sscanf(line, "var %u %7s %23s %lf %lf %lf %95s", &v->vr, type, v->causality, &v->lo, &v->hi,
                       &v->start, v->name) == 7) {
                v->type = type[0];
                n_vars++;
            }
        }
    }
    fclose(f);
}

static void load_resource(void)
{
    char path[4600];
    FILE *f;
    long size;
    if (resource_name[0] == '\0' || strcmp(resource_name, "-") == 0) return;
    snprintf(path, sizeof path, "%s/resources/%s", fmu_dir, resource_name);
    f = fopen(path, "rb");
    if (f == NULL) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    resource_text = (char *)malloc((size_t)size + 1);
    resource_size = fread(resource_text, 1, (size_t)size, f);
    fclose(f);
}

int main(int argc, char **argv)
{
    uint64_t master, first, count, i, only = 0;
    int have_only = 0, k;
    if (argc < 8) {
        fprintf(stderr, "usage: %s <binary.so> <fmu dir> <variable table> <work dir> <master seed> <first> <count> "
                        "[--verbose] [--seq-seed S]\n", argv[0]);
        return 2;
    }
    snprintf(fmu_dir, sizeof fmu_dir, "%s", argv[2]);
    snprintf(work_dir, sizeof work_dir, "%s", argv[4]);
    master = strtoull(argv[5], NULL, 0);
    first = strtoull(argv[6], NULL, 0);
    count = strtoull(argv[7], NULL, 0);
    for (k = 8; k < argc; k++) {
        if (strcmp(argv[k], "--verbose") == 0) verbose = 1;
        else if (strcmp(argv[k], "--seq-seed") == 0 && k + 1 < argc) { only = strtoull(argv[++k], NULL, 0); have_only = 1; }
    }
    read_table(argv[3]);
    load_resource();
    library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    bind();
    signal(SIGALRM, on_alarm);
    if (have_only) {
        run_sequence(first, only);
        count = 1;
    } else {
        for (i = 0; i < count; i++) {
            if (run_sequence(first + i, sequence_seed(master, first + i)) != 0) {
                count = i + 1;
                break;
            }
        }
    }
    printf("DONE sequences=%llu findings=%ld calls=%ld steps_ok=%ld steps_discarded=%ld deserialized_restores_ok=%ld "
           "steps_error=%ld presets_set=%ld output_checks=%ld\n",
           (unsigned long long)count, findings, calls, steps_ok, steps_discarded, restores_ok, steps_error,
           presets_set, output_checks);
    fflush(stdout);
    dlclose(library);
    free(resource_text);
    for (k = 0; k < n_categories; k++) free(categories[k]);
    return findings ? 1 : 0;
}
