/* fmi2_master: a fixed-step FMI 2.0 co-simulation master in C99 (libc, dlopen / LoadLibrary).
 *
 *   fmi2_master PLAN [--output FILE] [--verbose]
 *
 * Runs a whole system of FMI 2.0 co-simulation FMUs (unzipped folders) described by a plain-text
 * plan (format below; docs/native.md, "C master"), Gauss-Seidel in the plan's component order or
 * Jacobi, and prints a CSV of the recorded variables at every communication point (%.17g),
 * header "time,<column>,...", to stdout or FILE (written as FILE.part, renamed when complete).
 * No Python, no XML parser: the plan carries what the master needs of each modelDescription
 * (GUID, model identifier, value references, direct feedthrough). `python -m quadrotor_cosim.system.interop
 * chost` writes a plan from a scenario (system/engine/cplan.py). This file is the plan reader,
 * the loader, the lifecycle and the CSV writer around the stepping core (cstep.h), which the
 * in-process C loop (cloop.c) runs too.
 *
 * Exit status: 0 success; 1 an FMI call failed (component and function named on stderr) or the
 * run diverged (a non-finite value, a bound left); 2 bad usage or a bad plan line (its number
 * named), including an FMU whose library cannot be loaded, checked before any instance exists.
 *
 * Plan format "fmi2-plan 1": one statement per line, tokens separated by spaces or tabs; a line
 * whose first token starts with '#' is a comment and a token starting with '#' ends a line.
 * Text tokens (names, folders, GUIDs, String values, columns) are percent-encoded: %XX stands
 * for the byte XX, so spaces, '%', '#' and '"' are written %20, %25, %23, %22; the token ""
 * is the empty text.
 *
 *   fmi2-plan 1                                   first statement
 *   step VALUE [N/D]                              communication step [s] given to fmi2DoStep;
 *                                                 the time base counts steps as the fraction N/D
 *                                                 (default: VALUE's decimal text exactly; within
 *                                                 1e-9 of VALUE), t_k = t_0 + k N/D
 *   start VALUE                                   start time [s], default 0
 *   stop VALUE                                    stop time [s], a whole number of steps
 *   algorithm gauss-seidel|jacobi                 default gauss-seidel
 *   component NAME FOLDER MODEL_IDENTIFIER GUID   an FMU: FOLDER holds it unzipped (relative
 *                                                 paths: to the plan's folder); the order of
 *                                                 these lines is the Gauss-Seidel order
 *   parameter NAME Real|Integer|Boolean|String|Enumeration VR VALUE
 *                                                 set in initialisation mode, in plan order
 *   feedthrough NAME OUT_VR IN_VR...              output OUT_VR depends directly on those
 *                                                 inputs (modelDescription ModelStructure)
 *   connect SRC SRC_VR DST DST_VR [FACTOR OFFSET] dst = FACTOR * src + OFFSET (Real)
 *   record COLUMN NAME VR [FACTOR OFFSET]         a CSV column: FACTOR * value + OFFSET
 *   bound LABEL NAME VR LOW HIGH [FACTOR OFFSET]  the run stops when FACTOR * value + OFFSET
 *                                                 leaves [LOW, HIGH]
 *
 * The algorithm is system/engine's (algorithms.py) call for call, so a plan written from a
 * scenario gives our master's numbers. Gauss-Seidel: the plan's component order, in which a direct
 * link must run forward (checked: exit 2); Jacobi: no link in the direct phase (a direct link adds
 * one step of delay, as in libcosim). Initialisation: setupExperiment(t_0, stop),
 * enterInitializationMode, the parameters, the core's initial exchange (Jacobi: to consistent
 * values at t_0), exitInitializationMode, which fails if the FMU logged an error, then the outputs
 * read again.
 *
 * Build (-ffp-contract=off: a link's factor * value + offset rounded twice, as in Python):
 *   gcc -std=c99 -O2 -ffp-contract=off -I <fmpy>/c-code fmi2_master.c cstep.c -o fmi2_master -ldl -lm
 *   x86_64-w64-mingw32-gcc -std=c99 -O2 -ffp-contract=off -I <fmpy>/c-code fmi2_master.c cstep.c -o fmi2_master.exe
 * (the FMI 2.0 headers fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h; runs the
 * FMUs' binaries/linux64/<id>.so or binaries/win64/<id>.dll; the win64 build runs under wine).
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1 /* C99 printf/strtod: %.17g round-trips */
#else
#define _XOPEN_SOURCE 700 /* realpath */
#endif
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cstep.h"
#include "fmi2Functions.h"

#ifdef _WIN32
#include <fcntl.h>
#include <io.h>
#include <windows.h>
typedef HMODULE Library;
#define PLATFORM_DIR "win64"
#define LIB_SUFFIX ".dll"
#else
#include <dlfcn.h>
typedef void *Library;
#define PLATFORM_DIR "linux64"
#define LIB_SUFFIX ".so"
#endif

#define PROG "fmi2_master"
#define BLOCK_ROWS 256 /* rows per call of the CSV writer */

/* ------------------------------------------------------------------ small helpers */
static void *xmalloc(size_t n) {
    void *p = calloc(n ? n : 1, 1);
    if (!p) {
        fprintf(stderr, PROG ": out of memory\n");
        exit(1);
    }
    return p;
}

static void need(int rc) { /* a cstep_add_* result; a bad slot would be this file's error */
    if (rc < 0) {
        fprintf(stderr, PROG ": %s\n", rc == CSTEP_NO_ROOM ? "out of memory" : "internal error: a slot outside the table");
        exit(1);
    }
}

