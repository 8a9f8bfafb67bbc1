/*
 * model.c -- the lumped-mass pantograph of docs/architecture.md ("Pantograph model").
 *
 * This is the C twin of pantograph_model/model.py: the same floating-point operations in
 * the same order (matrix assembly, Newmark coefficients, right-hand side, elimination
 * without pivoting), so FMU and Python agree to rounding.  Change both or neither.
 *
 *   M z'' + C z' + K z = e_0 (F_aero - (F - F_static)) + e_{n-1} (k_{n-1} z_base + c_{n-1} v_base)
 *   F = max(0, F_static + k_s (z_0 - z_wire) + c_s (z_0' - v_wire))
 *   F_base = (F_static + g sum m_i) + (k_{n-1} (z_base - z_{n-1}) + c_{n-1} (v_base - v_{n-1}))
 *            (force on the vehicle roof, downward positive: model.py base_force)
 *
 * Communication step dt not a multiple of internal_step h: if dt is within
 * SUBSTEP_TOLERANCE*h of k*h, k equal sub-steps of dt/k; otherwise floor(dt/h) sub-steps
 * of h and one shorter last sub-step (see model_do_step).
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "config.h"
#include "model.h"

#define SUBSTEP_TOLERANCE FMU_CONST_SUBSTEP_TOLERANCE

typedef struct {
    double h, beta, gamma, a0, a1, a2, a3, a4, a5;
} Newmark;

static PantographData *data_of(ModelInstance *comp)
{
    return (PantographData *)comp->model;
}

/* ===================================================================== parameters */

/* The double behind a parameter or input value reference, NULL for anything else. */
static double *real_parameter_or_input(PantographData *d, ValueReference vr)
{
    if (fmu_in_group(vr, FMU_GROUP_m_FIRST, FMU_GROUP_m_COUNT)) return &d->m[vr - FMU_GROUP_m_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_k_FIRST, FMU_GROUP_k_COUNT)) return &d->k[vr - FMU_GROUP_k_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_c_FIRST, FMU_GROUP_c_COUNT)) return &d->c[vr - FMU_GROUP_c_FIRST];
    switch (vr) {
    case VR_static_force:      return &d->static_force;
    case VR_aero_coefficient:  return &d->aero_coefficient;
    case VR_contact_stiffness: return &d->contact_stiffness;
    case VR_contact_damping:   return &d->contact_damping;
    case VR_internal_step:     return &d->internal_step;
    case VR_beta:              return &d->beta;
    case VR_gamma:             return &d->gamma;
    case VR_x0:                return &d->x0;
    case VR_gravity:           return &d->gravity;
    case VR_z_wire:            return &d->z_wire;
    case VR_v_wire:            return &d->v_wire;
    case VR_z_base:            return &d->z_base;
    case VR_v_base:            return &d->v_base;
    case VR_speed:             return &d->speed;
    case VR_z_wire_free:       return &d->z_wire_free;
    case VR_v_wire_free:       return &d->v_wire_free;
    case VR_wire_compliance:   return &d->wire_compliance;
    case VR_wire_velocity_compliance: return &d->wire_velocity_compliance;
    case VR_wire_law_time:     return &d->wire_law_time;
    case VR_F_wire:            return &d->F_wire;
    default:                   return NULL;
    }
}

/* Same rules as pantograph_model.design.PantographDesign (plus the Newmark and step
 * parameters, as in numerics.newmark.coefficients).  Non-finite values never get
 * here: the layer rejects them. */
