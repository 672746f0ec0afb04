/* The stepping loop in this Python process: a CPython binding of the stepping core (cstep.h).
 *
 * Compiled on first use with cstep.c (cloop.py). run() fills the core's system from cloop.plan's
 * arguments (the FMUs' C functions and instances as addresses, from fmpy) and steps it; here is
 * only what is Python's: the table to and from a list, rows to the sink (a block sink gets blocks
 * of doubles as bytes, another sink each row as a list), Ctrl-C checked at every point as between
 * the Python loop's steps, should_stop and progress. The GIL stays held, as the Python loop's
 * GIL-holding prototypes keep it (a Python FMU takes it again re-entrantly). What ends a run is
 * returned as the core's (code, k, kind, index, status), from which cloop.py raises the Python
 * loop's error; an exception of a callback or the sink is raised as it is, after the rows before it.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <string.h>

#include "cstep.h"

/* ------------------------------------------------------------------ the plan into the core */
static int added(int rc) { /* a cstep_add_* result: -1 with an exception */
    if (rc == CSTEP_NO_ROOM)
        PyErr_NoMemory();
    else if (rc < 0)
        PyErr_SetString(PyExc_ValueError, "cloop: a slot outside the table, or an output transfer's slots "
                                          "not consecutive");
    return rc < 0 ? -1 : 0;
}

/* one(item, s, into) for every item of a sequence, up to the first failure */
typedef int (*item_fn)(PyObject *item, cstep_system *s, void *into);

static int each(PyObject *seq, item_fn one, cstep_system *s, void *into) {
    PyObject *fast = PySequence_Fast(seq, "cloop: expected a sequence");
    if (!fast)
        return -1;
    int rc = 0;
    for (Py_ssize_t i = 0; i < PySequence_Fast_GET_SIZE(fast) && rc == 0; i++)
        rc = one(PySequence_Fast_GET_ITEM(fast, i), s, into);
    Py_DECREF(fast);
    return rc;
}

static int one_input(PyObject *item, cstep_system *s, void *t) { /* (vr, source slot, factor, offset) */
    unsigned int vr;
    Py_ssize_t src; /* a negative one is a huge size_t: outside the table */
    double f, o;
    return PyArg_ParseTuple(item, "Indd", &vr, &src, &f, &o) ? added(cstep_add_input(s, t, vr, (size_t)src, f, o))
                                                             : -1;
}

static int one_output(PyObject *item, cstep_system *s, void *into) { /* a vr, into the next slot */
    cstep_transfer *t = into;
    unsigned int vr = (unsigned int)PyLong_AsUnsignedLongMask(item);
    return PyErr_Occurred() ? -1 : added(cstep_add_output(s, t, vr, t->lo + t->n));
}

/* (fmi3, set, get, doStep, instance, direct inputs, (direct output vrs, first slot), held inputs,
 * (step output vrs, first slot)); inputs: [(vr, source slot, factor, offset)...] */
static int one_component(PyObject *item, cstep_system *s, void *unused) {
    unsigned long long set, get, step, inst;
    PyObject *direct_in, *direct_out, *held_in, *step_out;
    Py_ssize_t direct_lo, step_lo;
    cstep_component *c = cstep_add_component(s);
    (void)unused;
    if (!c)
        return added(CSTEP_NO_ROOM);
    if (!PyArg_ParseTuple(item, "iKKKKO(On)O(On)", &c->fmi3, &set, &get, &step, &inst, &direct_in, &direct_out,
                          &direct_lo, &held_in, &step_out, &step_lo))
        return -1;
    c->set = (cstep_fn)(uintptr_t)set, c->get = (cstep_fn)(uintptr_t)get, c->do_step = (cstep_fn)(uintptr_t)step;
    c->inst = (void *)(uintptr_t)inst;
    c->direct_out.lo = (size_t)direct_lo, c->step_out.lo = (size_t)step_lo;
    return each(direct_in, one_input, s, &c->direct_in) || each(direct_out, one_output, s, &c->direct_out) ||
                   each(held_in, one_input, s, &c->held_in) || each(step_out, one_output, s, &c->step_out)
               ? -1
               : 0;
}

static int one_record(PyObject *item, cstep_system *s, void *unused) { /* (slot, factor, offset) */
    Py_ssize_t slot;
    double f, o;
    (void)unused;
    return PyArg_ParseTuple(item, "ndd", &slot, &f, &o) ? added(cstep_add_record(s, (size_t)slot, f, o)) : -1;
}

static int one_bound(PyObject *item, cstep_system *s, void *unused) { /* (slot, low, high, factor, offset) */
    Py_ssize_t slot;
    double lo, hi, f, o;
    (void)unused;
    return PyArg_ParseTuple(item, "ndddd", &slot, &lo, &hi, &f, &o)
               ? added(cstep_add_bound(s, (size_t)slot, lo, hi, f, o))
               : -1;
}

/* ------------------------------------------------------------------ the callbacks */
typedef struct {
    PyObject *sink, *block_sink, *progress, *should_stop;
} Python;

