/* Twisted banded LDL^T (see banded.h). */
#include "banded.h"
#include "internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "simd.h"

#define TW_INLINE CAT_INLINE

void cat_tw_free(cat_tw *f)
{
    const cat_allocator a = f->alloc;
    double **ptrs[9];
    int i;
    ptrs[0] = &f->L; ptrs[1] = &f->dinv; ptrs[2] = &f->fw; ptrs[3] = &f->bw; ptrs[4] = &f->cT;
    ptrs[5] = &f->cB; ptrs[6] = &f->Lm; ptrs[7] = &f->ym; ptrs[8] = &f->pipe;
    for (i = 0; i < 9; i++) cat_mem_free(&a, *ptrs[i]);
    memset(f, 0, sizeof *f);
    f->alloc = a;
}

void cat_tw_split(int n, int b, int *p, int *m)
{
    int pp = (n - b) / 2;
    if (pp < 0) pp = 0;
    *p = pp;
    *m = n - 2 * pp;
}

int cat_tw_pos(int n, int p, int j)
{
    if (j < p) return 2 * j;
    if (j >= n - p) return 2 * (n - 1 - j) + 1;
    return 2 * p + (j - p);
}

int cat_tw_alloc(cat_tw *f, int n, int b, const cat_allocator *alloc)
{
    int p, m;
    memset(f, 0, sizeof *f);
    if (alloc) f->alloc = *alloc;
#define zalloc(count, size) cat_mem_calloc(&f->alloc, (count), (size))
    cat_tw_split(n, b, &p, &m);
    f->n = n; f->b = b; f->p = p; f->m = m;
    f->L = zalloc(2u * ((size_t)p + 1) * (size_t)(b ? b : 1), sizeof(double));
    f->dinv = zalloc(2u * (size_t)p, sizeof(double));
    f->fw = zalloc(2u * (size_t)p * (size_t)(b + 1), sizeof(double));
    f->bw = zalloc(2u * (size_t)p * (size_t)(b + 1), sizeof(double));
    f->cT = zalloc((size_t)m * (size_t)(b ? b : 1), sizeof(double));
    f->cB = zalloc((size_t)m * (size_t)(b ? b : 1), sizeof(double));
    f->Lm = zalloc((size_t)m * (size_t)m, sizeof(double));
    f->ym = zalloc((size_t)m, sizeof(double));
    f->pipe = zalloc(2u * ((size_t)b + 2u) + (size_t)m * (size_t)m, sizeof(double));
    if (!f->L || !f->dinv || !f->fw || !f->bw || !f->cT || !f->cB || !f->Lm || !f->ym || !f->pipe) {
        cat_tw_free(f);
        return 1;
    }
    return 0;
#undef zalloc
}

/* A-entry seen by a chain: (chain index c, column j < c), k = c - j.  Lane 0 is the matrix
 * itself, lane 1 the reversed matrix A~(c, j) = A(n-1-c, n-1-j) = A(n-1-j, n-1-c). */
TW_INLINE double aval(const double *a, int n, int b, int lane, int c, int j)
{
    const int k = c - j;
    if (k < 0 || k > b) return 0.0;
    return lane == 0 ? a[(size_t)c * (b + 1) + k] : a[(size_t)(n - 1 - j) * (b + 1) + k];
}

#define LL(i, k, lane) f->L[2 * ((size_t)(i) * b + (k) - 1) + (lane)]   /* L(i, i-k) */

/* Row-wise LDL^T of one chain (lane); D kept in dinv temporarily (not inverted yet).
 * Then the coupling rows of the middle block and their Schur contribution (added to S). */
