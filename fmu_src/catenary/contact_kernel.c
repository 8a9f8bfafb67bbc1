/*
 * The moving-load local deflection under each load (docs/physics.md section 8): the C twin
 * of catenary_model.monolithic._LocalDeflection.  With a `contact_kernel` in the resource
 * (catenary_model.moving_contact: the compliance linear elements miss under a moving contact,
 * as a causal FIR at the step h), the wire displacement the contact spring of load J sees is
 *     z_J,n = N_J^T q_n + sum_k g_Jk F_J,n-k,
 * so each load keeps the forces of its last kernel_taps steps; on an element next to an anchored
 * node the kernel's part falls linearly to 0 at the anchor, which holds the wire
 * (CatenarySystem.kernel_weight, cat_kernel_weight).  They are part of the state
 * (state.c), roll back with a failed cat_step, and are filled with the static force by
 * cat_static (the same force for ever before).
 *
 * The history is a ring per load: hist(m), the force m steps before the last one, is at
 * khist[J n + (khead + m) mod n].
 */
#include "internal.h"

#include <math.h>
#include <string.h>

int cat_kernel_setup(cat_integrator *I, char *err, size_t errlen)
{
    const cat_system *S = I->sys;
    const size_t n = (size_t)S->kernel_loads * (size_t)S->kernel_taps;
    if (!S->kernel_taps) return CAT_OK;
    if (I->par.n_loads != S->kernel_loads) {
        cat_fmt_err(err, errlen, "the resource's moving-load kernel is for %d loads, n_loads = %d",
                    S->kernel_loads, I->par.n_loads);
        return CAT_ERR_ARG;
    }
    if (!(fabs(I->par.h - S->kernel_h) <= 1e-12 * S->kernel_h)) {
        cat_fmt_err(err, errlen, "the resource's moving-load kernel is sampled at h = %.17g s, the integrator "
                    "steps with h = %.17g s (rebuild the resource for this step)", S->kernel_h, I->par.h);
        return CAT_ERR_ARG;
    }
    I->khist = cat_mem_calloc(&I->alloc, n, sizeof *I->khist);
    I->saved.khist = cat_mem_calloc(&I->alloc, n, sizeof *I->khist);
    if (!I->khist || !I->saved.khist) {
        cat_fmt_err(err, errlen, "out of memory (moving-load kernel history, %lu values)", (unsigned long)n);
        return CAT_ERR_NOMEM;
    }
    return CAT_OK;
}

void cat_kernel_free(cat_integrator *I)
{
    cat_mem_free(&I->alloc, I->khist);
    cat_mem_free(&I->alloc, I->saved.khist);
    I->khist = I->saved.khist = NULL;
}

static double hist(const cat_integrator *I, int J, int m)
{
    const int n = I->sys->kernel_taps;
    int i = I->khead + m;
    if (i >= n) i -= n;
    return I->khist[(size_t)J * n + i];
}

void cat_kernel_reset(cat_integrator *I)
{
    if (I->khist) memset(I->khist, 0, (size_t)I->sys->kernel_loads * I->sys->kernel_taps * sizeof *I->khist);
    I->khead = 0;
}

void cat_kernel_fill(cat_integrator *I, const double *F)
{
    const int n = I->sys->kernel_taps;
    int J, m;
    if (!I->khist) return;
    for (J = 0; J < I->sys->kernel_loads; J++)
        for (m = 0; m < n; m++) I->khist[(size_t)J * n + m] = F[J];
    I->khead = 0;
}

void cat_kernel_push(cat_integrator *I, const double *F)
{
    const int n = I->sys->kernel_taps;
    int J;
    if (!I->khist) return;
    I->khead = I->khead == 0 ? n - 1 : I->khead - 1;
    for (J = 0; J < I->sys->kernel_loads; J++) I->khist[(size_t)J * n + I->khead] = F[J];
}

/* sum_{k >= 1} g_Jk hist(k - shift): shift 1 for the coming step, 0 after the last one */
static double history_part(const cat_integrator *I, int J, int shift)
{
    const int n = I->sys->kernel_taps;
    const double *g = I->sys->kernel_g + (size_t)J * n;
    double s = 0.0;
    int k;
    for (k = 1; k < n; k++) s += g[k] * hist(I, J, k - shift);
    return s;
}

double cat_kernel_weight(const cat_system *S, int e, double t)
{
    if (S->wire_dof[e] < 0) return t;
    if (S->wire_dof[e + 1] < 0) return 1.0 - t;
    return 1.0;
}

double cat_kernel_first(const cat_integrator *I, int J, double w)
{
    return I->khist ? w * I->sys->kernel_g[(size_t)J * I->sys->kernel_taps] : 0.0;
}

double cat_kernel_coming(const cat_integrator *I, int J, double w)
{
    return I->khist ? w * history_part(I, J, 1) : 0.0;
}

double cat_kernel_after(const cat_integrator *I, int J, double w, double F)
{
    return I->khist ? cat_kernel_first(I, J, w) * F + w * history_part(I, J, 0) : 0.0;
}

int cat_kernel_copy(cat_integrator *to, const cat_integrator *from)
{
    const cat_system *A = from->sys, *B = to->sys;
    if (!to->khist && !from->khist) return CAT_OK;
    if (!to->khist || !from->khist || A->kernel_loads != B->kernel_loads || A->kernel_taps != B->kernel_taps)
        return cat_seterr(to, CAT_ERR_STATE, "re-basing: the two windows' moving-load kernels differ (%d x %d "
                          "and %d x %d taps)", A->kernel_loads, A->kernel_taps, B->kernel_loads, B->kernel_taps);
    memcpy(to->khist, from->khist, (size_t)A->kernel_loads * A->kernel_taps * sizeof *to->khist);
    to->khead = from->khead;
    return CAT_OK;
}

void cat_kernel_keep(cat_integrator *I, int save)
{
    const size_t n = (size_t)I->sys->kernel_loads * I->sys->kernel_taps * sizeof *I->khist;
    if (!I->khist) return;
    if (save) { memcpy(I->saved.khist, I->khist, n); I->saved.khead = I->khead; }
    else { memcpy(I->khist, I->saved.khist, n); I->khead = I->saved.khead; }
}

int cat_load_displacement(cat_integrator *I, int J, double x, double F, double *z, double *v)
{
    int rc;
    if (J < 0 || J >= I->par.n_loads)
        return cat_seterr(I, CAT_ERR_ARG, "load %d does not exist (n_loads = %d)", J, I->par.n_loads);
    if ((rc = cat_wire_displacement(I, x, F, z, v)) != CAT_OK) return rc;
    if (z && I->khist) {
        int e;
        double t;
        cat_locate(I->sys, x, &e, &t);      /* x is on the wire: checked by cat_wire_displacement */
        *z += cat_kernel_after(I, J, cat_kernel_weight(I->sys, e, t), F);
    }
    if (z && I->sys->wire_height) {        /* the built height change under the load */
        int e;
        double t;
        cat_locate(I->sys, x, &e, &t);
        *z += cat_wire_height(I->sys, e, t);
    }
    return CAT_OK;
}
