/*
 * The regular step (length h, S_lin(h) in cache slot 0) in two fused sweeps.
 *
 * The forward sweep of the solve computes the right-hand side M u + C w (plus the loads)
 * row by row as it goes, and also y^T rhs, which is g^T x (y = A^-1 g, A symmetric): the
 * Sherman-Morrison factor of the EA term is known before the back sweep, which then writes
 * q+ and the next history directly.  The throughput-bound history work hides in the
 * latency-bound recurrences of the twisted solve (banded.h).
 *
 * The result is q1, the first MK/MI iterate (no dropper slack); dropper_space.c corrects
 * it.  With k >= 2 EA terms (2 .. CAT_MAX_EA_TERMS) the same sweeps with k dot products
 * and the Woodbury correction (sweep_forward_multi, sweep_back_multi; the rank-1 ones are
 * untouched).  Bandwidths 1..4 with up to as many swept diagonals are compiled as fixed cases;
 * anything else returns CAT_FALLBACK (the factorising path of step.c does the step).
 */
#include "internal.h"

#include <string.h>

/* Records of the regular step's sweeps: everything a row needs, contiguous (one stream
 * instead of a dozen: the sweeps are load-bound once the recurrences are hidden).
 *   forward, pair i: fw (b+1 pairs), y, M0, C0, then per swept diagonal Mp, Mm, Cp, Cm
 *   back,    pair i: dinv, bw (b+1 pairs), y
 * With k >= 2 EA terms (sys n_ea_multi, at most CAT_MAX_EA_TERMS) "y" is the k columns
 * y_1 .. y_k of Y = A^-1 G, one pair each (k = 1: the layout above). */
int cat_sweep_records(cat_integrator *I)
{
    const cat_tw *f = &I->cache.slot[0].fac;
    const int p = f->p, b = I->bandwidth, w = b + 1;
    const int K = I->n_multi ? I->n_multi : 1;     /* y columns per record: k >= 2 EA terms, else 1 */
    const double *y = I->cache.slot[0].ea_y;
    int i, k, a;
    I->sweep.fwd_width = w + K + 2 + 4 * I->hp.n_swept;
    I->sweep.back_width = w + 1 + K;
    I->sweep.fwd = cat_mem_calloc(&I->alloc, 2 * (size_t)p * (size_t)I->sweep.fwd_width, sizeof(double));
    I->sweep.back = cat_mem_calloc(&I->alloc, 2 * (size_t)p * (size_t)I->sweep.back_width, sizeof(double));
    if (!I->sweep.fwd || !I->sweep.back) return 1;
    for (i = 0; i < p; i++) {
        double *fr = I->sweep.fwd + 2 * (size_t)i * I->sweep.fwd_width, *br = I->sweep.back + 2 * (size_t)i * I->sweep.back_width;
        memcpy(fr, f->fw + 2 * (size_t)i * w, 2 * (size_t)w * sizeof(double));
        for (a = 0; a < K; a++)
            memcpy(fr + 2 * (w + a), (I->n_multi ? I->cache.slot[0].multi_y + (size_t)a * I->n_dof : y) + 2 * i,
                   2 * sizeof(double));
        if (i < I->hp.n_swept_pairs) {
            const int o = w + K - 1;               /* K = 1: the offsets of the rank-1 layout */
            memcpy(fr + 2 * (o + 1), I->hp.m_diag + 2 * i, 2 * sizeof(double));
            memcpy(fr + 2 * (o + 2), I->hp.c_diag + 2 * i, 2 * sizeof(double));
            for (k = 0; k < I->hp.n_swept; k++) {
                memcpy(fr + 2 * (o + 3 + 4 * k), I->hp.m_plus[k] + 2 * i, 2 * sizeof(double));
                memcpy(fr + 2 * (o + 4 + 4 * k), I->hp.m_minus[k] + 2 * i, 2 * sizeof(double));
                memcpy(fr + 2 * (o + 5 + 4 * k), I->hp.c_plus[k] + 2 * i, 2 * sizeof(double));
                memcpy(fr + 2 * (o + 6 + 4 * k), I->hp.c_minus[k] + 2 * i, 2 * sizeof(double));
            }
        }
        memcpy(br, f->dinv + 2 * i, 2 * sizeof(double));
        memcpy(br + 2, f->bw + 2 * (size_t)i * w, 2 * (size_t)w * sizeof(double));
        for (a = 0; a < K; a++)
            memcpy(br + 2 * (w + 1 + a), (I->n_multi ? I->cache.slot[0].multi_y + (size_t)a * I->n_dof : y) + 2 * i,
                   2 * sizeof(double));
    }
    return 0;
}

