/*
 * config.h -- pantograph model: sizes and data.
 *
 * The value references (VR_*), the parameter groups and the constants come from the
 * generated fmu_variables.h, i.e. from the Python variable table in
 * fmu_builder/pantograph_fmu.py: the compiled maximum number of masses is the length of the
 * m_i group there.
 */
#ifndef PANTOGRAPH_CONFIG_H
#define PANTOGRAPH_CONFIG_H

#include "fmu_variables.h"

#define MAX_MASSES FMU_GROUP_m_COUNT

/* The default experiment's stepSize (fmu_builder/pantograph_fmu.py) and the smallest
 * internal_step accepted at exitInitializationMode: a default communication step then
 * needs at most FMU_MAX_SUBSTEPS internal steps. */
#define DEFAULT_STEP_SIZE 1e-3
#define MIN_INTERNAL_STEP 1e-9 /* = DEFAULT_STEP_SIZE / FMU_MAX_SUBSTEPS */

#if FMU_GROUP_k_COUNT != MAX_MASSES || FMU_GROUP_c_COUNT != MAX_MASSES || FMU_GROUP_z_COUNT != MAX_MASSES
#error "the m_i, k_i, c_i and z outputs groups of the variable table must have the same length"
#endif

/* Everything that determines the continuation of one instance; it is flat (no pointers)
 * so that the FMU state is a plain copy of it. */
typedef struct {
    /* parameters (fixed: settable until exitInitializationMode) */
    int n_masses;
    int contact_solve;          /* 0: the wire held at z_wire, v_wire over a step; 1: the catenary's
                                 * law of the step (docs/coupling.md, "Implicit contact in a plain importer") */
    int fallback_logged;        /* contact_solve = 1: a step without the catenary's law was reported */
    int last_by_law;            /* contact_solve = 1: the last step was solved with the catenary's law */
    double m[MAX_MASSES];       /* [kg]    m[0] = head */
    double k[MAX_MASSES];       /* [N/m]   k[i] joins mass i and i+1, k[n-1] the base */
    double c[MAX_MASSES];       /* [N s/m] same layout */
    double static_force;        /* [N] */
    double aero_coefficient;    /* [N s^2/m^2] */
    double contact_stiffness;   /* [N/m] */
    double contact_damping;     /* [N s/m] */
    double internal_step;       /* [s] */
    double beta, gamma;         /* Newmark */
    double x0;                  /* [m] */
    double gravity;             /* [m/s^2] of the weight in F_base */

    /* inputs, held constant over a communication step */
    double z_wire, v_wire, z_base, v_base, speed;

    /* state at the current communication point */
    double z[MAX_MASSES], v[MAX_MASSES], a[MAX_MASSES];
    double F;                   /* contact force at the end of the last step [N] */
    double x;                   /* position along the line [m] */

    /* matrices of the validated parameters (built at exitInitializationMode) */
    double M[MAX_MASSES][MAX_MASSES];
    double C[MAX_MASSES][MAX_MASSES];
    double K[MAX_MASSES][MAX_MASSES];

    /* contact_solve = 1: the catenary's law of the coming step, z_wire = z_wire_free +
     * wire_compliance F at its end (v alike), for the step that starts at wire_law_time; and
     * the force the catenary solved in its last step (F_wire), taken when it stepped first */
    double z_wire_free, v_wire_free, wire_compliance, wire_velocity_compliance, wire_law_time, F_wire;
    /* the state before the last step and its load, to take that step again with the force the
     * catenary solved for it when the two differ (a slack set the law did not foresee) */
    double z_before[MAX_MASSES], v_before[MAX_MASSES], a_before[MAX_MASSES], f_before[MAX_MASSES];
} PantographData;

#endif /* PANTOGRAPH_CONFIG_H */
