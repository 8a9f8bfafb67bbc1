/*
 * The factorisation cache: effective matrices A + c g g^T, A = a0 M + a1 C + K minus the
 * stiffness the slack droppers lose, factorised (banded.h) and kept by their key
 * (a0, a1, slack set).
 *
 * Slot 0 holds S_lin(h) (no dropper slack, the regular step), is built by
 * cat_integrator_new and pinned: the regular step and both dropper-space iterations use it
 * directly.  The other slots are LRU: the MK iteration of the factorising path (corrected
 * for the slack set at h), a shorter last sub-step, and the static solve.  The same matrix
 * always factorises to the same bits, so the cache never changes a result, only whether
 * a factorisation is paid for (cat_n_factorisations counts the builds).
 */
#include "internal.h"

#include <math.h>
#include <string.h>

/* x = (A + c g g^T)^-1 r in the form q = x - sigma y; returns sigma (0 without EA). */
double cat_factor_solve(const cat_integrator *I, factor_slot *s, const double *r, double *x)
{
    if (I->n_multi) {
        /* k >= 2 EA terms (Woodbury): x = A^-1 r - Y W G^T A^-1 r, formed here (sigma = 0) */
        const int n = I->n_dof, k = I->n_multi;
        double *gx = I->multi_gx, *sw = I->multi_gx + k;
        int a, b, i;
        cat_tw_solve(&s->fac, r, x, NULL);
        for (a = 0; a < k; a++) {
            const double *g = I->multi_g + (size_t)a * n;
            double t = 0.0;
            for (i = 0; i < n; i++) t += g[i] * x[i];
            gx[a] = t;
        }
        for (a = 0; a < k; a++) {
            double t = 0.0;
            for (b = 0; b < k; b++) t += s->multi_w[a * k + b] * gx[b];
            sw[a] = t;
        }
        for (a = 0; a < k; a++) {
            const double *y = s->multi_y + (size_t)a * n, f = sw[a];
            for (i = 0; i < n; i++) x[i] -= f * y[i];
        }
        return 0.0;
    }
    {
    const double gx = cat_tw_solve(&s->fac, r, x, I->has_ea ? I->ea_g : NULL);
    return I->has_ea ? s->ea_scale * gx : 0.0;
    }
}

/* W = (diag(1/c) + G^T Y)^-1 of the k >= 2 EA terms, Y = A^-1 G (Gauss-Jordan with partial
 * pivoting on the small k x k matrix; the assembly buffer holds the work copy). */
static int multi_build(cat_integrator *I, factor_slot *s)
{
    const cat_system *S = I->sys;
    const int n = I->n_dof, k = I->n_multi;
    double *A = I->cache.assembly, *W = s->multi_w;   /* assembly: (b+1) n >= k^2 doubles (checked) */
    int a, b, i, c;
    if ((size_t)(I->bandwidth + 1) * (size_t)n < (size_t)k * (size_t)k)
        return cat_seterr(I, CAT_ERR_SINGULAR, "EA terms: %d terms on %d DOFs", k, n);
    for (a = 0; a < k; a++) {
        if (!(S->ea_multi_c[a] > 0.0))
            return cat_seterr(I, CAT_ERR_SINGULAR, "EA term %d: coefficient %.6g must be > 0", a, S->ea_multi_c[a]);
        cat_tw_solve(&s->fac, I->multi_g + (size_t)a * n, s->multi_y + (size_t)a * n, NULL);
    }
    for (a = 0; a < k; a++)
        for (b = 0; b < k; b++) {
            const double *g = I->multi_g + (size_t)a * n, *y = s->multi_y + (size_t)b * n;
            double t = 0.0;
            for (i = 0; i < n; i++) t += g[i] * y[i];
            A[a * k + b] = t + (a == b ? 1.0 / S->ea_multi_c[a] : 0.0);
            W[a * k + b] = a == b ? 1.0 : 0.0;
        }
    for (c = 0; c < k; c++) {
        int p = c;
        double piv, t;
        for (a = c + 1; a < k; a++) if (fabs(A[a * k + c]) > fabs(A[p * k + c])) p = a;
        if (!(fabs(A[p * k + c]) > 0.0) || !isfinite(A[p * k + c]))
            return cat_seterr(I, CAT_ERR_SINGULAR, "EA rank-%d update makes the effective matrix singular", k);
        if (p != c)
            for (b = 0; b < k; b++) {
                t = A[c * k + b]; A[c * k + b] = A[p * k + b]; A[p * k + b] = t;
                t = W[c * k + b]; W[c * k + b] = W[p * k + b]; W[p * k + b] = t;
            }
        piv = A[c * k + c];
        for (b = 0; b < k; b++) { A[c * k + b] /= piv; W[c * k + b] /= piv; }
        for (a = 0; a < k; a++)
            if (a != c) {
                const double f = A[a * k + c];
                for (b = 0; b < k; b++) { A[a * k + b] -= f * A[c * k + b]; W[a * k + b] -= f * W[c * k + b]; }
            }
    }
    return CAT_OK;
}

