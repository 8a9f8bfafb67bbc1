/*
 * Catenary kernel: the C fast path of catenary_model.solver (docs/architecture.md,
 * "Catenary system resource format", "Step algorithm" and "C kernel").
 *
 * C99, no global or static mutable state: everything lives in a cat_system (the loaded,
 * immutable resource) or a cat_integrator (state, workspaces, factorisations), so any
 * number of FMU instances can share one loaded library.
 *
 * Conventions: displacements upward positive from the design state, forces upward on the
 * contact wire, SI units.  Every function returning int returns CAT_OK (0) on success.
 */
#ifndef CATENARY_KERNEL_H
#define CATENARY_KERNEL_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

enum cat_status {
    CAT_OK = 0,
    CAT_ERR_IO = 1,         /* file cannot be opened / read */
    CAT_ERR_FORMAT = 2,     /* resource file malformed (message names the line) */
    CAT_ERR_ARG = 3,        /* bad argument: parameter out of range, position off the wire, NaN input */
    CAT_ERR_NOMEM = 4,
    CAT_ERR_NOCONV = 5,     /* MK/MI not converged within max_iter solves */
    CAT_ERR_NONFINITE = 6,  /* a solution became NaN/Inf */
    CAT_ERR_SINGULAR = 7,   /* effective matrix not positive definite */
    CAT_ERR_STATE = 8,      /* state buffer does not belong to this integrator */
    CAT_ERR_UNAVAILABLE = 9 /* cat_lookahead: no look-ahead for this step (see there) */
};

enum cat_law { CAT_LAW_CONTINUOUS = 0, CAT_LAW_PAPER = 1 };
enum cat_algorithm { CAT_ALG_MK = 0, CAT_ALG_MI = 1 };

typedef struct cat_system cat_system;
typedef struct cat_integrator cat_integrator;

typedef struct {
    double kappa;      /* residual compressive stiffness fraction, [0, 1] */
    int law;           /* enum cat_law */
    int algorithm;     /* enum cat_algorithm */
    double h;          /* internal Newmark step [s], > 0 */
    double beta;       /* Newmark beta, (0, 0.5] */
    double gamma;      /* Newmark gamma, [0, 1] */
    double tol;        /* MI: max |q^i - q^(i-1)| [m], > 0 */
    int max_iter;      /* solves per (sub-)step before failing, >= 1 */
    int n_loads;       /* number of point loads F_J at x_J, >= 0 */
} cat_params;

/* Optional allocator (e.g. an FMI 2 host's allocateMemory/freeMemory).  Every object
 * remembers the allocator it was made with and frees through it.  NULL = calloc/free. */
typedef struct {
    void *(*calloc_fn)(void *ctx, size_t count, size_t size);   /* zeroed memory or NULL */
    void (*free_fn)(void *ctx, void *ptr);
    void *ctx;
} cat_allocator;

/* ---- system (resource file) ---------------------------------------------------------- */

/* Load a catenary_system.txt of version 1 or 2 (2: k >= 2 EA terms, one per tensioning
 * section of a moving window; by Woodbury, the fast paths for k <= 4).  On failure *out = NULL, err holds
 * "line L: what was wrong" (err may be NULL). */
int cat_load(const char *path, cat_system **out, char *err, size_t errlen);
/* Same, from text in memory (need not be NUL-terminated). */
int cat_parse(const char *text, size_t len, cat_system **out, char *err, size_t errlen);
int cat_parse_with(const char *text, size_t len, const cat_allocator *alloc, cat_system **out,
                   char *err, size_t errlen);
void cat_system_free(cat_system *sys);

int cat_system_n_dof(const cat_system *sys);
int cat_system_bandwidth(const cat_system *sys);
int cat_system_n_droppers(const cat_system *sys);
int cat_system_n_supports(const cat_system *sys);
/* Contact-wire extent [x_first, x_last] (loads and outputs must lie inside). */
void cat_system_wire_range(const cat_system *sys, double *x_first, double *x_last);
/* The file's `defaults` line, with n_loads = 1. */
void cat_system_defaults(const cat_system *sys, cat_params *p);
/* cat_state_size() of any integrator made from this system. */
size_t cat_system_state_size(const cat_system *sys);

