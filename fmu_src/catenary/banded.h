/*
 * Symmetric positive definite band matrices: "twisted" LDL^T factorisation and solve.
 *
 * Why twisted: a banded triangular solve is a recurrence whose every row waits for the
 * previous one (one multiply + one add of latency per row); it cannot use the machine.
 * The matrix is therefore eliminated from both ends at once: rows 0..p-1 top-down, rows
 * n-1..n-p bottom-up, and the m = n - 2p (b <= m <= b+1) middle rows last (their Schur
 * complement is a small dense block).  The two chains are independent, so each SSE2
 * instruction advances both (lane 0 = top row i, lane 1 = bottom row n-1-i).  On top, each
 * chain uses a one-step look-ahead (row i computed from rows i-2, i-3, ... with
 * precombined coefficients), which halves the dependency chain again.  Together this is
 * ~2.5x faster than the plain substitution; the arithmetic is exact LDL^T in another
 * elimination order (results agree with any other direct solver to rounding).
 *
 * Without SSE2 the same operations run on a two-double struct, in the same order, so the
 * results are bit-identical on every platform.
 *
 * Input of the factorisation: the band in row-wise layout,
 *   a[i*(b+1) + k] = A(i, i-k), k = 0..b (entries with i-k < 0 ignored).
 * Vectors of the solve are in natural order, length n.
 */
#ifndef CATENARY_BANDED_H
#define CATENARY_BANDED_H

#include <stddef.h>

#include "kernel.h"

typedef struct {
    int n, b, p, m;
    double *L;      /* (p+1) rows x b pairs: L(i, i-k) at L[2*(i*b + k-1) + lane]; row p zero */
    double *dinv;   /* p pairs: 1/D */
    double *fw;     /* p rows x (b+1) pairs: l1, c2..c_{b+1} (look-ahead forward) */
    double *bw;     /* p rows x (b+1) pairs: u1, e2..e_{b+1} (look-ahead back) */
    double *cT;     /* m x b: L(middle s, top row p-b+k) (0 where p-b+k < 0) */
    double *cB;     /* m x b: L(middle s, bottom row p-b+k) */
    double *Lm;     /* m x m: middle factor, strictly lower = L, diagonal = 1/D */
    double *ym;     /* m scratch */
    double *pipe;   /* 2*(b+2) + m*m scratch */
    double *yp;     /* 2p: forward result in pair order (read back as one load per row pair) */
    double *gp;     /* 2p: g in pair order, packed on first use for gsrc */
    const double *gsrc;
    cat_allocator alloc;
} cat_tw;

/* Allocate for size n, bandwidth b (0 <= b < n) through alloc (NULL: calloc).  Returns 0
 * on success. */
int cat_tw_alloc(cat_tw *f, int n, int b, const cat_allocator *alloc);
void cat_tw_free(cat_tw *f);

/* Factorise the row-wise band a (not modified).  Returns -1 on success, else the natural
 * row whose pivot was not positive (or not finite, or below 1e-14 of its diagonal entry). */
int cat_tw_factor(cat_tw *f, const double *a);

/* Solve A x = r (x may be r).  If g is non-NULL, returns g^T x (summed in a fixed order). */
double cat_tw_solve(cat_tw *f, const double *r, double *x, const double *g);

#endif
