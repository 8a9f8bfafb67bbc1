/*
 * model.c -- the catenary FMU: fmu_src/include/model.h implemented on the C kernel
 * (kernel.h; the algorithm of docs/architecture.md, "Step algorithm").
 *
 * Resource: resources/catenary_system.txt (fmu_builder.resource), loaded and checked at
 * instantiation.  Parameters (fixed) make the integrator at exitInitializationMode; the
 * initial state is the static equilibrium under the initial contact forces.  In
 * initialization mode the outputs follow parameters and inputs (static solve on demand),
 * so an importer can iterate the initial equilibrium with the pantographs.
 *
 * doStep: the kernel sub-steps with internal_step (a shorter last sub-step for the rest,
 * as CatenaryIntegrator.step); inputs are held over the step.  A step that fails (dropper
 * iteration not converged, non-finite result, position off the wire) returns Discard and
 * leaves the state exactly as before, so the importer may restore/retry.
 *
 * A line (WINDOWED, resources/catenary_windows.txt): the inputs x_J are line abscissae; at
 * the start of every step (and before a look-ahead, which is of the coming step) the
 * moving window is placed for the trailing pantograph and, if that changes the placement,
 * the state is moved into the new window (window.c); d->sys and d->integ are then the
 * current window's and the kernel sees window-local positions (d->local_x).
 */
#include <math.h>
#include <string.h>

#include "config.h"
#include "model.h"

#define RESOURCE_NAME "catenary_system.txt"
/* contact_solve = 1: Newton on the contact with the pantographs' laws (of a step: 1-2
 * iterations in practice; static, at initialization: a few) */
#define CS_MAX_NEWTON 30
#define CS_TOLERANCE 1e-9     /* on |F_law(F) - F| / (1 N + |F|) */
#define WINDOWS_RESOURCE_NAME "catenary_windows.txt"   /* an FMU built for a line (WINDOWED) */

static CatenaryData *data_of(const ModelInstance *comp)
{
    return (CatenaryData *)comp->model;
}

/* The kernel allocates through the host (FMI 2 allocateMemory/freeMemory). */
static void *host_calloc(void *ctx, size_t count, size_t size)
{
    return fmu_calloc((const ModelInstance *)ctx, count, size);
}

static void host_free(void *ctx, void *p)
{
    fmu_free((const ModelInstance *)ctx, p);
}

static bool same_values(const CatenaryValues *a, const CatenaryValues *b)
{
    int j;
    if (a->n_pantographs != b->n_pantographs || a->dropper_law != b->dropper_law || a->algorithm != b->algorithm
        || a->max_iterations != b->max_iterations || a->kappa != b->kappa || a->internal_step != b->internal_step
        || a->beta != b->beta || a->gamma != b->gamma || a->tolerance != b->tolerance
        || a->contact_solve != b->contact_solve)
        return false;
    for (j = 0; j < MAX_PANTOGRAPHS; j++)
        if (a->F[j] != b->F[j] || a->x[j] != b->x[j] || a->Fs0[j] != b->Fs0[j] || a->Fsdz[j] != b->Fsdz[j])
            return false;
    return true;
}

static bool same_params(const cat_params *a, const cat_params *b)
{
    return a->kappa == b->kappa && a->law == b->law && a->algorithm == b->algorithm && a->h == b->h
           && a->beta == b->beta && a->gamma == b->gamma && a->tol == b->tol && a->max_iter == b->max_iter
           && a->n_loads == b->n_loads;
}

/* ===================================================================== parameters */

static double *real_parameter_or_input(CatenaryData *d, ValueReference vr)
{
    if (fmu_in_group(vr, FMU_GROUP_F_FIRST, FMU_GROUP_F_COUNT)) return &d->v.F[vr - FMU_GROUP_F_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_x_FIRST, FMU_GROUP_x_COUNT)) return &d->v.x[vr - FMU_GROUP_x_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_F0_FIRST, FMU_GROUP_F0_COUNT)) return &d->v.F0[vr - FMU_GROUP_F0_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_Fdz_FIRST, FMU_GROUP_Fdz_COUNT)) return &d->v.Fdz[vr - FMU_GROUP_Fdz_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_Fdv_FIRST, FMU_GROUP_Fdv_COUNT)) return &d->v.Fdv[vr - FMU_GROUP_Fdv_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_lt_FIRST, FMU_GROUP_lt_COUNT)) return &d->v.law_t[vr - FMU_GROUP_lt_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_sp_FIRST, FMU_GROUP_sp_COUNT)) return &d->v.speed[vr - FMU_GROUP_sp_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_Fs0_FIRST, FMU_GROUP_Fs0_COUNT)) return &d->v.Fs0[vr - FMU_GROUP_Fs0_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_Fsdz_FIRST, FMU_GROUP_Fsdz_COUNT)) return &d->v.Fsdz[vr - FMU_GROUP_Fsdz_FIRST];
    switch (vr) {
    case VR_kappa:         return &d->v.kappa;
    case VR_internal_step: return &d->v.internal_step;
    case VR_beta:          return &d->v.beta;
    case VR_gamma:         return &d->v.gamma;
    case VR_tolerance:     return &d->v.tolerance;
    default:               return NULL;
    }
}

static int *integer_parameter(CatenaryData *d, ValueReference vr)
{
    switch (vr) {
    case VR_n_pantographs:  return &d->v.n_pantographs;
    case VR_dropper_law:    return &d->v.dropper_law;
    case VR_algorithm:      return &d->v.algorithm;
    case VR_max_iterations: return &d->v.max_iterations;
    case VR_contact_solve:  return &d->v.contact_solve;
    default:                return NULL;
    }
}

/* Same ranges as catenary_model.solver.SolverOptions / newmark.coefficients (the kernel
 * checks them again). */
static Status validate_parameters(ModelInstance *comp, const CatenaryValues *v)
{
#define REJECT(vr, fmt, value, rule)                                                                     \
    do {                                                                                                 \
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s = " fmt ": %s", fmu_variable_name(vr), value, rule); \
        return StatusError;                                                                              \
    } while (0)
    if (v->n_pantographs < 1 || v->n_pantographs > MAX_PANTOGRAPHS) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s = %d: must be 1 .. %d (compiled maximum)",
                fmu_variable_name(VR_n_pantographs), v->n_pantographs, MAX_PANTOGRAPHS);
        return StatusError;
    }
    if (!(v->kappa >= 0.0 && v->kappa <= 1.0)) REJECT(VR_kappa, "%.17g", v->kappa, "must be in [0, 1]");
    if (v->dropper_law != CAT_LAW_CONTINUOUS && v->dropper_law != CAT_LAW_PAPER)
        REJECT(VR_dropper_law, "%d", v->dropper_law, "must be 0 (continuous) or 1 (paper)");
    if (v->algorithm != CAT_ALG_MK && v->algorithm != CAT_ALG_MI)
        REJECT(VR_algorithm, "%d", v->algorithm, "must be 0 (MK) or 1 (MI)");
    if (!(v->internal_step > 0.0)) REJECT(VR_internal_step, "%.17g", v->internal_step, "must be > 0 s");
    if (fmu_check_internal_step(comp, VR_internal_step, v->internal_step, MIN_INTERNAL_STEP, DEFAULT_STEP_SIZE)
        != StatusOK) return StatusError;
    if (!(v->beta > 0.0 && v->beta <= 0.5)) REJECT(VR_beta, "%.17g", v->beta, "Newmark beta must be in (0, 0.5]");
    if (!(v->gamma >= 0.0 && v->gamma <= 1.0)) REJECT(VR_gamma, "%.17g", v->gamma, "Newmark gamma must be in [0, 1]");
    if (!(v->tolerance > 0.0)) REJECT(VR_tolerance, "%.17g", v->tolerance, "must be > 0 m");
    if (v->max_iterations < 1) REJECT(VR_max_iterations, "%d", v->max_iterations, "must be >= 1");
    if (v->contact_solve != 0 && v->contact_solve != 1)
        REJECT(VR_contact_solve, "%d", v->contact_solve,
               "must be 0 (F_contact_J inputs) or 1 (the contact solved with the pantographs' laws)");