/* A block of rows to the sink. The rows of a run that a callback's exception ended go too: that
 * exception is kept aside during the call and raised after it, unless the sink raises its own. */
static int rows_cb(void *ctx, const double *rows, size_t n_rows, size_t n_cols) {
    Python *py = ctx;
    PyObject *et, *ev, *tb, *arg, *o = NULL;
    PyErr_Fetch(&et, &ev, &tb);
    if (py->block_sink != Py_None) {
        arg = PyBytes_FromStringAndSize((const char *)rows, (Py_ssize_t)(n_rows * n_cols * sizeof *rows));
    } else { /* one row: block_rows is 1 */
        arg = PyList_New((Py_ssize_t)n_cols);
        for (size_t j = 0; arg && j < n_cols; j++) {
            PyObject *x = PyFloat_FromDouble(rows[j]);
            if (!x)
                Py_CLEAR(arg);
            else
                PyList_SET_ITEM(arg, (Py_ssize_t)j, x);
        }
    }
    if (arg)
        o = PyObject_CallOneArg(py->block_sink != Py_None ? py->block_sink : py->sink, arg);
    Py_XDECREF(arg);
    if (!o) {
        Py_XDECREF(et), Py_XDECREF(ev), Py_XDECREF(tb);
        return -1;
    }
    Py_DECREF(o);
    PyErr_Restore(et, ev, tb);
    return 0;
}

static int before_cb(void *ctx) { /* Ctrl-C: the handler runs here, as between Python loop steps */
    (void)ctx;
    return PyErr_CheckSignals() < 0;
}

static int stop_cb(void *ctx) {
    PyObject *o = PyObject_CallNoArgs(((Python *)ctx)->should_stop);
    if (!o)
        return -1;
    int yes = PyObject_IsTrue(o);
    Py_DECREF(o);
    return yes;
}

static int progress_cb(void *ctx, long long done, long long n_steps) {
    PyObject *o = PyObject_CallFunction(((Python *)ctx)->progress, "LL", done, n_steps);
    Py_XDECREF(o);
    return o ? 0 : -1;
}

/* ------------------------------------------------------------------ run() */
static PyObject *cloop_run(PyObject *self, PyObject *args, PyObject *kw) {
    (void)self;
    static char *names[] = {"table", "components", "record", "bounds", "n_steps", "h", "t_num0", "t_inc", "t_den",
                            "sink", "block_sink", "block_rows", "progress", "should_stop", NULL};
    PyObject *table_list, *comps, *rec, *bounds;
    Python py;
    long long n_steps, t_num0, t_inc, t_den;
    double h;
    Py_ssize_t block_rows;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "O!OOOLdLLLOOnOO", names, &PyList_Type, &table_list, &comps, &rec,
                                     &bounds, &n_steps, &h, &t_num0, &t_inc, &t_den, &py.sink, &py.block_sink,
                                     &block_rows, &py.progress, &py.should_stop))
        return NULL;
    if (block_rows < 1 || !cstep_time_exact(n_steps, t_num0, t_inc, t_den)) {
        PyErr_SetString(PyExc_ValueError, "cloop: the time base or block size is outside what the C loop "
                                          "computes exactly");
        return NULL;
    }
    cstep_system s;
    memset(&s, 0, sizeof s);
    PyObject *ret = NULL;
    Py_ssize_t size = PyList_GET_SIZE(table_list);
    if (cstep_table(&s, (size_t)size) < 0) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < size; i++) {
        s.table[i] = PyFloat_AsDouble(PyList_GET_ITEM(table_list, i));
        if (s.table[i] == -1.0 && PyErr_Occurred())
            goto done;
    }
    if (each(comps, one_component, &s, NULL) || each(rec, one_record, &s, NULL) || each(bounds, one_bound, &s, NULL))
        goto done;
    int blocks = py.block_sink != Py_None;
    cstep_callbacks cb = {&py, blocks ? (size_t)block_rows : 1, rows_cb, before_cb,
                          py.should_stop != Py_None ? stop_cb : NULL, py.progress != Py_None ? progress_cb : NULL};
    cstep_result r = cstep_run(&s, n_steps, h, t_num0, t_inc, t_den, &cb);
    if (r.code == CSTEP_NO_MEMORY)
        PyErr_NoMemory();
    else if (r.code != CSTEP_ABORTED)
        ret = Py_BuildValue("(iLini)", r.code, r.k, r.kind, (Py_ssize_t)r.index, r.status);
    else if (!PyErr_Occurred()) /* every abort here comes from an exception of a callback */
        PyErr_SetString(PyExc_SystemError, "cloop: the C loop stopped without an exception");
    /* the table back into the list: the master's table holds the last values, as after the Python loop */
    for (Py_ssize_t i = 0; i < size; i++) {
        PyObject *x = PyFloat_FromDouble(s.table[i]);
        if (!x) {
            Py_CLEAR(ret);
            break;
        }
        PyList_SetItem(table_list, i, x);
    }
done:
    cstep_free(&s);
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
