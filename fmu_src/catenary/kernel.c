/*
 * Catenary integrator: Newmark with bilinear droppers, MK or MI iteration, the algorithm
 * of docs/architecture.md ("Step algorithm") and catenary_model/solver.py.
 *
 * Performance notes (this is the product's fast path; see also banded.h):
 *  - Every buffer is allocated in cat_integrator_new; cat_step/cat_static allocate nothing.
 *  - History form of the state.  The right-hand side of a step is
 *        rhs = f + M u + C w,  u = a0 q + a2 v + a3 a,  w = a1 q + a4 v + a5 a,
 *    and Newmark's update can be written as v+ = a1 q+ - w, a+ = a0 q+ - u.  So the
 *    kernel keeps q, the (u, w) of the step that produced q ("prev") and the (u, w) for
 *    the next step ("cur"):
 *        u_next = (a0 + a2 a1 + a3 a0) q+ - a2 w - a3 u,   w_next likewise,
 *    which is half the arithmetic of updating v and a and then forming u and w.  v and a
 *    are formed only on demand (outputs, shorter sub-steps).  One "end pass" per step
 *    writes q+, u_next, w_next and the next step's M u + C w in one sweep.
 *  - Point loads and the continuous-law dropper terms touch a few entries of the
 *    right-hand side: they are added in place and then restored from saved values
 *    ("patches"), which is exact and avoids copying the vector.
 *  - Sherman-Morrison: a solve returns x and sigma with q = x - sigma y (y = A^-1 g); q is
 *    formed in the end pass, dropper tests read x - sigma y at two entries.
 *  - Factorisations live in a small cache keyed by (a0, a1, slack set); slot 0 (S_lin at
 *    h) is pinned.  Factorising the same matrix always gives the same bits, so the cache
 *    never changes results (needed for bit-identical continuation after a restore).
 *  - Diagonals of M and C with few non-zeros (e.g. the messenger/contact cross diagonal)
 *    are kept as entry lists instead of dense sweeps.
 */
#include "internal.h"
#include "banded.h"
#include "simd.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NSLOT 4          /* pinned S_lin(h) + 3 LRU: corrected(h), short sub-step, static */

typedef struct {
    double h, a0, a1, a2, a3, a4, a5, gamma;
} nm_coef;

typedef struct {
    int valid;
    double a0, a1;                 /* key: Newmark coefficients ... */
    int nset;                      /* ... and the sorted slack set */
    int *set;
    cat_tw fac;                    /* twisted LDL^T of the banded part */
    double *y;                     /* A^-1 g (n) */
    double smc;                    /* c / (1 + c g^T y) */
    unsigned long long used;       /* LRU stamp */
} factor_slot;

typedef struct { int d; double old; } patch_t;

/* Column k of the dropper-space operator: z_k = B^-1 (e_m - e_c) on the window of DOFs
 * where it is not negligible, h_k = g^T z_k, and Gb_jk = b_j^T z_k for droppers j in
 * [jlo, jlo + jlen). */
typedef struct {
    int lo, len;
    double *z;
    double h;
    int jlo, jlen;
    double *G;
    size_t zoff, goff;       /* offsets into the pools while they grow */
} zcol_t;

#define FAST_CAP 64          /* MK: larger slack sets fall back to the factorising path */
#define YBLK 64
#define ZTHRESH 1e-17        /* window: |z_k| above this fraction of its maximum */
typedef struct { int i, j; double v; } entry_t;     /* A(i, j) = A(j, i) = v, i > j */

struct cat_integrator {
    const cat_system *sys;
    cat_allocator alloc;
    cat_params p;
    int n, b, nd, has_ea;
    size_t stride;                 /* n + 2b: a padded vector / diagonal */
    nm_coef cr;                    /* coefficients of the regular step h */
    double omk;                    /* 1 - kappa */
    int continuous;

    /* history product M u + C w: padded diagonal-major dense diagonals + sparse entries */
    double *Mp, *Cp;               /* diagonal d at d*stride + b; sparse diagonals zeroed */
    int nD, *D, Dmax;              /* off-diagonals swept (dense in M or C), at most 8 */
    int nMe, nCe;
    entry_t *Me, *Ce;

    double *dsl;                   /* delta_s = -R0/k */
    double *dkw;                   /* (1 - kappa) k */
    double *band;                  /* (b+1) n: row-wise matrix being factorised */

    /* state */
    double *q, *qn;
    double *Up, *Uc, *Un, *Ux, *Wp, *Wc, *Wn, *Wx;   /* padded by b */
    double *R, *Rn, *Rx;           /* M u + C w for the next regular step / new / irregular */
    int tag_static;                /* q is a static solution (v = a = 0) */
    nm_coef tag;                   /* else: coefficients of the step that produced q */
    double t;
    int nslack, *slack;            /* sorted slack set of the last converged step */
    int last_iter;
    long long total_iter, total_sub, n_fact, n_fallback;

    /* rollback copy for multi-sub-step calls */
    double *qs, *Ups, *Wps;
    int tag_static_s, *slack_s;
    nm_coef tag_s;

    /* workspaces */
    double *xa, *xb;               /* solve outputs */
    double *vbuf, *abuf;
    int *set_cur, *set_new;
    int *ld_d;                     /* 2 per load: DOFs (-1 fixed) */
    double *ld_w;
    patch_t *patch;
    int npatch;
    factor_slot slot[NSLOT];
    unsigned long long clock;

    /* dropper space (Woodbury) for the regular step, see fast_setup */
    int fast;
    zcol_t *zc;
    double *zpool, *gpool;
    double *ey;                    /* e_j = b_j^T y */
    double *d1, *dall, *phi, *fa, *fb, *sm, *srhs;
    int *piv, *ivl, *sA, *sB, *sP, *sU;
    double *acc;                   /* n, kept zero between uses */
    double *yblk;                  /* max |y| per block of YBLK entries */
    int nyblk;
    char err[384];
};

/* ---------------------------------------------------------------------------------- */

