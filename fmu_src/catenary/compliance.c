/*
 * The look-ahead of the coming step and its contact compliance (kernel.h, "look-ahead"),
 * for the exact coupling scheme of the master (docs/coupling.md, "compliance").
 *
 * A regular step of h is q+ = q1 + Z phi: q1 = S^-1 (f + M u + C w) with S = A + c g g^T
 * (A banded, the EA term by Sherman-Morrison, y = A^-1 g), f = sum_J F_J N_J, and the
 * dropper-space correction Z phi of the slack set (dropper_space.c).  The look-ahead is
 * that step computed into q_next, u_next, w_next (the buffers a step writes before its
 * commit) with phi held back ("deferred": dropper_space.c hands it here).  So
 *
 *   * another F with the same x is the linear correction q1 += sum_J dF_J xi_J,
 *     xi_J = S^-1 N_J = zeta_J - s (y^T N_J) y, zeta_J = A^-1 N_J (s = c/(1 + c g^T y)),
 *     followed by the dropper iteration from its first iterate again, exactly as a fresh
 *     step at that F would run it;
 *   * zeta_J = (1-t) zeta_a + t zeta_b for the two nodes of the wire element under x_J, and
 *     zeta_d = A^-1 e_d decays within a few elements (a0 M dominates A): it is solved once
 *     per contact-wire node on first use and kept on the window where it exceeds 1e-17 of
 *     its maximum, as the dropper columns are;
 *   * the compliance dz_K/dF_J = N_K^T xi_J + sum_{k in S} e_K[k] W_k X[k, J] + [K = J] l_K,
 *     e_J[k] = b_k^T xi_J (= N_J^T Z e_k by symmetry), X = (I - G_SS W_S)^-1 E_S, l the local
 *     deflection; dv/dF = a1 (dz/dF without l), since v+ = a1 q+ - w.
 *
 * With k >= 2 EA terms (a window over k sections, k <= CAT_MAX_EA_TERMS) the same with
 * S^-1 = A^-1 - Y W Y^T (Woodbury, Y = A^-1 G, W = (C^-1 + G^T Y)^-1): y^T N_J becomes the
 * k-vector Y^T N_J (yN, k per load), s (y^T N_K)(y^T N_J) becomes (Y^T N_K)^T W (Y^T N_J),
 * and the pending EA part tau a k-vector (tau_m; the correction is -Y W tau_m).
 *
 * The trial is tied to the state it started from by the time, the counters, the buffer
 * pointers and samples of q, u, w (and cleared by cat_lookahead_discard).
 */
#include "internal.h"

#include <math.h>
#include <string.h>

#define LA_CUTOFF 1e-17      /* response windows: |zeta_d| above this fraction of its maximum */
#define LA_MAX_SET 64        /* as DS_MAX_SLACK */
#define LA_SAMPLES 8

struct cat_lookahead {
    int n_loads, n_nodes;
    /* per contact-wire node: window [lo, lo + len) of A^-1 e_dof (natural), len < 0: not solved */
    int *node_lo, *node_len;
    size_t *node_off;
    double *pool;
    size_t pool_len, pool_cap;
    double *nat;                 /* natural n: a local solution */
    double *band;                /* local LDL^T factors */
    size_t band_cap;
    /* per load: element nodes, weights, response zeta_J on [lo[J], hi[J]) (natural, n each) */
    int *node0, *lo, *hi;
    double *w0, *resp, *yN, *loc;
    /* the trial */
    int valid, deferring, committing, it, ns;
    double tau;                  /* EA part of the corrections not yet applied (ds: cat_lookahead_tau) */
    double tau_m[CAT_MAX_EA_TERMS];   /* k >= 2 EA terms: the same, per term (cat_lookahead_tau_multi) */
    int n_terms;                 /* yN entries per load: k >= 2 EA terms, else 1 */
    double t;
    long long substeps, iters;
    const double *q_ptr, *u_ptr, *w_ptr;
    double sample[3 * LA_SAMPLES];
    double *F, *x;
    int *set, *set_before;       /* slack set of the trial (sorted); before a correction */
    double *phi;                 /* deferred correction, on phi_set */
    int *phi_set, n_phi;
    /* results */
    double *z, *v, *cz, *cv;
    double *E, *X, *Mm;          /* LA_MAX_SET x n_loads, LA_MAX_SET x n_loads, LA_MAX_SET^2 */
    int *piv;
    long long counts[4];
};

typedef struct cat_lookahead lookahead;