static int factor_chain(cat_tw *f, const double *a, int lane, double *S)
{
    const int n = f->n, b = f->b, p = f->p, m = f->m;
    double *U = f->pipe;           /* b values L(i,l) D(l) */
    int i, j, l, s, s2;
    for (i = 0; i < p; i++) {
        const int jlo = i - b < 0 ? 0 : i - b;
        const double diag = aval(a, n, b, lane, i, i);
        double d = diag;
        for (j = jlo; j < i; j++) {
            double t = aval(a, n, b, lane, i, j);
            for (l = jlo; l < j; l++) t -= U[l - jlo] * LL(j, j - l, lane);
            U[j - jlo] = t;
            LL(i, i - j, lane) = t / f->dinv[2 * j + lane];
            d -= t * LL(i, i - j, lane);
        }
        if (!(d > 1e-14 * fabs(diag)) || !isfinite(d)) return lane == 0 ? i : n - 1 - i;
        f->dinv[2 * i + lane] = d;
    }
    /* middle rows: natural middle index s is chain index p+s (lane 0) or p+m-1-s (lane 1) */
    {
        const int jlo = p - b < 0 ? 0 : p - b;
        double *C = lane == 0 ? f->cT : f->cB;
        for (s = 0; s < m; s++) {
            const int cs = lane == 0 ? p + s : p + m - 1 - s;
            double *row = C + (size_t)s * (b ? b : 1);
            for (j = jlo; j < p; j++) {
                double t = aval(a, n, b, lane, cs, j);
                for (l = jlo; l < j; l++) t -= U[l - jlo] * LL(j, j - l, lane);
                U[j - jlo] = t;
                row[j - (p - b)] = t / f->dinv[2 * j + lane];
            }
        }
        for (s = 0; s < m; s++)
            for (s2 = 0; s2 <= s; s2++) {
                double t = 0.0;
                for (j = jlo; j < p; j++)
                    t += C[(size_t)s * b + (j - (p - b))] * f->dinv[2 * j + lane] * C[(size_t)s2 * b + (j - (p - b))];
                S[(size_t)s * m + s2] -= t;
            }
    }
    return -1;
}

int cat_tw_factor(cat_tw *f, const double *a)
{
    const int b = f->b, p = f->p, m = f->m, w = b + 1;
    double *S = f->pipe + 2 * (b + 2);     /* m x m Schur complement */
    int i, k, s, s2, l, lane, bad;

    memset(f->L, 0, 2u * ((size_t)p + 1) * (size_t)(b ? b : 1) * sizeof(double));
    memset(f->cT, 0, (size_t)m * (size_t)(b ? b : 1) * sizeof(double));
    memset(f->cB, 0, (size_t)m * (size_t)(b ? b : 1) * sizeof(double));
    for (s = 0; s < m; s++)
        for (s2 = 0; s2 <= s; s2++)
            S[(size_t)s * m + s2] = (s - s2 <= b) ? a[(size_t)(p + s) * w + (s - s2)] : 0.0;
    for (lane = 0; lane < 2; lane++)
        if ((bad = factor_chain(f, a, lane, S)) >= 0) return bad;

    /* dense LDL^T of the middle block */
    for (s = 0; s < m; s++) {
        const double diag = a[(size_t)(p + s) * w];
        double d;
        for (s2 = 0; s2 < s; s2++) {
            double t = S[(size_t)s * m + s2];
            for (l = 0; l < s2; l++) t -= f->Lm[(size_t)s * m + l] * f->Lm[(size_t)s2 * m + l] / f->Lm[(size_t)l * m + l];
            f->Lm[(size_t)s * m + s2] = t * f->Lm[(size_t)s2 * m + s2];
        }
        d = S[(size_t)s * m + s];
        for (l = 0; l < s; l++) d -= f->Lm[(size_t)s * m + l] * f->Lm[(size_t)s * m + l] / f->Lm[(size_t)l * m + l];
        if (!(d > 1e-14 * fabs(diag)) || !isfinite(d)) return p + s;
        f->Lm[(size_t)s * m + s] = 1.0 / d;
    }

    /* invert D, build the look-ahead records */
    for (i = 0; i < 2 * p; i++) f->dinv[i] = 1.0 / f->dinv[i];
    if (b > 0) {
        for (i = 0; i < p; i++)
            for (lane = 0; lane < 2; lane++) {
                double *fw = f->fw + 2 * (size_t)i * w, *bw = f->bw + 2 * (size_t)i * w;
                const double l1 = LL(i, 1, lane);
                const double u1 = i + 1 < p ? LL(i + 1, 1, lane) : 0.0;
                fw[lane] = l1;
                bw[lane] = u1;
                for (k = 2; k <= b + 1; k++) {
                    /* c_{i,k} = l_{i,1} l_{i-1,k-1} - l_{i,k};  e_{i,k} = u_{i,1} u_{i+1,k-1} - u_{i,k} */
                    const double lp = i >= 1 ? LL(i - 1, k - 1, lane) : 0.0;
                    const double lk = k <= b ? LL(i, k, lane) : 0.0;
                    const double up = (i + 1 < p && i + k < p) ? LL(i + k, k - 1, lane) : 0.0;   /* u_{i+1,k-1} = L(i+k, i+1) */
                    const double uk = (k <= b && i + k < p) ? LL(i + k, k, lane) : 0.0;      /* u_{i,k} = L(i+k, i) */
                    fw[2 * (k - 1) + lane] = l1 * lp - lk;
                    bw[2 * (k - 1) + lane] = u1 * up - uk;
                }
            }
    }
    return -1;
}