static int seterr(cat_integrator *I, int code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

static int seterr(cat_integrator *I, int code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(I->err, sizeof I->err, fmt, ap);
    va_end(ap);
    return code;
}

static nm_coef coef_of(double h, double beta, double gamma)
{
    /* same expressions as catenary_model.newmark.coefficients */
    nm_coef c;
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

static double *new_padded(const cat_integrator *I, size_t stride, int b)
{
    double *p = cat_mem_calloc(&I->alloc, stride, sizeof *p);
    return p ? p + b : NULL;
}

static void free_padded(const cat_integrator *I, double *p, int b)
{
    if (p) cat_mem_free(&I->alloc, p - b);
}

/* ---- patches: exact in-place additions to a right-hand side ----------------------- */

static void patch_add(cat_integrator *I, double *r, int d, double v)
{
    I->patch[I->npatch].d = d;
    I->patch[I->npatch].old = r[d];
    I->npatch++;
    r[d] += v;
}

static void patch_revert(cat_integrator *I, double *r, int mark)
{
    while (I->npatch > mark) {
        I->npatch--;
        r[I->patch[I->npatch].d] = I->patch[I->npatch].old;
    }
}

/* ---- factor cache ------------------------------------------------------------------ */

/* x = (A + c g g^T)^-1 r in the form q = x - sigma y; returns sigma (0 without EA). */
static double slot_solve(const cat_integrator *I, factor_slot *s, const double *r, double *x)
{
    const double gx = cat_tw_solve(&s->fac, r, x, I->has_ea ? I->sys->g : NULL);
    return I->has_ea ? s->smc * gx : 0.0;
}

/* Assemble a0 M + a1 C + K - sum_{j in set} (1-kappa) k_j b_j b_j^T (row-wise) and
 * factorise it.  The summation order is fixed (sorted set), so a key always gives the
 * same bits. */
static int slot_build(cat_integrator *I, factor_slot *s, double a0, double a1, const int *set, int nset)
{
    const cat_system *S = I->sys;
    const int n = I->n, b = I->b, w = b + 1;
    double *f = I->band;
    int i, k, bad;
    s->valid = 0;
    memset(f, 0, (size_t)w * (size_t)n * sizeof *f);
    for (k = 0; k <= b; k++) {
        const double *Mk = S->M + (size_t)k * n, *Ck = S->C + (size_t)k * n, *Kk = S->K + (size_t)k * n;
        for (i = k; i < n; i++)
            f[(size_t)i * w + k] = a0 * Mk[i - k] + a1 * Ck[i - k] + Kk[i - k];
    }
    for (k = 0; k < nset; k++) {
        const int j = set[k], m = S->drop_m[j], c = S->drop_c[j];
        const int hi = m > c ? m : c, lo = m > c ? c : m;
        const double dk = I->dkw[j];
        f[(size_t)m * w] -= dk;
        f[(size_t)c * w] -= dk;
        f[(size_t)hi * w + (hi - lo)] += dk;
    }
    I->n_fact++;
    bad = cat_tw_factor(&s->fac, f);
    if (bad >= 0)
        return seterr(I, CAT_ERR_SINGULAR,
                      "effective matrix (a0 = %.6g, a1 = %.6g, %d slack droppers) is not positive "
                      "definite at dof %d", a0, a1, nset, bad);
    s->smc = 0.0;
    if (I->has_ea) {
        const double gy = cat_tw_solve(&s->fac, S->g, s->y, S->g);
        const double den = 1.0 + S->ea_c * gy;
        if (!(den > 0.0) || !isfinite(den))
            return seterr(I, CAT_ERR_SINGULAR, "EA rank-1 update makes the effective matrix singular "
                          "(1 + c g'A^-1 g = %.6g)", den);
        s->smc = S->ea_c / den;
    }
    s->a0 = a0;
    s->a1 = a1;
    s->nset = nset;
    if (nset) memcpy(s->set, set, (size_t)nset * sizeof *set);
    s->valid = 1;
    return CAT_OK;
}

static factor_slot *get_factor(cat_integrator *I, double a0, double a1, const int *set, int nset, int *rc)
{
    factor_slot *victim = NULL;
    int i;
    for (i = 0; i < NSLOT; i++) {
        factor_slot *s = &I->slot[i];
        if (s->valid && s->a0 == a0 && s->a1 == a1 && s->nset == nset &&
            (nset == 0 || memcmp(s->set, set, (size_t)nset * sizeof *set) == 0)) {
            if (i) s->used = ++I->clock;
            return s;
        }
    }
    for (i = 1; i < NSLOT; i++) {          /* slot 0 = S_lin(h), pinned */
        factor_slot *s = &I->slot[i];
        if (!s->valid) { victim = s; break; }
        if (!victim || s->used < victim->used) victim = s;
    }
    *rc = slot_build(I, victim, a0, a1, set, nset);
    if (*rc) return NULL;
    victim->used = ++I->clock;
    return victim;
}

/* ---- droppers -------------------------------------------------------------------- */

/* S(q) = { j : q[m] - q[c] < delta_s } (strict) for q = x - sigma y, as a sorted list. */
static int slack_set(const cat_integrator *I, const double *x, double sig, const double *y, int *out)
{
    const cat_system *S = I->sys;
    const int *dm = S->drop_m, *dc = S->drop_c;
    const double *ds = I->dsl;
    int j, k = 0;
    if (sig != 0.0) {
        for (j = 0; j < I->nd; j++)
            if ((x[dm[j]] - sig * y[dm[j]]) - (x[dc[j]] - sig * y[dc[j]]) < ds[j]) out[k++] = j;
    } else {
        for (j = 0; j < I->nd; j++)
            if (x[dm[j]] - x[dc[j]] < ds[j]) out[k++] = j;
    }
    return k;
}

static int same_set(const int *a, int na, const int *b, int nb)
{
    return na == nb && (na == 0 || memcmp(a, b, (size_t)na * sizeof *a) == 0);
}

/* ---- the history product and the end pass ------------------------------------------ */

/* The dense part of M u + C w: the diagonals swept, as local pointers.  (Locals matter:
 * the SSE2 store intrinsics may alias anything, so fields read through the integrator
 * would be reloaded at every row.) */
typedef struct {
    const double *M0, *C0;
    const double *Md[8], *Cd[8];
    int d[8], nD;
} product_t;

static void product_setup(const cat_integrator *I, product_t *P)
{
    int k;
    P->M0 = I->Mp;
    P->C0 = I->Cp;
    P->nD = I->nD;
    for (k = 0; k < I->nD && k < 8; k++) {
        P->d[k] = I->D[k];
        P->Md[k] = I->Mp + (size_t)I->D[k] * I->stride;
        P->Cd[k] = I->Cp + (size_t)I->D[k] * I->stride;
    }
}

/* Rows j, j+1 (u, w padded by b; a diagonal that is sparse in one matrix is zero in its
 * padded copy and handled by the entry lists).  ND is a compile-time count when inlined. */
CAT_INLINE v2d product_rows(const product_t *P, int ND, int j, const double *u, const double *w)
{
    v2d acc = v_add(v_mul(v_ld(P->M0 + j), v_ld(u + j)), v_mul(v_ld(P->C0 + j), v_ld(w + j)));
    int k;
    for (k = 0; k < ND; k++) {
        const int d = P->d[k];
        const double *Md = P->Md[k], *Cd = P->Cd[k];
        const v2d mu = v_add(v_mul(v_ld(Md + j), v_ld(u + j + d)), v_mul(v_ld(Md + j - d), v_ld(u + j - d)));
        const v2d cw = v_add(v_mul(v_ld(Cd + j), v_ld(w + j + d)), v_mul(v_ld(Cd + j - d), v_ld(w + j - d)));
        acc = v_add(acc, v_add(mu, cw));
    }
    return acc;
}

/* A single row (odd n): lane 0 of the two-row version, bit for bit. */
static double product_row(const product_t *P, int j, const double *u, const double *w)
{
    double acc = P->M0[j] * u[j] + P->C0[j] * w[j];
    int k;
    for (k = 0; k < P->nD; k++) {
        const int d = P->d[k];
        const double *Md = P->Md[k], *Cd = P->Cd[k];
        acc += (Md[j] * u[j + d] + Md[j - d] * u[j - d]) + (Cd[j] * w[j + d] + Cd[j - d] * w[j - d]);
    }
    return acc;
}

static void product_sparse(const cat_integrator *I, const double *u, const double *w, double *out)
{
    int k;
    for (k = 0; k < I->nMe; k++) {
        const entry_t *e = &I->Me[k];
        out[e->i] += e->v * u[e->j];
        out[e->j] += e->v * u[e->i];
    }
    for (k = 0; k < I->nCe; k++) {
        const entry_t *e = &I->Ce[k];
        out[e->i] += e->v * w[e->j];
        out[e->j] += e->v * w[e->i];
    }
}

/* out = M u + C w, u and w padded by b. */
static void history_product(const cat_integrator *I, const double *u, const double *w, double *out)
{
    const int n = I->n;
    product_t P;
    int j;
    product_setup(I, &P);
    for (j = 0; j + 1 < n; j += 2) v_st(out + j, product_rows(&P, P.nD, j, u, w));
    if (j < n) out[j] = product_row(&P, j, u, w);
    product_sparse(I, u, w, out);
}

typedef struct {
    v2d A, B, k2, k3, k4, k5, s;
} endc_t;

/* The sweep of the end pass for ND dense diagonals (compile-time when inlined). */
CAT_INLINE v2d end_sweep(const product_t *P, const int ND, int ne, int lag, const endc_t *K,
                         const double *x, const double *y, const double *Ucs, const double *Wcs,
                         double *q, double *U, double *W, double *R)
{
    const v2d zero = v_zero();
    v2d chk = zero;
    int i, j;
    for (i = 0; i < ne; i += 2) {
        const v2d X = v_ld(x + i);
        const v2d Q = y ? v_sub(X, v_mul(K->s, v_ld(y + i))) : X;
        const v2d Wo = v_ld(Wcs + i), Uo = v_ld(Ucs + i);
        v_st(q + i, Q);
        v_st(U + i, v_sub(v_sub(v_mul(K->A, Q), v_mul(K->k2, Wo)), v_mul(K->k3, Uo)));
        v_st(W + i, v_sub(v_sub(v_mul(K->B, Q), v_mul(K->k4, Wo)), v_mul(K->k5, Uo)));
        chk = v_add(chk, v_mul(Q, zero));
        j = i - lag;
        if (j >= 0) v_st(R + j, product_rows(P, ND, j, U, W));
    }
    return chk;
}

/* After a step with coefficients c (NULL: a static solution, v = a = 0) that used the
 * history (Ucs, Wcs): q+ = x - sig y (y NULL: q+ = x), the next regular step's u, w and
 * M u + C w, into qn, Un, Wn, Rn, in one sweep (the product lags the element-wise part by
 * the largest dense diagonal, so it reads u and w just written).  Returns 0, or 1 if q+
 * is not finite. */
static int end_pass(cat_integrator *I, const double *x, double sig, const double *y, const nm_coef *c,
                    const double *Ucs, const double *Wcs)
{
    const nm_coef *r = &I->cr;
    const int n = I->n, ne = n & ~1, lag = (I->Dmax + 1) & ~1;
    double A, B, k2, k3, k4, k5;
    double *q = I->qn, *U = I->Un, *W = I->Wn, *R = I->Rn;
    endc_t K;
    product_t P;
    v2d chk;
    int i, j;
    if (c) {
        A = r->a0 + r->a2 * c->a1 + r->a3 * c->a0;
        B = r->a1 + r->a4 * c->a1 + r->a5 * c->a0;
        k2 = r->a2; k3 = r->a3; k4 = r->a4; k5 = r->a5;
    } else {
        A = r->a0; B = r->a1;
        k2 = k3 = k4 = k5 = 0.0;
    }
    K.A = v_set1(A); K.B = v_set1(B); K.k2 = v_set1(k2); K.k3 = v_set1(k3); K.k4 = v_set1(k4);
    K.k5 = v_set1(k5); K.s = v_set1(sig);
    product_setup(I, &P);
    switch (P.nD) {
    case 0: chk = end_sweep(&P, 0, ne, lag, &K, x, y, Ucs, Wcs, q, U, W, R); break;
    case 1: chk = end_sweep(&P, 1, ne, lag, &K, x, y, Ucs, Wcs, q, U, W, R); break;
    case 2: chk = end_sweep(&P, 2, ne, lag, &K, x, y, Ucs, Wcs, q, U, W, R); break;
    default: chk = end_sweep(&P, P.nD, ne, lag, &K, x, y, Ucs, Wcs, q, U, W, R); break;
    }
    i = ne;
    if (i < n) {
        const double Q = y ? x[i] - sig * y[i] : x[i];
        q[i] = Q;
        U[i] = A * Q - k2 * Wcs[i] - k3 * Ucs[i];
        W[i] = B * Q - k4 * Wcs[i] - k5 * Ucs[i];
        chk = v_add(chk, v_set1(Q * 0.0));
    }
    if (v_lo(chk) != 0.0 || v_hi(chk) != 0.0) return 1;    /* NaN iff not finite */
    for (j = ne - lag < 0 ? 0 : ne - lag; j + 1 < n; j += 2) v_st(R + j, product_rows(&P, P.nD, j, U, W));
    if (j < n) R[j] = product_row(&P, j, U, W);
    product_sparse(I, U, W, R);
    return 0;
}

/* v and a of the current state, from q and the history that produced it. */
static void velocity_acceleration(const cat_integrator *I, double *v, double *a)
{
    const int n = I->n;
    int i;
    if (I->tag_static) {
        if (v) memset(v, 0, (size_t)n * sizeof *v);
        if (a) memset(a, 0, (size_t)n * sizeof *a);
        return;
    }
    for (i = 0; i < n; i++) {
        if (v) v[i] = I->tag.a1 * I->q[i] - I->Wp[i];
        if (a) a[i] = I->tag.a0 * I->q[i] - I->Up[i];
    }
}

/* ---- the iterations ---------------------------------------------------------------- */

/* MK: S_1 = {}; solve with the matrix corrected for S_i; S_{i+1} = S(q); stop when equal.
 * R already holds the loads.  Result q = *x - *sig * (*y); slack set in set_cur. */
static int iterate_mk(cat_integrator *I, const nm_coef *c, factor_slot *lin, double *R,
                      double **xo, double *sig, const double **yo, int *iters, int *ns)
{
    const cat_system *S = I->sys;
    const int mark = I->npatch;
    double *x = I->xa;
    int ncur = 0, it, rc = CAT_OK, k;
    for (it = 1; it <= I->p.max_iter; it++) {
        factor_slot *fs = lin;
        int nnew, *tmp;
        double sg;
        if (ncur && I->omk != 0.0) {
            fs = get_factor(I, c->a0, c->a1, I->set_cur, ncur, &rc);
            if (!fs) return rc;
            if (I->continuous)
                for (k = 0; k < ncur; k++) {
                    const int j = I->set_cur[k];
                    const double v = I->dkw[j] * I->dsl[j];
                    patch_add(I, R, S->drop_m[j], -v);
                    patch_add(I, R, S->drop_c[j], v);
                }
        }
        sg = slot_solve(I, fs, R, x);
        patch_revert(I, R, mark);
        nnew = slack_set(I, x, sg, fs->y, I->set_new);
        if (same_set(I->set_new, nnew, I->set_cur, ncur)) {
            *iters = it;
            *ns = ncur;
            *xo = x;
            *sig = sg;
            *yo = fs->y;
            return CAT_OK;
        }
        tmp = I->set_cur; I->set_cur = I->set_new; I->set_new = tmp;
        ncur = nnew;
    }
    return seterr(I, CAT_ERR_NOCONV, "MK: slack set not settled after %d iterations (%d slack droppers)",
                  I->p.max_iter, ncur);
}

/* MI: q^1 = S_lin^-1 rhs; q^{i+1} = S_lin^-1 (rhs + f_nl(q^i)).  Converged at i = 1 if
 * S(q^1) is empty, else at the first i >= 2 with max|q^i - q^(i-1)| <= tol.  The iterates
 * are formed explicitly (xa, xb alternate); the result is returned with sig = 0. */
static int iterate_mi(cat_integrator *I, factor_slot *lin, double *R, double **xo, double *sig,
                      const double **yo, int *iters, int *ns)
{
    const cat_system *S = I->sys;
    const int n = I->n, mark = I->npatch;
    const double *y = lin->y;
    double *x = I->xa, *prev = I->xb, *tmp, sg, diff = 0.0;
    int it, i, k, nset;
    sg = slot_solve(I, lin, R, x);
    nset = slack_set(I, x, sg, y, I->set_cur);
    if (nset == 0) {
        *iters = 1; *ns = 0; *xo = x; *sig = sg; *yo = y;
        return CAT_OK;
    }
    if (sg != 0.0) for (i = 0; i < n; i++) x[i] -= sg * y[i];
    for (it = 2; it <= I->p.max_iter; it++) {
        tmp = prev; prev = x; x = tmp;
        for (k = 0; k < nset; k++) {
            const int j = I->set_cur[k], m = S->drop_m[j], c = S->drop_c[j];
            const double delta = prev[m] - prev[c];
            const double amp = I->dkw[j] * (I->continuous ? delta - I->dsl[j] : delta);
            patch_add(I, R, m, amp);
            patch_add(I, R, c, -amp);
        }
        sg = slot_solve(I, lin, R, x);
        patch_revert(I, R, mark);
        diff = 0.0;
        for (i = 0; i < n; i++) {
            double d;
            x[i] -= sg * y[i];
            d = fabs(x[i] - prev[i]);
            diff = d > diff ? d : diff;
            if (d != d) diff = d;             /* keep a NaN visible */
        }
        nset = slack_set(I, x, 0.0, y, I->set_cur);
        if (diff != diff) break;
        if (diff <= I->p.tol) {
            *iters = it; *ns = nset; *xo = x; *sig = 0.0; *yo = NULL;
            return CAT_OK;
        }
    }
    if (diff != diff) return seterr(I, CAT_ERR_NONFINITE, "MI: iteration produced NaN");
    return seterr(I, CAT_ERR_NOCONV, "MI: not converged to %g m after %d iterations (last change %.3g m, "
                  "%d slack droppers)", I->p.tol, I->p.max_iter, diff, nset);
}

/* ---- dropper space: one banded solve per regular step ------------------------------
 *
 * With S = S_lin(h) + c g g^T, q1 = S^-1 rhs (the first MK/MI iterate), U = [b_j] and
 * W = diag((1-kappa) k_j):
 *   MK, slack set S:  q = q1 + Z_S phi,  phi = W_S (d - [cont] delta_s_S),
 *                     (I - G_SS W_S) d = delta1_S - [cont] G_SS W_S delta_s_S,
 *   MI:               q^{i+1} = q1 + Z f^i,  f^i = W (delta^i - [cont] delta_s) on S(q^i),
 * where Z = S^-1 U and G = U^T Z, and every delta over all droppers is delta1 + G (.).
 * This is the same iteration as the factorising path (the same iterates, to rounding), but
 * an iteration costs O(droppers) instead of a factorisation and a solve.  Z = Zb - y w^T
 * (Sherman-Morrison, Zb = B^-1 U, y = B^-1 g): the columns of Zb decay fast along the band
 * (a0 M dominates), so they are stored on windows cut at ZTHRESH of their maximum, far
 * below rounding.  If the windows would be large (long steps h), the path is not used. */

static void fast_free(cat_integrator *I)
{
    cat_mem_free(&I->alloc, I->zc); cat_mem_free(&I->alloc, I->zpool); cat_mem_free(&I->alloc, I->gpool); cat_mem_free(&I->alloc, I->ey);
    cat_mem_free(&I->alloc, I->d1); cat_mem_free(&I->alloc, I->dall); cat_mem_free(&I->alloc, I->phi); cat_mem_free(&I->alloc, I->fa); cat_mem_free(&I->alloc, I->fb); cat_mem_free(&I->alloc, I->sm); cat_mem_free(&I->alloc, I->srhs);
    cat_mem_free(&I->alloc, I->piv); cat_mem_free(&I->alloc, I->ivl); cat_mem_free(&I->alloc, I->acc); cat_mem_free(&I->alloc, I->yblk);
    cat_mem_free(&I->alloc, I->sA); cat_mem_free(&I->alloc, I->sB); cat_mem_free(&I->alloc, I->sP); cat_mem_free(&I->alloc, I->sU);
    I->zc = NULL; I->zpool = I->gpool = I->ey = NULL;
    I->fast = 0;
}

static int fast_setup(cat_integrator *I)
{
    const cat_system *S = I->sys;
    const int n = I->n, nd = I->nd;
    factor_slot *s0 = &I->slot[0];
    size_t zcap = 0, zlen = 0, gcap = 0, glen = 0, zlimit = 64u * (size_t)n + 100000u;
    double *r = I->xb, *z = I->xa;
    int k, i, j;
    I->fast = 0;
    if (nd == 0 || I->omk == 0.0) return 0;      /* nothing to correct */
    I->zc = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof *I->zc);
    I->ey = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof *I->ey);
    I->d1 = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(double)); I->dall = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(double));
    I->phi = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(double));
    I->fa = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(double)); I->fb = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(double));
    I->sm = cat_mem_calloc(&I->alloc, (size_t)FAST_CAP * FAST_CAP, sizeof(double)); I->srhs = cat_mem_calloc(&I->alloc, FAST_CAP, sizeof(double));
    I->piv = cat_mem_calloc(&I->alloc, FAST_CAP, sizeof(int)); I->ivl = cat_mem_calloc(&I->alloc, 2 * (size_t)nd, sizeof(int));
    I->acc = cat_mem_calloc(&I->alloc, (size_t)n, sizeof(double));
    I->sA = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(int)); I->sB = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(int));
    I->sP = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(int)); I->sU = cat_mem_calloc(&I->alloc, (size_t)nd, sizeof(int));
    I->nyblk = (n + YBLK - 1) / YBLK;
    I->yblk = cat_mem_calloc(&I->alloc, (size_t)I->nyblk, sizeof(double));
    if (!I->zc || !I->ey || !I->d1 || !I->dall || !I->phi || !I->fa || !I->fb || !I->sm || !I->srhs
        || !I->piv || !I->ivl || !I->acc || !I->yblk || !I->sA || !I->sB || !I->sP || !I->sU) return 1;
    memset(r, 0, (size_t)n * sizeof *r);
    for (k = 0; k < nd; k++) {
        zcol_t *c = &I->zc[k];
        const int m = S->drop_m[k], cc = S->drop_c[k];
        double zmax = 0.0;
        int lo = n, hi = 0;
        r[m] = 1.0; r[cc] = -1.0;
        cat_tw_solve(&s0->fac, r, z, NULL);
        r[m] = 0.0; r[cc] = 0.0;
        for (i = 0; i < n; i++) if (fabs(z[i]) > zmax) zmax = fabs(z[i]);
        for (i = 0; i < n; i++) if (fabs(z[i]) > ZTHRESH * zmax) { if (i < lo) lo = i; hi = i + 1; }
        if (hi <= lo) { lo = m < cc ? m : cc; hi = lo + 1; }
        if (zlen + (size_t)(hi - lo) > zlimit) return 0;     /* windows too wide: factorising path */
        if (zlen + (size_t)(hi - lo) > zcap) {
            double *np;
            zcap = 2 * (zlen + (size_t)(hi - lo)) + 1024;
            np = cat_mem_grow(&I->alloc, I->zpool, zlen * sizeof *np, zcap * sizeof *np);
            if (!np) return 1;
            I->zpool = np;
        }
        c->lo = lo; c->len = hi - lo;
        memcpy(I->zpool + zlen, z + lo, (size_t)c->len * sizeof *z);
        c->zoff = zlen;
        zlen += (size_t)c->len;
        c->h = 0.0;
        for (i = lo; i < hi; i++) c->h += S->g[i] * z[i];
        /* Gb_jk = b_j^T z_k (z_k zero outside its window) */
        {
            int jlo = -1, jhi = -1;
            for (j = 0; j < nd; j++) {
                const int mj = S->drop_m[j], cj = S->drop_c[j];
                const double zm = (mj >= lo && mj < hi) ? z[mj] : 0.0, zc = (cj >= lo && cj < hi) ? z[cj] : 0.0;
                if (zm - zc != 0.0) { if (jlo < 0) jlo = j; jhi = j + 1; }
            }
            if (jlo < 0) jlo = jhi = k;
            c->jlo = jlo; c->jlen = jhi - jlo;
            if (glen + (size_t)c->jlen > gcap) {
                double *np;
                gcap = 2 * (glen + (size_t)c->jlen) + 1024;
                np = cat_mem_grow(&I->alloc, I->gpool, glen * sizeof *np, gcap * sizeof *np);
                if (!np) return 1;
                I->gpool = np;
            }
            for (j = jlo; j < jhi; j++) {
                const int mj = S->drop_m[j], cj = S->drop_c[j];
                const double zm = (mj >= lo && mj < hi) ? z[mj] : 0.0, zc = (cj >= lo && cj < hi) ? z[cj] : 0.0;
                I->gpool[glen + (size_t)(j - jlo)] = zm - zc;
            }
            c->goff = glen;
            glen += (size_t)c->jlen;
        }
    }
    for (k = 0; k < nd; k++) {
        I->zc[k].z = I->zpool + I->zc[k].zoff;
        I->zc[k].G = I->gpool + I->zc[k].goff;
    }
    for (j = 0; j < nd; j++)
        I->ey[j] = I->has_ea ? s0->y[S->drop_m[j]] - s0->y[S->drop_c[j]] : 0.0;
    for (k = 0; k < I->nyblk; k++) {
        double mx = 0.0;
        for (i = k * YBLK; i < n && i < (k + 1) * YBLK; i++)
            if (I->has_ea && fabs(s0->y[i]) > mx) mx = fabs(s0->y[i]);
        I->yblk[k] = mx;
    }
    I->fast = 1;
    return 0;
}

