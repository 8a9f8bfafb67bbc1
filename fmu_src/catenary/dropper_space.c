/*
 * Dropper space: the MK and MI iterations of the regular step at O(droppers) per
 * iteration (Woodbury), so a step is one banded solve (regular_sweep.c) whatever the
 * slack set.
 *
 * With S = S_lin(h) + c g g^T, q1 = S^-1 rhs (the first MK/MI iterate), U = [b_j]
 * (b_j = e_messenger - e_contact of dropper j) and W = diag((1-kappa) k_j):
 *   MK, slack set S:  q = q1 + Z_S phi,  phi = W_S (d - [cont] delta_s_S),
 *                     (I - G_SS W_S) d = delta1_S - [cont] G_SS W_S delta_s_S,
 *   MI:               q^{i+1} = q1 + Z f^i,  f^i = W (delta^i - [cont] delta_s) on S(q^i),
 * where Z = S^-1 U and G = U^T Z, and every elongation vector over all droppers is
 * delta1 + G (.).  These are the iterates of the factorising path (to rounding).
 * Z = Zb - y w^T (Sherman-Morrison, Zb = B^-1 U, y = B^-1 g): the columns of Zb decay fast
 * along the band (a0 M dominates), so they are stored on windows cut at DS_Z_CUTOFF of
 * their maximum, far below rounding.  If the windows would be large (long steps h) the
 * path is not used, and neither is it for MK slack sets above DS_MAX_SLACK or an
 * ill-conditioned small system: those steps fall back to the factorising path.
 *
 * k >= 2 EA terms (S = A + G C G^T, k <= CAT_MAX_EA_TERMS): Z = Zb - Y W G^T Zb (Woodbury,
 * Y = A^-1 G, W = (C^-1 + G^T Y)^-1); per column the k-vector W G^T z_k (multi_wgz), per term
 * e_j = b_j^T y_t and the block maxima of y_t, so a correction's EA part is -Y tau with tau
 * a k-vector.  The rank-1 code is kept as it was (its bits unchanged), the k-term one beside it.
 */
#include "internal.h"

#include <math.h>
#include <string.h>

#define DS_MAX_SLACK 64    /* MK: larger slack sets fall back to the factorising path */
#define DS_Y_BLOCK 64      /* DOFs per block of ds.y_block_max */
#define DS_Z_CUTOFF 1e-17  /* column windows: |z_k| above this fraction of its maximum */

void cat_ds_free(cat_integrator *I)
{
    const cat_allocator *a = &I->alloc;
    dropper_space *d = &I->ds;
    cat_mem_free(a, d->col); cat_mem_free(a, d->z_pool); cat_mem_free(a, d->coupling_pool);
    cat_mem_free(a, d->ea_y_elong); cat_mem_free(a, d->ea_y_natural); cat_mem_free(a, d->y_block_max);
    cat_mem_free(a, d->elong1); cat_mem_free(a, d->elong); cat_mem_free(a, d->force);
    cat_mem_free(a, d->mi_force_prev); cat_mem_free(a, d->mi_force_cur);
    cat_mem_free(a, d->mk_matrix); cat_mem_free(a, d->mk_rhs); cat_mem_free(a, d->mk_pivot);
    cat_mem_free(a, d->spans); cat_mem_free(a, d->dq); cat_mem_free(a, d->window_dq); cat_mem_free(a, d->multi_wgz);
    cat_mem_free(a, d->mi_set_cur); cat_mem_free(a, d->mi_set_next);
    cat_mem_free(a, d->mi_set_prev); cat_mem_free(a, d->mi_set_union);
    d->ready = 0;
}

/* The columns of Z and everything the iterations need; ds.ready = 1 if the path is
 * usable.  Returns 1 only when out of memory. */
