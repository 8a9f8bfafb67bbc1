/*
 * Loader of catenary_system.txt, versions 1 and 2 (docs/architecture.md, "Catenary system
 * resource format"; version 2 differs only in the EA records: `ea_terms k` and then k
 * pairs of ea_coefficient / ea_vector, one per tensioning section of a moving window).
 *
 * Robustness: the whole file is read into memory and parsed with explicit end pointers, so
 * truncated or corrupt input (NUL bytes, binary garbage, absurd counts) can only produce
 * an error message naming the line, never a crash or a huge allocation: every count is
 * checked against the number of bytes that could possibly hold it before anything is
 * allocated.
 *
 * Numbers: decimal only, [+-]digits[.digits][(e|E)[+-]digits]; no inf/nan/hex (a writer
 * using %.17g never produces them, and rejecting them makes finiteness a syntax matter).
 * Conversion goes through strtod, made locale-independent by substituting the current
 * locale's decimal point (an FMU may be loaded into a host that called setlocale).
 * Integer fields (counts, dofs, max_iter, the version) must be integer literals.
 *
 * CHECKSUM DEFINITION (the Python writer must do the same):
 *   s = 0.0 (IEEE double), then for every numeric token of the file, in file order, from
 *   the token after the version number on the CATENARY_SYSTEM line up to (excluding) the
 *   `checksum` line:  s = s + fabs(value).
 *   Included: n_dof, bandwidth, every matrix value of M, C, K, ea_coefficient, every
 *   ea_vector value, n_droppers, the 5 numbers of each dropper line (dofs as integers),
 *   n_wire_nodes, both numbers of each wire_node line (dof -1 counts 1), contact_tension,
 *   if present the 3 numbers of the contact_kernel line and every kernel_taps value,
 *   n_supports, the 3
 *   numbers of each support line, and the 6 numbers of the defaults line (kappa, h, beta,
 *   gamma, tol, max_iter).  Excluded: the version, all words (keywords, the matrix names,
 *   the law and algorithm words of `defaults`).  Plain sequential summation (Python:
 *   `s = 0.0; for v in numbers: s += abs(float(v))`; NOT numpy.sum or math.fsum, whose
 *   different rounding would not reproduce the sum bit for bit).
 *   Check: |s - checksum| <= 1e-12 * s.  The tolerance only absorbs an accurate but
 *   differently ordered summation; it is no licence to use one.
 */
#include "internal.h"
#include "window.h"

#include <ctype.h>
#include <float.h>
#include <limits.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CAT_MAX_FILE_BYTES ((size_t)2000000000u)
#define MAX_TOKEN 64

void *cat_mem_calloc(const cat_allocator *a, size_t count, size_t size)
{
    if (count == 0) count = 1;
    if (size == 0) size = 1;
    if (count > (size_t)-1 / size) return NULL;
    if (a && a->calloc_fn) return a->calloc_fn(a->ctx, count, size);
    return calloc(count, size);
}

void cat_mem_free(const cat_allocator *a, void *p)
{
    if (!p) return;
    if (a && a->free_fn) a->free_fn(a->ctx, p);
    else free(p);
}

void *cat_mem_grow(const cat_allocator *a, void *p, size_t old_bytes, size_t new_bytes)
{
    void *q = cat_mem_calloc(a, new_bytes, 1);
    if (!q) return NULL;
    if (p) {
        memcpy(q, p, old_bytes < new_bytes ? old_bytes : new_bytes);
        cat_mem_free(a, p);
    }
    return q;
}

void cat_fmt_err(char *err, size_t errlen, const char *fmt, ...)
{
    va_list ap;
    if (!err || errlen == 0) return;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
}

/* A text read in pieces (the window resource: tens of MB, never held whole).  buf holds
 * the bytes [off, off + (end - buf)) of the source; the parser's cursor is inside it. */
typedef struct {
    cat_read_fn read;
    void *ctx;
    const cat_allocator *alloc;
    char *buf;
    size_t cap, off, total;     /* total: the source's size, stated by the caller */
    int eof;
    char why[200];              /* a read or memory failure, reported by expect_line */
} stream;

typedef struct {
    const char *p, *end;        /* cursor in the whole text (or in the stream's buffer) */
    stream *src;                /* NULL: the whole text is [p, end) */
    long line;                  /* number of the current line (1-based) */
    const char *tp, *le;        /* token cursor and end of the current line */
    double sum;                 /* running checksum */
    char *err;
    size_t errlen;
    const char *dp;             /* locale decimal point */
    size_t dplen;
} parser;

/* A parser over text[0, len) reporting into err; numbers read with the current locale's
 * decimal point substituted (an FMU may be loaded into a host that called setlocale). */
static void parser_init(parser *P, const char *text, size_t len, char *err, size_t errlen)
{
    struct lconv *lc = localeconv();
    memset(P, 0, sizeof *P);
    P->p = text; P->end = text + len; P->err = err; P->errlen = errlen;
    P->dp = (lc && lc->decimal_point && lc->decimal_point[0]) ? lc->decimal_point : ".";
    P->dplen = strlen(P->dp);
    if (P->dplen > 4) { P->dp = "."; P->dplen = 1; }
}

/* Printable excerpt of a token for messages (fuzzed files contain control bytes). */
static void excerpt(const char *s, size_t n, char *out, size_t outlen)
{
    size_t i, k = 0;
    size_t lim = n > 24 ? 24 : n;
    for (i = 0; i < lim && k + 1 < outlen; i++) {
        unsigned char c = (unsigned char)s[i];
        out[k++] = (c >= 32 && c < 127) ? (char)c : '?';
    }
    if (n > lim && k + 4 < outlen) { out[k++] = '.'; out[k++] = '.'; out[k++] = '.'; }
    out[k] = '\0';
}

static int is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

/* bytes read at a time (a test build sets a few bytes: every record then crosses pieces) */
#ifndef CAT_STREAM_CHUNK
#define CAT_STREAM_CHUNK 65536
#endif
#define STREAM_CHUNK ((size_t)CAT_STREAM_CHUNK)

/* Make at least `need` bytes from the cursor available in the stream's buffer (fewer only
 * at the end of the source): the consumed bytes are dropped, the buffer grown if needed
 * and filled.  Pointers into the buffer other than the cursor are invalid afterwards.
 * Returns 0, or -1 with src->why set. */