/* max |y_i| over i in [a, b) (block maxima plus the partial blocks) */
static double ymax_range(const cat_integrator *I, int a, int b)
{
    const double *y = I->slot[0].y;
    double mx = 0.0;
    int i;
    while (a < b && a % YBLK) { if (fabs(y[a]) > mx) mx = fabs(y[a]); a++; }
    while (a + YBLK <= b) { if (I->yblk[a / YBLK] > mx) mx = I->yblk[a / YBLK]; a += YBLK; }
    for (i = a; i < b; i++) if (fabs(y[i]) > mx) mx = fabs(y[i]);
    return mx;
}

/* delta_all = delta1 + G f over the support list (f given on droppers). */
static void fast_delta(cat_integrator *I, const double *f, const int *sup, int nsup, double *out)
{
    const int nd = I->nd;
    double tau = 0.0;
    int a, j;
    memcpy(out, I->d1, (size_t)nd * sizeof *out);
    for (a = 0; a < nsup; a++) {
        const int k = sup[a];
        const zcol_t *c = &I->zc[k];
        for (j = 0; j < c->jlen; j++) out[c->jlo + j] += f[k] * c->G[j];
        tau += c->h * f[k];
    }
    if (I->has_ea) {
        tau *= I->slot[0].smc;
        for (j = 0; j < nd; j++) out[j] -= I->ey[j] * tau;
    }
}