int cat_ds_setup(cat_integrator *I)
{
    const cat_system *S = I->sys;
    const int n = I->n_dof, nd = I->n_droppers, K = I->n_multi ? I->n_multi : 1;
    factor_slot *s0 = &I->cache.slot[0];
    const cat_allocator *a = &I->alloc;
    dropper_space *d = &I->ds;
    size_t zcap = 0, zlen = 0, gcap = 0, glen = 0, zlimit = 64u * (size_t)n + 100000u;
    double *r = I->scratch_b, *zl = I->scratch_a, *z = I->scratch_natural;
    int k, i, j, t;
    d->ready = 0;
    if (nd == 0 || I->one_minus_kappa == 0.0) return 0;      /* nothing to correct */
    if (I->n_multi > CAT_MAX_EA_TERMS) return 0;   /* more EA terms than the fast paths take */
#define DS_ALLOC(ptr, cnt) if (!((ptr) = cat_mem_calloc(a, (size_t)(cnt), sizeof *(ptr)))) return 1
    DS_ALLOC(d->col, nd);
    DS_ALLOC(d->ea_y_elong, (size_t)K * nd);
    DS_ALLOC(d->ea_y_natural, (size_t)K * n);
    if (I->n_multi) DS_ALLOC(d->multi_wgz, (size_t)K * nd);
    DS_ALLOC(d->elong1, nd);
    DS_ALLOC(d->elong, nd);
    DS_ALLOC(d->force, nd);
    DS_ALLOC(d->mi_force_prev, nd);
    DS_ALLOC(d->mi_force_cur, nd);
    DS_ALLOC(d->mk_matrix, (size_t)DS_MAX_SLACK * DS_MAX_SLACK);
    DS_ALLOC(d->mk_rhs, DS_MAX_SLACK);
    DS_ALLOC(d->mk_pivot, DS_MAX_SLACK);
    DS_ALLOC(d->spans, 2 * (size_t)nd);
    DS_ALLOC(d->dq, n);
    DS_ALLOC(d->window_dq, n);
    DS_ALLOC(d->mi_set_cur, nd);
    DS_ALLOC(d->mi_set_next, nd);
    DS_ALLOC(d->mi_set_prev, nd);
    DS_ALLOC(d->mi_set_union, nd);
    d->n_y_blocks = (n + DS_Y_BLOCK - 1) / DS_Y_BLOCK;
    DS_ALLOC(d->y_block_max, (size_t)K * d->n_y_blocks);
#undef DS_ALLOC
    for (i = 0; i < n; i++) d->ea_y_natural[i] = I->has_ea ? s0->ea_y[I->pos[i]] : 0.0;
    if (I->n_multi)
        for (t = 0; t < K; t++)
            for (i = 0; i < n; i++) d->ea_y_natural[(size_t)t * n + i] = s0->multi_y[(size_t)t * n + I->pos[i]];
    memset(r, 0, (size_t)n * sizeof *r);
    for (k = 0; k < nd; k++) {
        dropper_column *c = &d->col[k];
        const int m = S->dropper_dof_m[k], cc = S->dropper_dof_c[k];
        double zmax = 0.0;
        int lo = n, hi = 0;
        r[I->pos[m]] = 1.0; r[I->pos[cc]] = -1.0;
        cat_tw_solve(&s0->fac, r, zl, NULL);
        r[I->pos[m]] = 0.0; r[I->pos[cc]] = 0.0;
        for (i = 0; i < n; i++) z[i] = zl[I->pos[i]];
        for (i = 0; i < n; i++) if (fabs(z[i]) > zmax) zmax = fabs(z[i]);
        for (i = 0; i < n; i++) if (fabs(z[i]) > DS_Z_CUTOFF * zmax) { if (i < lo) lo = i; hi = i + 1; }
        if (hi <= lo) { lo = m < cc ? m : cc; hi = lo + 1; }
        if (zlen + (size_t)(hi - lo) > zlimit) return 0;     /* windows too wide: factorising path */
        if (zlen + (size_t)(hi - lo) > zcap) {
            double *np;
            zcap = 2 * (zlen + (size_t)(hi - lo)) + 1024;
            np = cat_mem_grow(a, d->z_pool, zlen * sizeof *np, zcap * sizeof *np);
            if (!np) return 1;
            d->z_pool = np;
        }
        c->lo = lo; c->len = hi - lo;
        memcpy(d->z_pool + zlen, z + lo, (size_t)c->len * sizeof *z);
        c->z_off = zlen;
        zlen += (size_t)c->len;
        c->g_dot_z = 0.0;
        for (i = lo; i < hi; i++) c->g_dot_z += S->ea_vector[i] * z[i];
        if (I->n_multi) {   /* W G^T z_k */
            double gz[CAT_MAX_EA_TERMS];
            for (t = 0; t < K; t++) {
                const double *g = S->ea_multi_g + (size_t)t * n;
                gz[t] = 0.0;
                for (i = lo; i < hi; i++) gz[t] += g[i] * z[i];
            }
            for (t = 0; t < K; t++) {
                double v = 0.0;
                for (j = 0; j < K; j++) v += s0->multi_w[t * K + j] * gz[j];
                d->multi_wgz[(size_t)k * K + t] = v;
            }
        }
        {   /* Gb_jk = b_j^T z_k (z_k zero outside its window) */
            int jlo = -1, jhi = -1;
            for (j = 0; j < nd; j++) {
                const int mj = S->dropper_dof_m[j], cj = S->dropper_dof_c[j];
                const double zm = (mj >= lo && mj < hi) ? z[mj] : 0.0, zc = (cj >= lo && cj < hi) ? z[cj] : 0.0;
                if (zm - zc != 0.0) { if (jlo < 0) jlo = j; jhi = j + 1; }
            }
            if (jlo < 0) jlo = jhi = k;
            c->first_dropper = jlo; c->n_coupled = jhi - jlo;
            if (glen + (size_t)c->n_coupled > gcap) {
                double *np;
                gcap = 2 * (glen + (size_t)c->n_coupled) + 1024;
                np = cat_mem_grow(a, d->coupling_pool, glen * sizeof *np, gcap * sizeof *np);
                if (!np) return 1;
                d->coupling_pool = np;
            }
            for (j = jlo; j < jhi; j++) {
                const int mj = S->dropper_dof_m[j], cj = S->dropper_dof_c[j];
                const double zm = (mj >= lo && mj < hi) ? z[mj] : 0.0, zc = (cj >= lo && cj < hi) ? z[cj] : 0.0;
                d->coupling_pool[glen + (size_t)(j - jlo)] = zm - zc;
            }
            c->coupling_off = glen;
            glen += (size_t)c->n_coupled;
        }
    }
    for (k = 0; k < nd; k++) {
        d->col[k].z = d->z_pool + d->col[k].z_off;
        d->col[k].coupling = d->coupling_pool + d->col[k].coupling_off;
    }
    for (t = 0; t < K; t++) {
        const double *yn = d->ea_y_natural + (size_t)t * n;
        for (j = 0; j < nd; j++) d->ea_y_elong[(size_t)t * nd + j] = yn[S->dropper_dof_m[j]] - yn[S->dropper_dof_c[j]];
        for (k = 0; k < d->n_y_blocks; k++) {
            double mx = 0.0;
            for (i = k * DS_Y_BLOCK; i < n && i < (k + 1) * DS_Y_BLOCK; i++)
                if (fabs(yn[i]) > mx) mx = fabs(yn[i]);
            d->y_block_max[(size_t)t * d->n_y_blocks + k] = mx;
        }
    }
    d->ready = 1;
    return 0;
}

