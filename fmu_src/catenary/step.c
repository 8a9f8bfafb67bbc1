/*
 * cat_step and cat_static: the Newmark sub-steps with bilinear droppers, MK or MI
 * iteration (docs/architecture.md, "Step algorithm", and catenary_model/solver.py).
 *
 * A cat_step call is floor(dt/h) regular sub-steps plus, if needed, one shorter sub-step
 * of the rest.  A regular sub-step normally runs in two fused sweeps (regular_sweep.c)
 * followed by the MK/MI iteration in dropper space (dropper_space.c), O(droppers) per
 * iteration.  Everything else takes the factorising path here: an explicit right-hand
 * side (history.c), the iteration with factorisations from the cache (factor_cache.c),
 * then the history update.  A sub-step writes only the "next"/"short" vectors and
 * workspaces; its commit swaps them in, and a cat_step call of several sub-steps keeps a
 * copy of the state to roll back to, so a failed call leaves the state exactly as before.
 *
 * Nothing here allocates: every buffer comes from cat_integrator_new.
 */
#include "internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static void vec_copy(const cat_integrator *I, double *dst, const double *src)
{
    memcpy(dst, src, (size_t)I->n_dof * sizeof *dst);
}

/* ---- patches: exact, undoable additions to a right-hand side ------------------------- */

static void rhs_patch_add(cat_integrator *I, double *r, int pos, double v)
{
    I->patches[I->n_patches].pos = pos;
    I->patches[I->n_patches].old = r[pos];
    I->n_patches++;
    r[pos] += v;
}

static void rhs_patch_revert(cat_integrator *I, double *r, int mark)
{
    while (I->n_patches > mark) {
        I->n_patches--;
        r[I->patches[I->n_patches].pos] = I->patches[I->n_patches].old;
    }
}

/* ---- droppers ---------------------------------------------------------------------- */

/* S(q) = { j : q[m] - q[c] < delta_s } (strict) for q = x - sigma y, as a sorted list. */
static int cat_slack_set(const cat_integrator *I, const double *x, double sig, const double *y, int *out)
{
    const int *dm = I->messenger_pos, *dc = I->contact_pos;
    const double *ds = I->slack_threshold;
    int j, k = 0;
    if (sig != 0.0) {
        for (j = 0; j < I->n_droppers; j++)
            if ((x[dm[j]] - sig * y[dm[j]]) - (x[dc[j]] - sig * y[dc[j]]) < ds[j]) out[k++] = j;
    } else {
        for (j = 0; j < I->n_droppers; j++)
            if (x[dm[j]] - x[dc[j]] < ds[j]) out[k++] = j;
    }
    return k;
}

/* ---- the factorising iterations ----------------------------------------------------- */

/* MK: S_1 = {}; solve with the matrix corrected for S_i; S_{i+1} = S(q); stop when equal.
 * R holds the loads.  Result q = *x - *sig * (*y); slack set in slack_cur. */
static int iterate_mk(cat_integrator *I, const newmark_coef *c, factor_slot *lin, double *R,
                      double **xo, double *sig, const double **yo, int *iters, int *ns)
{
    const int mark = I->n_patches;
    double *x = I->scratch_a;
    int ncur = 0, it, rc = CAT_OK, k;
    for (it = 1; it <= I->par.max_iter; it++) {
        factor_slot *fs = lin;
        int nnew, *tmp;
        double sg;
        if (ncur && I->one_minus_kappa != 0.0) {
            fs = cat_factor_get(I, c->a0, c->a1, I->slack_cur, ncur, &rc);
            if (!fs) return rc;
            if (I->continuous_law)
                for (k = 0; k < ncur; k++) {
                    const int j = I->slack_cur[k];
                    const double v = I->lost_stiffness[j] * I->slack_threshold[j];
                    rhs_patch_add(I, R, I->messenger_pos[j], -v);
                    rhs_patch_add(I, R, I->contact_pos[j], v);
                }
        }
        sg = cat_factor_solve(I, fs, R, x);
        rhs_patch_revert(I, R, mark);
        nnew = cat_slack_set(I, x, sg, fs->ea_y, I->slack_new);
        if (same_slack_set(I->slack_new, nnew, I->slack_cur, ncur)) {
            *iters = it; *ns = ncur; *xo = x; *sig = sg; *yo = fs->ea_y;
            return CAT_OK;
        }
        tmp = I->slack_cur; I->slack_cur = I->slack_new; I->slack_new = tmp;
        ncur = nnew;
    }
    return cat_seterr(I, CAT_ERR_NOCONV, "MK: slack set not settled after %d iterations (%d slack droppers)",
                  I->par.max_iter, ncur);
}