void cat_lookahead_free(cat_integrator *I)
{
    lookahead *L = I->lookahead;
    const cat_allocator *a = &I->alloc;
    if (!L) return;
    cat_mem_free(a, L->node_lo); cat_mem_free(a, L->node_len); cat_mem_free(a, L->node_off);
    cat_mem_free(a, L->pool);
    cat_mem_free(a, L->nat); cat_mem_free(a, L->band);
    cat_mem_free(a, L->node0); cat_mem_free(a, L->lo); cat_mem_free(a, L->hi);
    cat_mem_free(a, L->w0); cat_mem_free(a, L->resp); cat_mem_free(a, L->yN); cat_mem_free(a, L->loc);
    cat_mem_free(a, L->F); cat_mem_free(a, L->x); cat_mem_free(a, L->set); cat_mem_free(a, L->set_before);
    cat_mem_free(a, L->phi); cat_mem_free(a, L->phi_set);
    cat_mem_free(a, L->z); cat_mem_free(a, L->v); cat_mem_free(a, L->cz); cat_mem_free(a, L->cv);
    cat_mem_free(a, L->E); cat_mem_free(a, L->X); cat_mem_free(a, L->Mm); cat_mem_free(a, L->piv);
    cat_mem_free(a, L);
    I->lookahead = NULL;
}

static lookahead *la_get(cat_integrator *I)
{
    const cat_allocator *a = &I->alloc;
    const int n = I->n_dof, P = I->par.n_loads > 0 ? I->par.n_loads : 1, nd = I->n_droppers + 1;
    lookahead *L;
    int e;
    if (I->lookahead) return I->lookahead;
    L = cat_mem_calloc(a, 1, sizeof *L);
    if (!L) return NULL;
    I->lookahead = L;
    L->n_loads = I->par.n_loads;
    L->n_nodes = I->sys->n_wire_nodes;
    L->n_terms = I->n_multi ? I->n_multi : 1;
#define LA_ALLOC(ptr, cnt) if (!((ptr) = cat_mem_calloc(a, (size_t)(cnt), sizeof *(ptr)))) goto nomem
    LA_ALLOC(L->node_lo, L->n_nodes);
    LA_ALLOC(L->node_len, L->n_nodes);
    LA_ALLOC(L->node_off, L->n_nodes);
    LA_ALLOC(L->nat, n);
    LA_ALLOC(L->node0, P); LA_ALLOC(L->lo, P); LA_ALLOC(L->hi, P);
    LA_ALLOC(L->w0, P); LA_ALLOC(L->resp, (size_t)P * n); LA_ALLOC(L->yN, (size_t)P * L->n_terms); LA_ALLOC(L->loc, P);
    LA_ALLOC(L->F, P); LA_ALLOC(L->x, P); LA_ALLOC(L->set, nd); LA_ALLOC(L->set_before, nd);
    LA_ALLOC(L->phi, nd); LA_ALLOC(L->phi_set, nd);
    LA_ALLOC(L->z, P); LA_ALLOC(L->v, P); LA_ALLOC(L->cz, P * P); LA_ALLOC(L->cv, P * P);
    LA_ALLOC(L->E, (size_t)LA_MAX_SET * P); LA_ALLOC(L->X, (size_t)LA_MAX_SET * P);
    LA_ALLOC(L->Mm, (size_t)LA_MAX_SET * LA_MAX_SET); LA_ALLOC(L->piv, LA_MAX_SET);
#undef LA_ALLOC
    for (e = 0; e < L->n_nodes; e++) L->node_len[e] = -1;
    return L;
nomem:
    cat_lookahead_free(I);
    return NULL;
}

void cat_lookahead_discard(cat_integrator *I)
{
    if (I != NULL && I->lookahead) {
        I->lookahead->valid = 0;
        I->lookahead->tau = 0.0;
        memset(I->lookahead->tau_m, 0, sizeof I->lookahead->tau_m);
    }
}

void cat_lookahead_counts(const cat_integrator *I, long long out[4])
{
    int k;
    for (k = 0; k < 4; k++) out[k] = I->lookahead ? I->lookahead->counts[k] : 0;
}

double cat_lookahead_tau(const cat_integrator *I)
{
    const lookahead *L = I->lookahead;
    return (L && (L->deferring || L->committing)) ? L->tau : 0.0;
}

const double *cat_lookahead_tau_multi(const cat_integrator *I)
{
    const lookahead *L = I->lookahead;
    int t;
    if (!L || !(L->deferring || L->committing) || !I->n_multi) return NULL;
    for (t = 0; t < I->n_multi; t++) if (L->tau_m[t] != 0.0) return L->tau_m;
    return NULL;
}