/* max |y_i| over natural i in [a, b) (block maxima plus the partial blocks) */
static double ea_y_max(const cat_integrator *I, int a, int b)
{
    const double *y = I->ds.ea_y_natural;
    double mx = 0.0;
    int i;
    while (a < b && a % DS_Y_BLOCK) { if (fabs(y[a]) > mx) mx = fabs(y[a]); a++; }
    while (a + DS_Y_BLOCK <= b) { if (I->ds.y_block_max[a / DS_Y_BLOCK] > mx) mx = I->ds.y_block_max[a / DS_Y_BLOCK]; a += DS_Y_BLOCK; }
    for (i = a; i < b; i++) if (fabs(y[i]) > mx) mx = fabs(y[i]);
    return mx;
}

/* ---- k >= 2 EA terms ------------------------------------------------------------------
 * Z e_k = Zb e_k - Y (W G^T z_k): the rank-k part of a correction sum_k f_k Z e_k is -Y tau,
 * tau = sum_k f_k multi_wgz[k] (a k-vector); a look-ahead's pending part is -Y W tau_la. */
static void multi_tau(const cat_integrator *I, const double *f, const int *sup, int nsup, double *tau)
{
    const int K = I->n_multi;
    int a, t;
    for (t = 0; t < K; t++) tau[t] = 0.0;
    for (a = 0; a < nsup; a++) {
        const double fk = f[sup[a]], *wz = I->ds.multi_wgz + (size_t)sup[a] * K;
        for (t = 0; t < K; t++) tau[t] += wz[t] * fk;
    }
}

