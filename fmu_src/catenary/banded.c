/* Banded LDL^T (see banded.h for the storage). */
#include "banded.h"

#include <math.h>

#if defined(__GNUC__)
#define CAT_INLINE static inline __attribute__((always_inline))
#else
#define CAT_INLINE static inline
#endif

size_t cat_band_len(int n, int b)
{
    return ((size_t)n + (size_t)b) * ((size_t)b + 1u);
}

/* Row-oriented LDL^T: row i only needs rows i-b .. i-1 of the factor, which are still hot
 * in cache.  u[] holds L(i,m) D(m) (the unscaled entries) so no division is needed in the
 * inner products.  Cost n b^2. */
CAT_INLINE int ldlt_T(int n, int b, double *f)
{
    const int w = b + 1;
    double ubuf[32];
    int i, j, m;
    for (i = 0; i < n; i++) {
        double *row = f + (size_t)i * w;
        const int jlo = i - b < 0 ? 0 : i - b;
        double d = row[0];
        const double diag = d;
        for (j = jlo; j < i; j++) {
            const double *rj = f + (size_t)j * w;
            double s = row[i - j];
            for (m = jlo; m < j; m++) {
                /* u(m) L(j,m) */
                double um = b <= 32 ? ubuf[m - jlo] : row[i - m] / f[(size_t)m * w];
                s -= um * rj[j - m];
            }
            if (b <= 32) ubuf[j - jlo] = s;
            row[i - j] = s * rj[0];
            d -= s * row[i - j];
        }
        if (!(d > 1e-14 * fabs(diag)) || !isfinite(d)) return i;
        row[0] = 1.0 / d;
    }
    return -1;
}

int cat_band_ldlt(int n, int b, double *f)
{
    /* constant b lets the compiler unroll the short inner loops */
    switch (b) {
    case 0: return ldlt_T(n, 0, f);
    case 1: return ldlt_T(n, 1, f);
    case 2: return ldlt_T(n, 2, f);
    case 3: return ldlt_T(n, 3, f);
    case 4: return ldlt_T(n, 4, f);
    default: return ldlt_T(n, b, f);
    }
}

/* Forward: y(i) = r(i) - sum_k L(i,i-k) y(i-k); back: x(i) = y(i)/D(i) - sum_k L(i+k,i) x(i+k).
 * The k loops run from the far neighbour to the near one so that the value produced by
 * the previous row enters last: the loop-carried dependency is then one multiply and one
 * subtraction per row instead of b of them (these recurrences are latency-bound). */
CAT_INLINE void solve_T(int n, int b, const double *f, double *x)
{
    const int w = b + 1;
    int i, k;
    for (i = 0; i < n; i++) {
        const double *row = f + (size_t)i * w;
        double s = x[i];
        for (k = b; k >= 1; k--) s -= row[k] * x[i - k];
        x[i] = s;
    }
    for (i = n - 1; i >= 0; i--) {
        double s = x[i] * f[(size_t)i * w];
        for (k = b; k >= 1; k--) s -= f[(size_t)(i + k) * w + k] * x[i + k];
        x[i] = s;
    }
}

void cat_band_solve(int n, int b, const double *f, double *x)
{
    switch (b) {
    case 0: solve_T(n, 0, f, x); break;
    case 1: solve_T(n, 1, f, x); break;
    case 2: solve_T(n, 2, f, x); break;
    case 3: solve_T(n, 3, f, x); break;
    case 4: solve_T(n, 4, f, x); break;
    default: solve_T(n, b, f, x); break;
    }
}