static void *xgrow(void *p, size_t *cap, size_t need, size_t size) {
    if (need <= *cap) return p;
    size_t c = *cap ? *cap : 8;
    while (c < need) c *= 2;
    p = realloc(p, c * size);
    if (!p) {
        fprintf(stderr, PROG ": out of memory\n");
        exit(1);
    }
    memset((char *)p + *cap * size, 0, (c - *cap) * size);
    *cap = c;
    return p;
}

static char *xstrdup(const char *s) {
    char *d = xmalloc(strlen(s) + 1);
    strcpy(d, s);
    return d;
}

static const char *plan_path = "";
static int current_line = 0;

static void plan_error(int line, const char *fmt, ...) {
    va_list ap;
    fprintf(stderr, PROG ": %s:%d: ", plan_path, line);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(2);
}

/* ------------------------------------------------------------------ the plan */
enum { P_REAL, P_INTEGER, P_BOOLEAN, P_STRING };

typedef struct {
    int kind, line;
    fmi2ValueReference vr;
    fmi2Real r;
    fmi2Integer i;
    fmi2Boolean b;
    char *s;
    const char *text; /* the value as written, for messages */
} Parameter;

typedef struct Component {
    char *name, *folder, *mi, *guid;
    int line;
    Parameter *params;
    size_t n_params, cap_params;
    fmi2ValueReference *direct_out, *direct_in; /* outputs with direct feedthrough, their inputs */
    size_t n_direct_out, cap_direct_out, n_direct_in, cap_direct_in;
    Library lib;
    fmi2Component inst;
    fmi2CallbackFunctions callbacks;
    int worst_logged, initialized;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2SetRealTYPE *SetReal;
    fmi2GetRealTYPE *GetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2DoStepTYPE *DoStep;
} Component;

typedef struct {
    size_t src, dst;
    fmi2ValueReference svr, dvr;
    double factor, offset;
    int line;
} Link;

typedef struct {
    char *label; /* column or bound label */
    size_t comp;
    fmi2ValueReference vr;
    double factor, offset, low, high;
    size_t slot;
} Probe;

static Component *comps;
static size_t n_comps, cap_comps;
static Link *links;
static size_t n_links, cap_links;
static Probe *records, *bounds;
static size_t n_records, cap_records, n_bounds, cap_bounds;
static int jacobi = 0, verbose = 0;
static double t_start = 0.0, h = 0.0, t_stop = 0.0;
static long long h_num, h_den, s_num = 0, s_den = 1, e_num, e_den; /* step, start, stop */
static int have_step = 0, have_stop = 0, have_start = 0, have_algorithm = 0, stop_line = 0;
static const char *step_text = "", *start_text = "0", *stop_text = ""; /* as written, for messages */
static long long n_steps, time_a, time_b, time_c; /* t_k = (a + k b) / c */
static cstep_system sys; /* the bound system: its component i is comps[i] */

/* %XX decoding in place; 0 on a malformed escape */
static int percent_decode(char *s) {
    char *w = s;
    for (char *r = s; *r; r++) {
        if (*r != '%') {
            *w++ = *r;
            continue;
        }
        int v = 0;
        for (int j = 1; j <= 2; j++) {
            char ch = r[j];
            int d = (ch >= '0' && ch <= '9') ? ch - '0' : (ch >= 'a' && ch <= 'f') ? ch - 'a' + 10
                  : (ch >= 'A' && ch <= 'F') ? ch - 'A' + 10 : -1;
            if (d < 0) return 0;
            v = v * 16 + d;
        }
        if (v == 0) return 0; /* no NUL inside a C string */
        *w++ = (char)v;
        r += 2;
    }
    *w = 0;
    return 1;
}

static double real_token(const char *s, const char *what) {
    char *end;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || *end || errno == ERANGE)
        plan_error(current_line, "%s: expected a number, got '%s'", what, s);
    return x;
}

static double finite_token(const char *s, const char *what) {
    double x = real_token(s, what);
    if (!isfinite(x)) plan_error(current_line, "%s: expected a finite number, got '%s'", what, s);
    return x;
}

static fmi2ValueReference vr_token(const char *s, const char *what) {
    char *end;
    errno = 0;
    unsigned long long v = strtoull(s, &end, 10);
    if (end == s || *end || errno || s[0] == '-' || v > 0xFFFFFFFFULL)
        plan_error(current_line, "%s: expected a value reference (0 to 4294967295), got '%s'", what, s);
    return (fmi2ValueReference)v;
}

static size_t comp_token(const char *name, const char *what) {
    for (size_t i = 0; i < n_comps; i++)
        if (!strcmp(comps[i].name, name)) return i;
    plan_error(current_line, "%s: no component '%s' declared above", what, name);
    return 0;
}

static int mul_ok(long long a, long long b, long long *r) {
    if (a != 0 && (b > LLONG_MAX / llabs(a) || b < -(LLONG_MAX / llabs(a)))) return 0;
    *r = a * b;
    return 1;
}

static long long gcd(long long a, long long b) {
    a = llabs(a), b = llabs(b);
    while (b) {
        long long t = a % b;
        a = b, b = t;
    }
    return a ? a : 1;
}

