/*
 * window.c -- the moving window of a line (window.h): placement from the trailing
 * pantograph and the transfer of the state between windows, as
 * catenary_model.window.MovingWindow.placement / transfer.  The kernel's per-system code
 * (integrator, step, look-ahead) is used as it is, one integrator per window key, at most
 * CAT_WINDOW_INTEGRATORS of them held (the least recently used freed, made again on demand).
 *
 * Transfer, wire by wire (messenger, contact wire) on the line's abscissa: node abscissae
 * are compared as round(x * 1e6) (integer micrometres, as the reference); a node of both
 * windows keeps its value exactly, any other node of the new window inside the old one is
 * interpolated linearly between the old one's nodes (numpy.interp's formula), nodes outside
 * the old window are 0 (the static state); what the new window does not hold is dropped.
 */
#include "window.h"
#include "internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

struct cat_window {
    cat_line *line;                /* its window systems acquired and released with the integrators */
    cat_params par;
    cat_allocator alloc;
    cat_integrator **integ;        /* per window key: made on demand, at most CAT_WINDOW_INTEGRATORS held */
    unsigned long long *used;      /* per window key: last use (0 never), for the least recently used */
    unsigned long long clock;
    int n_held;
    int row;                       /* placement row (span of the trailing pantograph), -1 none */
    long long shifts;
    /* transfer scratch, sized for the largest window */
    double *qa, *va, *aa, *qb, *vb, *ab, *node_a, *node_b;
    long long *ka;
};

int cat_line_n_spans(const cat_line *L) { return L->n_spans; }
double cat_line_length(const cat_line *L) { return L->support_x[L->n_spans] - L->support_x[0]; }
double cat_line_support(const cat_line *L, int i) { return L->support_x[i < 0 ? 0 : i > L->n_spans ? L->n_spans : i]; }

int cat_line_span_of(const cat_line *L, double x)
{
    /* searchsorted(support_x, x, side="right") - 1, clamped to 0 .. n_spans - 1 */
    int lo = 0, hi = L->n_spans + 1;
    while (lo < hi) {
        const int mid = lo + (hi - lo) / 2;
        if (L->support_x[mid] <= x) lo = mid + 1;
        else hi = mid;
    }
    lo -= 1;
    if (lo < 0) lo = 0;
    if (lo > L->n_spans - 1) lo = L->n_spans - 1;
    return lo;
}

size_t cat_line_state_size(const cat_line *L)
{
    size_t m = 0;
    int k;
    for (k = 0; k < L->n_windows; k++) if (L->info[k].state_size > m) m = L->info[k].state_size;
    return m;
}

int cat_line_max_supports(const cat_line *L)
{
    int k, m = 0;
    for (k = 0; k < L->n_windows; k++) if (L->info[k].n_supports > m) m = L->info[k].n_supports;
    return m;
}

int cat_line_max_dofs(const cat_line *L)
{
    int k, m = 0;
    for (k = 0; k < L->n_windows; k++) {
        if (L->info[k].n_dof > m) m = L->info[k].n_dof;
        if (L->info[k].n_wire_nodes > m) m = L->info[k].n_wire_nodes;
    }
    return m;
}

void cat_window_free(cat_window *w)
{
    int k;
    cat_allocator a;
    if (!w) return;
    a = w->alloc;
    if (w->integ)
        for (k = 0; k < w->line->n_windows; k++)
            if (w->integ[k]) {
                cat_integrator_free(w->integ[k]);
                cat_line_release(w->line, k);
            }
    cat_mem_free(&a, w->integ);
    cat_mem_free(&a, w->used);
    cat_mem_free(&a, w->qa); cat_mem_free(&a, w->va); cat_mem_free(&a, w->aa);
    cat_mem_free(&a, w->qb); cat_mem_free(&a, w->vb); cat_mem_free(&a, w->ab);
    cat_mem_free(&a, w->node_a); cat_mem_free(&a, w->node_b); cat_mem_free(&a, w->ka);
    cat_mem_free(&a, w);
}