static Status validate_parameters(ModelInstance *comp, const PantographData *d)
{
    int i, n = d->n_masses;
#define REJECT(vr, value, rule)                                                                 \
    do {                                                                                        \
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s = %.17g: %s", fmu_variable_name(vr), \
                (double)(value), rule);                                                         \
        return StatusError;                                                                     \
    } while (0)

    if (n < 1 || n > MAX_MASSES) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "n_masses = %d: must be 1 .. %d (compiled maximum)",
                n, MAX_MASSES);
        return StatusError;
    }
    for (i = 0; i < n; i++) {
        if (!(d->m[i] > 0.0)) REJECT(FMU_GROUP_m_FIRST + i, d->m[i], "a mass must be > 0 kg");
        if (!(d->k[i] >= 0.0)) REJECT(FMU_GROUP_k_FIRST + i, d->k[i], "a stiffness must be >= 0 N/m");
        if (!(d->c[i] >= 0.0)) REJECT(FMU_GROUP_c_FIRST + i, d->c[i], "a damping must be >= 0 N s/m");
    }
    if (!(d->k[n - 1] > 0.0)) {
        REJECT(FMU_GROUP_k_FIRST + n - 1, d->k[n - 1],
               "the lowest (base) spring must be > 0 N/m, otherwise the stiffness matrix is singular");
    }
    if (!(d->static_force >= 0.0)) REJECT(VR_static_force, d->static_force, "must be >= 0 N");
    if (!(d->contact_stiffness > 0.0)) REJECT(VR_contact_stiffness, d->contact_stiffness, "must be > 0 N/m");
    if (!(d->contact_damping >= 0.0)) REJECT(VR_contact_damping, d->contact_damping, "must be >= 0 N s/m");
    if (!(d->internal_step > 0.0)) REJECT(VR_internal_step, d->internal_step, "must be > 0 s");
    if (fmu_check_internal_step(comp, VR_internal_step, d->internal_step, MIN_INTERNAL_STEP, DEFAULT_STEP_SIZE)
        != StatusOK) return StatusError;
    if (!(d->beta > 0.0 && d->beta <= 0.5)) REJECT(VR_beta, d->beta, "Newmark beta must be in (0, 0.5]");
    if (!(d->gamma >= 0.0 && d->gamma <= 1.0)) REJECT(VR_gamma, d->gamma, "Newmark gamma must be in [0, 1]");
    if (!(d->gravity >= 0.0)) REJECT(VR_gravity, d->gravity, "must be >= 0 m/s2");
    if (d->contact_solve != 0 && d->contact_solve != 1) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "contact_solve = %d: must be 0 (the wire held over a step) or 1 (the catenary's law of the step)",
                d->contact_solve);
        return StatusError;
    }
#undef REJECT
    return StatusOK;
}

/* Assembled spring by spring, in the order of model.py's _matrix_lists. */
static void assemble(PantographData *d)
{
    const int n = d->n_masses;
    int i;
    memset(d->M, 0, sizeof d->M);
    memset(d->C, 0, sizeof d->C);
    memset(d->K, 0, sizeof d->K);
    for (i = 0; i < n; i++) {
        d->M[i][i] = d->m[i];
    }
    for (i = 0; i < n; i++) {
        const double k = d->k[i], c = d->c[i];
        d->K[i][i] += k;
        d->C[i][i] += c;
        if (i + 1 < n) { /* spring i joins mass i and i+1; the last one joins the base */
            d->K[i + 1][i + 1] += k;
            d->K[i][i + 1] -= k;
            d->K[i + 1][i] -= k;
            d->C[i + 1][i + 1] += c;
            d->C[i][i + 1] -= c;
            d->C[i + 1][i] -= c;
        }
    }
}

/* ===================================================================== numerics */

/* Gaussian elimination without pivoting (SPD matrix); A and b are overwritten. */
static void solve(int n, double A[MAX_MASSES][MAX_MASSES], double b[MAX_MASSES], double x[MAX_MASSES])
{
    int i, j, k;
    for (k = 0; k < n; k++) {
        for (i = k + 1; i < n; i++) {
            const double f = A[i][k] / A[k][k];
            for (j = k; j < n; j++) {
                A[i][j] -= f * A[k][j];
            }
            b[i] -= f * b[k];
        }
    }
    for (i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (j = i + 1; j < n; j++) {
            s -= A[i][j] * x[j];
        }
        x[i] = s / A[i][i];
    }
}

/* e_0 F_aero + e_{n-1} (k_{n-1} z_base + c_{n-1} v_base); the contact term is added later. */
static void external_load(const PantographData *d, double v_base, double f[MAX_MASSES])
{
    const int n = d->n_masses;
    int i;
    for (i = 0; i < MAX_MASSES; i++) {
        f[i] = 0.0;
    }
    f[0] += d->aero_coefficient * d->speed * d->speed;
    f[n - 1] += d->k[n - 1] * d->z_base + d->c[n - 1] * v_base;
}