/* "N/D" or a decimal "[-]digits[.digits][e[+-]digits]" as an exact fraction; 0 if not one or too fine */
static int rational_token(const char *s, long long *num, long long *den) {
    const char *p = s;
    long long n = 0, d = 1;
    int neg = 0, digits = 0, frac = 0;
    if (strchr(s, '/')) {
        char *end;
        errno = 0;
        n = strtoll(s, &end, 10);
        if (end == s || *end != '/' || errno) return 0;
        const char *q = end + 1;
        d = strtoll(q, &end, 10);
        if (end == q || *end || errno || d <= 0) return 0;
    } else {
        if (*p == '-' || *p == '+') neg = (*p++ == '-');
        for (; *p; p++) {
            if (*p >= '0' && *p <= '9') {
                if (!mul_ok(n, 10, &n) || n > LLONG_MAX - (*p - '0')) return 0;
                n += *p - '0';
                digits++;
                if (frac) {
                    if (!mul_ok(d, 10, &d)) return 0;
                }
            } else if (*p == '.' && !frac) {
                frac = 1;
            } else {
                break;
            }
        }
        if (!digits) return 0;
        if (*p == 'e' || *p == 'E') {
            char *end;
            long e = strtol(p + 1, &end, 10);
            if (end == p + 1 || *end || e > 18 || e < -18) return 0;
            for (; e > 0; e--)
                if (!mul_ok(n, 10, &n)) return 0;
            for (; e < 0; e++)
                if (!mul_ok(d, 10, &d)) return 0;
        } else if (*p) {
            return 0;
        }
        if (neg) n = -n;
    }
    long long g = gcd(n, d);
    *num = n / g;
    *den = d / g;
    return 1;
}

/* the time base: steps from start to stop (whole), t_k = (a + k b) / c exactly as
 * system/engine/timebase.py computes it (both sides one correctly rounded division) */
static void time_base(void) {
    long long x, y, z, diff, n, d;
    if (!mul_ok(e_num, s_den, &x) || !mul_ok(s_num, e_den, &y) || !mul_ok(e_den, s_den, &z))
        plan_error(stop_line, "start and stop times too finely divided for the time base");
    diff = x - y; /* (stop - start) = diff / z */
    if (!mul_ok(diff, h_den, &n) || !mul_ok(z, h_num, &d))
        plan_error(stop_line, "stop time and step too finely divided for the time base");
    if (d < 0) n = -n, d = -d;
    if (n < 0 || n % d != 0)
        plan_error(stop_line, "stop time %s s is not a whole number of %s s steps from %s s", stop_text, step_text,
                   start_text);
    n_steps = n / d;
    if (!mul_ok(s_num, h_den, &time_a) || !mul_ok(h_num, s_den, &time_b) ||
        !mul_ok(s_den, h_den, &time_c))
        plan_error(stop_line, "start time and step too finely divided for the time base");
    if (!cstep_time_exact(n_steps, time_a, time_b, time_c))
        plan_error(stop_line, "%lld steps of %lld/%lld s: the time base needs integers beyond 2^53", n_steps, h_num,
                   h_den);
}

static int contains(const fmi2ValueReference *v, size_t n, fmi2ValueReference x) {
    for (size_t i = 0; i < n; i++)
        if (v[i] == x) return 1;
    return 0;
}