static int any_tau_m(const cat_integrator *I, const lookahead *L)
{
    int t;
    for (t = 0; t < I->n_multi; t++) if (L->tau_m[t] != 0.0) return 1;
    return 0;
}

/* (W v)_a, k >= 2 EA terms */
static void multi_w_times(const cat_integrator *I, const double *v, double *out)
{
    const int K = I->n_multi;
    const double *Wm = I->cache.slot[0].multi_w;
    int a, b;
    for (a = 0; a < K; a++) {
        double t = 0.0;
        for (b = 0; b < K; b++) t += Wm[a * K + b] * v[b];
        out[a] = t;
    }
}

/* u^T W v */
static double multi_form(const cat_integrator *I, const double *u, const double *v)
{
    double wv[CAT_MAX_EA_TERMS], t = 0.0;
    int a;
    multi_w_times(I, v, wv);
    for (a = 0; a < I->n_multi; a++) t += u[a] * wv[a];
    return t;
}

int cat_lookahead_defer(cat_integrator *I, const double *f, const int *sup, int nsup)
{
    lookahead *L = I->lookahead;
    int a;
    if (!L || !L->deferring) return 0;
    for (a = 0; a < nsup; a++) {
        L->phi_set[a] = sup[a];
        L->phi[sup[a]] = f[sup[a]];
    }
    L->n_phi = nsup;
    return 1;
}

/* ---- the trial's identity ------------------------------------------------------------- */

static void fingerprint(const cat_integrator *I, double *out)
{
    const int n = I->n_dof;
    int k;
    for (k = 0; k < LA_SAMPLES; k++) {
        const int i = (int)(((long long)k * (n - 1)) / (LA_SAMPLES - 1));
        out[k] = I->q[i];
        out[LA_SAMPLES + k] = I->u_cur[i];
        out[2 * LA_SAMPLES + k] = I->w_cur[i];
    }
}

/* samples: also compare samples of the state (the commit does; a read trusts the counters
 * and cat_lookahead_discard, and at worst gives outputs the commit then refuses) */
static int trial_is_current(const cat_integrator *I, const lookahead *L, int samples)
{
    double s[3 * LA_SAMPLES];
    if (!L->valid || L->t != I->t || L->substeps != I->total_substeps || L->iters != I->total_iterations
        || L->q_ptr != I->q || L->u_ptr != I->u_cur || L->w_ptr != I->w_cur || I->ds.disabled)
        return 0;
    if (!samples) return 1;
    fingerprint(I, s);
    return memcmp(s, L->sample, sizeof s) == 0;
}

static int same_doubles(const double *a, const double *b, int n)
{
    int k;
    for (k = 0; k < n; k++) if (a[k] != b[k]) return 0;   /* values (+0 == -0), not bits */
    return 1;
}

/* ---- responses to unit loads ---------------------------------------------------------- */

/* Solve A x = e_d on the natural window [lo, hi) of A = a0 M + a1 C + K (banded LDL^T of
 * the window, x = 0 outside).  The exact x decays geometrically away from d; the window
 * is accepted when x at both of its ends is below LA_EDGE of its maximum (then the
 * truncation is far below rounding), else it is doubled.  Returns the window or -1. */