/* Active-set static solve for the current inputs: contact first, free if F < 0. */
static void static_equilibrium(PantographData *d, double z[MAX_MASSES], double *F)
{
    const int n = d->n_masses;
    const double k_s = d->contact_stiffness;
    double f[MAX_MASSES], A[MAX_MASSES][MAX_MASSES], b[MAX_MASSES];
    double force;

    external_load(d, 0.0, f);
    memcpy(A, d->K, sizeof A);
    memcpy(b, f, sizeof b);
    A[0][0] += k_s;
    b[0] += k_s * d->z_wire;
    solve(n, A, b, z);
    force = d->static_force + k_s * (z[0] - d->z_wire);
    if (force < 0.0) {
        memcpy(A, d->K, sizeof A);
        memcpy(b, f, sizeof b);
        b[0] += d->static_force;
        solve(n, A, b, z);
        force = 0.0;
    }
    *F = force;
}

/* Same expressions as numerics.newmark.coefficients. */
static Newmark coefficients(double h, double beta, double gamma)
{
    Newmark c;
    c.h = h;
    c.beta = beta;
    c.gamma = gamma;
    c.a0 = 1.0 / (beta * h * h);
    c.a1 = gamma / (beta * h);
    c.a2 = 1.0 / (beta * h);
    c.a3 = 1.0 / (2.0 * beta) - 1.0;
    c.a4 = gamma / beta - 1.0;
    c.a5 = h * (gamma / (2.0 * beta) - 1.0);
    return c;
}

static void newmark_update(const Newmark *c, int n, const double z_new[], const double z[], const double v[],
                           const double a[], double v_new[], double a_new[])
{
    int i;
    for (i = 0; i < n; i++) {
        a_new[i] = c->a0 * (z_new[i] - z[i]) - c->a2 * v[i] - c->a3 * a[i];
    }
    for (i = 0; i < n; i++) {
        v_new[i] = v[i] + c->h * ((1.0 - c->gamma) * a[i] + c->gamma * a_new[i]);
    }
}

/* The step's effective matrix S = a0 M + a1 C + K, right-hand side f + M u + C w, and w
 * (v_new = a1 z_new - w) from the state (model.py _substep). */
static void step_system(const PantographData *d, const Newmark *c, const double f[MAX_MASSES],
                        double S[MAX_MASSES][MAX_MASSES], double rhs[MAX_MASSES], double w[MAX_MASSES])
{
    const int n = d->n_masses;
    double u[MAX_MASSES];
    int i, j;

    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            S[i][j] = c->a0 * d->M[i][j] + c->a1 * d->C[i][j] + d->K[i][j];
        }
    }
    for (i = 0; i < n; i++) {
        u[i] = c->a0 * d->z[i] + c->a2 * d->v[i] + c->a3 * d->a[i];
    }
    for (i = 0; i < n; i++) {
        w[i] = c->a1 * d->z[i] + c->a4 * d->v[i] + c->a5 * d->a[i];
    }
    for (i = 0; i < n; i++) {
        double r = f[i];
        for (j = 0; j < n; j++) {
            r += d->M[i][j] * u[j];
        }
        for (j = 0; j < n; j++) {
            r += d->C[i][j] * w[j];
        }
        rhs[i] = r;
    }
}

/* The contact over a step, F = F_p + k_e (z_head - z_r) + c_e (v_head - v_r) at its end.
 * The wire held at (z_wire, v_wire): F_p = F_static, k_e = k_s, c_e = c_s.  With the
 * catenary's law of the step, z_wire = z_f + c_z F and v_wire = v_f + c_v F, the same
 * contact law solved for F gives F D = F_static + k_s (z_head - z_f) + c_s (v_head - v_f),
 * D = 1 + k_s c_z + c_s c_v: a softer spring and damper and a smaller preload. */
typedef struct {
    double F_p, k_e, c_e, z_r, v_r;
} ContactLaw;