/* x += sum_k f_k zb_k over the windows; returns the extra sigma: smc sum_k h_k f_k. */
static double fast_materialise(cat_integrator *I, double *x, const double *f, const int *sup, int nsup)
{
    double tau = 0.0;
    int a, i;
    for (a = 0; a < nsup; a++) {
        const zcol_t *c = &I->zc[sup[a]];
        const double fk = f[sup[a]];
        for (i = 0; i < c->len; i++) x[c->lo + i] += fk * c->z[i];
        tau += c->h * fk;
    }
    return I->has_ea ? I->slot[0].smc * tau : 0.0;
}

/* max over all DOFs of |Z df| (df on droppers, non-zero only on sup) */
static double fast_dq_max(cat_integrator *I, const double *df, const int *sup, int nsup)
{
    const double *y = I->slot[0].y;
    double *acc = I->acc, tau = 0.0, mx = 0.0;
    int *iv = I->ivl, ni = 0, a, i, k, cur;
    for (a = 0; a < nsup; a++) {
        const zcol_t *c = &I->zc[sup[a]];
        const double fk = df[sup[a]];
        if (fk == 0.0) continue;
        for (i = 0; i < c->len; i++) acc[c->lo + i] += fk * c->z[i];
        tau += c->h * fk;
        /* keep the intervals sorted by start (insertion: they arrive nearly sorted) */
        for (k = ni; k > 0 && iv[2 * (k - 1)] > c->lo; k--) { iv[2 * k] = iv[2 * k - 2]; iv[2 * k + 1] = iv[2 * k - 1]; }
        iv[2 * k] = c->lo; iv[2 * k + 1] = c->lo + c->len;
        ni++;
    }
    tau = I->has_ea ? I->slot[0].smc * tau : 0.0;
    cur = 0;                                     /* end of the covered part so far */
    for (k = 0; k < ni; k++) {
        int lo = iv[2 * k], hi = iv[2 * k + 1];
        if (tau != 0.0 && lo > cur) { const double m = fabs(tau) * ymax_range(I, cur, lo); if (m > mx || m != m) mx = m; }
        if (lo < cur) lo = cur;
        for (i = lo; i < hi; i++) {
            const double d = fabs(acc[i] - tau * y[i]);
            if (d > mx || d != d) mx = d;
            acc[i] = 0.0;
        }
        if (hi > cur) cur = hi;
    }
    if (tau != 0.0 && cur < I->n) { const double m = fabs(tau) * ymax_range(I, cur, I->n); if (m > mx || m != m) mx = m; }
    return mx;
}

