/*
 * config.h -- catenary FMU: sizes and data.
 *
 * The value references (VR_*), groups and constants come from the generated
 * fmu_variables.h, i.e. from the Python variable table fmu_builder/catenary_fmu.py: the
 * pantograph ports are compiled for FMU_CONST_MAX_PANTOGRAPHS, the uplift outputs for the
 * n_supports of the resource the FMU was built with.
 */
#ifndef CATENARY_CONFIG_H
#define CATENARY_CONFIG_H

#include "fmu_variables.h"
#include "kernel.h"
#include "window.h"

/* An FMU built for a line (resources/catenary_windows.txt) has the around-the-pantograph
 * uplift outputs (groups upw, upx) instead of one per support: docs/using-the-fmus.md. */
#ifdef FMU_GROUP_upw_COUNT
#define WINDOWED 1
#define UPLIFT_MASTS 3          /* per pantograph: the mast behind it and the next two ahead */
#if FMU_GROUP_upw_COUNT != FMU_CONST_MAX_PANTOGRAPHS * UPLIFT_MASTS || FMU_GROUP_upx_COUNT != FMU_CONST_MAX_PANTOGRAPHS * UPLIFT_MASTS
#error "the upw and upx groups must have MAX_PANTOGRAPHS * 3 entries"
#endif
#else
#define WINDOWED 0
#endif

#define MAX_PANTOGRAPHS FMU_CONST_MAX_PANTOGRAPHS
#ifdef FMU_GROUP_uplift_COUNT
#define N_UPLIFT FMU_GROUP_uplift_COUNT
#else
#define N_UPLIFT 0
#endif

/* The default experiment's stepSize (fmu_builder/catenary_fmu.py) and the smallest
 * internal_step accepted at exitInitializationMode (the min="1e-7" of the variable table):
 * a default communication step then needs 1e4 internal steps, far below FMU_MAX_SUBSTEPS. */
#define DEFAULT_STEP_SIZE 1e-3
#define MIN_INTERNAL_STEP 1e-7

#if FMU_GROUP_F_COUNT != MAX_PANTOGRAPHS || FMU_GROUP_x_COUNT != MAX_PANTOGRAPHS || \
    FMU_GROUP_z_COUNT != MAX_PANTOGRAPHS || FMU_GROUP_v_COUNT != MAX_PANTOGRAPHS
#error "the F, x, z and v groups of the variable table must have MAX_PANTOGRAPHS entries"
#endif

/* Parameters and inputs: flat, copied into the FMU state as they are. */
typedef struct {
    int n_pantographs;
    int dropper_law;            /* enum cat_law */
    int algorithm;              /* enum cat_algorithm */
    int max_iterations;
    int contact_solve;          /* 0: F_contact_J given; 1: solved with the pantographs' laws */
    double kappa;
    double internal_step;       /* [s] */
    double beta, gamma;
    double tolerance;           /* [m] */
    double F[MAX_PANTOGRAPHS];  /* [N] contact forces on the wire, upward */
    double x[MAX_PANTOGRAPHS];  /* [m] positions */
    /* contact_solve = 1: pantograph J's law of the coming step, F = max(0, F0 + dz z + dv v),
     * the start time of the step it is for, and the pantograph's speed */
    double F0[MAX_PANTOGRAPHS], Fdz[MAX_PANTOGRAPHS], Fdv[MAX_PANTOGRAPHS], law_t[MAX_PANTOGRAPHS];
    double speed[MAX_PANTOGRAPHS];
    double Fs0[MAX_PANTOGRAPHS], Fsdz[MAX_PANTOGRAPHS];   /* pantograph J's static law (initial equilibrium) */
} CatenaryValues;

/* contact_solve = 1: what the law of the coming step is made from (kept in the FMU state) */
typedef struct {
    double F[MAX_PANTOGRAPHS];        /* contact forces of the last step (the initial ones after initialization) */
    double F_before[MAX_PANTOGRAPHS]; /* of the step before it */
    double x[MAX_PANTOGRAPHS];        /* load positions of the last step (or the initial ones) */
    int steps;                        /* 0: none yet, 1: initialized, 2: a step taken */
    int fallback_logged;              /* a step without a pantograph's law was reported */
} ContactSolveState;

typedef struct {
    CatenaryValues v;
    cat_system *sys;            /* the resource, loaded at instantiation */
    cat_integrator *integ;      /* made from v at initialization (or for an init-mode output) */
    cat_params made_with;       /* the parameters integ was made with */
    int static_valid;           /* integ holds the static solution for static_for */
    CatenaryValues static_for;
    double *uplift;             /* n_supports scratch */
    /* Loads of the last successful initialization / step (positions on the wire): the
     * outputs at the last successful time, returned after a discarded step or when an input
     * position has left the wire since. */
    int have_good;
    double good_F[MAX_PANTOGRAPHS];
    double good_x[MAX_PANTOGRAPHS];
    cat_allocator alloc;        /* the host's allocator, for the kernel */
    /* a line (WINDOWED): the window resource and the moving window over it; sys and integ
     * are then the current window's (owned by line / win) */
    cat_line *line;
    cat_window *win;
    void *line_file;            /* the window resource, open while the line lives: its window
                                 * systems are parsed from it when an integrator needs them */
    unsigned char *rebase_save; /* the state before a re-basing that reuses the same integrator */
    double local_x[MAX_PANTOGRAPHS];   /* positions in the current window's abscissa */
    ContactSolveState cs;
    /* the wire's law of the coming step, as last computed (read as 6 outputs a step: made
     * once); law_cached = 0 after anything that may change it (a step, a set, a restore) */
    int law_cached, law_have;
    double law_zf[MAX_PANTOGRAPHS], law_vf[MAX_PANTOGRAPHS], law_cz[MAX_PANTOGRAPHS], law_cv[MAX_PANTOGRAPHS];
} CatenaryData;

#endif /* CATENARY_CONFIG_H */