#define LA_EDGE 1e-22
static int local_solve(cat_integrator *I, lookahead *L, int d, int *lo_out, int *hi_out)
{
    const cat_system *S = I->sys;
    const int n = I->n_dof, b = I->bandwidth;
    const double a0 = I->step_coef.a0, a1 = I->step_coef.a1;
    int half = 32, lo, hi;
    for (;;) {
        int i, k, m, len;
        double *Lf, *D, *x = L->nat, xmax = 0.0;
        lo = d - half > 0 ? d - half : 0;
        hi = d + half + 1 < n ? d + half + 1 : n;
        len = hi - lo;
        if ((size_t)len * (size_t)(b + 2) > L->band_cap) {
            const size_t cap = (size_t)len * (size_t)(b + 2);
            double *np = cat_mem_grow(&I->alloc, L->band, L->band_cap * sizeof *np, cap * sizeof *np);
            if (!np) return -1;
            L->band = np;
            L->band_cap = cap;
        }
        Lf = L->band;                  /* Lf[i (b+1) + k] = L(lo+i, lo+i-k), k = 1..b */
        D = L->band + (size_t)len * (size_t)(b + 1);
        for (i = 0; i < len; i++) {
            const int row = lo + i;
            double dd;
            for (k = (i < b ? i : b); k >= 1; k--) {
                const int col = row - k;
                double v = a0 * S->M[(size_t)k * n + col] + a1 * S->C[(size_t)k * n + col] + S->K[(size_t)k * n + col];
                /* - sum_{m > k} L(row, row-m) D(row-m) L(col, row-m), row-m >= lo, m <= b */
                for (m = k + 1; m <= (i < b ? i : b); m++)
                    v -= Lf[(size_t)i * (b + 1) + m] * D[i - m] * Lf[(size_t)(i - k) * (b + 1) + (m - k)];
                Lf[(size_t)i * (b + 1) + k] = v / D[i - k];
            }
            dd = a0 * S->M[row] + a1 * S->C[row] + S->K[row];
            for (k = 1; k <= (i < b ? i : b); k++) dd -= Lf[(size_t)i * (b + 1) + k] * Lf[(size_t)i * (b + 1) + k] * D[i - k];
            if (!(dd > 0.0)) return -1;
            D[i] = dd;
        }
        /* L D L^T x = e_d: forward, diagonal, backward (x indexed from lo) */
        for (i = 0; i < len; i++) {
            double v = (lo + i == d) ? 1.0 : 0.0;
            for (k = 1; k <= (i < b ? i : b); k++) v -= Lf[(size_t)i * (b + 1) + k] * x[i - k];
            x[i] = v;
        }
        for (i = 0; i < len; i++) x[i] /= D[i];
        for (i = len - 1; i >= 0; i--) {
            double v = x[i];
            for (k = 1; k <= b && i + k < len; k++) v -= Lf[(size_t)(i + k) * (b + 1) + k] * x[i + k];
            x[i] = v;
        }
        for (i = 0; i < len; i++) if (fabs(x[i]) > xmax) xmax = fabs(x[i]);
        if ((lo == 0 || fabs(x[0]) <= LA_EDGE * xmax) && (hi == n || fabs(x[len - 1]) <= LA_EDGE * xmax)) break;
        if (lo == 0 && hi == n) break;
        half *= 2;
    }
    *lo_out = lo;
    *hi_out = hi;
    return 0;
}

/* A^-1 e_d for the wire node e (d its DOF), on its window; 0 or an error */
static int node_response(cat_integrator *I, lookahead *L, int e)
{
    const int d = I->sys->wire_dof[e];
    double zmax = 0.0, *z = L->nat;
    int i, wlo, whi, lo, hi;
    if (L->node_len[e] >= 0) return CAT_OK;
    if (d < 0) { L->node_lo[e] = 0; L->node_len[e] = 0; L->node_off[e] = 0; return CAT_OK; }
    if (local_solve(I, L, d, &wlo, &whi))
        return cat_seterr(I, CAT_ERR_SINGULAR, "look-ahead: local solve for the response at DOF %d failed", d);
    lo = whi; hi = wlo;
    for (i = 0; i < whi - wlo; i++) if (fabs(z[i]) > zmax) zmax = fabs(z[i]);
    for (i = 0; i < whi - wlo; i++) if (fabs(z[i]) > LA_CUTOFF * zmax) { if (wlo + i < lo) lo = wlo + i; hi = wlo + i + 1; }
    if (hi <= lo) { lo = d; hi = d + 1; }
    if (L->pool_len + (size_t)(hi - lo) > L->pool_cap) {
        const size_t cap = 2 * (L->pool_len + (size_t)(hi - lo)) + 4096;
        double *np = cat_mem_grow(&I->alloc, L->pool, L->pool_len * sizeof *np, cap * sizeof *np);
        if (!np) return cat_seterr(I, CAT_ERR_NOMEM, "look-ahead: out of memory for the load responses");
        L->pool = np;
        L->pool_cap = cap;
    }
    memcpy(L->pool + L->pool_len, z + (lo - wlo), (size_t)(hi - lo) * sizeof *z);
    L->node_lo[e] = lo;
    L->node_len[e] = hi - lo;
    L->node_off[e] = L->pool_len;
    L->pool_len += (size_t)(hi - lo);
    return CAT_OK;
}

/* y (natural DOF d) of the EA term, 0 without it */
static double ea_y_at(const cat_integrator *I, int d)
{
    return (I->has_ea && d >= 0) ? I->cache.slot[0].ea_y[I->pos[d]] : 0.0;
}