/* tau += W tau_la (the look-ahead's pending EA part); returns 1 if there was one */
static int multi_add_lookahead(const cat_integrator *I, double *tau)
{
    const double *tl = cat_lookahead_tau_multi(I), *Wm = I->cache.slot[0].multi_w;
    const int K = I->n_multi;
    int a, b;
    if (!tl) return 0;
    for (a = 0; a < K; a++) {
        double v = 0.0;
        for (b = 0; b < K; b++) v += Wm[a * K + b] * tl[b];
        tau[a] += v;
    }
    return 1;
}

/* max over natural [lo, hi) of |sum_t tau_t y_t| (k >= 2 terms): per block the bound
 * sum_t |tau_t| max_block |y_t|, the exact value only where the bound could decide the
 * convergence test (above both mx and tol while mx <= tol); NaN propagates. */
static double multi_gap_max(const cat_integrator *I, const double *tau, int lo, int hi, double mx, double tol)
{
    const int K = I->n_multi, n = I->n_dof, nb = I->ds.n_y_blocks;
    while (lo < hi) {
        const int blk = lo / DS_Y_BLOCK, end = (blk + 1) * DS_Y_BLOCK < hi ? (blk + 1) * DS_Y_BLOCK : hi;
        double bound = 0.0;
        int t, i;
        for (t = 0; t < K; t++) bound += fabs(tau[t]) * I->ds.y_block_max[(size_t)t * nb + blk];
        if (bound != bound) return bound;
        if (bound > mx) {
            if (mx <= tol && bound > tol) {
                for (i = lo; i < end; i++) {
                    double v = 0.0, d;
                    for (t = 0; t < K; t++) v += tau[t] * I->ds.ea_y_natural[(size_t)t * n + i];
                    d = fabs(v);
                    if (d > mx || d != d) mx = d;
                }
            } else mx = bound;
        }
        lo = end;
    }
    return mx;
}

/* Elongations of q1 + Z f: out = delta1 + G f, f given on droppers, non-zero only on sup. */
static void ds_elongations(cat_integrator *I, const double *f, const int *sup, int nsup, double *out)
{
    const int nd = I->n_droppers;
    double tau = 0.0;
    int a, j;
    memcpy(out, I->ds.elong1, (size_t)nd * sizeof *out);
    for (a = 0; a < nsup; a++) {
        const int k = sup[a];
        const dropper_column *c = &I->ds.col[k];
        for (j = 0; j < c->n_coupled; j++) out[c->first_dropper + j] += f[k] * c->coupling[j];
        tau += c->g_dot_z * f[k];
    }
    if (I->has_ea) {
        tau *= I->cache.slot[0].ea_scale;
        for (j = 0; j < nd; j++) out[j] -= I->ds.ea_y_elong[j] * tau;
    } else if (I->n_multi) {
        double tk[CAT_MAX_EA_TERMS];
        int t;
        multi_tau(I, f, sup, nsup, tk);
        for (t = 0; t < I->n_multi; t++) {
            const double *e = I->ds.ea_y_elong + (size_t)t * nd;
            if (tk[t] != 0.0) for (j = 0; j < nd; j++) out[j] -= e[j] * tk[t];
        }
    }
}

/* q -= d, u -= A d, w -= B d with d = sum_t tau_t y_t over the whole state (pair layout) */
CAT_INLINE void multi_ea_pass(const double *Y, const int n, const int K, const double *tk, double A, double B,
                              double *q, double *U, double *W)
{
    const v2d vA = v_set1(A), vB = v_set1(B);
    v2d tv[CAT_MAX_EA_TERMS];
    int i, t;
    for (t = 0; t < K; t++) tv[t] = v_set1(tk[t]);
    for (i = 0; i + 1 < n; i += 2) {
        v2d D = v_mul(tv[0], v_ld(Y + i));
        for (t = 1; t < K; t++) D = v_add(D, v_mul(tv[t], v_ld(Y + (size_t)t * n + i)));
        v_st(q + i, v_sub(v_ld(q + i), D));
        v_st(U + i, v_sub(v_ld(U + i), v_mul(vA, D)));
        v_st(W + i, v_sub(v_ld(W + i), v_mul(vB, D)));
    }
    for (; i < n; i++) {
        double D = tk[0] * Y[i];
        for (t = 1; t < K; t++) D += tk[t] * Y[(size_t)t * n + i];
        q[i] -= D;
        U[i] -= A * D;
        W[i] -= B * D;
    }
}