/* MI: q^1 = S_lin^-1 rhs; q^{i+1} = S_lin^-1 (rhs + f_nl(q^i)).  Converged at i = 1 if
 * S(q^1) is empty, else at the first i >= 2 with max|q^i - q^(i-1)| <= tol.  The iterates
 * are formed explicitly (scratch_a, scratch_b alternate); the result is returned with sig = 0. */
static int iterate_mi(cat_integrator *I, factor_slot *lin, double *R, double **xo, double *sig,
                      const double **yo, int *iters, int *ns)
{
    const int n = I->n_dof, mark = I->n_patches;
    const double *y = lin->ea_y;
    double *x = I->scratch_a, *prev = I->scratch_b, *tmp, sg, diff = 0.0;
    int it, i, k, nset;
    sg = cat_factor_solve(I, lin, R, x);
    nset = cat_slack_set(I, x, sg, y, I->slack_cur);
    if (nset == 0) {
        *iters = 1; *ns = 0; *xo = x; *sig = sg; *yo = y;
        return CAT_OK;
    }
    if (sg != 0.0) for (i = 0; i < n; i++) x[i] -= sg * y[i];
    for (it = 2; it <= I->par.max_iter; it++) {
        tmp = prev; prev = x; x = tmp;
        for (k = 0; k < nset; k++) {
            const int j = I->slack_cur[k], m = I->messenger_pos[j], c = I->contact_pos[j];
            const double delta = prev[m] - prev[c];
            const double amp = I->lost_stiffness[j] * (I->continuous_law ? delta - I->slack_threshold[j] : delta);
            rhs_patch_add(I, R, m, amp);
            rhs_patch_add(I, R, c, -amp);
        }
        sg = cat_factor_solve(I, lin, R, x);
        rhs_patch_revert(I, R, mark);
        diff = 0.0;
        for (i = 0; i < n; i++) {
            double d;
            x[i] -= sg * y[i];
            d = fabs(x[i] - prev[i]);
            diff = d > diff ? d : diff;
            if (d != d) diff = d;             /* keep a NaN visible */
        }
        nset = cat_slack_set(I, x, 0.0, y, I->slack_cur);
        if (diff != diff) break;
        if (diff <= I->par.tol) {
            *iters = it; *ns = nset; *xo = x; *sig = 0.0; *yo = NULL;
            return CAT_OK;
        }
    }
    if (diff != diff) return cat_seterr(I, CAT_ERR_NONFINITE, "MI: iteration produced NaN");
    return cat_seterr(I, CAT_ERR_NOCONV, "MI: not converged to %g m after %d iterations (last change %.3g m, "
                  "%d slack droppers)", I->par.tol, I->par.max_iter, diff, nset);
}

/* ---- loads ------------------------------------------------------------------------- */

static int set_loads(cat_integrator *I, const double *F, const double *x)
{
    const cat_system *S = I->sys;
    int J, e, k;
    double t;
    if (I->par.n_loads > 0 && (!F || !x)) return cat_seterr(I, CAT_ERR_ARG, "null load arrays");
    for (J = 0; J < I->par.n_loads; J++) {
        if (!isfinite(F[J])) return cat_seterr(I, CAT_ERR_ARG, "load %d: force is not finite", J);
        if (!cat_locate(S, x[J], &e, &t))
            return cat_seterr(I, CAT_ERR_ARG, "load %d: position %.17g m is outside the contact wire [%.17g, %.17g] m",
                          J, x[J], S->wire_x[0], S->wire_x[S->n_wire_nodes - 1]);
        for (k = 0; k < 2; k++) {
            const int d = S->wire_dof[e + k];
            I->load_pos[2 * J + k] = d >= 0 ? I->pos[d] : -1;
        }
        I->load_weight[2 * J] = 1.0 - t;
        I->load_weight[2 * J + 1] = t;
    }
    return CAT_OK;
}