static ContactLaw held_wire(const PantographData *d)
{
    const ContactLaw law = {d->static_force, d->contact_stiffness, d->contact_damping, d->z_wire, d->v_wire};
    return law;
}

static ContactLaw wire_law(const PantographData *d)
{
    const double D = 1.0 + d->contact_stiffness * d->wire_compliance + d->contact_damping * d->wire_velocity_compliance;
    const ContactLaw law = {d->static_force / D, d->contact_stiffness / D, d->contact_damping / D, d->z_wire_free,
                            d->v_wire_free};
    return law;
}

static void take_step(PantographData *d, const double z_new[], const double v_new[], const double a_new[], double F)
{
    const size_t bytes = sizeof(double) * (size_t)d->n_masses;
    memcpy(d->z, z_new, bytes);
    memcpy(d->v, v_new, bytes);
    memcpy(d->a, a_new, bytes);
    d->F = F;
}

/* One Newmark step of size c->h with implicit unilateral contact (model.py _substep); with
 * law = held_wire(d) exactly model.py's arithmetic (the F_static - F_p term is then 0). */
static void substep(PantographData *d, const Newmark *c, const double f[MAX_MASSES], const ContactLaw *law)
{
    const int n = d->n_masses;
    double S[MAX_MASSES][MAX_MASSES], A[MAX_MASSES][MAX_MASSES];
    double w[MAX_MASSES], rhs[MAX_MASSES], b[MAX_MASSES];
    double z_new[MAX_MASSES], v_new[MAX_MASSES], a_new[MAX_MASSES];
    double F;

    step_system(d, c, f, S, rhs, w);
    /* Try "in contact": the contact spring and damper act on the head, implicitly. */
    memcpy(A, S, sizeof A);
    memcpy(b, rhs, sizeof b);
    A[0][0] += law->k_e + c->a1 * law->c_e;
    b[0] += law->k_e * law->z_r + law->c_e * law->v_r + law->c_e * w[0] + (d->static_force - law->F_p);
    solve(n, A, b, z_new);
    newmark_update(c, n, z_new, d->z, d->v, d->a, v_new, a_new);
    F = law->F_p + law->k_e * (z_new[0] - law->z_r) + law->c_e * (v_new[0] - law->v_r);
    if (F < 0.0) {
        /* The head would pull the wire down: lift-off, the preload acts alone. */
        memcpy(A, S, sizeof A);
        memcpy(b, rhs, sizeof b);
        b[0] += d->static_force;
        solve(n, A, b, z_new);
        newmark_update(c, n, z_new, d->z, d->v, d->a, v_new, a_new);
        F = 0.0;
    }
    take_step(d, z_new, v_new, a_new, F);
}

/* One step with the contact force given (the catenary solved it first, with this
 * pantograph's law of the step): the head carries F_static - F. */
static void forced_substep(PantographData *d, const Newmark *c, const double f[MAX_MASSES], double F)
{
    double S[MAX_MASSES][MAX_MASSES], w[MAX_MASSES], rhs[MAX_MASSES];
    double z_new[MAX_MASSES], v_new[MAX_MASSES], a_new[MAX_MASSES];

    step_system(d, c, f, S, rhs, w);
    rhs[0] += d->static_force - F;
    solve(d->n_masses, S, rhs, z_new);
    newmark_update(c, d->n_masses, z_new, d->z, d->v, d->a, v_new, a_new);
    take_step(d, z_new, v_new, a_new, F);
}

/* The head's displacement with the contact spring on it: for A = A0 + add e_0 e_0^T, p_0 of
 * A p = rhs and g_0 of A g = e_0 (the response to a unit force on the head); the laws below. */
static void head_responses(int n, const double A0[MAX_MASSES][MAX_MASSES], double add, const double rhs[MAX_MASSES],
                           double *p0, double *g0)
{
    double A[MAX_MASSES][MAX_MASSES], b[MAX_MASSES], e[MAX_MASSES], x[MAX_MASSES];
    int i;
    memcpy(A, A0, sizeof A);
    memcpy(b, rhs, sizeof b);
    A[0][0] += add;
    solve(n, A, b, x);
    *p0 = x[0];
    memcpy(A, A0, sizeof A);
    A[0][0] += add;
    for (i = 0; i < MAX_MASSES; i++) e[i] = 0.0;
    e[0] = 1.0;
    solve(n, A, e, x);
    *g0 = x[0];
}