/* q+ += Z f on the state being built (q_next, and u_next, w_next through the history
 * coefficients): windows first (natural scratch window_dq, then scattered), then the
 * rank-1 part -tau y. */
static void ds_apply(cat_integrator *I, const double *f, const int *sup, int nsup)
{
    const history_coef H = cat_history_coef(I, &I->step_coef);
    const double A = v_lo(H.q_to_u), B = v_lo(H.q_to_w);
    double *dq = I->ds.window_dq, tau = 0.0;
    int a, i, lo = I->n_dof, hi = 0;
    for (a = 0; a < nsup; a++) {
        const dropper_column *c = &I->ds.col[sup[a]];
        const double fk = f[sup[a]];
        for (i = 0; i < c->len; i++) dq[c->lo + i] += fk * c->z[i];
        tau += c->g_dot_z * fk;
        if (c->lo < lo) lo = c->lo;
        if (c->lo + c->len > hi) hi = c->lo + c->len;
    }
    for (i = lo; i < hi; i++) {
        const int j = I->pos[i];
        const double d = dq[i];
        if (d == 0.0) continue;
        I->q_next[j] += d;
        I->u_next[j] += A * d;
        I->w_next[j] += B * d;
        dq[i] = 0.0;
    }
    tau += cat_lookahead_tau(I);           /* a look-ahead's pending EA part (0 otherwise) */
    if (I->n_multi) {
        /* one pass: d = sum_t tau_t y_t; q -= d, u -= A d, w -= B d */
        double tk[CAT_MAX_EA_TERMS];
        const double *Y = I->cache.slot[0].multi_y;
        const int n = I->n_dof, K = I->n_multi;
        double *q = I->q_next, *U = I->u_next, *W = I->w_next;
        int t, any = 0;
        multi_tau(I, f, sup, nsup, tk);
        multi_add_lookahead(I, tk);
        for (t = 0; t < K; t++) if (tk[t] != 0.0) any = 1;
        if (any) switch (K) {           /* K compile-time in each case */
            case 2: multi_ea_pass(Y, n, 2, tk, A, B, q, U, W); break;
            case 3: multi_ea_pass(Y, n, 3, tk, A, B, q, U, W); break;
            default: multi_ea_pass(Y, n, K, tk, A, B, q, U, W); break;
        }
    }
    if (I->has_ea && tau != 0.0) {
        const double *y = I->cache.slot[0].ea_y;
        const int n = I->n_dof;
        const v2d t = v_set1(I->cache.slot[0].ea_scale * tau), tA = v_set1(A * (I->cache.slot[0].ea_scale * tau)),
                  tB = v_set1(B * (I->cache.slot[0].ea_scale * tau));
        double *q = I->q_next, *U = I->u_next, *W = I->w_next;
        for (i = 0; i + 1 < n; i += 2) {
            const v2d Y = v_ld(y + i);
            v_st(q + i, v_sub(v_ld(q + i), v_mul(t, Y)));
            v_st(U + i, v_sub(v_ld(U + i), v_mul(tA, Y)));
            v_st(W + i, v_sub(v_ld(W + i), v_mul(tB, Y)));
        }
        for (; i < n; i++) {
            q[i] -= v_lo(t) * y[i];
            U[i] -= v_lo(tA) * y[i];
            W[i] -= v_lo(tB) * y[i];
        }
    }
}