static void loads_into_rhs(cat_integrator *I, const double *F, double *R)
{
    int J, k;
    for (J = 0; J < I->par.n_loads; J++)
        for (k = 0; k < 2; k++) {
            const int d = I->load_pos[2 * J + k];
            if (d >= 0) rhs_patch_add(I, R, d, F[J] * I->load_weight[2 * J + k]);
        }
}

static void loads_into_sweep(cat_integrator *I, const double *F)
{
    int J, k;
    for (J = 0; J < I->par.n_loads; J++)
        for (k = 0; k < 2; k++) {
            const int d = I->load_pos[2 * J + k];
            if (d >= 0) I->sweep.extra_rhs[d] += F[J] * I->load_weight[2 * J + k];
        }
}

/* ---- one sub-step ------------------------------------------------------------------- */

/* The history buffers after a sub-step: the history it used becomes "prev" (v and a of the
 * new q), the one it built becomes "cur"; the freed buffers are reused. */
static void rotate_history(double **prev, double **cur, double **next, double **shrt, int irregular)
{
    double *old_prev = *prev, *old_cur = *cur;
    if (!irregular) { *prev = old_cur; *cur = *next; *next = old_prev; }
    else { *prev = *shrt; *cur = *next; *shrt = old_prev; *next = old_cur; }
}

static void commit_substep(cat_integrator *I, const newmark_coef *c, int irregular, int ns, const double *F)
{
    cat_kernel_push(I, F);
    double *tmp = I->q;
    I->q = I->q_next; I->q_next = tmp;
    rotate_history(&I->u_prev, &I->u_cur, &I->u_next, &I->u_short, irregular);
    rotate_history(&I->w_prev, &I->w_cur, &I->w_next, &I->w_short, irregular);
    I->q_static = 0;
    I->q_coef = *c;
    I->t += c->h;
    I->n_slack = ns;
    if (ns) memcpy(I->slack, I->slack_cur, (size_t)ns * sizeof *I->slack);
}

/* The factorising path for one sub-step: explicit right-hand side, iteration, history. */
static int substep_factorising(cat_integrator *I, const newmark_coef *c, factor_slot *lin, int irregular,
                               const double *F, int *it, int *ns)
{
    const double *u_used = irregular ? I->u_short : I->u_cur, *w_used = irregular ? I->w_short : I->w_cur, *y;
    double *R = I->rhs, *x, sg;
    int rc;
    cat_history_product(I, u_used, w_used, R);
    loads_into_rhs(I, F, R);
    I->n_patches = 0;                           /* rhs is scratch: keep the loads in it */
    if (I->par.algorithm == CAT_ALG_MK) rc = iterate_mk(I, c, lin, R, &x, &sg, &y, it, ns);
    else rc = iterate_mi(I, lin, R, &x, &sg, &y, it, ns);
    if (rc) return rc;
    if (cat_next_history(I, x, sg, y, c, u_used, w_used))
        return cat_seterr(I, CAT_ERR_NONFINITE, "step produced non-finite displacements");
    return CAT_OK;
}

/* One Newmark sub-step with coefficients c: regular (S_lin(h), the prepared history) or
 * irregular (a shorter sub-step: history formed from v and a).  On failure the state is
 * untouched (only the next and short vectors and workspaces are written). */
