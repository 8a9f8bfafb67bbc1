/*
 * catenary_kernel_driver: run a prescribed load history through the C catenary kernel.
 *
 *   catenary_kernel_driver system.txt loads.txt out.txt [options]
 *
 * loads.txt: one line per time point, "t F_1 x_1 ... F_P x_P" (P = number of loads, from
 * the first line; '#' comments and blank lines skipped).  The first line initialises:
 * reset to t_0, then (unless --no-static) the static solve under its loads.  Each later
 * line k is one cat_step(t_k - t_{k-1}, F_k, x_k) (loads held over the step).
 *
 * out.txt: one row per loads line, "%.17g" separated by spaces:
 *   t  z_1..z_P  v_1..v_P  uplift_1..uplift_S  iterations  n_slack
 * (z, v: contact-wire displacement (with the local deflection under F_J) and velocity at
 * x_J after the step; uplift: contact DOF at
 * each interior support; iterations: solves of the step, max over its sub-steps).
 *
 * Options (defaults from the system file's `defaults` line):
 *   --kappa K  --law continuous|paper  --algorithm MK|MI  --h H  --beta B  --gamma G
 *   --tol T  --max-iter N  --no-static
 *   --factorising     force the factorising path for every step (testing)
 *   --repeat R        run the history R times (timing; output from the first run)
 *   --check-restore   after the run, restore the state saved at the middle line, re-run the
 *                     second half and require bit-identical rows (exit 4 otherwise)
 *   --check-rollback  before each step, try it on a second integrator with max_iter = 1
 *                     (fails whenever a step needs > 1 solve) and require that a failed step
 *                     leaves that integrator's state buffer bit-identical (exit 5 otherwise)
 * Timing (compute only, excluding I/O) and counters are printed on stderr.
 *
 *   catenary_kernel_driver --check-load file...
 * loads each file (and builds an integrator with its defaults) and prints one line per
 * file, "ok" or "error <code>: <message>": the loader fuzz test runs many files in one
 * process.
 *   catenary_kernel_driver --check-line-load file...
 * loads each file as a window resource (catenary_windows.txt) twice, read in pieces from
 * the file as the FMU does (each window system parsed again from the file when acquired)
 * and parsed from memory (all held), and prints one line per file: "ok" with the line's
 * spans, windows and a sum over its systems' sizes (the same both ways), then "held F M":
 * the systems still held after each was acquired and released (from the file without a
 * cache none, from memory all), then "cached C H": from the file again with the cache of
 * CAT_LINE_CACHE_BYTES (C systems kept) and then with a cache of half the bytes those hold
 * (H kept; every pass describes the same line, else "differ: ..."), or
 * "error <code>: <message>" (both ways the same message, else "differ: ...").
 *   catenary_kernel_driver --check-line-changed good changed...
 * loads good as a window resource from a source that can seek, then makes the source hold
 * each changed text instead (a resource truncated or corrupted under a running FMU) and
 * acquires every window twice: without a cache (each system parsed again from the changed
 * text) and after the cache was filled from the good text (each served from it); one line
 * per file: "nocache c0 c1 ... cached c0 c1 ..." (the error code of each acquisition, 0 =
 * ok) and "| " the first error message.
 * Exit codes: 0 ok, 1 usage, 2 load/parse error, 3 step failed, 4/5 self-check failed.
 */
#define _POSIX_C_SOURCE 199309L
#include "../catenary/kernel.h"
#include "../catenary/window.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static size_t read_file(void *f, char *buf, size_t n) { return fread(buf, 1, n, (FILE *)f); }
static int seek_file(void *f, size_t offset) { return fseek((FILE *)f, (long)offset, SEEK_SET) != 0; }

/* "ok spans windows sum" of a loaded line: the sum of its systems' DOF, wire-node and
 * support counts and state sizes, enough to tell two loads of the same text apart. */