/* max over all DOFs of |Z df| (df on droppers, non-zero only on sup) */
static double ds_max_change(cat_integrator *I, const double *df, const int *sup, int nsup)
{
    const double *y = I->ds.ea_y_natural;
    double *acc = I->ds.dq, tau = 0.0, mx = 0.0;
    int *iv = I->ds.spans, ni = 0, a, i, k, cur;
    for (a = 0; a < nsup; a++) {
        const dropper_column *c = &I->ds.col[sup[a]];
        const double fk = df[sup[a]];
        if (fk == 0.0) continue;
        for (i = 0; i < c->len; i++) acc[c->lo + i] += fk * c->z[i];
        tau += c->g_dot_z * fk;
        /* keep the intervals sorted by start (insertion: they arrive nearly sorted) */
        for (k = ni; k > 0 && iv[2 * (k - 1)] > c->lo; k--) { iv[2 * k] = iv[2 * k - 2]; iv[2 * k + 1] = iv[2 * k - 1]; }
        iv[2 * k] = c->lo; iv[2 * k + 1] = c->lo + c->len;
        ni++;
    }
    if (I->n_multi) {
        double tk[CAT_MAX_EA_TERMS], any = 0.0;
        const double tol = I->par.tol;
        const int n = I->n_dof, K = I->n_multi;
        int t;
        multi_tau(I, df, sup, nsup, tk);
        for (t = 0; t < K; t++) any += fabs(tk[t]);
        cur = 0;
        for (k = 0; k < ni; k++) {
            int lo = iv[2 * k], hi = iv[2 * k + 1];
            if (any != 0.0 && lo > cur) mx = multi_gap_max(I, tk, cur, lo, mx, tol);
            if (lo < cur) lo = cur;
            for (i = lo; i < hi; i++) {
                double v = acc[i], d;
                for (t = 0; t < K; t++) v -= tk[t] * I->ds.ea_y_natural[(size_t)t * n + i];
                d = fabs(v);
                if (d > mx || d != d) mx = d;
                acc[i] = 0.0;
            }
            if (hi > cur) cur = hi;
        }
        if (any != 0.0 && cur < n) mx = multi_gap_max(I, tk, cur, n, mx, tol);
        return mx;
    }
    tau = I->has_ea ? I->cache.slot[0].ea_scale * tau : 0.0;
    cur = 0;                                     /* end of the covered part so far */
    for (k = 0; k < ni; k++) {
        int lo = iv[2 * k], hi = iv[2 * k + 1];
        if (tau != 0.0 && lo > cur) { const double m = fabs(tau) * ea_y_max(I, cur, lo); if (m > mx || m != m) mx = m; }
        if (lo < cur) lo = cur;
        for (i = lo; i < hi; i++) {
            const double d = fabs(acc[i] - tau * y[i]);
            if (d > mx || d != d) mx = d;
            acc[i] = 0.0;
        }
        if (hi > cur) cur = hi;
    }
    if (tau != 0.0 && cur < I->n_dof) { const double m = fabs(tau) * ea_y_max(I, cur, I->n_dof); if (m > mx || m != m) mx = m; }
    return mx;
}

static int ds_slack_set(const cat_integrator *I, const double *delta, int *out)
{
    int j, k = 0;
    for (j = 0; j < I->n_droppers; j++) if (delta[j] < I->slack_threshold[j]) out[k++] = j;
    return k;
}

/* kernel.h: the r x r system in place (partial pivoting); 1 if a pivot is tiny against the
 * matrix scale (here the factorising path then decides). */
int cat_dense_solve(double *A, double *rhs, int *piv, int r)
{
    double scale = 0.0;
    int i, j, k;
    for (i = 0; i < r * r; i++) if (fabs(A[i]) > scale) scale = fabs(A[i]);
    for (k = 0; k < r; k++) {
        int p = k;
        for (i = k + 1; i < r; i++) if (fabs(A[i * r + k]) > fabs(A[p * r + k])) p = i;
        if (!(fabs(A[p * r + k]) > 1e-10 * scale)) return 1;
        piv[k] = p;
        if (p != k) {
            double t;
            for (j = 0; j < r; j++) { t = A[k * r + j]; A[k * r + j] = A[p * r + j]; A[p * r + j] = t; }
            t = rhs[k]; rhs[k] = rhs[p]; rhs[p] = t;
        }
        for (i = k + 1; i < r; i++) {
            const double l = A[i * r + k] / A[k * r + k];
            if (l == 0.0) continue;
            for (j = k + 1; j < r; j++) A[i * r + j] -= l * A[k * r + j];
            rhs[i] -= l * rhs[k];
        }
    }
    for (k = r - 1; k >= 0; k--) {
        double t = rhs[k];
        for (j = k + 1; j < r; j++) t -= A[k * r + j] * rhs[j];
        rhs[k] = t / A[k * r + k];
    }
    return 0;
}

