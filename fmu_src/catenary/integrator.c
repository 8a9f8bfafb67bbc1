/*
 * The catenary integrator: creation, teardown, reset, the outputs and the diagnostics.
 * The algorithm itself is in step.c (see internal.h for the map of the files).
 *
 * Performance notes (this is the product's fast path; see also banded.h):
 *  - Every buffer is allocated in cat_integrator_new; cat_step/cat_static allocate nothing.
 *  - Every vector is kept in the pair layout of the twisted solver (banded.h); only the few
 *    natural-index users (loads, droppers, supports, outputs, state buffer) translate.
 *  - The state is q plus two histories (u, w) instead of (q, v, a) (history.c): half the
 *    arithmetic per step.
 *  - A regular step is two sweeps (regular_sweep.c), and the dropper iteration costs
 *    O(droppers) per iteration in dropper space (dropper_space.c), so a step is one banded
 *    solve whatever the slack set.
 *  - The factorising path (shorter sub-steps, static solves, fallbacks) uses a small cache
 *    of factorisations (factor_cache.c) that never changes results.
 */
#include "internal.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

int cat_seterr(cat_integrator *I, int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(I->err, sizeof I->err, fmt, ap);
    va_end(ap);
    return code;
}

newmark_coef cat_newmark_coef(double h, double beta, double gamma)
{
    /* same expressions as numerics.newmark.coefficients */
    newmark_coef c;
    c.h = h;
    c.gamma = gamma;
    c.a0 = 1.0 / (beta * h * h);
    c.a1 = gamma / (beta * h);
    c.a2 = 1.0 / (beta * h);
    c.a3 = 1.0 / (2.0 * beta) - 1.0;
    c.a4 = gamma / beta - 1.0;
    c.a5 = h * (gamma / (2.0 * beta) - 1.0);
    return c;
}

double *cat_vec_new(const cat_integrator *I)
{
    double *p = cat_mem_calloc(&I->alloc, (size_t)I->n_dof + (size_t)I->pad, sizeof *p);
    return p ? p + I->pad : NULL;
}

void cat_vec_free(const cat_integrator *I, double *p)
{
    if (p) cat_mem_free(&I->alloc, p - I->pad);
}

/* Element and weights of the contact wire at x, exactly as CatenarySystem.wire_interpolation:
 * e = min(#{x_i <= x} - 1, m - 2), t = (x - x_e)/(x_{e+1} - x_e), weights (1 - t, t). */
int cat_locate(const cat_system *S, double x, int *e, double *t)
{
    const double *xs = S->wire_x;
    int lo = 0, hi = S->n_wire_nodes;                  /* count of xs <= x in [lo, hi] */
    if (!(x >= xs[0] && x <= xs[S->n_wire_nodes - 1])) return 0;
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (xs[mid] <= x) lo = mid + 1; else hi = mid;
    }
    *e = lo - 1 < S->n_wire_nodes - 2 ? lo - 1 : S->n_wire_nodes - 2;
    *t = (x - xs[*e]) / (xs[*e + 1] - xs[*e]);
    return 1;
}

void cat_integrator_free(cat_integrator *I)
{
    const cat_allocator *a;
    int i, k;
    if (!I) return;
    a = &I->alloc;
    cat_mem_free(a, I->pos); cat_mem_free(a, I->messenger_pos); cat_mem_free(a, I->contact_pos);
    cat_mem_free(a, I->hp.m_diag); cat_mem_free(a, I->hp.c_diag);
    for (k = 0; k < CAT_MAX_SWEPT; k++) {
        cat_mem_free(a, I->hp.m_plus[k]); cat_mem_free(a, I->hp.m_minus[k]);
        cat_mem_free(a, I->hp.c_plus[k]); cat_mem_free(a, I->hp.c_minus[k]);
    }
    cat_mem_free(a, I->hp.extra); cat_mem_free(a, I->hp.boundary_row); cat_mem_free(a, I->sweep.boundary_rhs);
    cat_mem_free(a, I->sweep.fwd); cat_mem_free(a, I->sweep.back);
    cat_mem_free(a, I->slack_threshold); cat_mem_free(a, I->lost_stiffness); cat_mem_free(a, I->cache.assembly); cat_mem_free(a, I->ea_g);
    cat_mem_free(a, I->multi_g); cat_mem_free(a, I->multi_gx);
    cat_vec_free(I, I->q); cat_vec_free(I, I->q_next);
    cat_vec_free(I, I->u_prev); cat_vec_free(I, I->u_cur); cat_vec_free(I, I->u_next); cat_vec_free(I, I->u_short);
    cat_vec_free(I, I->w_prev); cat_vec_free(I, I->w_cur); cat_vec_free(I, I->w_next); cat_vec_free(I, I->w_short);
    cat_vec_free(I, I->saved.q); cat_vec_free(I, I->saved.u_prev); cat_vec_free(I, I->saved.w_prev); cat_vec_free(I, I->saved.u_cur); cat_vec_free(I, I->saved.w_cur);
    cat_vec_free(I, I->sweep.extra_rhs); cat_vec_free(I, I->rhs); cat_vec_free(I, I->scratch_a); cat_vec_free(I, I->scratch_b);
    cat_mem_free(a, I->scratch_natural);
    cat_mem_free(a, I->slack); cat_mem_free(a, I->saved.slack); cat_mem_free(a, I->slack_cur); cat_mem_free(a, I->slack_new);
    cat_mem_free(a, I->load_pos); cat_mem_free(a, I->load_weight); cat_mem_free(a, I->patches);
    cat_kernel_free(I);
    for (i = 0; i < CAT_FACTOR_SLOTS; i++) {
        cat_mem_free(a, I->cache.slot[i].slack);
        cat_vec_free(I, I->cache.slot[i].ea_y);
        cat_mem_free(a, I->cache.slot[i].multi_y); cat_mem_free(a, I->cache.slot[i].multi_w);
        cat_tw_free(&I->cache.slot[i].fac);
    }
    cat_ds_free(I);
    cat_lookahead_free(I);
    {
        const cat_allocator keep = I->alloc;
        cat_mem_free(&keep, I);
    }
}

