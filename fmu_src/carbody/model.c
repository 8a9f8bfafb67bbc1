/*
 * model.c -- a car body on its secondary suspension (fmu_builder/carbody_fmu.py):
 *
 *   m z'' + c (z' - w') + k (z - w) = -(F_base - static_load)
 *   w(x) = sum_i A_i sin(2 pi x / L_i + phi_i),  w' = speed dw/dx,  x = x0 + int speed dt
 *   speed = train_speed, or v(t) linear between the n_profile points (profile_t, profile_v),
 *   constant beyond the last; then x(t) is its exact integral (numerics.kinematics.Motion)
 *
 * Newmark (beta, gamma) at internal_step h, F_base held over the communication step, the
 * irregularity taken at the end of each sub-step.  Sub-steps as the pantograph's
 * (pantograph_model.model.substep_partition).  rigid = 1: z = w, z' = w', z'' = 0.
 * The initial state (exitInitializationMode) is z = w(x0), v = w'(x0), a = 0: at rest
 * relative to the track, in equilibrium with the roof load static_load (it does not depend
 * on the F_base input, so an importer's propagation of initial values through
 * pantograph.F_base -> F_base -> z_base -> pantograph has no loop).
 */
#include <math.h>
#include <string.h>

#include "config.h"
#include "model.h"

#define SUBSTEP_TOLERANCE FMU_CONST_SUBSTEP_TOLERANCE
#define TWO_PI 6.283185307179586
#define STABILITY_SLACK 8.881784197001252e-16 /* 4 DBL_EPSILON, relative */
#define MAX_AMPLITUDE 1.0                     /* [m] */
#define MIN_WAVELENGTH 0.01                   /* [m] */
#define MAX_WAVELENGTH 1e5                    /* [m] */

static CarbodyData *data_of(ModelInstance *comp)
{
    return (CarbodyData *)comp->model;
}

static double *real_parameter_or_input(CarbodyData *d, ValueReference vr)
{
    if (fmu_in_group(vr, FMU_GROUP_A_FIRST, FMU_GROUP_A_COUNT)) return &d->amplitude[vr - FMU_GROUP_A_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_L_FIRST, FMU_GROUP_L_COUNT)) return &d->wavelength[vr - FMU_GROUP_L_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_phi_FIRST, FMU_GROUP_phi_COUNT)) return &d->phase[vr - FMU_GROUP_phi_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_pt_FIRST, FMU_GROUP_pt_COUNT)) return &d->profile_t[vr - FMU_GROUP_pt_FIRST];
    if (fmu_in_group(vr, FMU_GROUP_pv_FIRST, FMU_GROUP_pv_COUNT)) return &d->profile_v[vr - FMU_GROUP_pv_FIRST];
    switch (vr) {
    case VR_mass:          return &d->mass;
    case VR_stiffness:     return &d->stiffness;
    case VR_damping:       return &d->damping;
    case VR_static_load:   return &d->static_load;
    case VR_train_speed:   return &d->train_speed;
    case VR_x0:            return &d->x0;
    case VR_internal_step: return &d->internal_step;
    case VR_beta:          return &d->beta;
    case VR_gamma:         return &d->gamma;
    case VR_F_base:        return &d->F_base;
    default:               return NULL;
    }
}