/* G_jk = Gb_jk - e_j ea_scale (g^T z_k): the coupling of droppers j and k */
static double dropper_coupling(const cat_integrator *I, int j, int k)
{
    const dropper_column *c = &I->ds.col[k];
    const double gb = (j >= c->first_dropper && j < c->first_dropper + c->n_coupled) ? c->coupling[j - c->first_dropper] : 0.0;
    if (I->n_multi) {
        const int K = I->n_multi, nd = I->n_droppers;
        const double *wz = I->ds.multi_wgz + (size_t)k * K;
        double v = gb;
        int t;
        for (t = 0; t < K; t++) v -= I->ds.ea_y_elong[(size_t)t * nd + j] * wz[t];
        return v;
    }
    return I->has_ea ? gb - I->ds.ea_y_elong[j] * I->cache.slot[0].ea_scale * c->g_dot_z : gb;
}

static void ds_first_elongations(cat_integrator *I)
{
    int a;
    for (a = 0; a < I->n_droppers; a++) I->ds.elong1[a] = I->q_next[I->messenger_pos[a]] - I->q_next[I->contact_pos[a]];
    if (cat_lookahead_tau(I) != 0.0) {     /* a look-ahead's EA part not yet in q_next */
        const double t = I->cache.slot[0].ea_scale * cat_lookahead_tau(I);
        for (a = 0; a < I->n_droppers; a++) I->ds.elong1[a] -= t * I->ds.ea_y_elong[a];
    }
    if (I->n_multi) {
        double tk[CAT_MAX_EA_TERMS];
        int t;
        for (t = 0; t < I->n_multi; t++) tk[t] = 0.0;
        if (multi_add_lookahead(I, tk))
            for (t = 0; t < I->n_multi; t++) {
                const double *e = I->ds.ea_y_elong + (size_t)t * I->n_droppers;
                for (a = 0; a < I->n_droppers; a++) I->ds.elong1[a] -= tk[t] * e[a];
            }
    }
}

/* MK in dropper space on q1 (in q_next).  On success q_next, u_next, w_next are corrected.
 * Returns CAT_OK, an error, or CAT_FALLBACK. */
int cat_ds_iterate_mk(cat_integrator *I, int *iters, int *ns)
{
    int ncur, it, a, b2, *tmp;
    ds_first_elongations(I);
    ncur = ds_slack_set(I, I->ds.elong1, I->slack_cur);
    if (ncur == 0) { *iters = 1; *ns = 0; return CAT_OK; }
    for (it = 2; it <= I->par.max_iter; it++) {
        const int r = ncur;
        const int *Sset = I->slack_cur;
        int nnew;
        if (r > DS_MAX_SLACK) return CAT_FALLBACK;
        for (a = 0; a < r; a++) {
            double t = I->ds.elong1[Sset[a]];
            for (b2 = 0; b2 < r; b2++) {
                const double gw = dropper_coupling(I, Sset[a], Sset[b2]) * I->lost_stiffness[Sset[b2]];
                I->ds.mk_matrix[a * r + b2] = (a == b2 ? 1.0 : 0.0) - gw;
                if (I->continuous_law) t -= gw * I->slack_threshold[Sset[b2]];
            }
            I->ds.mk_rhs[a] = t;
        }
        if (cat_dense_solve(I->ds.mk_matrix, I->ds.mk_rhs, I->ds.mk_pivot, r)) return CAT_FALLBACK;
        for (a = 0; a < r; a++) {
            const int k = Sset[a];
            I->ds.force[k] = I->lost_stiffness[k]
                             * (I->continuous_law ? I->ds.mk_rhs[a] - I->slack_threshold[k] : I->ds.mk_rhs[a]);
        }
        ds_elongations(I, I->ds.force, Sset, r, I->ds.elong);
        nnew = ds_slack_set(I, I->ds.elong, I->slack_new);
        if (same_slack_set(I->slack_new, nnew, Sset, r)) {
            if (!cat_lookahead_defer(I, I->ds.force, Sset, r)) ds_apply(I, I->ds.force, Sset, r);
            for (a = 0; a < r; a++) I->ds.force[Sset[a]] = 0.0;
            *iters = it;
            *ns = r;
            return CAT_OK;
        }
        for (a = 0; a < r; a++) I->ds.force[Sset[a]] = 0.0;
        tmp = I->slack_cur; I->slack_cur = I->slack_new; I->slack_new = tmp;
        ncur = nnew;
    }
    return cat_seterr(I, CAT_ERR_NOCONV, "MK: slack set not settled after %d iterations (%d slack droppers)",
                  I->par.max_iter, ncur);
}