/* ---- solve (pair layout) ------------------------------------------------------------ */

/* middle block: forward with the chain couplings, then dense back substitution */
void cat_tw_middle(cat_tw *f, const double *r, double *x)
{
    const int b = f->b, p = f->p, m = f->m;
    double *ym = f->ym;
    int s, s2, k;
    for (s = 0; s < m; s++) {
        double t = r[2 * p + s];
        for (k = 0; k < b; k++) {
            const int j = p - b + k;
            if (j < 0) continue;
            t -= f->cT[(size_t)s * b + k] * x[2 * j];
            t -= f->cB[(size_t)s * b + k] * x[2 * j + 1];
        }
        for (s2 = 0; s2 < s; s2++) t -= f->Lm[(size_t)s * m + s2] * ym[s2];
        ym[s] = t;
    }
    for (s = m - 1; s >= 0; s--) {
        double t = ym[s] * f->Lm[(size_t)s * m + s];
        for (s2 = s + 1; s2 < m; s2++) t -= f->Lm[(size_t)s2 * m + s] * ym[s2];
        ym[s] = t;
        x[2 * p + s] = t;
    }
}

void cat_tw_coupling(const cat_tw *f, int i, double *lo, double *hi)
{
    const int b = f->b, m = f->m, k = i - (f->p - b);
    double t0 = 0.0, t1 = 0.0;
    int s;
    if (k >= 0)
        for (s = 0; s < m; s++) {
            t0 += f->cT[(size_t)s * b + k] * f->ym[s];
            t1 += f->cB[(size_t)s * b + k] * f->ym[s];
        }
    *lo = t0;
    *hi = t1;
}

/* Look-ahead twisted solve for a compile-time bandwidth B (1..4): the history of the
 * recurrence lives in registers.  Fields are copied to locals first (the store
 * intrinsics may alias anything, which would force reloads). */
