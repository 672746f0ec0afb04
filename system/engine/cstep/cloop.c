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

#ifndef _WIN32
#define CLOOP_GUARD 1
#include <errno.h>
#include <pthread.h>
#include <semaphore.h>
#include <signal.h>
#include <time.h>
#include <unistd.h>
#endif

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

/* ------------------------------------------------------------------ the guard
 * While armed (guard_arm, from Python: cloop.py), two things no Python code can do are done here:
 *  - a crash (SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT) writes the rows the core holds to the
 *    run's journal (results.py) and one line naming the FMU call under way, then ends the process
 *    by the same signal (its exit status stays 128 + the signal);
 *  - a stop request (SIGINT, SIGTERM, SIGHUP; passed on to Python's own handler at once) that
 *    finds the process still inside an FMU call `grace` seconds later (an in-process FMU that does
 *    not return: Python can no longer run) writes those rows and one line naming the FMU with
 *    the hint to isolate it, and ends the process with status 130.
 * Only async-signal-safe calls in the handlers; the watchdog is a thread of its own that waits on
 * a semaphore the handler posts. The call under way: cstep_now (the C loop), or one marked by
 * guard_calling (an FMU call made from Python: instantiation, initialisation, terminate). */
#ifdef CLOOP_GUARD
#define MAX_NAMES 256
static volatile sig_atomic_t g_armed, g_in_loop, g_stop_sig;
static int g_journal = -1;
static double g_grace = 1.0;
static char g_note[2048];
static char g_call[512];             /* "component: call" marked from Python; "" none */
static char g_names[MAX_NAMES][128]; /* the C loop's components, in its order */
static int g_fmi3[MAX_NAMES];
static size_t g_n_names;
static struct sigaction g_prev[NSIG];
static const int CRASH_SIGNALS[] = {SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT};
static const int STOP_SIGNALS[] = {SIGINT, SIGTERM, SIGHUP};
static sem_t g_sem;
static int g_thread;
static char g_altstack[1 << 16];
static const char *KIND2[] = {"fmi2SetReal", "fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2GetReal"};
static const char *KIND3[] = {"fmi3SetFloat64", "fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64"};

static size_t put(char *buf, size_t at, size_t cap, const char *s) {
    while (*s && at + 1 < cap)
        buf[at++] = *s++;
    buf[at] = 0;
    return at;
}

static size_t put_ll(char *buf, size_t at, size_t cap, long long v) {
    char digits[24];
    int n = 0;
    unsigned long long u = v < 0 ? (unsigned long long)(-v) : (unsigned long long)v;
    do
        digits[n++] = (char)('0' + u % 10);
    while ((u /= 10) && n < 23);
    if (v < 0 && at + 1 < cap)
        buf[at++] = '-';
    while (n && at + 1 < cap)
        buf[at++] = digits[--n];
    buf[at] = 0;
    return at;
}

static void write_all(int fd, const void *data, size_t n) {
    const char *p = data;
    while (n) {
        ssize_t w = write(fd, p, n);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            return;
        p += w, n -= (size_t)w;
    }
}

static const char *signame(int sig) {
    switch (sig) {
    case SIGSEGV: return "SIGSEGV";
    case SIGBUS: return "SIGBUS";
    case SIGILL: return "SIGILL";
    case SIGFPE: return "SIGFPE";
    case SIGABRT: return "SIGABRT";
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    case SIGHUP: return "SIGHUP";
    default: return "a signal";
    }
}

/* the call under way: "fmi2DoStep" into what, "plant" into name, "communication point 30" into
 * when (or ""); 0 when none is */
static int under_way(char *what, char *name, char *when, size_t cap) {
    what[0] = name[0] = when[0] = 0;
    int kind = cstep_now.kind;
    size_t index = cstep_now.index;
    if (g_in_loop && kind >= 0 && kind <= 4 && index < g_n_names) {
        put(what, 0, cap, (g_fmi3[index] ? KIND3 : KIND2)[kind]);
        put(name, 0, cap, g_names[index]);
        put_ll(when, put(when, 0, cap, "communication point "), cap, cstep_now.k);
        return 1;
    }
    if (g_call[0]) {
        const char *sep = strstr(g_call, ": ");
        if (sep) {
            size_t n = (size_t)(sep - g_call) < cap - 1 ? (size_t)(sep - g_call) : cap - 1;
            memcpy(name, g_call, n);
            name[n] = 0;
            put(what, 0, cap, sep + 2);
        } else {
            put(what, 0, cap, g_call);
        }
        return 1;
    }
    return 0;
}

static void save_rows(void) {
    const double *rows = cstep_now.rows;
    size_t n = cstep_now.n_rows, cols = cstep_now.n_cols;
    if (g_journal >= 0 && g_in_loop && rows && n && cols)
        write_all(g_journal, rows, n * cols * sizeof *rows);
}