#undef REJECT
    return StatusOK;
}

/* status: what to return (Error at initialization, Discard for a step) */
/* The range of the x_J inputs: the contact wire of the section, or the whole line. */
static void input_range(const CatenaryData *d, double *x0, double *x1)
{
    if (d->line) { *x0 = cat_line_support(d->line, 0); *x1 = cat_line_support(d->line, cat_line_n_spans(d->line)); }
    else cat_system_wire_range(d->sys, x0, x1);
}

static Status check_positions(ModelInstance *comp, const CatenaryValues *v, Status status)
{
    const CatenaryData *d = data_of(comp);
    double x0, x1;
    int j;
    input_range(d, &x0, &x1);
    /* bounded by the compiled ports: v may come from a restored (importer-supplied) state */
    for (j = 0; j < v->n_pantographs && j < MAX_PANTOGRAPHS; j++)
        if (!(v->x[j] >= x0 && v->x[j] <= x1)) {
            fmu_log(comp, status, FMU_LOG_BY_STATUS, "%s = %.17g m: outside the contact wire %s[%.17g, %.17g] m",
                    fmu_variable_name(FMU_GROUP_x_FIRST + (ValueReference)j), v->x[j], d->line ? "of the line " : "",
                    x0, x1);
            return status;
        }
    return StatusOK;
}

/* A contact force above any a pantograph can exert (its static force is ~100 N, its peaks a few
 * hundred; 1 MN would tear the wires down) is refused by doStep before anything is touched: a
 * step that failed on it (non-finite displacements) would already have spent the look-ahead of
 * the state, whose recomputation after the discard may differ in the last digit. */
#define MAX_CONTACT_FORCE 1e6   /* [N] */
static Status check_forces(ModelInstance *comp, const CatenaryValues *v, Status status)
{
    int j;
    for (j = 0; j < v->n_pantographs && j < MAX_PANTOGRAPHS; j++)
        if (!(fabs(v->F[j]) <= MAX_CONTACT_FORCE)) {
            fmu_log(comp, status, FMU_LOG_BY_STATUS, "%s = %.17g N: not a contact force (allowed: |F| <= %g N)",
                    fmu_variable_name(FMU_GROUP_F_FIRST + (ValueReference)j), v->F[j], MAX_CONTACT_FORCE);
            return status;
        }
    return StatusOK;
}

static cat_params params_of(const CatenaryValues *v)
{
    cat_params p;
    p.kappa = v->kappa;
    p.law = v->dropper_law;
    p.algorithm = v->algorithm;
    p.h = v->internal_step;
    p.beta = v->beta;
    p.gamma = v->gamma;
    p.tol = v->tolerance;
    p.max_iter = v->max_iterations;
    p.n_loads = v->n_pantographs;
    return p;
}

/* An integrator for the parameters p (kept if it already is one). */
static Status make_integrator(ModelInstance *comp, const cat_params *p)
{
    CatenaryData *d = data_of(comp);
    char err[512];
    if (d->line) {                 /* a line: the window (its integrators are made on first use) */
        if (d->win && same_params(&d->made_with, p)) return StatusOK;
        cat_window_free(d->win);
        d->win = NULL;
        d->integ = NULL;
        d->static_valid = 0;
        if (cat_window_new(d->line, p, &d->alloc, &d->win, err, sizeof err) != CAT_OK) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "catenary window: %s", err);
            return StatusError;
        }
        d->made_with = *p;
        return StatusOK;
    }
    if (d->integ && same_params(&d->made_with, p)) return StatusOK;
    cat_integrator_free(d->integ);
    d->integ = NULL;
    d->static_valid = 0;
    if (cat_integrator_new_with(d->sys, p, &d->alloc, &d->integ, err, sizeof err) != CAT_OK) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "catenary integrator: %s", err);
        return StatusError;
    }
    d->made_with = *p;
    return StatusOK;
}

/* The positions the kernel sees: the inputs, minus the current window's offset on a line. */
static const double *kernel_positions(CatenaryData *d, const double *x)
{
    int j;
    if (!d->line) return x;
    for (j = 0; j < MAX_PANTOGRAPHS; j++) d->local_x[j] = x[j] - cat_window_offset(d->win);
    return d->local_x;
}

static double trailing(const CatenaryData *d, const CatenaryValues *v)
{
    double trail = v->x[0];
    int j;
    (void)d;
    for (j = 1; j < v->n_pantographs && j < MAX_PANTOGRAPHS; j++) if (v->x[j] < trail) trail = v->x[j];
    return trail;
}

/* A line: place the window for the trailing pantograph of v (re-basing the state if the
 * placement changes); d->sys and d->integ become the window's.  fresh: a new placement,
 * the integrator at rest at the start time (initialization).  *moved: the placement
 * changed.  status: what a failure returns. */
static Status place_window(ModelInstance *comp, const CatenaryValues *v, int fresh, int *moved, Status status)
{
    CatenaryData *d = data_of(comp);
    char err[512];
    const double trail = trailing(d, v);
    if (moved) *moved = 0;
    if (!d->line) return StatusOK;
    if (fresh) cat_window_reset(d->win);
    if (cat_window_place(d->win, trail, comp->start_time, moved, err, sizeof err) != CAT_OK) {
        fmu_log(comp, status, FMU_LOG_BY_STATUS, "moving window: %s", err);
        return status;
    }
    d->integ = cat_window_integrator(d->win);
    d->sys = (cat_system *)cat_window_system(d->win);
    return StatusOK;
}

/* contact_solve = 1: every used port has its pantograph's static law (F_static_dz_J < 0: the
 * force falls as the wire rises). */
static bool static_laws_given(const CatenaryData *d)
{
    int j;
    for (j = 0; j < d->v.n_pantographs && j < MAX_PANTOGRAPHS; j++)
        if (!(d->v.Fsdz[j] < 0.0) || !isfinite(d->v.Fs0[j])) return false;
    return true;
}

/* The static state under forces F at the inputs' positions, and the wire's displacement under
 * each load (as z_wire_J gives it). */
static int static_wire(CatenaryData *d, const double *F, double *z)
{
    const double *x = kernel_positions(d, d->v.x);
    double v;
    int j, rc = cat_static(d->integ, F, x);
    for (j = 0; rc == CAT_OK && j < d->v.n_pantographs; j++) rc = cat_load_displacement(d->integ, j, x[j], F[j], &z[j], &v);
    return rc;
}