static int substep(cat_integrator *I, const newmark_coef *c, factor_slot *lin, int irregular,
                   const double *F, int *iters)
{
    int rc = CAT_FALLBACK, ns = 0, it = 0;
    if (irregular) {
        /* u, w for coefficients c from v, a of the state */
        const int n = I->n_dof;
        int i;
        cat_velocity_acceleration(I, I->scratch_a, I->scratch_b);
        for (i = 0; i < n; i++) {
            I->u_short[i] = c->a0 * I->q[i] + c->a2 * I->scratch_a[i] + c->a3 * I->scratch_b[i];
            I->w_short[i] = c->a1 * I->q[i] + c->a4 * I->scratch_a[i] + c->a5 * I->scratch_b[i];
        }
    } else if ((I->ds.ready || I->one_minus_kappa == 0.0) && !I->ds.disabled && I->n_multi <= CAT_MAX_EA_TERMS) {
        loads_into_sweep(I, F);
        rc = cat_regular_sweeps(I);            /* q1 and its history in q_next, u_next, w_next */
        if (rc == CAT_OK) {
            if (I->one_minus_kappa == 0.0) {
                /* kappa = 1: the corrections vanish, every iterate equals q1 bit for bit; MK
                 * and MI stop at iteration 2 (1 if nothing is slack) */
                ns = cat_slack_set(I, I->q_next, 0.0, NULL, I->slack_cur);
                it = ns ? 2 : 1;
                if (it > I->par.max_iter)
                    rc = cat_seterr(I, CAT_ERR_NOCONV, "%s: not converged after %d iterations (%d slack droppers)",
                                I->par.algorithm == CAT_ALG_MK ? "MK" : "MI", I->par.max_iter, ns);
            } else if (I->par.algorithm == CAT_ALG_MK) rc = cat_ds_iterate_mk(I, &it, &ns);
            else rc = cat_ds_iterate_mi(I, &it, &ns);
        } else if (rc == CAT_FALLBACK) cat_sweep_clear_extra(I);
        if (rc == CAT_FALLBACK) I->n_fallbacks++;
    }
    if (rc == CAT_FALLBACK) rc = substep_factorising(I, c, lin, irregular, F, &it, &ns);
    if (rc) return rc;
    commit_substep(I, c, irregular, ns, F);
    *iters = it;
    return CAT_OK;
}

/* ---- the public calls ---------------------------------------------------------------- */

int cat_static(cat_integrator *I, const double *F, const double *x)
{
    int rc, it = 0, ns = 0;
    factor_slot *lin;
    newmark_coef c;
    double *xs, sg, *tmp;
    const double *y;
    I->err[0] = '\0';
    if ((rc = set_loads(I, F, x)) != 0) return rc;
    memset(&c, 0, sizeof c);                 /* a0 = a1 = 0: K (+ c g g^T) */
    memset(I->rhs, 0, (size_t)I->n_dof * sizeof(double));
    loads_into_rhs(I, F, I->rhs);
    I->n_patches = 0;
    lin = cat_factor_get(I, 0.0, 0.0, NULL, 0, &rc);
    if (!lin) return rc;
    rc = iterate_mk(I, &c, lin, I->rhs, &xs, &sg, &y, &it, &ns);   /* static: always MK (spec) */
    if (rc) return rc;
    if (cat_next_history(I, xs, sg, y, NULL, I->u_cur, I->w_cur))
        return cat_seterr(I, CAT_ERR_NONFINITE, "static solution is not finite");
    tmp = I->q; I->q = I->q_next; I->q_next = tmp;
    tmp = I->u_cur; I->u_cur = I->u_next; I->u_next = tmp;
    tmp = I->w_cur; I->w_cur = I->w_next; I->w_next = tmp;
    I->q_static = 1;
    I->n_slack = ns;
    if (ns) memcpy(I->slack, I->slack_cur, (size_t)ns * sizeof *I->slack);
    cat_kernel_fill(I, F);
    I->last_iterations = it;
    I->total_iterations += it;
    return CAT_OK;
}

/* save = 1: state -> I->saved; 0: back. */
static void rollback_copy(cat_integrator *I, int save)
{
    if (save) {
        vec_copy(I, I->saved.q, I->q); vec_copy(I, I->saved.u_prev, I->u_prev); vec_copy(I, I->saved.w_prev, I->w_prev);
        vec_copy(I, I->saved.u_cur, I->u_cur); vec_copy(I, I->saved.w_cur, I->w_cur);
        I->saved.q_static = I->q_static;
        I->saved.q_coef = I->q_coef;
        if (I->n_slack) memcpy(I->saved.slack, I->slack, (size_t)I->n_slack * sizeof *I->slack);
        cat_kernel_keep(I, 1);
    } else {
        vec_copy(I, I->q, I->saved.q); vec_copy(I, I->u_prev, I->saved.u_prev); vec_copy(I, I->w_prev, I->saved.w_prev);
        vec_copy(I, I->u_cur, I->saved.u_cur); vec_copy(I, I->w_cur, I->saved.w_cur);
        I->q_static = I->saved.q_static;
        I->q_coef = I->saved.q_coef;
        if (I->n_slack) memcpy(I->slack, I->saved.slack, (size_t)I->n_slack * sizeof *I->slack);
        cat_kernel_keep(I, 0);
    }
}