int cat_window_new(cat_line *L, const cat_params *p, const cat_allocator *alloc, cat_window **out,
                   char *err, size_t errlen)
{
    cat_window *w;
    const size_t m = (size_t)cat_line_max_dofs(L);
    *out = NULL;
    w = cat_mem_calloc(alloc, 1, sizeof *w);
    if (!w) { cat_fmt_err(err, errlen, "window: out of memory"); return CAT_ERR_NOMEM; }
    if (alloc) w->alloc = *alloc;
    w->line = L;
    w->par = *p;
    w->row = -1;
    w->integ = cat_mem_calloc(&w->alloc, (size_t)L->n_windows, sizeof *w->integ);
    w->used = cat_mem_calloc(&w->alloc, (size_t)L->n_windows, sizeof *w->used);
    w->qa = cat_mem_calloc(&w->alloc, m, sizeof(double)); w->va = cat_mem_calloc(&w->alloc, m, sizeof(double));
    w->aa = cat_mem_calloc(&w->alloc, m, sizeof(double)); w->qb = cat_mem_calloc(&w->alloc, m, sizeof(double));
    w->vb = cat_mem_calloc(&w->alloc, m, sizeof(double)); w->ab = cat_mem_calloc(&w->alloc, m, sizeof(double));
    w->node_a = cat_mem_calloc(&w->alloc, m, sizeof(double)); w->node_b = cat_mem_calloc(&w->alloc, m, sizeof(double));
    w->ka = cat_mem_calloc(&w->alloc, m, sizeof(long long));
    if (!w->integ || !w->used || !w->qa || !w->va || !w->aa || !w->qb || !w->vb || !w->ab || !w->node_a || !w->node_b || !w->ka) {
        cat_window_free(w);
        cat_fmt_err(err, errlen, "window: out of memory");
        return CAT_ERR_NOMEM;
    }
    *out = w;
    return CAT_OK;
}

static const int *row_of(const cat_window *w, int row) { return w->line->placement + 5 * (size_t)row; }

/* The integrator of window key k, made if it is not held.  At most CAT_WINDOW_INTEGRATORS
 * are held: making one more frees the least recently used, never the current placement's
 * (a re-basing copies from it; a failed step and an FMU state restore go back to it).  A
 * freshly made integrator is the same as a kept one for everything that follows: the
 * re-basing sets its whole state (cat_set_motion), a state restore sets it from the
 * buffer, the initialization resets it, and its factorisations are deterministic. */
static int integrator_of(cat_window *w, int k, cat_integrator **I, char *err, size_t errlen)
{
    if (!w->integ[k]) {
        char e[400];
        const cat_system *S;
        int rc;
        if (w->n_held >= CAT_WINDOW_INTEGRATORS) {
            const int cur = w->row >= 0 ? row_of(w, w->row)[4] : -1;
            int j, lru = -1;
            for (j = 0; j < w->line->n_windows; j++)
                if (w->integ[j] && j != cur && (lru < 0 || w->used[j] < w->used[lru])) lru = j;
            if (lru >= 0) {
                cat_integrator_free(w->integ[lru]);
                cat_line_release(w->line, lru);    /* its system too (parsed again when needed) */
                w->integ[lru] = NULL;
                w->n_held--;
            }
        }
        if ((rc = cat_line_acquire(w->line, k, &S, err, errlen)) != CAT_OK) return rc;
        rc = cat_integrator_new_with(S, &w->par, &w->alloc, &w->integ[k], e, sizeof e);
        if (rc) {
            cat_fmt_err(err, errlen, "window %d: %s", k, e);
            w->integ[k] = NULL;
            cat_line_release(w->line, k);
            return rc;
        }
        w->n_held++;
    }
    w->used[k] = ++w->clock;
    *I = w->integ[k];
    return CAT_OK;
}

int cat_window_placement(const cat_window *w) { return w->row; }
long long cat_window_shifts(const cat_window *w) { return w->shifts; }

void cat_window_extent(const cat_window *w, int out[5])
{
    int i;
    for (i = 0; i < 5; i++) out[i] = (w && w->row >= 0) ? row_of(w, w->row)[i] : -1;
}