/* contact_solve = 1 with each pantograph's static law: the initial equilibrium solved here, by
 * Newton on F_J = max(0, F_static_0_J + F_static_dz_J z_J(F)) with z_J(F) the static wire (its
 * slopes by a 1 N difference: the static state is affine in F under a slack set), so that an
 * importer starts from the loaded equilibrium however few rounds of values it propagates in
 * initialization.  F: the forces to start from (F_contact_J), then the solution; the state is
 * the static one under it. */
static int static_contact(CatenaryData *d, double *F)
{
    const int P = d->v.n_pantographs;
    int it, j, k, rc;
    for (it = 0; it < CS_MAX_NEWTON; it++) {
        double z[MAX_PANTOGRAPHS], zk[MAX_PANTOGRAPHS], Fk[MAX_PANTOGRAPHS], r[MAX_PANTOGRAPHS],
            a[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS], worst = 0.0;
        int active[MAX_PANTOGRAPHS], piv[MAX_PANTOGRAPHS];
        if ((rc = static_wire(d, F, z)) != CAT_OK) return rc;
        for (j = 0; j < P; j++) {
            const double pred = d->v.Fs0[j] + d->v.Fsdz[j] * z[j];
            active[j] = pred > 0.0;
            r[j] = (active[j] ? pred : 0.0) - F[j];
            if (fabs(r[j]) / (1.0 + fabs(F[j])) > worst) worst = fabs(r[j]) / (1.0 + fabs(F[j]));
        }
        if (worst <= CS_TOLERANCE) return CAT_OK;              /* the state is the static one under F */
        for (k = 0; k < P; k++) {
            memcpy(Fk, F, sizeof Fk);
            Fk[k] += 1.0;
            if ((rc = static_wire(d, Fk, zk)) != CAT_OK) return rc;
            for (j = 0; j < P; j++)
                a[j * P + k] = (j == k ? 1.0 : 0.0) - (active[j] ? d->v.Fsdz[j] * (zk[j] - z[j]) : 0.0);
        }
        if (cat_dense_solve(a, r, piv, P)) break;
        for (j = 0; j < P; j++) F[j] = F[j] + r[j] > 0.0 ? F[j] + r[j] : 0.0;
    }
    return CAT_ERR_NOCONV;
}

/* The loads just used by a successful initialization or step become the last valid ones: the
 * inputs, or with contact_solve = 1 the solved forces at the step's load positions (cs). */
static void remember_good(CatenaryData *d)
{
    memcpy(d->good_F, d->v.contact_solve ? d->cs.F : d->v.F, sizeof d->good_F);
    memcpy(d->good_x, d->v.contact_solve ? d->cs.x : d->v.x, sizeof d->good_x);
    d->have_good = 1;
}

/* The static equilibrium under the current inputs becomes the state (v = a = 0). */
static Status initial_state(ModelInstance *comp)
{
    CatenaryData *d = data_of(comp);
    cat_params p;
    Status status;
    double F[MAX_PANTOGRAPHS];
    int rc;
    if (d->static_valid && d->integ && same_values(&d->static_for, &d->v)) return StatusOK;
    if ((status = validate_parameters(comp, &d->v)) > StatusWarning) return status;
    if ((status = check_positions(comp, &d->v, StatusError)) > StatusWarning) return status;
    p = params_of(&d->v);
    if ((status = make_integrator(comp, &p)) > StatusWarning) return status;
    if ((status = place_window(comp, &d->v, 1, NULL, StatusError)) > StatusWarning) return status;
    cat_reset(d->integ, comp->start_time);
    memcpy(F, d->v.F, sizeof F);
    rc = d->v.contact_solve && static_laws_given(d) ? static_contact(d, F)
                                                    : cat_static(d->integ, F, kernel_positions(d, d->v.x));
    if (rc != CAT_OK) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "static equilibrium: %s",
                rc == CAT_ERR_NOCONV && !cat_error(d->integ)[0]
                    ? "contact_solve = 1: the contact with the pantographs' static laws did not converge"
                    : cat_error(d->integ));
        d->static_valid = 0;
        return StatusError;
    }
    cat_lookahead_discard(d->integ);
    d->static_valid = 1;
    d->static_for = d->v;
    memcpy(d->cs.F, F, sizeof d->cs.F);
    memcpy(d->cs.F_before, F, sizeof d->cs.F_before);
    memcpy(d->cs.x, d->v.x, sizeof d->cs.x);
    d->cs.steps = 1;
    d->law_cached = 0;
    if (d->v.contact_solve) remember_good(d);     /* the outputs' loads already in initialization */
    return StatusOK;
}

static bool on_wire(const CatenaryData *d, double x)
{
    double x0, x1;
    input_range(d, &x0, &x1);
    return x >= x0 && x <= x1;
}

#if WINDOWED
static size_t read_file(void *file, char *buf, size_t n) { return fread(buf, 1, n, (FILE *)file); }
/* offsets stay below fmu_open_resource's 1 GiB limit: a long is enough everywhere */
static int seek_file(void *file, size_t offset) { return fseek((FILE *)file, (long)offset, SEEK_SET) != 0; }
#endif

/* ===================================================================== model interface */

Status model_instantiate(ModelInstance *comp)
{
    CatenaryData *d;
    char *text, err[512];
    size_t size = 0;
    int rc;
    comp->model = d = (CatenaryData *)fmu_calloc(comp, 1, sizeof(CatenaryData));
    if (d == NULL) return StatusError;
    d->alloc.calloc_fn = host_calloc;
    d->alloc.free_fn = host_free;
    d->alloc.ctx = comp;
#if WINDOWED
    {
        /* read in pieces, and kept open: a line's resource is tens of MB, its 64 parsed
         * window systems ~30 MB, and a run needs only the few its integrators hold */
        cat_source src;
        FILE *file = fmu_open_resource(comp, WINDOWS_RESOURCE_NAME, &size);
        if (file == NULL) return StatusError;
        d->line_file = file;
        src.read = read_file; src.seek = seek_file; src.ctx = file;
        rc = cat_line_read_with(size, &src, &d->alloc, &d->line, err, sizeof err);
    }
    if (rc != CAT_OK) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "resource %s: %s", WINDOWS_RESOURCE_NAME, err);
        return StatusError;
    }
    d->sys = NULL;                        /* the window's, once it is placed */
    d->rebase_save = (unsigned char *)fmu_calloc(comp, cat_line_state_size(d->line), 1);
    if (d->rebase_save == NULL) return StatusError;
    fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "catenary line: %d spans, %.17g m, %d window systems", cat_line_n_spans(d->line),
            cat_line_length(d->line), cat_line_n_windows(d->line));
    return StatusOK;
#endif
    text = fmu_read_resource(comp, RESOURCE_NAME, &size);
    if (text == NULL) return StatusError;
    rc = cat_parse_with(text, size, &d->alloc, &d->sys, err, sizeof err);
    fmu_free(comp, text);
    if (rc != CAT_OK) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "resource %s: %s", RESOURCE_NAME, err);
        return StatusError;
    }
    if (cat_system_n_supports(d->sys) != N_UPLIFT) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "resource %s has %d interior supports but this FMU was built with %d uplift outputs "
                "(rebuild the FMU with the resource)", RESOURCE_NAME, cat_system_n_supports(d->sys), N_UPLIFT);
        return StatusError;
    }
    d->uplift = (double *)fmu_calloc(comp, (size_t)N_UPLIFT + 1, sizeof(double));
    if (d->uplift == NULL) return StatusError;
    fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "catenary system: %d DOFs, bandwidth %d, %d droppers, %d supports",
            cat_system_n_dof(d->sys), cat_system_bandwidth(d->sys), cat_system_n_droppers(d->sys),
            cat_system_n_supports(d->sys));
    return StatusOK;
}