/* zeta_J = A^-1 N_J on [lo, hi), y^T N_J and the local deflection per unit load, for x */
static int load_responses(cat_integrator *I, lookahead *L, const double *x)
{
    const cat_system *S = I->sys;
    const int n = I->n_dof;
    int J, k, e, rc, i;
    double t;
    for (J = 0; J < L->n_loads; J++) {
        double *zr = L->resp + (size_t)J * n;
        int lo = n, hi = 0;
        if (!cat_locate(S, x[J], &e, &t))
            return cat_seterr(I, CAT_ERR_ARG, "load %d: position %.17g m is outside the contact wire", J, x[J]);
        L->node0[J] = e;
        L->w0[J] = 1.0 - t;
        for (k = 0; k < 2; k++) {
            if ((rc = node_response(I, L, e + k)) != 0) return rc;
            if (L->node_len[e + k] > 0) {
                if (L->node_lo[e + k] < lo) lo = L->node_lo[e + k];
                if (L->node_lo[e + k] + L->node_len[e + k] > hi) hi = L->node_lo[e + k] + L->node_len[e + k];
            }
        }
        if (hi < lo) hi = lo;
        for (i = lo; i < hi; i++) zr[i] = 0.0;
        for (k = 0; k < 2; k++) {
            const double wk = k ? t : 1.0 - t;
            const double *col = L->pool + L->node_off[e + k];
            for (i = 0; i < L->node_len[e + k]; i++) zr[L->node_lo[e + k] + i] += wk * col[i];
        }
        L->lo[J] = lo;
        L->hi[J] = hi;
        if (!I->n_multi) L->yN[J] = (1.0 - t) * ea_y_at(I, S->wire_dof[e]) + t * ea_y_at(I, S->wire_dof[e + 1]);
        else {                             /* Y^T N_J, k per load (L->n_terms = k) */
            const int d0 = S->wire_dof[e], d1 = S->wire_dof[e + 1];
            int a;
            for (a = 0; a < I->n_multi; a++) {
                const double *y = I->cache.slot[0].multi_y + (size_t)a * n;
                L->yN[(size_t)J * L->n_terms + a] = (1.0 - t) * (d0 >= 0 ? y[I->pos[d0]] : 0.0)
                                                    + t * (d1 >= 0 ? y[I->pos[d1]] : 0.0);
            }
        }
        L->loc[J] = cat_kernel_first(I, J, cat_kernel_weight(S, e, t));   /* the moving-load kernel's w g_J0,
                                                                            * or the static one: */
        if (S->contact_tension > 0.0) {
            const double a = x[J] - S->wire_x[e], bb = S->wire_x[e + 1] - x[J];
            L->loc[J] = a * bb / (S->contact_tension * (a + bb));
        }
    }
    return CAT_OK;
}

/* zeta_J at natural DOF d (0 outside its window or for d < 0) */
static double resp_at(const cat_integrator *I, const lookahead *L, int J, int d)
{
    return (d >= L->lo[J] && d < L->hi[J]) ? L->resp[(size_t)J * I->n_dof + d] : 0.0;
}

/* N_K^T zeta_J */
static double resp_under(const cat_integrator *I, const lookahead *L, int J, int K)
{
    const int e = L->node0[K];
    return L->w0[K] * resp_at(I, L, J, I->sys->wire_dof[e]) + (1.0 - L->w0[K]) * resp_at(I, L, J, I->sys->wire_dof[e + 1]);
}

/* b_k^T xi_J: what load J does to the elongation of dropper k (EA term included) */
static double resp_elong(const cat_integrator *I, const lookahead *L, int J, int k)
{
    const cat_system *S = I->sys;
    double e = resp_at(I, L, J, S->dropper_dof_m[k]) - resp_at(I, L, J, S->dropper_dof_c[k]);
    if (I->has_ea && I->ds.ready) e -= I->cache.slot[0].ea_scale * L->yN[J] * I->ds.ea_y_elong[k];
    if (I->n_multi && I->ds.ready) {
        double wy[CAT_MAX_EA_TERMS];
        int a;
        multi_w_times(I, L->yN + (size_t)J * L->n_terms, wy);
        for (a = 0; a < I->n_multi; a++) e -= wy[a] * I->ds.ea_y_elong[(size_t)a * I->n_droppers + k];
    }
    return e;
}

/* ---- the trial ---------------------------------------------------------------------- */