static int slack_from_delta(const cat_integrator *I, const double *delta, int *out)
{
    int j, k = 0;
    for (j = 0; j < I->nd; j++) if (delta[j] < I->dsl[j]) out[k++] = j;
    return k;
}

/* Solve the r x r system in place (partial pivoting).  Returns 0, or 1 if a pivot is tiny
 * against the matrix scale (then the factorising path decides). */
static int small_solve(double *A, double *rhs, int *piv, int r)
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

/* G_jk = Gb_jk - e_j smc h_k */
static double gop(const cat_integrator *I, int j, int k)
{
    const zcol_t *c = &I->zc[k];
    const double gb = (j >= c->jlo && j < c->jlo + c->jlen) ? c->G[j - c->jlo] : 0.0;
    return I->has_ea ? gb - I->ey[j] * I->slot[0].smc * c->h : gb;
}

#define FAST_FALLBACK (-1)

/* MK in dropper space.  x, *sig: the first iterate (q1 = x - sig y) on entry, the result
 * on exit.  Returns CAT_OK, an error, or FAST_FALLBACK. */
static int fast_mk(cat_integrator *I, double *x, double *sig, int *iters, int *ns)
{
    const cat_system *S = I->sys;
    const int nd = I->nd;
    const double *y = I->slot[0].y;
    int ncur, it, a, b2, *tmp;
    for (a = 0; a < nd; a++) {
        const int m = S->drop_m[a], c = S->drop_c[a];
        I->d1[a] = *sig != 0.0 ? (x[m] - *sig * y[m]) - (x[c] - *sig * y[c]) : x[m] - x[c];
    }
    ncur = slack_from_delta(I, I->d1, I->set_cur);
    if (ncur == 0) { *iters = 1; *ns = 0; return CAT_OK; }
    for (it = 2; it <= I->p.max_iter; it++) {
        const int r = ncur;
        const int *Sset = I->set_cur;
        int nnew;
        if (r > FAST_CAP) return FAST_FALLBACK;
        for (a = 0; a < r; a++) {
            double t = I->d1[Sset[a]];
            for (b2 = 0; b2 < r; b2++) {
                const double gw = gop(I, Sset[a], Sset[b2]) * I->dkw[Sset[b2]];
                I->sm[a * r + b2] = (a == b2 ? 1.0 : 0.0) - gw;
                if (I->continuous) t -= gw * I->dsl[Sset[b2]];
            }
            I->srhs[a] = t;
        }
        if (small_solve(I->sm, I->srhs, I->piv, r)) return FAST_FALLBACK;
        for (a = 0; a < r; a++) {
            const int k = Sset[a];
            I->phi[k] = I->dkw[k] * (I->continuous ? I->srhs[a] - I->dsl[k] : I->srhs[a]);
        }
        fast_delta(I, I->phi, Sset, r, I->dall);
        nnew = slack_from_delta(I, I->dall, I->set_new);
        if (same_set(I->set_new, nnew, Sset, r)) {
            *sig += fast_materialise(I, x, I->phi, Sset, r);
            for (a = 0; a < r; a++) I->phi[Sset[a]] = 0.0;
            *iters = it;
            *ns = r;
            return CAT_OK;
        }
        for (a = 0; a < r; a++) I->phi[Sset[a]] = 0.0;
        tmp = I->set_cur; I->set_cur = I->set_new; I->set_new = tmp;
        ncur = nnew;
    }
    return seterr(I, CAT_ERR_NOCONV, "MK: slack set not settled after %d iterations (%d slack droppers)",
                  I->p.max_iter, ncur);
}

/* MI in dropper space (same contract as fast_mk).  fa, fb and phi are all-zero on entry
 * and on every exit (only their supports are touched). */
static int fast_mi(cat_integrator *I, double *x, double *sig, int *iters, int *ns)
{
    const cat_system *S = I->sys;
    const int nd = I->nd;
    const double *y = I->slot[0].y;
    double *fprev = I->fa, *fcur = I->fb, *tf, diff = 0.0;
    int *sA = I->sA, *sB = I->sB, *sP = I->sP, *sU = I->sU, *ti;
    int nA, nB = 0, nP = 0, nU, it, a, rc;
    for (a = 0; a < nd; a++) {
        const int m = S->drop_m[a], c = S->drop_c[a];
        I->d1[a] = *sig != 0.0 ? (x[m] - *sig * y[m]) - (x[c] - *sig * y[c]) : x[m] - x[c];
    }
    nA = slack_from_delta(I, I->d1, sA);                  /* S(q^1) */
    if (nA == 0) { *iters = 1; *ns = 0; return CAT_OK; }
    for (a = 0; a < nA; a++) {                            /* f^1 on S(q^1) */
        const int k = sA[a];
        fcur[k] = I->dkw[k] * (I->continuous ? I->d1[k] - I->dsl[k] : I->d1[k]);
    }
    rc = CAT_ERR_NOCONV;
    for (it = 2; it <= I->p.max_iter; it++) {
        /* q^it = q1 + Z fcur; diff = max |q^it - q^(it-1)| = max |Z (fcur - fprev)| */
        int ia = 0, ip = 0;
        nU = 0;
        while (ia < nA || ip < nP) {                       /* sU = sA u sP (sorted) */
            if (ip >= nP || (ia < nA && sA[ia] < sP[ip])) sU[nU++] = sA[ia++];
            else if (ia >= nA || sP[ip] < sA[ia]) sU[nU++] = sP[ip++];
            else { sU[nU++] = sA[ia++]; ip++; }
        }
        for (a = 0; a < nU; a++) I->phi[sU[a]] = fcur[sU[a]] - fprev[sU[a]];
        diff = fast_dq_max(I, I->phi, sU, nU);
        for (a = 0; a < nU; a++) I->phi[sU[a]] = 0.0;
        if (diff != diff) { rc = CAT_ERR_NONFINITE; break; }
        fast_delta(I, fcur, sA, nA, I->dall);              /* delta(q^it) */
        nB = slack_from_delta(I, I->dall, sB);             /* S(q^it) */
        if (diff <= I->p.tol) {
            *sig += fast_materialise(I, x, fcur, sA, nA);
            for (a = 0; a < nA; a++) fcur[sA[a]] = 0.0;
            for (a = 0; a < nP; a++) fprev[sP[a]] = 0.0;
            if (nB) memcpy(I->set_cur, sB, (size_t)nB * sizeof *sB);
            *iters = it;
            *ns = nB;
            return CAT_OK;
        }
        /* next: fprev <- fcur (support sA), fcur <- f(delta(q^it)) on sB */
        for (a = 0; a < nP; a++) fprev[sP[a]] = 0.0;
        tf = fprev; fprev = fcur; fcur = tf;
        for (a = 0; a < nB; a++) {
            const int k = sB[a];
            fcur[k] = I->dkw[k] * (I->continuous ? I->dall[k] - I->dsl[k] : I->dall[k]);
        }
        ti = sP; sP = sA; sA = sB; sB = ti;
        nP = nA; nA = nB;
    }
    for (a = 0; a < nA; a++) fcur[sA[a]] = 0.0;
    for (a = 0; a < nP; a++) fprev[sP[a]] = 0.0;
    if (rc == CAT_ERR_NONFINITE) return seterr(I, rc, "MI: iteration produced NaN");
    return seterr(I, CAT_ERR_NOCONV, "MI: not converged to %g m after %d iterations (last change %.3g m, "
                  "%d slack droppers)", I->p.tol, I->p.max_iter, diff, nB);
}

/* ---- loads and interpolation ------------------------------------------------------- */

/* Element and weights of the contact wire at x, exactly as CatenarySystem.wire_interpolation:
 * e = min(#{x_i <= x} - 1, m - 2), t = (x - x_e)/(x_{e+1} - x_e), weights (1 - t, t). */
static int locate(const cat_system *S, double x, int *e, double *t)
{
    const double *xs = S->wire_x;
    int lo = 0, hi = S->n_wire;                  /* count of xs <= x in [lo, hi] */
    if (!(x >= xs[0] && x <= xs[S->n_wire - 1])) return 0;
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (xs[mid] <= x) lo = mid + 1; else hi = mid;
    }
    *e = lo - 1 < S->n_wire - 2 ? lo - 1 : S->n_wire - 2;
    *t = (x - xs[*e]) / (xs[*e + 1] - xs[*e]);
    return 1;
}

static int set_loads(cat_integrator *I, const double *F, const double *x)
{
    const cat_system *S = I->sys;
    int J, e;
    double t;
    if (I->p.n_loads > 0 && (!F || !x)) return seterr(I, CAT_ERR_ARG, "null load arrays");
    for (J = 0; J < I->p.n_loads; J++) {
        if (!isfinite(F[J])) return seterr(I, CAT_ERR_ARG, "load %d: force is not finite", J);
        if (!locate(S, x[J], &e, &t))
            return seterr(I, CAT_ERR_ARG, "load %d: position %.17g m is outside the contact wire [%.17g, %.17g] m",
                          J, x[J], S->wire_x[0], S->wire_x[S->n_wire - 1]);
        I->ld_d[2 * J] = S->wire_dof[e];
        I->ld_d[2 * J + 1] = S->wire_dof[e + 1];
        I->ld_w[2 * J] = 1.0 - t;
        I->ld_w[2 * J + 1] = t;
    }
    return CAT_OK;
}