void model_free(ModelInstance *comp)
{
    CatenaryData *d = data_of(comp);
    if (d == NULL) return;
    if (d->line) {
        cat_window_free(d->win);          /* its integrators (and the systems they held) */
        cat_line_free(d->line);
        fmu_free(comp, d->rebase_save);
    } else {
        cat_integrator_free(d->integ);
        cat_system_free(d->sys);
    }
    if (d->line_file) fclose((FILE *)d->line_file);   /* also after a failed load */
    fmu_free(comp, d->uplift);
    fmu_free(comp, d);
    comp->model = NULL;
}

Status model_reset(ModelInstance *comp)
{
    CatenaryData *d = data_of(comp);
    if (d->line) {
        cat_window_free(d->win);
        d->win = NULL;
        d->sys = NULL;
    } else cat_integrator_free(d->integ);
    d->integ = NULL;
    d->static_valid = 0;
    d->have_good = 0;
    d->law_cached = 0;
    memset(&d->v, 0, sizeof d->v);
    memset(&d->made_with, 0, sizeof d->made_with);
    return StatusOK;
}

Status model_enter_initialization(ModelInstance *comp)
{
    (void)comp;
    return StatusOK;
}

Status model_exit_initialization(ModelInstance *comp)
{
    CatenaryData *d = data_of(comp);
    Status status = initial_state(comp);
    if (status <= StatusWarning) remember_good(d);
    if (status <= StatusWarning)
        fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "static equilibrium: %d iterations, %d slack droppers",
                cat_last_iterations(d->integ), cat_n_slack(d->integ));
    return status;
}

Status model_terminate(ModelInstance *comp)
{
    (void)comp;
    return StatusOK;
}

/* Outputs need a state: in initialization mode the static solution for the current values. */
static Status ready_for_outputs(ModelInstance *comp)
{
    if (comp->mode == ModeInitialization || data_of(comp)->integ == NULL) return initial_state(comp);
    return StatusOK;
}

/* ===================================================================== look-ahead outputs */
/* A line: the look-ahead is of the coming step, so of the window that step will be in: the
 * window is placed (re-based) for the current inputs first, as doStep would.  False if
 * that fails (inputs off the line, NaN): no look-ahead. */
static bool lookahead_window(ModelInstance *comp)
{
    CatenaryData *d = data_of(comp);
    int j;
    if (!d->line) return true;
    for (j = 0; j < d->v.n_pantographs && j < MAX_PANTOGRAPHS; j++)
        if (!on_wire(d, d->v.x[j])) return false;
    return place_window(comp, &d->v, 0, NULL, StatusWarning) == StatusOK;
}

/* z_wire_next_J, v_wire_next_J, compliance_J_K, velocity_compliance_J_K (fmu_builder/
 * catenary_fmu.py: lookahead_variables): the kernel's cat_lookahead for the current inputs.
 * Returns false if vr is not one of them. */
static bool lookahead_output(ModelInstance *comp, ValueReference vr, double *value)
{
    CatenaryData *d = data_of(comp);
    const int P = d->v.n_pantographs;
    double z[MAX_PANTOGRAPHS], v[MAX_PANTOGRAPHS], cz[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS],
        cv[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS];
    int j = 0, k = 0, kind;
    if (fmu_in_group(vr, FMU_GROUP_zn_FIRST, FMU_GROUP_zn_COUNT)) { kind = 0; j = (int)(vr - FMU_GROUP_zn_FIRST); }
    else if (fmu_in_group(vr, FMU_GROUP_vn_FIRST, FMU_GROUP_vn_COUNT)) { kind = 1; j = (int)(vr - FMU_GROUP_vn_FIRST); }
    else if (fmu_in_group(vr, FMU_GROUP_cz_FIRST, FMU_GROUP_cz_COUNT)) {
        kind = 2; j = (int)(vr - FMU_GROUP_cz_FIRST) / MAX_PANTOGRAPHS; k = (int)(vr - FMU_GROUP_cz_FIRST) % MAX_PANTOGRAPHS;
    } else if (fmu_in_group(vr, FMU_GROUP_cv_FIRST, FMU_GROUP_cv_COUNT)) {
        kind = 3; j = (int)(vr - FMU_GROUP_cv_FIRST) / MAX_PANTOGRAPHS; k = (int)(vr - FMU_GROUP_cv_FIRST) % MAX_PANTOGRAPHS;
    } else return false;
    if (j >= P || k >= P) { *value = 0.0; return true; }                    /* port not used */
    /* after a discarded step (FMI 2 stepFailed) the state is the one before it: the same look-ahead.
     * contact_solve = 1: none (the FMU solves the contact itself; a look-ahead at the inputs'
     * start-of-step positions would also move a line's window away from the step's) */
    if ((comp->mode != ModeStep && comp->mode != ModeStepFailed) || d->integ == NULL || d->v.contact_solve
        || !lookahead_window(comp)
        || cat_lookahead(d->integ, d->v.F, kernel_positions(d, d->v.x), z, v, cz, cv) != CAT_OK) {
        *value = 0.0;    /* no look-ahead (lookahead_available = 0): the importer steps with FMU states */
        return true;
    }
    *value = kind == 0 ? z[j] : kind == 1 ? v[j] : kind == 2 ? cz[j * P + k] : cv[j * P + k];
    return true;
}


/* ===================================================================== implicit contact */
/* contact_solve = 1 (docs/coupling.md, "Implicit contact in a plain importer"): over one
 * step of h this catenary is affine in the contact forces (the look-ahead, compliance.c)
 * and a pantograph in contact is affine in the wire's z and v at the step's end (its law,
 * F_next_0_J ...).  Each FMU gives the other its law of the coming step; each solves the
 * same contact with it, so in a fixed-step importer both take the monolithic step although
 * neither sees the other's result of that step. */


/* The load position at the end of a step of dt: y = x + speed dt (x the position at the
 * step's start) or y = x (the pantograph has stepped already).  A pantograph that runs past a
 * wire end within the step, by at most its speed times dt, ends it at the end (the anchor);
 * a position further off stays off (the step is then refused). */
static double advanced(const CatenaryData *d, double x, double speed, double dt, int stepped)
{
    double x0, x1, y = stepped ? x : x + speed * dt;
    const double reach = fabs(speed) * dt + 1e-9;
    input_range(d, &x0, &x1);
    if (y > x1 && y <= x1 + reach) return x1;
    if (y < x0 && y >= x0 - reach) return x0;
    return y;
}

/* The forces and load positions the coming step is predicted at: the forces extrapolated
 * from the last two steps (the law is exact for any force while the slack set holds; a good
 * guess keeps it), the positions advanced by speed_J h (x may be NULL). */
static void law_point(const CatenaryData *d, double *F, double *x)
{
    const double h = d->made_with.h;
    int j;
    for (j = 0; j < MAX_PANTOGRAPHS; j++) {
        const double g = d->cs.steps >= 2 ? 2.0 * d->cs.F[j] - d->cs.F_before[j] : d->cs.F[j];
        F[j] = g > 0.0 ? g : 0.0;
        if (x) x[j] = advanced(d, d->cs.x[j], d->v.speed[j], h, 0);
    }
}