static int check_params(const cat_params *p, char *err, size_t errlen)
{
    if (!(p->kappa >= 0.0 && p->kappa <= 1.0)) { cat_fmt_err(err, errlen, "kappa = %g not in [0, 1]", p->kappa); return 0; }
    if (p->law != CAT_LAW_CONTINUOUS && p->law != CAT_LAW_PAPER) { cat_fmt_err(err, errlen, "unknown dropper law %d", p->law); return 0; }
    if (p->algorithm != CAT_ALG_MK && p->algorithm != CAT_ALG_MI) { cat_fmt_err(err, errlen, "unknown algorithm %d", p->algorithm); return 0; }
    if (!(p->h > 0.0) || !isfinite(p->h)) { cat_fmt_err(err, errlen, "h = %g must be > 0", p->h); return 0; }
    if (!(p->beta > 0.0 && p->beta <= 0.5)) { cat_fmt_err(err, errlen, "beta = %g not in (0, 0.5]", p->beta); return 0; }
    if (!(p->gamma >= 0.0 && p->gamma <= 1.0)) { cat_fmt_err(err, errlen, "gamma = %g not in [0, 1]", p->gamma); return 0; }
    if (!(p->tol > 0.0) || !isfinite(p->tol)) { cat_fmt_err(err, errlen, "tol = %g must be > 0", p->tol); return 0; }
    if (p->max_iter < 1) { cat_fmt_err(err, errlen, "max_iter = %d must be >= 1", p->max_iter); return 0; }
    if (p->n_loads < 0 || p->n_loads > 1000000) { cat_fmt_err(err, errlen, "n_loads = %d out of range", p->n_loads); return 0; }
    return 1;
}


int cat_integrator_new(const cat_system *S, const cat_params *p, cat_integrator **out, char *err, size_t errlen)
{
    return cat_integrator_new_with(S, p, NULL, out, err, errlen);
}

