/* The master's stepping loop in C: the same calls, in the same order, with the same arithmetic as
 * the Python loop in algorithms.communication_loop (which stays the reference and the fallback).
 *
 * A CPython extension module compiled on first use (cloop.py). One call, run(), steps a bound
 * system from k = 0 to n_steps: per step phase A (feedthrough inputs, then the outputs that depend
 * on them), the row [t, recorded values] checked and handed on, then the held inputs and every
 * doStep with the outputs read after it. The FMUs' C functions are called directly (FMI 2.0
 * fmi2SetReal/GetReal/DoStep, FMI 3.0 fmi3SetFloat64/GetFloat64/DoStep); the GIL stays held, as
 * the Python loop's GIL-holding prototypes keep it (a Python FMU takes it again re-entrantly).
 *
 * Anything the Python loop reports (a failed call, a row that is not finite or out of bounds, a
 * stop on request) ends the loop with a code; cloop.py raises the error the Python loop raises,
 * from the same values. Arithmetic that must match Python bit for bit: t = (t_num0 + k t_inc) /
 * t_den (exact integers below 2^53, one correctly rounded division, as Python's int / int) and
 * x * factor + offset (two roundings: built with -ffp-contract=off).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int (*rw2_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*step2_fn)(void *, double, double, int);
typedef int (*rw3_fn)(void *, const unsigned int *, size_t, double *, size_t);
typedef int (*step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);

typedef struct {
    int fmi3;
    void *fn;
    void *inst;
    size_t n;
    unsigned int *vrs;
    double *values;
    Py_ssize_t *src; /* set: table slots of the sources */
    Py_ssize_t lo;   /* get: first table slot */
    Py_ssize_t ntf;
    Py_ssize_t *tf_j;
    double *tf_fac, *tf_off;
} Xfer;

typedef struct {
    int fmi3;
    void *fn;
    void *inst;
    Xfer *get;
} Step;

typedef struct {
    Py_ssize_t slot;
    double lo, hi, fac, off;
} Bound;

/* codes of the result tuple (cloop.py) */
enum { DONE = 0, CALL_FAILED = 1, ROW_CHECK = 2, STOP = 3, TERMINATE = 4 };
/* kinds of call (cloop.py) */
enum { A_SET = 0, A_GET = 1, HELD_SET = 2, STEP = 3, STEP_GET = 4 };

static void free_xfer(Xfer *x) {
    if (!x)
        return;
    free(x->vrs);
    free(x->values);
    free(x->src);
    free(x->tf_j);
    free(x->tf_fac);
    free(x->tf_off);
    free(x);
}

static int as_ssize_list(PyObject *seq, Py_ssize_t **out, Py_ssize_t *n, Py_ssize_t table_size) {
    PyObject *fast = PySequence_Fast(seq, "cloop: expected a sequence of slots");
    if (!fast)
        return -1;
    *n = PySequence_Fast_GET_SIZE(fast);
    *out = calloc((size_t)(*n ? *n : 1), sizeof **out);
    if (!*out) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return -1;
    }
    for (Py_ssize_t i = 0; i < *n; i++) {
        Py_ssize_t s = PyLong_AsSsize_t(PySequence_Fast_GET_ITEM(fast, i));
        if (s == -1 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
        if (table_size >= 0 && (s < 0 || s >= table_size)) {
            Py_DECREF(fast);
            PyErr_Format(PyExc_ValueError, "cloop: slot %zd outside the table of %zd", s, table_size);
            return -1;
        }
        (*out)[i] = s;
    }
    Py_DECREF(fast);
    return 0;
}

/* (j, factor, offset) triples */
static int as_transforms(PyObject *seq, Py_ssize_t *n, Py_ssize_t **j, double **fac, double **off,
                         Py_ssize_t limit) {
    PyObject *fast = PySequence_Fast(seq, "cloop: expected a sequence of transforms");
    if (!fast)
        return -1;
    *n = PySequence_Fast_GET_SIZE(fast);
    size_t m = (size_t)(*n ? *n : 1);
    *j = calloc(m, sizeof **j);
    *fac = calloc(m, sizeof **fac);
    *off = calloc(m, sizeof **off);
    if (!*j || !*fac || !*off) {
        Py_DECREF(fast);
        PyErr_NoMemory();
        return -1;
    }
    for (Py_ssize_t i = 0; i < *n; i++) {
        Py_ssize_t jj;
        double f, o;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(fast, i), "ndd", &jj, &f, &o)) {
            Py_DECREF(fast);
            return -1;
        }
        if (jj < 0 || jj >= limit) {
            Py_DECREF(fast);
            PyErr_Format(PyExc_ValueError, "cloop: transform index %zd outside 0..%zd", jj, limit - 1);
            return -1;
        }
        (*j)[i] = jj, (*fac)[i] = f, (*off)[i] = o;
    }
    Py_DECREF(fast);
    return 0;
}