int cat_kernel_refuses(const cat_integrator *I, double dt)
{
    const double h = I->par.h;
    return I->khist != NULL && dt - floor(dt / h + 1e-9) * h > 1e-9 * h;
}

int cat_step(cat_integrator *I, double dt, const double *F, const double *x)
{
    const double h = I->par.h;
    double ratio, rest, t_save;
    long long n_full, k, nsub, sum_it = 0;
    int rc, worst = 0, extra, ns_save;
    newmark_coef short_coef;

    I->err[0] = '\0';
    if (!(dt > 0.0) || !isfinite(dt)) return cat_seterr(I, CAT_ERR_ARG, "step size dt = %g must be > 0", dt);
    ratio = dt / h;
    if (ratio > 1e12) return cat_seterr(I, CAT_ERR_ARG, "dt = %g is more than 1e12 sub-steps of h = %g", dt, h);
    /* identical to CatenaryIntegrator.step: a shorter last sub-step for the rest */
    n_full = (long long)floor(ratio + 1e-9);
    rest = dt - (double)n_full * h;
    extra = rest > 1e-9 * h;
    nsub = n_full + extra;
    if (cat_kernel_refuses(I, dt))      /* refused before anything is touched (the look-ahead stays valid) */
        return cat_seterr(I, CAT_ERR_ARG, "dt = %.17g s is not a whole number of steps of h = %.17g s, at which "
                          "the resource's moving-load kernel is sampled", dt, h);
    if ((rc = set_loads(I, F, x)) != 0) return rc;
    if (nsub == 0) { I->last_iterations = 0; return CAT_OK; }
    if (extra) short_coef = cat_newmark_coef(rest, I->par.beta, I->par.gamma);
    else memset(&short_coef, 0, sizeof short_coef);

    t_save = I->t;
    ns_save = I->n_slack;
    if (nsub > 1) rollback_copy(I, 1);       /* a failure after a good sub-step restores this */
    for (k = 0; k < nsub; k++) {
        int it = 0;
        factor_slot *lin;
        const int irregular = k >= n_full;
        if (!irregular) lin = &I->cache.slot[0];
        else {
            lin = cat_factor_get(I, short_coef.a0, short_coef.a1, NULL, 0, &rc);
            if (!lin) goto fail;
        }
        rc = substep(I, irregular ? &short_coef : &I->step_coef, lin, irregular, F, &it);
        if (rc) goto fail;
        if (it > worst) worst = it;
        sum_it += it;
    }
    I->last_iterations = worst;
    I->total_iterations += sum_it;
    I->total_substeps += nsub;
    return CAT_OK;
fail:
    I->n_slack = ns_save;
    if (k > 0) rollback_copy(I, 0);
    I->t = t_save;
    {
        /* prefix the message with where it happened */
        char tmp[sizeof I->err - 96];
        memcpy(tmp, I->err, sizeof tmp - 1);
        tmp[sizeof tmp - 1] = '\0';
        snprintf(I->err, sizeof I->err, "t = %.9g s, sub-step %lld of %lld: %s", t_save, k + 1, nsub, tmp);
    }
    return rc;
}

/* ---- for the look-ahead (compliance.c) ------------------------------------------------ */

int cat_set_loads(cat_integrator *I, const double *F, const double *x)
{
    return set_loads(I, F, x);
}

void cat_loads_into_sweep(cat_integrator *I, const double *F)
{
    loads_into_sweep(I, F);
}

void cat_commit_regular(cat_integrator *I, int ns, const double *F)
{
    commit_substep(I, &I->step_coef, 0, ns, F);
}