/* The window a step at positions x is in (a line), as doStep places it. */
static Status window_for(ModelInstance *comp, const double *x, int *moved, Status status)
{
    CatenaryData *d = data_of(comp);
    CatenaryValues at = d->v;
    memcpy(at.x, x, sizeof at.x);
    return place_window(comp, &at, 0, moved, status);
}

/* The wire's law of the coming step at each pantograph J: z_J = zf[J] + cz[J] F_J and
 * v_J = vf[J] + cv[J] F_J at its end, the other pantographs at their predicted forces.
 * False if there is none (contact_solve = 0, no state yet, the kernel cannot look ahead). */
static bool wire_law(ModelInstance *comp, double *zf, double *vf, double *czj, double *cvj)
{
    CatenaryData *d = data_of(comp);
    const int P = d->v.n_pantographs;
    double F[MAX_PANTOGRAPHS], x[MAX_PANTOGRAPHS], z[MAX_PANTOGRAPHS], v[MAX_PANTOGRAPHS],
        cz[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS], cv[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS];
    int j;
    if (!d->v.contact_solve || comp->mode == ModeTerminated || ready_for_outputs(comp) > StatusWarning
        || d->integ == NULL || d->cs.steps < 1)
        return false;
    law_point(d, F, x);
    for (j = 0; j < P; j++) if (!on_wire(d, x[j])) return false;
    if (d->line && window_for(comp, x, NULL, StatusWarning) != StatusOK) return false;
    if (cat_lookahead(d->integ, F, kernel_positions(d, x), z, v, cz, cv) != CAT_OK) return false;
    for (j = 0; j < P; j++) {
        czj[j] = cz[j * P + j];
        cvj[j] = cv[j * P + j];
        zf[j] = z[j] - czj[j] * F[j];
        vf[j] = v[j] - cvj[j] * F[j];
    }
    return true;
}

/* wire_law, made once until something changes (law_cached) */
static bool cached_wire_law(ModelInstance *comp)
{
    CatenaryData *d = data_of(comp);
    if (!d->law_cached || comp->mode == ModeInitialization) {
        d->law_have = wire_law(comp, d->law_zf, d->law_vf, d->law_cz, d->law_cv);
        d->law_cached = comp->mode != ModeInitialization;   /* in initialization: follows the inputs */
    }
    return d->law_have != 0;
}

static bool wire_law_output(ModelInstance *comp, ValueReference vr, double *value)
{
    CatenaryData *d = data_of(comp);
    const double *of;
    int j;
    bool have;
    if (vr == VR_wire_law_time) {
        *value = cached_wire_law(comp) ? comp->time : -1.0;
        return true;
    }
    if (fmu_in_group(vr, FMU_GROUP_Fw_FIRST, FMU_GROUP_Fw_COUNT)) {
        j = (int)(vr - FMU_GROUP_Fw_FIRST);
        *value = (j < d->v.n_pantographs && d->have_good) ? d->good_F[j] : 0.0;
        return true;
    }
    if (fmu_in_group(vr, FMU_GROUP_zf_FIRST, FMU_GROUP_zf_COUNT)) { of = d->law_zf; j = (int)(vr - FMU_GROUP_zf_FIRST); }
    else if (fmu_in_group(vr, FMU_GROUP_vf_FIRST, FMU_GROUP_vf_COUNT)) { of = d->law_vf; j = (int)(vr - FMU_GROUP_vf_FIRST); }
    else if (fmu_in_group(vr, FMU_GROUP_wc_FIRST, FMU_GROUP_wc_COUNT)) { of = d->law_cz; j = (int)(vr - FMU_GROUP_wc_FIRST); }
    else if (fmu_in_group(vr, FMU_GROUP_wvc_FIRST, FMU_GROUP_wvc_COUNT)) { of = d->law_cv; j = (int)(vr - FMU_GROUP_wvc_FIRST); }
    else return false;
    have = j < d->v.n_pantographs && cached_wire_law(comp);
    *value = have ? of[j] : 0.0;      /* no law: 0, never NaN (wire_law_time says -1) */
    return true;
}

/* The contact forces F of the step at the (kernel) load positions x, the window placed.
 * Pantograph J with its law of this step (law_time_J = t: a Jacobi importer, or the
 * catenary stepping first): Newton on F_J = max(0, F0_J + dz_J z_J(F) + dv_J v_J(F)) with
 * the look-ahead's exact slopes.  A pantograph that stepped already (law_time_J = t + dt:
 * the pantographs stepped first, with this FMU's law) gives the force it solved,
 * F_contact_J; so does any other (explicit coupling, said once).  CAT_ERR_UNAVAILABLE:
 * the kernel cannot look ahead this step; F then holds F_contact_J (explicit). */
static int solve_contact(ModelInstance *comp, double dt, const double *x, double *F)
{
    CatenaryData *d = data_of(comp);
    const int P = d->v.n_pantographs;
    const double t = comp->time, slack = 0.25 * dt;
    double Fg[MAX_PANTOGRAPHS];
    int law[MAX_PANTOGRAPHS], j, k, it, rc;
    law_point(d, Fg, NULL);
    for (j = 0; j < P; j++) {
        law[j] = fabs(d->v.law_t[j] - t) <= slack;
        F[j] = law[j] ? Fg[j] : d->v.F[j];
        if (!law[j] && !(fabs(d->v.law_t[j] - (t + dt)) <= slack) && !d->cs.fallback_logged) {
            fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                    "doStep(t = %.17g): contact_solve = 1 but %s = %.17g s is neither this step's start nor its "
                    "end: pantograph %d's force is taken from %s (explicit coupling) in this step and any later "
                    "one without its law; connect the pantograph's F_next_0, F_next_dz, F_next_dv and law_time",
                    t, fmu_variable_name(FMU_GROUP_lt_FIRST + (ValueReference)j), d->v.law_t[j], j + 1,
                    fmu_variable_name(FMU_GROUP_F_FIRST + (ValueReference)j));
            d->cs.fallback_logged = 1;
        }
    }
    for (it = 0; it < CS_MAX_NEWTON; it++) {
        double z[MAX_PANTOGRAPHS], v[MAX_PANTOGRAPHS], cz[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS],
            cv[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS], r[MAX_PANTOGRAPHS], a[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS];
        double worst = 0.0;
        int piv[MAX_PANTOGRAPHS];
        rc = cat_lookahead(d->integ, F, x, z, v, cz, cv);
        if (rc != CAT_OK) {
            if (rc == CAT_ERR_UNAVAILABLE) for (j = 0; j < P; j++) F[j] = d->v.F[j];
            return rc;
        }
        for (j = 0; j < P; j++) {
            const double pred = d->v.F0[j] + d->v.Fdz[j] * z[j] + d->v.Fdv[j] * v[j];
            const int active = law[j] && pred > 0.0;
            r[j] = law[j] ? (pred > 0.0 ? pred : 0.0) - F[j] : 0.0;
            if (fabs(r[j]) / (1.0 + fabs(F[j])) > worst) worst = fabs(r[j]) / (1.0 + fabs(F[j]));
            for (k = 0; k < P; k++)
                a[j * P + k] = (j == k ? 1.0 : 0.0)
                               - (active ? d->v.Fdz[j] * cz[j * P + k] + d->v.Fdv[j] * cv[j * P + k] : 0.0);
        }
        if (worst <= CS_TOLERANCE) return CAT_OK;
        if (cat_dense_solve(a, r, piv, P)) break;             /* r: the Newton step */
        for (j = 0; j < P; j++) {
            F[j] += r[j];
            if (law[j] && F[j] < 0.0) F[j] = 0.0;
        }
    }
    fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS,
            "doStep(t = %.17g): contact_solve = 1: the contact of the step did not converge in %d Newton iterations",
            t, CS_MAX_NEWTON);
    return CAT_ERR_NOCONV;
}