static void describe_line(cat_line *L, char *out, size_t n)
{
    double sum = 0.0;
    char err[300];
    int k;
    for (k = 0; k < cat_line_n_windows(L); k++) {
        const cat_system *s;
        if (cat_line_acquire(L, k, &s, err, sizeof err)) { snprintf(out, n, "acquire %d: %s", k, err); return; }
        sum += cat_system_n_dof(s) + 7.0 * cat_system_n_supports(s) + 1e-3 * (double)cat_system_state_size(s);
        cat_line_release(L, k);
    }
    snprintf(out, n, "ok %d %d %.17g %.17g", cat_line_n_spans(L), cat_line_n_windows(L), sum, cat_line_length(L));
}

static void check_line_load(const char *path)
{
    char err_f[512] = "", err_m[512] = "", a[400] = "", b[400] = "", c[900] = "", h[400] = "";
    cat_line *L = NULL;
    size_t size = 0, n;
    char *text = NULL, chunk[4096];
    int rc_f, rc_m, held_f = -1, held_m = -1, cached = -1, cached_half = -1;
    cat_source src;
    FILE *f = fopen(path, "rb");
    if (!f) { printf("error: cannot open %s\n", path); return; }
    while ((n = fread(chunk, 1, sizeof chunk, f)) > 0) {
        char *t = realloc(text, size + n + 1);
        if (!t) { printf("error: out of memory\n"); free(text); fclose(f); return; }
        text = t;
        memcpy(text + size, chunk, n);
        size += n;
    }
    rewind(f);
    src.read = read_file; src.seek = seek_file; src.ctx = f;
    rc_f = cat_line_read_with(size, &src, NULL, &L, err_f, sizeof err_f);
    if (!rc_f) {
        static const char *const pass[3] = { "parsed again into the cache", "from the cache", "half the cache" };
        int k;
        cat_line_set_cache(L, 0);
        describe_line(L, a, sizeof a);
        held_f = cat_line_systems_held(L);
        cat_line_set_cache(L, CAT_LINE_CACHE_BYTES);
        for (k = 0; k < 3; k++) {
            if (k == 2) {                /* each release then frees the least recently released */
                cached = cat_line_systems_held(L);
                cat_line_set_cache(L, cat_line_cached_bytes(L) / 2);
            }
            describe_line(L, h, sizeof h);
            if (strcmp(a, h) && !c[0]) snprintf(c, sizeof c, "%s: %s", pass[k], h);
        }
        cached_half = cat_line_systems_held(L);
    }
    cat_line_free(L);
    fclose(f);
    L = NULL;
    rc_m = cat_line_parse_with(text ? text : "", size, NULL, &L, err_m, sizeof err_m);
    if (!rc_m) { describe_line(L, b, sizeof b); held_m = cat_line_systems_held(L); }
    cat_line_free(L);
    free(text);
    if (rc_f != rc_m || strcmp(a, b) || strcmp(err_f, err_m) || c[0])
        printf("differ: file %d %s%s, memory %d %s%s%s%s\n", rc_f, a, err_f, rc_m, b, err_m, c[0] ? ", cache " : "", c);
    else if (rc_f) printf("error %d: %s\n", rc_f, err_f);
    else printf("%s held %d %d cached %d %d\n", a, held_f, held_m, cached, cached_half);
}

/* A text in memory as a source that can seek; the text may be swapped under a loaded line. */
typedef struct { const char *text; size_t len, at; } mem_src;
static size_t read_mem(void *ctx, char *buf, size_t n)
{
    mem_src *m = ctx;
    if (m->at > m->len) m->at = m->len;
    if (n > m->len - m->at) n = m->len - m->at;
    memcpy(buf, m->text + m->at, n);
    m->at += n;
    return n;
}
static int seek_mem(void *ctx, size_t offset) { ((mem_src *)ctx)->at = offset; return 0; }