/* Assemble a0 M + a1 C + K - sum_{j in set} (1-kappa) k_j b_j b_j^T (natural row-wise) and
 * factorise it.  The summation order is fixed (sorted set): a key always gives the same
 * bits. */
int cat_factor_build(cat_integrator *I, factor_slot *s, double a0, double a1, const int *set, int nset)
{
    const cat_system *S = I->sys;
    const int n = I->n_dof, b = I->bandwidth, w = b + 1;
    double *f = I->cache.assembly;
    int i, k, bad;
    s->valid = 0;
    memset(f, 0, (size_t)w * (size_t)n * sizeof *f);
    for (k = 0; k <= b; k++) {
        const double *Mk = S->M + (size_t)k * n, *Ck = S->C + (size_t)k * n, *Kk = S->K + (size_t)k * n;
        for (i = k; i < n; i++)
            f[(size_t)i * w + k] = a0 * Mk[i - k] + a1 * Ck[i - k] + Kk[i - k];
    }
    for (k = 0; k < nset; k++) {
        const int j = set[k], m = S->dropper_dof_m[j], c = S->dropper_dof_c[j];
        const int hi = m > c ? m : c, lo = m > c ? c : m;
        const double dk = I->lost_stiffness[j];
        f[(size_t)m * w] -= dk;
        f[(size_t)c * w] -= dk;
        f[(size_t)hi * w + (hi - lo)] += dk;
    }
    I->n_factorisations++;
    bad = cat_tw_factor(&s->fac, f);
    if (bad >= 0)
        return cat_seterr(I, CAT_ERR_SINGULAR,
                          "effective matrix (a0 = %.6g, a1 = %.6g, %d slack droppers) is not positive "
                          "definite at dof %d", a0, a1, nset, bad);
    s->ea_scale = 0.0;
    if (I->n_multi && (bad = multi_build(I, s)) != CAT_OK) return bad;
    if (I->has_ea) {
        const double gy = cat_tw_solve(&s->fac, I->ea_g, s->ea_y, I->ea_g);
        const double den = 1.0 + S->ea_coefficient * gy;
        if (!(den > 0.0) || !isfinite(den))
            return cat_seterr(I, CAT_ERR_SINGULAR, "EA rank-1 update makes the effective matrix singular "
                              "(1 + c g'A^-1 g = %.6g)", den);
        s->ea_scale = S->ea_coefficient / den;
    }
    s->a0 = a0;
    s->a1 = a1;
    s->n_slack = nset;
    if (nset) memcpy(s->slack, set, (size_t)nset * sizeof *set);
    s->valid = 1;
    return CAT_OK;
}

factor_slot *cat_factor_get(cat_integrator *I, double a0, double a1, const int *set, int nset, int *rc)
{
    factor_slot *victim = NULL;
    int i;
    for (i = 0; i < CAT_FACTOR_SLOTS; i++) {
        factor_slot *s = &I->cache.slot[i];
        if (s->valid && s->a0 == a0 && s->a1 == a1 && s->n_slack == nset &&
            (nset == 0 || memcmp(s->slack, set, (size_t)nset * sizeof *set) == 0)) {
            if (i) s->lru_stamp = ++I->cache.clock;
            return s;
        }
    }
    for (i = 1; i < CAT_FACTOR_SLOTS; i++) {          /* slot 0 = S_lin(h), pinned */
        factor_slot *s = &I->cache.slot[i];
        if (!s->valid) { victim = s; break; }
        if (!victim || s->lru_stamp < victim->lru_stamp) victim = s;
    }
    *rc = cat_factor_build(I, victim, a0, a1, set, nset);
    if (*rc) return NULL;
    victim->lru_stamp = ++I->cache.clock;
    return victim;
}