Status model_get_real(ModelInstance *comp, ValueReference vr, double *value)
{
    CatenaryData *d = data_of(comp);
    const bool is_z = fmu_in_group(vr, FMU_GROUP_z_FIRST, FMU_GROUP_z_COUNT);
    const bool is_v = fmu_in_group(vr, FMU_GROUP_v_FIRST, FMU_GROUP_v_COUNT);
#if N_UPLIFT > 0
    const bool is_uplift = fmu_in_group(vr, FMU_GROUP_uplift_FIRST, N_UPLIFT);
#else
    const bool is_uplift = false;
#endif
    if (lookahead_output(comp, vr, value)) return StatusOK;
    if (wire_law_output(comp, vr, value)) return StatusOK;
    if (is_z || is_v || is_uplift) {
        Status status = ready_for_outputs(comp);
        if (status > StatusWarning) return status;
    }
    if (is_z || is_v) {
        const int j = (int)(vr - (is_z ? FMU_GROUP_z_FIRST : FMU_GROUP_v_FIRST));
        double z, v;
        if (j >= d->v.n_pantographs) { *value = 0.0; return StatusOK; }     /* port not used */
        if (d->v.contact_solve && d->have_good) {
            /* the loads of the last step: its solved forces at its load positions */
            if (cat_load_displacement(d->integ, j, kernel_positions(d, d->good_x)[j], d->good_F[j], &z, &v) != CAT_OK) {
                fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s: %s", fmu_variable_name(vr), cat_error(d->integ));
                return StatusError;
            }
            *value = is_z ? z : v;
            return StatusOK;
        }
        if (comp->mode != ModeInitialization && !on_wire(d, d->v.x[j]) && d->have_good && on_wire(d, d->good_x[j])) {
            /* After a discarded step (or an input set off the wire since the last step) the
             * outputs at the last successful time are the ones to give: never an Error,
             * which would cost the importer the instance. */
            if (cat_load_displacement(d->integ, j, kernel_positions(d, d->good_x)[j], d->good_F[j], &z, &v) == CAT_OK) {
                fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                        "%s: %s = %.17g m is outside the contact wire; the value at the last valid position "
                        "%.17g m (last successful time) is returned", fmu_variable_name(vr),
                        fmu_variable_name(FMU_GROUP_x_FIRST + (ValueReference)j), d->v.x[j], d->good_x[j]);
                *value = is_z ? z : v;
                return StatusWarning;
            }
        }
        if (d->line && comp->mode != ModeInitialization && on_wire(d, d->v.x[j])
            && cat_load_displacement(d->integ, j, kernel_positions(d, d->v.x)[j], d->v.F[j], &z, &v) != CAT_OK) {
            /* the position has left the current window since the last step: the window the
             * next step will be in (re-based as doStep would) */
            Status st = place_window(comp, &d->v, 0, NULL, StatusError);
            if (st > StatusWarning) return st;
        }
        if (cat_load_displacement(d->integ, j, kernel_positions(d, d->v.x)[j], d->v.F[j], &z, &v) != CAT_OK) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s: %s (input %s)", fmu_variable_name(vr),
                    cat_error(d->integ), fmu_variable_name(FMU_GROUP_x_FIRST + (ValueReference)j));
            return StatusError;
        }
        *value = is_z ? z : v;
        return StatusOK;
    }
#if WINDOWED
    if (fmu_in_group(vr, FMU_GROUP_upw_FIRST, FMU_GROUP_upw_COUNT) || fmu_in_group(vr, FMU_GROUP_upx_FIRST, FMU_GROUP_upx_COUNT)) {
        const int is_x = fmu_in_group(vr, FMU_GROUP_upx_FIRST, FMU_GROUP_upx_COUNT);
        const int i = (int)(vr - (is_x ? FMU_GROUP_upx_FIRST : FMU_GROUP_upw_FIRST)), j = i / UPLIFT_MASTS;
        const int N = cat_line_n_spans(d->line);
        Status status;
        double x;
        int mast;
        if (j >= d->v.n_pantographs) { *value = 0.0; return StatusOK; }           /* port not used */
        if ((status = ready_for_outputs(comp)) > StatusWarning) return status;
        /* the masts around pantograph J: k = 0 the one behind it (start of its span), 1 and 2
         * the next two ahead; a line end is an anchor (uplift 0), beyond it the line end */
        x = on_wire(d, d->v.x[j]) ? d->v.x[j] : (d->have_good ? d->good_x[j] : 0.0);
        mast = cat_line_span_of(d->line, x) + i % UPLIFT_MASTS;
        if (is_x) *value = cat_line_support(d->line, mast > N ? N : mast);
        else *value = (mast <= 0 || mast >= N) ? 0.0 : cat_window_uplift(d->win, mast);
        return StatusOK;
    }
#endif
#if N_UPLIFT > 0
    if (is_uplift) {
        cat_support_uplifts(d->integ, d->uplift);
        *value = d->uplift[vr - FMU_GROUP_uplift_FIRST];
        return StatusOK;
    }
#endif
    return fmu_get_real_field(comp, vr, real_parameter_or_input(d, vr), value);
}

Status model_set_real(ModelInstance *comp, ValueReference vr, double value)
{
    data_of(comp)->law_cached = 0;
    return fmu_set_real_field(comp, vr, real_parameter_or_input(data_of(comp), vr), value);
}

Status model_get_integer(ModelInstance *comp, ValueReference vr, int *value)
{
    CatenaryData *d = data_of(comp);
    if (vr == VR_lookahead_available) {
        double z[MAX_PANTOGRAPHS], v[MAX_PANTOGRAPHS], cz[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS],
            cv[MAX_PANTOGRAPHS * MAX_PANTOGRAPHS];
        *value = (comp->mode == ModeStep || comp->mode == ModeStepFailed) && d->integ != NULL
                 && !d->v.contact_solve && lookahead_window(comp)
                 && cat_lookahead(d->integ, d->v.F, kernel_positions(d, d->v.x), z, v, cz, cv) == CAT_OK;
        return StatusOK;
    }
    if (vr == VR_slack_droppers || vr == VR_iterations) {
        Status status = ready_for_outputs(comp);
        if (status > StatusWarning) return status;
        *value = vr == VR_slack_droppers ? cat_n_slack(d->integ) : cat_last_iterations(d->integ);
        return StatusOK;
    }
    return fmu_get_integer_field(comp, vr, integer_parameter(d, vr), value);
}

Status model_set_integer(ModelInstance *comp, ValueReference vr, int value)
{
    data_of(comp)->law_cached = 0;
    return fmu_set_integer_field(comp, vr, integer_parameter(data_of(comp), vr), value);   /* ranges checked at exitInitializationMode */
}