static Status validate_parameters(ModelInstance *comp, const CarbodyData *d)
{
    int i;
#define REJECT(vr, value, rule)                                                                 \
    do {                                                                                        \
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s = %.17g: %s", fmu_variable_name(vr), \
                (double)(value), rule);                                                         \
        return StatusError;                                                                     \
    } while (0)

    if (d->rigid != 0 && d->rigid != 1) REJECT(VR_rigid, d->rigid, "must be 0 (sprung body) or 1 (rigid)");
    if (!d->rigid) {
        if (!(d->mass > 0.0)) REJECT(VR_mass, d->mass, "must be > 0 kg");
        if (!(d->stiffness > 0.0)) REJECT(VR_stiffness, d->stiffness, "must be > 0 N/m");
        if (!(d->damping >= 0.0)) REJECT(VR_damping, d->damping, "must be >= 0 N s/m");
    }
    if (!(d->train_speed >= 0.0)) REJECT(VR_train_speed, d->train_speed, "must be >= 0 m/s");
    if (!(d->internal_step > 0.0)) REJECT(VR_internal_step, d->internal_step, "must be > 0 s");
    if (!(d->beta > 0.0 && d->beta <= 0.5)) REJECT(VR_beta, d->beta, "Newmark beta must be in (0, 0.5]");
    /* gamma < 1/2 amplifies every mode at any step (numerical negative damping): as the scenario
     * gate (simulation/schema.py GAMMA_RANGE) */
    if (!(d->gamma >= 0.5 && d->gamma <= 1.0)) {
        REJECT(VR_gamma, d->gamma, "Newmark gamma must be in [0.5, 1] (below 1/2 the scheme amplifies every mode at any step)");
    }
    if (!d->rigid && d->gamma / 2.0 - d->beta > 0.0) {
        /* Newmark is only conditionally stable for beta < gamma/2: omega h <= 1/sqrt(gamma/2 - beta)
         * (Fox-Goodwin, beta = 1/12, gamma = 1/2: k <= 6 m / h^2).  The undamped limit; damping only
         * widens it for gamma > 1/2.  Beyond it the body diverges (z_base -> inf within a run). */
        const double limit = 1.0 / (d->gamma / 2.0 - d->beta);
        const double omega2_h2 = d->stiffness / d->mass * d->internal_step * d->internal_step;
        /* a few ulps of slack: k = 6 m/h^2 itself (the documented "at most") must pass although
         * k/m h^2 rounds to 6 + 1 ulp; beyond the limit by 1e-15 the growth is ~3e-8 per step */
        if (!(omega2_h2 <= limit * (1.0 + STABILITY_SLACK))) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                    "stiffness = %.17g N/m: Newmark (beta = %.17g, gamma = %.17g) at internal_step = %.17g s is "
                    "unstable for this body: k h^2 / m = %.6g exceeds 1/(gamma/2 - beta) = %.6g; allowed is "
                    "stiffness <= %.6g N/m at this mass and step (or a smaller internal_step, or beta >= gamma/2)",
                    d->stiffness, d->beta, d->gamma, d->internal_step, omega2_h2, limit,
                    limit * d->mass / (d->internal_step * d->internal_step));
            return StatusError;
        }
    }
    if (d->n_profile != 0 && (d->n_profile < 2 || d->n_profile > MAX_PROFILE)) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "n_profile = %d: must be 0 (constant train_speed) or 2 .. %d",
                d->n_profile, MAX_PROFILE);
        return StatusError;
    }
    if (d->n_profile > 0 && d->profile_t[0] != 0.0) {
        REJECT(FMU_GROUP_pt_FIRST, d->profile_t[0], "the speed profile must start at t = 0 s");
    }
    for (i = 0; i < d->n_profile; i++) {
        if (i > 0 && !(d->profile_t[i] > d->profile_t[i - 1])) {
            REJECT(FMU_GROUP_pt_FIRST + i, d->profile_t[i], "the profile times must ascend");
        }
        if (!(d->profile_v[i] > 0.0)) REJECT(FMU_GROUP_pv_FIRST + i, d->profile_v[i], "a profile speed must be > 0 m/s");
    }
    /* The track irregularity: a vertical track geometry fault is mm to cm high (EN 13848) and at
     * least a few cm long (rail corrugation); the bounds are generous and those of the scenario
     * gate's irregularity (wavelength 0.01 .. 1e5 m).  With them w and w' = speed dw/dx are
     * bounded by sum |A_i| and sum |A_i| 2 pi / L_i * speed, checked finite below. */
    for (i = 0; i < MAX_SINES; i++) {
        if (!(d->wavelength[i] > 0.0)) {
            REJECT(FMU_GROUP_L_FIRST + i, d->wavelength[i], "a wavelength must be > 0 m");
        }
        if (!(fabs(d->amplitude[i]) <= MAX_AMPLITUDE)) {
            REJECT(FMU_GROUP_A_FIRST + i, d->amplitude[i], "a track irregularity amplitude must be in [-1, 1] m");
        }
        if (d->amplitude[i] != 0.0 && !(d->wavelength[i] >= MIN_WAVELENGTH && d->wavelength[i] <= MAX_WAVELENGTH)) {
            REJECT(FMU_GROUP_L_FIRST + i, d->wavelength[i],
                   "the wavelength of a sine with an amplitude must be in [0.01, 1e5] m");
        }
        if (!isfinite(d->phase[i])) REJECT(FMU_GROUP_phi_FIRST + i, d->phase[i], "a phase must be finite");
    }
    {
        double v_max = d->train_speed, w_dot_max = 0.0;
        for (i = 0; i < d->n_profile; i++) {
            v_max = d->profile_v[i] > v_max ? d->profile_v[i] : v_max;
        }
        for (i = 0; i < MAX_SINES; i++) {
            w_dot_max += fabs(d->amplitude[i]) * (TWO_PI / d->wavelength[i]) * v_max;
        }
        if (!isfinite(w_dot_max)) {
            fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                    "the track irregularity's rate sum |amplitude_i| 2 pi / wavelength_i * speed is not finite at "
                    "the speed %.17g m/s: a smaller speed or amplitude, or a longer wavelength", v_max);
            return StatusError;
        }
    }
