/* Private definitions shared by loader.c, banded.c and kernel.c (not part of the API). */
#ifndef CATENARY_INTERNAL_H
#define CATENARY_INTERNAL_H

#include "kernel.h"

/* The loaded resource, immutable after cat_load.  Matrices in diagonal-major lower band
 * storage as in the file: A[d*n + j] = A(j+d, j) for j < n-d, zero for j >= n-d. */
struct cat_system {
    int n, b;
    double *M, *C, *K;
    double ea_c;                 /* EA / L_e, 0 disables the rank-1 term */
    double *g;                   /* n */
    int n_drop;
    int *drop_m, *drop_c;        /* dofs */
    double *drop_k, *drop_R0, *drop_x;
    int n_wire;
    double *wire_x;              /* strictly ascending */
    int *wire_dof;               /* -1: fixed */
    double contact_T;            /* contact_tension: local deflection F a b/(T l); 0 = off */
    int n_sup;
    double *sup_x;
    int *sup_dc, *sup_dm;        /* -1: fixed */
    cat_params defaults;         /* n_loads = 1 */
    double checksum;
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

#endif
