/*
 * driver_common.h -- what the C test drivers (pantograph_driver.c, catenary_fmu_driver.c)
 * share: check counters and CHECK, and the FMI 2 host callbacks (a logger that counts
 * failure messages, an allocator that counts live blocks so leaks through the host
 * callbacks are caught).  Test code only; each driver includes it once.
 *
 * Define DRIVER_FAILURE_STATUS before including to choose from which status a logged
 * message counts as a failure message (default fmi2Error).
 */
#ifndef DRIVER_COMMON_H
#define DRIVER_COMMON_H

#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

static int failures = 0;
static int error_messages = 0;

#define CHECK(condition)                                                                      \
    do {                                                                                      \
        if (!(condition)) {                                                                   \
            fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #condition);      \
            failures++;                                                                       \
        }                                                                                     \
    } while (0)

static void *library;        /* the FMU binary, dlopen()ed by the driver */

static void *symbol(const char *name)
{
    void *p = dlsym(library, name);
    if (p == NULL) {
        fprintf(stderr, "missing symbol %s\n", name);
        failures++;
    }
    return p;
}

#if FMI_VERSION == 2
#ifndef DRIVER_FAILURE_STATUS
#define DRIVER_FAILURE_STATUS fmi2Error
#endif

static long allocations = 0; /* live blocks allocated through the host callbacks */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[4096];
    va_list args;
    (void)env;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    if (status >= DRIVER_FAILURE_STATUS) error_messages++;
    if (getenv("DRIVER_VERBOSE")) fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, category, text);
}

static void *counting_calloc(size_t n, size_t size)
{
    allocations++;
    return calloc(n, size);
}

static void counting_free(void *p)
{
    if (p != NULL) allocations--;
    free(p);
}

static const fmi2CallbackFunctions callbacks = {logger, counting_calloc, counting_free, NULL, NULL};
#endif

#endif /* DRIVER_COMMON_H */
