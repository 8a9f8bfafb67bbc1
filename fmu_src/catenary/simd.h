/* Two-lane double arithmetic for the hot loops: SSE2 intrinsics where available (every
 * x86-64 compiler), else a two-double struct with the same operations in the same order,
 * so results are bit-identical on every platform.  Written by hand because gcc -O2 does
 * not vectorise loops of unknown trip count and cannot prove the kernel's arrays disjoint. */
#ifndef CATENARY_SIMD_H
#define CATENARY_SIMD_H

#if defined(__GNUC__)
#define CAT_INLINE static inline __attribute__((always_inline))
#else
#define CAT_INLINE static inline
#endif

/* ---- two-lane arithmetic: SSE2 where available, else a struct (same results) ---- */
/* CAT_NO_SIMD forces the portable version (tests check that both give the same bits). */
#if !defined(CAT_NO_SIMD) && (defined(__SSE2__) || defined(_M_X64) || (defined(_M_IX86_FP) && _M_IX86_FP >= 2))
#include <emmintrin.h>
typedef __m128d v2d;
CAT_INLINE v2d v_ld(const double *p) { return _mm_loadu_pd(p); }
CAT_INLINE v2d v_ld2(const double *lo, const double *hi) { return _mm_loadh_pd(_mm_load_sd(lo), hi); }
CAT_INLINE void v_st2(double *lo, double *hi, v2d a) { _mm_store_sd(lo, a); _mm_storeh_pd(hi, a); }
CAT_INLINE v2d v_add(v2d a, v2d b) { return _mm_add_pd(a, b); }
CAT_INLINE v2d v_sub(v2d a, v2d b) { return _mm_sub_pd(a, b); }
CAT_INLINE v2d v_mul(v2d a, v2d b) { return _mm_mul_pd(a, b); }
CAT_INLINE v2d v_zero(void) { return _mm_setzero_pd(); }
CAT_INLINE double v_lo(v2d a) { return _mm_cvtsd_f64(a); }
CAT_INLINE double v_hi(v2d a) { return _mm_cvtsd_f64(_mm_unpackhi_pd(a, a)); }
CAT_INLINE void v_st(double *p, v2d a) { _mm_storeu_pd(p, a); }
CAT_INLINE v2d v_set1(double a) { return _mm_set1_pd(a); }
#else
typedef struct { double lo, hi; } v2d;
CAT_INLINE v2d v_ld(const double *p) { v2d r; r.lo = p[0]; r.hi = p[1]; return r; }
CAT_INLINE v2d v_ld2(const double *lo, const double *hi) { v2d r; r.lo = *lo; r.hi = *hi; return r; }
CAT_INLINE void v_st2(double *lo, double *hi, v2d a) { *lo = a.lo; *hi = a.hi; }
CAT_INLINE v2d v_add(v2d a, v2d b) { v2d r; r.lo = a.lo + b.lo; r.hi = a.hi + b.hi; return r; }
CAT_INLINE v2d v_sub(v2d a, v2d b) { v2d r; r.lo = a.lo - b.lo; r.hi = a.hi - b.hi; return r; }
CAT_INLINE v2d v_mul(v2d a, v2d b) { v2d r; r.lo = a.lo * b.lo; r.hi = a.hi * b.hi; return r; }
CAT_INLINE v2d v_zero(void) { v2d r; r.lo = 0.0; r.hi = 0.0; return r; }
CAT_INLINE double v_lo(v2d a) { return a.lo; }
CAT_INLINE double v_hi(v2d a) { return a.hi; }
CAT_INLINE void v_st(double *p, v2d a) { p[0] = a.lo; p[1] = a.hi; }
CAT_INLINE v2d v_set1(double a) { v2d r; r.lo = a; r.hi = a; return r; }
#endif



#endif