/* The dropper iteration on q1 in q_next (deferred), the slack set into L->set. */
static int trial_iterate(cat_integrator *I, lookahead *L)
{
    int rc, it = 0, ns = 0, j;
    for (j = 0; j < L->n_phi; j++) L->phi[L->phi_set[j]] = 0.0;
    L->n_phi = 0;
    if (I->one_minus_kappa == 0.0) {
        /* kappa = 1: every iterate is q1 (step.c) */
        for (j = 0; j < I->n_droppers; j++)
            if (I->q_next[I->messenger_pos[j]] - I->q_next[I->contact_pos[j]] < I->slack_threshold[j]) L->set[ns++] = j;
        it = ns ? 2 : 1;
        if (it > I->par.max_iter)
            return cat_seterr(I, CAT_ERR_NOCONV, "%s: not converged after %d iterations (%d slack droppers)",
                              I->par.algorithm == CAT_ALG_MK ? "MK" : "MI", I->par.max_iter, ns);
    } else {
        L->deferring = 1;
        rc = I->par.algorithm == CAT_ALG_MK ? cat_ds_iterate_mk(I, &it, &ns) : cat_ds_iterate_mi(I, &it, &ns);
        L->deferring = 0;
        if (rc == CAT_FALLBACK) return cat_seterr(I, CAT_ERR_UNAVAILABLE, "look-ahead: this step takes the factorising path");
        if (rc) return rc;
        if (ns) memcpy(L->set, I->slack_cur, (size_t)ns * sizeof *L->set);
    }
    L->it = it;
    L->ns = ns;
    return CAT_OK;
}

/* z, v, dz/dF, dv/dF of the trial */
static int trial_outputs(cat_integrator *I, lookahead *L)
{
    const cat_system *S = I->sys;
    const int P = L->n_loads, r = L->n_phi;
    const double a1 = I->step_coef.a1, s = I->has_ea ? I->cache.slot[0].ea_scale : 0.0;
    int J, K, a, b, k, i, j;
    for (K = 0; K < P; K++) {
        const int e = L->node0[K];
        double zz = 0.0, ww = 0.0;
        for (k = 0; k < 2; k++) {
            const int d = S->wire_dof[e + k];
            const double wk = k ? 1.0 - L->w0[K] : L->w0[K];
            if (d < 0) continue;
            zz += wk * I->q_next[I->pos[d]];
            ww += wk * I->w_cur[I->pos[d]];
        }
        if (L->tau != 0.0) zz -= s * L->tau * L->yN[K];
        if (I->n_multi && any_tau_m(I, L)) zz -= multi_form(I, L->yN + (size_t)K * L->n_terms, L->tau_m);
        for (a = 0; a < r; a++) zz += L->phi[L->phi_set[a]] * resp_elong(I, L, K, L->phi_set[a]);
        L->v[K] = a1 * zz - ww;
        L->z[K] = zz + L->loc[K] * L->F[K] + cat_kernel_coming(I, K, cat_kernel_weight(S, e, 1.0 - L->w0[K]));
    }
    /* compliance: linear part, then the slack set's dropper correction */
    for (K = 0; K < P; K++)
        for (J = 0; J < P; J++)
            L->cz[K * P + J] = I->n_multi
                ? resp_under(I, L, J, K) - multi_form(I, L->yN + (size_t)K * L->n_terms, L->yN + (size_t)J * L->n_terms)
                : resp_under(I, L, J, K) - s * L->yN[K] * L->yN[J];
    if (r > 0 && r <= LA_MAX_SET) {
        const int *Sset = L->phi_set;
        double scale = 0.0;
        for (a = 0; a < r; a++) {
            for (b = 0; b < r; b++)
                L->Mm[a * r + b] = (a == b ? 1.0 : 0.0) - cat_ds_coupling(I, Sset[a], Sset[b]) * I->lost_stiffness[Sset[b]];
            for (J = 0; J < P; J++) L->X[a * P + J] = L->E[a * P + J] = resp_elong(I, L, J, Sset[a]);
        }
        for (i = 0; i < r * r; i++) if (fabs(L->Mm[i]) > scale) scale = fabs(L->Mm[i]);
        /* X = M^-1 E, Gaussian elimination with partial pivoting */
        for (k = 0; k < r; k++) {
            int p = k;
            for (i = k + 1; i < r; i++) if (fabs(L->Mm[i * r + k]) > fabs(L->Mm[p * r + k])) p = i;
            if (!(fabs(L->Mm[p * r + k]) > 1e-14 * scale)) goto singular;
            if (p != k) {
                double tmp;
                for (j = 0; j < r; j++) { tmp = L->Mm[k * r + j]; L->Mm[k * r + j] = L->Mm[p * r + j]; L->Mm[p * r + j] = tmp; }
                for (J = 0; J < P; J++) { tmp = L->X[k * P + J]; L->X[k * P + J] = L->X[p * P + J]; L->X[p * P + J] = tmp; }
            }
            for (i = k + 1; i < r; i++) {
                const double l = L->Mm[i * r + k] / L->Mm[k * r + k];
                if (l == 0.0) continue;
                for (j = k + 1; j < r; j++) L->Mm[i * r + j] -= l * L->Mm[k * r + j];
                for (J = 0; J < P; J++) L->X[i * P + J] -= l * L->X[k * P + J];
            }
        }
        for (k = r - 1; k >= 0; k--)
            for (J = 0; J < P; J++) {
                double t = L->X[k * P + J];
                for (j = k + 1; j < r; j++) t -= L->Mm[k * r + j] * L->X[j * P + J];
                L->X[k * P + J] = t / L->Mm[k * r + k];
            }
        for (K = 0; K < P; K++)
            for (J = 0; J < P; J++) {
                double c = 0.0;
                for (a = 0; a < r; a++) c += L->E[a * P + K] * I->lost_stiffness[Sset[a]] * L->X[a * P + J];
                L->cz[K * P + J] += c;
            }
    }
singular:   /* (not reached in practice) the linear part alone: the master's Newton iteration is slower */
    for (K = 0; K < P; K++)
        for (J = 0; J < P; J++) {
            L->cv[K * P + J] = a1 * L->cz[K * P + J];
            if (J == K) L->cz[K * P + J] += L->loc[K];
        }
    return CAT_OK;
}

