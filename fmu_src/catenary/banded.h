/*
 * Symmetric positive definite band matrices: in-place LDL^T factorisation and solve.
 *
 * Storage ("row-wise factor layout", one contiguous array of (n + b) * (b + 1) doubles):
 *   f[i*(b+1) + k] = A(i, i-k)  for k = 1..b   (below the diagonal; 0 where i-k < 0)
 *   f[i*(b+1) + 0] = A(i, i)
 *   rows n .. n+b-1 are zero padding.
 * After cat_band_ldlt: f[i*(b+1)] = 1/D(i), f[i*(b+1)+k] = L(i, i-k).
 *
 * Why row-wise: the forward and backward substitutions then walk one contiguous array in
 * order, and the zero padding (before row 0 via zeroed slots, after row n-1 via padding
 * rows) removes every bounds test from the inner loops.
 */
#ifndef CATENARY_BANDED_H
#define CATENARY_BANDED_H

#include <stddef.h>

size_t cat_band_len(int n, int b);

/* Factorise in place.  Returns -1 on success, else the row whose pivot was not positive
 * (or not finite, or below 1e-14 of the diagonal entry): the matrix is not (numerically)
 * positive definite. */
int cat_band_ldlt(int n, int b, double *f);

/* Solve A x = r in place.  x must point into a buffer with b readable zeros before x[0]
 * and b readable zeros after x[n-1] (the padding makes the loops branch-free). */
void cat_band_solve(int n, int b, const double *f, double *x);

#endif