cat_integrator *cat_window_integrator(const cat_window *w)
{
    return w->row >= 0 ? w->integ[row_of(w, w->row)[4]] : NULL;
}

double cat_window_offset(const cat_window *w)
{
    return w->row >= 0 ? w->line->support_x[row_of(w, w->row)[0]] : 0.0;
}

static long long micrometres(double x) { return (long long)nearbyint(x * 1e6); }

/* One wire's node values of window a (dmap_a per node, vector v) as values at the nodes of
 * window b, written into out at b's DOFs (dmap_b). */
static void transfer_wire(const cat_window *w, const cat_system *A, const int *dmap_a, const int *fallback_a,
                          double off_a, const cat_system *B, const int *dmap_b, double off_b, const double *v,
                          double *out)
{
    const int ma = A->n_wire_nodes, mb = B->n_wire_nodes;
    double *na = w->node_a;
    int i, j = 0;
    /* a node without dmap_a takes fallback_a's value (NULL: 0), as the reference's transfer:
     * a stitch wire's clamps and ends are messenger points */
    for (i = 0; i < ma; i++)
        na[i] = (dmap_a && dmap_a[i] >= 0) ? v[dmap_a[i]]
              : (fallback_a && fallback_a[i] >= 0) ? v[fallback_a[i]] : 0.0;
    for (i = 0; i < mb; i++) {
        const double xb = B->wire_x[i] + off_b;
        const long long kb = micrometres(xb);
        double val;
        int pos;
        if (dmap_b[i] < 0) continue;
        /* pos = searchsorted(ka, kb) (left), clipped to the last node */
        while (j < ma && w->ka[j] < kb) j++;
        pos = j < ma ? j : ma - 1;
        if (w->ka[pos] == kb) val = na[pos];
        else {
            const double x0 = A->wire_x[0] + off_a, x1 = A->wire_x[ma - 1] + off_a;
            if (xb < x0 || xb > x1) val = 0.0;
            else {
                /* numpy.interp: the interval [xp[k], xp[k+1]) holding x; x = xp[-1] gives fp[-1] */
                int k = pos > 0 ? pos - 1 : 0;
                while (k + 1 < ma && A->wire_x[k + 1] + off_a <= xb) k++;
                while (k > 0 && A->wire_x[k] + off_a > xb) k--;
                if (k >= ma - 1) val = na[ma - 1];
                else {
                    const double xa0 = A->wire_x[k] + off_a, xa1 = A->wire_x[k + 1] + off_a;
                    const double slope = (na[k + 1] - na[k]) / (xa1 - xa0);
                    val = slope * (xb - xa0) + na[k];
                }
            }
        }
        out[dmap_b[i]] = val;
    }
}

