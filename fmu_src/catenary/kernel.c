/*
 * Catenary integrator: Newmark with bilinear droppers, MK or MI iteration, exactly the
 * algorithm of docs/architecture.md ("Step algorithm") and catenary_model/solver.py.
 *
 * Performance notes (this is the product's fast path):
 *  - Every buffer is allocated in cat_integrator_new; cat_step and cat_static allocate
 *    nothing.
 *  - Vectors are "padded": b zeros before element 0 and after element n-1, so the band
 *    matrix-vector products and the triangular solves need no bounds tests.
 *  - M and C are copied into a padded diagonal-major layout so the history term
 *    M u + C w is one fused, branch-free pass.
 *  - Factorisations live in a small cache of slots keyed by (a0, a1, slack set); slot 0
 *    (S_lin at h) is pinned.  MK thus refactorises only when the slack set of a corrected
 *    iteration differs from the cached ones; MI only ever uses S_lin.  Factorising the same
 *    matrix always gives the same bits, so the cache contents never change results
 *    (required for bit-identical continuation after a state restore).
 *  - The EA rank-1 term is Sherman-Morrison on top of each factorisation: y = A^-1 g is
 *    computed once per slot.
 */
#include "internal.h"
#include "banded.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__)
#define CAT_INLINE static inline __attribute__((always_inline))
#else
#define CAT_INLINE static inline
#endif

#define NSLOT 4          /* pinned S_lin(h) + 3 LRU: corrected(h), short sub-step, static */

typedef struct {
    double h, gamma, a0, a1, a2, a3, a4, a5;
} nm_coef;

typedef struct {
    int valid;
    double a0, a1;                 /* key: Newmark coefficients ... */
    int nset;                      /* ... and the sorted slack set */
    int *set;
    double *f;                     /* banded LDL^T factor, cat_band_len(n, b) */
    double *y;                     /* A^-1 g (n), for Sherman-Morrison */
    double smc;                    /* c / (1 + c g^T y) */
    unsigned long long used;       /* LRU stamp */
} factor_slot;

struct cat_integrator {
    const cat_system *sys;
    cat_params p;
    int n, b, nd;
    size_t stride;                 /* n + 2b: length of a padded vector / diagonal */
    nm_coef cf;                    /* coefficients of the regular step h */
    double omk;                    /* 1 - kappa */
    int continuous;

    double *Mp, *Cp;               /* padded diagonal-major M and C (diag d at d*stride + b) */
    double *dsl;                   /* delta_s = -R0/k per dropper */
    double *dkw;                   /* (1 - kappa) k per dropper */
    int g_lo, g_hi;                /* non-zero range of g (the messenger DOFs) */

    /* state (padded vectors: pointers to element 0) */
    double *q, *v, *a, *qn, *vn, *an;
    double t;
    int nslack;
    int *slack;                    /* sorted indices of slack droppers, last converged step */
    int last_iter;
    long long total_iter, total_sub, n_fact;

    /* copy at the start of a multi-sub-step call, for rollback */
    double *qs, *vs, *as;
    int *slack_s;

    /* workspaces */
    double *ub, *wb, *rhs0, *xb;   /* padded */
    int *set_cur, *set_new;
    int *ld_d;                     /* 2 per load: DOFs (-1 fixed) */
    double *ld_w;                  /* 2 per load: weights */