Status model_get_boolean(ModelInstance *comp, ValueReference vr, bool *value)
{
    (void)value;
    return fmu_no_variable(comp, "Boolean", vr);
}

Status model_set_boolean(ModelInstance *comp, ValueReference vr, bool value)
{
    (void)value;
    return fmu_no_variable(comp, "Boolean", vr);
}

Status model_get_string(ModelInstance *comp, ValueReference vr, const char **value)
{
    (void)value;
    return fmu_no_variable(comp, "String", vr);
}

Status model_set_string(ModelInstance *comp, ValueReference vr, const char *value)
{
    (void)value;
    return fmu_no_variable(comp, "String", vr);
}

/* The step at the load positions x with the forces F (contact_solve = 1: solved here,
 * into F); the window (a line) is placed first and put back if the step fails. */
static Status kernel_step(ModelInstance *comp, double dt, const double *x, double *F)
{
    CatenaryData *d = data_of(comp);
    const int row = d->line ? cat_window_placement(d->win) : -1;
    int moved = 0, same_key = 0, rc = CAT_OK;
    if (d->line) {
        /* re-base at the start of the step (before it, as the look-ahead did); a failed step
         * puts the window back where it was */
        CatenaryValues at = d->v;
        memcpy(at.x, x, sizeof at.x);
        if (cat_window_moves(d->win, trailing(d, &at), &same_key) && same_key)
            cat_state_save(d->integ, d->rebase_save, cat_system_state_size(d->sys));
        if (window_for(comp, x, &moved, StatusDiscard) != StatusOK) return StatusDiscard;
    }
    if (d->v.contact_solve) {
        int j;
        rc = solve_contact(comp, dt, kernel_positions(d, x), F);
        for (j = 0; rc == CAT_OK && j < d->v.n_pantographs; j++)
            if (!(fabs(F[j]) <= MAX_CONTACT_FORCE)) {
                /* refused before the look-ahead is taken (as check_forces does for F_contact_J) */
                fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS,
                        "doStep(t = %.17g): contact_solve = 1: the pantographs' laws give pantograph %d a contact "
                        "force of %.17g N: not a contact force (allowed: |F| <= %g N; %s = %.17g, %s = %.17g)",
                        comp->time, j + 1, F[j], MAX_CONTACT_FORCE, fmu_variable_name(FMU_GROUP_F0_FIRST + (ValueReference)j),
                        d->v.F0[j], fmu_variable_name(FMU_GROUP_Fdz_FIRST + (ValueReference)j), d->v.Fdz[j]);
                rc = CAT_ERR_ARG;
            }
        if (rc == CAT_ERR_UNAVAILABLE) {
            if (!d->cs.fallback_logged)
                fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                        "doStep(t = %.17g): contact_solve = 1: %s; this step (and any later one without a "
                        "look-ahead) takes the pantographs' F_contact_J (explicit coupling)", comp->time,
                        cat_error(d->integ));
            d->cs.fallback_logged = 1;
            rc = CAT_OK;
        }
    }
    /* takes a look-ahead of this step */
    if (rc == CAT_OK && (rc = cat_step_lookahead(d->integ, dt, F, kernel_positions(d, x))) != CAT_OK)
        fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS, "doStep(t = %.17g, h = %.17g): %s", comp->time, dt,
                cat_error(d->integ));
    if (rc == CAT_OK) return StatusOK;
    /* the kernel left its state as before the call: the importer may restore/retry */
    if (moved) {
        char err[256];
        if (cat_window_set_placement(d->win, row, err, sizeof err) == CAT_OK) {
            d->integ = cat_window_integrator(d->win);
            d->sys = (cat_system *)cat_window_system(d->win);
            if (same_key) cat_state_restore(d->integ, d->rebase_save, cat_system_state_size(d->sys));
            cat_lookahead_discard(d->integ);
        }
    }
    return StatusDiscard;
}

Status model_do_step(ModelInstance *comp, double dt)
{
    CatenaryData *d = data_of(comp);
    CatenaryValues at;
    double F[MAX_PANTOGRAPHS];
    int j;
    d->law_cached = 0;
    if (d->integ == NULL) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "doStep: no initial state (exitInitializationMode failed?)");
        return StatusError;
    }
    /* the integrator's own step (made_with.h): the bound that matters for the work */
    if (fmu_check_substeps(comp, VR_internal_step, d->made_with.h, dt) != StatusOK) return StatusDiscard;
    at = d->v;
    memcpy(F, d->v.F, sizeof F);
    if (d->v.contact_solve) {
        if (!(fabs(dt - d->made_with.h) <= 1e-9 * d->made_with.h)) {
            fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS,
                    "doStep(t = %.17g, h = %.17g): contact_solve = 1 takes communication steps of one internal_step "
                    "(%.17g s): the laws of the pantographs and of the wire are for one step", comp->time, dt,
                    d->made_with.h);
            return StatusDiscard;
        }
        /* the load at the step's end: the pantograph's position now advanced by its speed,
         * or, if it has stepped already (its law is for the next step: Gauss-Seidel with the
         * pantographs first), its position now */
        for (j = 0; j < MAX_PANTOGRAPHS; j++)
            at.x[j] = advanced(d, d->v.x[j], d->v.speed[j], dt,
                               fabs(d->v.law_t[j] - (comp->time + dt)) <= 0.25 * dt);
        if (!fmu_all_finite(d->v.F0, MAX_PANTOGRAPHS) || !fmu_all_finite(d->v.Fdz, MAX_PANTOGRAPHS)
            || !fmu_all_finite(d->v.Fdv, MAX_PANTOGRAPHS) || !fmu_all_finite(at.x, MAX_PANTOGRAPHS)) {
            fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS, "doStep(t = %.17g): contact_solve = 1: a pantograph's "
                    "law or x_J + speed_J h is not finite", comp->time);
            return StatusDiscard;
        }
    }
    if (check_positions(comp, &at, StatusDiscard) != StatusOK) return StatusDiscard;
    if (check_forces(comp, &d->v, StatusDiscard) != StatusOK) return StatusDiscard;
    if (kernel_step(comp, dt, at.x, F) != StatusOK) return StatusDiscard;
    d->static_valid = 0;
    if (d->v.contact_solve) {      /* the loads of this step: its outputs' and the next law's */
        memcpy(d->cs.F_before, d->cs.F, sizeof d->cs.F_before);
        memcpy(d->cs.F, F, sizeof d->cs.F);
        memcpy(d->cs.x, at.x, sizeof d->cs.x);
        d->cs.steps = 2;
    }
    remember_good(d);
    return StatusOK;
}

/* ===================================================================== FMU state */
/* Layout: CatenaryValues, int has_state, cat_params made_with, int have_good, good_F,
 * good_x, ContactSolveState, the kernel state (cat_system_state_size bytes, zero if there is no integrator
 * yet). */

#define GOOD_SIZE (sizeof(int) + 2 * MAX_PANTOGRAPHS * sizeof(double))

/* A line adds int placement (the window's placement row, -1 none) before the kernel state,
 * which is that of the current window's integrator, zero-padded to the largest window's. */
static size_t kernel_state_size(const CatenaryData *d)
{
    return d->line ? sizeof(int) + cat_line_state_size(d->line) : cat_system_state_size(d->sys);
}