static int refill(parser *P, size_t need)
{
    stream *S = P->src;
    size_t have = (size_t)(P->end - P->p), used = (size_t)(P->p - S->buf);
    if (have >= need || S->eof) return 0;
    if (need > CAT_MAX_FILE_BYTES) {
        snprintf(S->why, sizeof S->why, "a record of %zu bytes is larger than a resource may be", need);
        return -1;
    }
    memmove(S->buf, P->p, have);
    S->off += used;
    if (need + 1 > S->cap) {
        size_t cap = 2 * S->cap > need + STREAM_CHUNK ? 2 * S->cap : need + STREAM_CHUNK;
        char *b = cat_mem_calloc(S->alloc, cap + 1, 1);
        if (!b) { snprintf(S->why, sizeof S->why, "out of memory (a buffer of %zu bytes)", cap); return -1; }
        memcpy(b, S->buf, have);
        cat_mem_free(S->alloc, S->buf);
        S->buf = b;
        S->cap = cap;
    }
    P->p = S->buf;
    P->end = S->buf + have;
    while (!S->eof && (size_t)(P->end - P->p) < S->cap) {
        const size_t n = S->read(S->ctx, S->buf + (P->end - P->p), S->cap - (size_t)(P->end - P->p));
        if (n == 0) S->eof = 1;
        P->end += n;
        if ((size_t)(P->end - P->p) >= need) break;
    }
    if (S->off + (size_t)(P->end - P->p) > S->total) {
        snprintf(S->why, sizeof S->why, "the resource grew while it was read (more than %zu bytes)", S->total);
        return -1;
    }
    return 0;
}

/* Bytes of the text from the cursor to its end. */
static size_t bytes_left(const parser *P)
{
    if (!P->src) return (size_t)(P->end - P->p);
    return P->src->total - (P->src->off + (size_t)(P->p - P->src->buf));
}

/* Advance to the next line holding a token.  '#' starts a comment up to the end of line
 * (full-line comments as specified; trailing ones are tolerated).  Returns 0 at EOF (or
 * when a stream cannot be read: src->why says why). */
static int next_line(parser *P)
{
    for (;;) {
        const char *ls, *le, *hash, *q;
        if (P->src) {
            /* the whole line in the buffer: more bytes until a newline or the end */
            while (!P->src->eof && !memchr(P->p, '\n', (size_t)(P->end - P->p)))
                if (refill(P, (size_t)(P->end - P->p) + STREAM_CHUNK)) { P->tp = P->le = P->end; return 0; }
        }
        if (P->p >= P->end) break;
        ls = P->p;
        le = memchr(ls, '\n', (size_t)(P->end - ls));
        if (!le) le = P->end;
        P->p = le < P->end ? le + 1 : P->end;
        P->line++;
        hash = memchr(ls, '#', (size_t)(le - ls));
        if (hash) le = hash;
        for (q = ls; q < le && is_space(*q); q++) {}
        if (q < le) { P->tp = q; P->le = le; return 1; }
    }
    P->tp = P->le = P->end;
    return 0;
}

/* Next token of the current line: returns its length (0 = none left). */
static size_t next_token(parser *P, const char **tok)
{
    const char *s = P->tp, *e;
    while (s < P->le && is_space(*s)) s++;
    e = s;
    while (e < P->le && !is_space(*e)) e++;
    P->tp = e;
    *tok = s;
    return (size_t)(e - s);
}

static int fail(parser *P, const char *what)
{
    cat_fmt_err(P->err, P->errlen, "line %ld: %s", P->line, what);
    return CAT_ERR_FORMAT;
}

static int token_eq(const char *t, size_t n, const char *word)
{
    return strlen(word) == n && memcmp(t, word, n) == 0;
}

/* Next line must start with `word`. */
static int expect_line(parser *P, const char *word)
{
    const char *t;
    size_t n;
    char ex[40];
    if (!next_line(P)) {
        if (P->src && P->src->why[0]) {
            cat_fmt_err(P->err, P->errlen, "line %ld: %s", P->line + 1, P->src->why);
            return CAT_ERR_NOMEM;
        }
        cat_fmt_err(P->err, P->errlen, "line %ld: unexpected end of file, expected '%s'", P->line, word);
        return CAT_ERR_FORMAT;
    }
    n = next_token(P, &t);
    if (!token_eq(t, n, word)) {
        excerpt(t, n, ex, sizeof ex);
        cat_fmt_err(P->err, P->errlen, "line %ld: expected '%s', found '%s'", P->line, word, ex);
        return CAT_ERR_FORMAT;
    }
    return CAT_OK;
}

/* Whether the next line holding a token starts with word (nothing is consumed). */
static int peek_line(parser *P, const char *word)
{
    parser save = *P;
    const char *t;
    size_t n;
    int yes = 0;
    if (next_line(P)) {
        n = next_token(P, &t);
        yes = token_eq(t, n, word);
    }
    *P = save;
    return yes;
}

static int expect_eol(parser *P, const char *what)
{
    const char *t;
    size_t n = next_token(P, &t);
    char ex[40];
    if (n) {
        excerpt(t, n, ex, sizeof ex);
        cat_fmt_err(P->err, P->errlen, "line %ld: unexpected extra token '%s' after %s", P->line, ex, what);
        return CAT_ERR_FORMAT;
    }
    return CAT_OK;
}

static int valid_decimal(const char *s, size_t n)
{
    size_t i = 0, digits = 0;
    if (i < n && (s[i] == '+' || s[i] == '-')) i++;
    while (i < n && isdigit((unsigned char)s[i])) { i++; digits++; }
    if (i < n && s[i] == '.') {
        i++;
        while (i < n && isdigit((unsigned char)s[i])) { i++; digits++; }
    }
    if (!digits) return 0;
    if (i < n && (s[i] == 'e' || s[i] == 'E')) {
        size_t ed = 0;
        i++;
        if (i < n && (s[i] == '+' || s[i] == '-')) i++;
        while (i < n && isdigit((unsigned char)s[i])) { i++; ed++; }
        if (!ed) return 0;
    }
    return i == n;
}

/* The number of token t[0, n): 0 and *out set, 1 if it is not a decimal number, 2 if it is
 * not finite.  "0" (a third of a window system's numbers) is taken as it is; every other
 * token goes through strtod with the locale's decimal point (the same double as before). */
static int convert_real(const parser *P, const char *t, size_t n, double *out)
{
    size_t i, k = 0;
    char buf[MAX_TOKEN + 8];
    char *endp;
    double v;
    if (n == 1 && t[0] == '0') { *out = 0.0; return 0; }
    if (n > MAX_TOKEN || !valid_decimal(t, n)) return 1;
    for (i = 0; i < n; i++) {
        if (t[i] == '.') { memcpy(buf + k, P->dp, P->dplen); k += P->dplen; }
        else buf[k++] = t[i];
    }
    buf[k] = '\0';
    v = strtod(buf, &endp);
    if (*endp != '\0' || !isfinite(v)) return 2;
    *out = v;
    return 0;
}