#undef REJECT
    return StatusOK;
}

/* Running speed at time t (as numerics.kinematics.Motion.speed_at). */
static double speed_at(const CarbodyData *d, double t)
{
    const int n = d->n_profile;
    int i;
    if (n < 2 || n > MAX_PROFILE) { /* 0, or not validated yet */
        return d->train_speed;
    }
    if (t <= d->profile_t[0]) {
        return d->profile_v[0];
    }
    for (i = 1; i < n; i++) {
        if (t <= d->profile_t[i]) {
            const double t0 = d->profile_t[i - 1], v0 = d->profile_v[i - 1];
            return v0 + (d->profile_v[i] - v0) * (t - t0) / (d->profile_t[i] - t0);
        }
    }
    return d->profile_v[n - 1];
}

/* Position at time t with a profile: x0 + the exact integral of v (Motion.position). */
static double position_at(const CarbodyData *d, double t)
{
    const int n = d->n_profile;
    double x = d->x0;
    int i;
    if (n < 2 || n > MAX_PROFILE) { /* 0, or not validated yet */
        return d->x0 + d->train_speed * t;
    }
    for (i = 1; i < n; i++) {
        const double t0 = d->profile_t[i - 1], v0 = d->profile_v[i - 1];
        const double t1 = d->profile_t[i], v1 = d->profile_v[i];
        double te, ve;
        if (t <= t0) {
            break;
        }
        te = t < t1 ? t : t1;
        ve = v0 + (v1 - v0) * (te - t0) / (t1 - t0);
        x += 0.5 * (v0 + ve) * (te - t0);
    }
    if (t > d->profile_t[n - 1]) {
        x += d->profile_v[n - 1] * (t - d->profile_t[n - 1]);
    }
    return x;
}

/* Track irregularity w and its time derivative w' = speed dw/dx at position x. */
static void track(const CarbodyData *d, double x, double speed, double *w, double *w_dot)
{
    int i;
    *w = 0.0;
    *w_dot = 0.0;
    for (i = 0; i < MAX_SINES; i++) {
        if (d->amplitude[i] != 0.0) {
            const double kx = TWO_PI / d->wavelength[i];
            const double arg = kx * x + d->phase[i];
            *w += d->amplitude[i] * sin(arg);
            *w_dot += d->amplitude[i] * kx * speed * cos(arg);
        }
    }
}

/* The initial state at time t, committed only if finite (else Error with the reason). */
static Status initialize_state(ModelInstance *comp, CarbodyData *d, double t)
{
    double w, w_dot;
    const double x = d->n_profile > 0 ? position_at(d, t) : d->x0;
    track(d, x, speed_at(d, t), &w, &w_dot);
    if (!isfinite(x) || !isfinite(w) || !isfinite(w_dot)) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "the initial state at t = %.17g s is not finite (x = %g m, z_base = %g m, v_base = %g m/s)", t, x, w,
                w_dot);
        return StatusError;
    }
    d->x = x;
    d->z = w;
    d->v = w_dot;
    d->a = 0.0;
    return StatusOK;
}