/* (fmi3, fn, inst, vrs, slots, transforms); slots: the sources (set) or [lo] (get) */
static Xfer *parse_xfer(PyObject *spec, int is_set, Py_ssize_t table_size) {
    if (spec == Py_None)
        return NULL;
    int fmi3;
    unsigned long long fn, inst;
    PyObject *vrs, *slots, *tfs;
    if (!PyArg_ParseTuple(spec, "iKKOOO", &fmi3, &fn, &inst, &vrs, &slots, &tfs))
        return NULL;
    Xfer *x = calloc(1, sizeof *x);
    if (!x) {
        PyErr_NoMemory();
        return NULL;
    }
    x->fmi3 = fmi3;
    x->fn = (void *)(uintptr_t)fn;
    x->inst = (void *)(uintptr_t)inst;
    Py_ssize_t nv;
    Py_ssize_t *v = NULL;
    if (as_ssize_list(vrs, &v, &nv, -1) < 0) {
        free(v);
        free_xfer(x);
        return NULL;
    }
    x->n = (size_t)nv;
    x->vrs = calloc(x->n ? x->n : 1, sizeof *x->vrs);
    x->values = calloc(x->n ? x->n : 1, sizeof *x->values);
    if (!x->vrs || !x->values) {
        free(v);
        free_xfer(x);
        PyErr_NoMemory();
        return NULL;
    }
    for (size_t i = 0; i < x->n; i++)
        x->vrs[i] = (unsigned int)v[i];
    free(v);
    Py_ssize_t ns;
    if (as_ssize_list(slots, &x->src, &ns, table_size) < 0) {
        free_xfer(x);
        return NULL;
    }
    if (is_set ? (size_t)ns != x->n : (ns != 1 || x->src[0] + (Py_ssize_t)x->n > table_size)) {
        free_xfer(x);
        PyErr_SetString(PyExc_ValueError, "cloop: slots do not match the value references");
        return NULL;
    }
    if (!is_set)
        x->lo = x->src[0];
    if (as_transforms(tfs, &x->ntf, &x->tf_j, &x->tf_fac, &x->tf_off, (Py_ssize_t)x->n) < 0) {
        free_xfer(x);
        return NULL;
    }
    return x;
}

static inline int do_set(Xfer *x, const double *table) {
    for (size_t i = 0; i < x->n; i++)
        x->values[i] = table[x->src[i]];
    for (Py_ssize_t i = 0; i < x->ntf; i++) {
        Py_ssize_t j = x->tf_j[i];
        x->values[j] = x->values[j] * x->tf_fac[i] + x->tf_off[i];
    }
    return x->fmi3 ? ((rw3_fn)x->fn)(x->inst, x->vrs, x->n, x->values, x->n)
                   : ((rw2_fn)x->fn)(x->inst, x->vrs, x->n, x->values);
}

static inline int do_get(Xfer *x, double *table) {
    int st = x->fmi3 ? ((rw3_fn)x->fn)(x->inst, x->vrs, x->n, x->values, x->n)
                     : ((rw2_fn)x->fn)(x->inst, x->vrs, x->n, x->values);
    if (st <= 1) /* the Python loop copies after a status it accepts (0 ok, 1 warning) */
        memcpy(table + x->lo, x->values, x->n * sizeof *table);
    return st;
}

typedef struct {
    Py_ssize_t na, nheld, nsteps;
    Xfer **a_set, **a_get, **held;
    Step *steps;
    Py_ssize_t nrec;
    Py_ssize_t *rec;
    Py_ssize_t nrtf;
    Py_ssize_t *rtf_j;
    double *rtf_fac, *rtf_off;
    Py_ssize_t nb;
    Bound *bounds;
} Plan;