/* a new trial from the current state */
static int trial_new(cat_integrator *I, lookahead *L, const double *F, const double *x)
{
    int rc;
    L->valid = 0;
    if (I->n_multi > CAT_MAX_EA_TERMS)
        return cat_seterr(I, CAT_ERR_UNAVAILABLE, "look-ahead: %d EA terms (tensioning sections in the window) "
                          "are more than the fast paths take (%d): factorising path", I->n_multi, CAT_MAX_EA_TERMS);
    if (!((I->ds.ready || I->one_minus_kappa == 0.0) && !I->ds.disabled))
        return cat_seterr(I, CAT_ERR_UNAVAILABLE, "look-ahead: the dropper-space path is not available");
    if ((rc = cat_set_loads(I, F, x)) != 0) return rc;
    if ((rc = load_responses(I, L, x)) != 0) return rc;
    cat_loads_into_sweep(I, F);
    rc = cat_regular_sweeps(I);
    if (rc == CAT_FALLBACK) {
        cat_sweep_clear_extra(I);
        return cat_seterr(I, CAT_ERR_UNAVAILABLE, "look-ahead: this step takes the factorising path");
    }
    if (rc) return rc;
    memcpy(L->F, F, (size_t)L->n_loads * sizeof *F);
    memcpy(L->x, x, (size_t)L->n_loads * sizeof *x);
    L->tau = 0.0;
    memset(L->tau_m, 0, sizeof L->tau_m);
    if ((rc = trial_iterate(I, L)) != 0) return rc;
    L->t = I->t;
    L->substeps = I->total_substeps;
    L->iters = I->total_iterations;
    L->q_ptr = I->q; L->u_ptr = I->u_cur; L->w_ptr = I->w_cur;
    fingerprint(I, L->sample);
    L->valid = 1;
    L->counts[0]++;
    return trial_outputs(I, L);
}

/* the trial corrected from L->F to F (same x and state) */
static int trial_correct(cat_integrator *I, lookahead *L, const double *F)
{
    const history_coef H = cat_history_coef(I, &I->step_coef);
    const double A = v_lo(H.q_to_u), B = v_lo(H.q_to_w);
    const int n = I->n_dof, ns_before = L->ns;
    double tau = 0.0, tk[CAT_MAX_EA_TERMS];
    int J, i, rc, same_set, a;
    for (a = 0; a < CAT_MAX_EA_TERMS; a++) tk[a] = 0.0;
    for (J = 0; J < L->n_loads; J++) {
        const double dF = F[J] - L->F[J];
        const double *zr = L->resp + (size_t)J * n;
        if (dF == 0.0) continue;
        for (i = L->lo[J]; i < L->hi[J]; i++) {
            const int p = I->pos[i];
            const double d = dF * zr[i];
            I->q_next[p] += d;
            I->u_next[p] += A * d;
            I->w_next[p] += B * d;
        }
        tau += dF * L->yN[J];
        for (a = 0; a < I->n_multi; a++) tk[a] += dF * L->yN[(size_t)J * L->n_terms + a];
    }
    if (I->n_multi && I->ds.ready) {
        for (a = 0; a < I->n_multi; a++) L->tau_m[a] += tk[a];   /* applied with the dropper correction */
    } else if (I->n_multi) {
        double wt[CAT_MAX_EA_TERMS];
        multi_w_times(I, tk, wt);
        for (a = 0; a < I->n_multi; a++) {
            const double *y = I->cache.slot[0].multi_y + (size_t)a * n;
            if (wt[a] == 0.0) continue;
            for (i = 0; i < n; i++) {
                const double d = wt[a] * y[i];
                I->q_next[i] -= d;
                I->u_next[i] -= A * d;
                I->w_next[i] -= B * d;
            }
        }
    }
    if (I->has_ea && tau != 0.0 && I->ds.ready) L->tau += tau;   /* applied with the dropper correction */
    else if (I->has_ea && tau != 0.0) {
        const double *y = I->cache.slot[0].ea_y, t = I->cache.slot[0].ea_scale * tau;
        for (i = 0; i < n; i++) {
            const double d = t * y[i];
            I->q_next[i] -= d;
            I->u_next[i] -= A * d;
            I->w_next[i] -= B * d;
        }
    }
    memcpy(L->F, F, (size_t)L->n_loads * sizeof *F);
    if (ns_before) memcpy(L->set_before, L->set, (size_t)ns_before * sizeof *L->set);
    if ((rc = trial_iterate(I, L)) != 0) { L->valid = 0; return rc; }
    same_set = same_slack_set(L->set_before, ns_before, L->set, L->ns);
    L->counts[1]++;
    if (!same_set) L->counts[2]++;
    return trial_outputs(I, L);
}