/* Forward sweep with the right-hand side (history product + extra_rhs, boundary rows from
 * boundary_rhs)
 * formed on the fly; returns y^T rhs.  B: bandwidth, ND: swept diagonals (compile-time). */
CAT_INLINE double sweep_forward(cat_integrator *I, const int B, const int ND)
{
    cat_tw *f = &I->cache.slot[0].fac;
    const int p = f->p, w = B + 1, iF = I->hp.n_swept_pairs, rw = 2 * (w + 3 + 4 * ND);
    const double *rec = I->sweep.fwd, *y = I->cache.slot[0].ea_y, *extra = I->sweep.extra_rhs;
    const double *brhs = I->sweep.boundary_rhs, *u = I->u_cur, *wv = I->w_cur;
    double *x = I->scratch_a, ys = 0.0;
    int dd[CAT_MAX_SWEPT + 1];
    v2d yh[5], rm1 = v_zero(), acc = v_zero();
    int i, k, s;
    for (k = 0; k < ND; k++) dd[k] = 2 * I->hp.swept_diag[k];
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
        v2d sum = v_add(v_add(v_mul(v_ld(c), v_ld(ui)), v_mul(v_ld(c + 2), v_ld(wi))), v_ld(extra + 2 * i));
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
        FWD_ROW(v_ld2(brhs + (i - iF), brhs + (p - iF) + (i - iF)))
    }
#undef FWD_ROW
    /* middle: its right-hand side into x, then the dense block */
    for (s = 0; s < f->m; s++) {
        const double R = brhs[2 * (p - iF) + s];
        x[2 * p + s] = R;
        ys += y[2 * p + s] * R;
    }
    cat_tw_middle(f, x, x);
    return ys + (v_lo(acc) + v_hi(acc));
}

/* Back sweep; each row goes straight into q+ = X - sig y and the next history (q_next, u_next,
 * w_next).  Returns 0, or 1 if q+ is not finite. */
