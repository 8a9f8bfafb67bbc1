/*
 * Catenary integrator: Newmark with bilinear droppers, MK or MI iteration, the algorithm
 * of docs/architecture.md ("Step algorithm") and catenary_model/solver.py.
 *
 * Performance notes (this is the product's fast path; see also banded.h):
 *  - Every buffer is allocated in cat_integrator_new; cat_step/cat_static allocate nothing.
 *  - Every vector is kept in the pair layout of the twisted solver (banded.h); only the few
 *    natural-index users (loads, droppers, supports, outputs, state buffer) translate.
 *  - History form of the state.  The right-hand side of a step is
 *        rhs = f + M u + C w,  u = a0 q + a2 v + a3 a,  w = a1 q + a4 v + a5 a,
 *    and Newmark's update can be written v+ = a1 q+ - w, a+ = a0 q+ - u.  So the kernel
 *    keeps q, the (u, w) of the step that produced q ("prev", for v and a on demand) and
 *    the (u, w) of the next step ("cur"):
 *        u_next = (a0 + a2 a1 + a3 a0) q+ - a2 w - a3 u,   w_next likewise,
 *    half the arithmetic of updating v and a and then forming u and w.
 *  - A regular step is two sweeps: the forward sweep of the solve computes M u + C w (plus
 *    loads) row by row as it goes, and also y^T rhs, which is g^T x (y = A^-1 g, A
 *    symmetric): the Sherman-Morrison factor is known before the back sweep, which then
 *    writes q+ and the next u, w directly.  The throughput-bound history work hides in the
 *    latency-bound recurrences.
 *  - Droppers: in dropper space (see "dropper space" below) an MK or MI iteration costs
 *    O(droppers), so a step is one banded solve whatever the slack set.
 *  - The factorising path (shorter sub-steps, static solves, fallbacks) uses a small cache
 *    of factorisations keyed by (a0, a1, slack set); slot 0 (S_lin at h) is pinned.  The
 *    same matrix always factorises to the same bits, so the cache never changes results.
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

#define NSLOT 4            /* pinned S_lin(h) + 3 LRU: corrected(h), short sub-step, static */
#define MAXD 8             /* off-diagonals swept in the history product; the rest are lists */
#define FAST_CAP 64        /* MK: larger slack sets fall back to the factorising path */
#define YBLK 64
#define ZTHRESH 1e-17      /* dropper-space windows: |z_k| above this fraction of its maximum */
#define FAST_FALLBACK (-1)

typedef struct {
    double h, a0, a1, a2, a3, a4, a5, gamma;
} nm_coef;

typedef struct {
    int valid;
    double a0, a1;                 /* key: Newmark coefficients ... */
    int nset;                      /* ... and the sorted slack set */
    int *set;
    cat_tw fac;                    /* twisted LDL^T of the banded part */
    double *y;                     /* A^-1 g (pair layout) */
    double smc;                    /* c / (1 + c g^T y) */
    unsigned long long used;       /* LRU stamp */
} factor_slot;

typedef struct { int d; double old; } patch_t;

/* Sparse part of the history product: out[row] += v * (mat ? w : u)[col] (positions). */
typedef struct { int row, col, mat; double v; } half_t;

/* Column k of the dropper-space operator: z_k = B^-1 (e_m - e_c) on the natural window of
 * DOFs where it is not negligible, h_k = g^T z_k, Gb_jk = b_j^T z_k for droppers j in
 * [jlo, jlo + jlen). */
typedef struct {
    int lo, len;
    double *z;
    double h;
    int jlo, jlen;
    double *G;
    size_t zoff, goff;
} zcol_t;

struct cat_integrator {
    const cat_system *sys;
    cat_allocator alloc;
    cat_params p;
    int n, b, nd, has_ea;
    int tp, tm;                    /* pairs and middle size of the layout */
    int pad;                       /* zero doubles before element 0 of u/w vectors (2 Dmax) */
    int *pos;                      /* natural row -> layout position */
    int *dm, *dc;                  /* dropper DOF positions */
    nm_coef cr;                    /* coefficients of the regular step h */
    double omk;                    /* 1 - kappa */
    int continuous;

    /* history product M u + C w in the pair layout */
    int nD, D[MAXD], Dmax;         /* swept off-diagonals */
    int iF;                        /* pairs [0, iF) are swept; the rest ("boundary") by rows */
    double *CM0, *CC0;             /* 2 iF: diagonal of M, C per pair */
    double *CMp[MAXD], *CMm[MAXD], *CCp[MAXD], *CCm[MAXD];   /* coefficients of pairs i+d, i-d */
    half_t *he;                    /* non-swept entries whose row is swept */
    int nhe;
    int nbr, *brow;                /* boundary rows (natural): pairs [iF, p) lane 0, lane 1, middle */
    double *Rb;                    /* their right-hand sides, in that order */
    double *frec, *brec;           /* per-pair records of the regular sweeps (see build_records) */
    int frw, brw;                  /* their widths in pairs */

    double *dsl;                   /* delta_s = -R0/k */
    double *dkw;                   /* (1 - kappa) k */
    double *band;                  /* (b+1) n: row-wise matrix being factorised */
    double *gl;                    /* g in pair layout */

    /* state (pair layout; u, w vectors padded by pad zeros in front) */
    double *q, *qn;
    double *Up, *Uc, *Un, *Ux, *Wp, *Wc, *Wn, *Wx;
    int tag_static;                /* q is a static solution (v = a = 0) */
    nm_coef tag;                   /* else: coefficients of the step that produced q */
    double t;
    int nslack, *slack;            /* sorted slack set of the last converged step */
    int last_iter;
    long long total_iter, total_sub, n_fact, n_fallback;

    /* rollback copy for multi-sub-step calls */
    double *qs, *Ups, *Wps, *Ucs, *Wcs;
    int tag_static_s, *slack_s;
    nm_coef tag_s;

    /* workspaces */
    double *E;                     /* extra right-hand side of the fused sweep, kept zero */
    double *Rx;                    /* explicit right-hand side (factorising path) */
    double *xa, *xb;               /* solve outputs */
    double *nat;                   /* natural-order output buffer */
    int *set_cur, *set_new;
    int *ld_d;                     /* 2 per load: positions (-1 fixed) */
    double *ld_w;
    patch_t *patch;
    int npatch;
    factor_slot slot[NSLOT];
    unsigned long long clock;