static void parse_statement(char **tok, size_t nt, int *seen_header) {
    const char *kw = tok[0];
    char what[160];
    snprintf(what, sizeof what, "'%s'", kw);
#define NEED(lo, hi, usage)                                                                     \
    if (nt < (lo) || nt > (hi)) plan_error(current_line, "'%s' takes " usage " (%zu given)", kw, nt - 1)
    if (!*seen_header) {
        if (strcmp(kw, "fmi2-plan") || nt != 2 || strcmp(tok[1], "1"))
            plan_error(current_line, "expected the header 'fmi2-plan 1' as the first statement");
        *seen_header = 1;
        return;
    }
    for (size_t i = 1; i < nt; i++)
        if (!strcmp(tok[i], "\"\""))
            tok[i][0] = 0; /* "" is the empty text */
        else if (!percent_decode(tok[i]))
            plan_error(current_line, "token %zu: malformed %%XX escape in '%s'", i, tok[i]);
    if (!strcmp(kw, "step")) {
        NEED(2, 3, "VALUE [N/D]");
        if (have_step) plan_error(current_line, "'step' given twice");
        h = finite_token(tok[1], "step");
        if (!rational_token(nt == 3 ? tok[2] : tok[1], &h_num, &h_den) || h_num <= 0 || !(h > 0))
            plan_error(current_line, "step: expected a positive decimal number or fraction N/D, got '%s'",
                       nt == 3 ? tok[2] : tok[1]);
        if (fabs((double)h_num / (double)h_den - h) > 1e-9 * h) /* our rule: the fraction is VALUE's */
            plan_error(current_line, "step: the fraction %s is not the step %s", tok[2], tok[1]);
        have_step = 1;
        step_text = xstrdup(tok[1]);
    } else if (!strcmp(kw, "start") || !strcmp(kw, "stop")) {
        int is_stop = kw[1] == 't' && kw[2] == 'o';
        NEED(2, 2, "one decimal number");
        if (is_stop ? have_stop : have_start) plan_error(current_line, "'%s' given twice", kw);
        double x = finite_token(tok[1], kw);
        if (!rational_token(tok[1], is_stop ? &e_num : &s_num, is_stop ? &e_den : &s_den))
            plan_error(current_line, "%s: expected a decimal number, got '%s'", kw, tok[1]);
        if (is_stop)
            t_stop = x, have_stop = 1, stop_line = current_line, stop_text = xstrdup(tok[1]);
        else
            t_start = x, have_start = 1, start_text = xstrdup(tok[1]);
    } else if (!strcmp(kw, "algorithm")) {
        NEED(2, 2, "gauss-seidel or jacobi");
        if (have_algorithm) plan_error(current_line, "'algorithm' given twice");
        if (!strcmp(tok[1], "jacobi"))
            jacobi = 1;
        else if (strcmp(tok[1], "gauss-seidel"))
            plan_error(current_line, "algorithm: expected gauss-seidel or jacobi, got '%s'", tok[1]);
        have_algorithm = 1;
    } else if (!strcmp(kw, "component")) {
        NEED(5, 5, "NAME FOLDER MODEL_IDENTIFIER GUID");
        for (size_t i = 0; i < n_comps; i++)
            if (!strcmp(comps[i].name, tok[1]))
                plan_error(current_line, "component '%s' declared twice (first on line %d)", tok[1], comps[i].line);
        if (!tok[1][0] || !tok[3][0]) plan_error(current_line, "component: empty name or model identifier");
        comps = xgrow(comps, &cap_comps, n_comps + 1, sizeof *comps);
        Component *c = &comps[n_comps++];
        c->name = xstrdup(tok[1]);
        c->folder = xstrdup(tok[2]);
        c->mi = xstrdup(tok[3]);
        c->guid = xstrdup(tok[4]);
        c->line = current_line;
    } else if (!strcmp(kw, "parameter")) {
        NEED(5, 5, "COMPONENT TYPE VR VALUE");
        Component *c = &comps[comp_token(tok[1], "parameter")];
        c->params = xgrow(c->params, &c->cap_params, c->n_params + 1, sizeof *c->params);
        Parameter *p = &c->params[c->n_params++];
        p->line = current_line;
        p->vr = vr_token(tok[3], "parameter");
        p->text = xstrdup(tok[4]);
        snprintf(what, sizeof what, "parameter %s vr %s", c->name, tok[3]);
        if (!strcmp(tok[2], "Real")) {
            p->kind = P_REAL;
            p->r = finite_token(tok[4], what);
        } else if (!strcmp(tok[2], "Integer") || !strcmp(tok[2], "Enumeration")) {
            char *end;
            errno = 0;
            long v = strtol(tok[4], &end, 10);
            if (end == tok[4] || *end || errno || v < INT_MIN || v > INT_MAX)
                plan_error(current_line, "%s: expected a 32-bit integer, got '%s'", what, tok[4]);
            p->kind = P_INTEGER;
            p->i = (fmi2Integer)v;
        } else if (!strcmp(tok[2], "Boolean")) {
            p->kind = P_BOOLEAN;
            if (!strcmp(tok[4], "true") || !strcmp(tok[4], "1"))
                p->b = fmi2True;
            else if (!strcmp(tok[4], "false") || !strcmp(tok[4], "0"))
                p->b = fmi2False;
            else
                plan_error(current_line, "%s: expected true or false, got '%s'", what, tok[4]);
        } else if (!strcmp(tok[2], "String")) {
            p->kind = P_STRING;
            p->s = xstrdup(tok[4]);
        } else {
            plan_error(current_line, "parameter: type '%s' is not one of Real, Integer, Boolean, String, "
                                     "Enumeration", tok[2]);
        }
    } else if (!strcmp(kw, "feedthrough")) {
        NEED(4, (size_t)-1, "COMPONENT OUT_VR IN_VR...");
        Component *c = &comps[comp_token(tok[1], "feedthrough")];
        fmi2ValueReference out = vr_token(tok[2], "feedthrough output");
        if (!contains(c->direct_out, c->n_direct_out, out)) {
            c->direct_out = xgrow(c->direct_out, &c->cap_direct_out, c->n_direct_out + 1, sizeof(fmi2ValueReference));
            c->direct_out[c->n_direct_out++] = out;
        }
        for (size_t i = 3; i < nt; i++) {
            fmi2ValueReference in = vr_token(tok[i], "feedthrough input");
            if (!contains(c->direct_in, c->n_direct_in, in)) {
                c->direct_in = xgrow(c->direct_in, &c->cap_direct_in, c->n_direct_in + 1, sizeof(fmi2ValueReference));
                c->direct_in[c->n_direct_in++] = in;
            }
        }
    } else if (!strcmp(kw, "connect")) {
        if (nt != 5 && nt != 7) plan_error(current_line, "'connect' takes SRC SRC_VR DST DST_VR [FACTOR OFFSET]");
        Link ln;
        ln.src = comp_token(tok[1], "connect");
        ln.svr = vr_token(tok[2], "connect source");
        ln.dst = comp_token(tok[3], "connect");
        ln.dvr = vr_token(tok[4], "connect target");
        ln.factor = nt == 7 ? finite_token(tok[5], "connect factor") : 1.0;
        ln.offset = nt == 7 ? finite_token(tok[6], "connect offset") : 0.0;
        ln.line = current_line;
        for (size_t i = 0; i < n_links; i++)
            if (links[i].dst == ln.dst && links[i].dvr == ln.dvr)
                plan_error(current_line, "input %s vr %u is driven twice (first on line %d)", comps[ln.dst].name,
                           (unsigned)ln.dvr, links[i].line);
        links = xgrow(links, &cap_links, n_links + 1, sizeof *links);
        links[n_links++] = ln;
    } else if (!strcmp(kw, "record") || !strcmp(kw, "bound")) {
        int is_bound = kw[0] == 'b';
        size_t base = is_bound ? 6 : 4;
        if (nt != base && nt != base + 2)
            plan_error(current_line, is_bound ? "'bound' takes LABEL COMPONENT VR LOW HIGH [FACTOR OFFSET]"
                                              : "'record' takes COLUMN COMPONENT VR [FACTOR OFFSET]");
        Probe p;
        memset(&p, 0, sizeof p);
        p.label = xstrdup(tok[1]);
        p.comp = comp_token(tok[2], kw);
        p.vr = vr_token(tok[3], kw);
        if (is_bound) {
            p.low = real_token(tok[4], "bound low");
            p.high = real_token(tok[5], "bound high");
            if (!(p.low <= p.high)) plan_error(current_line, "bound %s: low %s is above high %s", p.label, tok[4], tok[5]);
        }
        p.factor = nt == base + 2 ? finite_token(tok[base], "factor") : 1.0;
        p.offset = nt == base + 2 ? finite_token(tok[base + 1], "offset") : 0.0;
        if (is_bound) {
            bounds = xgrow(bounds, &cap_bounds, n_bounds + 1, sizeof *bounds);
            bounds[n_bounds++] = p;
        } else {
            for (size_t i = 0; i < n_records; i++)
                if (!strcmp(records[i].label, p.label)) plan_error(current_line, "column '%s' recorded twice", p.label);
            if (strchr(p.label, ',') || strchr(p.label, '\n') || strchr(p.label, '\r') || strchr(p.label, '"'))
                plan_error(current_line, "column '%s': a CSV header name cannot hold ',', '\"' or a line break", p.label);
            records = xgrow(records, &cap_records, n_records + 1, sizeof *records);
            records[n_records++] = p;
        }
    } else {
        plan_error(current_line, "unknown statement '%s' (expected step, start, stop, algorithm, component, "
                                 "parameter, feedthrough, connect, record, bound)", kw);
    }
#undef NEED
}