/* Read a real number token; it counts towards the checksum unless nosum. */
static int read_real(parser *P, const char *what, double *out, int nosum)
{
    const char *t;
    size_t n = next_token(P, &t);
    char ex[40], msg[160];
    double v = 0.0;
    int bad;
    if (!n) {
        snprintf(msg, sizeof msg, "missing %s", what);
        return fail(P, msg);
    }
    bad = convert_real(P, t, n, &v);
    if (bad) {
        excerpt(t, n, ex, sizeof ex);
        snprintf(msg, sizeof msg, bad == 1 ? "%s: '%s' is not a decimal number" : "%s: '%s' is not a finite number",
                 what, ex);
        return fail(P, msg);
    }
    if (!nosum) P->sum += fabs(v);
    *out = v;
    return CAT_OK;
}

/* read_real without its message: 0 when the next token is a number (read, summed), else
 * nonzero with nothing consumed -- the caller then names the value and calls read_real for
 * the error (the per-value message is formatted only for a bad value: formatting it for
 * every value took a third of a window system's parse). */
static int read_real_quiet(parser *P, double *out)
{
    const char *save = P->tp, *t;
    const size_t n = next_token(P, &t);
    double v;
    if (!n || convert_real(P, t, n, &v)) { P->tp = save; return 1; }
    P->sum += fabs(v);
    *out = v;
    return 0;
}

static int read_int(parser *P, const char *what, long lo, long hi, int *out)
{
    const char *t;
    size_t n = next_token(P, &t), i = 0;
    char ex[40], msg[200];
    long v = 0;
    int neg = 0;
    if (!n) {
        snprintf(msg, sizeof msg, "missing %s", what);
        return fail(P, msg);
    }
    if (t[0] == '+' || t[0] == '-') { neg = t[0] == '-'; i = 1; }
    if (i == n) goto bad;
    for (; i < n; i++) {
        if (!isdigit((unsigned char)t[i])) goto bad;
        if (v > (LONG_MAX - 9) / 10) { v = LONG_MAX; continue; }   /* saturate, caught below */
        v = v * 10 + (t[i] - '0');
    }
    if (neg) v = -v;
    if (v < lo || v > hi) {
        excerpt(t, n, ex, sizeof ex);
        snprintf(msg, sizeof msg, "%s = %s out of range [%ld, %ld]", what, ex, lo, hi);
        return fail(P, msg);
    }
    P->sum += fabs((double)v);
    *out = (int)v;
    return CAT_OK;
bad:
    excerpt(t, n, ex, sizeof ex);
    snprintf(msg, sizeof msg, "%s: '%s' is not an integer", what, ex);
    return fail(P, msg);
}

static int read_word(parser *P, const char *what, const char *a, const char *b, int *which)
{
    const char *t;
    size_t n = next_token(P, &t);
    char ex[40], msg[200];
    if (n && token_eq(t, n, a)) { *which = 0; return CAT_OK; }
    if (n && token_eq(t, n, b)) { *which = 1; return CAT_OK; }
    excerpt(t, n, ex, sizeof ex);
    snprintf(msg, sizeof msg, "%s must be '%s' or '%s', found '%s'", what, a, b, n ? ex : "");
    return fail(P, msg);
}

void cat_system_free(cat_system *s)
{
    cat_allocator a;
    if (!s) return;
    a = s->alloc;
    cat_mem_free(&a, s->M); cat_mem_free(&a, s->C); cat_mem_free(&a, s->K); cat_mem_free(&a, s->ea_vector);
    cat_mem_free(&a, s->dropper_dof_m); cat_mem_free(&a, s->dropper_dof_c); cat_mem_free(&a, s->dropper_k);
    cat_mem_free(&a, s->dropper_R0); cat_mem_free(&a, s->dropper_x);
    cat_mem_free(&a, s->wire_x); cat_mem_free(&a, s->wire_dof);
    cat_mem_free(&a, s->support_x); cat_mem_free(&a, s->support_dof_c); cat_mem_free(&a, s->support_dof_m);
    cat_mem_free(&a, s->ea_multi_c); cat_mem_free(&a, s->ea_multi_g);
    cat_mem_free(&a, s->kernel_g);
    cat_mem_free(&a, s->wire_height);
    cat_mem_free(&a, s);
}

/* The memory of a parsed system (its arrays; the cache of a line counts it). */
static size_t cat_system_bytes(const cat_system *s)
{
    const size_t n = (size_t)s->n_dof, d = sizeof(double), i = sizeof(int);
    size_t b = sizeof *s;
    b += 3 * (size_t)(s->bandwidth + 1) * n * d + n * d;                       /* M, C, K, g */
    b += (size_t)s->n_ea_multi * (n + 1) * d;
    b += (size_t)s->n_droppers * (2 * i + 3 * d);
    b += (size_t)s->n_wire_nodes * (d + i + (s->wire_height ? d : 0));
    b += (size_t)s->n_supports * (d + 2 * i);
    if (s->kernel_g) b += (size_t)s->kernel_loads * (size_t)s->kernel_taps * d;
    return b;
}

/* `count` records of `per` tokens need at least 2*count*per bytes ("0 0 ...\n"). */
static int fits(parser *P, double count, double per, const char *what)
{
    double avail = (double)bytes_left(P) + 2.0;
    char msg[200];
    if (count * per * 2.0 > avail) {
        snprintf(msg, sizeof msg, "%s = %.0f cannot fit in the remaining %.0f bytes of the file",
                 what, count, avail);
        return fail(P, msg);
    }
    return CAT_OK;
}

#define TRY(x) do { rc = (x); if (rc) goto out; } while (0)
#define NEW(ptr, cnt) do { (ptr) = cat_mem_calloc(&s->alloc, (size_t)(cnt), sizeof *(ptr)); \
        if (!(ptr)) { rc = CAT_ERR_NOMEM; cat_fmt_err(err, errlen, "out of memory"); goto out; } } while (0)