/* The head's static law for the catenary's initial equilibrium (contact_solve): with the
 * contact spring on the head, z = p + g k_s z_wire (p the head's static displacement against a
 * wire at 0, g its response to a unit force), so F = F_static + k_s p_0 + k_s (k_s g_0 - 1) z_wire
 * while in contact (static_equilibrium's in-contact branch, solved for the wire). */
static void static_law(const PantographData *d, double *F0, double *dz)
{
    const double k_s = d->contact_stiffness;
    double f[MAX_MASSES], p0, g0;
    if (d->n_masses < 1 || d->n_masses > MAX_MASSES) { *F0 = *dz = 0.0; return; }   /* not validated yet */
    external_load(d, 0.0, f);
    head_responses(d->n_masses, d->K, k_s, f, &p0, &g0);
    *F0 = d->static_force + k_s * p0;
    *dz = k_s * (k_s * g0 - 1.0);
    if (!(isfinite(*F0) && isfinite(*dz))) *F0 = *dz = 0.0;   /* no valid state: no law */
}

/* The head's law of the coming step of internal_step for the catenary (contact_solve):
 * while in contact the step is affine in the wire's displacement and velocity at its end,
 * F = max(0, F0 + dz z_wire + dv v_wire).  With kappa = k_s + a1 c_s, p and g the head's
 * displacement of the in-contact step against a wire at rest at 0 and per unit of the
 * wire's pull k_s z_wire + c_s v_wire: F0 = F_static + kappa p - c_s w_0,
 * dz = k_s (kappa g - 1), dv = c_s (kappa g - 1). */
static void head_law(const PantographData *d, double *F0, double *dz, double *dv)
{
    const Newmark c = coefficients(d->internal_step, d->beta, d->gamma);
    const double k_s = d->contact_stiffness, c_s = d->contact_damping, kappa = k_s + c.a1 * c_s;
    double f[MAX_MASSES], S[MAX_MASSES][MAX_MASSES], w[MAX_MASSES], rhs[MAX_MASSES], p0, g0;

    if (d->n_masses < 1 || d->n_masses > MAX_MASSES) { *F0 = *dz = *dv = 0.0; return; }   /* not validated yet */
    external_load(d, d->v_base, f);
    step_system(d, &c, f, S, rhs, w);
    rhs[0] += c_s * w[0];
    head_responses(d->n_masses, S, kappa, rhs, &p0, &g0);
    *F0 = d->static_force + kappa * p0 - c_s * w[0];
    *dz = k_s * (kappa * g0 - 1.0);
    *dv = c_s * (kappa * g0 - 1.0);
    if (!(isfinite(*F0) && isfinite(*dz) && isfinite(*dv))) {
        *F0 = *dz = *dv = 0.0;   /* no valid state (before initialization, after an error): no law */
    }
}

/* Force on the vehicle roof, downward positive, for the current state and base inputs
 * (model.py base_force: same operations, same order). */
static double base_force(const PantographData *d)
{
    const int n = d->n_masses;
    double w = 0.0;
    int i;
    if (n < 1 || n > MAX_MASSES) {
        return 0.0; /* not validated yet (outputs are only served after validation) */
    }
    for (i = 0; i < n; i++) {
        w += d->m[i];
    }
    return (d->static_force + d->gravity * w)
           + (d->k[n - 1] * (d->z_base - d->z[n - 1]) + d->c[n - 1] * (d->v_base - d->v[n - 1]));
}


/* The state at the communication point (z, v, a, F, x) */
typedef struct {
    double z[MAX_MASSES], v[MAX_MASSES], a[MAX_MASSES], F, x;
} StepState;

static void save_step_state(const PantographData *d, StepState *s)
{
    memcpy(s->z, d->z, sizeof s->z);
    memcpy(s->v, d->v, sizeof s->v);
    memcpy(s->a, d->a, sizeof s->a);
    s->F = d->F;
    s->x = d->x;
}

