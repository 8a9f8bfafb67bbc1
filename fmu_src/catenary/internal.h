/* Private definitions of the catenary kernel (not part of the API): the loaded system
 * (loader.c), allocation helpers, and the integrator, whose concerns live in one file each:
 *
 *   integrator.c     creation, teardown, reset, outputs and diagnostics
 *   step.c           cat_step / cat_static: sub-steps, loads, the MK/MI iteration of the
 *                    factorising path, commit and roll-back
 *   factor_cache.c   the cache of factorised effective matrices
 *   history.c        the history product M u + C w and the history vectors' update
 *   regular_sweep.c  the regular step's two fused sweeps (history product inside the solve)
 *   dropper_space.c  the MK/MI iteration in dropper space (Woodbury, O(droppers) per iteration)
 *   state.c          the state buffer (cat_state_save / cat_state_restore)
 *
 * Words used throughout: a "position" is an index in the pair layout of banded.h, a "DOF"
 * or "row" a natural index.  The "history" of a step is the pair (u, w) with
 *     rhs = f + M u + C w,  u = a0 q + a2 v + a3 a,  w = a1 q + a4 v + a5 a,
 * the kernel's state representation instead of (v, a): see integrator.c.  A dropper's
 * "elongation" is q[messenger DOF] - q[contact DOF]; it is slack when that is below its
 * slack threshold, and the "slack set" is the sorted list of slack droppers.
 */
#ifndef CATENARY_INTERNAL_H
#define CATENARY_INTERNAL_H

#include <stddef.h>
#include <string.h>

#include "kernel.h"
#include "window.h"
#include "banded.h"
#include "simd.h"

/* The loaded resource, immutable after cat_load (field names as in
 * catenary_model.discretise.CatenarySystem).  Matrices in diagonal-major lower band storage
 * as in the file: A[d*n + j] = A(j+d, j) for j < n-d, zero for j >= n-d. */
struct cat_system {
    int n_dof, bandwidth;
    double *M, *C, *K;
    double ea_coefficient;       /* EA / L_e of the sliding messenger; 0 disables the rank-1 term */
    double *ea_vector;           /* g (n_dof): the rank-1 term is ea_coefficient g g^T */
    int n_ea_multi;              /* version 2 with k >= 2 EA terms (one per tensioning section of
                                  * a window): sum_i c_i g_i g_i^T, applied by Woodbury
                                  * (ea_coefficient is then 0); the fast paths for
                                  * k <= CAT_MAX_EA_TERMS, the factorising path always */
    double *ea_multi_c;          /* c_i (n_ea_multi) */
    double *ea_multi_g;          /* g_i: n_ea_multi rows of n_dof */
    int n_droppers;
    int *dropper_dof_m, *dropper_dof_c;   /* messenger and contact-wire DOF of each dropper */
    double *dropper_k, *dropper_R0, *dropper_x;
    int n_wire_nodes;
    double *wire_x;              /* strictly ascending */
    int *wire_dof;               /* -1: fixed */
    double contact_tension;      /* for the local deflection F a b/(T l) under a load; 0 = off */
    int kernel_loads, kernel_taps;   /* the moving-load local deflection z_J = sum_k g_Jk F_J,n-k */
    double kernel_h;             /* (contact_kernel.c): taps per load, sampled at steps of kernel_h; */
    double *kernel_g;            /* kernel_loads rows of kernel_taps; NULL / 0 = none */
    double *wire_height;         /* per wire node the built height change of a contact-wire
                                  * irregularity, added to the wire under a load (cat_wire_height);
                                  * NULL = none (record `wire_height`, docs/physics.md section 14) */
    int n_supports;
    double *support_x;
    int *support_dof_c, *support_dof_m;   /* -1: fixed */
    cat_params defaults;         /* n_loads = 1 */
    double checksum;
    cat_allocator alloc;
};