/* ---- integrator ---------------------------------------------------------------------- */

/* Allocates every workspace and factorises S_lin(h).  sys must outlive the integrator.
 * State starts at rest (q = v = a = 0, t = 0). */
int cat_integrator_new(const cat_system *sys, const cat_params *p, cat_integrator **out,
                       char *err, size_t errlen);
int cat_integrator_new_with(const cat_system *sys, const cat_params *p, const cat_allocator *alloc,
                            cat_integrator **out, char *err, size_t errlen);
void cat_integrator_free(cat_integrator *integ);

/* Message of the last failed call on this integrator ("" if none). */
const char *cat_error(const cat_integrator *integ);

/* q = v = a = 0, t = t0, counters and slack set cleared. */
void cat_reset(cat_integrator *integ, double t0);

/* Static equilibrium under loads F[J] at x[J] (J < n_loads): the MK iteration with
 * a0 = a1 = 0; then v = a = 0.  Time is not changed.  On failure the state is unchanged. */
int cat_static(cat_integrator *integ, const double *F, const double *x);

/* Advance by dt with the loads held constant: floor(dt/h + 1e-9) sub-steps of h, plus one
 * shorter sub-step of the rest if rest > 1e-9 h (that one needs its own factorisations,
 * cached by their Newmark coefficients; refused with CAT_ERR_ARG when the resource has a
 * moving-load kernel, which is sampled at h).  On failure the state is exactly as before the
 * call (retry / roll back is safe). */
int cat_step(cat_integrator *integ, double dt, const double *F, const double *x);

/* Contact-wire displacement and velocity at x: linear interpolation of q and v on the
 * element holding x, plus, for z, F * a b / (T (a + b)), the string element's own
 * deflection under a point load F applied at x (a, b: distances to its nodes,
 * T = contact_tension; pass F = 0 where no load acts).  x outside [x_first, x_last] or
 * NaN: CAT_ERR_ARG. */
int cat_wire_displacement(cat_integrator *integ, double x, double F, double *z, double *v);
/* The same under load J (0 <= J < n_loads) with force F in the last step, plus, if the resource
 * has a moving-load kernel (`contact_kernel`), its local deflection g_J0 F + sum_{k>=1} g_Jk F_J,n-k
 * over the load's force history (contact_kernel.c).  Without a kernel: cat_wire_displacement. */
int cat_load_displacement(cat_integrator *integ, int J, double x, double F, double *z, double *v);

int cat_n_supports(const cat_integrator *integ);
/* out[i] = displacement of the contact-wire DOF at interior support i (0 if fixed). */
void cat_support_uplifts(const cat_integrator *integ, double *out);
/* Droppers slack in the last converged (static or dynamic) step. */
int cat_n_slack(const cat_integrator *integ);
/* Solves in the last cat_step (max over its sub-steps) or cat_static. */
int cat_last_iterations(const cat_integrator *integ);
/* Solves summed over all successful cat_step/cat_static calls since creation/reset. */
long long cat_total_iterations(const cat_integrator *integ);
long long cat_total_substeps(const cat_integrator *integ);
/* Diagnostics (not part of the state): factorisations computed (cache misses); whether
 * the dropper-space path is available for the regular step; regular steps that fell back
 * from it to the factorising path (slack set > 64 droppers or ill-conditioned). */
long long cat_n_factorisations(const cat_integrator *integ);
int cat_fast_path(const cat_integrator *integ);
long long cat_n_fallbacks(const cat_integrator *integ);
/* Testing: 0 forces the factorising path (cached corrected factorisations, a solve per
 * iteration) for every step; 1 restores the dropper-space path if it was set up.  Both
 * paths give the same iterates to rounding. */