int cat_lookahead(cat_integrator *I, const double *F, const double *x, double *z, double *v, double *dz_dF,
                  double *dv_dF)
{
    lookahead *L;
    int rc, J;
    I->err[0] = '\0';
    if (!(L = la_get(I))) return cat_seterr(I, CAT_ERR_NOMEM, "look-ahead: out of memory");
    for (J = 0; J < L->n_loads; J++)
        if (!isfinite(F[J])) return cat_seterr(I, CAT_ERR_ARG, "load %d: force is not finite", J);
    if (trial_is_current(I, L, 0) && same_doubles(x, L->x, L->n_loads)) {
        if (!same_doubles(F, L->F, L->n_loads) && (rc = trial_correct(I, L, F)) != 0) return rc;
    } else if ((rc = trial_new(I, L, F, x)) != 0) return rc;
    if (z) memcpy(z, L->z, (size_t)L->n_loads * sizeof *z);
    if (z && I->sys->wire_height)          /* the built height change under each load, as
                                            * cat_load_displacement adds it */
        for (J = 0; J < L->n_loads; J++) {
            int e;
            double t;
            if (cat_locate(I->sys, x[J], &e, &t)) z[J] += cat_wire_height(I->sys, e, t);
        }
    if (v) memcpy(v, L->v, (size_t)L->n_loads * sizeof *v);
    if (dz_dF) memcpy(dz_dF, L->cz, (size_t)L->n_loads * L->n_loads * sizeof *dz_dF);
    if (dv_dF) memcpy(dv_dF, L->cv, (size_t)L->n_loads * L->n_loads * sizeof *dv_dF);
    return CAT_OK;
}

int cat_step_lookahead(cat_integrator *I, double dt, const double *F, const double *x)
{
    lookahead *L = I->lookahead;
    const double h = I->par.h;
    int rc, a;
    if (L && trial_is_current(I, L, 1) && dt > 0.0 && isfinite(dt) && same_doubles(x, L->x, L->n_loads)) {
        const double ratio = dt / h, nf = floor(ratio + 1e-9);
        if (nf == 1.0 && !(dt - h > 1e-9 * h)) {
            int ok = 1;
            I->err[0] = '\0';
            for (a = 0; a < L->n_loads; a++) if (!isfinite(F[a])) ok = 0;
            if (ok && !same_doubles(F, L->F, L->n_loads) && trial_correct(I, L, F) != 0) ok = 0;
            if (ok) {
                L->committing = 1;
                if (L->n_phi || L->tau != 0.0 || any_tau_m(I, L)) cat_ds_apply(I, L->phi, L->phi_set, L->n_phi);
                L->committing = 0;
                L->tau = 0.0;
                memset(L->tau_m, 0, sizeof L->tau_m);
                for (a = 0; a < L->n_phi; a++) L->phi[L->phi_set[a]] = 0.0;
                L->n_phi = 0;
                if (L->ns) memcpy(I->slack_cur, L->set, (size_t)L->ns * sizeof *L->set);
                cat_commit_regular(I, L->ns, L->F);
                I->last_iterations = L->it;
                I->total_iterations += L->it;
                I->total_substeps += 1;
                L->valid = 0;
                L->counts[3]++;
                return CAT_OK;
            }
        }
    }
    if (dt > 0.0 && isfinite(dt) && cat_kernel_refuses(I, dt))
        return cat_step(I, dt, F, x);       /* the kernel refuses dt before touching anything: the
                                             * look-ahead of this state stays valid, bit for bit */
    if (L) L->valid = 0;
    rc = cat_step(I, dt, F, x);
    return rc;
}
