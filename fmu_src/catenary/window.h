/*
 * The moving window of a line inside the catenary FMU (window.c): the C twin of
 * catenary_model.window.MovingWindow's placement and transfer (docs/physics.md section 12,
 * docs/architecture.md "Moving window" and "Window resource format").
 *
 * A cat_line is the loaded catenary_windows.txt (its table, and each window system while an
 * integrator holds it or the cache keeps it: parsed again from the resource when needed); a cat_window holds the
 * integrators of at most CAT_WINDOW_INTEGRATORS window keys (made on demand with their
 * factorisations, the least recently used freed) and the current placement.  Positions given to and returned by these functions are line
 * abscissae; the kernel's are window-local (line abscissa minus the offset of mast e0).
 * No global state; all memory through the allocator of the cat_line / cat_window.
 */
#ifndef CATENARY_WINDOW_H
#define CATENARY_WINDOW_H

#include "kernel.h"

/* Window integrators held at once.  The keys of a line of identical sections recur once per
 * section, in order (a cycle as long as the spans of a section), so any cache shorter than
 * that cycle makes one integrator per re-basing whatever its size; each is ~4-6 MB (for
 * the 10- and 20-span sections; 36 ms to make, measured in benchmarks/README.md "Memory").
 * 3: the current one, the one a re-basing left (a failed step and an importer's state of
 * the step before go back to it without making it again) and one spare; >= 2 is needed. */
#ifndef CAT_WINDOW_INTEGRATORS
#define CAT_WINDOW_INTEGRATORS 3
#endif
#if CAT_WINDOW_INTEGRATORS < 2
#error "CAT_WINDOW_INTEGRATORS must be >= 2 (the current window and the one a failed step returns to)"
#endif

/* Bytes of parsed window systems a line keeps beyond those its integrators use (a cache,
 * the least recently released freed first; loader.c).  A system parsed again costs
 * 6-13 ms (strtod of ~0.7 MB of text); kept, ~0.45 MiB.  The keys of a line of identical
 * sections recur once per section, in order, and a least-recently-used cache spares every
 * parse of that cycle when it holds the cycle less the CAT_WINDOW_INTEGRATORS systems the
 * integrators hold, and none when it is shorter (measured, /tmp driver over the cached
 * resources: the 30 km line of 10-span sections needs 3.7 MiB, 34 parses for its 491
 * re-basings instead of 492; the 600 km line of 20-span sections 8.9 MiB, 64 parses for
 * 9 991 instead of 9 992, none spared at 8 MiB).  10 MiB holds both; a bound, not every
 * system: a line's memory stays flat in its length (benchmarks/README.md "Memory"). */
#ifndef CAT_LINE_CACHE_BYTES
#define CAT_LINE_CACHE_BYTES ((size_t)10 << 20)
#endif

typedef struct cat_line cat_line;
typedef struct cat_window cat_window;

/* The window resource from text in memory (need not be NUL-terminated). */
int cat_line_parse_with(const char *text, size_t len, const cat_allocator *alloc, cat_line **out,
                        char *err, size_t errlen);
/* The same read in pieces from a source: read(ctx, buf, n) gives up to n next bytes (0 at
 * the end) of a text of `total` bytes.  The whole text is never held (a line's resource
 * is tens of MB): only the table and one window's text at a time.  Every window system
 * is parsed (and checked) once at the load.  With a seek (ctx, offset: 0 on success) the
 * systems are then let go and parsed again from the source when a window integrator needs
 * them (cat_line_acquire), so the source must stay readable as long as the line lives;
 * without one they are all held. */
typedef size_t (*cat_read_fn)(void *ctx, char *buf, size_t n);
typedef int (*cat_seek_fn)(void *ctx, size_t offset);
typedef struct {
    cat_read_fn read;
    cat_seek_fn seek;            /* NULL: hold every system */
    void *ctx;
} cat_source;
int cat_line_read_with(size_t total, const cat_source *src, const cat_allocator *alloc, cat_line **out,
                       char *err, size_t errlen);
/* Window system k, parsed from the source if it is neither held nor cached; held until as
 * many cat_line_release(k), then cached (CAT_LINE_CACHE_BYTES) or freed.  A text parsed
 * again that no longer matches what the load saw is an error. */
int cat_line_acquire(cat_line *line, int k, const cat_system **out, char *err, size_t errlen);
void cat_line_release(cat_line *line, int k);
/* How many window systems are parsed now, held or cached (memory tests). */
int cat_line_systems_held(const cat_line *line);
/* The cache's bound in bytes (CAT_LINE_CACHE_BYTES at the load; 0: none), the least
 * recently released systems freed down to it; and the bytes it holds now (tests). */
void cat_line_set_cache(cat_line *line, size_t bytes);
size_t cat_line_cached_bytes(const cat_line *line);
void cat_line_free(cat_line *line);
int cat_line_n_spans(const cat_line *line);
double cat_line_length(const cat_line *line);
/* Mast i of the line (0 .. n_spans). */
double cat_line_support(const cat_line *line, int i);
/* The span holding x (as LineDesign.span_of: the last mast <= x, clamped to the line). */
int cat_line_span_of(const cat_line *line, double x);
/* Largest cat_system_state_size over the window systems. */
size_t cat_line_state_size(const cat_line *line);
/* Largest interior-support count and DOF count over the window systems. */
int cat_line_max_supports(const cat_line *line);
int cat_line_max_dofs(const cat_line *line);

/* A window over line with integrators of parameters p; no placement yet. */
int cat_window_new(cat_line *line, const cat_params *p, const cat_allocator *alloc, cat_window **out,
                   char *err, size_t errlen);
void cat_window_free(cat_window *w);
/* Place the window for the trailing pantograph at x_trail (line abscissa, in [0, length]).
 * Without a placement yet: the window's integrator is reset to t0 (at rest).  With one
 * that differs: q, v, a move to the new window node by node (MovingWindow.transfer), t
 * is kept.  *moved = 1 if the placement changed.  On failure (bad x, no memory, an
 * integrator that cannot be made) the window is unchanged and err says why. */
int cat_window_place(cat_window *w, double x_trail, double t0, int *moved, char *err, size_t errlen);
/* Set the placement row of span s without moving any state (restoring an FMU state);
 * the integrator of its key is made if it is not held (then at rest: the caller sets its
 * state, cat_state_restore; the integrator of the placement before is kept). */
int cat_window_set_placement(cat_window *w, int span, char *err, size_t errlen);
/* The placement row (span of the trailing pantograph it was made for), -1 if none. */
int cat_window_placement(const cat_window *w);
/* e0, e1, f0, f1, window key of the current placement (NULL-safe: -1 if none). */
void cat_window_extent(const cat_window *w, int out[5]);
cat_integrator *cat_window_integrator(const cat_window *w);
double cat_window_offset(const cat_window *w);
/* Uplift of the contact wire at mast i of the line (0 .. n_spans): the window's support
 * uplift there if the mast is an interior support of the window, else 0 (at rest). */
double cat_window_uplift(const cat_window *w, int mast);
/* Forget the placement (the next cat_window_place starts at rest). */
void cat_window_reset(cat_window *w);
/* The current window's system (NULL without a placement). */
const cat_system *cat_window_system(const cat_window *w);
/* Whether cat_window_place(x_trail) would re-base (1) and, if so, into the integrator it
 * is in now (*same_key = 1: a line of identical sections gives the same window elsewhere). */
int cat_window_moves(const cat_window *w, double x_trail, int *same_key);
int cat_line_n_windows(const cat_line *line);
/* Re-basings since creation (diagnostics). */
long long cat_window_shifts(const cat_window *w);

#endif