static char *slurp(const char *path, size_t *size)
{
    char *text = NULL, chunk[4096];
    size_t n;
    FILE *f = fopen(path, "rb");
    *size = 0;
    if (!f) return NULL;
    while ((n = fread(chunk, 1, sizeof chunk, f)) > 0) {
        char *t = realloc(text, *size + n + 1);
        if (!t) { free(text); fclose(f); return NULL; }
        text = t;
        memcpy(text + *size, chunk, n);
        *size += n;
    }
    fclose(f);
    if (!text) text = calloc(1, 1);
    return text;
}

static void check_line_changed(const char *good, const char *changed)
{
    size_t n_good, n_bad;
    char *g = slurp(good, &n_good), *b = slurp(changed, &n_bad), err[512], first[512] = "";
    mem_src m;
    cat_source src;
    cat_line *L = NULL;
    int rc, pass, k;
    if (!g || !b) { printf("error: cannot read %s or %s\n", good, changed); free(g); free(b); return; }
    m.text = g; m.len = n_good; m.at = 0;
    src.read = read_mem; src.seek = seek_mem; src.ctx = &m;
    if ((rc = cat_line_read_with(n_good, &src, NULL, &L, err, sizeof err)) != 0) {
        printf("error %d: %s\n", rc, err);
        free(g); free(b);
        return;
    }
    for (pass = 0; pass < 2; pass++) {
        if (pass == 0) cat_line_set_cache(L, 0);
        else {                           /* the cache filled from the good text */
            const cat_system *s;
            m.text = g; m.len = n_good;
            cat_line_set_cache(L, CAT_LINE_CACHE_BYTES);
            for (k = 0; k < cat_line_n_windows(L); k++)
                if (!cat_line_acquire(L, k, &s, err, sizeof err)) cat_line_release(L, k);
        }
        m.text = b; m.len = n_bad;
        printf(pass ? " cached" : "nocache");
        for (k = 0; k < cat_line_n_windows(L); k++) {
            const cat_system *s;
            rc = cat_line_acquire(L, k, &s, err, sizeof err);
            printf(" %d", rc);
            if (rc && !first[0]) snprintf(first, sizeof first, "%s", err);
            if (!rc) {
                if (cat_system_n_dof(s) < 1) printf("?");
                cat_line_release(L, k);
            }
        }
    }
    printf(" | %s\n", first);
    cat_line_free(L);
    free(g);
    free(b);
}

static int usage(void)
{
    fprintf(stderr, "usage: catenary_kernel_driver system.txt loads.txt out.txt [--kappa K] [--law continuous|paper]\n"
                    "       [--algorithm MK|MI] [--h H] [--beta B] [--gamma G] [--tol T] [--max-iter N]\n"
                    "       [--no-static] [--repeat R] [--check-restore] [--check-rollback]\n");
    return 1;
}

typedef struct {
    int rows, cols;      /* cols = 1 + 2P */
    double *v;
} table;

/* Append v to a growing array. */
static int push(double **arr, size_t *n, size_t *cap, double v)
{
    if (*n == *cap) {
        size_t nc = *cap ? 2 * *cap : 1024;
        double *na = realloc(*arr, nc * sizeof *na);
        if (!na) return 1;
        *arr = na; *cap = nc;
    }
    (*arr)[(*n)++] = v;
    return 0;
}