/* One Newmark sub-step of size h ending at position x_end with the speed speed_end. */
static void substep(CarbodyData *d, double h, double x_end, double speed_end)
{
    double w, w_dot;
    track(d, x_end, speed_end, &w, &w_dot);
    if (d->rigid) {
        d->a = h > 0.0 ? (w_dot - d->v) / h : 0.0;
        d->z = w;
        d->v = w_dot;
        return;
    }
    {
        const double beta = d->beta, gamma = d->gamma;
        const double a0 = 1.0 / (beta * h * h), a1 = gamma / (beta * h), a2 = 1.0 / (beta * h);
        const double a3 = 1.0 / (2.0 * beta) - 1.0, a4 = gamma / beta - 1.0, a5 = h * (gamma / (2.0 * beta) - 1.0);
        const double m = d->mass, k = d->stiffness, c = d->damping;
        const double S = a0 * m + a1 * c + k;
        const double f = k * w + c * w_dot - (d->F_base - d->static_load);
        const double rhs = f + m * (a0 * d->z + a2 * d->v + a3 * d->a) + c * (a1 * d->z + a4 * d->v + a5 * d->a);
        const double z_new = rhs / S;
        const double a_new = a0 * (z_new - d->z) - a2 * d->v - a3 * d->a;
        d->v = d->v + h * ((1.0 - gamma) * d->a + gamma * a_new);
        d->a = a_new;
        d->z = z_new;
    }
}

/* ===================================================================== model interface */

FMU_FLAT_MODEL_DATA(CarbodyData)

Status model_exit_initialization(ModelInstance *comp)
{
    CarbodyData *d = data_of(comp);
    Status status = validate_parameters(comp, d);
    if (status > StatusWarning) {
        return status;
    }
    status = initialize_state(comp, d, comp->time);
    if (status > StatusWarning) {
        return status;
    }
    fmu_log(comp, StatusOK, FMU_LOG_EVENTS, "static state: z = %.17g m, v = %.17g m/s", d->z, d->v);
    return StatusOK;
}

Status model_terminate(ModelInstance *comp)
{
    (void)comp;
    return StatusOK;
}

Status model_get_real(ModelInstance *comp, ValueReference vr, double *value)
{
    CarbodyData *d = data_of(comp);
    double w, w_dot;

    /* In initialization mode the outputs follow the parameters. */
    if (comp->mode == ModeInitialization && fmu_variables[vr].causality == CausalityOutput) {
        Status status = validate_parameters(comp, d);
        if (status > StatusWarning) {
            return status;
        }
        status = initialize_state(comp, d, comp->time);
        if (status > StatusWarning) {
            return status;
        }
    }
    switch (vr) {
    case VR_z_base: *value = d->z; break;
    case VR_v_base: *value = d->v; break;
    case VR_a_base: *value = d->a; break;
    case VR_speed:  *value = speed_at(d, comp->time); break;
    case VR_x:      *value = d->x; break;
    case VR_z_track:
        track(d, d->x, speed_at(d, comp->time), &w, &w_dot);
        *value = w;
        break;
    default:
        return fmu_get_real_field(comp, vr, real_parameter_or_input(d, vr), value);
    }
    /* The state is committed only finite; speed and z_track follow the parameters, which are
     * checked only from exitInitializationMode on (before it, e.g. a wavelength of 0 gives nan). */
    if (!isfinite(*value)) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "%s is not finite for these parameters (%g)",
                fmu_variable_name(vr), *value);
        return StatusError;
    }
    return StatusOK;
}

Status model_set_real(ModelInstance *comp, ValueReference vr, double value)
{
    return fmu_set_real_field(comp, vr, real_parameter_or_input(data_of(comp), vr), value);
}

Status model_get_integer(ModelInstance *comp, ValueReference vr, int *value)
{
    if (vr == VR_rigid) {
        *value = data_of(comp)->rigid;
        return StatusOK;
    }
    if (vr == VR_n_profile) {
        *value = data_of(comp)->n_profile;
        return StatusOK;
    }
    return fmu_no_variable(comp, "Integer", vr);
}