void cat_use_fast_path(cat_integrator *integ, int on);

/* State (q, v, a, t, slack set, counters) as a flat byte buffer.  Restoring it into an
 * integrator made from the same system and parameters continues bit-identically.  Restore
 * checks the whole buffer first (size, header, and payload: every value finite, counters
 * and slack set consistent) and refuses anything else with CAT_ERR_STATE and a message,
 * leaving the state unchanged. */
size_t cat_state_size(const cat_integrator *integ);
int cat_state_save(const cat_integrator *integ, void *buf, size_t len);
int cat_state_restore(cat_integrator *integ, const void *buf, size_t len);

/* The motion (natural order, n_dof each; any may be NULL): q, v, a of the state. */
void cat_get_motion(const cat_integrator *integ, double *q, double *v, double *a);
/* The state becomes q, v, a at time t as after a regular step of h (the history vectors
 * recomputed from them with the integrator's coefficients), slack set empty, look-ahead
 * discarded: how the moving window (window.c) moves a state into another window.
 * Non-finite values: CAT_ERR_ARG, state unchanged. */
int cat_set_motion(cat_integrator *integ, const double *q, const double *v, const double *a, double t);

/* ---- look-ahead of the coming step and its contact compliance (compliance.c) ----------- */

/* The regular step of h from the current state with loads F at x, computed but not taken:
 * per load J the wire displacement z[J] and velocity v[J] at x[J] that the step would give
 * (as cat_wire_displacement after it, local deflection included), and, if dz_dF / dv_dF are
 * non-NULL, their derivatives dz_dF[J n + K] = dz_J/dF_K, dv_dF[J n + K] = dv_J/dF_K
 * (n = n_loads) under the slack set the step converged to.  z is affine in F while that
 * set does not change.  The step is kept: calling again with other F and the same x
 * corrects it in O(response window) and re-runs the dropper iteration from its first
 * iterate (so a slack set that changes with F is found, as by a fresh step); calling again
 * with the same F and x costs nothing; cat_step_lookahead takes it.  The state does not
 * change.  CAT_ERR_UNAVAILABLE: the step would take the factorising path (dropper-space
 * path not set up or disabled, more than 4 EA terms, slack set > 64 droppers,
 * ill-conditioned): use states
 * and cat_step instead.  Other errors: as cat_step (the state is unchanged).
 * The first call for a contact-wire node solves once for its response (kept). */
int cat_lookahead(cat_integrator *integ, const double *F, const double *x, double *z, double *v,
                  double *dz_dF, double *dv_dF);
/* cat_step; when dt is one regular step of h and the look-ahead is for this state and x,
 * the look-ahead (corrected to F if F changed) is taken instead of a new step.  Same result
 * to rounding.  Discards the look-ahead. */
int cat_step_lookahead(cat_integrator *integ, double dt, const double *F, const double *x);
/* Forget the look-ahead.  Needed after any other call that changes the state
 * (cat_step, cat_static, cat_reset, cat_state_restore): the look-ahead also checks the
 * time, the counters and samples of the state, but only this is certain. */
void cat_lookahead_discard(cat_integrator *integ);
/* Counters: look-ahead steps computed, corrections to another F, slack sets that changed
 * in a correction, look-aheads taken by cat_step_lookahead. */
void cat_lookahead_counts(const cat_integrator *integ, long long out[4]);

/* ---- small dense systems (dropper_space.c) ---------------------------------------------- */

/* Solve A x = rhs for the r x r row-major A in place (partial pivoting; A and rhs are
 * overwritten, x returned in rhs, piv r ints of scratch).  Returns 0, or 1 if a pivot is below
 * 1e-10 of the largest |A_ij| (nothing solved).  The MK dropper system, and the contact of a
 * step with contact_solve (model.c). */
int cat_dense_solve(double *A, double *rhs, int *piv, int r);

#ifdef __cplusplus
}
#endif

#endif /* CATENARY_KERNEL_H */