static int read_loads(const char *path, table *T, char *err, size_t errlen)
{
    FILE *f = fopen(path, "r");
    char *line = NULL, *p, *e;
    size_t cap = 0, len, nv = 0, vcap = 0, lineno = 0, ncol;
    int c = 0;
    T->rows = 0; T->cols = -1; T->v = NULL;
    if (!f) { snprintf(err, errlen, "cannot open %s", path); return 1; }
    while (c != EOF) {
        len = 0;
        while ((c = fgetc(f)) != EOF && c != '\n') {
            if (len + 2 > cap) {
                char *nl = realloc(line, cap = cap ? 2 * cap : 4096);
                if (!nl) goto nomem;
                line = nl;
            }
            line[len++] = (char)c;
        }
        lineno++;
        if (!line) { line = malloc(cap = 4096); if (!line) goto nomem; }
        line[len] = '\0';
        if ((p = strchr(line, '#')) != NULL) *p = '\0';
        ncol = 0;
        for (p = line;; p = e) {
            double x = strtod(p, &e);
            if (e == p) break;
            if (push(&T->v, &nv, &vcap, x)) goto nomem;
            ncol++;
        }
        while (*p == ' ' || *p == '\t' || *p == '\r') p++;
        if (*p) { snprintf(err, errlen, "%s:%lu: not a number: %.20s", path, (unsigned long)lineno, p); goto bad; }
        if (ncol == 0) continue;
        if (T->cols < 0) {
            if (ncol % 2 != 1) {
                snprintf(err, errlen, "%s:%lu: expected t followed by (F, x) pairs", path, (unsigned long)lineno);
                goto bad;
            }
            T->cols = (int)ncol;
        } else if ((int)ncol != T->cols) {
            snprintf(err, errlen, "%s:%lu: %d columns, first line had %d", path, (unsigned long)lineno, (int)ncol, T->cols);
            goto bad;
        }
        T->rows++;
    }
    free(line);
    fclose(f);
    if (T->rows == 0) { snprintf(err, errlen, "%s: no data", path); return 1; }
    return 0;
nomem:
    snprintf(err, errlen, "out of memory reading %s", path);
bad:
    free(line);
    fclose(f);
    return 1;
}

typedef struct {
    cat_integrator *I;
    int P, S;
    int ncol_out;
} runner;

static int output_row(runner *R, const double *row, double *out)
{
    int J, k = 0;
    double z, v;
    out[k++] = row[0];
    for (J = 0; J < R->P; J++) {
        if (cat_wire_displacement(R->I, row[2 + 2 * J], row[1 + 2 * J], &z, &v)) return 1;
        out[k + J] = z;
        out[k + R->P + J] = v;
    }
    k += 2 * R->P;
    cat_support_uplifts(R->I, out + k);
    k += R->S;
    out[k++] = cat_last_iterations(R->I);
    out[k++] = cat_n_slack(R->I);
    return 0;
}

/* The load arrays of a row: F at odd columns, x at even ones. */
static void split(const double *row, int P, double *F, double *x)
{
    int J;
    for (J = 0; J < P; J++) { F[J] = row[1 + 2 * J]; x[J] = row[2 + 2 * J]; }
}