Status model_set_integer(ModelInstance *comp, ValueReference vr, int value)
{
    if (vr == VR_rigid) {
        data_of(comp)->rigid = value; /* checked at exitInitializationMode */
        return StatusOK;
    }
    if (vr == VR_n_profile) {
        data_of(comp)->n_profile = value; /* checked at exitInitializationMode */
        return StatusOK;
    }
    return fmu_no_variable(comp, "Integer", vr);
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

Status model_do_step(ModelInstance *comp, double dt)
{
    /* The step runs on a copy, committed only if its state is finite: a refused step leaves the
     * last good state, so no getter returns a non-finite value afterwards. */
    CarbodyData scratch = *data_of(comp);
    CarbodyData *d = &scratch;
    const double h = d->internal_step;
    const double k = floor(dt / h + 0.5);
    const double x_start = d->x;
    double n_full, h_full, h_last;
    long long i;

    if (k >= 1.0 && fabs(dt - k * h) <= SUBSTEP_TOLERANCE * h) {
        n_full = k;
        h_full = dt / k;
        h_last = 0.0;
    } else {
        n_full = floor(dt / h);
        h_full = h;
        h_last = dt - n_full * h;
    }
    /* the shared bound of internal steps per communication step (1e6, as the pantograph's and
     * the catenary's): a step of 1e4 s at 1e-5 s took minutes (the fuzzer's hang) */
    if (fmu_check_substeps(comp, VR_internal_step, h, dt) != StatusOK) return StatusDiscard;
    for (i = 0; i < (long long)n_full; i++) {
        const double elapsed = (double)(i + 1) * h_full, t_end = comp->time + elapsed;
        if (d->n_profile > 0) {
            substep(d, h_full, position_at(d, t_end), speed_at(d, t_end));
        } else {
            substep(d, h_full, x_start + d->train_speed * elapsed, d->train_speed);
        }
    }
    if (h_last > 0.0) {
        const double t_end = comp->time + dt;
        if (d->n_profile > 0) {
            substep(d, h_last, position_at(d, t_end), speed_at(d, t_end));
        } else {
            substep(d, h_last, x_start + d->train_speed * dt, d->train_speed);
        }
    }
    d->x = d->n_profile > 0 ? position_at(d, comp->time + dt) : x_start + d->train_speed * dt;
    if (!isfinite(d->z) || !isfinite(d->v) || !isfinite(d->a) || !isfinite(d->x)) {
        /* never a non-finite output with OK (inputs out of any physical range, e.g. F_base) */
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS,
                "doStep at t = %.17g s: the body's state is no longer finite (z_base = %g m, v_base = %g m/s, "
                "a_base = %g m/s2, x = %g m; F_base = %g N); the state of t = %.17g s is kept", comp->time, d->z,
                d->v, d->a, d->x, d->F_base, comp->time);
        return StatusError;
    }
    *data_of(comp) = scratch;
    return StatusOK;
}


Status model_state_restore(ModelInstance *comp, const void *buffer, Mode mode)
{
    /* importer-supplied bytes: every value checked before anything changes */
    CarbodyData candidate;
    memcpy(&candidate, buffer, sizeof candidate);
    if (!fmu_all_finite(&candidate.mass, 4) || !isfinite(candidate.train_speed)
        || !fmu_all_finite(candidate.profile_t, MAX_PROFILE) || !fmu_all_finite(candidate.profile_v, MAX_PROFILE)
        || !isfinite(candidate.x0) || !isfinite(candidate.internal_step) || !isfinite(candidate.beta)
        || !isfinite(candidate.gamma) || !fmu_all_finite(candidate.amplitude, MAX_SINES)
        || !fmu_all_finite(candidate.wavelength, MAX_SINES) || !fmu_all_finite(candidate.phase, MAX_SINES)
        || !isfinite(candidate.F_base) || !isfinite(candidate.z) || !isfinite(candidate.v) || !isfinite(candidate.a)
        || !isfinite(candidate.x) || (candidate.rigid != 0 && candidate.rigid != 1)
        || candidate.n_profile < 0 || candidate.n_profile > MAX_PROFILE) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: it holds non-finite or invalid values (corrupt state)");
        return StatusError;
    }
    if ((mode & (ModeStep | ModeStepFailed | ModeTerminated)) && validate_parameters(comp, &candidate) > StatusWarning) {
        fmu_log(comp, StatusError, FMU_LOG_BY_STATUS, "FMU state: its parameters are invalid (corrupt state)");
        return StatusError;
    }
    memcpy(comp->model, &candidate, sizeof candidate);
    return StatusOK;
}