/* What a line keeps of a window system it does not hold: its sizes, and where its text is. */
typedef struct {
    int n_dof, n_wire_nodes, n_supports;
    size_t state_size;           /* cat_system_state_size */
    double length;               /* wire_x[last] - wire_x[0] */
    size_t offset;               /* of its text in the source */
    int bytes;
    long first_line;             /* of its text in the resource, for messages */
    int users;                   /* cat_line_acquire count */
    size_t sys_bytes;            /* memory of its parsed system (cat_system_bytes) */
    unsigned long long released; /* when it was last released (the cache's least recent) */
} cat_window_info;

/* The window resource of a line (catenary_windows.txt, loader.c; used by window.c).  Read
 * from a source that can seek, a window's system is parsed when an integrator needs it
 * (cat_line_acquire); when the last one lets it go (cat_line_release) it stays parsed in
 * a cache of at most cache_bound bytes of released systems (the least recently released
 * freed first): a long line's 64 window systems are ~30 MB, its run needs 3 of them at a
 * time, and the keys of its sections recur in a cycle the cache holds. */
struct cat_line {
    int n_spans;
    double *support_x;           /* n_spans + 1 mast abscissae of the line, ends included */
    int *placement;              /* 5 per span s of the trailing pantograph: e0, e1, f0, f1, window */
    int n_windows;
    cat_system **systems;        /* one per window key, in window-local abscissae (0 at mast e0);
                                  * NULL while not held (a seekable source) */
    cat_window_info *info;       /* per window */
    int **messenger_dof;         /* per window: messenger DOF of each wire node (-1 fixed) */
    int **stitch_dof;            /* per window: stitch-wire DOF of each node (-1 none); NULL
                                  * without stitch wires (format version 1) */
    cat_source src;              /* seek == NULL: every system held from the load on */
    size_t cache_bound;          /* bytes of released systems kept parsed (CAT_LINE_CACHE_BYTES) */
    size_t cached_bytes;         /* bytes of the released systems kept now */
    unsigned long long clock;    /* releases so far */
    cat_allocator alloc;
};

/* Allocation through an allocator (NULL members: calloc/free).  cat_mem_calloc returns
 * zeroed memory, never NULL for a zero count, NULL on failure or size overflow;
 * cat_mem_grow is realloc for allocators without one. */
void *cat_mem_calloc(const cat_allocator *a, size_t count, size_t size);
void cat_mem_free(const cat_allocator *a, void *p);
void *cat_mem_grow(const cat_allocator *a, void *p, size_t old_bytes, size_t new_bytes);

