/*
 * config.h -- a small test model for the shared FMI layer (not shipped): it reads a resource
 * file whose length decides the number of outputs (as the catenary's supports do), and has
 * String, Integer, Boolean and tunable variables and a step that can be discarded.
 */
#ifndef RESOURCE_MODEL_CONFIG_H
#define RESOURCE_MODEL_CONFIG_H

#include <stdbool.h>
#include <stddef.h>

#include "fmu_variables.h"

#define LABEL_SIZE 64

/* What determines the continuation: this block is the FMU state. */
typedef struct {
    int scale;
    double gain;
    bool fail_step;
    double u;
    int steps;
    char label[LABEL_SIZE];
} ResourceState;

typedef struct {
    /* loaded once from resources/table.txt; constant, hence not part of the FMU state */
    size_t n_values;
    double *table;
    ResourceState s;
} ResourceData;

#endif