static void restore_step_state(PantographData *d, const StepState *s)
{
    memcpy(d->z, s->z, sizeof s->z);
    memcpy(d->v, s->v, sizeof s->v);
    memcpy(d->a, s->a, sizeof s->a);
    d->F = s->F;
    d->x = s->x;
}

static bool state_finite(const PantographData *d)
{
    return fmu_all_finite(d->z, MAX_MASSES) && fmu_all_finite(d->v, MAX_MASSES) && fmu_all_finite(d->a, MAX_MASSES)
           && isfinite(d->F) && isfinite(d->x);
}

/* Static equilibrium for the current parameters and inputs becomes the state (v = a = 0).
 * Computed on a copy and taken only if finite: after a failure the getters (allowed in the
 * error state, for diagnostics) still give the last valid values, never NaN or inf. */
static Status initialize_state(ModelInstance *comp)
{
    PantographData *d = data_of(comp);
    PantographData trial;
    Status status = validate_parameters(comp, d);
    if (status > StatusWarning) {
        return status;
    }
    trial = *d;
    assemble(&trial);
    memset(trial.z, 0, sizeof trial.z);
    memset(trial.v, 0, sizeof trial.v);
    memset(trial.a, 0, sizeof trial.a);
    static_equilibrium(&trial, trial.z, &trial.F);
    trial.x = trial.x0;
    if (!state_finite(&trial) || !fmu_all_finite(trial.K, (size_t)MAX_MASSES * MAX_MASSES)
        || !fmu_all_finite(trial.C, (size_t)MAX_MASSES * MAX_MASSES)) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "static equilibrium: the solution is not finite (z_head = %g m, F = %g N): parameters or inputs "
                "too extreme, or a stiffness k_i = 0 leaves a mass unsupported", trial.z[0], trial.F);
        return StatusError;
    }
    *d = trial;
    return StatusOK;
}

/* ===================================================================== model interface */

FMU_FLAT_MODEL_DATA(PantographData)

Status model_exit_initialization(ModelInstance *comp)
{
    const PantographData *d = data_of(comp);
    Status status = initialize_state(comp);
    if (status <= StatusWarning) {
        fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "static equilibrium: F = %.17g N, z_head = %.17g m", d->F, d->z[0]);
    }
    return status;
}

Status model_terminate(ModelInstance *comp)
{
    (void)comp;
    return StatusOK;
}

Status model_get_real(ModelInstance *comp, ValueReference vr, double *value)
{
    PantographData *d = data_of(comp);

    /* In initialization mode the outputs follow the inputs: an importer may iterate the
     * initial equilibrium with the catenary. */
    if (comp->mode == ModeInitialization && fmu_variables[vr].causality == CausalityOutput) {
        Status status = initialize_state(comp);
        if (status > StatusWarning) {
            return status;
        }
    }
    if (fmu_in_group(vr, FMU_GROUP_z_FIRST, FMU_GROUP_z_COUNT)) {
        const int i = (int)(vr - FMU_GROUP_z_FIRST);
        *value = i < d->n_masses ? d->z[i] : 0.0;
        return StatusOK;
    }
    switch (vr) {
    case VR_F_contact: *value = d->F; return StatusOK;
    case VR_v_head:    *value = d->v[0]; return StatusOK;
    case VR_x:         *value = d->x; return StatusOK;
    case VR_law_time:  *value = comp->time; return StatusOK;
    case VR_F_static_0:
    case VR_F_static_dz: {
        double F0, dz;
        static_law(d, &F0, &dz);
        *value = vr == VR_F_static_0 ? F0 : dz;
        return StatusOK;
    }
    case VR_F_next_0:
    case VR_F_next_dz:
    case VR_F_next_dv: {
        double F0, dz, dv;
        head_law(d, &F0, &dz, &dv);
        *value = vr == VR_F_next_0 ? F0 : vr == VR_F_next_dz ? dz : dv;
        return StatusOK;
    }
    case VR_F_base:
        *value = base_force(d);
        if (!isfinite(*value)) {     /* the roof inputs are finite, but e.g. k z_base overflowed */
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                    "F_base = %g is not finite (z_base = %g m, v_base = %g m/s): the roof inputs are out of range",
                    *value, d->z_base, d->v_base);
            return StatusError;
        }
        return StatusOK;
    default:           break;
    }
    return fmu_get_real_field(comp, vr, real_parameter_or_input(d, vr), value);
}

