/*
 * The FMI-version-independent part of the native glue: instances, logging, get/set by value
 * reference through the generated table, parameter checks, the step, FMU states and the
 * resource URI. fmi2Functions.c and fmi3Functions.c are thin layers over it.
 */
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "native.h"

/* status values shared by FMI 2 and FMI 3 (OK 0, Warning 1, Discard 2, Error 3, Fatal 4) */
#define ST_OK 0
#define ST_WARNING 1
#define ST_ERROR 3

static const char *const MODE_NAMES[] = {"instantiated", "initialization", "step", "terminated",
                                         "error"};

NativeStatus native_message(NativeMessage *msg, NativeStatus status, const char *fmt, ...) {
    va_list ap;
    if (!msg) return status;
    va_start(ap, fmt);
    vsnprintf(msg->text, sizeof msg->text, fmt, ap);
    va_end(ap);
    return status;
}

static char *copy_string(const char *s) {
    size_t n = strlen(s) + 1;
    char *out = (char *)malloc(n);
    if (out) memcpy(out, s, n);
    return out;
}

/* ------------------------------------------------------------------ logging */
static void vlog(NativeInstance *c, int status, const char *category, const char *fmt, va_list ap) {
    char text[1400];
    if (!c || !c->logger) return;
    if (status >= ST_ERROR) {
        /* errors are always reported */
    } else if (!c->log_on) {
        return;
    } else if (status == ST_WARNING && !c->log_warning) {
        return;
    } else if (status == ST_OK && !c->log_calls) {
        return;
    }
    vsnprintf(text, sizeof text, fmt, ap);
    c->logger(c, status, category, text);
}

void native_log(NativeInstance *c, int status, const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, status, category, fmt, ap);
    va_end(ap);
}

int native_error(NativeInstance *c, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c, ST_ERROR, "logStatusError", fmt, ap);
    va_end(ap);
    return NATIVE_ERROR;
}

int native_set_logging(NativeInstance *c, int on, size_t n, const char *const categories[]) {
    size_t i;
    c->log_on = on;
    if (n == 0) {
        c->log_warning = c->log_error = c->log_calls = on ? 1 : 0;
        return NATIVE_OK;
    }
    if (!categories) return native_error(c, "%s: setDebugLogging: categories is NULL", MODEL_IDENTIFIER);
    c->log_warning = c->log_error = c->log_calls = 0;
    for (i = 0; i < n; i++) {
        const char *k = categories[i];
        if (!k) return native_error(c, "%s: setDebugLogging: category %u is NULL", MODEL_IDENTIFIER,
                                    (unsigned)i);
        if (strcmp(k, "logAll") == 0) c->log_warning = c->log_error = c->log_calls = 1;
        else if (strcmp(k, "logStatusWarning") == 0) c->log_warning = 1;
        else if (strcmp(k, "logStatusError") == 0) c->log_error = 1;
        else if (strcmp(k, "logCalls") == 0) c->log_calls = 1;
        else return native_error(c, "%s: setDebugLogging: unknown log category '%s'", MODEL_IDENTIFIER, k);
    }
    return NATIVE_OK;
}

int native_bad_mode(NativeInstance *c, const char *fn) {
    return native_error(c, "%s (%s): %s not allowed in %s mode", MODEL_IDENTIFIER, c->name, fn,
                        MODE_NAMES[c->snap.mode]);
}

/* ------------------------------------------------------------------ instances */
void native_reset(NativeInstance *c) {
    memset(&c->snap, 0, sizeof c->snap);
    native_set_starts(&c->snap.s.v);
    model_reset(&c->snap.s);
    c->snap.mode = MODE_INSTANTIATED;
    c->snap.dirty = 1;
}