static void on_crash(int sig) {
    static char msg[4096], what[512], name[512], when[512];
    size_t at = put(msg, 0, sizeof msg, "error: the process crashed (");
    at = put(msg, at, sizeof msg, signame(sig));
    at = put(msg, at, sizeof msg, sig == SIGABRT ? ": an abort, or a C exit() the exit guard turned into one)"
                                                 : ")");
    if (under_way(what, name, when, sizeof what)) {
        at = put(msg, at, sizeof msg, " in ");
        at = put(msg, at, sizeof msg, what);
        if (name[0]) {
            at = put(msg, at, sizeof msg, " of component ");
            at = put(msg, at, sizeof msg, name);
        }
        if (when[0]) {
            at = put(msg, at, sizeof msg, " (");
            at = put(msg, at, sizeof msg, when);
            at = put(msg, at, sizeof msg, ")");
        }
    } else {
        at = put(msg, at, sizeof msg, " in native code");
    }
    if (g_note[0]) {
        at = put(msg, at, sizeof msg, "; ");
        at = put(msg, at, sizeof msg, g_note);
    }
    at = put(msg, at, sizeof msg, "; an FMU that can crash must run in its own process: isolation = \"process\"\n");
    save_rows();
    write_all(2, msg, at);
    signal(sig, SIG_DFL);
    raise(sig);
}

static void on_stop(int sig, siginfo_t *info, void *ctx) {
    int saved = errno;
    g_stop_sig = sig;
    if (g_thread)
        sem_post(&g_sem);
    const struct sigaction *p = &g_prev[sig];
    if (p->sa_flags & SA_SIGINFO) {
        if (p->sa_sigaction)
            p->sa_sigaction(sig, info, ctx);
    } else if (p->sa_handler != SIG_DFL && p->sa_handler != SIG_IGN && p->sa_handler) {
        p->sa_handler(sig);
    } else if (p->sa_handler == SIG_DFL) {
        signal(sig, SIG_DFL);
        raise(sig);
    }
    errno = saved;
}

static void *watch(void *unused) {
    (void)unused;
    sigset_t all;
    sigfillset(&all);
    pthread_sigmask(SIG_BLOCK, &all, NULL);
    for (;;) {
        if (sem_wait(&g_sem) != 0)
            continue;
        static char what[512], name[512], when[512];
        double waited = 0.0;
        struct timespec tick = {0, 20 * 1000 * 1000};
        while (waited < g_grace && g_armed && under_way(what, name, when, sizeof what)) {
            nanosleep(&tick, NULL);
            waited += 0.02;
        }
        if (!g_armed || !under_way(what, name, when, sizeof what))
            continue; /* it returned: Python stops the run at the next step */
        static char msg[4096];
        size_t at = put(msg, 0, sizeof msg, "interrupted (");
        at = put(msg, at, sizeof msg, signame(g_stop_sig));
        at = put(msg, at, sizeof msg, "): ");
        at = put(msg, at, sizeof msg, name[0] ? "component " : "an FMU call");
        at = put(msg, at, sizeof msg, name);
        at = put(msg, at, sizeof msg, " did not return from ");
        at = put(msg, at, sizeof msg, what);
        if (when[0]) {
            at = put(msg, at, sizeof msg, " (");
            at = put(msg, at, sizeof msg, when);
            at = put(msg, at, sizeof msg, ")");
        }
        at = put(msg, at, sizeof msg, " within ");
        at = put_ll(msg, at, sizeof msg, (long long)(g_grace * 1000.0));
        at = put(msg, at, sizeof msg, " ms of the signal; an FMU in this process cannot be stopped from outside: "
                                      "run it with isolation = \"process\" (its timeout bounds every call)");
        if (g_note[0]) {
            at = put(msg, at, sizeof msg, "; ");
            at = put(msg, at, sizeof msg, g_note);
        }
        at = put(msg, at, sizeof msg, "\n");
        save_rows();
        write_all(2, msg, at);
        _exit(130);
    }
    return NULL;
}

static void install(const int *sigs, size_t n, int stop) {
    for (size_t i = 0; i < n; i++) {
        struct sigaction sa;
        memset(&sa, 0, sizeof sa);
        sigemptyset(&sa.sa_mask);
        if (stop) {
            sa.sa_sigaction = on_stop;
            sa.sa_flags = SA_SIGINFO | SA_RESTART;
        } else {
            sa.sa_handler = on_crash;
            sa.sa_flags = SA_RESETHAND | SA_ONSTACK;
        }
        sigaction(sigs[i], &sa, &g_prev[sigs[i]]);
    }
}

static void restore(const int *sigs, size_t n) {
    for (size_t i = 0; i < n; i++)
        sigaction(sigs[i], &g_prev[sigs[i]], NULL);
}
#endif

