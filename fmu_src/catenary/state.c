/*
 * The state buffer: cat_state_save / cat_state_restore.
 *
 * Layout (native byte order; a state is only meaningful for the same build and system):
 *   u32 magic 'CATS', u32 layout version 4, i32 n, i32 n_droppers, i32 bandwidth,
 *   i32 law, i32 algorithm, i32 n_slack, i32 q_static, i32 0,
 *   f64 h, kappa, beta, gamma (identity of the trajectory: restore refuses a mismatch),
 *   f64 t, f64 h of the step that produced q (0 if q is static),
 *   i64 last_iterations, i64 total_iterations, i64 total_substeps,
 *   i32 slack[n_droppers] (first n_slack used, ascending, rest 0),
 *   f64 q[n], u_prev[n], w_prev[n], u_cur[n], w_cur[n]   (natural order; the kernel's own
 *   state representation, see history.c: v and a follow from q and the "prev" history,
 *   the next step uses the "cur" one),
 *   with a moving-load kernel f64 F[kernel_loads][kernel_taps], each load's force history from
 *   the last step back (contact_kernel.c).
 * The factor cache is not saved: its contents never change results.
 *
 * A buffer may come from an importer (a deserialized FMU state), so restore checks all of
 * it, header and payload, before it changes anything: a refused buffer leaves the state
 * exactly as it was, with the reason in cat_error().
 */
#include "internal.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define STATE_MAGIC 0x53544143u   /* "CATS" little-endian */
#define STATE_VERSION 4u
#define STATE_VECS 5

static const char *const vec_name[STATE_VECS] = { "q", "u_prev", "w_prev", "u_cur", "w_cur" };

size_t cat_system_state_size(const cat_system *S)
{
    return 2 * 4 + 8 * 4 + 6 * 8 + 3 * 8 + (size_t)S->n_droppers * 4 + STATE_VECS * (size_t)S->n_dof * 8
           + (size_t)S->kernel_loads * (size_t)S->kernel_taps * 8;
}

size_t cat_state_size(const cat_integrator *I) { return cat_system_state_size(I->sys); }

static unsigned char *put(unsigned char *p, const void *src, size_t n) { memcpy(p, src, n); return p + n; }
static const unsigned char *get(const unsigned char *p, void *dst, size_t n) { memcpy(dst, p, n); return p + n; }

/* The kernel's force history into the buffer, each load's from the last step back. */
static void save_history(const cat_integrator *I, unsigned char *p)
{
    const int L = I->sys->kernel_loads, n = I->sys->kernel_taps;
    int J, m;
    if (!I->khist) return;
    for (J = 0; J < L; J++)
        for (m = 0; m < n; m++) p = put(p, &I->khist[(size_t)J * n + (I->khead + m) % n], 8);
}

int cat_state_save(const cat_integrator *I, void *buf, size_t len)
{
    unsigned char *p = buf;
    const double *vecs[STATE_VECS];
    uint32_t u;
    int32_t hd[8];
    double dd[6];
    int64_t ll[3];
    int i, k;
    if (!buf || len < cat_state_size(I)) return CAT_ERR_ARG;
    u = STATE_MAGIC; p = put(p, &u, 4);
    u = STATE_VERSION; p = put(p, &u, 4);
    hd[0] = I->n_dof; hd[1] = I->n_droppers; hd[2] = I->bandwidth; hd[3] = I->par.law; hd[4] = I->par.algorithm; hd[5] = I->n_slack;
    hd[6] = I->q_static; hd[7] = 0;
    p = put(p, hd, sizeof hd);
    dd[0] = I->par.h; dd[1] = I->par.kappa; dd[2] = I->par.beta; dd[3] = I->par.gamma; dd[4] = I->t;
    dd[5] = I->q_static ? 0.0 : I->q_coef.h;
    p = put(p, dd, sizeof dd);
    ll[0] = I->last_iterations; ll[1] = I->total_iterations; ll[2] = I->total_substeps;
    p = put(p, ll, sizeof ll);
    for (i = 0; i < I->n_droppers; i++) {
        int32_t s = i < I->n_slack ? I->slack[i] : 0;
        p = put(p, &s, 4);
    }
    vecs[0] = I->q; vecs[1] = I->u_prev; vecs[2] = I->w_prev; vecs[3] = I->u_cur; vecs[4] = I->w_cur;
    for (k = 0; k < STATE_VECS; k++)
        for (i = 0; i < I->n_dof; i++) p = put(p, &vecs[k][I->pos[i]], 8);
    save_history(I, p);
    return CAT_OK;
}