static void read_plan(const char *path) {
    FILE *fh = fopen(path, "rb");
    if (!fh) {
        fprintf(stderr, PROG ": %s: cannot open the plan: %s\n", path, strerror(errno));
        exit(2);
    }
    char *buf = NULL;
    size_t cap = 0;
    char **tok = NULL;
    size_t cap_tok = 0;
    int seen_header = 0;
    for (;;) {
        size_t len = 0;
        int ch;
        while ((ch = fgetc(fh)) != EOF && ch != '\n') {
            buf = xgrow(buf, &cap, len + 2, 1);
            buf[len++] = (char)ch;
        }
        if (ch == EOF && len == 0) break;
        current_line++;
        buf = xgrow(buf, &cap, len + 1, 1);
        buf[len] = 0;
        if (len && buf[len - 1] == '\r') buf[--len] = 0;
        for (size_t i = 0; i < len; i++)
            if (buf[i] == 0) plan_error(current_line, "NUL byte in the plan");
        size_t nt = 0;
        for (char *p = strtok(buf, " \t"); p; p = strtok(NULL, " \t")) {
            if (p[0] == '#') break;
            tok = xgrow(tok, &cap_tok, nt + 1, sizeof *tok);
            tok[nt++] = p;
        }
        if (nt) parse_statement(tok, nt, &seen_header);
        if (ch == EOF) break;
    }
    fclose(fh);
    free(buf);
    free(tok);
    if (!seen_header) plan_error(current_line, "empty plan: expected 'fmi2-plan 1'");
    if (!have_step) plan_error(current_line, "no 'step' statement");
    if (!have_stop) plan_error(current_line, "no 'stop' statement");
    if (!n_comps) plan_error(current_line, "no 'component' statement");
}

/* ------------------------------------------------------------------ the schedule */
static int is_direct_out(const Component *c, fmi2ValueReference vr) {
    return contains(c->direct_out, c->n_direct_out, vr);
}

static int is_direct_in(const Component *c, fmi2ValueReference vr) {
    return contains(c->direct_in, c->n_direct_in, vr);
}

typedef struct {
    size_t comp;
    fmi2ValueReference vr;
} Key;

/* Slots for every link source, then every record, then every bound (system/engine/recording.py
 * layout); per component the outputs read in the direct phase (Gauss-Seidel) and after the step. */
static void plan_schedule(void) {
    Key *wanted = NULL;
    size_t n_wanted = 0, cap_wanted = 0;
    size_t total = n_links + n_records + n_bounds;
    for (size_t i = 0; i < total; i++) {
        Key k;
        if (i < n_links)
            k.comp = links[i].src, k.vr = links[i].svr;
        else if (i < n_links + n_records)
            k.comp = records[i - n_links].comp, k.vr = records[i - n_links].vr;
        else
            k.comp = bounds[i - n_links - n_records].comp, k.vr = bounds[i - n_links - n_records].vr;
        int dup = 0;
        for (size_t j = 0; j < n_wanted && !dup; j++) dup = wanted[j].comp == k.comp && wanted[j].vr == k.vr;
        if (!dup) {
            wanted = xgrow(wanted, &cap_wanted, n_wanted + 1, sizeof *wanted);
            wanted[n_wanted++] = k;
        }
    }
    size_t *slot_of = xmalloc(n_wanted * sizeof *slot_of), n_slots = 0;
    need(cstep_table(&sys, n_wanted)); /* a slot each */
    for (size_t c = 0; c < n_comps; c++)
        if (!cstep_add_component(&sys)) need(CSTEP_NO_ROOM);
    for (int phase = 0; phase < 2; phase++)
        for (size_t c = 0; c < n_comps; c++)
            for (size_t j = 0; j < n_wanted; j++) {
                if (wanted[j].comp != c) continue;
                int direct = !jacobi && is_direct_out(&comps[c], wanted[j].vr);
                if (direct != (phase == 0)) continue;
                slot_of[j] = n_slots++; /* a component's outputs of a phase: consecutive slots */
                need(cstep_add_output(&sys, direct ? &sys.comps[c].direct_out : &sys.comps[c].step_out, wanted[j].vr,
                                     slot_of[j]));
            }
#define SLOT(comp_, vr_, out_)                                                               \
    do {                                                                                     \
        for (size_t j = 0; j < n_wanted; j++)                                                \
            if (wanted[j].comp == (comp_) && wanted[j].vr == (vr_)) (out_) = slot_of[j];     \
    } while (0)
    for (size_t d = 0; d < n_comps; d++) /* inputs per target, in link order */
        for (size_t i = 0; i < n_links; i++) {
            Link *ln = &links[i];
            if (ln->dst != d) continue;
            size_t s = 0;
            SLOT(ln->src, ln->svr, s);
            int direct = !jacobi && is_direct_in(&comps[d], ln->dvr);
            need(cstep_add_input(&sys, direct ? &sys.comps[d].direct_in : &sys.comps[d].held_in, ln->dvr, s, ln->factor,
                                 ln->offset));
            if (!jacobi && direct && is_direct_out(&comps[ln->src], ln->svr) && ln->src >= d)
                plan_error(ln->line, "%s reads an output of %s that depends directly on %s's inputs: the "
                                     "component line of %s must come first (Gauss-Seidel order; an algebraic "
                                     "loop cannot be ordered)", comps[d].name, comps[ln->src].name,
                           comps[ln->src].name, comps[ln->src].name);
        }
    for (size_t i = 0; i < n_records; i++) {
        Probe *p = &records[i];
        SLOT(p->comp, p->vr, p->slot);
        need(cstep_add_record(&sys, p->slot, p->factor, p->offset));
    }
    for (size_t i = 0; i < n_bounds; i++) {
        Probe *b = &bounds[i];
        SLOT(b->comp, b->vr, b->slot);
        need(cstep_add_bound(&sys, b->slot, b->low, b->high, b->factor, b->offset));
    }
#undef SLOT
    free(wanted);
    free(slot_of);
}