TW_INLINE double solve_T(cat_tw *f, const double *r, double *x, const double *g, const int B)
{
    const int p = f->p, w = B + 1;
    const double *fwp = f->fw, *bwp = f->bw, *dinv = f->dinv, *L = f->L;
    v2d yh[5], acc = v_zero(), rm1 = v_zero(), zp = v_zero();
    double gs = 0.0;
    int i, k, s;
    for (k = 0; k <= B; k++) yh[k] = v_zero();
    /* forward: Y_i = (R_i - l1 R_{i-1}) + sum_{k=b+1..3} c_k Y_{i-k} + c_2 Y_{i-2} */
    for (i = 0; i < p; i++) {
        const double *fw = fwp + 2 * (size_t)i * w;
        const v2d R = v_ld(r + 2 * i);
        v2d t = v_sub(R, v_mul(v_ld(fw), rm1)), Y;
        for (k = B + 1; k >= 3; k--) t = v_add(t, v_mul(v_ld(fw + 2 * (k - 1)), yh[k - 1]));
        Y = v_add(t, v_mul(v_ld(fw + 2), yh[1]));
        v_st(x + 2 * i, Y);
        for (k = B; k >= 1; k--) yh[k] = yh[k - 1];
        yh[0] = Y;
        rm1 = R;
    }
    cat_tw_middle(f, r, x);
    if (g) for (s = 0; s < f->m; s++) gs += g[2 * p + s] * x[2 * p + s];
    {
        const int ilo = p - B - 1 < 0 ? 0 : p - B - 1;
        for (k = 0; k <= B; k++) yh[k] = v_zero();       /* yh[k-1] = X_{i+k} */
        /* plain rows near the middle (coupled to it): X_i = Z_i - sum_k u_{i,k} X_{i+k} - cpl */
        for (i = p - 1; i >= ilo; i--) {
            double c0, c1;
            v2d Z = v_mul(v_ld(x + 2 * i), v_ld(dinv + 2 * i)), X;
            cat_tw_coupling(f, i, &c0, &c1);
            X = v_sub(Z, v_ld2(&c0, &c1));
            for (k = B; k >= 1; k--)
                if (i + k < p) X = v_sub(X, v_mul(v_ld(L + 2 * ((size_t)(i + k) * B + k - 1)), yh[k - 1]));
            v_st(x + 2 * i, X);
            if (g) acc = v_add(acc, v_mul(v_ld(g + 2 * i), X));
            for (k = B; k >= 1; k--) yh[k] = yh[k - 1];
            yh[0] = X;
            zp = Z;
        }
        /* look-ahead rows: X_i = (Z_i - u1 Z_{i+1}) + sum_{k=b+1..3} e_k X_{i+k} + e_2 X_{i+2} */
        for (i = ilo - 1; i >= 0; i--) {
            const double *bw = bwp + 2 * (size_t)i * w;
            const v2d Z = v_mul(v_ld(x + 2 * i), v_ld(dinv + 2 * i));
            v2d t = v_sub(Z, v_mul(v_ld(bw), zp)), X;
            for (k = B + 1; k >= 3; k--) t = v_add(t, v_mul(v_ld(bw + 2 * (k - 1)), yh[k - 1]));
            X = v_add(t, v_mul(v_ld(bw + 2), yh[1]));
            v_st(x + 2 * i, X);
            if (g) acc = v_add(acc, v_mul(v_ld(g + 2 * i), X));
            for (k = B; k >= 1; k--) yh[k] = yh[k - 1];
            yh[0] = X;
            zp = Z;
        }
    }
    return gs + (v_lo(acc) + v_hi(acc));
}

/* Any bandwidth (used for b = 0 and b > 4): the plain twisted recurrence, in memory. */
static double solve_generic(cat_tw *f, const double *r, double *x, const double *g)
{
    const int b = f->b, p = f->p;
    double gs = 0.0, a0 = 0.0, a1 = 0.0;
    int i, k, s;
    for (i = 0; i < p; i++) {
        double t0 = r[2 * i], t1 = r[2 * i + 1];
        for (k = b; k >= 1; k--)
            if (i - k >= 0) {
                t0 -= LL(i, k, 0) * x[2 * (i - k)];
                t1 -= LL(i, k, 1) * x[2 * (i - k) + 1];
            }
        x[2 * i] = t0;
        x[2 * i + 1] = t1;
    }
    cat_tw_middle(f, r, x);
    if (g) for (s = 0; s < f->m; s++) gs += g[2 * p + s] * x[2 * p + s];
    for (i = p - 1; i >= 0; i--) {
        double c0, c1, t0, t1;
        cat_tw_coupling(f, i, &c0, &c1);
        t0 = x[2 * i] * f->dinv[2 * i] - c0;
        t1 = x[2 * i + 1] * f->dinv[2 * i + 1] - c1;
        for (k = b; k >= 1; k--)
            if (i + k < p) {
                t0 -= LL(i + k, k, 0) * x[2 * (i + k)];
                t1 -= LL(i + k, k, 1) * x[2 * (i + k) + 1];
            }
        x[2 * i] = t0;
        x[2 * i + 1] = t1;
        if (g) { a0 += g[2 * i] * t0; a1 += g[2 * i + 1] * t1; }
    }
    return gs + (a0 + a1);
}

double cat_tw_solve(cat_tw *f, const double *r, double *x, const double *g)
{
    switch (f->b) {
    case 1: return solve_T(f, r, x, g, 1);
    case 2: return solve_T(f, r, x, g, 2);
    case 3: return solve_T(f, r, x, g, 3);
    case 4: return solve_T(f, r, x, g, 4);
    default: return solve_generic(f, r, x, g);
    }
}