CAT_INLINE int sweep_back(cat_integrator *I, double sig, const history_coef *H, const int B)
{
    cat_tw *f = &I->cache.slot[0].fac;
    const int p = f->p, w = B + 1, rw = 2 * (w + 2);
    const double *rec = I->sweep.back, *L = f->L, *y = I->cache.slot[0].ea_y, *x = I->scratch_a;
    const double *Uo = I->u_cur, *Wo = I->w_cur;
    double *q = I->q_next, *U = I->u_next, *W = I->w_next;
    const v2d vs = v_set1(sig), zero = v_zero();
    v2d yh[5], zp = v_zero(), chk = v_zero();
    int i, k, s;
    const int ilo = p - B - 1 < 0 ? 0 : p - B - 1;
#define EMIT(X)                                                                          \
    {                                                                                    \
        const v2d Q = v_sub((X), v_mul(vs, v_ld(r + 2 * (w + 1))));                      \
        const v2d Wp_ = v_ld(Wo + 2 * i), Up_ = v_ld(Uo + 2 * i);                        \
        v_st(q + 2 * i, Q);                                                              \
        v_st(U + 2 * i, v_sub(v_sub(v_mul(H->q_to_u, Q), v_mul(H->u_from_w, Wp_)), v_mul(H->u_from_u, Up_))); \
        v_st(W + 2 * i, v_sub(v_sub(v_mul(H->q_to_w, Q), v_mul(H->w_from_w, Wp_)), v_mul(H->w_from_u, Up_))); \
        chk = v_add(chk, v_mul(Q, zero));                                                \
    }
    for (s = 0; s < f->m; s++) {
        const int j = 2 * p + s;
        const double Q = x[j] - sig * y[j];
        q[j] = Q;
        U[j] = v_lo(H->q_to_u) * Q - v_lo(H->u_from_w) * Wo[j] - v_lo(H->u_from_u) * Uo[j];
        W[j] = v_lo(H->q_to_w) * Q - v_lo(H->w_from_w) * Wo[j] - v_lo(H->w_from_u) * Uo[j];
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

/* ---- k >= 2 EA terms: the same sweeps with k dot products and k corrections ----------
 * The forward sweep returns ys_a = y_a^T rhs = g_a^T x (x = A^-1 rhs) for each term; the
 * Woodbury correction is q+ = x - Y sig, sig = W ys, W = (C^-1 + G^T Y)^-1 (slot 0's
 * multi_w), applied row by row in the back sweep.  K is the number of terms (2 ..
 * CAT_MAX_EA_TERMS, a run-time bound; B and ND compile-time); the rank-1 functions above are untouched
 * (k = 1 keeps its bits). */
CAT_INLINE void sweep_forward_multi(cat_integrator *I, const int B, const int ND, const int K, double *ys_out)
{
    cat_tw *f = &I->cache.slot[0].fac;
    const int n = I->n_dof;
    const int p = f->p, w = B + 1, iF = I->hp.n_swept_pairs, rw = 2 * (w + K + 2 + 4 * ND);
    const double *rec = I->sweep.fwd, *Y = I->cache.slot[0].multi_y, *extra = I->sweep.extra_rhs;
    const double *brhs = I->sweep.boundary_rhs, *u = I->u_cur, *wv = I->w_cur;
    double *x = I->scratch_a, ys[CAT_MAX_EA_TERMS];
    int dd[CAT_MAX_SWEPT + 1];
    v2d yh[5], rm1 = v_zero(), acc[CAT_MAX_EA_TERMS];
    int i, k, s, a;
    for (k = 0; k < ND; k++) dd[k] = 2 * I->hp.swept_diag[k];
    for (k = 0; k <= B; k++) yh[k] = v_zero();
    for (a = 0; a < K; a++) { acc[a] = v_zero(); ys[a] = 0.0; }
#define FWD_ROW(RHS)                                                                   \
    {                                                                                  \
        const v2d R = (RHS);                                                           \
        v2d t = v_sub(R, v_mul(v_ld(fw), rm1)), Yv;                                    \
        for (a = 0; a < K; a++) acc[a] = v_add(acc[a], v_mul(v_ld(fw + 2 * (w + a)), R)); \
        for (k = B + 1; k >= 3; k--) t = v_add(t, v_mul(v_ld(fw + 2 * (k - 1)), yh[k - 1])); \
        Yv = v_add(t, v_mul(v_ld(fw + 2), yh[1]));                                     \
        v_st(x + 2 * i, Yv);                                                           \
        for (k = B; k >= 1; k--) yh[k] = yh[k - 1];                                    \
        yh[0] = Yv;                                                                    \
        rm1 = R;                                                                       \
    }
    for (i = 0; i < iF; i++) {
        const double *fw = rec + (size_t)i * rw, *c = fw + 2 * (w + K);
        const double *ui = u + 2 * i, *wi = wv + 2 * i;
        v2d sum = v_add(v_add(v_mul(v_ld(c), v_ld(ui)), v_mul(v_ld(c + 2), v_ld(wi))), v_ld(extra + 2 * i));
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
        FWD_ROW(v_ld2(brhs + (i - iF), brhs + (p - iF) + (i - iF)))
    }
#undef FWD_ROW
    for (s = 0; s < f->m; s++) {
        const double R = brhs[2 * (p - iF) + s];
        x[2 * p + s] = R;
        for (a = 0; a < K; a++) ys[a] += Y[(size_t)a * n + 2 * p + s] * R;
    }
    cat_tw_middle(f, x, x);
    for (a = 0; a < K; a++) ys_out[a] = ys[a] + (v_lo(acc[a]) + v_hi(acc[a]));
}

CAT_INLINE int sweep_back_multi(cat_integrator *I, const double *sig, const history_coef *H, const int B, const int K)
{
    cat_tw *f = &I->cache.slot[0].fac;
    const int n = I->n_dof;
    const int p = f->p, w = B + 1, rw = 2 * (w + 1 + K);
    const double *rec = I->sweep.back, *L = f->L, *Y = I->cache.slot[0].multi_y, *x = I->scratch_a;
    const double *Uo = I->u_cur, *Wo = I->w_cur;
    double *q = I->q_next, *U = I->u_next, *W = I->w_next;
    const v2d zero = v_zero();
    v2d vs[CAT_MAX_EA_TERMS], yh[5], zp = v_zero(), chk = v_zero();
    int i, k, s, a;
    const int ilo = p - B - 1 < 0 ? 0 : p - B - 1;
    for (a = 0; a < K; a++) vs[a] = v_set1(sig[a]);
#define EMIT(X)                                                                          \
    {                                                                                    \
        v2d Q = (X);                                                                     \
        const v2d Wp_ = v_ld(Wo + 2 * i), Up_ = v_ld(Uo + 2 * i);                        \
        for (a = 0; a < K; a++) Q = v_sub(Q, v_mul(vs[a], v_ld(r + 2 * (w + 1 + a))));  \
        v_st(q + 2 * i, Q);                                                              \
        v_st(U + 2 * i, v_sub(v_sub(v_mul(H->q_to_u, Q), v_mul(H->u_from_w, Wp_)), v_mul(H->u_from_u, Up_))); \
        v_st(W + 2 * i, v_sub(v_sub(v_mul(H->q_to_w, Q), v_mul(H->w_from_w, Wp_)), v_mul(H->w_from_u, Up_))); \
        chk = v_add(chk, v_mul(Q, zero));                                                \
    }
    for (s = 0; s < f->m; s++) {
        const int j = 2 * p + s;
        double Q = x[j];
        for (a = 0; a < K; a++) Q -= sig[a] * Y[(size_t)a * n + j];
        q[j] = Q;
        U[j] = v_lo(H->q_to_u) * Q - v_lo(H->u_from_w) * Wo[j] - v_lo(H->u_from_u) * Uo[j];
        W[j] = v_lo(H->q_to_w) * Q - v_lo(H->w_from_w) * Wo[j] - v_lo(H->w_from_u) * Uo[j];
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

/* sig = W ys (k x k, row-major) */
static void multi_sigma(const cat_integrator *I, const double *ys, double *sig)
{
    const int K = I->n_multi;
    const double *Wm = I->cache.slot[0].multi_w;
    int a, b;
    for (a = 0; a < K; a++) {
        double t = 0.0;
        for (b = 0; b < K; b++) t += Wm[a * K + b] * ys[b];
        sig[a] = t;
    }
}

/* Boundary rows' right-hand sides and the extra entries of the swept rows, into
 * boundary_rhs and extra_rhs (extra_rhs already holds the loads). */
static void sweep_prepare_rhs(cat_integrator *I)
{
    int r;
    for (r = 0; r < I->hp.n_boundary; r++) {
        const int j = I->hp.boundary_row[r];
        I->sweep.boundary_rhs[r] = cat_product_row(I, j, I->u_cur, I->w_cur) + I->sweep.extra_rhs[I->pos[j]];
    }
    cat_product_extra(I, I->u_cur, I->w_cur, I->sweep.extra_rhs);
}

void cat_sweep_clear_extra(cat_integrator *I)
{
    int J, k;
    for (k = 0; k < I->hp.n_extra; k++) I->sweep.extra_rhs[I->hp.extra[k].row] = 0.0;
    for (J = 0; J < 2 * I->par.n_loads; J++) if (I->load_pos[J] >= 0) I->sweep.extra_rhs[I->load_pos[J]] = 0.0;
}

/* The string catenary's band (half-bandwidth 2, one swept diagonal: every bundled scenario),
 * rank 1 or K = 2 .. CAT_MAX_EA_TERMS EA terms with K at compile time (≈ 4 % faster per step
 * than a run-time K; compile-time K everywhere tripled this file's instantiations and compile
 * time, 5.2 s against 2.3 s, which every FMU build pays).  Returns 1 if q+ is not finite, 0,
 * or -1 for a K out of range (not reached: step.c checks). */
CAT_INLINE int string_sweeps(cat_integrator *I, const history_coef *H)
{
    double ys, sig, ysk[CAT_MAX_EA_TERMS], sigk[CAT_MAX_EA_TERMS];
#define STEP(K_) sweep_forward_multi(I, 2, 1, K_, ysk); multi_sigma(I, ysk, sigk); \
        return sweep_back_multi(I, sigk, H, 2, K_)
    switch (I->n_multi) {
    case 0:
        ys = sweep_forward(I, 2, 1);
        sig = I->has_ea ? I->cache.slot[0].ea_scale * ys : 0.0;
        return sweep_back(I, sig, H, 2);
    case 2: STEP(2);
    case 3: STEP(3);
    case 4: STEP(4);
    default: return -1;
    }
#undef STEP
}

/* The same operations in the VEX encoding where the CPU has AVX: its three-operand form needs
 * none of the register copies of SSE2's two-operand one (23 % fewer instructions per step).
 * No FMA and no wider vectors, so the results are the same bits (tests/test_catenary_kernel.py
 * compares this build with -DCAT_NO_AVX and -DCAT_NO_SIMD; benchmarks/README.md, "What bounds
 * the kernel's step").  x86-64 with GCC or Clang only; elsewhere the one version. */
#if !defined(CAT_NO_SIMD) && !defined(CAT_NO_AVX) && defined(__x86_64__) && defined(__GNUC__) && defined(__SSE2__)
#define CAT_AVX_CLONE 1
__attribute__((target("avx"))) static int string_sweeps_avx(cat_integrator *I, const history_coef *H)
{
    return string_sweeps(I, H);
}

static int cpu_has_avx(void)
{
    __builtin_cpu_init();              /* idempotent; needed if called before the library's constructors */
    return __builtin_cpu_supports("avx");
}
#endif

static int string_sweeps_sse2(cat_integrator *I, const history_coef *H)
{
    return string_sweeps(I, H);
}

/* q+ (no dropper correction yet) and the next history by the two fused sweeps.  Returns
 * CAT_OK, an error, or CAT_FALLBACK; q_next holds q1 (sigma already applied). */
int cat_regular_sweeps(cat_integrator *I)
{
    const history_coef H = cat_history_coef(I, &I->step_coef);
    double ys, sig, ysk[CAT_MAX_EA_TERMS], sigk[CAT_MAX_EA_TERMS];
    int bad;
    sweep_prepare_rhs(I);
    if (I->n_multi > CAT_MAX_EA_TERMS) return CAT_FALLBACK;        /* (not reached: step.c checks) */
    if (I->bandwidth == 2 && I->hp.n_swept == 1) {
#ifdef CAT_AVX_CLONE
        bad = cpu_has_avx() ? string_sweeps_avx(I, &H) : string_sweeps_sse2(I, &H);
#else
        bad = string_sweeps_sse2(I, &H);
#endif
        if (bad < 0) return CAT_FALLBACK;
    } else if (I->n_multi) {
        /* the other bands take K as a run-time bound */
#define CASE(B_, ND_) case (B_) * 16 + (ND_): sweep_forward_multi(I, B_, ND_, I->n_multi, ysk); \
        multi_sigma(I, ysk, sigk); bad = sweep_back_multi(I, sigk, &H, B_, I->n_multi); break;
        switch (I->bandwidth * 16 + I->hp.n_swept) {
        CASE(1, 0) CASE(1, 1) CASE(2, 0) CASE(2, 2) CASE(3, 1) CASE(3, 2) CASE(3, 3)
        CASE(4, 1) CASE(4, 2) CASE(4, 3) CASE(4, 4)
        default: return CAT_FALLBACK;
        }
#undef CASE
    } else {
#define CASE(B_, ND_) case (B_) * 16 + (ND_): ys = sweep_forward(I, B_, ND_); \
        sig = I->has_ea ? I->cache.slot[0].ea_scale * ys : 0.0; bad = sweep_back(I, sig, &H, B_); break;
        switch (I->bandwidth * 16 + I->hp.n_swept) {
        CASE(1, 0) CASE(1, 1) CASE(2, 0) CASE(2, 2) CASE(3, 1) CASE(3, 2) CASE(3, 3)
        CASE(4, 1) CASE(4, 2) CASE(4, 3) CASE(4, 4)
        default: return CAT_FALLBACK;             /* b = 0 or b > 4: factorising path */
        }
#undef CASE
    }
    cat_sweep_clear_extra(I);
    return bad ? cat_seterr(I, CAT_ERR_NONFINITE, "step produced non-finite displacements") : CAT_OK;
}