/* ------------------------------------------------------------------ loading */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    static const char *names[] = {"ok", "warning", "discard", "error", "fatal", "pending"};
    Component *c = (Component *)env;
    if (c && (int)status > c->worst_logged) c->worst_logged = (int)status;
    if (status < fmi2Warning && !verbose) return;
    va_list ap;
    fprintf(stderr, "[%s] %s (%s): ", ((int)status >= 0 && (int)status <= 5) ? names[status] : "?",
            instance ? instance : "?", category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message ? message : "", ap); /* FMI 2.0: message is a printf format */
    va_end(ap);
    fputc('\n', stderr);
}

static char *join(const char *a, const char *b, const char *c) {
    size_t n = strlen(a) + strlen(b) + strlen(c) + 1;
    char *s = xmalloc(n);
    snprintf(s, n, "%s%s%s", a, b, c);
    return s;
}

static int is_absolute(const char *p) {
    return p[0] == '/' || p[0] == '\\' || (p[0] && p[1] == ':');
}

/* the folder's absolute path, or NULL */
static char *absolute(const char *path) {
#ifdef _WIN32
    DWORD n = GetFullPathNameA(path, 0, NULL, NULL);
    if (!n) return NULL;
    char *out = xmalloc(n + 1);
    if (!GetFullPathNameA(path, n + 1, out, NULL)) return NULL;
    return out;
#else
    char *r = realpath(path, NULL);
    if (!r) return NULL;
    char *out = xstrdup(r);
    free(r);
    return out;
#endif
}

/* RFC 8089 file URI of an absolute path, bytes outside RFC 3986's unreserved set and '/' ':'
 * percent-encoded (file:///C:/x on Windows) */