NativeInstance *native_new(const char *name, NativeLogger logger, NativeHostLogger host_logger,
                           void *host_env, int logging_on) {
    NativeInstance *c = (NativeInstance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->name = copy_string(name);
    if (!c->name) {
        free(c);
        return NULL;
    }
    c->logger = logger;
    c->host_logger = host_logger;
    c->host_env = host_env;
    c->log_on = logging_on;
    c->log_warning = c->log_error = c->log_calls = logging_on ? 1 : 0;
    native_reset(c);
    return c;
}

void native_free(NativeInstance *c) {
    if (!c) return;
    free(c->name);
    free(c->resource_path);
    free(c);
}

/* ------------------------------------------------------------------ parameters */
static void *field(NativeInstance *c, unsigned vr) {
    return (char *)&c->snap.s.v + NATIVE_VARIABLES[vr].offset;
}

/* the shortest of %.15g..%.17g that reads back as x, as Python's repr would print it */
static const char *shortest(char buf[32], double x) {
    int digits;
    for (digits = 15; digits < 17; digits++) {
        snprintf(buf, 32, "%.*g", digits, x);
        if (strtod(buf, NULL) == x) return buf;
    }
    snprintf(buf, 32, "%.17g", x);
    return buf;
}

/* the declared ranges, as ProjectSlave.p (components/common/fmi.py) checks them */
static int check_declared(NativeInstance *c) {
    unsigned vr;
    for (vr = 0; vr < NATIVE_N_VARIABLES; vr++) {
        const NativeVariable *d = &NATIVE_VARIABLES[vr];
        if (d->causality != NATIVE_PARAMETER) continue;
        if (d->type == NATIVE_REAL) {
            double x = *(double *)field(c, vr);
            char a[32], b[32];
            if (!isfinite(x))
                return native_error(c, "%s (%s): parameter '%s' must be finite, got %g", MODEL_IDENTIFIER,
                                    c->name, d->name, x);
            if (d->has_min && x < d->min)
                return native_error(c, "%s (%s): parameter '%s' = %s is below its minimum %s",
                                    MODEL_IDENTIFIER, c->name, d->name, shortest(a, x), shortest(b, d->min));
            if (d->has_max && x > d->max)
                return native_error(c, "%s (%s): parameter '%s' = %s is above its maximum %s",
                                    MODEL_IDENTIFIER, c->name, d->name, shortest(a, x), shortest(b, d->max));
        } else if (d->type == NATIVE_INTEGER || d->type == NATIVE_ENUMERATION) {
            int32_t k = *(int32_t *)field(c, vr);
            if ((d->has_min && k < d->min) || (d->has_max && k > d->max)) {
                if (d->type == NATIVE_ENUMERATION)
                    return native_error(c, "%s (%s): parameter '%s' = %ld is not an item of its "
                                        "enumeration (1 to %d)", MODEL_IDENTIFIER, c->name, d->name,
                                        (long)k, d->n_items);
                return native_error(c, "%s (%s): parameter '%s' = %ld is outside [%.0f, %.0f]",
                                    MODEL_IDENTIFIER, c->name, d->name, (long)k,
                                    d->has_min ? d->min : -2147483648.0,
                                    d->has_max ? d->max : 2147483647.0);
            }
        }
    }
    return NATIVE_OK;
}

int native_ensure_ready(NativeInstance *c) {
    NativeMessage msg;
    NativeStatus st;
    if (c->snap.ready) return NATIVE_OK;
    if (check_declared(c) != NATIVE_OK) return NATIVE_ERROR;
    msg.text[0] = '\0';
    st = model_check(&c->snap.s, &msg);
    if (st == NATIVE_OK) st = model_initialize(&c->snap.s, &msg);
    if (st >= NATIVE_ERROR)
        return native_error(c, "%s (%s): %s", MODEL_IDENTIFIER, c->name,
                            msg.text[0] ? msg.text : "parameters rejected");
    if (st == NATIVE_WARNING)
        native_log(c, ST_WARNING, "logStatusWarning", "%s (%s): %s", MODEL_IDENTIFIER, c->name, msg.text);
    c->snap.ready = 1;
    c->snap.dirty = 1;
    return NATIVE_OK;
}

static int params_settable(const NativeInstance *c) {
    return c->snap.mode == MODE_INSTANTIATED || c->snap.mode == MODE_INITIALIZATION;
}

/* may vr be written now? logs and returns NATIVE_ERROR if not */
static int check_set(NativeInstance *c, unsigned vr, int type_ok, const char *type, const char *what) {
    const NativeVariable *d;
    if (vr >= NATIVE_N_VARIABLES || !type_ok)
        return native_error(c, "%s (%s): %s: unknown %s value reference %u", MODEL_IDENTIFIER, c->name,
                            what, type, vr);
    d = &NATIVE_VARIABLES[vr];
    if (d->causality == NATIVE_OUTPUT || d->causality == NATIVE_LOCAL)
        return native_error(c, "%s (%s): %s '%s' cannot be set (causality %s)", MODEL_IDENTIFIER, c->name,
                            what, d->name, d->causality == NATIVE_OUTPUT ? "output" : "local");
    if (d->fixed && !params_settable(c))
        return native_error(c, "%s (%s): %s parameter '%s' cannot be set after initialisation",
                            MODEL_IDENTIFIER, c->name, what, d->name);
    return NATIVE_OK;
}

static int set_allowed_now(NativeInstance *c, const char *what) {
    if (c->snap.mode == MODE_TERMINATED || c->snap.mode == MODE_ERROR) return native_bad_mode(c, what);
    return NATIVE_OK;
}

static void after_set(NativeInstance *c, unsigned vr) {
    const NativeVariable *d = &NATIVE_VARIABLES[vr];
    if (d->causality == NATIVE_PARAMETER) c->snap.ready = 0;
    if (d->feedthrough) c->snap.dirty = 1;
}

/* outputs are current before they are read */
static int prepare_outputs(NativeInstance *c, const char *what, unsigned vr) {
    if (!c->snap.ready) {
        if (c->snap.mode == MODE_INSTANTIATED)
            return native_error(c, "%s (%s): %s: output '%s' not available before initialisation mode",
                                MODEL_IDENTIFIER, c->name, what, NATIVE_VARIABLES[vr].name);
        if (native_ensure_ready(c) != NATIVE_OK) return NATIVE_ERROR;
    }
    if (c->snap.dirty) {
        model_outputs(&c->snap.s);
        c->snap.dirty = 0;
    }
    return NATIVE_OK;
}

/* ------------------------------------------------------------------ get / set */
#define NULL_CHECK(what)                                                                        \
    if (n == 0) return NATIVE_OK;                                                               \
    if (!vr || !values)                                                                         \
        return native_error(c, "%s (%s): %s: NULL argument", MODEL_IDENTIFIER, c->name, what)

int native_get_real(NativeInstance *c, const unsigned vr[], size_t n, double values[], const char *what) {
    size_t k;
    NULL_CHECK(what);
    for (k = 0; k < n; k++) {
        unsigned r = vr[k];
#ifdef NATIVE_VR_TIME
        if (r == NATIVE_VR_TIME) {
            values[k] = c->snap.s.time;
            continue;
        }
#endif
        if (r >= NATIVE_N_VARIABLES || NATIVE_VARIABLES[r].type != NATIVE_REAL)
            return native_error(c, "%s (%s): %s: unknown Real value reference %u", MODEL_IDENTIFIER,
                                c->name, what, r);
        if (NATIVE_VARIABLES[r].causality == NATIVE_OUTPUT &&
            (!c->snap.ready || c->snap.dirty) && prepare_outputs(c, what, r) != NATIVE_OK)
            return NATIVE_ERROR;
        values[k] = *(double *)field(c, r);
    }
    return NATIVE_OK;
}

int native_set_real(NativeInstance *c, const unsigned vr[], size_t n, const double values[],
                    const char *what) {
    size_t k;
    NULL_CHECK(what);
    if (set_allowed_now(c, what) != NATIVE_OK) return NATIVE_ERROR;
    for (k = 0; k < n; k++) /* every reference first, so a bad call changes nothing */
        if (check_set(c, vr[k], vr[k] < NATIVE_N_VARIABLES && NATIVE_VARIABLES[vr[k]].type == NATIVE_REAL,
                      "Real", what) != NATIVE_OK)
            return NATIVE_ERROR;
    for (k = 0; k < n; k++) {
        *(double *)field(c, vr[k]) = values[k];
        after_set(c, vr[k]);
    }
    return NATIVE_OK;
}

static int int_kind_ok(unsigned vr, int kinds) {
    NativeType t;
    if (vr >= NATIVE_N_VARIABLES) return 0;
    t = NATIVE_VARIABLES[vr].type;
    return (t == NATIVE_INTEGER && (kinds & NATIVE_KIND_INTEGER)) ||
           (t == NATIVE_ENUMERATION && (kinds & NATIVE_KIND_ENUMERATION));
}

static const char *int_kind_name(int kinds) {
    if (kinds == NATIVE_KIND_INTEGER) return "Integer";
    if (kinds == NATIVE_KIND_ENUMERATION) return "Enumeration";
    return "Integer or Enumeration";
}

int native_get_int(NativeInstance *c, const unsigned vr[], size_t n, void *values, int width, int kinds,
                   const char *what) {
    size_t k;
    NULL_CHECK(what);
    for (k = 0; k < n; k++) {
        unsigned r = vr[k];
        int32_t x;
        if (!int_kind_ok(r, kinds))
            return native_error(c, "%s (%s): %s: unknown %s value reference %u", MODEL_IDENTIFIER,
                                c->name, what, int_kind_name(kinds), r);
        if (NATIVE_VARIABLES[r].causality == NATIVE_OUTPUT &&
            (!c->snap.ready || c->snap.dirty) && prepare_outputs(c, what, r) != NATIVE_OK)
            return NATIVE_ERROR;
        x = *(int32_t *)field(c, r);
        if (width == 64) ((int64_t *)values)[k] = x;
        else ((int32_t *)values)[k] = x;
    }
    return NATIVE_OK;
}

int native_set_int(NativeInstance *c, const unsigned vr[], size_t n, const void *values, int width,
                   int kinds, const char *what) {
    size_t k;
    NULL_CHECK(what);
    if (set_allowed_now(c, what) != NATIVE_OK) return NATIVE_ERROR;
    for (k = 0; k < n; k++) {
        int64_t x = width == 64 ? ((const int64_t *)values)[k] : ((const int32_t *)values)[k];
        const NativeVariable *d;
        if (check_set(c, vr[k], int_kind_ok(vr[k], kinds), int_kind_name(kinds), what) != NATIVE_OK)
            return NATIVE_ERROR;
        d = &NATIVE_VARIABLES[vr[k]];
        if (x < INT32_MIN || x > INT32_MAX)
            return native_error(c, "%s (%s): %s '%s' = %lld does not fit a 32-bit integer",
                                MODEL_IDENTIFIER, c->name, what, d->name, (long long)x);
        if (d->type == NATIVE_ENUMERATION && d->causality != NATIVE_PARAMETER && (x < 1 || x > d->n_items))
            return native_error(c, "%s (%s): %s '%s' = %lld is not an item of its enumeration (1 to %d)",
                                MODEL_IDENTIFIER, c->name, what, d->name, (long long)x, d->n_items);
    }
    for (k = 0; k < n; k++) {
        int64_t x = width == 64 ? ((const int64_t *)values)[k] : ((const int32_t *)values)[k];
        *(int32_t *)field(c, vr[k]) = (int32_t)x;
        after_set(c, vr[k]);
    }
    return NATIVE_OK;
}

static int bool_ok(unsigned vr) {
    return vr < NATIVE_N_VARIABLES && NATIVE_VARIABLES[vr].type == NATIVE_BOOLEAN;
}

int native_get_bool(NativeInstance *c, const unsigned vr[], size_t n, void *values, size_t width,
                    const char *what) {
    size_t k;
    NULL_CHECK(what);
    for (k = 0; k < n; k++) {
        unsigned r = vr[k];
        int32_t x;
        if (!bool_ok(r))
            return native_error(c, "%s (%s): %s: unknown Boolean value reference %u", MODEL_IDENTIFIER,
                                c->name, what, r);
        if (NATIVE_VARIABLES[r].causality == NATIVE_OUTPUT &&
            (!c->snap.ready || c->snap.dirty) && prepare_outputs(c, what, r) != NATIVE_OK)
            return NATIVE_ERROR;
        x = *(int32_t *)field(c, r) ? 1 : 0;
        if (width == sizeof(int)) ((int *)values)[k] = x;
        else ((unsigned char *)values)[k] = (unsigned char)x; /* C99 bool is one byte here */
    }
    return NATIVE_OK;
}

int native_set_bool(NativeInstance *c, const unsigned vr[], size_t n, const void *values, size_t width,
                    const char *what) {
    size_t k;
    NULL_CHECK(what);
    if (set_allowed_now(c, what) != NATIVE_OK) return NATIVE_ERROR;
    for (k = 0; k < n; k++)
        if (check_set(c, vr[k], bool_ok(vr[k]), "Boolean", what) != NATIVE_OK) return NATIVE_ERROR;
    for (k = 0; k < n; k++) {
        int x = width == sizeof(int) ? ((const int *)values)[k] : ((const unsigned char *)values)[k];
        *(int32_t *)field(c, vr[k]) = x ? 1 : 0;
        after_set(c, vr[k]);
    }
    return NATIVE_OK;
}

static int string_ok(unsigned vr) {
    return vr < NATIVE_N_VARIABLES && NATIVE_VARIABLES[vr].type == NATIVE_STRING;
}

int native_get_string(NativeInstance *c, const unsigned vr[], size_t n, const char *values[],
                      const char *what) {
    size_t k;
    NULL_CHECK(what);
    for (k = 0; k < n; k++) {
        if (!string_ok(vr[k]))
            return native_error(c, "%s (%s): %s: unknown String value reference %u", MODEL_IDENTIFIER,
                                c->name, what, vr[k]);
        if (NATIVE_VARIABLES[vr[k]].causality == NATIVE_OUTPUT &&
            (!c->snap.ready || c->snap.dirty) && prepare_outputs(c, what, vr[k]) != NATIVE_OK)
            return NATIVE_ERROR;
        values[k] = (const char *)field(c, vr[k]); /* valid until the variable changes */
    }
    return NATIVE_OK;
}

int native_set_string(NativeInstance *c, const unsigned vr[], size_t n, const char *const values[],
                      const char *what) {
    size_t k;
    NULL_CHECK(what);
    if (set_allowed_now(c, what) != NATIVE_OK) return NATIVE_ERROR;
    for (k = 0; k < n; k++) {
        if (check_set(c, vr[k], string_ok(vr[k]), "String", what) != NATIVE_OK) return NATIVE_ERROR;
        if (!values[k])
            return native_error(c, "%s (%s): %s '%s': NULL string", MODEL_IDENTIFIER, c->name, what,
                                NATIVE_VARIABLES[vr[k]].name);
        if (strlen(values[k]) >= NATIVE_STRING_MAX)
            return native_error(c, "%s (%s): %s '%s': %u bytes, at most %u allowed", MODEL_IDENTIFIER,
                                c->name, what, NATIVE_VARIABLES[vr[k]].name, (unsigned)strlen(values[k]),
                                (unsigned)NATIVE_STRING_MAX - 1u);
    }
    for (k = 0; k < n; k++) {
        strcpy((char *)field(c, vr[k]), values[k]);
        after_set(c, vr[k]);
    }
    return NATIVE_OK;
}

/* ------------------------------------------------------------------ lifecycle */
int native_exit_initialization(NativeInstance *c) {
    if (c->snap.mode != MODE_INITIALIZATION) return native_bad_mode(c, "exitInitializationMode");
    if (native_ensure_ready(c) != NATIVE_OK) return NATIVE_ERROR; /* stays in initialization mode */
    if (c->snap.dirty) {
        model_outputs(&c->snap.s);
        c->snap.dirty = 0;
    }
    c->snap.mode = MODE_STEP;
    native_log(c, ST_OK, "logCalls", "%s (%s): initialisation done", MODEL_IDENTIFIER, c->name);
    return NATIVE_OK;
}

int native_do_step(NativeInstance *c, double t, double h, const char *what) {
    NativeMessage msg;
    NativeStatus st;
    if (c->snap.mode == MODE_INSTANTIATED || c->snap.mode == MODE_INITIALIZATION) {
        /* like the Python shell: tolerate masters that skip exitInitializationMode */
        if (native_ensure_ready(c) != NATIVE_OK) return NATIVE_ERROR;
        c->snap.mode = MODE_STEP;
    }
    if (c->snap.mode != MODE_STEP) return native_bad_mode(c, what);
    if (!(h > 0.0) || !isfinite(h))
        return native_error(c, "%s (%s): %s: step size %g must be positive and finite", MODEL_IDENTIFIER,
                            c->name, what, h);
    if (!isfinite(t))
        return native_error(c, "%s (%s): %s: communication point must be finite", MODEL_IDENTIFIER,
                            c->name, what);
    if (c->snap.dirty) model_outputs(&c->snap.s);
    msg.text[0] = '\0';
    st = model_step(&c->snap.s, t, h, &msg);
    if (st >= NATIVE_ERROR) {
        c->snap.mode = MODE_ERROR;
        return native_error(c, "%s (%s): %s at t = %.17g: %s", MODEL_IDENTIFIER, c->name, what, t,
                            msg.text[0] ? msg.text : "model step failed");
    }
    if (st == NATIVE_WARNING)
        native_log(c, ST_WARNING, "logStatusWarning", "%s (%s): t = %g: %s", MODEL_IDENTIFIER, c->name, t,
                   msg.text);
    c->snap.s.time = t + h;
    c->snap.dirty = 1;
    return NATIVE_OK;
}

/* ------------------------------------------------------------------ FMU state */
#define STATE_MAGIC 0x4e464d55u /* "NFMU" */
#define STATE_VERSION 1u

typedef struct {
    unsigned magic, version, size, fmi_version;
    char guid[48];
    NativeSnapshot snap;
} Serialised;

void *native_state_get(NativeInstance *c, void *existing) {
    NativeSnapshot *s = (NativeSnapshot *)existing;
    if (!s) s = (NativeSnapshot *)malloc(sizeof *s);
    if (!s) {
        native_error(c, "%s (%s): getFMUState: out of memory", MODEL_IDENTIFIER, c->name);
        return NULL;
    }
    memcpy(s, &c->snap, sizeof *s);
    return s;
}

int native_state_set(NativeInstance *c, const void *state) {
    if (!state) return native_error(c, "%s (%s): setFMUState: NULL state", MODEL_IDENTIFIER, c->name);
    memcpy(&c->snap, state, sizeof c->snap);
    return NATIVE_OK;
}

size_t native_state_size(void) { return sizeof(Serialised); }

int native_state_serialize(NativeInstance *c, const void *state, unsigned char *out, size_t size) {
    Serialised *s;
    if (!state || !out)
        return native_error(c, "%s (%s): serializeFMUState: NULL argument", MODEL_IDENTIFIER, c->name);
    if (size < sizeof(Serialised))
        return native_error(c, "%s (%s): serializeFMUState: buffer of %u bytes, need %u", MODEL_IDENTIFIER,
                            c->name, (unsigned)size, (unsigned)sizeof(Serialised));
    s = (Serialised *)calloc(1, sizeof *s);
    if (!s) return native_error(c, "%s (%s): serializeFMUState: out of memory", MODEL_IDENTIFIER, c->name);
    s->magic = STATE_MAGIC;
    s->version = STATE_VERSION;
    s->size = (unsigned)sizeof(NativeSnapshot);
    s->fmi_version = NATIVE_FMI_VERSION;
    strncpy(s->guid, MODEL_GUID, sizeof s->guid - 1);
    memcpy(&s->snap, state, sizeof s->snap);
    memcpy(out, s, sizeof *s);
    free(s);
    return NATIVE_OK;
}

void *native_state_deserialize(NativeInstance *c, const unsigned char *in, size_t size, void *existing) {
    Serialised *s;
    NativeSnapshot *out;
    unsigned vr;
    if (!in) {
        native_error(c, "%s (%s): deserializeFMUState: NULL argument", MODEL_IDENTIFIER, c->name);
        return NULL;
    }
    if (size != sizeof(Serialised)) {
        native_error(c, "%s (%s): deserializeFMUState: %u bytes, expected %u", MODEL_IDENTIFIER, c->name,
                     (unsigned)size, (unsigned)sizeof(Serialised));
        return NULL;
    }
    s = (Serialised *)malloc(sizeof *s);
    if (!s) {
        native_error(c, "%s (%s): deserializeFMUState: out of memory", MODEL_IDENTIFIER, c->name);
        return NULL;
    }
    memcpy(s, in, sizeof *s);
    s->guid[sizeof s->guid - 1] = '\0';
    if (s->magic != STATE_MAGIC || s->version != STATE_VERSION || s->size != sizeof(NativeSnapshot) ||
        s->fmi_version != NATIVE_FMI_VERSION || strcmp(s->guid, MODEL_GUID) != 0 ||
        s->snap.mode < MODE_INSTANTIATED || s->snap.mode > MODE_ERROR) {
        free(s);
        native_error(c, "%s (%s): deserializeFMUState: not a state of this FMU (%s)", MODEL_IDENTIFIER,
                     c->name, MODEL_GUID);
        return NULL;
    }
    for (vr = 0; vr < NATIVE_N_VARIABLES; vr++) /* strings end inside their buffer */
        if (NATIVE_VARIABLES[vr].type == NATIVE_STRING)
            ((char *)&s->snap.s.v + NATIVE_VARIABLES[vr].offset)[NATIVE_STRING_MAX - 1] = '\0';
    out = (NativeSnapshot *)existing;
    if (!out) out = (NativeSnapshot *)malloc(sizeof *out);
    if (!out) {
        free(s);
        native_error(c, "%s (%s): deserializeFMUState: out of memory", MODEL_IDENTIFIER, c->name);
        return NULL;
    }
    memcpy(out, &s->snap, sizeof *out);
    free(s);
    return out;
}

/* ------------------------------------------------------------------ resources */
static int hex(int ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    ch = tolower(ch);
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    return -1;
}

/* RFC 8089 file URI -> local path: file:///p, file://localhost/p, file:/p; %XX decoded (RFC 3986
 * 2.1), so spaces, non-ASCII (UTF-8 bytes), '%' and '#' arrive as the host wrote them.
 * Windows drive paths (file:///C:/x) lose the leading slash. */
char *native_uri_to_path(const char *uri) {
    const char *p;
    char *out, *q;
    if (!uri) return NULL;
    if (strncmp(uri, "file:", 5) != 0) return NULL;
    p = uri + 5;
    if (strncmp(p, "//", 2) == 0) {
        p += 2;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
        else if (*p != '/') return NULL; /* a remote host */
    }
    if (*p != '/') return NULL;
    if (isalpha((unsigned char)p[1]) && (p[2] == ':' || p[2] == '|')) p++;
    out = (char *)malloc(strlen(p) + 1);
    if (!out) return NULL;
    for (q = out; *p; p++) {
        int a, b;
        if (*p == '%' && (a = hex((unsigned char)p[1])) >= 0 && (b = hex((unsigned char)p[2])) >= 0) {
            *q++ = (char)(a * 16 + b);
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    *q = '\0';
    return out;
}

#if defined(_WIN32)
#include <windows.h>
static FILE *open_utf8(const char *path) {
    wchar_t wide[4096];
    if (!MultiByteToWideChar(CP_UTF8, 0, path, -1, wide, 4096)) return NULL;
    return _wfopen(wide, L"rb");
}
#else
static FILE *open_utf8(const char *path) { return fopen(path, "rb"); }
#endif

/* keep the resource folder and prove it is reachable: every native FMU packs
 * resources/<MODEL_IDENTIFIER>.txt (system/build/native_fmu.py) */
void native_set_resources(NativeInstance *c, char *path, const char *given) {
    char *file;
    FILE *fh;
    size_t n;
    free(c->resource_path);
    c->resource_path = path;
    if (!path) {
        native_log(c, ST_WARNING, "logStatusWarning", "%s (%s): resource location '%s' is not a file URI",
                   MODEL_IDENTIFIER, c->name, given ? given : "(null)");
        return;
    }
    n = strlen(path);
    while (n > 0 && (path[n - 1] == '/' || path[n - 1] == '\\')) path[--n] = '\0';
    file = (char *)malloc(n + strlen(MODEL_IDENTIFIER) + 6);
    if (!file) return;
    sprintf(file, "%s/%s.txt", path, MODEL_IDENTIFIER);
    fh = open_utf8(file);
    if (fh) {
        fclose(fh);
        native_log(c, ST_OK, "logCalls", "%s (%s): resources at %s", MODEL_IDENTIFIER, c->name, path);
    } else {
        native_log(c, ST_WARNING, "logStatusWarning", "%s (%s): cannot read %s (resource location '%s')",
                   MODEL_IDENTIFIER, c->name, file, given ? given : "(null)");
    }
    free(file);
}