/* snprintf into err (if non-NULL) */
void cat_fmt_err(char *err, size_t errlen, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* ==================================================================== the integrator */

#define CAT_FACTOR_SLOTS 4   /* pinned S_lin(h) + 3 LRU: corrected(h), short sub-step, static */
#define CAT_MAX_SWEPT 8      /* off-diagonals swept in the history product; the rest are lists */
#define CAT_FALLBACK (-1)    /* "use the factorising path": the dropper-space / fused path gave up */
#define CAT_MAX_EA_TERMS 4   /* k >= 2 EA terms (a window over k sections): the fused sweeps, dropper
                              * space and the look-ahead take up to this many; more: the factorising
                              * path only (the look-ahead says so in its error) */

/* Newmark coefficients of a step of length h (as numerics.newmark.coefficients). */
typedef struct {
    double h, a0, a1, a2, a3, a4, a5, gamma;
} newmark_coef;

/* Multipliers of the history update: the next regular step's history from q+ and the
 * history (u, w) the step that produced q+ used:
 *   u_next = q_to_u q+ - u_from_w w - u_from_u u,  w_next = q_to_w q+ - w_from_w w - w_from_u u.
 * Two-lane (both lanes equal) because the fused sweeps apply them to position pairs. */
typedef struct {
    v2d q_to_u, q_to_w, u_from_w, u_from_u, w_from_w, w_from_u;
} history_coef;

/* One factorised effective matrix A + c g g^T, A = a0 M + a1 C + K - sum_slack (1-kappa) k b b^T.
 * The same key always factorises to the same bits, so a cache hit never changes a result. */
typedef struct {
    int valid;
    double a0, a1;                 /* key: Newmark coefficients ... */
    int n_slack;                   /* ... and the sorted slack set the matrix is corrected for */
    int *slack;
    cat_tw fac;                    /* twisted LDL^T of the banded part A */
    double *ea_y;                  /* y = A^-1 g (pair layout): the EA term is applied by
                                    * Sherman-Morrison, q = x - sigma y, never factorised */
    double ea_scale;               /* c / (1 + c g^T y): sigma = ea_scale g^T x */
    double *multi_y;               /* k >= 2 EA terms: Y = A^-1 [g_1 .. g_k] (k vectors, pair layout) */
    double *multi_w;               /* W = (C^-1 + G^T Y)^-1 (k x k): x -= Y W G^T x in cat_factor_solve */
    unsigned long long lru_stamp;  /* last use; ~0 pins slot 0 (S_lin(h), used every step) */
} factor_slot;

typedef struct {
    factor_slot slot[CAT_FACTOR_SLOTS];
    unsigned long long clock;      /* LRU time, one tick per hit or build */
    double *assembly;              /* (b+1) n: natural row-wise band being factorised */
} factor_cache;

/* An exact in-place addition to a right-hand side, remembered so that it can be undone
 * bit for bit (adding -v back would not restore r[pos] exactly). */
typedef struct { int pos; double old; } rhs_patch;

/* One entry of M or C that the swept diagonals miss, in a swept row:
 * out[row] += value * (from_w ? w : u)[col] (positions). */
typedef struct { int row, col, from_w; double value; } product_entry;

/* The history product M u + C w in the pair layout (history.c).  Off-diagonals dense
 * enough are swept two lanes at a time over pairs [0, n_swept_pairs); the pairs beyond
 * (whose neighbours would run into the middle block) and the middle are "boundary rows",
 * formed row by row from the natural band. */
typedef struct {
    int n_swept, swept_diag[CAT_MAX_SWEPT], max_swept_diag;
    int n_swept_pairs;
    double *m_diag, *c_diag;       /* 2 n_swept_pairs: diagonal of M, C per position */
    /* per swept diagonal k: coefficients of M, C on the neighbour pairs i + d (plus) and
     * i - d (minus), per position; "minus" is 0 for i < d (the padding zeros are read) */
    double *m_plus[CAT_MAX_SWEPT], *m_minus[CAT_MAX_SWEPT], *c_plus[CAT_MAX_SWEPT], *c_minus[CAT_MAX_SWEPT];
    product_entry *extra;          /* non-swept entries whose row is swept */
    int n_extra;
    int n_boundary, *boundary_row; /* natural rows: pairs [n_swept_pairs, p) lane 0, lane 1, middle */
} product_plan;

/* The regular step's fused sweeps (regular_sweep.c). */
typedef struct {
    /* per-pair records: everything a row of the sweep reads, contiguous (one memory stream
     * instead of a dozen: the sweeps are load-bound once the recurrences are hidden) */
    double *fwd, *back;
    int fwd_width, back_width;     /* record widths in pairs */
    double *boundary_rhs;          /* right-hand sides of the boundary rows, in product_plan order */
    double *extra_rhs;             /* loads and extra product entries, added by the forward
                                    * sweep; all zero between steps (cleared after use) */
} sweep_data;

/* Column k of the dropper-space operator (dropper_space.c): z_k = B^-1 (e_m - e_c) stored
 * only on the natural window of DOFs where it is not negligible (it decays fast along the
 * band), g_dot_z = g^T z_k, and coupling[j - first_dropper] = b_j^T z_k for the droppers
 * j in [first_dropper, first_dropper + n_coupled) whose DOFs the window reaches. */
typedef struct {
    int lo, len;                   /* the window: natural DOFs [lo, lo + len) */
    double *z;
    double g_dot_z;
    int first_dropper, n_coupled;
    double *coupling;
    size_t z_off, coupling_off;    /* offsets into the pools: they are reallocated while the
                                    * columns are built, z and coupling are set at the end */
} dropper_column;

/* Dropper space: the MK/MI iterations at O(droppers) per iteration (dropper_space.c). */
typedef struct {
    int ready;                     /* set up (droppers present, kappa < 1, windows narrow) */
    int disabled;                  /* testing: cat_use_fast_path(I, 0) */
    dropper_column *col;
    double *z_pool, *coupling_pool;
    double *ea_y_elong;            /* e_j = b_j^T y: what the EA correction -sigma y does to
                                    * the elongation of dropper j (k >= 2 terms: k rows of
                                    * n_droppers, row a for y_a) */
    double *ea_y_natural;          /* y in natural order (0 without the EA term; k >= 2: k rows of n) */
    double *y_block_max;           /* max |y| per block of DS_Y_BLOCK DOFs: bounds the rank-1
                                    * part of a change outside every window without a sweep
                                    * (k >= 2: k rows of n_y_blocks) */
    double *multi_wgz;             /* k >= 2 EA terms: per column k, W G^T z_k (k doubles): the
                                    * Woodbury correction of Z e_k is -Y (W G^T z_k) */
    int n_y_blocks;
    double *elong1;                /* elongations of q1 (the first, uncorrected iterate) */
    double *elong;                 /* elongations of the current iterate */
    double *force;                 /* per dropper: slack-force correction phi (MK) or its change
                                    * (MI); zero except on the support being worked on */
    double *mi_force_prev, *mi_force_cur;  /* MI: f^(i-1), f^i (swapped as it iterates);
                                    * zero outside their sets, all zero between steps */
    double *mk_matrix, *mk_rhs;    /* MK: the r x r system (I - G_SS W_S) d = rhs, r <= DS_MAX_SLACK */
    int *mk_pivot;
    int *spans;                    /* 2 per column: sorted windows of a change (ds_max_change) */
    int *mi_set_cur, *mi_set_next, *mi_set_prev, *mi_set_union;   /* MI: the supports of f^i
                                    * and f^(i-1), S(q^(i+1)), and the union (where the change
                                    * f^i - f^(i-1) can be non-zero) */
    double *dq;                    /* n natural: Z df summed over the windows (ds_max_change),
                                    * zero between uses */
    double *window_dq;             /* n natural: correction before scattering, zero between uses */
} dropper_space;

/* A copy of the state, for cat_step calls of several sub-steps: a failure after a good
 * sub-step restores it (sub-steps commit one by one). */
typedef struct {
    double *q, *u_prev, *w_prev, *u_cur, *w_cur;
    int q_static, *slack;
    newmark_coef q_coef;
    double *khist;                 /* the moving-load kernel's force history (contact_kernel.c) */
    int khead;
} saved_state;

struct cat_integrator {
    const cat_system *sys;
    cat_allocator alloc;
    cat_params par;
    int n_dof, bandwidth, n_droppers;
    int has_ea;                    /* the EA rank-1 term c g g^T is present */
    int n_multi;                   /* k >= 2 EA terms (sys->n_ea_multi); the fast paths take
                                    * k <= CAT_MAX_EA_TERMS, more: the factorising path only */
    double *multi_g;               /* their g_i in pair layout (k n) */
    double *multi_gx;              /* 2 k scratch */
    int n_pairs, n_middle;         /* chain pairs and middle rows of the pair layout */
    int pad;                       /* zero doubles before element 0 of every history vector
                                    * (2 max_swept_diag): the sweep reads pair i - d for i < d */
    int *pos;                      /* natural row -> position */
    int *messenger_pos, *contact_pos;   /* per dropper: positions of its two DOFs */
    newmark_coef step_coef;        /* the regular step h */
    double one_minus_kappa;        /* fraction of its stiffness a slack dropper loses */
    int continuous_law;
    double *slack_threshold;       /* delta_s = -R0/k: slack when the elongation is below it */
    double *lost_stiffness;        /* (1 - kappa) k: what a slack dropper takes off the matrix */
    double *ea_g;                  /* g in pair layout */

    product_plan hp;
    sweep_data sweep;
    factor_cache cache;
    dropper_space ds;

    /* state: q and two histories (pair layout, padded).  "prev" is the history the step
     * that produced q used (v = a1 q - w_prev, a = a0 q - u_prev on demand), "cur" the one
     * the next regular step uses; "next" and "short" are built by a sub-step and swapped
     * in by its commit ("short": the history of a shorter last sub-step, from v and a). */
    double *q, *q_next;
    double *u_prev, *u_cur, *u_next, *u_short, *w_prev, *w_cur, *w_next, *w_short;
    int q_static;                  /* q is a static solution (v = a = 0, "prev" unused) */
    newmark_coef q_coef;           /* else: coefficients of the step that produced q */
    double t;
    int n_slack, *slack;           /* slack set of the last converged step */
    int last_iterations;
    long long total_iterations, total_substeps, n_factorisations, n_fallbacks;
    saved_state saved;
    double *khist;                 /* contact_kernel.c: per load the forces of the last kernel_taps
                                    * steps (a ring from khead); NULL without a kernel */
    int khead;

    /* workspaces */
    double *rhs;                   /* explicit right-hand side (factorising path) */
    double *scratch_a, *scratch_b; /* solve outputs (MI alternates them), v and a, ... */
    double *scratch_natural;       /* n natural */
    int *slack_cur, *slack_new;    /* slack set solved with / of the new iterate */
    int *load_pos;                 /* 2 per load: positions of the element's nodes (-1 fixed) */
    double *load_weight;           /* 2 per load: interpolation weights */
    rhs_patch *patches;
    int n_patches;
    struct cat_lookahead *lookahead;   /* compliance.c: the look-ahead of the coming step, made on
                                    * first use (NULL until then) */
    char err[384];
};

/* ---- shared between the files ------------------------------------------------------ */

/* integrator.c */
int cat_seterr(cat_integrator *I, int code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
newmark_coef cat_newmark_coef(double h, double beta, double gamma);
/* Contact-wire element e and local coordinate t of x (0 if x is off the wire or NaN). */
int cat_locate(const cat_system *S, double x, int *e, double *t);
/* the built height change at (element e, t) of cat_locate: wire_height interpolated as the
 * displacement is, (1 - t) h_e + t h_e+1 (CatenarySystem.height_at); 0 without one */
double cat_wire_height(const cat_system *S, int e, double t);

/* factor_cache.c */
/* The factorisation for (a0, a1, slack set), built on a miss (NULL and *rc on failure). */
factor_slot *cat_factor_get(cat_integrator *I, double a0, double a1, const int *set, int nset, int *rc);
int cat_factor_build(cat_integrator *I, factor_slot *s, double a0, double a1, const int *set, int nset);
/* x = A^-1 r; returns sigma (q = x - sigma y, 0 without the EA term). */
double cat_factor_solve(const cat_integrator *I, factor_slot *s, const double *r, double *x);

/* history.c */
int cat_product_setup(cat_integrator *I);
double cat_product_row(const cat_integrator *I, int j, const double *u, const double *w);
void cat_product_extra(const cat_integrator *I, const double *u, const double *w, double *out);
void cat_history_product(const cat_integrator *I, const double *u, const double *w, double *out);
history_coef cat_history_coef(const cat_integrator *I, const newmark_coef *c);
int cat_next_history(cat_integrator *I, const double *x, double sig, const double *y, const newmark_coef *c,
                     const double *u_used, const double *w_used);
void cat_velocity_acceleration(const cat_integrator *I, double *v, double *a);

/* regular_sweep.c */
int cat_sweep_records(cat_integrator *I);
int cat_regular_sweeps(cat_integrator *I);
void cat_sweep_clear_extra(cat_integrator *I);

/* dropper_space.c */
int cat_ds_setup(cat_integrator *I);
void cat_ds_free(cat_integrator *I);
int cat_ds_iterate_mk(cat_integrator *I, int *iters, int *ns);
int cat_ds_iterate_mi(cat_integrator *I, int *iters, int *ns);

/* x += Z f on the state being built (q_next, u_next, w_next); G_jk = b_j^T Z e_k */
void cat_ds_apply(cat_integrator *I, const double *f, const int *sup, int nsup);
double cat_ds_coupling(const cat_integrator *I, int j, int k);

/* step.c, for compliance.c: loads of a step, and the commit of a regular sub-step built in
 * q_next, u_next, w_next with slack set slack_cur[0 .. ns) */
int cat_set_loads(cat_integrator *I, const double *F, const double *x);
void cat_loads_into_sweep(cat_integrator *I, const double *F);
void cat_commit_regular(cat_integrator *I, int ns, const double *F);
/* 1 if the resource's moving-load kernel refuses a step of dt (not a whole number of steps of h;
 * cat_step's own rule), before anything is touched */
int cat_kernel_refuses(const cat_integrator *I, double dt);

/* compliance.c: while a look-ahead iterates, the dropper-space iterations hand their final
 * correction (f on sup) to it instead of applying it (returns 1 if it took it) */
int cat_lookahead_defer(cat_integrator *I, const double *f, const int *sup, int nsup);
/* ... and the EA part of its corrections not yet in q_next, u_next, w_next (they lack
 * -ea_scale tau y, times the history factors): the elongations of the first iterate and
 * ds_apply add it.  0 except inside a look-ahead's iteration or commit. */
double cat_lookahead_tau(const cat_integrator *I);
/* k >= 2 EA terms: the same as a k-vector of G^T-space sums (the correction is -Y W tau);
 * NULL when there is none pending */
const double *cat_lookahead_tau_multi(const cat_integrator *I);
void cat_lookahead_free(cat_integrator *I);

/* contact_kernel.c: the moving-load local deflection (no-ops without a kernel) */
int cat_kernel_setup(cat_integrator *I, char *err, size_t errlen);
void cat_kernel_free(cat_integrator *I);
void cat_kernel_reset(cat_integrator *I);
void cat_kernel_fill(cat_integrator *I, const double *F);     /* the static state */
void cat_kernel_push(cat_integrator *I, const double *F);     /* after a committed sub-step */
double cat_kernel_weight(const cat_system *S, int e, double t);  /* at local t of element e: 1, or t / 1 - t
                                                                 * next to an anchored node */
double cat_kernel_first(const cat_integrator *I, int J, double w);   /* w g_J0 */
double cat_kernel_coming(const cat_integrator *I, int J, double w);  /* w times the coming step's history part */
double cat_kernel_after(const cat_integrator *I, int J, double w, double F);   /* the local deflection after
                                                                 * the last step */
/* the history of `from` into `to` (a moving window's re-basing: the history is the loads',
 * not the window's); an error when only one has a kernel or their sizes differ */
int cat_kernel_copy(cat_integrator *to, const cat_integrator *from);
void cat_kernel_keep(cat_integrator *I, int save);            /* 1: history -> saved, 0: back */

/* history vectors: n doubles after I->pad zeros */
double *cat_vec_new(const cat_integrator *I);
void cat_vec_free(const cat_integrator *I, double *p);

static inline int same_slack_set(const int *a, int na, const int *b, int nb)
{
    return na == nb && (na == 0 || memcmp(a, b, (size_t)na * sizeof *a) == 0);
}

#endif