    factor_slot slot[NSLOT];
    unsigned long long clock;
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

static double *new_padded(size_t stride, int b)
{
    double *p = calloc(stride, sizeof *p);
    return p ? p + b : NULL;
}

static void free_padded(double *p, int b)
{
    if (p) free(p - b);
}

/* ---- factor cache ------------------------------------------------------------------ */

/* x <- (A + c g g^T)^-1 x, x padded. */
static void slot_solve(const cat_integrator *I, const factor_slot *s, double *x)
{
    const cat_system *S = I->sys;
    cat_band_solve(I->n, I->b, s->f, x);
    if (S->ea_c != 0.0) {
        const double *g = S->g, *y = s->y;
        double t = 0.0, k;
        int i;
        for (i = I->g_lo; i < I->g_hi; i++) t += g[i] * x[i];
        k = s->smc * t;
        for (i = 0; i < I->n; i++) x[i] -= y[i] * k;
    }
}

/* Assemble a0 M + a1 C + K - sum_{j in set} (1-kappa) k_j b_j b_j^T into the slot (row-wise
 * layout) and factorise it.  The summation order is fixed (sorted set), so the same key
 * always gives the same bits. */
static int slot_build(cat_integrator *I, factor_slot *s, double a0, double a1, const int *set, int nset)
{
    const cat_system *S = I->sys;
    const int n = I->n, b = I->b, w = b + 1;
    double *f = s->f;
    int i, k, bad;
    s->valid = 0;
    memset(f, 0, cat_band_len(n, b) * sizeof *f);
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
    bad = cat_band_ldlt(n, b, f);
    if (bad >= 0)
        return seterr(I, CAT_ERR_SINGULAR,
                      "effective matrix (a0 = %.6g, a1 = %.6g, %d slack droppers) is not positive "
                      "definite at dof %d", a0, a1, nset, bad);
    s->smc = 0.0;
    if (S->ea_c != 0.0) {
        double *x = I->xb, gy = 0.0, den;
        memcpy(x, S->g, (size_t)n * sizeof *x);
        cat_band_solve(n, b, f, x);
        for (i = I->g_lo; i < I->g_hi; i++) gy += S->g[i] * x[i];
        den = 1.0 + S->ea_c * gy;
        if (!(den > 0.0) || !isfinite(den))
            return seterr(I, CAT_ERR_SINGULAR, "EA rank-1 update makes the effective matrix singular "
                          "(1 + c g'A^-1 g = %.6g)", den);
        memcpy(s->y, x, (size_t)n * sizeof *x);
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

/* S(q) = { j : q[m] - q[c] < delta_s } (strict), as a sorted list. */
static int slack_set(const cat_integrator *I, const double *q, int *out)
{
    const cat_system *S = I->sys;
    const int *dm = S->drop_m, *dc = S->drop_c;
    const double *ds = I->dsl;
    int j, k = 0;
    for (j = 0; j < I->nd; j++)
        if (q[dm[j]] - q[dc[j]] < ds[j]) out[k++] = j;
    return k;
}

static int same_set(const int *a, int na, const int *b, int nb)
{
    return na == nb && (na == 0 || memcmp(a, b, (size_t)na * sizeof *a) == 0);
}

/* ---- one sub-step ---------------------------------------------------------------- */

/* rhs0 = M u + C w with u, w padded; one fused pass over the band (rows of the symmetric
 * product: upper part from diagonal d at i, lower part from diagonal d at i-d). */
CAT_INLINE void history_T(int n, int b, size_t st, const double *Mp, const double *Cp,
                          const double *u, const double *w, double *y)
{
    int i, d;
    for (i = 0; i < n; i++) {
        double s = Mp[i] * u[i] + Cp[i] * w[i];
        for (d = 1; d <= b; d++) {
            const double *Md = Mp + (size_t)d * st, *Cd = Cp + (size_t)d * st;
            s += (Md[i] * u[i + d] + Cd[i] * w[i + d]) + (Md[i - d] * u[i - d] + Cd[i - d] * w[i - d]);
        }
        y[i] = s;
    }
}

static void history(const cat_integrator *I, const nm_coef *c, double *y)
{
    const int n = I->n;
    const double *q = I->q, *v = I->v, *a = I->a;
    double *u = I->ub, *w = I->wb;
    const double a0 = c->a0, a2 = c->a2, a3 = c->a3, a1 = c->a1, a4 = c->a4, a5 = c->a5;
    int i;
    for (i = 0; i < n; i++) {
        u[i] = a0 * q[i] + a2 * v[i] + a3 * a[i];
        w[i] = a1 * q[i] + a4 * v[i] + a5 * a[i];
    }
    switch (I->b) {
    case 0: history_T(n, 0, I->stride, I->Mp, I->Cp, u, w, y); break;
    case 1: history_T(n, 1, I->stride, I->Mp, I->Cp, u, w, y); break;
    case 2: history_T(n, 2, I->stride, I->Mp, I->Cp, u, w, y); break;
    case 3: history_T(n, 3, I->stride, I->Mp, I->Cp, u, w, y); break;
    case 4: history_T(n, 4, I->stride, I->Mp, I->Cp, u, w, y); break;
    default: history_T(n, I->b, I->stride, I->Mp, I->Cp, u, w, y); break;
    }
}

static void add_loads(const cat_integrator *I, const double *F, double *y)
{
    int J, k;
    for (J = 0; J < I->p.n_loads; J++)
        for (k = 0; k < 2; k++) {
            const int d = I->ld_d[2 * J + k];
            if (d >= 0) y[d] += F[J] * I->ld_w[2 * J + k];
        }
}

/* MK: S_1 = {}; solve with the matrix corrected for S_i; S_{i+1} = S(q); stop when equal.
 * Result in I->qn, its slack set in I->set_cur (count returned via *ns). */
static int iterate_mk(cat_integrator *I, const nm_coef *c, factor_slot *lin, int *iters, int *ns)
{
    const cat_system *S = I->sys;
    const int n = I->n;
    double *x = I->qn;
    int ncur = 0, it, rc = CAT_OK, k;
    for (it = 1; it <= I->p.max_iter; it++) {
        factor_slot *fs = lin;
        int nnew, *tmp;
        memcpy(x, I->rhs0, (size_t)n * sizeof *x);
        if (ncur && I->omk != 0.0) {
            fs = get_factor(I, c->a0, c->a1, I->set_cur, ncur, &rc);
            if (!fs) return rc;
            if (I->continuous)
                for (k = 0; k < ncur; k++) {
                    const int j = I->set_cur[k];
                    const double v = I->dkw[j] * I->dsl[j];
                    x[S->drop_m[j]] -= v;
                    x[S->drop_c[j]] += v;
                }
        }
        slot_solve(I, fs, x);
        nnew = slack_set(I, x, I->set_new);
        if (same_set(I->set_new, nnew, I->set_cur, ncur)) {
            *iters = it;
            *ns = ncur;
            return CAT_OK;
        }
        tmp = I->set_cur; I->set_cur = I->set_new; I->set_new = tmp;
        ncur = nnew;
    }
    return seterr(I, CAT_ERR_NOCONV, "MK: slack set not settled after %d iterations (%d slack droppers)",
                  I->p.max_iter, ncur);
}

/* MI: q^1 = S_lin^-1 rhs; q^{i+1} = S_lin^-1 (rhs + f_nl(q^i)).  Converged at i = 1 if
 * S(q^1) is empty, else at the first i >= 2 with max|q^i - q^(i-1)| <= tol. */
static int iterate_mi(cat_integrator *I, factor_slot *lin, int *iters, int *ns)
{
    const cat_system *S = I->sys;
    const int n = I->n;
    double *x = I->qn, *prev = I->xb, *tmp;
    int it, i, k, nset;
    double diff = 0.0;
    memcpy(x, I->rhs0, (size_t)n * sizeof *x);
    slot_solve(I, lin, x);
    nset = slack_set(I, x, I->set_cur);
    if (nset == 0) { *iters = 1; *ns = 0; return CAT_OK; }
    for (it = 2; it <= I->p.max_iter; it++) {
        tmp = prev; prev = x; x = tmp;
        memcpy(x, I->rhs0, (size_t)n * sizeof *x);
        for (k = 0; k < nset; k++) {
            const int j = I->set_cur[k], m = S->drop_m[j], c = S->drop_c[j];
            const double delta = prev[m] - prev[c];
            const double amp = I->dkw[j] * (I->continuous ? delta - I->dsl[j] : delta);
            x[m] += amp;
            x[c] -= amp;
        }
        slot_solve(I, lin, x);
        diff = 0.0;
        for (i = 0; i < n; i++) {
            const double d = fabs(x[i] - prev[i]);
            diff = d > diff ? d : diff;
            if (d != d) diff = d;             /* keep a NaN visible */
        }
        nset = slack_set(I, x, I->set_cur);
        if (diff != diff) break;
        if (diff <= I->p.tol) {
            if (x != I->qn) memcpy(I->qn, x, (size_t)n * sizeof *x);
            *iters = it;
            *ns = nset;
            return CAT_OK;
        }
    }
    if (diff != diff) return seterr(I, CAT_ERR_NONFINITE, "MI: iteration produced NaN");
    return seterr(I, CAT_ERR_NOCONV, "MI: not converged to %g m after %d iterations (last change %.3g m, "
                  "%d slack droppers)", I->p.tol, I->p.max_iter, diff, nset);
}

static void swap_state(cat_integrator *I)
{
    double *t;
    t = I->q; I->q = I->qn; I->qn = t;
    t = I->v; I->v = I->vn; I->vn = t;
    t = I->a; I->a = I->an; I->an = t;
}

/* One Newmark sub-step with coefficients c; on success the state advances, on failure
 * q, v, a, t and the slack set are untouched (only qn/vn/an and workspaces written). */
static int substep(cat_integrator *I, const nm_coef *c, factor_slot *lin, const double *F, int *iters)
{
    const int n = I->n;
    int rc, ns = 0, i;
    double chk = 0.0;
    history(I, c, I->rhs0);
    add_loads(I, F, I->rhs0);
    if (I->p.algorithm == CAT_ALG_MK) rc = iterate_mk(I, c, lin, iters, &ns);
    else rc = iterate_mi(I, lin, iters, &ns);
    if (rc) return rc;
    {
        const double *q = I->q, *v = I->v, *a = I->a, *qn = I->qn;
        double *vn = I->vn, *an = I->an;
        const double a0 = c->a0, a2 = c->a2, a3 = c->a3, h = c->h, g = c->gamma, g1 = 1.0 - c->gamma;
        for (i = 0; i < n; i++) {
            an[i] = a0 * (qn[i] - q[i]) - a2 * v[i] - a3 * a[i];
            vn[i] = v[i] + h * (g1 * a[i] + g * an[i]);
            chk += an[i] * 0.0 + vn[i] * 0.0;      /* NaN iff something is not finite */
        }
    }
    if (chk != 0.0)
        return seterr(I, CAT_ERR_NONFINITE, "step produced non-finite displacement/velocity/acceleration");
    swap_state(I);
    I->t += c->h;
    I->nslack = ns;
    if (ns) memcpy(I->slack, I->set_cur, (size_t)ns * sizeof *I->slack);
    return CAT_OK;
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

/* ---- public API ------------------------------------------------------------------- */

void cat_integrator_free(cat_integrator *I)
{
    int i, b;
    if (!I) return;
    b = I->b;
    free_padded(I->Mp, b); free_padded(I->Cp, b);
    free(I->dsl); free(I->dkw);
    free_padded(I->q, b); free_padded(I->v, b); free_padded(I->a, b);
    free_padded(I->qn, b); free_padded(I->vn, b); free_padded(I->an, b);
    free_padded(I->qs, b); free_padded(I->vs, b); free_padded(I->as, b);
    free(I->slack); free(I->slack_s);
    free_padded(I->ub, b); free_padded(I->wb, b); free_padded(I->rhs0, b); free_padded(I->xb, b);
    free(I->set_cur); free(I->set_new);
    free(I->ld_d); free(I->ld_w);
    for (i = 0; i < NSLOT; i++) {
        free(I->slot[i].set); free(I->slot[i].f); free(I->slot[i].y);
    }
    free(I);
}

static size_t nonzero(size_t n) { return n ? n : 1u; }   /* calloc(0) may return NULL */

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
    cat_integrator *I;
    int n, b, nd, i, d, rc;
    size_t st;
    if (out) *out = NULL;
    if (err && errlen) err[0] = '\0';
    if (!S || !p || !out) { cat_fmt_err(err, errlen, "null argument"); return CAT_ERR_ARG; }
    if (!check_params(p, err, errlen)) return CAT_ERR_ARG;
    I = calloc(1, sizeof *I);
    if (!I) { cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
    I->sys = S;
    I->p = *p;
    n = I->n = S->n;
    b = I->b = S->b;
    nd = I->nd = S->n_drop;
    st = I->stride = (size_t)n + 2u * (size_t)b;
    I->cf = coef_of(p->h, p->beta, p->gamma);
    I->omk = 1.0 - p->kappa;
    I->continuous = p->law == CAT_LAW_CONTINUOUS;

#define ALLOC(ptr, cnt) do { (ptr) = calloc(nonzero((size_t)(cnt)), sizeof *(ptr)); if (!(ptr)) goto nomem; } while (0)
#define ALLOCP(ptr) do { (ptr) = new_padded(st, b); if (!(ptr)) goto nomem; } while (0)
    I->Mp = calloc((size_t)(b + 1) * st, sizeof *I->Mp);
    if (!I->Mp) goto nomem;
    I->Mp += b;
    I->Cp = calloc((size_t)(b + 1) * st, sizeof *I->Cp);
    if (!I->Cp) goto nomem;
    I->Cp += b;
    for (d = 0; d <= b; d++) {
        memcpy(I->Mp + (size_t)d * st, S->M + (size_t)d * n, (size_t)(n - d) * sizeof(double));
        memcpy(I->Cp + (size_t)d * st, S->C + (size_t)d * n, (size_t)(n - d) * sizeof(double));
    }
    ALLOC(I->dsl, nd); ALLOC(I->dkw, nd);
    for (i = 0; i < nd; i++) {
        I->dsl[i] = -S->drop_R0[i] / S->drop_k[i];
        I->dkw[i] = I->omk * S->drop_k[i];
    }
    I->g_lo = n; I->g_hi = 0;
    for (i = 0; i < n; i++)
        if (S->g[i] != 0.0) { if (i < I->g_lo) I->g_lo = i; I->g_hi = i + 1; }
    if (I->g_hi == 0) I->g_lo = 0;
    ALLOCP(I->q); ALLOCP(I->v); ALLOCP(I->a); ALLOCP(I->qn); ALLOCP(I->vn); ALLOCP(I->an);
    ALLOCP(I->qs); ALLOCP(I->vs); ALLOCP(I->as);
    ALLOCP(I->ub); ALLOCP(I->wb); ALLOCP(I->rhs0); ALLOCP(I->xb);
    ALLOC(I->slack, nd); ALLOC(I->slack_s, nd); ALLOC(I->set_cur, nd); ALLOC(I->set_new, nd);
    ALLOC(I->ld_d, 2 * p->n_loads); ALLOC(I->ld_w, 2 * p->n_loads);
    for (i = 0; i < NSLOT; i++) {
        ALLOC(I->slot[i].set, nd);
        ALLOC(I->slot[i].f, cat_band_len(n, b));
        ALLOC(I->slot[i].y, n);
    }
#undef ALLOC
#undef ALLOCP
    rc = slot_build(I, &I->slot[0], I->cf.a0, I->cf.a1, NULL, 0);
    if (rc) {
        cat_fmt_err(err, errlen, "S_lin(h): %s", I->err);
        cat_integrator_free(I);
        return rc;
    }
    I->slot[0].used = ~0ull;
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
    memset(I->q, 0, nb); memset(I->v, 0, nb); memset(I->a, 0, nb);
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
    I->err[0] = '\0';
    if ((rc = set_loads(I, F, x)) != 0) return rc;
    memset(&c, 0, sizeof c);                 /* a0 = a1 = 0: K (+ c g g^T) */
    memset(I->rhs0, 0, (size_t)n * sizeof(double));
    add_loads(I, F, I->rhs0);
    lin = get_factor(I, 0.0, 0.0, NULL, 0, &rc);
    if (!lin) return rc;
    rc = iterate_mk(I, &c, lin, &it, &ns);       /* static: always MK (spec) */
    if (rc) return rc;
    {
        double chk = 0.0;
        int i;
        for (i = 0; i < n; i++) chk += I->qn[i] * 0.0;
        if (chk != 0.0) return seterr(I, CAT_ERR_NONFINITE, "static solution is not finite");
    }
    { double *t = I->q; I->q = I->qn; I->qn = t; }
    memset(I->v, 0, (size_t)n * sizeof(double));
    memset(I->a, 0, (size_t)n * sizeof(double));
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
    double ratio, rest;
    long long n_full, k, nsub;
    int rc, worst = 0, extra;
    long long sum_it = 0;
    nm_coef cr;
    double t_save;
    int ns_save;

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
        memcpy(I->qs, I->q, nb); memcpy(I->vs, I->v, nb); memcpy(I->as, I->a, nb);
        if (ns_save) memcpy(I->slack_s, I->slack, (size_t)ns_save * sizeof *I->slack);
    }
    for (k = 0; k < nsub; k++) {
        int it = 0;
        factor_slot *lin;
        const nm_coef *c = k < n_full ? &I->cf : &cr;
        if (k < n_full) lin = &I->slot[0];
        else {
            lin = get_factor(I, cr.a0, cr.a1, NULL, 0, &rc);
            if (!lin) goto fail;
        }
        rc = substep(I, c, lin, F, &it);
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
        memcpy(I->q, I->qs, nb); memcpy(I->v, I->vs, nb); memcpy(I->a, I->as, nb);
        if (ns_save) memcpy(I->slack, I->slack_s, (size_t)ns_save * sizeof *I->slack);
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
    int e, d0, d1;
    double t, zz = 0.0, vv = 0.0;
    if (!locate(S, x, &e, &t))
        return seterr(I, CAT_ERR_ARG, "position %.17g m is outside the contact wire [%.17g, %.17g] m",
                      x, S->wire_x[0], S->wire_x[S->n_wire - 1]);
    d0 = S->wire_dof[e];
    d1 = S->wire_dof[e + 1];
    if (d0 >= 0) { zz += (1.0 - t) * I->q[d0]; vv += (1.0 - t) * I->v[d0]; }
    if (d1 >= 0) { zz += t * I->q[d1]; vv += t * I->v[d1]; }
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
double cat_time(const cat_integrator *I) { return I->t; }
const double *cat_q(const cat_integrator *I) { return I->q; }
const double *cat_v(const cat_integrator *I) { return I->v; }
const double *cat_a(const cat_integrator *I) { return I->a; }

/* ---- state serialisation ---------------------------------------------------------- *
 * Layout (native byte order; a state is only meaningful for the same build and system):
 *   u32 magic 'CATS', u32 layout version 1, i32 n, i32 n_droppers, i32 bandwidth,
 *   i32 law, i32 algorithm, i32 n_slack,
 *   f64 h, kappa, beta, gamma (identity of the trajectory: restore refuses a mismatch),
 *   f64 t, i64 last_iter, i64 total_iter, i64 total_substeps,
 *   i32 slack[n_droppers] (first n_slack used, rest 0),
 *   f64 q[n], v[n], a[n].
 * The factor cache is not saved: its contents never change results. */
#define STATE_MAGIC 0x53544143u   /* "CATS" little-endian */

size_t cat_state_size(const cat_integrator *I)
{
    return 8 * 4 + 4 * 8 + 8 + 3 * 8 + (size_t)I->nd * 4 + 3 * (size_t)I->n * 8;
}

static unsigned char *put(unsigned char *p, const void *src, size_t n) { memcpy(p, src, n); return p + n; }
static const unsigned char *get(const unsigned char *p, void *dst, size_t n) { memcpy(dst, p, n); return p + n; }

int cat_state_save(const cat_integrator *I, void *buf, size_t len)
{
    unsigned char *p = buf;
    uint32_t u;
    int32_t hd[6];
    double dd[5];
    int64_t ll[3];
    int32_t z = 0;
    int i;
    if (!buf || len < cat_state_size(I)) return CAT_ERR_ARG;
    u = STATE_MAGIC; p = put(p, &u, 4);
    u = 1; p = put(p, &u, 4);
    hd[0] = I->n; hd[1] = I->nd; hd[2] = I->b; hd[3] = I->p.law; hd[4] = I->p.algorithm; hd[5] = I->nslack;
    p = put(p, hd, sizeof hd);
    dd[0] = I->p.h; dd[1] = I->p.kappa; dd[2] = I->p.beta; dd[3] = I->p.gamma; dd[4] = I->t;
    p = put(p, dd, sizeof dd);
    ll[0] = I->last_iter; ll[1] = I->total_iter; ll[2] = I->total_sub;
    p = put(p, ll, sizeof ll);
    for (i = 0; i < I->nd; i++) {
        int32_t s = i < I->nslack ? I->slack[i] : z;
        p = put(p, &s, 4);
    }
    p = put(p, I->q, (size_t)I->n * 8);
    p = put(p, I->v, (size_t)I->n * 8);
    put(p, I->a, (size_t)I->n * 8);
    return CAT_OK;
}

int cat_state_restore(cat_integrator *I, const void *buf, size_t len)
{
    const unsigned char *p = buf;
    uint32_t magic, ver;
    int32_t hd[6];
    double dd[5];
    int64_t ll[3];
    int i;
    I->err[0] = '\0';
    if (!buf || len != cat_state_size(I))
        return seterr(I, CAT_ERR_STATE, "state buffer has %lu bytes, expected %lu",
                      (unsigned long)len, (unsigned long)cat_state_size(I));
    p = get(p, &magic, 4);
    p = get(p, &ver, 4);
    if (magic != STATE_MAGIC || ver != 1) return seterr(I, CAT_ERR_STATE, "not a catenary state buffer");
    p = get(p, hd, sizeof hd);
    p = get(p, dd, sizeof dd);
    p = get(p, ll, sizeof ll);
    if (hd[0] != I->n || hd[1] != I->nd || hd[2] != I->b || hd[3] != I->p.law || hd[4] != I->p.algorithm
        || hd[5] < 0 || hd[5] > I->nd || dd[0] != I->p.h || dd[1] != I->p.kappa || dd[2] != I->p.beta
        || dd[3] != I->p.gamma)
        return seterr(I, CAT_ERR_STATE, "state belongs to another system or parameter set");
    /* validate the slack list before touching the state */
    {
        const unsigned char *ps = p;
        int32_t prev = -1, s;
        for (i = 0; i < hd[5]; i++) {
            ps = get(ps, &s, 4);
            if (s <= prev || s >= I->nd) return seterr(I, CAT_ERR_STATE, "corrupt slack set in state buffer");
            prev = s;
        }
    }
    I->nslack = hd[5];
    I->t = dd[4];
    I->last_iter = (int)ll[0];
    I->total_iter = ll[1];
    I->total_sub = ll[2];
    for (i = 0; i < I->nd; i++) {
        int32_t s;
        p = get(p, &s, 4);
        if (i < I->nslack) I->slack[i] = s;
    }
    p = get(p, I->q, (size_t)I->n * 8);
    p = get(p, I->v, (size_t)I->n * 8);
    get(p, I->a, (size_t)I->n * 8);
    return CAT_OK;
}
