/* cstep: the stepping schedule and the exchange of a bound system (cstep.h says what and why). */
#include "cstep.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

/* The FMI signatures as the FMUs' libraries export them: the statuses are int-sized enums,
 * fmi2Boolean an int, fmi3Boolean a C99 bool. */
typedef int (*set2_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*get2_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*step2_fn)(void *, double, double, int);
typedef int (*set3_fn)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*get3_fn)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

/* ------------------------------------------------------------------ building */
/* room for one more element, zeroed; plans are small, so one realloc per element is cheap */
#define GROW(arr, n)                                                                               \
    do {                                                                                           \
        void *p_ = realloc((arr), ((n) + 1) * sizeof *(arr));                                      \
        if (!p_)                                                                                   \
            return CSTEP_NO_ROOM;                                                                  \
        (arr) = p_;                                                                                \
        memset(&(arr)[(n)], 0, sizeof *(arr));                                                     \
    } while (0)
#define IDENTITY(factor, offset) ((factor) == 1.0 && (offset) == 0.0)

int cstep_table(cstep_system *s, size_t n) {
    double *t = calloc(n ? n : 1, sizeof *t);
    if (!t)
        return CSTEP_NO_ROOM;
    free(s->table);
    s->table = t, s->n_table = n;
    return 0;
}

static int grow_comps(cstep_system *s) {
    GROW(s->comps, s->n_comps);
    return 0;
}

cstep_component *cstep_add_component(cstep_system *s) {
    return grow_comps(s) ? NULL : &s->comps[s->n_comps++];
}

static int add_value(cstep_transfer *t, unsigned int vr) {
    GROW(t->vrs, t->n);
    GROW(t->values, t->n);
    t->vrs[t->n] = vr;
    return 0;
}

int cstep_add_input(const cstep_system *s, cstep_transfer *t, unsigned int vr, size_t src, double factor,
                    double offset) {
    if (src >= s->n_table)
        return CSTEP_BAD_SLOT;
    GROW(t->src, t->n);
    int rc = add_value(t, vr);
    if (rc)
        return rc;
    if (!IDENTITY(factor, offset)) {
        GROW(t->tf, t->n_tf);
        t->tf[t->n_tf++] = (cstep_transform){t->n, factor, offset};
    }
    t->src[t->n++] = src;
    return 0;
}

int cstep_add_output(const cstep_system *s, cstep_transfer *t, unsigned int vr, size_t slot) {
    if (slot >= s->n_table || (t->n && slot != t->lo + t->n)) /* a get fills one run of the table */
        return CSTEP_BAD_SLOT;
    int rc = add_value(t, vr);
    if (!rc && !t->n++)
        t->lo = slot;
    return rc;
}

int cstep_add_record(cstep_system *s, size_t slot, double factor, double offset) {
    if (slot >= s->n_table)
        return CSTEP_BAD_SLOT;
    GROW(s->record, s->n_record);
    if (!IDENTITY(factor, offset)) {
        GROW(s->row_tf, s->n_row_tf);
        s->row_tf[s->n_row_tf++] = (cstep_transform){s->n_record + 1, factor, offset};
    }
    s->record[s->n_record++] = slot;
    return 0;
}

int cstep_add_bound(cstep_system *s, size_t slot, double low, double high, double factor, double offset) {
    if (slot >= s->n_table)
        return CSTEP_BAD_SLOT;
    GROW(s->bounds, s->n_bounds);
    s->bounds[s->n_bounds++] = (cstep_bound){slot, low, high, factor, offset};
    return 0;
}

void cstep_free(cstep_system *s) {
    for (size_t i = 0; i < s->n_comps; i++) {
        cstep_transfer *t[] = {&s->comps[i].direct_in, &s->comps[i].direct_out, &s->comps[i].held_in,
                               &s->comps[i].step_out};
        for (int j = 0; j < 4; j++)
            free(t[j]->vrs), free(t[j]->values), free(t[j]->src), free(t[j]->tf);
    }
    free(s->table), free(s->comps), free(s->record), free(s->row_tf), free(s->bounds);
    memset(s, 0, sizeof *s);
}