Status model_set_real(ModelInstance *comp, ValueReference vr, double value)
{
    return fmu_set_real_field(comp, vr, real_parameter_or_input(data_of(comp), vr), value);
}

Status model_get_integer(ModelInstance *comp, ValueReference vr, int *value)
{
    if (vr == VR_n_masses) {
        *value = data_of(comp)->n_masses;
        return StatusOK;
    }
    if (vr == VR_contact_solve) {
        *value = data_of(comp)->contact_solve;
        return StatusOK;
    }
    return fmu_no_variable(comp, "Integer", vr);
}

Status model_set_integer(ModelInstance *comp, ValueReference vr, int value)
{
    if (vr == VR_n_masses) {
        data_of(comp)->n_masses = value; /* range checked at exitInitializationMode */
        return StatusOK;
    }
    if (vr == VR_contact_solve) {
        data_of(comp)->contact_solve = value; /* range checked at exitInitializationMode */
        return StatusOK;
    }
    return fmu_no_variable(comp, "Integer", vr);
}

Status model_get_boolean(ModelInstance *comp, ValueReference vr, bool *value)
{
    if (vr == VR_in_contact) {
        if (comp->mode == ModeInitialization) {
            Status status = initialize_state(comp);
            if (status > StatusWarning) {
                return status;
            }
        }
        *value = data_of(comp)->F > 0.0;
        return StatusOK;
    }
    return fmu_no_variable(comp, "Boolean", vr);
}

Status model_set_boolean(ModelInstance *comp, ValueReference vr, bool value)
{
    (void)value;
    fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "no settable Boolean variable with value reference %u",
            (unsigned)vr);
    return StatusError;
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

/* contact_solve = 1: one step of internal_step with the catenary's law of this step
 * (wire_law_time = this step's start: a Jacobi importer, or this FMU stepping first), or
 * with the force the catenary solved for it (wire_law_time = this step's end: the
 * catenary stepped first, with this FMU's law).  Anything else (no law: the catenary
 * could not look ahead, or it is not connected) steps with the wire held, as
 * contact_solve = 0, and says so once. */
static Status contact_solved_step(ModelInstance *comp, double dt, double n_full, double h_last, const double f[MAX_MASSES])
{
    PantographData *d = data_of(comp);
    const Newmark c = coefficients(dt, d->beta, d->gamma);
    const double slack = 0.25 * dt;
    if (!(n_full == 1.0 && h_last == 0.0)) {
        fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS,
                "doStep(t = %.17g, h = %.17g): contact_solve = 1 takes communication steps of one internal_step "
                "(%.17g s): the catenary's law is for one step", comp->time, dt, d->internal_step);
        return StatusDiscard;
    }
    if (fabs(d->wire_law_time - comp->time) <= slack) {
        const ContactLaw law = wire_law(d);
        if (d->last_by_law && d->F_wire != d->F && d->F_wire >= 0.0) {
            /* The catenary solved the last step exactly and with another force than this law
             * gave (its slack set changed with the force): that step again with its force, so
             * that both FMUs continue from the one solution. */
            memcpy(d->z, d->z_before, sizeof d->z);
            memcpy(d->v, d->v_before, sizeof d->v);
            memcpy(d->a, d->a_before, sizeof d->a);
            forced_substep(d, &c, d->f_before, d->F_wire);
        }
        memcpy(d->z_before, d->z, sizeof d->z);
        memcpy(d->v_before, d->v, sizeof d->v);
        memcpy(d->a_before, d->a, sizeof d->a);
        memcpy(d->f_before, f, sizeof d->f_before);
        substep(d, &c, f, &law);
        d->last_by_law = 1;
        return StatusOK;
    }
    d->last_by_law = 0;
    if (fabs(d->wire_law_time - (comp->time + dt)) <= slack && d->F_wire >= 0.0) {
        forced_substep(d, &c, f, d->F_wire);
    } else {
        const ContactLaw law = held_wire(d);
        if (!d->fallback_logged) {
            fmu_log(comp, StatusWarning, FMU_LOG_BY_STATUS,
                    "doStep(t = %.17g): contact_solve = 1 but wire_law_time = %.17g s is neither this step's start "
                    "nor its end: this step (and any later one without the catenary's law) holds z_wire, v_wire "
                    "(explicit coupling); connect the catenary's z_wire_free_J, v_wire_free_J, wire_compliance_J, "
                    "wire_velocity_compliance_J, wire_law_time and F_wire_J", comp->time, d->wire_law_time);
            d->fallback_logged = 1;
        }
        substep(d, &c, f, &law);
    }
    return StatusOK;
}