static int read_matrix(parser *P, const char *name, int n, int b, double *A)
{
    int rc, d, j;
    char what[64];
    rc = expect_line(P, "matrix");
    if (rc) return rc;
    {
        const char *t;
        size_t len = next_token(P, &t);
        char ex[40], msg[120];
        if (!token_eq(t, len, name)) {
            excerpt(t, len, ex, sizeof ex);
            snprintf(msg, sizeof msg, "expected 'matrix %s', found 'matrix %s'", name, ex);
            return fail(P, msg);
        }
        if ((rc = expect_eol(P, "the matrix name")) != 0) return rc;
    }
    for (d = 0; d <= b; d++) {
        if (!next_line(P)) {
            cat_fmt_err(P->err, P->errlen, "line %ld: unexpected end of file in matrix %s (diagonal %d of 0..%d)",
                        P->line, name, d, b);
            return CAT_ERR_FORMAT;
        }
        for (j = 0; j < n - d; j++) {
            const char *save = P->tp;
            const char *t;
            if (!read_real_quiet(P, &A[(size_t)d * (size_t)n + (size_t)j])) continue;
            if (next_token(P, &t) == 0) {
                char msg[160];
                snprintf(msg, sizeof msg, "matrix %s diagonal %d: expected %d values, found %d", name, d, n - d, j);
                return fail(P, msg);
            }
            P->tp = save;
            snprintf(what, sizeof what, "matrix %s diagonal %d value %d", name, d, j);
            if ((rc = read_real(P, what, &A[(size_t)d * (size_t)n + (size_t)j], 0)) != 0) return rc;
        }
        snprintf(what, sizeof what, "the %d values of matrix %s diagonal %d", n - d, name, d);
        if ((rc = expect_eol(P, what)) != 0) return rc;
    }
    return CAT_OK;
}