static void free_plan(Plan *p) {
    for (Py_ssize_t i = 0; i < p->na; i++) {
        if (p->a_set)
            free_xfer(p->a_set[i]);
        if (p->a_get)
            free_xfer(p->a_get[i]);
    }
    for (Py_ssize_t i = 0; p->held && i < p->nheld; i++)
        free_xfer(p->held[i]);
    for (Py_ssize_t i = 0; p->steps && i < p->nsteps; i++)
        free_xfer(p->steps[i].get);
    free(p->a_set);
    free(p->a_get);
    free(p->held);
    free(p->steps);
    free(p->rec);
    free(p->rtf_j);
    free(p->rtf_fac);
    free(p->rtf_off);
    free(p->bounds);
}

static int parse_plan(Plan *p, PyObject *phase_a, PyObject *held, PyObject *steps, PyObject *rec,
                      PyObject *rtf, PyObject *bounds, Py_ssize_t table_size) {
    PyObject *fa = PySequence_Fast(phase_a, "cloop: phase A must be a sequence");
    PyObject *fh = fa ? PySequence_Fast(held, "cloop: held inputs must be a sequence") : NULL;
    PyObject *fs = fh ? PySequence_Fast(steps, "cloop: steps must be a sequence") : NULL;
    PyObject *fb = fs ? PySequence_Fast(bounds, "cloop: bounds must be a sequence") : NULL;
    int rc = -1;
    if (!fb)
        goto out;
    p->na = PySequence_Fast_GET_SIZE(fa);
    p->nheld = PySequence_Fast_GET_SIZE(fh);
    p->nsteps = PySequence_Fast_GET_SIZE(fs);
    p->nb = PySequence_Fast_GET_SIZE(fb);
    p->a_set = calloc((size_t)p->na + 1, sizeof *p->a_set);
    p->a_get = calloc((size_t)p->na + 1, sizeof *p->a_get);
    p->held = calloc((size_t)p->nheld + 1, sizeof *p->held);
    p->steps = calloc((size_t)p->nsteps + 1, sizeof *p->steps);
    p->bounds = calloc((size_t)p->nb + 1, sizeof *p->bounds);
    if (!p->a_set || !p->a_get || !p->held || !p->steps || !p->bounds) {
        PyErr_NoMemory();
        goto out;
    }
    for (Py_ssize_t i = 0; i < p->na; i++) {
        PyObject *s, *g;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(fa, i), "OO", &s, &g))
            goto out;
        p->a_set[i] = parse_xfer(s, 1, table_size);
        if (!p->a_set[i] && PyErr_Occurred())
            goto out;
        p->a_get[i] = parse_xfer(g, 0, table_size);
        if (!p->a_get[i] && PyErr_Occurred())
            goto out;
    }
    for (Py_ssize_t i = 0; i < p->nheld; i++) {
        p->held[i] = parse_xfer(PySequence_Fast_GET_ITEM(fh, i), 1, table_size);
        if (!p->held[i]) {
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_ValueError, "cloop: a held input transfer is None");
            goto out;
        }
    }
    for (Py_ssize_t i = 0; i < p->nsteps; i++) {
        int fmi3;
        unsigned long long fn, inst;
        PyObject *g;
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(fs, i), "iKKO", &fmi3, &fn, &inst, &g))
            goto out;
        p->steps[i].fmi3 = fmi3;
        p->steps[i].fn = (void *)(uintptr_t)fn;
        p->steps[i].inst = (void *)(uintptr_t)inst;
        p->steps[i].get = parse_xfer(g, 0, table_size);
        if (!p->steps[i].get && PyErr_Occurred())
            goto out;
    }
    if (as_ssize_list(rec, &p->rec, &p->nrec, table_size) < 0)
        goto out;
    if (as_transforms(rtf, &p->nrtf, &p->rtf_j, &p->rtf_fac, &p->rtf_off, p->nrec + 1) < 0)
        goto out;
    for (Py_ssize_t i = 0; i < p->nb; i++) {
        Bound *b = &p->bounds[i];
        if (!PyArg_ParseTuple(PySequence_Fast_GET_ITEM(fb, i), "ndddd", &b->slot, &b->lo, &b->hi, &b->fac,
                              &b->off))
            goto out;
        if (b->slot < 0 || b->slot >= table_size) {
            PyErr_SetString(PyExc_ValueError, "cloop: bound slot outside the table");
            goto out;
        }
    }
    rc = 0;
out:
    Py_XDECREF(fa);
    Py_XDECREF(fh);
    Py_XDECREF(fs);
    Py_XDECREF(fb);
    return rc;
}