/* ------------------------------------------------------------------ time */
int cstep_time_exact(long long n_steps, long long t_num0, long long t_inc, long long t_den) {
    const long long lim = 1LL << 53;
    if (n_steps < 0 || t_den <= 0 || t_den >= lim || t_inc < 0 || t_num0 <= -lim || t_num0 >= lim)
        return 0;
    return t_inc == 0 || n_steps <= (lim - 1 - (t_num0 < 0 ? -t_num0 : t_num0)) / t_inc;
}

double cstep_time(long long k, long long t_num0, long long t_inc, long long t_den) {
    return (double)(t_num0 + k * t_inc) / (double)t_den; /* == TimeBase.time_at(k) */
}

/* ------------------------------------------------------------------ the exchange */
static int set(const cstep_component *c, cstep_transfer *t, const double *table) {
    for (size_t i = 0; i < t->n; i++)
        t->values[i] = table[t->src[i]];
    for (size_t i = 0; i < t->n_tf; i++)
        t->values[t->tf[i].j] = t->values[t->tf[i].j] * t->tf[i].factor + t->tf[i].offset;
    return c->fmi3 ? ((set3_fn)c->set)(c->inst, t->vrs, t->n, t->values, t->n)
                   : ((set2_fn)c->set)(c->inst, t->vrs, t->n, t->values);
}

int cstep_get(const cstep_component *c, cstep_transfer *t, double *table) {
    int st = c->fmi3 ? ((get3_fn)c->get)(c->inst, t->vrs, t->n, t->values, t->n)
                     : ((get2_fn)c->get)(c->inst, t->vrs, t->n, t->values);
    if (st <= 1) /* the Python loop copies after a status it accepts (0 ok, 1 warning) */
        memcpy(table + t->lo, t->values, t->n * sizeof *table);
    return st;
}

void cstep_row(const cstep_system *s, double t, double *row) {
    row[0] = t;
    for (size_t j = 0; j < s->n_record; j++)
        row[j + 1] = s->table[s->record[j]];
    for (size_t i = 0; i < s->n_row_tf; i++)
        row[s->row_tf[i].j] = row[s->row_tf[i].j] * s->row_tf[i].factor + s->row_tf[i].offset;
}

volatile cstep_state cstep_now = {NULL, 0, 0, 0, -1, 0};

/* the call under way while it runs (cstep.h): two stores around each FMU call */
#define CALL(i, kind_, expr) (cstep_now.index = (i), cstep_now.kind = (kind_), called(expr))
static int called(int st) {
    cstep_now.kind = -1;
    return st;
}

static int row_ok(const cstep_system *s, const double *row) {
    for (size_t j = 0; j <= s->n_record; j++)
        if (!isfinite(row[j]))
            return 0;
    for (size_t i = 0; i < s->n_bounds; i++) {
        const cstep_bound *b = &s->bounds[i];
        double x = s->table[b->slot] * b->factor + b->offset;
        if (!(b->low <= x && x <= b->high))
            return 0;
    }
    return 1;
}

/* 1, with *r set, when a call returned an error status: a phase stops at its first */
static int fails(cstep_result *r, int st, long long k, int kind, size_t i) {
    if (st <= 1)
        return 0;
    *r = (cstep_result){CSTEP_CALL_FAILED, k, kind, i, st};
    return 1;
}

static int phase_a(cstep_system *s, long long k, cstep_result *r) {
    for (size_t i = 0; i < s->n_comps; i++) {
        cstep_component *c = &s->comps[i];
        if ((c->direct_in.n &&
             fails(r, CALL(i, CSTEP_DIRECT_SET, set(c, &c->direct_in, s->table)), k, CSTEP_DIRECT_SET, i)) ||
            (c->direct_out.n &&
             fails(r, CALL(i, CSTEP_DIRECT_GET, cstep_get(c, &c->direct_out, s->table)), k, CSTEP_DIRECT_GET, i)))
            return 1;
    }
    return 0;
}

static int held(cstep_system *s, long long k, cstep_result *r) {
    for (size_t i = 0; i < s->n_comps; i++) {
        cstep_component *c = &s->comps[i];
        if (c->held_in.n && fails(r, CALL(i, CSTEP_HELD_SET, set(c, &c->held_in, s->table)), k, CSTEP_HELD_SET, i))
            return 1;
    }
    return 0;
}