/* guard_arm(journal_fd, note, grace): see above; again while armed: a new journal and note */
static PyObject *guard_arm(PyObject *self, PyObject *args) {
    (void)self;
    int fd;
    const char *note;
    double grace;
    if (!PyArg_ParseTuple(args, "isd", &fd, &note, &grace))
        return NULL;
#ifdef CLOOP_GUARD
    g_journal = fd;
    size_t n = strlen(note) < sizeof g_note - 1 ? strlen(note) : sizeof g_note - 1;
    memcpy(g_note, note, n);
    g_note[n] = 0;
    g_grace = grace > 0 ? grace : 1.0;
    if (!g_thread) {
        pthread_t t;
        if (sem_init(&g_sem, 0, 0) == 0 && pthread_create(&t, NULL, watch, NULL) == 0) {
            pthread_detach(t);
            g_thread = 1;
        }
        stack_t ss = {.ss_sp = g_altstack, .ss_size = sizeof g_altstack, .ss_flags = 0};
        sigaltstack(&ss, NULL);
    }
    if (!g_armed) {
        install(CRASH_SIGNALS, sizeof CRASH_SIGNALS / sizeof *CRASH_SIGNALS, 0);
        install(STOP_SIGNALS, sizeof STOP_SIGNALS / sizeof *STOP_SIGNALS, 1);
        g_armed = 1;
    }
    Py_RETURN_TRUE;
#else
    (void)fd, (void)note, (void)grace;
    Py_RETURN_FALSE;
#endif
}

static PyObject *guard_disarm(PyObject *self, PyObject *unused) {
    (void)self, (void)unused;
#ifdef CLOOP_GUARD
    if (g_armed) {
        g_armed = 0;
        restore(CRASH_SIGNALS, sizeof CRASH_SIGNALS / sizeof *CRASH_SIGNALS);
        restore(STOP_SIGNALS, sizeof STOP_SIGNALS / sizeof *STOP_SIGNALS);
    }
    g_journal = -1;
    g_note[0] = 0;
    g_call[0] = 0;
#endif
    Py_RETURN_NONE;
}

/* guard_calling("plant: fmi2ExitInitializationMode") before an FMU call made from Python, None after */
static PyObject *guard_calling(PyObject *self, PyObject *arg) {
    (void)self;
#ifdef CLOOP_GUARD
    if (arg == Py_None) {
        g_call[0] = 0;
        Py_RETURN_NONE;
    }
    Py_ssize_t n;
    const char *text = PyUnicode_AsUTF8AndSize(arg, &n);
    if (!text)
        return NULL;
    if ((size_t)n >= sizeof g_call)
        n = (Py_ssize_t)sizeof g_call - 1;
    g_call[0] = 0; /* the first byte last: a reader sees "" or the whole text */
    if (n > 0)
        memcpy(g_call + 1, text + 1, (size_t)n - 1);
    g_call[n > 0 ? n : 0] = 0;
    g_call[0] = n > 0 ? text[0] : 0;
#else
    (void)arg;
#endif
    Py_RETURN_NONE;
}

/* ------------------------------------------------------------------ run() */
static PyObject *cloop_run(PyObject *self, PyObject *args, PyObject *kw) {
    (void)self;
    static char *kwlist[] = {"table", "components", "record", "bounds", "n_steps", "h", "t_num0", "t_inc", "t_den",
                             "sink", "block_sink", "block_rows", "progress", "should_stop", "names", NULL};
    PyObject *table_list, *comps, *rec, *bounds, *names = Py_None;
    Python py;
    long long n_steps, t_num0, t_inc, t_den;
    double h;
    Py_ssize_t block_rows;
    if (!PyArg_ParseTupleAndKeywords(args, kw, "O!OOOLdLLLOOnOO|O", kwlist, &PyList_Type, &table_list, &comps, &rec,
                                     &bounds, &n_steps, &h, &t_num0, &t_inc, &t_den, &py.sink, &py.block_sink,
                                     &block_rows, &py.progress, &py.should_stop, &names))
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
#ifdef CLOOP_GUARD
    g_n_names = 0;
    for (size_t i = 0; i < s.n_comps && i < MAX_NAMES && names != Py_None; i++) {
        PyObject *nm = PySequence_GetItem(names, (Py_ssize_t)i);
        const char *txt = nm ? PyUnicode_AsUTF8(nm) : NULL;
        if (!txt) {
            Py_XDECREF(nm);
            PyErr_Clear();
            break;
        }
        size_t len = strlen(txt) < sizeof g_names[i] - 1 ? strlen(txt) : sizeof g_names[i] - 1;
        memcpy(g_names[i], txt, len);
        g_names[i][len] = 0;
        g_fmi3[i] = s.comps[i].fmi3;
        g_n_names = i + 1;
        Py_DECREF(nm);
    }
    g_in_loop = 1;
#endif
    cstep_result r = cstep_run(&s, n_steps, h, t_num0, t_inc, t_den, &cb);
#ifdef CLOOP_GUARD
    g_in_loop = 0;
#endif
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
    {"guard_arm", guard_arm, METH_VARARGS, "guard_arm(journal_fd, note, grace): arm the crash and stop guard."},
    {"guard_disarm", guard_disarm, METH_NOARGS, "Disarm the guard (the previous handlers back)."},
    {"guard_calling", guard_calling, METH_O, "Mark an FMU call made from Python (a str), or none (None)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "qcosim_cloop", NULL, -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit_qcosim_cloop(void) { return PyModule_Create(&module); }