int main(int argc, char **argv)
{
    cat_system *sys = NULL;
    cat_integrator *I = NULL, *B = NULL;
    cat_params p;
    char err[512];
    table T;
    int i, rc, repeat = 1, no_static = 0, check_restore = 0, check_rollback = 0, rep, r;
    runner R;
    double *out = NULL, *F = NULL, *x = NULL, t_comp = 0.0;
    FILE *fo;
    unsigned char *mid_state = NULL, *sb1 = NULL, *sb2 = NULL;
    size_t ssz;
    int mid = 0, n_rollback_fail = 0, factorising = 0;

    if (argc >= 3 && !strcmp(argv[1], "--check-line-changed")) {
        for (i = 3; i < argc; i++) check_line_changed(argv[2], argv[i]);
        return 0;
    }
    if (argc >= 2 && !strcmp(argv[1], "--check-line-load")) {
        for (i = 2; i < argc; i++) check_line_load(argv[i]);
        return 0;
    }
    if (argc >= 2 && !strcmp(argv[1], "--check-load")) {
        for (i = 2; i < argc; i++) {
            rc = cat_load(argv[i], &sys, err, sizeof err);
            if (!rc) {
                cat_system_defaults(sys, &p);
                rc = cat_integrator_new(sys, &p, &I, err, sizeof err);
                cat_integrator_free(I);
                I = NULL;
                cat_system_free(sys);
                sys = NULL;
            }
            if (rc) printf("error %d: %s\n", rc, err);
            else printf("ok\n");
        }
        return 0;
    }
    if (argc < 4) return usage();
    if ((rc = cat_load(argv[1], &sys, err, sizeof err)) != 0) {
        fprintf(stderr, "%s: %s\n", argv[1], err);
        return 2;
    }
    cat_system_defaults(sys, &p);
    for (i = 4; i < argc; i++) {
        const char *o = argv[i];
        const char *val = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(o, "--no-static")) { no_static = 1; continue; }
        if (!strcmp(o, "--factorising")) { factorising = 1; continue; }
        if (!strcmp(o, "--check-restore")) { check_restore = 1; continue; }
        if (!strcmp(o, "--check-rollback")) { check_rollback = 1; continue; }
        if (!val) return usage();
        i++;
        if (!strcmp(o, "--kappa")) p.kappa = atof(val);
        else if (!strcmp(o, "--law")) {
            if (!strcmp(val, "continuous")) p.law = CAT_LAW_CONTINUOUS;
            else if (!strcmp(val, "paper")) p.law = CAT_LAW_PAPER;
            else return usage();
        } else if (!strcmp(o, "--algorithm")) {
            if (!strcmp(val, "MK")) p.algorithm = CAT_ALG_MK;
            else if (!strcmp(val, "MI")) p.algorithm = CAT_ALG_MI;
            else return usage();
        } else if (!strcmp(o, "--h")) p.h = atof(val);
        else if (!strcmp(o, "--beta")) p.beta = atof(val);
        else if (!strcmp(o, "--gamma")) p.gamma = atof(val);
        else if (!strcmp(o, "--tol")) p.tol = atof(val);
        else if (!strcmp(o, "--max-iter")) p.max_iter = atoi(val);
        else if (!strcmp(o, "--repeat")) repeat = atoi(val) > 0 ? atoi(val) : 1;
        else return usage();
    }
    if (read_loads(argv[2], &T, err, sizeof err)) {
        fprintf(stderr, "%s\n", err);
        cat_system_free(sys);
        return 2;
    }
    p.n_loads = (T.cols - 1) / 2;
    if ((rc = cat_integrator_new(sys, &p, &I, err, sizeof err)) != 0) {
        fprintf(stderr, "integrator: %s\n", err);
        cat_system_free(sys);
        free(T.v);
        return 2;
    }
    if (factorising) cat_use_fast_path(I, 0);
    if (check_rollback) {
        cat_params pb = p;
        pb.max_iter = 1;
        if (cat_integrator_new(sys, &pb, &B, err, sizeof err)) { fprintf(stderr, "integrator B: %s\n", err); return 2; }
        if (factorising) cat_use_fast_path(B, 0);
    }
    R.I = I;
    R.P = p.n_loads;
    R.S = cat_n_supports(I);
    R.ncol_out = 1 + 2 * R.P + R.S + 2;
    out = calloc((size_t)T.rows * (size_t)R.ncol_out, sizeof *out);
    F = calloc((size_t)R.P + 1, sizeof *F);
    x = calloc((size_t)R.P + 1, sizeof *x);
    ssz = cat_state_size(I);
    mid_state = malloc(ssz); sb1 = malloc(ssz); sb2 = malloc(ssz);
    if (!out || !F || !x || !mid_state || !sb1 || !sb2) { fprintf(stderr, "out of memory\n"); return 2; }
    mid = T.rows / 2;

    for (rep = 0; rep < repeat; rep++) {
        double t0;
        cat_reset(I, T.v[0]);
        split(T.v, R.P, F, x);
        t0 = now();
        rc = no_static ? 0 : cat_static(I, F, x);
        t_comp += now() - t0;
        if (rc) { fprintf(stderr, "static: %s\n", cat_error(I)); return 3; }
        if (rep == 0 && output_row(&R, T.v, out)) { fprintf(stderr, "output: %s\n", cat_error(I)); return 3; }
        for (r = 1; r < T.rows; r++) {
            const double *row = T.v + (size_t)r * (size_t)T.cols;
            const double dt = row[0] - row[-T.cols];
            if (rep == 0 && check_restore && r == mid) cat_state_save(I, mid_state, ssz);
            split(row, R.P, F, x);
            if (rep == 0 && check_rollback) {
                cat_state_save(I, sb1, ssz);
                if (cat_state_restore(B, sb1, ssz)) { fprintf(stderr, "rollback check: %s\n", cat_error(B)); return 5; }
                if (cat_step(B, dt, F, x) != 0) {
                    cat_state_save(B, sb2, ssz);
                    if (memcmp(sb1, sb2, ssz) != 0) {
                        fprintf(stderr, "rollback check: state changed by a failed step at line %d\n", r + 1);
                        return 5;
                    }
                    n_rollback_fail++;
                }
            }
            t0 = now();
            rc = cat_step(I, dt, F, x);
            t_comp += now() - t0;
            if (rc) {
                fprintf(stderr, "step at loads line %d: %s\n", r + 1, cat_error(I));
                if (rep == 0) {
                    /* write what we have, for diagnosis */
                    T.rows = r;
                    break;
                }
                return 3;
            }
            if (rep == 0 && output_row(&R, row, out + (size_t)r * (size_t)R.ncol_out)) {
                fprintf(stderr, "output: %s\n", cat_error(I));
                return 3;
            }
        }
        if (rc) break;
    }

    fo = fopen(argv[3], "w");
    if (!fo) { fprintf(stderr, "cannot write %s\n", argv[3]); return 2; }
    fprintf(fo, "# t z_1..z_%d v_1..v_%d uplift_1..uplift_%d iterations n_slack\n", R.P, R.P, R.S);
    for (r = 0; r < T.rows; r++) {
        int k;
        for (k = 0; k < R.ncol_out; k++)
            fprintf(fo, k ? " %.17g" : "%.17g", out[(size_t)r * (size_t)R.ncol_out + k]);
        fputc('\n', fo);
    }
    fclose(fo);
    if (rc) return 3;

    {
        const double sim = T.v[(size_t)(T.rows - 1) * (size_t)T.cols] - T.v[0];
        fprintf(stderr, "n_dof %d, %d steps x %d runs, simulated %.6g s, compute %.6g s, %.1fx real time, "
                "%.3f us/step, total iterations %lld, sub-steps %lld, factorisations %lld, dropper-space %s, "
                "fallbacks %lld\n",
                cat_system_n_dof(sys), T.rows - 1, repeat, sim * repeat, t_comp,
                t_comp > 0 ? sim * repeat / t_comp : 0.0, 1e6 * t_comp / ((double)(T.rows - 1) * repeat),
                cat_total_iterations(I), cat_total_substeps(I), cat_n_factorisations(I),
                cat_fast_path(I) ? "on" : "off", cat_n_fallbacks(I));
    }

    if (check_restore && T.rows > 2) {
        double *row_out = calloc((size_t)R.ncol_out, sizeof *row_out);
        int bad = 0;
        if (cat_state_restore(I, mid_state, ssz)) { fprintf(stderr, "restore: %s\n", cat_error(I)); return 4; }
        for (r = mid; r < T.rows && !bad; r++) {
            const double *row = T.v + (size_t)r * (size_t)T.cols;
            split(row, R.P, F, x);
            if (cat_step(I, row[0] - row[-T.cols], F, x)) { fprintf(stderr, "restore re-run: %s\n", cat_error(I)); return 4; }
            output_row(&R, row, row_out);
            if (memcmp(row_out, out + (size_t)r * (size_t)R.ncol_out, (size_t)R.ncol_out * sizeof(double)) != 0) {
                fprintf(stderr, "restore check: row %d differs after restore\n", r + 1);
                bad = 1;
            }
        }
        free(row_out);
        if (bad) return 4;
        fprintf(stderr, "restore check: %d rows bit-identical after restoring line %d\n", T.rows - mid, mid + 1);
    }
    if (check_rollback) fprintf(stderr, "rollback check: %d failed steps left the state unchanged\n", n_rollback_fail);

    cat_integrator_free(B);
    cat_integrator_free(I);
    cat_system_free(sys);
    free(T.v); free(out); free(F); free(x); free(mid_state); free(sb1); free(sb2);
    return 0;
}