static void patch_loads(cat_integrator *I, const double *F, double *R)
{
    int J, k;
    for (J = 0; J < I->p.n_loads; J++)
        for (k = 0; k < 2; k++) {
            const int d = I->ld_d[2 * J + k];
            if (d >= 0) patch_add(I, R, d, F[J] * I->ld_w[2 * J + k]);
        }
}

/* ---- one sub-step ---------------------------------------------------------------- */

static void rotate(double **p, double **c, double **nw, double **x, int irregular)
{
    double *op = *p, *oc = *c;
    if (!irregular) { *p = oc; *c = *nw; *nw = op; }
    else { *p = *x; *c = *nw; *x = op; *nw = oc; }
}

/* One Newmark sub-step with coefficients c (regular: the pinned S_lin(h) and the prepared
 * history; irregular: a shorter sub-step, history formed from v and a).  On failure the
 * state is untouched (only qn/Un/Wn/Rn/Ux/Wx/Rx and workspaces are written). */
static int substep(cat_integrator *I, const nm_coef *c, factor_slot *lin, int irregular,
                   const double *F, int *iters)
{
    double *R = irregular ? I->Rx : I->R, *x, sg;
    const double *Ucs = irregular ? I->Ux : I->Uc, *Wcs = irregular ? I->Wx : I->Wc, *y;
    int rc, ns = 0, it = 0;
    double *tmp;
    if (irregular) {
        /* u, w for coefficients c from v, a of the state */
        const int n = I->n;
        int i;
        velocity_acceleration(I, I->vbuf, I->abuf);
        for (i = 0; i < n; i++) {
            I->Ux[i] = c->a0 * I->q[i] + c->a2 * I->vbuf[i] + c->a3 * I->abuf[i];
            I->Wx[i] = c->a1 * I->q[i] + c->a4 * I->vbuf[i] + c->a5 * I->abuf[i];
        }
        history_product(I, I->Ux, I->Wx, I->Rx);
    }
    patch_loads(I, F, R);
    rc = FAST_FALLBACK;
    if (!irregular && (I->fast || I->omk == 0.0)) {
        /* one solve; the dropper iteration in dropper space */
        sg = slot_solve(I, lin, R, I->xa);
        patch_revert(I, R, 0);
        x = I->xa;
        y = lin->y;
        if (I->omk == 0.0) {
            /* kappa = 1: the corrections vanish, every iterate equals q1 bit for bit; MK and
             * MI then stop at iteration 2 (1 if nothing is slack) */
            ns = slack_set(I, x, sg, y, I->set_cur);
            it = ns ? 2 : 1;
            rc = CAT_OK;
            if (it > I->p.max_iter)
                rc = seterr(I, CAT_ERR_NOCONV, "%s: not converged after %d iterations (%d slack droppers)",
                            I->p.algorithm == CAT_ALG_MK ? "MK" : "MI", I->p.max_iter, ns);
        } else if (I->p.algorithm == CAT_ALG_MK) rc = fast_mk(I, x, &sg, &it, &ns);
        else rc = fast_mi(I, x, &sg, &it, &ns);
        if (rc == FAST_FALLBACK) { patch_loads(I, F, R); I->n_fallback++; }
    }
    if (rc == FAST_FALLBACK) {
        if (I->p.algorithm == CAT_ALG_MK) rc = iterate_mk(I, c, lin, R, &x, &sg, &y, &it, &ns);
        else rc = iterate_mi(I, lin, R, &x, &sg, &y, &it, &ns);
        patch_revert(I, R, 0);
    }
    if (rc) return rc;
    if (end_pass(I, x, sg, y, c, Ucs, Wcs))
        return seterr(I, CAT_ERR_NONFINITE, "step produced non-finite displacements");
    tmp = I->q; I->q = I->qn; I->qn = tmp;
    rotate(&I->Up, &I->Uc, &I->Un, &I->Ux, irregular);
    rotate(&I->Wp, &I->Wc, &I->Wn, &I->Wx, irregular);
    tmp = I->R; I->R = I->Rn; I->Rn = tmp;
    I->tag_static = 0;
    I->tag = *c;
    I->t += c->h;
    I->nslack = ns;
    if (ns) memcpy(I->slack, I->set_cur, (size_t)ns * sizeof *I->slack);
    *iters = it;
    return CAT_OK;
}

/* Recompute the derived history (Uc, Wc, R) from the state (q, Up, Wp, tag): after a
 * restore or rollback.  Same arithmetic as the end pass that produced it: bit-identical. */
static void rederive(cat_integrator *I)
{
    double *tmp;
    end_pass(I, I->q, 0.0, NULL, I->tag_static ? NULL : &I->tag, I->Up, I->Wp);
    tmp = I->Uc; I->Uc = I->Un; I->Un = tmp;
    tmp = I->Wc; I->Wc = I->Wn; I->Wn = tmp;
    tmp = I->R; I->R = I->Rn; I->Rn = tmp;
}

/* ---- public API ------------------------------------------------------------------- */