int cat_integrator_new_with(const cat_system *S, const cat_params *p, const cat_allocator *alloc,
                            cat_integrator **out, char *err, size_t errlen)
{
    cat_integrator *I;
    int n, b, nd, i, rc;
    if (out) *out = NULL;
    if (err && errlen) err[0] = '\0';
    if (!S || !p || !out) { cat_fmt_err(err, errlen, "null argument"); return CAT_ERR_ARG; }
    if (!check_params(p, err, errlen)) return CAT_ERR_ARG;
    I = cat_mem_calloc(alloc, 1, sizeof *I);
    if (!I) { cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
    if (alloc) I->alloc = *alloc;
    I->sys = S;
    I->par = *p;
    n = I->n_dof = S->n_dof;
    b = I->bandwidth = S->bandwidth;
    nd = I->n_droppers = S->n_droppers;
    cat_tw_split(n, b, &I->n_pairs, &I->n_middle);
    I->step_coef = cat_newmark_coef(p->h, p->beta, p->gamma);
    I->one_minus_kappa = 1.0 - p->kappa;
    I->continuous_law = p->law == CAT_LAW_CONTINUOUS;
    I->has_ea = S->ea_coefficient != 0.0;

#define ALLOC(ptr, cnt) do { (ptr) = cat_mem_calloc(&I->alloc, (size_t)(cnt), sizeof *(ptr)); if (!(ptr)) goto nomem; } while (0)
#define ALLOCV(ptr) do { (ptr) = cat_vec_new(I); if (!(ptr)) goto nomem; } while (0)
    ALLOC(I->pos, n);
    for (i = 0; i < n; i++) I->pos[i] = cat_tw_pos(n, I->n_pairs, i);
    ALLOC(I->messenger_pos, nd); ALLOC(I->contact_pos, nd);
    for (i = 0; i < nd; i++) { I->messenger_pos[i] = I->pos[S->dropper_dof_m[i]]; I->contact_pos[i] = I->pos[S->dropper_dof_c[i]]; }
    if (cat_product_setup(I)) goto nomem;
    I->pad = 2 * I->hp.max_swept_diag;
    ALLOC(I->slack_threshold, nd); ALLOC(I->lost_stiffness, nd);
    for (i = 0; i < nd; i++) {
        I->slack_threshold[i] = -S->dropper_R0[i] / S->dropper_k[i];
        I->lost_stiffness[i] = I->one_minus_kappa * S->dropper_k[i];
    }
    ALLOC(I->cache.assembly, (size_t)(b + 1) * (size_t)n);
    ALLOC(I->ea_g, n);
    for (i = 0; i < n; i++) I->ea_g[I->pos[i]] = S->ea_vector[i];
    I->n_multi = S->n_ea_multi;
    if (I->n_multi) {
        int k;
        ALLOC(I->multi_g, (size_t)I->n_multi * (size_t)n);
        ALLOC(I->multi_gx, 2 * (size_t)I->n_multi);
        for (k = 0; k < I->n_multi; k++)
            for (i = 0; i < n; i++) I->multi_g[(size_t)k * n + I->pos[i]] = S->ea_multi_g[(size_t)k * n + i];
    }
    ALLOCV(I->q); ALLOCV(I->q_next);
    ALLOCV(I->u_prev); ALLOCV(I->u_cur); ALLOCV(I->u_next); ALLOCV(I->u_short);
    ALLOCV(I->w_prev); ALLOCV(I->w_cur); ALLOCV(I->w_next); ALLOCV(I->w_short);
    ALLOCV(I->saved.q); ALLOCV(I->saved.u_prev); ALLOCV(I->saved.w_prev); ALLOCV(I->saved.u_cur); ALLOCV(I->saved.w_cur);
    ALLOCV(I->sweep.extra_rhs); ALLOCV(I->rhs); ALLOCV(I->scratch_a); ALLOCV(I->scratch_b);
    ALLOC(I->scratch_natural, n);
    ALLOC(I->slack, nd); ALLOC(I->saved.slack, nd); ALLOC(I->slack_cur, nd); ALLOC(I->slack_new, nd);
    ALLOC(I->load_pos, 2 * (size_t)p->n_loads); ALLOC(I->load_weight, 2 * (size_t)p->n_loads);
    ALLOC(I->patches, 2 * (size_t)p->n_loads + 2 * (size_t)nd + 4);
    for (i = 0; i < CAT_FACTOR_SLOTS; i++) {
        ALLOC(I->cache.slot[i].slack, nd);
        ALLOCV(I->cache.slot[i].ea_y);
        if (I->n_multi) {
            ALLOC(I->cache.slot[i].multi_y, (size_t)I->n_multi * (size_t)n);
            ALLOC(I->cache.slot[i].multi_w, (size_t)I->n_multi * (size_t)I->n_multi);
        }
        if (cat_tw_alloc(&I->cache.slot[i].fac, n, b, &I->alloc)) goto nomem;
    }
#undef ALLOC
#undef ALLOCV
    rc = cat_factor_build(I, &I->cache.slot[0], I->step_coef.a0, I->step_coef.a1, NULL, 0);
    if (rc) {
        cat_fmt_err(err, errlen, "S_lin(h): %s", I->err);
        cat_integrator_free(I);
        return rc;
    }
    I->cache.slot[0].lru_stamp = ~0ull;
    if (cat_sweep_records(I)) goto nomem;
    if (cat_ds_setup(I)) goto nomem;
    if ((rc = cat_kernel_setup(I, err, errlen)) != CAT_OK) {
        cat_integrator_free(I);
        return rc;
    }
    cat_reset(I, 0.0);
    *out = I;
    return CAT_OK;
nomem:
    cat_integrator_free(I);
    cat_fmt_err(err, errlen, "out of memory (n_dof = %d, bandwidth = %d)", n, b);
    return CAT_ERR_NOMEM;
}

const char *cat_error(const cat_integrator *I) { return I->err; }

void cat_reset(cat_integrator *I, double t0)
{
    const size_t nb = (size_t)I->n_dof * sizeof(double);
    memset(I->q, 0, nb);
    memset(I->u_prev, 0, nb); memset(I->w_prev, 0, nb);
    memset(I->u_cur, 0, nb); memset(I->w_cur, 0, nb);
    I->q_static = 1;
    I->t = t0;
    I->n_slack = 0;
    I->last_iterations = 0;
    I->total_iterations = I->total_substeps = 0;
    cat_kernel_reset(I);
    I->err[0] = '\0';
}

double cat_wire_height(const cat_system *S, int e, double t)
{
    return S->wire_height ? (1.0 - t) * S->wire_height[e] + t * S->wire_height[e + 1] : 0.0;
}

int cat_wire_displacement(cat_integrator *I, double x, double F, double *z, double *v)
{
    const cat_system *S = I->sys;
    int e, k;
    double t, zz = 0.0, vv = 0.0;
    if (!cat_locate(S, x, &e, &t))
        return cat_seterr(I, CAT_ERR_ARG, "position %.17g m is outside the contact wire [%.17g, %.17g] m",
                      x, S->wire_x[0], S->wire_x[S->n_wire_nodes - 1]);
    for (k = 0; k < 2; k++) {
        const int d = S->wire_dof[e + k];
        const double wgt = k ? t : 1.0 - t;
        int j;
        if (d < 0) continue;
        j = I->pos[d];
        zz += wgt * I->q[j];
        if (!I->q_static) vv += wgt * (I->q_coef.a1 * I->q[j] - I->w_prev[j]);
    }
    if (S->contact_tension > 0.0) {
        /* as CatenarySystem.local_compliance: a b / (T (a + b)) */
        const double a = x - S->wire_x[e], bb = S->wire_x[e + 1] - x;
        zz += a * bb / (S->contact_tension * (a + bb)) * F;
    }
    if (z) *z = zz;
    if (v) *v = vv;
    return CAT_OK;
}

int cat_n_supports(const cat_integrator *I) { return I->sys->n_supports; }

void cat_support_uplifts(const cat_integrator *I, double *out)
{
    const cat_system *S = I->sys;
    int i;
    for (i = 0; i < S->n_supports; i++) out[i] = S->support_dof_c[i] >= 0 ? I->q[I->pos[S->support_dof_c[i]]] : 0.0;
}

int cat_n_slack(const cat_integrator *I) { return I->n_slack; }

int cat_last_iterations(const cat_integrator *I) { return I->last_iterations; }
long long cat_total_iterations(const cat_integrator *I) { return I->total_iterations; }
long long cat_total_substeps(const cat_integrator *I) { return I->total_substeps; }
long long cat_n_factorisations(const cat_integrator *I) { return I->n_factorisations; }
long long cat_n_fallbacks(const cat_integrator *I) { return I->n_fallbacks; }
int cat_fast_path(const cat_integrator *I) { return I->ds.ready && !I->ds.disabled; }
void cat_use_fast_path(cat_integrator *I, int on) { I->ds.disabled = !on; }

void cat_get_motion(const cat_integrator *I, double *q, double *v, double *a)
{
    const int n = I->n_dof;
    double *vs = I->scratch_a, *as = I->scratch_b;
    int i;
    cat_velocity_acceleration(I, vs, as);
    for (i = 0; i < n; i++) {
        const int p = I->pos[i];
        if (q) q[i] = I->q[p];
        if (v) v[i] = vs[p];
        if (a) a[i] = as[p];
    }
}

int cat_set_motion(cat_integrator *I, const double *q, const double *v, const double *a, double t)
{
    const int n = I->n_dof;
    const newmark_coef c = I->step_coef;
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(q[i]) || !isfinite(v[i]) || !isfinite(a[i]))
            return cat_seterr(I, CAT_ERR_ARG, "motion to set: DOF %d is not finite", i);
    for (i = 0; i < n; i++) {
        const int p = I->pos[i];
        I->q[p] = q[i];
        I->u_prev[p] = c.a0 * q[i] - a[i];
        I->w_prev[p] = c.a1 * q[i] - v[i];
        I->u_cur[p] = c.a0 * q[i] + c.a2 * v[i] + c.a3 * a[i];
        I->w_cur[p] = c.a1 * q[i] + c.a4 * v[i] + c.a5 * a[i];
    }
    I->q_static = 0;
    I->q_coef = c;
    I->t = t;
    I->n_slack = 0;
    I->err[0] = '\0';
    cat_lookahead_discard(I);
    return CAT_OK;
}