static PyObject *result(int code, long long k, int kind, Py_ssize_t index, int status) {
    return Py_BuildValue("(iLinI)", code, k, kind, index, status);
}

/* Hand the buffered rows to block_sink as one bytes object; -1 with the exception set. */
static int flush_block(PyObject *block_sink, double *buf, Py_ssize_t *pending, Py_ssize_t ncols) {
    if (!*pending)
        return 0;
    PyObject *b = PyBytes_FromStringAndSize((const char *)buf, *pending * ncols * (Py_ssize_t)sizeof(double));
    *pending = 0;
    if (!b)
        return -1;
    PyObject *r = PyObject_CallOneArg(block_sink, b);
    Py_DECREF(b);
    if (!r)
        return -1;
    Py_DECREF(r);
    return 0;
}

static PyObject *cloop_run(PyObject *self, PyObject *args, PyObject *kw) {
    (void)self;
    static char *names[] = {"table", "phase_a", "held", "steps", "record", "row_transforms", "bounds",
                            "n_steps", "h", "t_num0", "t_inc", "t_den", "sink", "block_sink",
                            "block_rows", "progress", "should_stop", NULL};
    PyObject *table_list, *phase_a, *held, *steps, *rec, *rtf, *bounds, *sink, *block_sink, *progress,
        *should_stop;
    long long n_steps, t_num0, t_inc, t_den;
    double h;
    Py_ssize_t block_rows;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "O!OOOOOOLdLLLOOnOO", names, &PyList_Type, &table_list,
                                     &phase_a, &held, &steps, &rec, &rtf, &bounds, &n_steps, &h, &t_num0,
                                     &t_inc, &t_den, &sink, &block_sink, &block_rows, &progress,
                                     &should_stop))
        return NULL;
    const long long LIM = (1LL << 53);
    if (n_steps < 0 || t_den <= 0 || t_den >= LIM || t_inc < 0 || llabs(t_num0) >= LIM ||
        (t_inc > 0 && n_steps > (LIM - llabs(t_num0)) / t_inc) || block_rows < 1) {
        PyErr_SetString(PyExc_ValueError, "cloop: the time base or block size is outside what the C loop "
                                          "computes exactly");
        return NULL;
    }
    Py_ssize_t size = PyList_GET_SIZE(table_list);
    double *table = calloc((size_t)(size ? size : 1), sizeof *table);
    if (!table)
        return PyErr_NoMemory();
    for (Py_ssize_t i = 0; i < size; i++) {
        double x = PyFloat_AsDouble(PyList_GET_ITEM(table_list, i));
        if (x == -1.0 && PyErr_Occurred()) {
            free(table);
            return NULL;
        }
        table[i] = x;
    }
    Plan p;
    memset(&p, 0, sizeof p);
    PyObject *ret = NULL;
    double *row = NULL, *buf = NULL;
    Py_ssize_t pending = 0, ncols = 0;
    int blocks = block_sink != Py_None;
    if (parse_plan(&p, phase_a, held, steps, rec, rtf, bounds, size) < 0)
        goto done;
    ncols = p.nrec + 1;
    row = calloc((size_t)ncols, sizeof *row);
    buf = blocks ? calloc((size_t)(ncols * block_rows), sizeof *buf) : NULL;
    if (!row || (blocks && !buf)) {
        PyErr_NoMemory();
        goto done;
    }
    int has_progress = progress != Py_None, has_stop = should_stop != Py_None;
    bool flags[3];
    double last;
    for (long long k = 0; k <= n_steps; k++) {
        double t = (double)(t_num0 + k * t_inc) / (double)t_den; /* == TimeBase.time_at(k) */
        int st;
        if (PyErr_CheckSignals() < 0) /* Ctrl-C: the handler runs here, as between Python loop steps */
            goto done;
        for (Py_ssize_t i = 0; i < p.na; i++) {
            if (p.a_set[i] && (st = do_set(p.a_set[i], table)) > 1) {
                ret = result(CALL_FAILED, k, A_SET, i, st);
                goto done;
            }
            if (p.a_get[i] && (st = do_get(p.a_get[i], table)) > 1) {
                ret = result(CALL_FAILED, k, A_GET, i, st);
                goto done;
            }
        }
        row[0] = t;
        for (Py_ssize_t j = 0; j < p.nrec; j++)
            row[j + 1] = table[p.rec[j]];
        for (Py_ssize_t i = 0; i < p.nrtf; i++) {
            Py_ssize_t j = p.rtf_j[i];
            row[j] = row[j] * p.rtf_fac[i] + p.rtf_off[i];
        }
        int bad = 0;
        for (Py_ssize_t j = 0; j < ncols && !bad; j++)
            bad = !isfinite(row[j]);
        for (Py_ssize_t i = 0; i < p.nb && !bad; i++) {
            Bound *b = &p.bounds[i];
            double x = table[b->slot] * b->fac + b->off;
            bad = !(b->lo <= x && x <= b->hi);
        }
        if (bad) {
            ret = result(ROW_CHECK, k, 0, 0, 0);
            goto done;
        }
        if (blocks) {
            memcpy(buf + pending * ncols, row, (size_t)ncols * sizeof *row);
            if (++pending == block_rows && flush_block(block_sink, buf, &pending, ncols) < 0)
                goto done;
        } else {
            PyObject *r = PyList_New(ncols);
            if (!r)
                goto done;
            for (Py_ssize_t j = 0; j < ncols; j++) {
                PyObject *x = PyFloat_FromDouble(row[j]);
                if (!x) {
                    Py_DECREF(r);
                    goto done;
                }
                PyList_SET_ITEM(r, j, x);
            }
            PyObject *o = PyObject_CallOneArg(sink, r);
            Py_DECREF(r);
            if (!o)
                goto done;
            Py_DECREF(o);
        }
        if (k == n_steps) {
            ret = result(DONE, n_steps, 0, 0, 0);
            goto done;
        }
        if (has_stop) {
            PyObject *o = PyObject_CallNoArgs(should_stop);
            if (!o)
                goto done;
            int yes = PyObject_IsTrue(o);
            Py_DECREF(o);
            if (yes < 0)
                goto done;
            if (yes) {
                ret = result(STOP, k, 0, 0, 0);
                goto done;
            }
        }
        for (Py_ssize_t i = 0; i < p.nheld; i++) {
            if ((st = do_set(p.held[i], table)) > 1) {
                ret = result(CALL_FAILED, k, HELD_SET, i, st);
                goto done;
            }
        }
        for (Py_ssize_t i = 0; i < p.nsteps; i++) {
            Step *s = &p.steps[i];
            if (s->fmi3) {
                flags[0] = flags[1] = flags[2] = false;
                st = ((step3_fn)s->fn)(s->inst, t, h, true, &flags[0], &flags[1], &flags[2], &last);
                if (flags[1] && st <= 1) {
                    ret = result(TERMINATE, k, STEP, i, 3);
                    goto done;
                }
            } else {
                st = ((step2_fn)s->fn)(s->inst, t, h, 1);
            }
            if (st > 1) {
                ret = result(CALL_FAILED, k, STEP, i, st);
                goto done;
            }
            if (s->get && (st = do_get(s->get, table)) > 1) {
                ret = result(CALL_FAILED, k, STEP_GET, i, st);
                goto done;
            }
        }
        if (has_progress) {
            PyObject *o = PyObject_CallFunction(progress, "LL", k + 1, n_steps);
            if (!o)
                goto done;
            Py_DECREF(o);
        }
    }
done:
    /* the rows computed so far reach the sink before any error is raised */
    if (blocks && buf && pending) {
        PyObject *et, *ev, *tb;
        PyErr_Fetch(&et, &ev, &tb);
        if (flush_block(block_sink, buf, &pending, ncols) < 0) {
            Py_XDECREF(et);
            Py_XDECREF(ev);
            Py_XDECREF(tb);
            Py_CLEAR(ret);
        } else {
            PyErr_Restore(et, ev, tb);
        }
    }
    /* the table back into the list: the master's table holds the last values, as after the Python loop */
    for (Py_ssize_t i = 0; i < size; i++) {
        PyObject *x = PyFloat_FromDouble(table[i]);
        if (!x) {
            Py_CLEAR(ret);
            break;
        }
        PyList_SetItem(table_list, i, x);
    }
    free_plan(&p);
    free(table);
    free(row);
    free(buf);
    return ret;
}

static PyMethodDef methods[] = {
    {"run", (PyCFunction)(void (*)(void))cloop_run, METH_VARARGS | METH_KEYWORDS,
     "Step a bound system (see cloop.py)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "qcosim_cloop", NULL, -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit_qcosim_cloop(void) { return PyModule_Create(&module); }