/* `ea_coefficient c` and `ea_vector <n values>` into c, g (g: n doubles, NULL = no memory). */
static int read_ea_term(parser *P, int n, double *c, double *g, char *err, size_t errlen)
{
    int rc, i;
    char msg[96];
    if (!g) { cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
    if ((rc = expect_line(P, "ea_coefficient")) != 0) return rc;
    if ((rc = read_real(P, "ea_coefficient", c, 0)) != 0) return rc;
    if (*c < 0.0) return fail(P, "ea_coefficient must be >= 0");
    if ((rc = expect_eol(P, "ea_coefficient")) != 0) return rc;
    if ((rc = expect_line(P, "ea_vector")) != 0) return rc;
    for (i = 0; i < n; i++) {
        if (!read_real_quiet(P, &g[i])) continue;
        snprintf(msg, sizeof msg, "ea_vector value %d of %d", i, n);
        if ((rc = read_real(P, msg, &g[i], 0)) != 0) return rc;
    }
    return expect_eol(P, "the ea_vector values");
}

int cat_parse(const char *text, size_t len, cat_system **out, char *err, size_t errlen)
{
    return cat_parse_with(text, len, NULL, out, err, errlen);
}

int cat_parse_with(const char *text, size_t len, const cat_allocator *alloc, cat_system **out,
                   char *err, size_t errlen)
{
    parser P;
    cat_system *s = NULL;
    int rc = CAT_OK, i, n, b, version, which;
    double ck;
    char msg[256];

    if (out) *out = NULL;
    if (err && errlen) err[0] = '\0';
    if (!text || !out) { cat_fmt_err(err, errlen, "null argument"); return CAT_ERR_ARG; }
    parser_init(&P, text, len, err, errlen);

    s = cat_mem_calloc(alloc, 1, sizeof *s);
    if (!s) { cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
    if (alloc) s->alloc = *alloc;

    TRY(expect_line(&P, "CATENARY_SYSTEM"));
    TRY(read_int(&P, "format version", 0, 1000000, &version));
    P.sum = 0.0;                       /* the version is not part of the checksum */
    if (version != 1 && version != 2) {
        snprintf(msg, sizeof msg, "format version %d not supported (this loader reads versions 1 and 2)", version);
        TRY(fail(&P, msg));
    }
    TRY(expect_eol(&P, "the version"));

    TRY(expect_line(&P, "n_dof"));
    TRY(read_int(&P, "n_dof", 1, 100000000L, &s->n_dof));
    TRY(expect_eol(&P, "n_dof"));
    n = s->n_dof;
    TRY(expect_line(&P, "bandwidth"));
    TRY(read_int(&P, "bandwidth", 0, n - 1, &s->bandwidth));
    TRY(expect_eol(&P, "bandwidth"));
    b = s->bandwidth;
    /* three matrices of (b+1)n - b(b+1)/2 values, plus g */
    TRY(fits(&P, 3.0 * ((double)(b + 1) * n - 0.5 * b * (b + 1.0)) + n, 1.0, "matrix values for n_dof/bandwidth"));

    NEW(s->M, (size_t)(b + 1) * (size_t)n);
    NEW(s->C, (size_t)(b + 1) * (size_t)n);
    NEW(s->K, (size_t)(b + 1) * (size_t)n);
    TRY(read_matrix(&P, "M", n, b, s->M));
    TRY(read_matrix(&P, "C", n, b, s->C));
    TRY(read_matrix(&P, "K", n, b, s->K));

    if (version == 1) {
        NEW(s->ea_vector, n);
        TRY(read_ea_term(&P, n, &s->ea_coefficient, s->ea_vector, err, errlen));
    } else {
        int k, terms;
        TRY(expect_line(&P, "ea_terms"));
        TRY(read_int(&P, "ea_terms", 0, 64, &terms));
        TRY(expect_eol(&P, "ea_terms"));
        TRY(fits(&P, (double)terms * n, 1.0, "ea_terms x n_dof values"));
        NEW(s->ea_vector, n);
        if (terms == 1) {
            TRY(read_ea_term(&P, n, &s->ea_coefficient, s->ea_vector, err, errlen));
        } else if (terms > 1) {
            /* rank-k: the kernel applies it by Woodbury (factor_cache.c; the fused sweeps,
             * dropper space and the look-ahead for k <= CAT_MAX_EA_TERMS); the rank-1
             * members stay off (ea_coefficient = 0) */
            s->n_ea_multi = terms;
            NEW(s->ea_multi_c, terms);
            NEW(s->ea_multi_g, (size_t)terms * (size_t)n);
            for (k = 0; k < terms; k++)
                TRY(read_ea_term(&P, n, &s->ea_multi_c[k], s->ea_multi_g + (size_t)k * (size_t)n, err, errlen));
        }
    }

    TRY(expect_line(&P, "n_droppers"));
    TRY(read_int(&P, "n_droppers", 0, 100000000L, &s->n_droppers));
    TRY(expect_eol(&P, "n_droppers"));
    TRY(fits(&P, s->n_droppers, 6.0, "n_droppers"));
    NEW(s->dropper_dof_m, s->n_droppers); NEW(s->dropper_dof_c, s->n_droppers);
    NEW(s->dropper_k, s->n_droppers); NEW(s->dropper_R0, s->n_droppers); NEW(s->dropper_x, s->n_droppers);
    for (i = 0; i < s->n_droppers; i++) {
        TRY(expect_line(&P, "dropper"));
        TRY(read_int(&P, "dropper dof_m", 0, n - 1, &s->dropper_dof_m[i]));
        TRY(read_int(&P, "dropper dof_c", 0, n - 1, &s->dropper_dof_c[i]));
        TRY(read_real(&P, "dropper k", &s->dropper_k[i], 0));
        TRY(read_real(&P, "dropper R0", &s->dropper_R0[i], 0));
        TRY(read_real(&P, "dropper x", &s->dropper_x[i], 0));
        TRY(expect_eol(&P, "the dropper record"));
        if (s->dropper_dof_m[i] == s->dropper_dof_c[i]) TRY(fail(&P, "dropper dof_m equals dof_c"));
        if (abs(s->dropper_dof_m[i] - s->dropper_dof_c[i]) > b) {
            snprintf(msg, sizeof msg, "dropper dofs %d and %d are farther apart than the bandwidth %d",
                     s->dropper_dof_m[i], s->dropper_dof_c[i], b);
            TRY(fail(&P, msg));
        }
        if (!(s->dropper_k[i] > 0.0)) TRY(fail(&P, "dropper k must be > 0"));
        if (!(s->dropper_R0[i] > 0.0)) TRY(fail(&P, "dropper R0 must be > 0 (static tension)"));
    }

    TRY(expect_line(&P, "n_wire_nodes"));
    TRY(read_int(&P, "n_wire_nodes", 2, 100000000L, &s->n_wire_nodes));
    TRY(expect_eol(&P, "n_wire_nodes"));
    TRY(fits(&P, s->n_wire_nodes, 3.0, "n_wire_nodes"));
    NEW(s->wire_x, s->n_wire_nodes); NEW(s->wire_dof, s->n_wire_nodes);
    for (i = 0; i < s->n_wire_nodes; i++) {
        TRY(expect_line(&P, "wire_node"));
        TRY(read_real(&P, "wire_node x", &s->wire_x[i], 0));
        TRY(read_int(&P, "wire_node dof", -1, n - 1, &s->wire_dof[i]));
        TRY(expect_eol(&P, "the wire_node record"));
        if (i > 0 && !(s->wire_x[i] > s->wire_x[i - 1])) TRY(fail(&P, "wire_node x not strictly ascending"));
    }

    TRY(expect_line(&P, "contact_tension"));
    TRY(read_real(&P, "contact_tension", &s->contact_tension, 0));
    if (s->contact_tension < 0.0) TRY(fail(&P, "contact_tension must be >= 0 (0 disables the local deflection)"));
    TRY(expect_eol(&P, "contact_tension"));

    /* optional: the moving-load local deflection, `contact_kernel loads taps h` and one
     * `kernel_taps g_0 .. g_{taps-1}` line per load (catenary_model.moving_contact) */
    if (peek_line(&P, "contact_kernel")) {
        int J, k;
        TRY(expect_line(&P, "contact_kernel"));
        TRY(read_int(&P, "contact_kernel loads", 1, 1000, &s->kernel_loads));
        TRY(read_int(&P, "contact_kernel taps", 1, 10000000L, &s->kernel_taps));
        TRY(read_real(&P, "contact_kernel h", &s->kernel_h, 0));
        TRY(expect_eol(&P, "the contact_kernel record"));
        if (!(s->kernel_h > 0.0)) TRY(fail(&P, "contact_kernel h must be > 0"));
        if (s->contact_tension != 0.0)
            TRY(fail(&P, "contact_kernel with contact_tension > 0: the static and the moving-load local deflection "
                         "exclude each other"));
        TRY(fits(&P, (double)s->kernel_loads * s->kernel_taps, 1.0, "contact_kernel loads x taps"));
        NEW(s->kernel_g, (size_t)s->kernel_loads * (size_t)s->kernel_taps);
        for (J = 0; J < s->kernel_loads; J++) {
            TRY(expect_line(&P, "kernel_taps"));
            for (k = 0; k < s->kernel_taps; k++)
                if (read_real_quiet(&P, &s->kernel_g[(size_t)J * s->kernel_taps + k]))
                    TRY(read_real(&P, "kernel tap", &s->kernel_g[(size_t)J * s->kernel_taps + k], 0));
            TRY(expect_eol(&P, "the kernel_taps record"));
        }
    }

    /* optional: a contact-wire irregularity, `wire_height h_0 .. h_{n_wire_nodes-1}` [m], the
     * built height change at each wire node (catenary_model.irregularity) */
    if (peek_line(&P, "wire_height")) {
        TRY(expect_line(&P, "wire_height"));
        NEW(s->wire_height, s->n_wire_nodes);
        for (i = 0; i < s->n_wire_nodes; i++) {
            TRY(read_real(&P, "wire_height value", &s->wire_height[i], 0));
            if (!(fabs(s->wire_height[i]) <= 1.0)) {
                snprintf(msg, sizeof msg, "wire_height value %d = %.17g m: a deviation of at most 1 m", i,
                         s->wire_height[i]);
                TRY(fail(&P, msg));
            }
        }
        TRY(expect_eol(&P, "the wire_height record (one value per wire node)"));
    }

    TRY(expect_line(&P, "n_supports"));
    TRY(read_int(&P, "n_supports", 0, 100000000L, &s->n_supports));
    TRY(expect_eol(&P, "n_supports"));
    TRY(fits(&P, s->n_supports, 4.0, "n_supports"));
    NEW(s->support_x, s->n_supports); NEW(s->support_dof_c, s->n_supports); NEW(s->support_dof_m, s->n_supports);
    for (i = 0; i < s->n_supports; i++) {
        TRY(expect_line(&P, "support"));
        TRY(read_real(&P, "support x", &s->support_x[i], 0));
        TRY(read_int(&P, "support dof_contact", -1, n - 1, &s->support_dof_c[i]));
        TRY(read_int(&P, "support dof_messenger", -1, n - 1, &s->support_dof_m[i]));
        TRY(expect_eol(&P, "the support record"));
    }

    TRY(expect_line(&P, "defaults"));
    {
        cat_params *d = &s->defaults;
        TRY(read_real(&P, "defaults kappa", &d->kappa, 0));
        if (!(d->kappa >= 0.0 && d->kappa <= 1.0)) TRY(fail(&P, "defaults kappa must be in [0, 1]"));
        TRY(read_word(&P, "defaults law", "continuous", "paper", &which));
        d->law = which ? CAT_LAW_PAPER : CAT_LAW_CONTINUOUS;
        TRY(read_word(&P, "defaults algorithm", "MK", "MI", &which));
        d->algorithm = which ? CAT_ALG_MI : CAT_ALG_MK;
        TRY(read_real(&P, "defaults h", &d->h, 0));
        if (!(d->h > 0.0)) TRY(fail(&P, "defaults h must be > 0"));
        TRY(read_real(&P, "defaults beta", &d->beta, 0));
        if (!(d->beta > 0.0 && d->beta <= 0.5)) TRY(fail(&P, "defaults beta must be in (0, 0.5]"));
        TRY(read_real(&P, "defaults gamma", &d->gamma, 0));
        if (!(d->gamma >= 0.0 && d->gamma <= 1.0)) TRY(fail(&P, "defaults gamma must be in [0, 1]"));
        TRY(read_real(&P, "defaults tol", &d->tol, 0));
        if (!(d->tol > 0.0)) TRY(fail(&P, "defaults tol must be > 0"));
        TRY(read_int(&P, "defaults max_iter", 1, 1000000L, &d->max_iter));
        TRY(expect_eol(&P, "the defaults record"));
        d->n_loads = 1;
    }

    ck = P.sum;
    TRY(expect_line(&P, "checksum"));
    TRY(read_real(&P, "checksum", &s->checksum, 1));
    TRY(expect_eol(&P, "the checksum"));
    if (!(fabs(ck - s->checksum) <= 1e-12 * ck)) {
        snprintf(msg, sizeof msg, "checksum mismatch: file says %.17g, the numbers above sum to %.17g "
                 "(file corrupt or written with another summation, see loader.c)", s->checksum, ck);
        TRY(fail(&P, msg));
    }
    TRY(expect_line(&P, "END"));
    TRY(expect_eol(&P, "END"));
    if (next_line(&P)) TRY(fail(&P, "content after END"));

out:
    if (rc) { cat_system_free(s); return rc; }
    *out = s;
    return CAT_OK;
}

int cat_load(const char *path, cat_system **out, char *err, size_t errlen)
{
    FILE *f;
    char *buf = NULL, *nb;
    size_t len = 0, cap = 0, got;
    int rc;
    if (out) *out = NULL;
    if (err && errlen) err[0] = '\0';
    if (!path || !out) { cat_fmt_err(err, errlen, "null argument"); return CAT_ERR_ARG; }
    f = fopen(path, "rb");
    if (!f) { cat_fmt_err(err, errlen, "cannot open '%s'", path); return CAT_ERR_IO; }
    /* read in growing chunks: works for pipes too, and never trusts a reported size */
    for (;;) {
        if (len == cap) {
            size_t ncap = cap ? cap * 2 : 65536;
            if (ncap > CAT_MAX_FILE_BYTES) ncap = CAT_MAX_FILE_BYTES;
            if (ncap <= cap) {
                fclose(f); free(buf);
                cat_fmt_err(err, errlen, "'%s' is larger than %lu bytes", path, (unsigned long)CAT_MAX_FILE_BYTES);
                return CAT_ERR_IO;
            }
            nb = realloc(buf, ncap);
            if (!nb) { fclose(f); free(buf); cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
            buf = nb; cap = ncap;
        }
        got = fread(buf + len, 1, cap - len, f);
        len += got;
        if (got == 0) break;
    }
    if (ferror(f)) {
        fclose(f); free(buf);
        cat_fmt_err(err, errlen, "read error on '%s'", path);
        return CAT_ERR_IO;
    }
    fclose(f);
    rc = cat_parse(buf ? buf : "", len, out, err, errlen);
    free(buf);
    return rc;
}

/* ---- system queries ---- */
int cat_system_n_dof(const cat_system *s) { return s->n_dof; }
int cat_system_bandwidth(const cat_system *s) { return s->bandwidth; }
int cat_system_n_droppers(const cat_system *s) { return s->n_droppers; }
int cat_system_n_supports(const cat_system *s) { return s->n_supports; }
void cat_system_wire_range(const cat_system *s, double *x0, double *x1)
{
    if (x0) *x0 = s->wire_x[0];
    if (x1) *x1 = s->wire_x[s->n_wire_nodes - 1];
}
void cat_system_defaults(const cat_system *s, cat_params *p) { *p = s->defaults; }

/* ==================================================================== the window resource */
/*
 * catenary_windows.txt, version 1 (docs/architecture.md, "Window resource format"): the
 * line's masts, the window's placement for every span of the trailing pantograph, and one
 * system per window key, each a complete catenary_system.txt text (version 1 or 2, with its
 * own checksum) embedded by its byte length and followed by its messenger DOF per wire
 * node.  Same rules as above: every count checked against the bytes left before anything
 * is allocated, the checksum of the table (same definition, from n_spans up to the
 * `checksum` line), and an error that names the line (for an embedded system: the window
 * and the line inside it).
 */
void cat_line_free(cat_line *L)
{
    cat_allocator a;
    int k;
    if (!L) return;
    a = L->alloc;
    if (L->systems)
        for (k = 0; k < L->n_windows; k++) cat_system_free(L->systems[k]);
    if (L->messenger_dof)
        for (k = 0; k < L->n_windows; k++) cat_mem_free(&a, L->messenger_dof[k]);
    if (L->stitch_dof)
        for (k = 0; k < L->n_windows; k++) cat_mem_free(&a, L->stitch_dof[k]);
    cat_mem_free(&a, L->systems); cat_mem_free(&a, L->messenger_dof); cat_mem_free(&a, L->info);
    cat_mem_free(&a, L->stitch_dof);
    cat_mem_free(&a, L->support_x); cat_mem_free(&a, L->placement);
    cat_mem_free(&a, L);
}

#define LNEW(ptr, cnt) do { (ptr) = cat_mem_calloc(&L->alloc, (size_t)(cnt), sizeof *(ptr)); \
        if (!(ptr)) { rc = CAT_ERR_NOMEM; cat_fmt_err(err, errlen, "out of memory"); goto out; } } while (0)

typedef struct { const char *text; size_t len, at; } memory_source;

static size_t read_memory(void *ctx, char *buf, size_t n)
{
    memory_source *m = ctx;
    if (n > m->len - m->at) n = m->len - m->at;
    memcpy(buf, m->text + m->at, n);
    m->at += n;
    return n;
}

int cat_line_parse_with(const char *text, size_t len, const cat_allocator *alloc, cat_line **out,
                        char *err, size_t errlen)
{
    memory_source m;
    cat_source src;
    if (out) *out = NULL;
    if (!text || !out) { cat_fmt_err(err, errlen, "null argument"); return CAT_ERR_ARG; }
    m.text = text; m.len = len; m.at = 0;
    src.read = read_memory; src.seek = NULL; src.ctx = &m;   /* the text need not outlive the line */
    return cat_line_read_with(len, &src, alloc, out, err, errlen);
}

/* Parse window k's text (offset, bytes) from the line's source. */
static int parse_window(cat_line *L, int k, cat_system **out, char *err, size_t errlen)
{
    const cat_window_info *I = &L->info[k];
    char *text, inner[300];
    size_t got = 0;
    int rc;
    *out = NULL;
    if (L->src.seek(L->src.ctx, I->offset)) {
        cat_fmt_err(err, errlen, "window %d: cannot seek to its text (byte %zu) in the resource", k, I->offset);
        return CAT_ERR_STATE;
    }
    text = cat_mem_calloc(&L->alloc, (size_t)I->bytes + 1, 1);
    if (!text) { cat_fmt_err(err, errlen, "window %d: out of memory", k); return CAT_ERR_NOMEM; }
    while (got < (size_t)I->bytes) {
        const size_t n = L->src.read(L->src.ctx, text + got, (size_t)I->bytes - got);
        if (n == 0) break;
        got += n;
    }
    if (got < (size_t)I->bytes) {
        cat_mem_free(&L->alloc, text);
        cat_fmt_err(err, errlen, "window %d: the resource ends %zu bytes into its text of %d (changed since it was "
                    "loaded?)", k, got, I->bytes);
        return CAT_ERR_STATE;
    }
    rc = cat_parse_with(text, (size_t)I->bytes, &L->alloc, out, inner, sizeof inner);
    cat_mem_free(&L->alloc, text);
    if (rc) cat_fmt_err(err, errlen, "window %d (its system starts at line %ld): %s", k, I->first_line, inner);
    return rc;
}

int cat_line_acquire(cat_line *L, int k, const cat_system **out, char *err, size_t errlen)
{
    cat_window_info *I = &L->info[k];
    *out = NULL;
    if (!L->systems[k]) {
        cat_system *S;
        int rc = parse_window(L, k, &S, err, errlen);
        if (rc) return rc == CAT_ERR_FORMAT ? CAT_ERR_STATE : rc;
        if (S->n_dof != I->n_dof || S->n_wire_nodes != I->n_wire_nodes || S->n_supports != I->n_supports) {
            cat_system_free(S);
            cat_fmt_err(err, errlen, "window %d: its system in the resource is not the one loaded (changed since?)", k);
            return CAT_ERR_STATE;
        }
        L->systems[k] = S;
    } else if (I->users == 0 && L->src.seek) {
        L->cached_bytes -= I->sys_bytes;     /* out of the cache: held again */
    }
    I->users++;
    *out = L->systems[k];
    return CAT_OK;
}

/* Free the least recently released systems of the cache until it holds at most bound bytes. */
static void trim_cache(cat_line *L, size_t bound)
{
    while (L->cached_bytes > bound) {
        int j, lru = -1;
        for (j = 0; j < L->n_windows; j++)
            if (L->systems[j] && L->info[j].users == 0 && (lru < 0 || L->info[j].released < L->info[lru].released))
                lru = j;
        if (lru < 0) { L->cached_bytes = 0; return; }     /* not reached: the count is the sum */
        cat_system_free(L->systems[lru]);
        L->systems[lru] = NULL;
        L->cached_bytes -= L->info[lru].sys_bytes;
    }
}

void cat_line_release(cat_line *L, int k)
{
    cat_window_info *I = &L->info[k];
    if (I->users == 0) return;              /* not held (a release too many) */
    if (--I->users == 0 && L->src.seek && L->systems[k]) {
        I->released = ++L->clock;
        L->cached_bytes += I->sys_bytes;
        trim_cache(L, L->cache_bound);      /* this one last of all (it is the most recent) */
    }
}

void cat_line_set_cache(cat_line *L, size_t bytes)
{
    L->cache_bound = bytes;
    trim_cache(L, bytes);
}

size_t cat_line_cached_bytes(const cat_line *L) { return L->cached_bytes; }

int cat_line_systems_held(const cat_line *L)
{
    int k, n = 0;
    for (k = 0; k < L->n_windows; k++) n += L->systems[k] != NULL;
    return n;
}

/* The text is read in pieces of STREAM_CHUNK, each window's system as one piece of its
 * announced size: the memory held is the line's table, the parsed systems and the buffer
 * of the largest window, never the whole text. */
int cat_line_read_with(size_t total, const cat_source *src, const cat_allocator *alloc, cat_line **out,
                       char *err, size_t errlen)
{
    parser P;
    stream S;
    cat_line *L = NULL;
    int rc = CAT_OK, i, k, version, N, K;
    double ck, given;
    char msg[256];

    if (out) *out = NULL;
    if (err && errlen) err[0] = '\0';
    if (!src || !src->read || !out) { cat_fmt_err(err, errlen, "null argument"); return CAT_ERR_ARG; }
    if (total > CAT_MAX_FILE_BYTES) {
        cat_fmt_err(err, errlen, "%zu bytes is larger than a resource may be (%zu)", total, CAT_MAX_FILE_BYTES);
        return CAT_ERR_FORMAT;
    }
    memset(&S, 0, sizeof S);
    S.read = src->read; S.ctx = src->ctx; S.alloc = alloc; S.total = total;
    S.cap = STREAM_CHUNK;
    S.buf = cat_mem_calloc(alloc, S.cap + 1, 1);
    if (!S.buf) { cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
    parser_init(&P, S.buf, 0, err, errlen);
    P.src = &S;
    L = cat_mem_calloc(alloc, 1, sizeof *L);
    if (!L) { cat_mem_free(alloc, S.buf); cat_fmt_err(err, errlen, "out of memory"); return CAT_ERR_NOMEM; }
    if (alloc) L->alloc = *alloc;
    L->src = *src;
    L->cache_bound = CAT_LINE_CACHE_BYTES;

    TRY(expect_line(&P, "CATENARY_WINDOWS"));
    TRY(read_int(&P, "format version", 0, 1000000, &version));
    P.sum = 0.0;
    if (version != 1 && version != 2) {
        snprintf(msg, sizeof msg, "window format version %d not supported (this loader reads versions 1 and 2)",
                 version);
        TRY(fail(&P, msg));
    }
    TRY(expect_eol(&P, "the version"));
    TRY(expect_line(&P, "n_spans"));
    TRY(read_int(&P, "n_spans", 1, 100000000L, &L->n_spans));
    TRY(expect_eol(&P, "n_spans"));
    N = L->n_spans;
    TRY(fits(&P, (double)N + 1.0, 1.0, "n_spans + 1 mast abscissae"));
    TRY(expect_line(&P, "supports"));
    LNEW(L->support_x, (size_t)N + 1);
    for (i = 0; i <= N; i++) {
        if (read_real_quiet(&P, &L->support_x[i])) {
            snprintf(msg, sizeof msg, "supports value %d of %d", i, N + 1);
            TRY(read_real(&P, msg, &L->support_x[i], 0));
        }
        if (i > 0 && !(L->support_x[i] > L->support_x[i - 1])) TRY(fail(&P, "supports not strictly ascending"));
    }
    TRY(expect_eol(&P, "the supports values"));
    TRY(expect_line(&P, "n_windows"));
    TRY(read_int(&P, "n_windows", 1, N, &L->n_windows));
    TRY(expect_eol(&P, "n_windows"));
    K = L->n_windows;
    TRY(fits(&P, (double)N, 7.0, "n_spans placement records"));
    LNEW(L->placement, 5 * (size_t)N);
    for (i = 0; i < N; i++) {
        int s, *pl = L->placement + 5 * (size_t)i;
        TRY(expect_line(&P, "placement"));
        TRY(read_int(&P, "placement span", i, i, &s));
        TRY(read_int(&P, "placement e0", 0, N - 1, &pl[0]));
        TRY(read_int(&P, "placement e1", pl[0] + 1, N, &pl[1]));
        TRY(read_int(&P, "placement f0", pl[0], pl[1] - 1, &pl[2]));
        TRY(read_int(&P, "placement f1", pl[2] + 1, pl[1], &pl[3]));
        TRY(read_int(&P, "placement window", 0, K - 1, &pl[4]));
        TRY(expect_eol(&P, "the placement record"));
    }
    ck = P.sum;
    TRY(expect_line(&P, "checksum"));
    TRY(read_real(&P, "checksum", &given, 1));
    TRY(expect_eol(&P, "the checksum"));
    if (!(fabs(ck - given) <= 1e-12 * ck)) {
        snprintf(msg, sizeof msg, "checksum mismatch: file says %.17g, the numbers above sum to %.17g", given, ck);
        TRY(fail(&P, msg));
    }
    LNEW(L->systems, K);
    LNEW(L->info, K);
    LNEW(L->messenger_dof, K);
    if (version == 2) LNEW(L->stitch_dof, K);
    for (k = 0; k < K; k++) {
        int idx, bytes, m;
        long first_line;
        const char *q;
        char inner[300];
        TRY(expect_line(&P, "window"));
        TRY(read_int(&P, "window index", k, k, &idx));
        TRY(read_int(&P, "window bytes", 1, 2000000000L, &bytes));
        TRY(expect_eol(&P, "the window record"));
        if ((size_t)bytes > bytes_left(&P)) {
            snprintf(msg, sizeof msg, "window %d: %d bytes announced, %zu left in the file", k, bytes, bytes_left(&P));
            TRY(fail(&P, msg));
        }
        if (refill(&P, (size_t)bytes)) {
            cat_fmt_err(err, errlen, "line %ld: window %d: %s", P.line + 1, k, S.why);
            rc = CAT_ERR_NOMEM;
            goto out;
        }
        if ((size_t)(P.end - P.p) < (size_t)bytes) {
            snprintf(msg, sizeof msg, "window %d: %d bytes announced, the file ends after %ld", k, bytes,
                     (long)(P.end - P.p));
            TRY(fail(&P, msg));
        }
        first_line = P.line + 1;
        rc = cat_parse_with(P.p, (size_t)bytes, &L->alloc, &L->systems[k], inner, sizeof inner);
        if (rc) {
            cat_fmt_err(err, errlen, "window %d (its system starts at line %ld): %s", k, first_line, inner);
            goto out;
        }
        {
            const cat_system *W = L->systems[k];
            cat_window_info *I = &L->info[k];
            I->n_dof = W->n_dof;
            I->n_wire_nodes = W->n_wire_nodes;
            I->n_supports = W->n_supports;
            I->state_size = cat_system_state_size(W);
            I->length = W->wire_x[W->n_wire_nodes - 1] - W->wire_x[0];
            I->offset = S.off + (size_t)(P.p - S.buf);
            I->bytes = bytes;
            I->first_line = first_line;
            I->sys_bytes = cat_system_bytes(W);
            if (!(fabs(W->wire_x[0]) <= 1e-9)) {
                snprintf(msg, sizeof msg, "window %d: its wire starts at x = %.17g m, not at 0 (window-local)", k,
                         W->wire_x[0]);
                TRY(fail(&P, msg));
            }
        }
        for (q = P.p; q < P.p + bytes; q++) if (*q == '\n') P.line++;
        P.p += bytes;
        m = L->systems[k]->n_wire_nodes;
        if (src->seek) {                    /* parsed again when an integrator needs it */
            cat_system_free(L->systems[k]);
            L->systems[k] = NULL;
        }
        TRY(expect_line(&P, "messenger_dof"));
        /* m is the n_wire_nodes of a system just loaded (bounded by its own checks) */
        LNEW(L->messenger_dof[k], m);
        for (i = 0; i < m; i++) TRY(read_int(&P, "messenger_dof", -1, L->info[k].n_dof - 1, &L->messenger_dof[k][i]));
        TRY(expect_eol(&P, "the messenger_dof values"));
        if (version == 2) {                 /* the stitch-wire DOF of each node (-1: none) */
            TRY(expect_line(&P, "stitch_dof"));
            LNEW(L->stitch_dof[k], m);
            for (i = 0; i < m; i++) TRY(read_int(&P, "stitch_dof", -1, L->info[k].n_dof - 1, &L->stitch_dof[k][i]));
            TRY(expect_eol(&P, "the stitch_dof values"));
        }
    }
    /* every placement's window must be as long as the spans it holds and have their masts */
    for (i = 0; i < N; i++) {
        const int *pl = L->placement + 5 * (size_t)i;
        const cat_window_info *W = &L->info[pl[4]];
        const double len_pl = L->support_x[pl[1]] - L->support_x[pl[0]];
        const double len_w = W->length;
        if (W->n_supports != pl[1] - pl[0] - 1 || !(fabs(len_pl - len_w) <= 1e-9 * (1.0 + len_pl))) {
            cat_fmt_err(err, errlen, "placement of span %d: window %d (%d interior supports, %.17g m) does not hold "
                        "spans %d..%d (%d interior masts, %.17g m)", i, pl[4], W->n_supports, len_w, pl[0], pl[1] - 1,
                        pl[1] - pl[0] - 1, len_pl);
            rc = CAT_ERR_FORMAT;
            goto out;
        }
    }
    TRY(expect_line(&P, "END"));
    TRY(expect_eol(&P, "END"));
    if (next_line(&P)) TRY(fail(&P, "content after END"));
out:
    cat_mem_free(alloc, S.buf);
    if (rc) { cat_line_free(L); return rc; }
    *out = L;
    return CAT_OK;
}