Status model_do_step(ModelInstance *comp, double dt)
{
    PantographData *d = data_of(comp);
    const double h = d->internal_step;
    const double k = floor(dt / h + 0.5);
    double n_full, h_full, h_last, f[MAX_MASSES];
    StepState before;
    long long i;

    /* Partition as pantograph_model.model.substep_partition. */
    if (k >= 1.0 && fabs(dt - k * h) <= SUBSTEP_TOLERANCE * h) {
        n_full = k;
        h_full = dt / k;
        h_last = 0.0;
    } else {
        n_full = floor(dt / h);
        h_full = h;
        h_last = dt - n_full * h;
    }
    if (fmu_check_substeps(comp, VR_internal_step, h, dt) != StatusOK) {
        return StatusDiscard;
    }
    save_step_state(d, &before);
    external_load(d, d->v_base, f);
    if (d->contact_solve) {
        if (contact_solved_step(comp, dt, n_full, h_last, f) != StatusOK) {
            return StatusDiscard;
        }
    } else {
        const ContactLaw law = held_wire(d);
        if (n_full > 0.0) {
            const Newmark c = coefficients(h_full, d->beta, d->gamma);
            for (i = 0; i < (long long)n_full; i++) {
                substep(d, &c, f, &law);
            }
        }
        if (h_last > 0.0) {
            const Newmark c = coefficients(h_last, d->beta, d->gamma);
            substep(d, &c, f, &law);
        }
    }
    d->x += d->speed * dt;
    if (!state_finite(d)) {
        /* Discard means "not done": the state at the communication point is kept. */
        restore_step_state(d, &before);
        fmu_log(comp, StatusDiscard, FMU_LOG_BY_STATUS,
                "doStep(t = %.17g, h = %.17g): the state became non-finite (communication step too small for "
                "the Newmark coefficients, or parameters/inputs too extreme)", comp->time, dt);
        return StatusDiscard;
    }
    return StatusOK;
}


/* The buffer is importer-supplied bytes: check every field before taking it. */
Status model_state_restore(ModelInstance *comp, const void *buffer, Mode mode)
{
    PantographData *candidate;
    const size_t n_doubles = (sizeof(PantographData) - offsetof(PantographData, m)) / sizeof(double);
    Status status = StatusOK;

    if (!fmu_all_finite((const unsigned char *)buffer + offsetof(PantographData, m), n_doubles)) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: it holds non-finite values (corrupt state)");
        return StatusError;
    }
    candidate = (PantographData *)fmu_calloc(comp, 1, sizeof(PantographData));
    if (candidate == NULL) return StatusError;
    memcpy(candidate, buffer, sizeof(PantographData));
    if (mode & (ModeStep | ModeStepFailed | ModeTerminated)) {
        /* after initialization: the parameters were validated and the matrices are theirs */
        if (validate_parameters(comp, candidate) > StatusWarning) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: its parameters are invalid (corrupt state)");
            status = StatusError;
        } else {
            PantographData check = *candidate;
            assemble(&check);
            if (memcmp(check.M, candidate->M, sizeof check.M) != 0 || memcmp(check.C, candidate->C, sizeof check.C) != 0
                || memcmp(check.K, candidate->K, sizeof check.K) != 0) {
                fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                        "FMU state: its matrices do not belong to its parameters (corrupt state)");
                status = StatusError;
            }
        }
    }
    if (status == StatusOK) memcpy(comp->model, candidate, sizeof(PantographData));
    fmu_free(comp, candidate);
    return status;
}