int cat_window_place(cat_window *w, double x_trail, double t0, int *moved, char *err, size_t errlen)
{
    const cat_line *L = w->line;
    int row, rc, i;
    const int *pa, *pb;
    cat_integrator *Ia, *Ib;
    const cat_system *A, *B;
    double off_a, off_b, t;
    if (moved) *moved = 0;
    if (!(x_trail >= L->support_x[0] && x_trail <= L->support_x[L->n_spans])) {
        cat_fmt_err(err, errlen, "trailing pantograph at x = %.17g m: outside the line [%.17g, %.17g] m", x_trail,
                    L->support_x[0], L->support_x[L->n_spans]);
        return CAT_ERR_ARG;
    }
    row = cat_line_span_of(L, x_trail);
    if (w->row >= 0 && (row == w->row || memcmp(row_of(w, row), row_of(w, w->row), 4 * sizeof(int)) == 0)) {
        w->row = row;                  /* the same window (placement rows equal) */
        return CAT_OK;
    }
    pb = row_of(w, row);
    if ((rc = integrator_of(w, pb[4], &Ib, err, errlen)) != CAT_OK) return rc;
    if (w->row < 0) {
        cat_reset(Ib, t0);
        cat_lookahead_discard(Ib);
        w->row = row;
        if (moved) *moved = 1;
        return CAT_OK;
    }
    pa = row_of(w, w->row);
    Ia = w->integ[pa[4]];
    A = Ia->sys; B = Ib->sys;
    off_a = L->support_x[pa[0]]; off_b = L->support_x[pb[0]];
    cat_get_motion(Ia, w->qa, w->va, w->aa);
    t = Ia->t;
    for (i = 0; i < A->n_wire_nodes; i++) w->ka[i] = micrometres(A->wire_x[i] + off_a);
    memset(w->qb, 0, (size_t)B->n_dof * sizeof(double));
    memset(w->vb, 0, (size_t)B->n_dof * sizeof(double));
    memset(w->ab, 0, (size_t)B->n_dof * sizeof(double));
    {
        const double *src[3] = { w->qa, w->va, w->aa };
        double *dst[3] = { w->qb, w->vb, w->ab };
        int k;
        for (k = 0; k < 3; k++) {
            transfer_wire(w, A, L->messenger_dof[pa[4]], NULL, off_a, B, L->messenger_dof[pb[4]], off_b, src[k],
                          dst[k]);
            transfer_wire(w, A, A->wire_dof, NULL, off_a, B, B->wire_dof, off_b, src[k], dst[k]);
            if (L->stitch_dof)
                transfer_wire(w, A, L->stitch_dof[pa[4]], L->messenger_dof[pa[4]], off_a, B, L->stitch_dof[pb[4]],
                              off_b, src[k], dst[k]);
        }
    }
    if ((rc = cat_set_motion(Ib, w->qb, w->vb, w->ab, t)) != CAT_OK
        || (rc = cat_kernel_copy(Ib, Ia)) != CAT_OK) {      /* the loads' past forces go on */
        cat_fmt_err(err, errlen, "re-basing to spans %d..%d: %s", pb[0], pb[1] - 1, cat_error(Ib));
        return rc;
    }
    w->row = row;
    w->shifts++;
    if (moved) *moved = 1;
    return CAT_OK;
}

int cat_window_set_placement(cat_window *w, int span, char *err, size_t errlen)
{
    cat_integrator *I;
    int rc;
    if (span < 0 || span >= w->line->n_spans) {
        cat_fmt_err(err, errlen, "placement %d: not a span of the line (0 .. %d)", span, w->line->n_spans - 1);
        return CAT_ERR_STATE;
    }
    if ((rc = integrator_of(w, row_of(w, span)[4], &I, err, errlen)) != CAT_OK) return rc;
    w->row = span;
    return CAT_OK;
}

double cat_window_uplift(const cat_window *w, int mast)
{
    const int *pl;
    const cat_integrator *I;
    int i;
    if (w->row < 0) return 0.0;
    pl = row_of(w, w->row);
    I = w->integ[pl[4]];
    i = mast - pl[0] - 1;              /* interior support i of the window is mast e0 + 1 + i */
    if (!I || i < 0 || i >= I->sys->n_supports) return 0.0;
    {
        const int d = I->sys->support_dof_c[i];
        return d >= 0 ? I->q[I->pos[d]] : 0.0;
    }
}

int cat_line_n_windows(const cat_line *L) { return L->n_windows; }

void cat_window_reset(cat_window *w) { w->row = -1; }

const cat_system *cat_window_system(const cat_window *w)
{
    const cat_integrator *I = cat_window_integrator(w);
    return I ? I->sys : NULL;
}

int cat_window_moves(const cat_window *w, double x_trail, int *same_key)
{
    const cat_line *L = w->line;
    int row;
    if (same_key) *same_key = 0;
    if (w->row < 0 || !(x_trail >= L->support_x[0] && x_trail <= L->support_x[L->n_spans])) return 0;
    row = cat_line_span_of(L, x_trail);
    if (row == w->row || memcmp(row_of(w, row), row_of(w, w->row), 4 * sizeof(int)) == 0) return 0;
    if (same_key) *same_key = row_of(w, row)[4] == row_of(w, w->row)[4];
    return 1;
}