    /* dropper space */
    int fast, no_fast;
    zcol_t *zc;
    double *zpool, *gpool;
    double *ey;                    /* e_j = b_j^T y */
    double *ynat;                  /* y in natural order */
    double *d1, *dall, *phi, *fa, *fb, *sm, *srhs;
    int *piv, *ivl, *sA, *sB, *sP, *sU;
    double *acc;                   /* n natural, kept zero between uses */
    double *dqw;                   /* n natural scratch for window corrections, kept zero */
    double *yblk;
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

static double *vec_new(const cat_integrator *I)
{
    double *p = cat_mem_calloc(&I->alloc, (size_t)I->n + (size_t)I->pad, sizeof *p);
    return p ? p + I->pad : NULL;
}

static void vec_free(const cat_integrator *I, double *p)
{
    if (p) cat_mem_free(&I->alloc, p - I->pad);
}

static void vec_copy(const cat_integrator *I, double *dst, const double *src)
{
    memcpy(dst, src, (size_t)I->n * sizeof *dst);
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
    const double gx = cat_tw_solve(&s->fac, r, x, I->has_ea ? I->gl : NULL);
    return I->has_ea ? s->smc * gx : 0.0;
}

/* Assemble a0 M + a1 C + K - sum_{j in set} (1-kappa) k_j b_j b_j^T (natural row-wise) and
 * factorise it.  The summation order is fixed (sorted set): a key always gives the same
 * bits. */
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
        const double gy = cat_tw_solve(&s->fac, I->gl, s->y, I->gl);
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
    const int *dm = I->dm, *dc = I->dc;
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

/* ---- the history product M u + C w --------------------------------------------------- */

/* The swept part for pair i (< iF), ND swept diagonals (compile-time when inlined).  The
 * coefficient pointers are passed in as locals: the store intrinsics may alias anything,
 * and fields read through the integrator would be reloaded at every row. */
typedef struct {
    const double *M0, *C0, *Mp[MAXD], *Mm[MAXD], *Cp[MAXD], *Cm[MAXD];
    int d[MAXD];
} sweep_t;

static void sweep_setup(const cat_integrator *I, sweep_t *P)
{
    int k;
    P->M0 = I->CM0;
    P->C0 = I->CC0;
    for (k = 0; k < I->nD; k++) {
        P->d[k] = I->D[k];
        P->Mp[k] = I->CMp[k]; P->Mm[k] = I->CMm[k];
        P->Cp[k] = I->CCp[k]; P->Cm[k] = I->CCm[k];
    }
}

CAT_INLINE v2d sweep_pair(const sweep_t *P, const int ND, int i, const double *u, const double *w)
{
    v2d acc = v_add(v_mul(v_ld(P->M0 + 2 * i), v_ld(u + 2 * i)), v_mul(v_ld(P->C0 + 2 * i), v_ld(w + 2 * i)));
    int k;
    for (k = 0; k < ND; k++) {
        const int d = P->d[k];
        const v2d mu = v_add(v_mul(v_ld(P->Mp[k] + 2 * i), v_ld(u + 2 * (i + d))),
                             v_mul(v_ld(P->Mm[k] + 2 * i), v_ld(u + 2 * (i - d))));
        const v2d cw = v_add(v_mul(v_ld(P->Cp[k] + 2 * i), v_ld(w + 2 * (i + d))),
                             v_mul(v_ld(P->Cm[k] + 2 * i), v_ld(w + 2 * (i - d))));
        acc = v_add(acc, v_add(mu, cw));
    }
    return acc;
}

/* Row j (natural) of M u + C w over the whole band (used for the boundary rows). */
static double product_row(const cat_integrator *I, int j, const double *u, const double *w)
{
    const cat_system *S = I->sys;
    const int n = I->n, b = I->b;
    double acc = S->M[j] * u[I->pos[j]] + S->C[j] * w[I->pos[j]];
    int d;
    for (d = 1; d <= b; d++) {
        if (j + d < n) acc += S->M[(size_t)d * n + j] * u[I->pos[j + d]] + S->C[(size_t)d * n + j] * w[I->pos[j + d]];
        if (j - d >= 0)
            acc += S->M[(size_t)d * n + j - d] * u[I->pos[j - d]] + S->C[(size_t)d * n + j - d] * w[I->pos[j - d]];
    }
    return acc;
}

static void product_half_entries(const cat_integrator *I, const double *u, const double *w, double *out)
{
    int k;
    for (k = 0; k < I->nhe; k++) {
        const half_t *e = &I->he[k];
        out[e->row] += e->v * (e->mat ? w : u)[e->col];
    }
}

/* out = M u + C w (explicit, for the factorising path). */
static void history_product(const cat_integrator *I, const double *u, const double *w, double *out)
{
    sweep_t P;
    int i, r;
    sweep_setup(I, &P);
    for (i = 0; i < I->iF; i++) v_st(out + 2 * i, sweep_pair(&P, I->nD, i, u, w));
    for (r = 0; r < I->nbr; r++) out[I->pos[I->brow[r]]] = product_row(I, I->brow[r], u, w);
    product_half_entries(I, u, w, out);
}

/* ---- regular step: the two fused sweeps ------------------------------------------------ */

typedef struct {
    v2d A, B, k2, k3, k4, k5;
} hist_t;

static hist_t hist_coef(const cat_integrator *I, const nm_coef *c)
{
    /* the next regular step's u, w from q+ and the history (Ucs, Wcs) used with c */
    const nm_coef *r = &I->cr;
    hist_t H;
    if (c) {
        H.A = v_set1(r->a0 + r->a2 * c->a1 + r->a3 * c->a0);
        H.B = v_set1(r->a1 + r->a4 * c->a1 + r->a5 * c->a0);
        H.k2 = v_set1(r->a2); H.k3 = v_set1(r->a3); H.k4 = v_set1(r->a4); H.k5 = v_set1(r->a5);
    } else {                       /* static solution: v = a = 0 */
        H.A = v_set1(r->a0); H.B = v_set1(r->a1);
        H.k2 = H.k3 = H.k4 = H.k5 = v_zero();
    }
    return H;
}

/* Records of the regular step's sweeps: everything a row needs, contiguous (one stream
 * instead of a dozen: the sweeps are load-bound once the recurrences are hidden).
 *   forward, pair i: fw (b+1 pairs), y, M0, C0, then per swept diagonal Mp, Mm, Cp, Cm
 *   back,    pair i: dinv, bw (b+1 pairs), y */
static int build_records(cat_integrator *I)
{
    const cat_tw *f = &I->slot[0].fac;
    const int p = f->p, b = I->b, w = b + 1;
    const double *y = I->slot[0].y;
    int i, k;
    I->frw = w + 3 + 4 * I->nD;
    I->brw = w + 2;
    I->frec = cat_mem_calloc(&I->alloc, 2 * (size_t)p * (size_t)I->frw, sizeof(double));
    I->brec = cat_mem_calloc(&I->alloc, 2 * (size_t)p * (size_t)I->brw, sizeof(double));
    if (!I->frec || !I->brec) return 1;
    for (i = 0; i < p; i++) {
        double *fr = I->frec + 2 * (size_t)i * I->frw, *br = I->brec + 2 * (size_t)i * I->brw;
        memcpy(fr, f->fw + 2 * (size_t)i * w, 2 * (size_t)w * sizeof(double));
        memcpy(fr + 2 * w, y + 2 * i, 2 * sizeof(double));
        if (i < I->iF) {
            memcpy(fr + 2 * (w + 1), I->CM0 + 2 * i, 2 * sizeof(double));
            memcpy(fr + 2 * (w + 2), I->CC0 + 2 * i, 2 * sizeof(double));
            for (k = 0; k < I->nD; k++) {
                memcpy(fr + 2 * (w + 3 + 4 * k), I->CMp[k] + 2 * i, 2 * sizeof(double));
                memcpy(fr + 2 * (w + 4 + 4 * k), I->CMm[k] + 2 * i, 2 * sizeof(double));
                memcpy(fr + 2 * (w + 5 + 4 * k), I->CCp[k] + 2 * i, 2 * sizeof(double));
                memcpy(fr + 2 * (w + 6 + 4 * k), I->CCm[k] + 2 * i, 2 * sizeof(double));
            }
        }
        memcpy(br, f->dinv + 2 * i, 2 * sizeof(double));
        memcpy(br + 2, f->bw + 2 * (size_t)i * w, 2 * (size_t)w * sizeof(double));
        memcpy(br + 2 * (w + 1), y + 2 * i, 2 * sizeof(double));
    }
    return 0;
}

/* Forward sweep with the right-hand side (history product + E, boundary rows from Rb)
 * formed on the fly; returns y^T rhs.  B: bandwidth, ND: swept diagonals (compile-time). */
CAT_INLINE double forward_T(cat_integrator *I, const int B, const int ND)
{
    cat_tw *f = &I->slot[0].fac;
    const int p = f->p, w = B + 1, iF = I->iF, rw = 2 * (w + 3 + 4 * ND);
    const double *rec = I->frec, *y = I->slot[0].y, *E = I->E, *Rb = I->Rb, *u = I->Uc, *wv = I->Wc;
    double *x = I->xa, ys = 0.0;
    int dd[MAXD + 1];
    v2d yh[5], rm1 = v_zero(), acc = v_zero();
    int i, k, s;
    for (k = 0; k < ND; k++) dd[k] = 2 * I->D[k];
    for (k = 0; k <= B; k++) yh[k] = v_zero();
#define FWD_ROW(RHS)                                                                   \
    {                                                                                  \
        const v2d R = (RHS);                                                           \
        v2d t = v_sub(R, v_mul(v_ld(fw), rm1)), Y;                                     \
        acc = v_add(acc, v_mul(v_ld(fw + 2 * w), R));                                  \
        for (k = B + 1; k >= 3; k--) t = v_add(t, v_mul(v_ld(fw + 2 * (k - 1)), yh[k - 1])); \
        Y = v_add(t, v_mul(v_ld(fw + 2), yh[1]));                                      \
        v_st(x + 2 * i, Y);                                                            \
        for (k = B; k >= 1; k--) yh[k] = yh[k - 1];                                    \
        yh[0] = Y;                                                                     \
        rm1 = R;                                                                       \
    }
    for (i = 0; i < iF; i++) {
        const double *fw = rec + (size_t)i * rw, *c = fw + 2 * (w + 1);
        const double *ui = u + 2 * i, *wi = wv + 2 * i;
        v2d sum = v_add(v_add(v_mul(v_ld(c), v_ld(ui)), v_mul(v_ld(c + 2), v_ld(wi))), v_ld(E + 2 * i));
        for (k = 0; k < ND; k++) {
            const double *ck = c + 4 + 8 * k;
            const int d = dd[k];
            const v2d mu = v_add(v_mul(v_ld(ck), v_ld(ui + d)), v_mul(v_ld(ck + 2), v_ld(ui - d)));
            const v2d cw = v_add(v_mul(v_ld(ck + 4), v_ld(wi + d)), v_mul(v_ld(ck + 6), v_ld(wi - d)));
            sum = v_add(sum, v_add(mu, cw));
        }
        FWD_ROW(sum)
    }
    for (i = iF; i < p; i++) {
        const double *fw = rec + (size_t)i * rw;
        FWD_ROW(v_ld2(Rb + (i - iF), Rb + (p - iF) + (i - iF)))
    }
#undef FWD_ROW
    /* middle: its right-hand side into x, then the dense block */
    for (s = 0; s < f->m; s++) {
        const double R = Rb[2 * (p - iF) + s];
        x[2 * p + s] = R;
        ys += y[2 * p + s] * R;
    }
    cat_tw_middle(f, x, x);
    return ys + (v_lo(acc) + v_hi(acc));
}

/* Back sweep; each row goes straight into q+ = X - sig y and the next history (qn, Un,
 * Wn).  Returns 0, or 1 if q+ is not finite. */
CAT_INLINE int back_T(cat_integrator *I, double sig, const hist_t *H, const int B)
{
    cat_tw *f = &I->slot[0].fac;
    const int p = f->p, w = B + 1, rw = 2 * (w + 2);
    const double *rec = I->brec, *L = f->L, *y = I->slot[0].y, *x = I->xa;
    const double *Uo = I->Uc, *Wo = I->Wc;
    double *q = I->qn, *U = I->Un, *W = I->Wn;
    const v2d vs = v_set1(sig), zero = v_zero();
    v2d yh[5], zp = v_zero(), chk = v_zero();
    int i, k, s;
    const int ilo = p - B - 1 < 0 ? 0 : p - B - 1;
#define EMIT(X)                                                                          \
    {                                                                                    \
        const v2d Q = v_sub((X), v_mul(vs, v_ld(r + 2 * (w + 1))));                      \
        const v2d Wp_ = v_ld(Wo + 2 * i), Up_ = v_ld(Uo + 2 * i);                        \
        v_st(q + 2 * i, Q);                                                              \
        v_st(U + 2 * i, v_sub(v_sub(v_mul(H->A, Q), v_mul(H->k2, Wp_)), v_mul(H->k3, Up_))); \
        v_st(W + 2 * i, v_sub(v_sub(v_mul(H->B, Q), v_mul(H->k4, Wp_)), v_mul(H->k5, Up_))); \
        chk = v_add(chk, v_mul(Q, zero));                                                \
    }
    for (s = 0; s < f->m; s++) {
        const int j = 2 * p + s;
        const double Q = x[j] - sig * y[j];
        q[j] = Q;
        U[j] = v_lo(H->A) * Q - v_lo(H->k2) * Wo[j] - v_lo(H->k3) * Uo[j];
        W[j] = v_lo(H->B) * Q - v_lo(H->k4) * Wo[j] - v_lo(H->k5) * Uo[j];
        chk = v_add(chk, v_set1(Q * 0.0));
    }
    for (k = 0; k <= B; k++) yh[k] = v_zero();
    for (i = p - 1; i >= ilo; i--) {
        const double *r = rec + (size_t)i * rw;
        double c0, c1;
        v2d Z = v_mul(v_ld(x + 2 * i), v_ld(r)), X;
        cat_tw_coupling(f, i, &c0, &c1);
        X = v_sub(Z, v_ld2(&c0, &c1));
        for (k = B; k >= 1; k--)
            if (i + k < p) X = v_sub(X, v_mul(v_ld(L + 2 * ((size_t)(i + k) * B + k - 1)), yh[k - 1]));
        EMIT(X)
        for (k = B; k >= 1; k--) yh[k] = yh[k - 1];
        yh[0] = X;
        zp = Z;
    }
    for (i = ilo - 1; i >= 0; i--) {
        const double *r = rec + (size_t)i * rw, *bw = r + 2;
        const v2d Z = v_mul(v_ld(x + 2 * i), v_ld(r));
        v2d t = v_sub(Z, v_mul(v_ld(bw), zp)), X;
        for (k = B + 1; k >= 3; k--) t = v_add(t, v_mul(v_ld(bw + 2 * (k - 1)), yh[k - 1]));
        X = v_add(t, v_mul(v_ld(bw + 2), yh[1]));
        EMIT(X)
        for (k = B; k >= 1; k--) yh[k] = yh[k - 1];
        yh[0] = X;
        zp = Z;
    }
#undef EMIT
    return v_lo(chk) != 0.0 || v_hi(chk) != 0.0;
}

/* Boundary rows' right-hand sides and the sparse entries of the swept rows, into Rb and E
 * (E already holds the loads). */
static void prepare_rhs(cat_integrator *I)
{
    int r;
    for (r = 0; r < I->nbr; r++) {
        const int j = I->brow[r];
        I->Rb[r] = product_row(I, j, I->Uc, I->Wc) + I->E[I->pos[j]];
    }
    product_half_entries(I, I->Uc, I->Wc, I->E);
}

static void clear_E(cat_integrator *I)
{
    int J, k;
    for (k = 0; k < I->nhe; k++) I->E[I->he[k].row] = 0.0;
    for (J = 0; J < 2 * I->p.n_loads; J++) if (I->ld_d[J] >= 0) I->E[I->ld_d[J]] = 0.0;
}

/* q+ (no dropper correction yet) and the next history by the two fused sweeps.  Returns
 * the solution's sigma-free form: qn holds q1 = x - sigma y. */
static int regular_sweeps(cat_integrator *I)
{
    const hist_t H = hist_coef(I, &I->cr);
    double ys, sig;
    int bad;
    prepare_rhs(I);
#define CASE(B_, ND_) case (B_) * 16 + (ND_): ys = forward_T(I, B_, ND_); sig = I->has_ea ? I->slot[0].smc * ys : 0.0; \
        bad = back_T(I, sig, &H, B_); break;
    switch (I->b * 16 + I->nD) {
    CASE(1, 0) CASE(1, 1) CASE(2, 0) CASE(2, 1) CASE(2, 2) CASE(3, 1) CASE(3, 2) CASE(3, 3)
    CASE(4, 1) CASE(4, 2) CASE(4, 3) CASE(4, 4)
    default: return FAST_FALLBACK;             /* b = 0 or b > 4: factorising path */
    }
#undef CASE
    clear_E(I);
    return bad ? seterr(I, CAT_ERR_NONFINITE, "step produced non-finite displacements") : CAT_OK;
}

/* The next history from q+ = x - sig y (y NULL: q+ = x) after a step with coefficients c
 * (NULL: static) that used (Ucs, Wcs): element-wise, into qn, Un, Wn (factorising path). */
static int update_history(cat_integrator *I, const double *x, double sig, const double *y, const nm_coef *c,
                          const double *Ucs, const double *Wcs)
{
    const hist_t H = hist_coef(I, c);
    const int n = I->n;
    double *q = I->qn, *U = I->Un, *W = I->Wn;
    double chk = 0.0;
    int i;
    for (i = 0; i < n; i++) {
        const double Q = y ? x[i] - sig * y[i] : x[i];
        q[i] = Q;
        U[i] = v_lo(H.A) * Q - v_lo(H.k2) * Wcs[i] - v_lo(H.k3) * Ucs[i];
        W[i] = v_lo(H.B) * Q - v_lo(H.k4) * Wcs[i] - v_lo(H.k5) * Ucs[i];
        chk += Q * 0.0;
    }
    return chk != 0.0;
}

/* v and a of the current state (pair layout), from q and the history that produced it. */
static void velocity_acceleration(const cat_integrator *I, double *v, double *a)
{
    const int n = I->n;
    int i;
    for (i = 0; i < n; i++) {
        if (I->tag_static) {
            if (v) v[i] = 0.0;
            if (a) a[i] = 0.0;
        } else {
            if (v) v[i] = I->tag.a1 * I->q[i] - I->Wp[i];
            if (a) a[i] = I->tag.a0 * I->q[i] - I->Up[i];
        }
    }
}

/* ---- the factorising iterations ----------------------------------------------------- */

/* MK: S_1 = {}; solve with the matrix corrected for S_i; S_{i+1} = S(q); stop when equal.
 * R holds the loads.  Result q = *x - *sig * (*y); slack set in set_cur. */
static int iterate_mk(cat_integrator *I, const nm_coef *c, factor_slot *lin, double *R,
                      double **xo, double *sig, const double **yo, int *iters, int *ns)
{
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
                    patch_add(I, R, I->dm[j], -v);
                    patch_add(I, R, I->dc[j], v);
                }
        }
        sg = slot_solve(I, fs, R, x);
        patch_revert(I, R, mark);
        nnew = slack_set(I, x, sg, fs->y, I->set_new);
        if (same_set(I->set_new, nnew, I->set_cur, ncur)) {
            *iters = it; *ns = ncur; *xo = x; *sig = sg; *yo = fs->y;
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
            const int j = I->set_cur[k], m = I->dm[j], c = I->dc[j];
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

/* ---- dropper space: the iterations at O(droppers) per iteration ---------------------
 *
 * With S = S_lin(h) + c g g^T, q1 = S^-1 rhs (the first MK/MI iterate), U = [b_j] and
 * W = diag((1-kappa) k_j):
 *   MK, slack set S:  q = q1 + Z_S phi,  phi = W_S (d - [cont] delta_s_S),
 *                     (I - G_SS W_S) d = delta1_S - [cont] G_SS W_S delta_s_S,
 *   MI:               q^{i+1} = q1 + Z f^i,  f^i = W (delta^i - [cont] delta_s) on S(q^i),
 * where Z = S^-1 U and G = U^T Z, and every delta over all droppers is delta1 + G (.).
 * These are the iterates of the factorising path (to rounding).  Z = Zb - y w^T
 * (Sherman-Morrison, Zb = B^-1 U, y = B^-1 g): the columns of Zb decay fast along the band
 * (a0 M dominates), so they are stored on windows cut at ZTHRESH of their maximum, far
 * below rounding.  If the windows would be large (long steps h) the path is not used. */

static void fast_free(cat_integrator *I)
{
    const cat_allocator *a = &I->alloc;
    cat_mem_free(a, I->zc); cat_mem_free(a, I->zpool); cat_mem_free(a, I->gpool); cat_mem_free(a, I->ey);
    cat_mem_free(a, I->ynat); cat_mem_free(a, I->d1); cat_mem_free(a, I->dall); cat_mem_free(a, I->phi);
    cat_mem_free(a, I->fa); cat_mem_free(a, I->fb); cat_mem_free(a, I->sm); cat_mem_free(a, I->srhs);
    cat_mem_free(a, I->piv); cat_mem_free(a, I->ivl); cat_mem_free(a, I->acc); cat_mem_free(a, I->dqw);
    cat_mem_free(a, I->yblk);
    cat_mem_free(a, I->sA); cat_mem_free(a, I->sB); cat_mem_free(a, I->sP); cat_mem_free(a, I->sU);
    I->fast = 0;
}

static int fast_setup(cat_integrator *I)
{
    const cat_system *S = I->sys;
    const int n = I->n, nd = I->nd;
    factor_slot *s0 = &I->slot[0];
    const cat_allocator *a = &I->alloc;
    size_t zcap = 0, zlen = 0, gcap = 0, glen = 0, zlimit = 64u * (size_t)n + 100000u;
    double *r = I->xb, *zl = I->xa, *z = I->nat;
    int k, i, j;
    I->fast = 0;
    if (nd == 0 || I->omk == 0.0) return 0;      /* nothing to correct */
    I->zc = cat_mem_calloc(a, (size_t)nd, sizeof *I->zc);
    I->ey = cat_mem_calloc(a, (size_t)nd, sizeof *I->ey);
    I->ynat = cat_mem_calloc(a, (size_t)n, sizeof(double));
    I->d1 = cat_mem_calloc(a, (size_t)nd, sizeof(double)); I->dall = cat_mem_calloc(a, (size_t)nd, sizeof(double));
    I->phi = cat_mem_calloc(a, (size_t)nd, sizeof(double));
    I->fa = cat_mem_calloc(a, (size_t)nd, sizeof(double)); I->fb = cat_mem_calloc(a, (size_t)nd, sizeof(double));
    I->sm = cat_mem_calloc(a, (size_t)FAST_CAP * FAST_CAP, sizeof(double));
    I->srhs = cat_mem_calloc(a, FAST_CAP, sizeof(double));
    I->piv = cat_mem_calloc(a, FAST_CAP, sizeof(int)); I->ivl = cat_mem_calloc(a, 2 * (size_t)nd, sizeof(int));
    I->acc = cat_mem_calloc(a, (size_t)n, sizeof(double));
    I->dqw = cat_mem_calloc(a, (size_t)n, sizeof(double));
    I->sA = cat_mem_calloc(a, (size_t)nd, sizeof(int)); I->sB = cat_mem_calloc(a, (size_t)nd, sizeof(int));
    I->sP = cat_mem_calloc(a, (size_t)nd, sizeof(int)); I->sU = cat_mem_calloc(a, (size_t)nd, sizeof(int));
    I->nyblk = (n + YBLK - 1) / YBLK;
    I->yblk = cat_mem_calloc(a, (size_t)I->nyblk, sizeof(double));
    if (!I->zc || !I->ey || !I->ynat || !I->d1 || !I->dall || !I->phi || !I->fa || !I->fb || !I->sm || !I->srhs
        || !I->piv || !I->ivl || !I->acc || !I->dqw || !I->yblk || !I->sA || !I->sB || !I->sP || !I->sU)
        return 1;
    for (i = 0; i < n; i++) I->ynat[i] = I->has_ea ? s0->y[I->pos[i]] : 0.0;
    memset(r, 0, (size_t)n * sizeof *r);
    for (k = 0; k < nd; k++) {
        zcol_t *c = &I->zc[k];
        const int m = S->drop_m[k], cc = S->drop_c[k];
        double zmax = 0.0;
        int lo = n, hi = 0;
        r[I->pos[m]] = 1.0; r[I->pos[cc]] = -1.0;
        cat_tw_solve(&s0->fac, r, zl, NULL);
        r[I->pos[m]] = 0.0; r[I->pos[cc]] = 0.0;
        for (i = 0; i < n; i++) z[i] = zl[I->pos[i]];
        for (i = 0; i < n; i++) if (fabs(z[i]) > zmax) zmax = fabs(z[i]);
        for (i = 0; i < n; i++) if (fabs(z[i]) > ZTHRESH * zmax) { if (i < lo) lo = i; hi = i + 1; }
        if (hi <= lo) { lo = m < cc ? m : cc; hi = lo + 1; }
        if (zlen + (size_t)(hi - lo) > zlimit) return 0;     /* windows too wide: factorising path */
        if (zlen + (size_t)(hi - lo) > zcap) {
            double *np;
            zcap = 2 * (zlen + (size_t)(hi - lo)) + 1024;
            np = cat_mem_grow(a, I->zpool, zlen * sizeof *np, zcap * sizeof *np);
            if (!np) return 1;
            I->zpool = np;
        }
        c->lo = lo; c->len = hi - lo;
        memcpy(I->zpool + zlen, z + lo, (size_t)c->len * sizeof *z);
        c->zoff = zlen;
        zlen += (size_t)c->len;
        c->h = 0.0;
        for (i = lo; i < hi; i++) c->h += S->g[i] * z[i];
        {   /* Gb_jk = b_j^T z_k (z_k zero outside its window) */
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
                np = cat_mem_grow(a, I->gpool, glen * sizeof *np, gcap * sizeof *np);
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
    for (j = 0; j < nd; j++) I->ey[j] = I->ynat[S->drop_m[j]] - I->ynat[S->drop_c[j]];
    for (k = 0; k < I->nyblk; k++) {
        double mx = 0.0;
        for (i = k * YBLK; i < n && i < (k + 1) * YBLK; i++)
            if (fabs(I->ynat[i]) > mx) mx = fabs(I->ynat[i]);
        I->yblk[k] = mx;
    }
    I->fast = 1;
    return 0;
}

/* max |y_i| over natural i in [a, b) (block maxima plus the partial blocks) */
static double ymax_range(const cat_integrator *I, int a, int b)
{
    const double *y = I->ynat;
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

/* q+ += Z f on the state being built (qn, and Un, Wn through the history coefficients):
 * windows first (natural scratch dqw, then scattered), then the rank-1 part -tau y. */
static void fast_materialise(cat_integrator *I, const double *f, const int *sup, int nsup)
{
    const hist_t H = hist_coef(I, &I->cr);
    const double A = v_lo(H.A), B = v_lo(H.B);
    double *dq = I->dqw, tau = 0.0;
    int a, i, lo = I->n, hi = 0;
    for (a = 0; a < nsup; a++) {
        const zcol_t *c = &I->zc[sup[a]];
        const double fk = f[sup[a]];
        for (i = 0; i < c->len; i++) dq[c->lo + i] += fk * c->z[i];
        tau += c->h * fk;
        if (c->lo < lo) lo = c->lo;
        if (c->lo + c->len > hi) hi = c->lo + c->len;
    }
    for (i = lo; i < hi; i++) {
        const int j = I->pos[i];
        const double d = dq[i];
        if (d == 0.0) continue;
        I->qn[j] += d;
        I->Un[j] += A * d;
        I->Wn[j] += B * d;
        dq[i] = 0.0;
    }
    if (I->has_ea && tau != 0.0) {
        const double *y = I->slot[0].y;
        const int n = I->n;
        const v2d t = v_set1(I->slot[0].smc * tau), tA = v_set1(A * (I->slot[0].smc * tau)),
                  tB = v_set1(B * (I->slot[0].smc * tau));
        double *q = I->qn, *U = I->Un, *W = I->Wn;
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
static double fast_dq_max(cat_integrator *I, const double *df, const int *sup, int nsup)
{
    const double *y = I->ynat;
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

static void fast_delta1(cat_integrator *I)
{
    int a;
    for (a = 0; a < I->nd; a++) I->d1[a] = I->qn[I->dm[a]] - I->qn[I->dc[a]];
}

/* MK in dropper space on q1 (in qn).  On success qn/Un/Wn are corrected.  Returns CAT_OK,
 * an error, or FAST_FALLBACK. */
static int fast_mk(cat_integrator *I, int *iters, int *ns)
{
    int ncur, it, a, b2, *tmp;
    fast_delta1(I);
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
            fast_materialise(I, I->phi, Sset, r);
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
static int fast_mi(cat_integrator *I, int *iters, int *ns)
{
    double *fprev = I->fa, *fcur = I->fb, *tf, diff = 0.0;
    int *sA = I->sA, *sB = I->sB, *sP = I->sP, *sU = I->sU, *ti;
    int nA, nB = 0, nP = 0, nU, it, a, rc;
    fast_delta1(I);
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
            fast_materialise(I, fcur, sA, nA);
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
    int J, e, k;
    double t;
    if (I->p.n_loads > 0 && (!F || !x)) return seterr(I, CAT_ERR_ARG, "null load arrays");
    for (J = 0; J < I->p.n_loads; J++) {
        if (!isfinite(F[J])) return seterr(I, CAT_ERR_ARG, "load %d: force is not finite", J);
        if (!locate(S, x[J], &e, &t))
            return seterr(I, CAT_ERR_ARG, "load %d: position %.17g m is outside the contact wire [%.17g, %.17g] m",
                          J, x[J], S->wire_x[0], S->wire_x[S->n_wire - 1]);
        for (k = 0; k < 2; k++) {
            const int d = S->wire_dof[e + k];
            I->ld_d[2 * J + k] = d >= 0 ? I->pos[d] : -1;
        }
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

static void loads_into_E(cat_integrator *I, const double *F)
{
    int J, k;
    for (J = 0; J < I->p.n_loads; J++)
        for (k = 0; k < 2; k++) {
            const int d = I->ld_d[2 * J + k];
            if (d >= 0) I->E[d] += F[J] * I->ld_w[2 * J + k];
        }
}

/* ---- one sub-step ---------------------------------------------------------------- */

static void rotate(double **p, double **c, double **nw, double **x, int irregular)
{
    double *op = *p, *oc = *c;
    if (!irregular) { *p = oc; *c = *nw; *nw = op; }
    else { *p = *x; *c = *nw; *x = op; *nw = oc; }
}

static void commit(cat_integrator *I, const nm_coef *c, int irregular, int ns)
{
    double *tmp = I->q;
    I->q = I->qn; I->qn = tmp;
    rotate(&I->Up, &I->Uc, &I->Un, &I->Ux, irregular);
    rotate(&I->Wp, &I->Wc, &I->Wn, &I->Wx, irregular);
    I->tag_static = 0;
    I->tag = *c;
    I->t += c->h;
    I->nslack = ns;
    if (ns) memcpy(I->slack, I->set_cur, (size_t)ns * sizeof *I->slack);
}

/* The factorising path for one sub-step: explicit right-hand side, iteration, history. */
static int substep_factorising(cat_integrator *I, const nm_coef *c, factor_slot *lin, int irregular,
                               const double *F, int *it, int *ns)
{
    const double *Ucs = irregular ? I->Ux : I->Uc, *Wcs = irregular ? I->Wx : I->Wc, *y;
    double *R = I->Rx, *x, sg;
    int rc;
    history_product(I, Ucs, Wcs, R);
    patch_loads(I, F, R);
    I->npatch = 0;                           /* Rx is scratch: keep the loads in it */
    if (I->p.algorithm == CAT_ALG_MK) rc = iterate_mk(I, c, lin, R, &x, &sg, &y, it, ns);
    else rc = iterate_mi(I, lin, R, &x, &sg, &y, it, ns);
    if (rc) return rc;
    if (update_history(I, x, sg, y, c, Ucs, Wcs))
        return seterr(I, CAT_ERR_NONFINITE, "step produced non-finite displacements");
    return CAT_OK;
}

/* One Newmark sub-step with coefficients c: regular (S_lin(h), the prepared history) or
 * irregular (a shorter sub-step: history formed from v and a).  On failure the state is
 * untouched (only qn, Un, Wn, Ux, Wx and workspaces are written). */
static int substep(cat_integrator *I, const nm_coef *c, factor_slot *lin, int irregular,
                   const double *F, int *iters)
{
    int rc = FAST_FALLBACK, ns = 0, it = 0;
    if (irregular) {
        /* u, w for coefficients c from v, a of the state */
        const int n = I->n;
        int i;
        velocity_acceleration(I, I->xa, I->xb);
        for (i = 0; i < n; i++) {
            I->Ux[i] = c->a0 * I->q[i] + c->a2 * I->xa[i] + c->a3 * I->xb[i];
            I->Wx[i] = c->a1 * I->q[i] + c->a4 * I->xa[i] + c->a5 * I->xb[i];
        }
    } else if ((I->fast || I->omk == 0.0) && !I->no_fast) {
        loads_into_E(I, F);
        rc = regular_sweeps(I);            /* q1 and its history in qn, Un, Wn */
        if (rc == CAT_OK) {
            if (I->omk == 0.0) {
                /* kappa = 1: the corrections vanish, every iterate equals q1 bit for bit; MK
                 * and MI stop at iteration 2 (1 if nothing is slack) */
                ns = slack_set(I, I->qn, 0.0, NULL, I->set_cur);
                it = ns ? 2 : 1;
                if (it > I->p.max_iter)
                    rc = seterr(I, CAT_ERR_NOCONV, "%s: not converged after %d iterations (%d slack droppers)",
                                I->p.algorithm == CAT_ALG_MK ? "MK" : "MI", I->p.max_iter, ns);
            } else if (I->p.algorithm == CAT_ALG_MK) rc = fast_mk(I, &it, &ns);
            else rc = fast_mi(I, &it, &ns);
        } else if (rc == FAST_FALLBACK) clear_E(I);
        if (rc == FAST_FALLBACK) I->n_fallback++;
    }
    if (rc == FAST_FALLBACK) rc = substep_factorising(I, c, lin, irregular, F, &it, &ns);
    if (rc) return rc;
    commit(I, c, irregular, ns);
    *iters = it;
    return CAT_OK;
}

/* ---- public API ------------------------------------------------------------------- */

void cat_integrator_free(cat_integrator *I)
{
    const cat_allocator *a;
    int i, k;
    if (!I) return;
    a = &I->alloc;
    cat_mem_free(a, I->pos); cat_mem_free(a, I->dm); cat_mem_free(a, I->dc);
    cat_mem_free(a, I->CM0); cat_mem_free(a, I->CC0);
    for (k = 0; k < MAXD; k++) {
        cat_mem_free(a, I->CMp[k]); cat_mem_free(a, I->CMm[k]);
        cat_mem_free(a, I->CCp[k]); cat_mem_free(a, I->CCm[k]);
    }
    cat_mem_free(a, I->he); cat_mem_free(a, I->brow); cat_mem_free(a, I->Rb);
    cat_mem_free(a, I->frec); cat_mem_free(a, I->brec);
    cat_mem_free(a, I->dsl); cat_mem_free(a, I->dkw); cat_mem_free(a, I->band); cat_mem_free(a, I->gl);
    vec_free(I, I->q); vec_free(I, I->qn);
    vec_free(I, I->Up); vec_free(I, I->Uc); vec_free(I, I->Un); vec_free(I, I->Ux);
    vec_free(I, I->Wp); vec_free(I, I->Wc); vec_free(I, I->Wn); vec_free(I, I->Wx);
    vec_free(I, I->qs); vec_free(I, I->Ups); vec_free(I, I->Wps); vec_free(I, I->Ucs); vec_free(I, I->Wcs);
    vec_free(I, I->E); vec_free(I, I->Rx); vec_free(I, I->xa); vec_free(I, I->xb);
    cat_mem_free(a, I->nat);
    cat_mem_free(a, I->slack); cat_mem_free(a, I->slack_s); cat_mem_free(a, I->set_cur); cat_mem_free(a, I->set_new);
    cat_mem_free(a, I->ld_d); cat_mem_free(a, I->ld_w); cat_mem_free(a, I->patch);
    for (i = 0; i < NSLOT; i++) {
        cat_mem_free(a, I->slot[i].set);
        vec_free(I, I->slot[i].y);
        cat_tw_free(&I->slot[i].fac);
    }
    fast_free(I);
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

/* The history product in the pair layout: off-diagonals dense enough in M or C (at most
 * MAXD) are swept for pairs [0, iF); their other entries, and everything in the boundary
 * rows, come from the natural band (product_row) or the half-entry list. */
static int setup_product(cat_integrator *I)
{
    const cat_system *S = I->sys;
    const cat_allocator *a = &I->alloc;
    const int n = I->n, b = I->b, p = I->tp;
    int d, j, k, i, swept[64 + 1], cnt = 0;
    memset(swept, 0, sizeof swept);
    for (d = 1; d <= b; d++) {
        int nz = 0;
        for (j = 0; j < n - d; j++) if (S->M[(size_t)d * n + j] != 0.0 || S->C[(size_t)d * n + j] != 0.0) nz++;
        if (nz && 8 * nz > n - d && I->nD < MAXD && d <= 64) {
            swept[d] = 1;
            I->D[I->nD++] = d;
            I->Dmax = d;
        }
    }
    I->iF = p - I->Dmax < 0 ? 0 : p - I->Dmax;
    I->CM0 = cat_mem_calloc(a, 2 * (size_t)I->iF, sizeof(double));
    I->CC0 = cat_mem_calloc(a, 2 * (size_t)I->iF, sizeof(double));
    if (!I->CM0 || !I->CC0) return 1;
    for (i = 0; i < I->iF; i++) {
        I->CM0[2 * i] = S->M[i]; I->CM0[2 * i + 1] = S->M[n - 1 - i];
        I->CC0[2 * i] = S->C[i]; I->CC0[2 * i + 1] = S->C[n - 1 - i];
    }
    for (k = 0; k < I->nD; k++) {
        const size_t o = (size_t)I->D[k] * n;
        d = I->D[k];
        I->CMp[k] = cat_mem_calloc(a, 2 * (size_t)I->iF, sizeof(double));
        I->CMm[k] = cat_mem_calloc(a, 2 * (size_t)I->iF, sizeof(double));
        I->CCp[k] = cat_mem_calloc(a, 2 * (size_t)I->iF, sizeof(double));
        I->CCm[k] = cat_mem_calloc(a, 2 * (size_t)I->iF, sizeof(double));
        if (!I->CMp[k] || !I->CMm[k] || !I->CCp[k] || !I->CCm[k]) return 1;
        for (i = 0; i < I->iF; i++) {
            /* lane 0 = row i: pair i+d is row i+d (A_d[i]), pair i-d is row i-d (A_d[i-d]);
             * lane 1 = row n-1-i: pair i+d is row n-1-i-d (A_d[n-1-i-d]), pair i-d is row
             * n-1-i+d (A_d[n-1-i]) */
            I->CMp[k][2 * i] = S->M[o + i];
            I->CCp[k][2 * i] = S->C[o + i];
            I->CMp[k][2 * i + 1] = S->M[o + n - 1 - i - d];
            I->CCp[k][2 * i + 1] = S->C[o + n - 1 - i - d];
            if (i >= d) {
                I->CMm[k][2 * i] = S->M[o + i - d];
                I->CCm[k][2 * i] = S->C[o + i - d];
                I->CMm[k][2 * i + 1] = S->M[o + n - 1 - i];
                I->CCm[k][2 * i + 1] = S->C[o + n - 1 - i];
            }
        }
    }
    /* half entries: non-swept off-diagonals, rows in the swept pairs */
    for (k = 0; k < 2; k++) {
        const double *A = k ? S->C : S->M;
        for (d = 1; d <= b; d++) {
            if (d <= 64 && swept[d]) continue;
            for (j = 0; j < n - d; j++) {
                const double v = A[(size_t)d * n + j];
                const int r0 = I->pos[j + d], r1 = I->pos[j];
                if (v == 0.0) continue;
                if (r0 < 2 * I->iF) cnt++;
                if (r1 < 2 * I->iF) cnt++;
            }
        }
    }
    I->he = cat_mem_calloc(a, (size_t)cnt, sizeof *I->he);
    if (!I->he) return 1;
    for (k = 0; k < 2; k++) {
        const double *A = k ? S->C : S->M;
        for (d = 1; d <= b; d++) {
            if (d <= 64 && swept[d]) continue;
            for (j = 0; j < n - d; j++) {
                const double v = A[(size_t)d * n + j];
                const int r0 = I->pos[j + d], r1 = I->pos[j];
                if (v == 0.0) continue;
                if (r0 < 2 * I->iF) { I->he[I->nhe].row = r0; I->he[I->nhe].col = r1; I->he[I->nhe].mat = k; I->he[I->nhe++].v = v; }
                if (r1 < 2 * I->iF) { I->he[I->nhe].row = r1; I->he[I->nhe].col = r0; I->he[I->nhe].mat = k; I->he[I->nhe++].v = v; }
            }
        }
    }
    /* boundary rows: pairs [iF, p) lane 0 then lane 1, then the middle */
    I->nbr = 2 * (p - I->iF) + I->tm;
    I->brow = cat_mem_calloc(a, (size_t)I->nbr, sizeof *I->brow);
    I->Rb = cat_mem_calloc(a, (size_t)I->nbr, sizeof *I->Rb);
    if (!I->brow || !I->Rb) return 1;
    for (i = I->iF; i < p; i++) {
        I->brow[i - I->iF] = i;
        I->brow[(p - I->iF) + (i - I->iF)] = n - 1 - i;
    }
    for (i = 0; i < I->tm; i++) I->brow[2 * (p - I->iF) + i] = p + i;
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
    cat_tw_split(n, b, &I->tp, &I->tm);
    I->cr = coef_of(p->h, p->beta, p->gamma);
    I->omk = 1.0 - p->kappa;
    I->continuous = p->law == CAT_LAW_CONTINUOUS;
    I->has_ea = S->ea_c != 0.0;

#define ALLOC(ptr, cnt) do { (ptr) = cat_mem_calloc(&I->alloc, (size_t)(cnt), sizeof *(ptr)); if (!(ptr)) goto nomem; } while (0)
#define ALLOCV(ptr) do { (ptr) = vec_new(I); if (!(ptr)) goto nomem; } while (0)
    ALLOC(I->pos, n);
    for (i = 0; i < n; i++) I->pos[i] = cat_tw_pos(n, I->tp, i);
    ALLOC(I->dm, nd); ALLOC(I->dc, nd);
    for (i = 0; i < nd; i++) { I->dm[i] = I->pos[S->drop_m[i]]; I->dc[i] = I->pos[S->drop_c[i]]; }
    if (setup_product(I)) goto nomem;
    I->pad = 2 * I->Dmax;
    ALLOC(I->dsl, nd); ALLOC(I->dkw, nd);
    for (i = 0; i < nd; i++) {
        I->dsl[i] = -S->drop_R0[i] / S->drop_k[i];
        I->dkw[i] = I->omk * S->drop_k[i];
    }
    ALLOC(I->band, (size_t)(b + 1) * (size_t)n);
    ALLOC(I->gl, n);
    for (i = 0; i < n; i++) I->gl[I->pos[i]] = S->g[i];
    ALLOCV(I->q); ALLOCV(I->qn);
    ALLOCV(I->Up); ALLOCV(I->Uc); ALLOCV(I->Un); ALLOCV(I->Ux);
    ALLOCV(I->Wp); ALLOCV(I->Wc); ALLOCV(I->Wn); ALLOCV(I->Wx);
    ALLOCV(I->qs); ALLOCV(I->Ups); ALLOCV(I->Wps); ALLOCV(I->Ucs); ALLOCV(I->Wcs);
    ALLOCV(I->E); ALLOCV(I->Rx); ALLOCV(I->xa); ALLOCV(I->xb);
    ALLOC(I->nat, n);
    ALLOC(I->slack, nd); ALLOC(I->slack_s, nd); ALLOC(I->set_cur, nd); ALLOC(I->set_new, nd);
    ALLOC(I->ld_d, 2 * (size_t)p->n_loads); ALLOC(I->ld_w, 2 * (size_t)p->n_loads);
    ALLOC(I->patch, 2 * (size_t)p->n_loads + 2 * (size_t)nd + 4);
    for (i = 0; i < NSLOT; i++) {
        ALLOC(I->slot[i].set, nd);
        ALLOCV(I->slot[i].y);
        if (cat_tw_alloc(&I->slot[i].fac, n, b, &I->alloc)) goto nomem;
    }
#undef ALLOC
#undef ALLOCV
    rc = slot_build(I, &I->slot[0], I->cr.a0, I->cr.a1, NULL, 0);
    if (rc) {
        cat_fmt_err(err, errlen, "S_lin(h): %s", I->err);
        cat_integrator_free(I);
        return rc;
    }
    I->slot[0].used = ~0ull;
    if (build_records(I)) goto nomem;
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
    memset(I->Uc, 0, nb); memset(I->Wc, 0, nb);
    I->tag_static = 1;
    I->t = t0;
    I->nslack = 0;
    I->last_iter = 0;
    I->total_iter = I->total_sub = 0;
    I->err[0] = '\0';
}

int cat_static(cat_integrator *I, const double *F, const double *x)
{
    int rc, it = 0, ns = 0;
    factor_slot *lin;
    nm_coef c;
    double *xs, sg, *tmp;
    const double *y;
    I->err[0] = '\0';
    if ((rc = set_loads(I, F, x)) != 0) return rc;
    memset(&c, 0, sizeof c);                 /* a0 = a1 = 0: K (+ c g g^T) */
    memset(I->Rx, 0, (size_t)I->n * sizeof(double));
    patch_loads(I, F, I->Rx);
    I->npatch = 0;
    lin = get_factor(I, 0.0, 0.0, NULL, 0, &rc);
    if (!lin) return rc;
    rc = iterate_mk(I, &c, lin, I->Rx, &xs, &sg, &y, &it, &ns);   /* static: always MK (spec) */
    if (rc) return rc;
    if (update_history(I, xs, sg, y, NULL, I->Uc, I->Wc))
        return seterr(I, CAT_ERR_NONFINITE, "static solution is not finite");
    tmp = I->q; I->q = I->qn; I->qn = tmp;
    tmp = I->Uc; I->Uc = I->Un; I->Un = tmp;
    tmp = I->Wc; I->Wc = I->Wn; I->Wn = tmp;
    I->tag_static = 1;
    I->nslack = ns;
    if (ns) memcpy(I->slack, I->set_cur, (size_t)ns * sizeof *I->slack);
    I->last_iter = it;
    I->total_iter += it;
    return CAT_OK;
}

static void state_copy(cat_integrator *I, int save)
{
    if (save) {
        vec_copy(I, I->qs, I->q); vec_copy(I, I->Ups, I->Up); vec_copy(I, I->Wps, I->Wp);
        vec_copy(I, I->Ucs, I->Uc); vec_copy(I, I->Wcs, I->Wc);
        I->tag_static_s = I->tag_static;
        I->tag_s = I->tag;
        if (I->nslack) memcpy(I->slack_s, I->slack, (size_t)I->nslack * sizeof *I->slack);
    } else {
        vec_copy(I, I->q, I->qs); vec_copy(I, I->Up, I->Ups); vec_copy(I, I->Wp, I->Wps);
        vec_copy(I, I->Uc, I->Ucs); vec_copy(I, I->Wc, I->Wcs);
        I->tag_static = I->tag_static_s;
        I->tag = I->tag_s;
        if (I->nslack) memcpy(I->slack, I->slack_s, (size_t)I->nslack * sizeof *I->slack);
    }
}

int cat_step(cat_integrator *I, double dt, const double *F, const double *x)
{
    const double h = I->p.h;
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
    if (nsub > 1) state_copy(I, 1);       /* a failure after a good sub-step restores this */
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
    I->nslack = ns_save;
    if (k > 0) state_copy(I, 0);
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
        int j;
        if (d < 0) continue;
        j = I->pos[d];
        zz += wgt * I->q[j];
        if (!I->tag_static) vv += wgt * (I->tag.a1 * I->q[j] - I->Wp[j]);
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
    for (i = 0; i < S->n_sup; i++) out[i] = S->sup_dc[i] >= 0 ? I->q[I->pos[S->sup_dc[i]]] : 0.0;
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
int cat_fast_path(const cat_integrator *I) { return I->fast && !I->no_fast; }
void cat_use_fast_path(cat_integrator *I, int on) { I->no_fast = !on; }
double cat_time(const cat_integrator *I) { return I->t; }

static const double *natural(cat_integrator *I, const double *layout)
{
    int i;
    for (i = 0; i < I->n; i++) I->nat[i] = layout[I->pos[i]];
    return I->nat;
}

const double *cat_q(cat_integrator *I) { return natural(I, I->q); }
const double *cat_v(cat_integrator *I) { velocity_acceleration(I, I->xb, NULL); return natural(I, I->xb); }
const double *cat_a(cat_integrator *I) { velocity_acceleration(I, NULL, I->xb); return natural(I, I->xb); }

/* ---- state serialisation ---------------------------------------------------------- *
 * Layout (native byte order; a state is only meaningful for the same build and system):
 *   u32 magic 'CATS', u32 layout version 3, i32 n, i32 n_droppers, i32 bandwidth,
 *   i32 law, i32 algorithm, i32 n_slack, i32 tag_static, i32 0,
 *   f64 h, kappa, beta, gamma (identity of the trajectory: restore refuses a mismatch),
 *   f64 t, f64 h of the step that produced q,
 *   i64 last_iter, i64 total_iter, i64 total_substeps,
 *   i32 slack[n_droppers] (first n_slack used, rest 0),
 *   f64 q[n], u_prev[n], w_prev[n], u_cur[n], w_cur[n]   (natural order; the kernel's own
 *   state representation, see the header comment: v and a follow from q and the "prev"
 *   history, the next step uses the "cur" one).
 * The factor cache is not saved: its contents never change results. */
#define STATE_MAGIC 0x53544143u   /* "CATS" little-endian */
#define STATE_VERSION 3u
#define STATE_VECS 5

size_t cat_system_state_size(const cat_system *S)
{
    return 2 * 4 + 8 * 4 + 6 * 8 + 3 * 8 + (size_t)S->n_drop * 4 + STATE_VECS * (size_t)S->n * 8;
}

size_t cat_state_size(const cat_integrator *I) { return cat_system_state_size(I->sys); }

static unsigned char *put(unsigned char *p, const void *src, size_t n) { memcpy(p, src, n); return p + n; }
static const unsigned char *get(const unsigned char *p, void *dst, size_t n) { memcpy(dst, p, n); return p + n; }

int cat_state_save(const cat_integrator *I, void *buf, size_t len)
{
    unsigned char *p = buf;
    const double *vecs[STATE_VECS];
    uint32_t u;
    int32_t hd[8];
    double dd[6];
    int64_t ll[3];
    int i, k;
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
    vecs[0] = I->q; vecs[1] = I->Up; vecs[2] = I->Wp; vecs[3] = I->Uc; vecs[4] = I->Wc;
    for (k = 0; k < STATE_VECS; k++)
        for (i = 0; i < I->n; i++) p = put(p, &vecs[k][I->pos[i]], 8);
    return CAT_OK;
}

int cat_state_restore(cat_integrator *I, const void *buf, size_t len)
{
    const unsigned char *p = buf, *ps;
    double *vecs[STATE_VECS];
    uint32_t magic, ver;
    int32_t hd[8], prev = -1, s;
    double dd[6];
    int64_t ll[3];
    int i, k;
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
    vecs[0] = I->q; vecs[1] = I->Up; vecs[2] = I->Wp; vecs[3] = I->Uc; vecs[4] = I->Wc;
    for (k = 0; k < STATE_VECS; k++)
        for (i = 0; i < I->n; i++) p = get(p, &vecs[k][I->pos[i]], 8);
    return CAT_OK;
}