static char *file_uri(const char *abs) {
    static const char hex[] = "0123456789ABCDEF";
    char *out = xmalloc(3 * strlen(abs) + 16), *w = out;
    w += sprintf(w, "file://%s", (abs[0] == '/' || abs[0] == '\\') ? "" : "/");
    for (const unsigned char *p = (const unsigned char *)abs; *p; p++) {
        unsigned char ch = *p == '\\' ? '/' : *p;
        if ((ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') ||
            strchr("-._~/:", ch)) {
            *w++ = (char)ch;
        } else {
            *w++ = '%', *w++ = hex[ch >> 4], *w++ = hex[ch & 15];
        }
    }
    *w = 0;
    return out;
}

static char *plan_dir;
static char **resource_uris;

typedef void (*Function)(void);

#ifdef _WIN32
static Function find_symbol(Library lib, const char *name) { return (Function)GetProcAddress(lib, name); }
#else
static Function find_symbol(Library lib, const char *name) {
    void *p = dlsym(lib, name);
    Function f;
    memcpy(&f, &p, sizeof f); /* POSIX: a dlsym result converts to a function pointer */
    return f;
}
#endif

#define SYMBOL(c, field, fn)                                                                    \
    do {                                                                                        \
        (c)->field = (fn##TYPE *)find_symbol((c)->lib, #fn);                                    \
        if (!(c)->field) plan_error((c)->line, "component %s: %s has no symbol %s", (c)->name, lib, #fn); \
    } while (0)

static void load(Component *c, size_t index) {
    char *folder = is_absolute(c->folder) ? xstrdup(c->folder) : join(plan_dir, "/", c->folder);
    char *abs = absolute(folder);
    if (!abs) plan_error(c->line, "component %s: folder %s not found", c->name, folder);
    char *md = join(abs, "/", "modelDescription.xml");
    FILE *probe = fopen(md, "rb");
    if (!probe) plan_error(c->line, "component %s: %s has no modelDescription.xml (expected an unzipped FMU)",
                           c->name, abs);
    fclose(probe);
    char *name = join(c->mi, LIB_SUFFIX, "");
    char *lib = join(abs, "/binaries/" PLATFORM_DIR "/", name);
#ifdef _WIN32
    for (char *q = lib; *q; q++)
        if (*q == '/') *q = '\\';
    /* the FMU's own binaries folder first when its DLL needs others beside it */
    c->lib = LoadLibraryExA(lib, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!c->lib) plan_error(c->line, "component %s: cannot load %s (LoadLibrary error %lu)", c->name, lib,
                            (unsigned long)GetLastError());
#else
    c->lib = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (!c->lib) plan_error(c->line, "component %s: cannot load %s: %s", c->name, lib, dlerror());
#endif
    fmi2GetTypesPlatformTYPE *types;
    fmi2GetVersionTYPE *version;
    types = (fmi2GetTypesPlatformTYPE *)find_symbol(c->lib, "fmi2GetTypesPlatform");
    version = (fmi2GetVersionTYPE *)find_symbol(c->lib, "fmi2GetVersion");
    if (!types || !version) plan_error(c->line, "component %s: %s is not an FMI 2.0 library", c->name, lib);
    if (strcmp(version(), fmi2Version) || strcmp(types(), fmi2TypesPlatform))
        plan_error(c->line, "component %s: %s is FMI '%s' with types platform '%s'; expected FMI %s, '%s'", c->name,
                   lib, version(), types(), fmi2Version, fmi2TypesPlatform);
    SYMBOL(c, Instantiate, fmi2Instantiate);
    SYMBOL(c, FreeInstance, fmi2FreeInstance);
    SYMBOL(c, SetupExperiment, fmi2SetupExperiment);
    SYMBOL(c, EnterInitializationMode, fmi2EnterInitializationMode);
    SYMBOL(c, ExitInitializationMode, fmi2ExitInitializationMode);
    SYMBOL(c, Terminate, fmi2Terminate);
    SYMBOL(c, SetReal, fmi2SetReal);
    SYMBOL(c, GetReal, fmi2GetReal);
    SYMBOL(c, SetInteger, fmi2SetInteger);
    SYMBOL(c, SetBoolean, fmi2SetBoolean);
    SYMBOL(c, SetString, fmi2SetString);
    SYMBOL(c, DoStep, fmi2DoStep);
    char *res = join(abs, "/", "resources");
    resource_uris[index] = file_uri(res);
    free(res), free(folder), free(abs), free(md), free(name), free(lib);
}

/* ------------------------------------------------------------------ running */
static FILE *out;
static char *out_part;

static void free_all(void) {
    for (size_t i = 0; i < n_comps; i++) {
        Component *c = &comps[i];
        if (!c->inst) continue;
        if (c->initialized) c->Terminate(c->inst);
        c->FreeInstance(c->inst);
        c->inst = NULL;
        c->initialized = 0;
    }
}

/* the end of a failed run: the message, every instance freed, no partial output file */
static void quit(const char *fmt, ...) {
    va_list ap;
    fflush(out);
    fputs(PROG ": ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    free_all();
    if (out_part) fclose(out), remove(out_part);
    exit(1);
}

static void fail(const Component *c, const char *what, double t, int status) {
    if (status >= 0) quit("component %s: %s failed at t = %.17g s (status %d)", c->name, what, t, status);
    quit("component %s: %s failed at t = %.17g s", c->name, what, t);
}

static void diverged(const char *text, double t) { quit("divergence at t = %.17g s: %s", t, text); }

/* the row the core refused at t: which values are not finite, or which bound was left */
static void diverged_row(double t) {
    double *row = xmalloc((n_records + 1) * sizeof *row);
    char text[1024] = "non-finite value in";
    size_t shown = 0;
    cstep_row(&sys, t, row);
    for (size_t j = 1; j <= n_records && shown < 6; j++)
        if (!isfinite(row[j])) {
            size_t len = strlen(text);
            snprintf(text + len, sizeof text - len, "%s %.100s", shown++ ? "," : "", records[j - 1].label);
        }
    if (shown || !isfinite(row[0])) diverged(text, t);
    for (size_t j = 0; j < n_bounds; j++) {
        Probe *b = &bounds[j];
        double x = sys.table[b->slot] * b->factor + b->offset;
        if (!(b->low <= x && x <= b->high)) {
            snprintf(text, sizeof text, "%.200s = %.17g is outside its bounds [%.17g, %.17g]", b->label, x, b->low,
                     b->high);
            diverged(text, t);
        }
    }
    diverged("a row the stepping core refused", t);
}

/* what ended the initial exchange (initial) or the run early, as our master reports it */
static void failed(cstep_result r, int initial) {
    static const char *call[] = {"fmi2SetReal", "fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2GetReal"};
    double t = initial ? t_start : cstep_time(r.k, time_a, time_b, time_c);
    if (r.code == CSTEP_DONE) return;
    if (r.code == CSTEP_CALL_FAILED)
        fail(&comps[r.index], call[r.kind], r.kind == CSTEP_STEP_GET && !initial ? t + h : t, r.status);
    if (r.code == CSTEP_ROW_CHECK) diverged_row(t);
    quit("%s at t = %.17g s", r.code == CSTEP_NO_MEMORY ? "out of memory" : "the stepping core stopped unexpectedly", t);
}

static void apply_parameters(Component *c) {
    for (size_t i = 0; i < c->n_params; i++) {
        Parameter *p = &c->params[i];
        fmi2Status st;
        if (p->kind == P_REAL)
            st = c->SetReal(c->inst, &p->vr, 1, &p->r);
        else if (p->kind == P_INTEGER)
            st = c->SetInteger(c->inst, &p->vr, 1, &p->i);
        else if (p->kind == P_BOOLEAN)
            st = c->SetBoolean(c->inst, &p->vr, 1, &p->b);
        else {
            fmi2String s = p->s;
            st = c->SetString(c->inst, &p->vr, 1, &s);
        }
        if (st > fmi2Warning) {
            char what[512];
            snprintf(what, sizeof what, "setting parameter vr %u = %.400s (plan line %d)", (unsigned)p->vr, p->text,
                     p->line);
            fail(c, what, t_start, st);
        }
    }
}

static void initialise(void) {
    for (size_t i = 0; i < n_comps; i++) {
        Component *c = &comps[i];
        c->callbacks.logger = logger;
        c->callbacks.allocateMemory = calloc;
        c->callbacks.freeMemory = free;
        c->callbacks.stepFinished = NULL;
        c->callbacks.componentEnvironment = c;
        c->inst = c->Instantiate(c->name, fmi2CoSimulation, c->guid, resource_uris[i], &c->callbacks, fmi2False,
                                 fmi2True);
        if (!c->inst) fail(c, "fmi2Instantiate", t_start, -1);
        cstep_component *b = &sys.comps[i];
        b->inst = c->inst;
        b->set = (cstep_fn)c->SetReal, b->get = (cstep_fn)c->GetReal, b->do_step = (cstep_fn)c->DoStep;
    }
    for (size_t i = 0; i < n_comps; i++) {
        Component *c = &comps[i];
        fmi2Status st = c->SetupExperiment(c->inst, fmi2False, 0.0, t_start, fmi2True, t_stop);
        if (st > fmi2Warning) fail(c, "fmi2SetupExperiment", t_start, st);
        st = c->EnterInitializationMode(c->inst);
        if (st > fmi2Warning) fail(c, "fmi2EnterInitializationMode", t_start, st);
        apply_parameters(c);
    }
    /* initial values (algorithms.py GaussSeidel/Jacobi.initial_values) */
    failed(cstep_initial(&sys, jacobi ? n_comps : 0), 1);
    for (size_t i = 0; i < n_comps; i++) {
        Component *c = &comps[i];
        fmi2Status st = c->ExitInitializationMode(c->inst);
        if (st > fmi2Warning) fail(c, "fmi2ExitInitializationMode", t_start, st);
        c->initialized = 1;
        if (c->worst_logged >= fmi2Error) fail(c, "initialisation (an error was logged)", t_start, -1);
        int got = sys.comps[i].step_out.n ? cstep_get(&sys.comps[i], &sys.comps[i].step_out, sys.table) : fmi2OK;
        if (got > fmi2Warning) fail(c, "fmi2GetReal", t_start, got);
    }
}

static int csv_rows(void *ctx, const double *rows, size_t n_rows, size_t n_cols) {
    (void)ctx; /* a failed write shows in the final fflush */
    for (size_t i = 0; i < n_rows; i++, rows += n_cols) {
        fprintf(out, "%.17g", rows[0]);
        for (size_t j = 1; j < n_cols; j++) fprintf(out, ",%.17g", rows[j]);
        fputc('\n', out);
    }
    return 0;
}

static void communication_loop(void) {
    fputs("time", out);
    for (size_t j = 0; j < n_records; j++) fprintf(out, ",%s", records[j].label);
    fputc('\n', out);
    cstep_callbacks cb = {NULL, BLOCK_ROWS, csv_rows, NULL, NULL, NULL};
    failed(cstep_run(&sys, n_steps, h, time_a, time_b, time_c, &cb), 0);
}

int main(int argc, char **argv) {
    const char *path = NULL, *output = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--output") && i + 1 < argc)
            output = argv[++i];
        else if (!strcmp(argv[i], "--verbose"))
            verbose = 1;
        else if (argv[i][0] != '-' && !path)
            path = argv[i];
        else {
            fprintf(stderr, "usage: %s PLAN [--output FILE] [--verbose]\n", PROG);
            return 2;
        }
    }
    if (!path) {
        fprintf(stderr, "usage: %s PLAN [--output FILE] [--verbose]\n", PROG);
        return 2;
    }
    plan_path = path;
    read_plan(path);
    time_base();
    plan_schedule();
    plan_dir = xstrdup(path);
    char *slash = NULL;
    for (char *q = plan_dir; *q; q++)
        if (*q == '/' || *q == '\\') slash = q;
    if (slash)
        *slash = 0;
    else
        strcpy(plan_dir, ".");
    resource_uris = xmalloc(n_comps * sizeof *resource_uris);
    for (size_t i = 0; i < n_comps; i++) load(&comps[i], i);
    if (output) {
        out_part = join(output, ".part", "");
        out = fopen(out_part, "wb");
        if (!out) {
            fprintf(stderr, PROG ": %s: cannot write: %s\n", out_part, strerror(errno));
            return 2;
        }
    } else {
#ifdef _WIN32
        _setmode(_fileno(stdout), _O_BINARY); /* LF line ends, as on Linux */
#endif
        out = stdout;
    }
    static char buffer[1 << 16];
    setvbuf(out, buffer, _IOFBF, sizeof buffer);
    clock_t c0 = clock();
    initialise();
    communication_loop();
    double seconds = (double)(clock() - c0) / CLOCKS_PER_SEC;
    free_all();
    if (fflush(out) != 0 || (out_part && fclose(out) != 0)) {
        fprintf(stderr, PROG ": writing the results failed: %s\n", strerror(errno));
        return 1;
    }
    if (out_part) {
        remove(output); /* Windows' rename does not replace */
        if (rename(out_part, output) != 0) {
            fprintf(stderr, PROG ": cannot rename %s to %s: %s\n", out_part, output, strerror(errno));
            return 1;
        }
    }
    fprintf(stderr, PROG ": %lld steps of %s s, %zu components, %s, %.3f s (clock(): initialisation and steps, "
            "CSV included): done\n", n_steps, step_text, n_comps, jacobi ? "Jacobi" : "Gauss-Seidel", seconds);
    return 0;
}