void cat_integrator_free(cat_integrator *I)
{
    int i, b;
    if (!I) return;
    b = I->b;
    if (I->Mp) cat_mem_free(&I->alloc, I->Mp - b);
    if (I->Cp) cat_mem_free(&I->alloc, I->Cp - b);
    cat_mem_free(&I->alloc, I->D); cat_mem_free(&I->alloc, I->Me); cat_mem_free(&I->alloc, I->Ce);
    cat_mem_free(&I->alloc, I->dsl); cat_mem_free(&I->alloc, I->dkw); cat_mem_free(&I->alloc, I->band);
    cat_mem_free(&I->alloc, I->q); cat_mem_free(&I->alloc, I->qn);
    free_padded(I, I->Up, b); free_padded(I, I->Uc, b); free_padded(I, I->Un, b); free_padded(I, I->Ux, b);
    free_padded(I, I->Wp, b); free_padded(I, I->Wc, b); free_padded(I, I->Wn, b); free_padded(I, I->Wx, b);
    cat_mem_free(&I->alloc, I->R); cat_mem_free(&I->alloc, I->Rn); cat_mem_free(&I->alloc, I->Rx);
    cat_mem_free(&I->alloc, I->qs); cat_mem_free(&I->alloc, I->Ups); cat_mem_free(&I->alloc, I->Wps); cat_mem_free(&I->alloc, I->slack_s);
    cat_mem_free(&I->alloc, I->xa); cat_mem_free(&I->alloc, I->xb); cat_mem_free(&I->alloc, I->vbuf); cat_mem_free(&I->alloc, I->abuf);
    cat_mem_free(&I->alloc, I->slack); cat_mem_free(&I->alloc, I->set_cur); cat_mem_free(&I->alloc, I->set_new);
    cat_mem_free(&I->alloc, I->ld_d); cat_mem_free(&I->alloc, I->ld_w); cat_mem_free(&I->alloc, I->patch);
    for (i = 0; i < NSLOT; i++) {
        cat_mem_free(&I->alloc, I->slot[i].set); cat_mem_free(&I->alloc, I->slot[i].y);
        cat_tw_free(&I->slot[i].fac);
    }
    fast_free(I);
    {
        const cat_allocator a = I->alloc;
        cat_mem_free(&a, I);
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

/* Split the off-diagonals of M and C into swept diagonals (dense enough in either
 * matrix; at most 8) and sparse entry lists (the rest).  Padded copies hold diagonal 0 and
 * the swept diagonals; everything else in them is zero. */
static int setup_product(cat_integrator *I)
{
    const cat_system *S = I->sys;
    const int n = I->n, b = I->b;
    const size_t st = I->stride;
    const double *A[2];
    double *P[2];
    entry_t *E[2];
    int ne[2] = {0, 0}, d, j, m, cnt[2] = {0, 0};
    A[0] = S->M; A[1] = S->C;
    for (m = 0; m < 2; m++) {
        double *p = cat_mem_calloc(&I->alloc, (size_t)(b + 1) * st, sizeof *p);
        if (!p) return 1;
        P[m] = p + b;
        if (m == 0) I->Mp = P[m]; else I->Cp = P[m];
        memcpy(P[m], A[m], (size_t)n * sizeof(double));
        for (d = 1; d <= b; d++)
            for (j = 0; j < n - d; j++) if (A[m][(size_t)d * n + j] != 0.0) cnt[m]++;
        E[m] = cat_mem_calloc(&I->alloc, (size_t)cnt[m], sizeof(entry_t));
        if (!E[m]) return 1;
        if (m == 0) I->Me = E[m]; else I->Ce = E[m];
    }
    I->D = cat_mem_calloc(&I->alloc, 8, sizeof *I->D);
    if (!I->D) return 1;
    for (d = 1; d <= b; d++) {
        int nz[2] = {0, 0}, dense = 0;
        for (m = 0; m < 2; m++) {
            for (j = 0; j < n - d; j++) if (A[m][(size_t)d * n + j] != 0.0) nz[m]++;
            if (8 * nz[m] > n - d) dense = 1;
        }
        if (nz[0] + nz[1] == 0) continue;
        if (dense && I->nD < 8) {
            for (m = 0; m < 2; m++)
                memcpy(P[m] + (size_t)d * st, A[m] + (size_t)d * n, (size_t)(n - d) * sizeof(double));
            I->D[I->nD++] = d;
            I->Dmax = d;
        } else {
            for (m = 0; m < 2; m++)
                for (j = 0; j < n - d; j++)
                    if (A[m][(size_t)d * n + j] != 0.0) {
                        E[m][ne[m]].i = j + d;
                        E[m][ne[m]].j = j;
                        E[m][ne[m]].v = A[m][(size_t)d * n + j];
                        ne[m]++;
                    }
        }
    }
    I->nMe = ne[0];
    I->nCe = ne[1];
    return 0;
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
    size_t st;
    if (out) *out = NULL;
    if (err && errlen) err[0] = '\0';
    if (!S || !p || !out) { cat_fmt_err(err, errlen, "null argument"); return CAT_ERR_ARG; }
    if (!check_params(p, err, errlen)) return CAT_ERR_ARG;
    I = cat_mem_calloc(alloc, 1, sizeof *I);
    if (!I) { cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
    if (alloc) I->alloc = *alloc;
    I->sys = S;
    I->p = *p;
    n = I->n = S->n;
    b = I->b = S->b;
    nd = I->nd = S->n_drop;
    st = I->stride = (size_t)n + 2u * (size_t)b;
    I->cr = coef_of(p->h, p->beta, p->gamma);
    I->omk = 1.0 - p->kappa;
    I->continuous = p->law == CAT_LAW_CONTINUOUS;
    I->has_ea = S->ea_c != 0.0;

#define ALLOC(ptr, cnt) do { (ptr) = cat_mem_calloc(&I->alloc, (size_t)(cnt), sizeof *(ptr)); if (!(ptr)) goto nomem; } while (0)
#define ALLOCP(ptr) do { (ptr) = new_padded(I, st, b); if (!(ptr)) goto nomem; } while (0)
    if (setup_product(I)) goto nomem;
    ALLOC(I->dsl, nd); ALLOC(I->dkw, nd);
    for (i = 0; i < nd; i++) {
        I->dsl[i] = -S->drop_R0[i] / S->drop_k[i];
        I->dkw[i] = I->omk * S->drop_k[i];
    }
    ALLOC(I->band, (size_t)(b + 1) * (size_t)n);
    ALLOC(I->q, n); ALLOC(I->qn, n);
    ALLOCP(I->Up); ALLOCP(I->Uc); ALLOCP(I->Un); ALLOCP(I->Ux);
    ALLOCP(I->Wp); ALLOCP(I->Wc); ALLOCP(I->Wn); ALLOCP(I->Wx);
    ALLOC(I->R, n); ALLOC(I->Rn, n); ALLOC(I->Rx, n);
    ALLOC(I->qs, n); ALLOC(I->Ups, n); ALLOC(I->Wps, n); ALLOC(I->slack_s, nd);
    ALLOC(I->xa, n); ALLOC(I->xb, n); ALLOC(I->vbuf, n); ALLOC(I->abuf, n);
    ALLOC(I->slack, nd); ALLOC(I->set_cur, nd); ALLOC(I->set_new, nd);
    ALLOC(I->ld_d, 2 * (size_t)p->n_loads); ALLOC(I->ld_w, 2 * (size_t)p->n_loads);
    ALLOC(I->patch, 2 * (size_t)p->n_loads + 2 * (size_t)nd + 4);
    for (i = 0; i < NSLOT; i++) {
        ALLOC(I->slot[i].set, nd);
        ALLOC(I->slot[i].y, n);
        if (cat_tw_alloc(&I->slot[i].fac, n, b, &I->alloc)) goto nomem;
    }
#undef ALLOC
#undef ALLOCP
    rc = slot_build(I, &I->slot[0], I->cr.a0, I->cr.a1, NULL, 0);
    if (rc) {
        cat_fmt_err(err, errlen, "S_lin(h): %s", I->err);
        cat_integrator_free(I);
        return rc;
    }
    I->slot[0].used = ~0ull;
    if (fast_setup(I)) goto nomem;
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
    const size_t nb = (size_t)I->n * sizeof(double);
    memset(I->q, 0, nb);
    memset(I->Up, 0, nb); memset(I->Wp, 0, nb);
    I->tag_static = 1;
    rederive(I);
    I->t = t0;
    I->nslack = 0;
    I->last_iter = 0;
    I->total_iter = I->total_sub = 0;
    I->err[0] = '\0';
}

int cat_static(cat_integrator *I, const double *F, const double *x)
{
    const int n = I->n;
    int rc, it = 0, ns = 0;
    factor_slot *lin;
    nm_coef c;
    double *xs, sg, *tmp;
    const double *y;
    I->err[0] = '\0';
    if ((rc = set_loads(I, F, x)) != 0) return rc;
    memset(&c, 0, sizeof c);                 /* a0 = a1 = 0: K (+ c g g^T) */
    memset(I->Rx, 0, (size_t)n * sizeof(double));
    patch_loads(I, F, I->Rx);
    I->npatch = 0;                           /* Rx is scratch: keep the loads in it */
    lin = get_factor(I, 0.0, 0.0, NULL, 0, &rc);
    if (!lin) return rc;
    rc = iterate_mk(I, &c, lin, I->Rx, &xs, &sg, &y, &it, &ns);   /* static: always MK (spec) */
    if (rc) return rc;
    if (end_pass(I, xs, sg, y, NULL, I->Uc, I->Wc))
        return seterr(I, CAT_ERR_NONFINITE, "static solution is not finite");
    tmp = I->q; I->q = I->qn; I->qn = tmp;
    tmp = I->Uc; I->Uc = I->Un; I->Un = tmp;
    tmp = I->Wc; I->Wc = I->Wn; I->Wn = tmp;
    tmp = I->R; I->R = I->Rn; I->Rn = tmp;
    I->tag_static = 1;
    I->nslack = ns;
    if (ns) memcpy(I->slack, I->set_cur, (size_t)ns * sizeof *I->slack);
    I->last_iter = it;
    I->total_iter += it;
    return CAT_OK;
}

int cat_step(cat_integrator *I, double dt, const double *F, const double *x)
{
    const double h = I->p.h;
    const size_t nb = (size_t)I->n * sizeof(double);
    double ratio, rest, t_save;
    long long n_full, k, nsub, sum_it = 0;
    int rc, worst = 0, extra, ns_save;
    nm_coef cr;

    I->err[0] = '\0';
    if (!(dt > 0.0) || !isfinite(dt)) return seterr(I, CAT_ERR_ARG, "step size dt = %g must be > 0", dt);
    ratio = dt / h;
    if (ratio > 1e12) return seterr(I, CAT_ERR_ARG, "dt = %g is more than 1e12 sub-steps of h = %g", dt, h);
    if ((rc = set_loads(I, F, x)) != 0) return rc;
    /* identical to CatenaryIntegrator.step: a shorter last sub-step for the rest */
    n_full = (long long)floor(ratio + 1e-9);
    rest = dt - (double)n_full * h;
    extra = rest > 1e-9 * h;
    nsub = n_full + extra;
    if (nsub == 0) { I->last_iter = 0; return CAT_OK; }
    if (extra) cr = coef_of(rest, I->p.beta, I->p.gamma);
    else memset(&cr, 0, sizeof cr);

    t_save = I->t;
    ns_save = I->nslack;
    if (nsub > 1) {
        /* rollback copy: a failure after a successful sub-step must restore the call's start */
        memcpy(I->qs, I->q, nb); memcpy(I->Ups, I->Up, nb); memcpy(I->Wps, I->Wp, nb);
        I->tag_static_s = I->tag_static;
        I->tag_s = I->tag;
        if (ns_save) memcpy(I->slack_s, I->slack, (size_t)ns_save * sizeof *I->slack);
    }
    for (k = 0; k < nsub; k++) {
        int it = 0;
        factor_slot *lin;
        const int irregular = k >= n_full;
        if (!irregular) lin = &I->slot[0];
        else {
            lin = get_factor(I, cr.a0, cr.a1, NULL, 0, &rc);
            if (!lin) goto fail;
        }
        rc = substep(I, irregular ? &cr : &I->cr, lin, irregular, F, &it);
        if (rc) goto fail;
        if (it > worst) worst = it;
        sum_it += it;
    }
    I->last_iter = worst;
    I->total_iter += sum_it;
    I->total_sub += nsub;
    return CAT_OK;
fail:
    if (k > 0) {
        memcpy(I->q, I->qs, nb); memcpy(I->Up, I->Ups, nb); memcpy(I->Wp, I->Wps, nb);
        I->tag_static = I->tag_static_s;
        I->tag = I->tag_s;
        if (ns_save) memcpy(I->slack, I->slack_s, (size_t)ns_save * sizeof *I->slack);
        rederive(I);
    }
    I->t = t_save;
    I->nslack = ns_save;
    {
        /* prefix the message with where it happened */
        char tmp[sizeof I->err - 96];
        memcpy(tmp, I->err, sizeof tmp - 1);
        tmp[sizeof tmp - 1] = '\0';
        snprintf(I->err, sizeof I->err, "t = %.9g s, sub-step %lld of %lld: %s", t_save, k + 1, nsub, tmp);
    }
    return rc;
}

int cat_wire_displacement(cat_integrator *I, double x, double F, double *z, double *v)
{
    const cat_system *S = I->sys;
    int e, k;
    double t, zz = 0.0, vv = 0.0;
    if (!locate(S, x, &e, &t))
        return seterr(I, CAT_ERR_ARG, "position %.17g m is outside the contact wire [%.17g, %.17g] m",
                      x, S->wire_x[0], S->wire_x[S->n_wire - 1]);
    for (k = 0; k < 2; k++) {
        const int d = S->wire_dof[e + k];
        const double wgt = k ? t : 1.0 - t;
        if (d < 0) continue;
        zz += wgt * I->q[d];
        if (!I->tag_static) vv += wgt * (I->tag.a1 * I->q[d] - I->Wp[d]);
    }
    if (S->contact_T > 0.0) {
        /* as CatenarySystem.local_compliance: a b / (T (a + b)) */
        const double a = x - S->wire_x[e], bb = S->wire_x[e + 1] - x;
        zz += a * bb / (S->contact_T * (a + bb)) * F;
    }
    if (z) *z = zz;
    if (v) *v = vv;
    return CAT_OK;
}

int cat_n_supports(const cat_integrator *I) { return I->sys->n_sup; }

void cat_support_uplifts(const cat_integrator *I, double *out)
{
    const cat_system *S = I->sys;
    int i;
    for (i = 0; i < S->n_sup; i++) out[i] = S->sup_dc[i] >= 0 ? I->q[S->sup_dc[i]] : 0.0;
}

int cat_n_slack(const cat_integrator *I) { return I->nslack; }

int cat_dropper_slack(const cat_integrator *I, int j)
{
    int lo = 0, hi = I->nslack;
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (I->slack[mid] == j) return 1;
        if (I->slack[mid] < j) lo = mid + 1; else hi = mid;
    }
    return 0;
}

int cat_last_iterations(const cat_integrator *I) { return I->last_iter; }
long long cat_total_iterations(const cat_integrator *I) { return I->total_iter; }
long long cat_total_substeps(const cat_integrator *I) { return I->total_sub; }
long long cat_n_factorisations(const cat_integrator *I) { return I->n_fact; }
long long cat_n_fallbacks(const cat_integrator *I) { return I->n_fallback; }
int cat_fast_path(const cat_integrator *I) { return I->fast; }
double cat_time(const cat_integrator *I) { return I->t; }
const double *cat_q(const cat_integrator *I) { return I->q; }
const double *cat_v(cat_integrator *I) { velocity_acceleration(I, I->vbuf, NULL); return I->vbuf; }
const double *cat_a(cat_integrator *I) { velocity_acceleration(I, NULL, I->abuf); return I->abuf; }

/* ---- state serialisation ---------------------------------------------------------- *
 * Layout (native byte order; a state is only meaningful for the same build and system):
 *   u32 magic 'CATS', u32 layout version 2, i32 n, i32 n_droppers, i32 bandwidth,
 *   i32 law, i32 algorithm, i32 n_slack, i32 tag_static, i32 0,
 *   f64 h, kappa, beta, gamma (identity of the trajectory: restore refuses a mismatch),
 *   f64 t, f64 h of the step that produced q,
 *   i64 last_iter, i64 total_iter, i64 total_substeps,
 *   i32 slack[n_droppers] (first n_slack used, rest 0),
 *   f64 q[n], u_prev[n], w_prev[n]   (the kernel's own state representation: v and a
 *   follow from them, and the next step's history is recomputed bit for bit).
 * The factor cache is not saved: its contents never change results. */
#define STATE_MAGIC 0x53544143u   /* "CATS" little-endian */
#define STATE_VERSION 2u

size_t cat_system_state_size(const cat_system *S)
{
    return 2 * 4 + 8 * 4 + 6 * 8 + 3 * 8 + (size_t)S->n_drop * 4 + 3 * (size_t)S->n * 8;
}

size_t cat_state_size(const cat_integrator *I) { return cat_system_state_size(I->sys); }

static unsigned char *put(unsigned char *p, const void *src, size_t n) { memcpy(p, src, n); return p + n; }
static const unsigned char *get(const unsigned char *p, void *dst, size_t n) { memcpy(dst, p, n); return p + n; }

int cat_state_save(const cat_integrator *I, void *buf, size_t len)
{
    unsigned char *p = buf;
    uint32_t u;
    int32_t hd[8];
    double dd[6];
    int64_t ll[3];
    int i;
    if (!buf || len < cat_state_size(I)) return CAT_ERR_ARG;
    u = STATE_MAGIC; p = put(p, &u, 4);
    u = STATE_VERSION; p = put(p, &u, 4);
    hd[0] = I->n; hd[1] = I->nd; hd[2] = I->b; hd[3] = I->p.law; hd[4] = I->p.algorithm; hd[5] = I->nslack;
    hd[6] = I->tag_static; hd[7] = 0;
    p = put(p, hd, sizeof hd);
    dd[0] = I->p.h; dd[1] = I->p.kappa; dd[2] = I->p.beta; dd[3] = I->p.gamma; dd[4] = I->t;
    dd[5] = I->tag_static ? 0.0 : I->tag.h;
    p = put(p, dd, sizeof dd);
    ll[0] = I->last_iter; ll[1] = I->total_iter; ll[2] = I->total_sub;
    p = put(p, ll, sizeof ll);
    for (i = 0; i < I->nd; i++) {
        int32_t s = i < I->nslack ? I->slack[i] : 0;
        p = put(p, &s, 4);
    }
    p = put(p, I->q, (size_t)I->n * 8);
    p = put(p, I->Up, (size_t)I->n * 8);
    put(p, I->Wp, (size_t)I->n * 8);
    return CAT_OK;
}

int cat_state_restore(cat_integrator *I, const void *buf, size_t len)
{
    const unsigned char *p = buf, *ps;
    uint32_t magic, ver;
    int32_t hd[8], prev = -1, s;
    double dd[6];
    int64_t ll[3];
    int i;
    I->err[0] = '\0';
    if (!buf || len != cat_state_size(I))
        return seterr(I, CAT_ERR_STATE, "state buffer has %lu bytes, expected %lu",
                      (unsigned long)len, (unsigned long)cat_state_size(I));
    p = get(p, &magic, 4);
    p = get(p, &ver, 4);
    if (magic != STATE_MAGIC || ver != STATE_VERSION) return seterr(I, CAT_ERR_STATE, "not a catenary state buffer");
    p = get(p, hd, sizeof hd);
    p = get(p, dd, sizeof dd);
    p = get(p, ll, sizeof ll);
    if (hd[0] != I->n || hd[1] != I->nd || hd[2] != I->b || hd[3] != I->p.law || hd[4] != I->p.algorithm
        || hd[5] < 0 || hd[5] > I->nd || (hd[6] != 0 && hd[6] != 1) || dd[0] != I->p.h || dd[1] != I->p.kappa
        || dd[2] != I->p.beta || dd[3] != I->p.gamma || (!hd[6] && !(dd[5] > 0.0 && dd[5] <= I->p.h)))
        return seterr(I, CAT_ERR_STATE, "state belongs to another system or parameter set");
    for (ps = p, i = 0; i < hd[5]; i++) {     /* validate before touching the state */
        ps = get(ps, &s, 4);
        if (s <= prev || s >= I->nd) return seterr(I, CAT_ERR_STATE, "corrupt slack set in state buffer");
        prev = s;
    }
    I->nslack = hd[5];
    I->tag_static = hd[6];
    if (!I->tag_static) I->tag = dd[5] == I->p.h ? I->cr : coef_of(dd[5], I->p.beta, I->p.gamma);
    I->t = dd[4];
    I->last_iter = (int)ll[0];
    I->total_iter = ll[1];
    I->total_sub = ll[2];
    for (i = 0; i < I->nd; i++) {
        p = get(p, &s, 4);
        if (i < I->nslack) I->slack[i] = s;
    }
    p = get(p, I->q, (size_t)I->n * 8);
    p = get(p, I->Up, (size_t)I->n * 8);
    get(p, I->Wp, (size_t)I->n * 8);
    rederive(I);
    return CAT_OK;
}