/* MI in dropper space (same contract as cat_ds_iterate_mk).  The force vectors are
 * all-zero on entry and on every exit (only their supports are touched). */
int cat_ds_iterate_mi(cat_integrator *I, int *iters, int *ns)
{
    double *fprev = I->ds.mi_force_prev, *fcur = I->ds.mi_force_cur, *tf, diff = 0.0;
    /* sA = S(q^(it-1)), the support of fcur; sB = S(q^it); sP: the support of fprev; sU = sA u sP */
    int *sA = I->ds.mi_set_cur, *sB = I->ds.mi_set_next, *sP = I->ds.mi_set_prev, *sU = I->ds.mi_set_union, *ti;
    int nA, nB = 0, nP = 0, nU, it, a, rc;
    ds_first_elongations(I);
    nA = ds_slack_set(I, I->ds.elong1, sA);                  /* S(q^1) */
    if (nA == 0) { *iters = 1; *ns = 0; return CAT_OK; }
    for (a = 0; a < nA; a++) {                            /* f^1 on S(q^1) */
        const int k = sA[a];
        fcur[k] = I->lost_stiffness[k] * (I->continuous_law ? I->ds.elong1[k] - I->slack_threshold[k] : I->ds.elong1[k]);
    }
    rc = CAT_ERR_NOCONV;
    for (it = 2; it <= I->par.max_iter; it++) {
        /* q^it = q1 + Z fcur; diff = max |q^it - q^(it-1)| = max |Z (fcur - fprev)| */
        int ia = 0, ip = 0;
        nU = 0;
        while (ia < nA || ip < nP) {                       /* sU = sA u sP (sorted) */
            if (ip >= nP || (ia < nA && sA[ia] < sP[ip])) sU[nU++] = sA[ia++];
            else if (ia >= nA || sP[ip] < sA[ia]) sU[nU++] = sP[ip++];
            else { sU[nU++] = sA[ia++]; ip++; }
        }
        for (a = 0; a < nU; a++) I->ds.force[sU[a]] = fcur[sU[a]] - fprev[sU[a]];
        diff = ds_max_change(I, I->ds.force, sU, nU);
        for (a = 0; a < nU; a++) I->ds.force[sU[a]] = 0.0;
        if (diff != diff) { rc = CAT_ERR_NONFINITE; break; }
        ds_elongations(I, fcur, sA, nA, I->ds.elong);              /* delta(q^it) */
        nB = ds_slack_set(I, I->ds.elong, sB);             /* S(q^it) */
        if (diff <= I->par.tol) {
            if (!cat_lookahead_defer(I, fcur, sA, nA)) ds_apply(I, fcur, sA, nA);
            for (a = 0; a < nA; a++) fcur[sA[a]] = 0.0;
            for (a = 0; a < nP; a++) fprev[sP[a]] = 0.0;
            if (nB) memcpy(I->slack_cur, sB, (size_t)nB * sizeof *sB);
            *iters = it;
            *ns = nB;
            return CAT_OK;
        }
        /* next: fprev <- fcur (support sA), fcur <- f(delta(q^it)) on sB */
        for (a = 0; a < nP; a++) fprev[sP[a]] = 0.0;
        tf = fprev; fprev = fcur; fcur = tf;
        for (a = 0; a < nB; a++) {
            const int k = sB[a];
            fcur[k] = I->lost_stiffness[k] * (I->continuous_law ? I->ds.elong[k] - I->slack_threshold[k] : I->ds.elong[k]);
        }
        ti = sP; sP = sA; sA = sB; sB = ti;
        nP = nA; nA = nB;
    }
    for (a = 0; a < nA; a++) fcur[sA[a]] = 0.0;
    for (a = 0; a < nP; a++) fprev[sP[a]] = 0.0;
    if (rc == CAT_ERR_NONFINITE) return cat_seterr(I, rc, "MI: iteration produced NaN");
    return cat_seterr(I, CAT_ERR_NOCONV, "MI: not converged to %g m after %d iterations (last change %.3g m, "
                  "%d slack droppers)", I->par.tol, I->par.max_iter, diff, nB);
}

void cat_ds_apply(cat_integrator *I, const double *f, const int *sup, int nsup)
{
    ds_apply(I, f, sup, nsup);
}

double cat_ds_coupling(const cat_integrator *I, int j, int k)
{
    return dropper_coupling(I, j, k);
}