static int step_outputs(cstep_system *s, size_t i, long long k, cstep_result *r) {
    cstep_component *c = &s->comps[i];
    return c->step_out.n &&
           fails(r, CALL(i, CSTEP_STEP_GET, cstep_get(c, &c->step_out, s->table)), k, CSTEP_STEP_GET, i);
}

cstep_result cstep_initial(cstep_system *s, size_t passes) {
    cstep_result r = {CSTEP_DONE, 0, 0, 0, 0};
    for (size_t pass = 0; pass <= passes; pass++) { /* pass 0: Gauss-Seidel's; then Jacobi's */
        for (size_t i = 0; i < s->n_comps; i++)
            if (step_outputs(s, i, 0, &r))
                return r;
        if ((pass == 0 && phase_a(s, 0, &r)) || held(s, 0, &r))
            return r;
    }
    return r;
}

/* the held inputs, then per component fmi2DoStep / fmi3DoStep and the outputs read after it; an
 * FMI 3.0 step that asks to terminate is an error (status 3), as compat.fmi3_functions makes it */
static int phase_b(cstep_system *s, long long k, double t, double h, cstep_result *r) {
    if (held(s, k, r))
        return 1;
    for (size_t i = 0; i < s->n_comps; i++) {
        const cstep_component *c = &s->comps[i];
        int st;
        if (c->fmi3) {
            bool event = false, stop = false, early = false;
            double last;
            st = CALL(i, CSTEP_DO_STEP, ((step3_fn)c->do_step)(c->inst, t, h, true, &event, &stop, &early, &last));
            if (stop && st <= 1) {
                *r = (cstep_result){CSTEP_TERMINATE, k, CSTEP_DO_STEP, i, 3};
                return 1;
            }
        } else {
            st = CALL(i, CSTEP_DO_STEP, ((step2_fn)c->do_step)(c->inst, t, h, 1));
        }
        if (fails(r, st, k, CSTEP_DO_STEP, i) || step_outputs(s, i, k, r))
            return 1;
    }
    return 0;
}

cstep_result cstep_run(cstep_system *s, long long n_steps, double h, long long t_num0, long long t_inc,
                       long long t_den, const cstep_callbacks *cb) {
    size_t n_cols = s->n_record + 1, block = cb->block_rows ? cb->block_rows : 1, pending = 0;
    double *buf = malloc(block * n_cols * sizeof *buf);
    cstep_result r = {CSTEP_ABORTED, 0, 0, 0, 0}; /* until something else ends the run */
    if (!buf)
        return (cstep_result){CSTEP_NO_MEMORY, 0, 0, 0, 0};
    cstep_now.n_rows = 0, cstep_now.n_cols = n_cols, cstep_now.rows = buf;
    for (long long k = 0; k <= n_steps; k++) {
        double t = cstep_time(k, t_num0, t_inc, t_den), *row = buf + pending * n_cols;
        int stop;
        r.k = k;
        cstep_now.k = k;
        if ((cb->before && cb->before(cb->ctx)) || phase_a(s, k, &r))
            break;
        cstep_row(s, t, row);
        if (!row_ok(s, row)) {
            r.code = CSTEP_ROW_CHECK;
            break;
        }
        cstep_now.n_rows = ++pending;
        if (pending == block) {
            pending = 0; /* handed over, even if rows fails */
            int failed = cb->rows(cb->ctx, buf, block, n_cols);
            cstep_now.n_rows = 0;
            if (failed)
                break;
        }
        if (k == n_steps) {
            r.code = CSTEP_DONE;
            break;
        }
        if (cb->stop && (stop = cb->stop(cb->ctx)) != 0) {
            r.code = stop > 0 ? CSTEP_STOP : CSTEP_ABORTED;
            break;
        }
        if (phase_b(s, k, t, h, &r) || (cb->progress && cb->progress(cb->ctx, k + 1, n_steps)))
            break;
    }
    /* the rows computed so far reach their sink before the run's end is reported */
    if (pending && cb->rows(cb->ctx, buf, pending, n_cols))
        r.code = CSTEP_ABORTED;
    cstep_now.rows = NULL, cstep_now.n_rows = 0;
    free(buf);
    return r;
}