int cat_state_restore(cat_integrator *I, const void *buf, size_t len)
{
    const unsigned char *p = buf, *ps;
    double *vecs[STATE_VECS];
    uint32_t magic, ver;
    int32_t hd[8], prev = -1, s;
    double dd[6], v;
    int64_t ll[3];
    int i, k;
    I->err[0] = '\0';
    if (!buf || len != cat_state_size(I))
        return cat_seterr(I, CAT_ERR_STATE, "state buffer has %lu bytes, expected %lu",
                          (unsigned long)len, (unsigned long)cat_state_size(I));
    p = get(p, &magic, 4);
    p = get(p, &ver, 4);
    if (magic != STATE_MAGIC || ver != STATE_VERSION) return cat_seterr(I, CAT_ERR_STATE, "not a catenary state buffer");
    p = get(p, hd, sizeof hd);
    p = get(p, dd, sizeof dd);
    p = get(p, ll, sizeof ll);
    if (hd[0] != I->n_dof || hd[1] != I->n_droppers || hd[2] != I->bandwidth || hd[3] != I->par.law
        || hd[4] != I->par.algorithm || dd[0] != I->par.h || dd[1] != I->par.kappa || dd[2] != I->par.beta
        || dd[3] != I->par.gamma)
        return cat_seterr(I, CAT_ERR_STATE, "state belongs to another system or parameter set");

    /* validate the whole payload before touching the state */
    if (hd[5] < 0 || hd[5] > I->n_droppers)
        return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: %d slack droppers (the system has %d)",
                          (int)hd[5], I->n_droppers);
    if ((hd[6] != 0 && hd[6] != 1) || hd[7] != 0)
        return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: bad flags (%d, %d)", (int)hd[6], (int)hd[7]);
    if (!isfinite(dd[4])) return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: time t = %g is not finite", dd[4]);
    if (hd[6] && dd[5] != 0.0)
        return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: static state with a last step of %g s", dd[5]);
    if (!hd[6] && !(dd[5] > 0.0 && dd[5] <= I->par.h))
        return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: last step %g s is not in (0, h = %g s]",
                          dd[5], I->par.h);
    if (ll[0] < 0 || ll[0] > INT32_MAX || ll[1] < ll[0] || ll[2] < 0)
        return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: iteration counters out of range (last %lld, "
                          "total %lld, sub-steps %lld)", (long long)ll[0], (long long)ll[1], (long long)ll[2]);
    for (ps = p, i = 0; i < I->n_droppers; i++) {
        ps = get(ps, &s, 4);
        if (i < hd[5] ? (s <= prev || s >= I->n_droppers) : s != 0)
            return cat_seterr(I, CAT_ERR_STATE, "corrupt slack set in state buffer: entry %d is %d (%d slack of %d "
                              "droppers, ascending, unused entries 0)", i, (int)s, (int)hd[5], I->n_droppers);
        prev = s;
    }
    for (k = 0; k < STATE_VECS; k++)
        for (i = 0; i < I->n_dof; i++) {
            ps = get(ps, &v, 8);
            if (!isfinite(v))
                return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: %s[%d] = %g is not finite",
                                  vec_name[k], i, v);
        }
    for (i = 0; I->khist && i < I->sys->kernel_loads * I->sys->kernel_taps; i++) {
        ps = get(ps, &v, 8);
        if (!isfinite(v))
            return cat_seterr(I, CAT_ERR_STATE, "corrupt state buffer: force %d of the moving-load kernel's "
                              "history = %g is not finite", i, v);
    }

    I->n_slack = hd[5];
    I->q_static = hd[6];
    if (!I->q_static) I->q_coef = dd[5] == I->par.h ? I->step_coef : cat_newmark_coef(dd[5], I->par.beta, I->par.gamma);
    I->t = dd[4];
    I->last_iterations = (int)ll[0];
    I->total_iterations = ll[1];
    I->total_substeps = ll[2];
    for (i = 0; i < I->n_droppers; i++) {
        p = get(p, &s, 4);
        if (i < I->n_slack) I->slack[i] = s;
    }
    vecs[0] = I->q; vecs[1] = I->u_prev; vecs[2] = I->w_prev; vecs[3] = I->u_cur; vecs[4] = I->w_cur;
    for (k = 0; k < STATE_VECS; k++)
        for (i = 0; i < I->n_dof; i++) p = get(p, &vecs[k][I->pos[i]], 8);
    if (I->khist) {           /* in order from the last step: the ring starts at 0 */
        memcpy(I->khist, p, (size_t)I->sys->kernel_loads * I->sys->kernel_taps * 8);
        I->khead = 0;
    }
    return CAT_OK;
}