size_t model_state_size(const ModelInstance *comp)
{
    return sizeof(CatenaryValues) + sizeof(int) + sizeof(cat_params) + GOOD_SIZE + sizeof(ContactSolveState)
           + kernel_state_size(data_of(comp));
}

void model_state_save(const ModelInstance *comp, void *buffer)
{
    const CatenaryData *d = data_of(comp);
    unsigned char *p = (unsigned char *)buffer;
    const int has = d->integ != NULL;
    memcpy(p, &d->v, sizeof d->v);
    p += sizeof d->v;
    memcpy(p, &has, sizeof has);
    p += sizeof has;
    memcpy(p, &d->made_with, sizeof d->made_with);
    p += sizeof d->made_with;
    memcpy(p, &d->have_good, sizeof d->have_good);
    p += sizeof d->have_good;
    memcpy(p, d->good_F, sizeof d->good_F);
    p += sizeof d->good_F;
    memcpy(p, d->good_x, sizeof d->good_x);
    p += sizeof d->good_x;
    memcpy(p, &d->cs, sizeof d->cs);
    p += sizeof d->cs;
    memset(p, 0, kernel_state_size(d));
    if (d->line) {
        const int row = (has && d->win) ? cat_window_placement(d->win) : -1;
        memcpy(p, &row, sizeof row);
        p += sizeof row;
        if (row >= 0 && d->integ) cat_state_save(d->integ, p, cat_system_state_size(d->sys));
        return;
    }
    if (has) cat_state_save(d->integ, p, cat_system_state_size(d->sys));
}

/* What the checks of a restored state report. */
static Status corrupt_state(ModelInstance *comp, const char *what)
{
    fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: not a valid state of this FMU (%s)", what);
    return StatusError;
}

Status model_state_restore(ModelInstance *comp, const void *buffer, Mode mode)
{
    CatenaryData *d = data_of(comp);
    const unsigned char *p = (const unsigned char *)buffer;
    const bool initialized = (mode & (ModeStep | ModeStepFailed | ModeTerminated)) != 0;
    CatenaryValues values;
    int has, have_good, j;
    cat_params made;
    double good_F[MAX_PANTOGRAPHS], good_x[MAX_PANTOGRAPHS];
    ContactSolveState cs;
    Status status;
    memcpy(&values, p, sizeof values);
    p += sizeof values;
    memcpy(&has, p, sizeof has);
    p += sizeof has;
    memcpy(&made, p, sizeof made);
    p += sizeof made;
    memcpy(&have_good, p, sizeof have_good);
    p += sizeof have_good;
    memcpy(good_F, p, sizeof good_F);
    p += sizeof good_F;
    memcpy(good_x, p, sizeof good_x);
    p += sizeof good_x;
    memcpy(&cs, p, sizeof cs);
    p += sizeof cs;
    /* A deserialized state is importer-supplied bytes, and the layer's checks (token, sizes)
     * do not cover the values inside: check everything before changing anything. */
    if (!fmu_all_finite(&values.kappa, 5) || !fmu_all_finite(values.F, MAX_PANTOGRAPHS)
        || !fmu_all_finite(values.x, MAX_PANTOGRAPHS) || !fmu_all_finite(values.F0, 7 * MAX_PANTOGRAPHS))
        return corrupt_state(comp, "non-finite parameters or inputs");
    if (!fmu_all_finite(cs.F, 3 * MAX_PANTOGRAPHS) || cs.steps < 0 || cs.steps > 2
        || (cs.fallback_logged != 0 && cs.fallback_logged != 1))
        return corrupt_state(comp, "invalid contact_solve history");
    if ((has != 0 && has != 1) || (have_good != 0 && have_good != 1))
        return corrupt_state(comp, "invalid flags");
    if (have_good && (!fmu_all_finite(good_F, MAX_PANTOGRAPHS) || !fmu_all_finite(good_x, MAX_PANTOGRAPHS)))
        return corrupt_state(comp, "non-finite last valid loads");
    if (has) {
        if (made.n_loads < 1 || made.n_loads > MAX_PANTOGRAPHS) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                    "FMU state: not a state of this FMU (%d loads, this FMU has %d pantograph ports)", made.n_loads,
                    MAX_PANTOGRAPHS);
            return StatusError;
        }
        if (!isfinite(made.kappa) || !isfinite(made.h) || !isfinite(made.beta) || !isfinite(made.gamma)
            || !isfinite(made.tol) || !(made.h >= MIN_INTERNAL_STEP))
            return corrupt_state(comp, "integrator parameters not finite or internal step below the minimum");
    }
    if (initialized) {
        cat_params expected;
        if (!has) return corrupt_state(comp, "initialized but without an integrator state");
        if (validate_parameters(comp, &values) > StatusWarning) return corrupt_state(comp, "invalid parameters");
        expected = params_of(&values);
        if (!same_params(&expected, &made))
            return corrupt_state(comp, "the integrator parameters differ from the parameters");
        /* inputs off the wire are legitimate (the next step would be discarded); the last
         * valid loads, which the outputs then fall back to, must be on it */
        if (!have_good) return corrupt_state(comp, "initialized but without last valid loads");
        for (j = 0; j < values.n_pantographs; j++)
            if (!on_wire(d, good_x[j])) return corrupt_state(comp, "last valid position off the wire");
    }
    if (has && d->line) {
        int row, old_row;
        char err[256];
        memcpy(&row, p, sizeof row);
        p += sizeof row;
        if (row < -1 || row >= cat_line_n_spans(d->line)) return corrupt_state(comp, "window placement not a span of the line");
        if ((status = make_integrator(comp, &made)) > StatusWarning) return status;
        old_row = cat_window_placement(d->win);
        if (row < 0) {
            if (initialized) return corrupt_state(comp, "initialized but without a window placement");
            cat_window_reset(d->win);
            d->integ = NULL;
        } else {
            if (cat_window_set_placement(d->win, row, err, sizeof err) != CAT_OK) {
                fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: %s", err);
                return StatusError;
            }
            d->integ = cat_window_integrator(d->win);
            d->sys = (cat_system *)cat_window_system(d->win);
            if (cat_state_restore(d->integ, p, cat_system_state_size(d->sys)) != CAT_OK) {
                fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: %s", cat_error(d->integ));
                if (old_row >= 0 && cat_window_set_placement(d->win, old_row, err, sizeof err) == CAT_OK) {
                    d->integ = cat_window_integrator(d->win);
                    d->sys = (cat_system *)cat_window_system(d->win);
                } else { cat_window_reset(d->win); d->integ = NULL; }
                return StatusError;
            }
        }
    } else if (has) {
        if ((status = make_integrator(comp, &made)) > StatusWarning) return status;
        if (cat_state_restore(d->integ, p, cat_system_state_size(d->sys)) != CAT_OK) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: %s", cat_error(d->integ));
            return StatusError;
        }
    } else if (d->line) {
        cat_window_free(d->win);
        d->win = NULL;
        d->integ = NULL;
    } else {
        cat_integrator_free(d->integ);
        d->integ = NULL;
    }
    if (d->integ) cat_lookahead_discard(d->integ);
    d->law_cached = 0;
    d->v = values;
    d->static_valid = 0;
    d->have_good = have_good;
    memcpy(d->good_F, good_F, sizeof d->good_F);
    memcpy(d->good_x, good_x, sizeof d->good_x);
    d->cs = cs;
    return StatusOK;
}
