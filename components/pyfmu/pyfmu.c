/* The FMI 2.0 co-simulation layer of the project's Python FMUs (replaces pythonfmu 0.7.0's
 * export binary inside the FMUs system/build.py packs; docs/python_fmus.md).
 *
 * One library per FMU (binaries/linux64/<modelIdentifier>.so). fmi2Instantiate reads
 * resources/slavemodule.txt, puts resources/ on sys.path, imports that module (a fresh copy of
 * the script when the module is already imported from another extraction), picks the class
 * deriving from Fmi2Slave with the deepest MRO and instantiates it with the keyword arguments
 * pythonfmu passes (instance_name, resources, visible) plus fmi_layer="qcosim-pyfmu". Every FMI
 * call then calls the instance's Python method, cached as a bound method per instance; for a
 * class that lists them in `_qcosim_fast` (ProjectSlave), fmi2GetReal, fmi2SetReal and
 * fmi2DoStep are done in C with the same effect (the fast paths, below).
 *
 * Rules of our own (pythonfmu differs on each):
 *  - status: an exception in Python code gives fmi2Error with "Type: message" in the FMI log;
 *    otherwise the call returns the worst status the Python code logged during it (a logged
 *    error makes a setter or exitInitializationMode return fmi2Error); do_step returning False
 *    without a logged error gives fmi2Discard (and fmi2Terminated = true).
 *  - the instance is never freed on an error path: only fmi2FreeInstance frees it.
 *  - messages with status >= warning always reach the host logger; ok messages only with
 *    logging on (fmi2SetDebugLogging categories filter both). The text is passed as "%s"
 *    (the logger's message is a printf format: a '%' in a path must not be read as one).
 *  - the resource location is a file URI: "file:///p", "file://localhost/p" or "file:/p",
 *    percent-decoded (spaces, '%', '#', UTF-8); a plain path is taken as it is.
 *  - a C host: Python is initialised once (libpython made global first so that extension
 *    modules such as numpy resolve its symbols), the GIL released, and never finalised; the
 *    library is linked with -z nodelete so neither it nor libpython is unmapped at dlclose.
 *    Its home is the installation of the libpython linked, not what PATH, PYTHONHOME or the
 *    working directory suggest (ensure_python).
 *  - the GIL is taken with PyGILState_Ensure in every call (the host may be Python, e.g. fmpy).
 */
#define _GNU_SOURCE /* dladdr, RTLD_NOLOAD */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fmi2Functions.h"

#ifndef QPY_LIBPYTHON
#define QPY_LIBPYTHON "" /* soname of the libpython to promote to global scope in a C host */
#endif

#define QPY_LAYER "qcosim-pyfmu"
#define QPY_VR_SLOTS 8 /* cached value-reference tuples per instance (a master reuses its arrays) */

/* ------------------------------------------------------------------------- instance */
typedef struct {
    size_t n;
    fmi2ValueReference *vr;
    PyObject *tuple;
} VrSlot;

enum { M_SETUP, M_ENTER, M_EXIT, M_STEP, M_TERMINATE, M_GET_REAL, M_SET_REAL, M_GET_INTEGER,
       M_SET_INTEGER, M_GET_BOOLEAN, M_SET_BOOLEAN, M_GET_STRING, M_SET_STRING, M_GET_STATE,
       M_SET_STATE, M_STATE_TO_BYTES, M_STATE_FROM_BYTES, M_COUNT };

static const char *const METHOD_NAMES[M_COUNT] = {
    "setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step",
    "terminate", "get_real", "set_real", "get_integer", "set_integer", "get_boolean",
    "set_boolean", "get_string", "set_string", "_get_fmu_state", "_set_fmu_state",
    "_fmu_state_to_bytes", "_fmu_state_from_bytes"};

/* The fast paths (a rule of our own, docs/python_fmus.md): a slave whose class lists a method in
 * `_qcosim_fast` (components/common/fmi.py: ProjectSlave, unless a subclass overrides the method)
 * has fmi2GetReal, fmi2SetReal or fmi2DoStep done here in C with the same effect on its plain
 * attributes; these are the Python methods the C code calls instead. */
enum { F_REFRESH, F_COMPUTE, F_STEP, F_REPORT, F_COUNT };
static const char *const FAST_NAMES[F_COUNT] = {"_refresh", "compute_outputs", "step", "_report"};

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    char *resources; /* decoded file-system path of resources/ */
    int visible;
    int logging_on;
    size_t n_categories;
    char **categories;
    PyObject *cls;
    PyObject *inst;
    PyObject *log_queue;
    PyObject *method[M_COUNT];
    PyObject *fast[F_COUNT]; /* bound methods of the fast paths (NULL when not fast) */
    int fast_get, fast_set, fast_step;
    PyObject *strings; /* the list of the last getString: keeps the returned UTF-8 alive */
    VrSlot slot[QPY_VR_SLOTS];
    unsigned next_slot;
    double last_successful_time;
    int terminated;
} Inst;

/* FMU state: a box that fmi2GetFMUstate may overwrite in place (FMI 2.0, 2.1.8) */
typedef struct {
    unsigned magic;
    PyObject *obj;
    PyObject *bytes; /* cached serialisation (fmi2SerializedFMUstateSize, then Serialize) */
} StateBox;
#define STATE_MAGIC 0x51505953u

/* ------------------------------------------------------------------------- logging */
static int category_enabled(const Inst *in, const char *cat) {
    if (in->n_categories == 0)
        return 1;
    for (size_t i = 0; i < in->n_categories; i++)
        if (cat && strcmp(in->categories[i], cat) == 0)
            return 1;
    return 0;
}

static const char *status_category(fmi2Status s) {
    switch (s) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void emit(const Inst *in, fmi2Status s, const char *cat, const char *text) {
    if (!in->cb.logger)
        return;
    if (!cat || !*cat)
        cat = status_category(s);
    if (s == fmi2OK && !in->logging_on)
        return;
    if (!category_enabled(in, cat) && s == fmi2OK)
        return;
    in->cb.logger(in->cb.componentEnvironment, in->name, s, cat, "%s", text ? text : "");
}

static void emitf(const Inst *in, fmi2Status s, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(in, s, NULL, buf);
}

static fmi2Status worst(fmi2Status a, fmi2Status b) {
    /* fmi2Pending (5) is never produced here */
    return a > b ? a : b;
}

/* Forward the instance's queued LogMsg objects; returns the worst status among them. */
static fmi2Status drain_log(Inst *in) {
    fmi2Status st = fmi2OK;
    PyObject *q = in->log_queue;
    if (!q || !PyList_Check(q))
        return st;
    Py_ssize_t n = PyList_GET_SIZE(q);
    if (n == 0)
        return st;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *m = PyList_GET_ITEM(q, i);
        PyObject *status = PyObject_GetAttrString(m, "status");
        PyObject *category = PyObject_GetAttrString(m, "category");
        PyObject *msg = PyObject_GetAttrString(m, "msg");
        long s = status ? PyLong_AsLong(status) : (long)fmi2Error;
        if (s < 0 || s > fmi2Fatal)
            s = fmi2Error;
        PyErr_Clear();
        const char *cat = (category && PyUnicode_Check(category)) ? PyUnicode_AsUTF8(category) : NULL;
        PyErr_Clear();
        PyObject *text = msg ? PyObject_Str(msg) : NULL;
        const char *t = text ? PyUnicode_AsUTF8(text) : NULL;
        PyErr_Clear();
        emit(in, (fmi2Status)s, cat, t ? t : "(message not readable)");
        st = worst(st, (fmi2Status)s);
        Py_XDECREF(text);
        Py_XDECREF(status);
        Py_XDECREF(category);
        Py_XDECREF(msg);
    }
    PyList_SetSlice(q, 0, n, NULL);
    PyErr_Clear();
    return st;
}

/* The pending Python exception as one log line "where: Type: message"; clears it. */
static void log_exception(const Inst *in, const char *where) {
    PyObject *type = NULL, *value = NULL, *tb = NULL;
#if PY_VERSION_HEX >= 0x030C0000
    value = PyErr_GetRaisedException();
    if (value)
        type = (PyObject *)Py_TYPE(value), Py_INCREF(type);
#else
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
#endif
    const char *tname = type && PyType_Check(type) ? ((PyTypeObject *)type)->tp_name : "error";
    PyObject *s = value ? PyObject_Str(value) : NULL;
    const char *text = s ? PyUnicode_AsUTF8(s) : NULL;
    if (!text)
        PyErr_Clear();
    emitf(in, fmi2Error, "%s: %s: %s", where, tname, text ? text : "(no message)");
    Py_XDECREF(s);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
}

/* Common end of a call: exception -> fmi2Error, else the worst logged status. */
static fmi2Status finish(Inst *in, PyObject *result, const char *where) {
    fmi2Status st = fmi2OK;
    if (!result && PyErr_Occurred()) {
        log_exception(in, where);
        st = fmi2Error;
    }
    return worst(st, drain_log(in));
}

/* ------------------------------------------------------------------------- Python start */
/* Which Python a C host gets (docs/python_fmus.md, "Which Python a host gets"): the
 * installation of the libpython this library is linked with, whatever the host's PATH,
 * PYTHONHOME or working directory. Left to itself, an embedded Python takes its prefix from the
 * first "python3" on PATH (Debian's /usr/bin/python3 for a plain system PATH) and loads that
 * installation's standard library into our libpython: "No module named 'math'". So the layer
 * sets PyConfig.home and .executable itself and ignores the PYTHON* variables (use_environment
 * 0): a PYTHONHOME or PYTHONPATH left by a tool for its own Python must not replace ours.
 * PYTHONPATH is then added back after the standard library (PYTHON_PATH_SOURCE), since it is
 * how a host names the site-packages of the environment with numpy. What build.py records
 * (-D): the prefix at build time, and paths relative to it, which hold for a moved installation. */
#ifndef QPY_PREFIX
#define QPY_PREFIX "" /* sys.base_prefix at build time */
#endif
#ifndef QPY_LIB_TO_PREFIX
#define QPY_LIB_TO_PREFIX ".." /* from the folder of libpython (symlinks resolved) to the prefix */
#endif
#ifndef QPY_EXEC_PREFIX_REL
#define QPY_EXEC_PREFIX_REL "." /* exec_prefix relative to the prefix */
#endif
#define QPY_STR_(x) #x
#define QPY_STR(x) QPY_STR_(x)
#define QPY_VERSION QPY_STR(PY_MAJOR_VERSION) "." QPY_STR(PY_MINOR_VERSION)
#ifndef QPY_STDLIB_REL
#define QPY_STDLIB_REL "lib/python" QPY_VERSION /* the standard library (the folder of os.py) */
#endif
#ifndef QPY_EXECUTABLE_REL
#define QPY_EXECUTABLE_REL "bin/python" QPY_VERSION /* the installation's python: sys.executable */
#endif

static pthread_mutex_t init_lock = PTHREAD_MUTEX_INITIALIZER;

/* a + "/" + b into out[PATH_MAX]; -1 when it does not fit */
static int join(char *out, const char *a, const char *b) {
    int n = snprintf(out, PATH_MAX, "%s/%s", a, b);
    return n > 0 && n < PATH_MAX ? 0 : -1;
}

static int is_file(const char *p) {
    struct stat st;
    return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

/* whether prefix holds the standard library of our Python (os.py: Python's own landmark) */
static int has_stdlib(const char *prefix) {
    char lib[PATH_MAX], os_py[PATH_MAX];
    return join(lib, prefix, QPY_STDLIB_REL) == 0 && join(os_py, lib, "os.py") == 0 && is_file(os_py);
}

/* The prefix around the libpython actually loaded (dladdr on one of its functions; the
 * library's real path, so a symlink to it counts where it points), or "" when libpython is not
 * a library of its own (a static Python: the symbols are the host executable's). */
static void loaded_prefix(char *out) {
    Dl_info info;
    char lib[PATH_MAX], up[PATH_MAX];
    out[0] = '\0';
    if (!QPY_LIBPYTHON[0] || !dladdr((void *)&Py_InitializeFromConfig, &info) || !info.dli_fname)
        return;
    const char *base = strrchr(info.dli_fname, '/');
    if (strcmp(base ? base + 1 : info.dli_fname, QPY_LIBPYTHON) != 0 || !realpath(info.dli_fname, lib))
        return;
    *strrchr(lib, '/') = '\0'; /* a real path is absolute: it has a '/' */
    if (join(up, lib[0] ? lib : "/", QPY_LIB_TO_PREFIX) != 0 || !realpath(up, out))
        out[0] = '\0';
}

/* The prefix to start from: the loaded library's when its standard library is there (a moved
 * installation is used where it is now), else the one recorded at build time when its standard
 * library is there (a libpython copied away alone, e.g. found through LD_LIBRARY_PATH); with
 * neither, the loaded one, so that Python's failure names the folder that lacks it. */
static void python_prefix(char *out) {
    char loaded[PATH_MAX];
    loaded_prefix(loaded);
    const char *p = loaded[0] && has_stdlib(loaded)        ? loaded
                    : QPY_PREFIX[0] && has_stdlib(QPY_PREFIX) ? QPY_PREFIX
                    : loaded[0]                            ? loaded
                                                           : QPY_PREFIX;
    snprintf(out, PATH_MAX, "%s", p);
}

/* "home = X" of a pyvenv.cfg into out[PATH_MAX]; 0 when there is one */
static int venv_home(const char *cfg, char *out) {
    FILE *f = fopen(cfg, "r");
    char line[PATH_MAX + 64];
    int found = -1;
    if (!f)
        return -1;
    while (found < 0 && fgets(line, sizeof line, f)) {
        char *eq = strchr(line, '=');
        if (!eq)
            continue;
        char *k = line, *ke = eq, *v = eq + 1;
        while (*k == ' ' || *k == '\t')
            k++;
        while (ke > k && (ke[-1] == ' ' || ke[-1] == '\t'))
            ke--;
        if (ke - k != 4 || strncasecmp(k, "home", 4) != 0)
            continue;
        while (*v == ' ' || *v == '\t')
            v++;
        v[strcspn(v, "\r\n")] = '\0';
        for (size_t n = strlen(v); n > 0 && (v[n - 1] == ' ' || v[n - 1] == '\t'); n--)
            v[n - 1] = '\0';
        found = snprintf(out, PATH_MAX, "%s", v) < PATH_MAX ? 0 : -1;
    }
    fclose(f);
    return found;
}

/* The first python3 on PATH when it belongs to a virtual environment of our installation (its
 * pyvenv.cfg's home is our bin folder): a host started from an activated venv then gets that
 * venv's site-packages, as its python3 would. Any other first python3 (another installation)
 * is not used at all. Only absolute PATH entries count: the working directory must not matter. */
static int path_venv_python(const char *bin_real, char *out) {
    const char *path = getenv("PATH");
    while (path && *path) {
        const char *end = strchr(path, ':');
        size_t n = end ? (size_t)(end - path) : strlen(path);
        char dir[PATH_MAX], exe[PATH_MAX], cfg[PATH_MAX], home[PATH_MAX], home_real[PATH_MAX];
        if (n > 0 && path[0] == '/' && n < PATH_MAX) {
            memcpy(dir, path, n);
            while (n > 1 && dir[n - 1] == '/')
                n--;
            dir[n] = '\0';
            if (join(exe, dir, "python3") == 0 && access(exe, X_OK) == 0 && is_file(exe)) {
                /* as site.py looks: pyvenv.cfg beside the executable, then one folder up */
                int ok = join(cfg, dir, "pyvenv.cfg") == 0 && venv_home(cfg, home) == 0;
                if (!ok) {
                    *strrchr(dir, '/') = '\0';
                    ok = join(cfg, dir, "pyvenv.cfg") == 0 && venv_home(cfg, home) == 0;
                }
                if (!ok || !realpath(home, home_real) || strcmp(home_real, bin_real) != 0)
                    return -1; /* the first python3 is not one of ours: no venv */
                snprintf(out, PATH_MAX, "%s", exe);
                return 0;
            }
        }
        path = end ? end + 1 : NULL;
    }
    return -1;
}

/* PYTHONPATH, which use_environment = 0 made Python ignore, added back where it cannot shadow
 * the standard library: after it and before the site-packages (where a plain Python puts it
 * before both). Entries that are already on sys.path stay where they are. */
static const char *PYTHON_PATH_SOURCE =
    "import os, site, sys\n"
    "extra = [os.path.abspath(p) for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]\n"
    "extra = [p for i, p in enumerate(extra) if p not in sys.path and p not in extra[:i]]\n"
    "sites = set(site.getsitepackages() + [site.getusersitepackages()])\n"
    "at = next((i for i, p in enumerate(sys.path) if p in sites), len(sys.path))\n"
    "sys.path[at:at] = extra\n";

/* config.<field> = text (a file-system path: bytes, decoded as Python decodes paths) */
static PyStatus set_path(PyConfig *config, wchar_t **field, const char *text) {
    return PyConfig_SetBytesString(config, field, text);
}

static int ensure_python(char *err, size_t nerr) {
    if (Py_IsInitialized())
        return 0;
    pthread_mutex_lock(&init_lock);
    if (!Py_IsInitialized()) {
        /* a C host loaded us RTLD_LOCAL: extension modules need libpython's symbols globally */
        void *h = NULL;
        if (QPY_LIBPYTHON[0])
            h = dlopen(QPY_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD);
        if (!h) {
            Dl_info info;
            if (dladdr((void *)&Py_IsInitialized, &info) && info.dli_fname)
                h = dlopen(info.dli_fname, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD);
        }
        (void)h; /* kept open on purpose: never unloaded */
        char prefix[PATH_MAX], home[2 * PATH_MAX + 1];
        python_prefix(prefix);
        PyConfig config;
        PyConfig_InitPythonConfig(&config);
        config.install_signal_handlers = 0; /* the host owns the signals */
        config.parse_argv = 0;
        config.use_environment = 0; /* set before the first set_path, which pre-initialises with it */
        PyStatus status = PyStatus_Ok();
        snprintf(home, sizeof home, "%s", prefix[0] ? prefix : "(not set)");
        if (prefix[0]) {
            /* "prefix:exec_prefix" is Python's form of home for the two when they differ */
            char exec_rel[PATH_MAX], exec_real[PATH_MAX];
            if (strcmp(QPY_EXEC_PREFIX_REL, ".") != 0 && join(exec_rel, prefix, QPY_EXEC_PREFIX_REL) == 0 &&
                realpath(exec_rel, exec_real) && strcmp(exec_real, prefix) != 0)
                snprintf(home, sizeof home, "%s:%s", prefix, exec_real);
            status = set_path(&config, &config.home, home);
            /* sys.executable: an activated venv's python3, else the installation's own python
             * (even where a moved libpython left it behind: a missing file fails plainly, where
             * the python3 that getpath would take from PATH, all that home alone leaves, is
             * another installation that subprocess and multiprocessing would start) */
            char own[PATH_MAX], bin[PATH_MAX], bin_real[PATH_MAX], exe[PATH_MAX];
            const char *chosen = NULL;
            if (join(own, prefix, QPY_EXECUTABLE_REL) == 0) {
                snprintf(bin, sizeof bin, "%s", own);
                *strrchr(bin, '/') = '\0'; /* own is prefix + "/" + ... */
                chosen = realpath(bin, bin_real) && path_venv_python(bin_real, exe) == 0 ? exe : own;
            }
            if (!PyStatus_Exception(status) && chosen)
                status = set_path(&config, &config.executable, chosen);
        }
        if (!PyStatus_Exception(status))
            status = Py_InitializeFromConfig(&config);
        PyConfig_Clear(&config);
        if (PyStatus_Exception(status)) {
            snprintf(err, nerr, "cannot initialise Python: %s%s%s (home %.300s)",
                     status.func ? status.func : "", status.func ? ": " : "",
                     status.err_msg ? status.err_msg : "unknown error", home);
            pthread_mutex_unlock(&init_lock);
            return -1;
        }
        PyObject *globals = PyDict_New();
        PyObject *r = globals ? PyRun_String(PYTHON_PATH_SOURCE, Py_file_input, globals, globals) : NULL;
        if (!r)
            PyErr_Clear(); /* PYTHONPATH not applied: packages from it are then missing, reported at import */
        Py_XDECREF(r);
        Py_XDECREF(globals);
        (void)PyEval_SaveThread(); /* release the GIL; the thread state lives for ever */
    }
    pthread_mutex_unlock(&init_lock);
    return 0;
}

/* ------------------------------------------------------------------------- helpers */
static char *dup_str(const char *s) {
    size_t n = strlen(s ? s : "");
    char *d = malloc(n + 1);
    if (d)
        memcpy(d, s ? s : "", n + 1);
    return d;
}

static int hexval(int c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* file URI (or plain path) -> decoded path without a trailing '/'; NULL if not a local file */
static char *uri_to_path(const char *uri) {
    const char *p = uri;
    if (!p || !*p)
        return NULL;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0)
                p += 9;
            else if (*p != '/')
                return NULL; /* a remote host */
        }
        if (*p != '/')
            return NULL;
    }
    char *out = malloc(strlen(p) + 1);
    if (!out)
        return NULL;
    size_t k = 0;
    for (size_t i = 0; p[i]; i++) {
        int hi, lo;
        if (p[i] == '%' && (hi = hexval((unsigned char)p[i + 1])) >= 0 &&
            (lo = hexval((unsigned char)p[i + 2])) >= 0) {
            out[k++] = (char)(hi * 16 + lo);
            i += 2;
        } else {
            out[k++] = p[i];
        }
    }
    while (k > 1 && out[k - 1] == '/')
        k--;
    out[k] = '\0';
    return out;
}

/* The Python code that finds the FMU class, run once per instantiation (not on the hot path). */
static const char *LOADER_SOURCE =
    "import importlib.util, os, sys\n"
    "def load(resources, stem):\n"
    "    if resources not in sys.path:\n"
    "        sys.path.insert(0, resources)\n"
    "    script = os.path.join(resources, stem + '.py')\n"
    "    mod = sys.modules.get(stem)\n"
    "    fresh = mod is None\n"
    "    if not fresh and os.path.dirname(os.path.abspath(getattr(mod, '__file__', '') or '')) != resources:\n"
    "        fresh = True   # imported from another extraction (maybe deleted since): run this one\n"
    "    if fresh:\n"
    "        spec = importlib.util.spec_from_file_location(stem, script)\n"
    "        mod = importlib.util.module_from_spec(spec)\n"
    "        if stem not in sys.modules:\n"
    "            sys.modules[stem] = mod\n"
    "        try:\n"
    "            spec.loader.exec_module(mod)\n"
    "        except BaseException:\n"
    "            if sys.modules.get(stem) is mod:\n"
    "                del sys.modules[stem]\n"
    "            raise\n"
    "    best, depth = None, 0\n"
    "    for value in list(vars(mod).values()):\n"
    "        if isinstance(value, type):\n"
    "            for i, base in enumerate(value.__mro__):\n"
    "                if i > depth and base.__name__ == 'Fmi2Slave':\n"
    "                    best, depth = value, i\n"
    "    if best is None:\n"
    "        raise ImportError(f'{script}: no class deriving from Fmi2Slave')\n"
    "    return best\n";

static PyObject *loader_fn = NULL; /* per loaded library copy; lives for ever */

static PyObject *get_loader(void) {
    if (loader_fn)
        return loader_fn;
    PyObject *globals = PyDict_New();
    if (!globals)
        return NULL;
    if (PyDict_SetItemString(globals, "__builtins__", PyEval_GetBuiltins()) < 0) {
        Py_DECREF(globals);
        return NULL;
    }
    PyObject *r = PyRun_String(LOADER_SOURCE, Py_file_input, globals, globals);
    if (!r) {
        Py_DECREF(globals);
        return NULL;
    }
    Py_DECREF(r);
    loader_fn = PyDict_GetItemString(globals, "load");
    Py_XINCREF(loader_fn);
    Py_DECREF(globals);
    return loader_fn;
}

static void release_python(Inst *in) {
    for (int i = 0; i < M_COUNT; i++)
        Py_CLEAR(in->method[i]);
    for (int i = 0; i < F_COUNT; i++)
        Py_CLEAR(in->fast[i]);
    in->fast_get = in->fast_set = in->fast_step = 0;
    for (int i = 0; i < QPY_VR_SLOTS; i++) {
        Py_CLEAR(in->slot[i].tuple);
        free(in->slot[i].vr);
        in->slot[i].vr = NULL;
        in->slot[i].n = 0;
    }
    Py_CLEAR(in->strings);
    Py_CLEAR(in->log_queue);
    Py_CLEAR(in->inst);
}

/* ---- the fast paths: attribute names interned once (the library's lifetime) */
enum { A_VALUES, A_SETTABLE, A_FT_MASK, A_DIRTY, A_INITIALIZING, A_PARAMS_DIRTY, A_ERROR, A_TIME,
       A_COUNT };
static const char *const ATTR_NAMES[A_COUNT] = {"values", "_settable", "_ft_mask", "_dirty",
                                                "_initializing", "_params_dirty", "_error", "time"};
static PyObject *attr_name[A_COUNT];
static PyObject *where_get_real; /* "getReal": what _refresh reports an error with */

static int intern_names(void) {
    for (int i = 0; i < A_COUNT; i++)
        if (!attr_name[i] && !(attr_name[i] = PyUnicode_InternFromString(ATTR_NAMES[i])))
            return -1;
    if (!where_get_real && !(where_get_real = PyUnicode_InternFromString("getReal")))
        return -1;
    return 0;
}

/* Which methods the class lets us do in C (its `_qcosim_fast`), and their helpers; 0 on success.
 * A class without `_qcosim_fast` (any pythonfmu-style slave) keeps every method call. */
static int setup_fast(Inst *in) {
    in->fast_get = in->fast_set = in->fast_step = 0;
    PyObject *names = PyObject_GetAttrString((PyObject *)Py_TYPE(in->inst), "_qcosim_fast");
    if (!names) {
        PyErr_Clear();
        return 0;
    }
    int ok = PyTuple_Check(names) && intern_names() == 0;
    int flags[3] = {0, 0, 0};
    const char *const which[3] = {"get_real", "set_real", "do_step"};
    for (int k = 0; ok && k < 3; k++) {
        PyObject *w = PyUnicode_FromString(which[k]);
        flags[k] = w ? PySequence_Contains(names, w) : -1;
        Py_XDECREF(w);
        if (flags[k] < 0)
            ok = 0;
    }
    Py_DECREF(names);
    if (!ok) {
        PyErr_Clear();
        return 0;
    }
    for (int i = 0; i < F_COUNT; i++) {
        in->fast[i] = PyObject_GetAttrString(in->inst, FAST_NAMES[i]);
        if (!in->fast[i]) {
            PyErr_Clear();
            for (int j = 0; j < F_COUNT; j++)
                Py_CLEAR(in->fast[j]);
            return 0;
        }
    }
    in->fast_get = flags[0], in->fast_set = flags[1], in->fast_step = flags[2];
    return 0;
}

/* truth of a plain attribute: 1, 0, or -1 (exception cleared: the caller takes the slow path) */
static int attr_truth(PyObject *inst, int a) {
    PyObject *o = PyObject_GetAttr(inst, attr_name[a]);
    if (!o) {
        PyErr_Clear();
        return -1;
    }
    int t = o == Py_True ? 1 : o == Py_False ? 0 : PyObject_IsTrue(o);
    Py_DECREF(o);
    if (t < 0)
        PyErr_Clear();
    return t;
}

/* Create the Python instance and cache its methods; 0 on success (exception pending on -1). */
static int make_instance(Inst *in) {
    PyObject *kwargs = Py_BuildValue("{s:s,s:N,s:O,s:s}", "instance_name", in->name, "resources",
                                     PyUnicode_DecodeFSDefault(in->resources), "visible",
                                     in->visible ? Py_True : Py_False, "fmi_layer", QPY_LAYER);
    if (!kwargs)
        return -1;
    PyObject *args = PyTuple_New(0);
    in->inst = args ? PyObject_Call(in->cls, args, kwargs) : NULL;
    Py_XDECREF(args);
    Py_DECREF(kwargs);
    if (!in->inst)
        return -1;
    in->log_queue = PyObject_CallMethod(in->inst, "_get_log_queue", NULL);
    if (!in->log_queue)
        return -1;
    for (int i = 0; i < M_COUNT; i++) {
        in->method[i] = PyObject_GetAttrString(in->inst, METHOD_NAMES[i]);
        if (!in->method[i])
            return -1;
    }
    in->terminated = 0;
    return setup_fast(in);
}

/* A tuple of the value references, cached per distinct array (new reference). */
static PyObject *vr_tuple(Inst *in, const fmi2ValueReference vr[], size_t nvr) {
    for (int i = 0; i < QPY_VR_SLOTS; i++) {
        VrSlot *s = &in->slot[i];
        if (s->tuple && s->n == nvr && (nvr == 0 || memcmp(s->vr, vr, nvr * sizeof *vr) == 0)) {
            Py_INCREF(s->tuple);
            return s->tuple;
        }
    }
    PyObject *t = PyTuple_New((Py_ssize_t)nvr);
    if (!t)
        return NULL;
    for (size_t k = 0; k < nvr; k++) {
        PyObject *o = PyLong_FromUnsignedLong(vr[k]);
        if (!o) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, (Py_ssize_t)k, o);
    }
    VrSlot *s = &in->slot[in->next_slot++ % QPY_VR_SLOTS];
    fmi2ValueReference *copy = malloc(nvr ? nvr * sizeof *vr : 1);
    if (copy) {
        if (nvr)
            memcpy(copy, vr, nvr * sizeof *vr);
        Py_XDECREF(s->tuple);
        free(s->vr);
        s->vr = copy;
        s->n = nvr;
        s->tuple = t;
        Py_INCREF(t);
    }
    return t;
}

static PyObject *call1(PyObject *f, PyObject *a) {
    PyObject *args[1] = {a};
    return PyObject_Vectorcall(f, args, 1, NULL);
}

static PyObject *call2(PyObject *f, PyObject *a, PyObject *b) {
    PyObject *args[2] = {a, b};
    return PyObject_Vectorcall(f, args, 2, NULL);
}

#define INST(c, fn)                                                   \
    Inst *in = (Inst *)(c);                                           \
    if (!in)                                                          \
        return fmi2Error;                                             \
    if (!in->inst) {                                                  \
        emitf(in, fmi2Error, "%s: the instance has no Python object " \
              "(a failed fmi2Reset)", fn);                            \
        return fmi2Error;                                             \
    }

/* ------------------------------------------------------------------------- FMI functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

static void free_categories(Inst *in) {
    for (size_t i = 0; i < in->n_categories; i++)
        free(in->categories[i]);
    free(in->categories);
    in->categories = NULL;
    in->n_categories = 0;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Inst *in = (Inst *)c;
    if (!in)
        return fmi2Error;
    in->logging_on = loggingOn != fmi2False;
    free_categories(in);
    if (nCategories > 0 && categories) {
        in->categories = calloc(nCategories, sizeof(char *));
        if (!in->categories)
            return fmi2Error;
        for (size_t i = 0; i < nCategories; i++)
            in->categories[in->n_categories++] = dup_str(categories[i]);
    }
    return fmi2OK;
}

static void free_inst(Inst *in) {
    if (!in)
        return;
    free_categories(in);
    free(in->name);
    free(in->resources);
    free(in);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuGUID; /* the modelDescription and the class are packed together */
    Inst *in = calloc(1, sizeof *in);
    if (!in)
        return NULL;
    if (functions)
        in->cb = *functions;
    in->name = dup_str(instanceName ? instanceName : "?");
    in->visible = visible != fmi2False;
    in->logging_on = loggingOn != fmi2False;
    in->last_successful_time = 0.0;
    if (!in->name) {
        free_inst(in);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        emitf(in, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only");
        free_inst(in);
        return NULL;
    }
    in->resources = uri_to_path(fmuResourceLocation);
    if (!in->resources) {
        emitf(in, fmi2Error, "fmi2Instantiate: resource location %s is not a local file URI or path",
              fmuResourceLocation ? fmuResourceLocation : "(null)");
        free_inst(in);
        return NULL;
    }
    char err[512];
    if (ensure_python(err, sizeof err) != 0) {
        emitf(in, fmi2Fatal, "fmi2Instantiate: %s", err);
        free_inst(in);
        return NULL;
    }

    /* resources/slavemodule.txt: the module to import (pythonfmu's layout) */
    size_t n = strlen(in->resources) + sizeof "/slavemodule.txt";
    char *path = malloc(n);
    char stem[256] = "";
    FILE *f = path ? (snprintf(path, n, "%s/slavemodule.txt", in->resources), fopen(path, "r")) : NULL;
    if (f) {
        if (!fgets(stem, sizeof stem, f))
            stem[0] = '\0';
        fclose(f);
    }
    stem[strcspn(stem, "\r\n \t")] = '\0';
    if (!stem[0]) {
        emitf(in, fmi2Error, "fmi2Instantiate: cannot read the module name from %s",
              path ? path : "slavemodule.txt");
        free(path);
        free_inst(in);
        return NULL;
    }
    free(path);

    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *loader = get_loader();
    PyObject *res = loader ? PyUnicode_DecodeFSDefault(in->resources) : NULL;
    PyObject *mod = res ? PyUnicode_FromString(stem) : NULL;
    in->cls = mod ? call2(loader, res, mod) : NULL;
    Py_XDECREF(res);
    Py_XDECREF(mod);
    if (!in->cls || make_instance(in) != 0) {
        log_exception(in, "fmi2Instantiate");
        drain_log(in);
        release_python(in);
        Py_CLEAR(in->cls);
        PyGILState_Release(g);
        free_inst(in);
        return NULL;
    }
    fmi2Status st = drain_log(in);
    PyGILState_Release(g);
    if (st >= fmi2Error) {
        fmi2FreeInstance(in);
        return NULL;
    }
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst *in = (Inst *)c;
    if (!in)
        return;
    if (Py_IsInitialized()) {
        PyGILState_STATE g = PyGILState_Ensure();
        drain_log(in);
        release_python(in);
        Py_CLEAR(in->cls);
        PyGILState_Release(g);
    }
    free_inst(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INST(c, "fmi2SetupExperiment");
    PyGILState_STATE g = PyGILState_Ensure();
    in->last_successful_time = startTime;
    PyObject *args[3] = {PyFloat_FromDouble(startTime),
                         stopTimeDefined ? PyFloat_FromDouble(stopTime) : (Py_INCREF(Py_None), Py_None),
                         toleranceDefined ? PyFloat_FromDouble(tolerance) : (Py_INCREF(Py_None), Py_None)};
    PyObject *r = (args[0] && args[1] && args[2]) ? PyObject_Vectorcall(in->method[M_SETUP], args, 3, NULL) : NULL;
    for (int i = 0; i < 3; i++)
        Py_XDECREF(args[i]);
    fmi2Status st = finish(in, r, "fmi2SetupExperiment");
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

static fmi2Status call0(Inst *in, int m, const char *where) {
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *r = PyObject_CallNoArgs(in->method[m]);
    fmi2Status st = finish(in, r, where);
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INST(c, "fmi2EnterInitializationMode");
    return call0(in, M_ENTER, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INST(c, "fmi2ExitInitializationMode");
    return call0(in, M_EXIT, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INST(c, "fmi2Terminate");
    return call0(in, M_TERMINATE, "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component c) {
    Inst *in = (Inst *)c;
    if (!in)
        return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    drain_log(in);
    release_python(in);
    fmi2Status st = fmi2OK;
    if (make_instance(in) != 0) { /* pythonfmu's Reset: a new instance of the class */
        log_exception(in, "fmi2Reset");
        release_python(in);
        st = fmi2Error;
    } else {
        st = drain_log(in);
    }
    in->last_successful_time = 0.0;
    PyGILState_Release(g);
    return st;
}

/* ---- getters and setters */
typedef PyObject *(*ToPy)(const void *values, size_t k);
static PyObject *real_to_py(const void *v, size_t k) { return PyFloat_FromDouble(((const fmi2Real *)v)[k]); }
static PyObject *int_to_py(const void *v, size_t k) { return PyLong_FromLong(((const fmi2Integer *)v)[k]); }
static PyObject *bool_to_py(const void *v, size_t k) { return PyBool_FromLong(((const fmi2Boolean *)v)[k]); }
static PyObject *str_to_py(const void *v, size_t k) {
    const char *s = ((const fmi2String *)v)[k];
    return PyUnicode_FromString(s ? s : "");
}

static fmi2Status set_values(Inst *in, int m, const fmi2ValueReference vr[], size_t nvr,
                             const void *values, ToPy conv, const char *where) {
    if (nvr == 0)
        return fmi2OK;
    if (!vr || !values) {
        emitf(in, fmi2Error, "%s: NULL array for %zu values", where, nvr);
        return fmi2Error;
    }
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *r = NULL;
    PyObject *vrs = vr_tuple(in, vr, nvr);
    PyObject *vals = vrs ? PyList_New((Py_ssize_t)nvr) : NULL;
    if (vals) {
        size_t k = 0;
        for (; k < nvr; k++) {
            PyObject *o = conv(values, k);
            if (!o)
                break;
            PyList_SET_ITEM(vals, (Py_ssize_t)k, o);
        }
        if (k == nvr)
            r = call2(in->method[m], vrs, vals);
    }
    fmi2Status st = finish(in, r, where);
    Py_XDECREF(r);
    Py_XDECREF(vals);
    Py_XDECREF(vrs);
    PyGILState_Release(g);
    return st;
}

/* The pending exception e given to the slave's _report(where, e), as ProjectSlave's
 * `except BaseException as e: self._report(where, e)`: where is "doStep at t=<repr of
 * step_time>" (do_step) or, with step_time NULL, "getReal" (_refresh). 0, or -1 with an
 * exception pending if that failed. */
static int report_pending(Inst *in, PyObject *step_time) {
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    if (tb && value)
        PyException_SetTraceback(value, tb);
    PyObject *where = step_time ? PyUnicode_FromFormat("doStep at t=%R", step_time)
                                : (Py_INCREF(where_get_real), where_get_real);
    PyObject *r = (where && value) ? call2(in->fast[F_REPORT], where, value) : NULL;
    Py_XDECREF(where);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    if (!r)
        return -1;
    Py_DECREF(r);
    return 0;
}

/* ProjectSlave.set_real in C (components/common/fmi.py; keep the two alike): the values stored as
 * floats into `values`, then _dirty (and _params_dirty) set during initialisation, or _dirty set
 * after it when a value reference has a 1 in `_ft_mask` (an input some output depends on
 * directly). Returns 0, having changed nothing, when a value reference is out of range or not
 * settable now (set_real then gives its message) or an attribute is not what ProjectSlave
 * makes; otherwise 1 with the status in *st. */
static int fast_set_real(Inst *in, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[],
                         fmi2Status *st) {
    PyObject *inst = in->inst;
    PyObject *values = PyObject_GetAttr(inst, attr_name[A_VALUES]);
    PyObject *settable = values ? PyObject_GetAttr(inst, attr_name[A_SETTABLE]) : NULL;
    PyObject *ft = NULL;
    int handled = 0;
    if (!values || !settable || !PyList_CheckExact(values) || !PyByteArray_CheckExact(settable))
        goto done;
    size_t n = (size_t)PyList_GET_SIZE(values);
    size_t ns = (size_t)PyByteArray_GET_SIZE(settable);
    const char *ok = PyByteArray_AS_STRING(settable);
    for (size_t k = 0; k < nvr; k++)
        if (vr[k] >= n || vr[k] >= ns || !ok[vr[k]])
            goto done;
    int init = attr_truth(inst, A_INITIALIZING);
    int dirty = init == 0 ? attr_truth(inst, A_DIRTY) : 0;
    if (init < 0 || dirty < 0)
        goto done;
    if (!init && !dirty) {
        ft = PyObject_GetAttr(inst, attr_name[A_FT_MASK]);
        if (!ft || !PyBytes_CheckExact(ft))
            goto done;
        for (size_t k = 0; k < nvr; k++)
            if (vr[k] >= (size_t)PyBytes_GET_SIZE(ft))
                goto done;
    }
    handled = 1; /* from here on the slave changes */
    int failed = 0;
    for (size_t k = 0; k < nvr && !failed; k++) {
        PyObject *f = PyFloat_FromDouble(value[k]);
        failed = !f || PyList_SetItem(values, (Py_ssize_t)vr[k], f) < 0; /* steals f */
    }
    if (!failed) {
        if (init) {
            failed = PyObject_SetAttr(inst, attr_name[A_DIRTY], Py_True) < 0 ||
                     PyObject_SetAttr(inst, attr_name[A_PARAMS_DIRTY], Py_True) < 0;
        } else if (!dirty) {
            const char *mask = PyBytes_AS_STRING(ft);
            for (size_t k = 0; k < nvr; k++)
                if (mask[vr[k]]) {
                    failed = PyObject_SetAttr(inst, attr_name[A_DIRTY], Py_True) < 0;
                    break;
                }
        }
    }
    *st = finish(in, failed ? NULL : Py_None, "fmi2SetReal");
done:
    if (!handled)
        PyErr_Clear();
    Py_XDECREF(ft);
    Py_XDECREF(settable);
    Py_XDECREF(values);
    return handled;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    INST(c, "fmi2SetReal");
    if (in->fast_set && nvr > 0 && vr && value) {
        PyGILState_STATE g = PyGILState_Ensure();
        fmi2Status st;
        int handled = fast_set_real(in, vr, nvr, value, &st);
        PyGILState_Release(g);
        if (handled)
            return st;
    }
    return set_values(in, M_SET_REAL, vr, nvr, value, real_to_py, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    INST(c, "fmi2SetInteger");
    return set_values(in, M_SET_INTEGER, vr, nvr, value, int_to_py, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    INST(c, "fmi2SetBoolean");
    return set_values(in, M_SET_BOOLEAN, vr, nvr, value, bool_to_py, "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    INST(c, "fmi2SetString");
    return set_values(in, M_SET_STRING, vr, nvr, value, str_to_py, "fmi2SetString");
}

/* Call the getter; returns the sequence (fast) of nvr items or NULL (status in *st). */
static PyObject *get_values(Inst *in, int m, const fmi2ValueReference vr[], size_t nvr,
                            const char *where, fmi2Status *st) {
    PyObject *vrs = vr_tuple(in, vr, nvr);
    PyObject *r = vrs ? call1(in->method[m], vrs) : NULL;
    Py_XDECREF(vrs);
    PyObject *seq = NULL;
    if (r) {
        seq = PyList_CheckExact(r) ? (Py_INCREF(r), r) : PySequence_Fast(r, "a getter must return a sequence");
        if (seq && (size_t)PySequence_Fast_GET_SIZE(seq) != nvr) {
            PyErr_Format(PyExc_ValueError, "%s returned %zd values for %zu value references",
                         METHOD_NAMES[m], PySequence_Fast_GET_SIZE(seq), nvr);
            Py_CLEAR(seq);
        }
        Py_DECREF(r);
    }
    *st = finish(in, seq, where);
    if (*st >= fmi2Error)
        Py_CLEAR(seq);
    return seq;
}

/* ProjectSlave.get_real in C (components/common/fmi.py; keep the two alike): when _dirty is
 * true, _refresh() during initialisation (it may run setup() first), else what it does then:
 * compute_outputs(), _dirty = False, an exception given to _report("getReal", e); an error there
 * is fmi2Error with nothing written. Then the floats read straight from `values`. Returns 0,
 * having written nothing, when a value reference is out of range, an item is not a float or an
 * attribute is not what ProjectSlave makes (the caller then calls get_real, which gives the
 * message); otherwise 1 with the status in *st. */
static int fast_get_real(Inst *in, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[],
                         fmi2Status *st) {
    PyObject *inst = in->inst;
    int dirty = attr_truth(inst, A_DIRTY);
    if (dirty < 0)
        return 0;
    if (dirty) {
        int init = attr_truth(inst, A_INITIALIZING);
        if (init < 0)
            return 0;
        PyObject *r;
        int ok;
        if (init) {
            r = PyObject_CallNoArgs(in->fast[F_REFRESH]);
            ok = r ? PyObject_IsTrue(r) : -1;
        } else { /* _refresh() after initialisation, its frame saved */
            r = PyObject_CallNoArgs(in->fast[F_COMPUTE]);
            if (r)
                ok = PyObject_SetAttr(inst, attr_name[A_DIRTY], Py_False) < 0 ? -1 : 1;
            else
                ok = report_pending(in, NULL) < 0 ? -1 : 0;
        }
        Py_XDECREF(r);
        if (ok <= 0) { /* reported (an error logged) or raised: as get_real's NaNs, not written */
            *st = worst(finish(in, ok < 0 ? NULL : Py_None, "fmi2GetReal"), fmi2Error);
            return 1;
        }
    }
    PyObject *values = PyObject_GetAttr(inst, attr_name[A_VALUES]);
    if (!values || !PyList_CheckExact(values)) {
        PyErr_Clear();
        Py_XDECREF(values);
        return 0;
    }
    size_t n = (size_t)PyList_GET_SIZE(values);
    PyObject **items = PySequence_Fast_ITEMS(values);
    int handled = 1;
    for (size_t k = 0; k < nvr && handled; k++) /* checked first: get_real's errors write nothing */
        handled = vr[k] < n && PyFloat_Check(items[vr[k]]);
    if (handled)
        for (size_t k = 0; k < nvr; k++)
            value[k] = PyFloat_AS_DOUBLE(items[vr[k]]);
    Py_DECREF(values);
    if (handled)
        *st = drain_log(in); /* what _refresh logged */
    return handled;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    INST(c, "fmi2GetReal");
    if (nvr == 0)
        return fmi2OK;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st;
    if (in->fast_get && vr && value && fast_get_real(in, vr, nvr, value, &st)) {
        PyGILState_Release(g);
        return st;
    }
    PyObject *seq = get_values(in, M_GET_REAL, vr, nvr, "fmi2GetReal", &st);
    if (seq) {
        PyObject **items = PySequence_Fast_ITEMS(seq);
        for (size_t k = 0; k < nvr; k++) {
            PyObject *o = items[k];
            double x = PyFloat_CheckExact(o) ? PyFloat_AS_DOUBLE(o) : PyFloat_AsDouble(o);
            if (x == -1.0 && PyErr_Occurred()) {
                st = finish(in, NULL, "fmi2GetReal");
                break;
            }
            value[k] = x;
        }
        Py_DECREF(seq);
    }
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    INST(c, "fmi2GetInteger");
    if (nvr == 0)
        return fmi2OK;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st;
    PyObject *seq = get_values(in, M_GET_INTEGER, vr, nvr, "fmi2GetInteger", &st);
    if (seq) {
        PyObject **items = PySequence_Fast_ITEMS(seq);
        for (size_t k = 0; k < nvr; k++) {
            long x = PyLong_AsLong(items[k]);
            if (x == -1 && PyErr_Occurred()) {
                st = finish(in, NULL, "fmi2GetInteger");
                break;
            }
            value[k] = (fmi2Integer)x;
        }
        Py_DECREF(seq);
    }
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    INST(c, "fmi2GetBoolean");
    if (nvr == 0)
        return fmi2OK;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st;
    PyObject *seq = get_values(in, M_GET_BOOLEAN, vr, nvr, "fmi2GetBoolean", &st);
    if (seq) {
        PyObject **items = PySequence_Fast_ITEMS(seq);
        for (size_t k = 0; k < nvr; k++) {
            int x = PyObject_IsTrue(items[k]);
            if (x < 0) {
                st = finish(in, NULL, "fmi2GetBoolean");
                break;
            }
            value[k] = x ? fmi2True : fmi2False;
        }
        Py_DECREF(seq);
    }
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    INST(c, "fmi2GetString");
    if (nvr == 0)
        return fmi2OK;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st;
    PyObject *seq = get_values(in, M_GET_STRING, vr, nvr, "fmi2GetString", &st);
    if (seq) {
        PyObject **items = PySequence_Fast_ITEMS(seq);
        for (size_t k = 0; k < nvr; k++) {
            /* UTF-8 owned by the str objects, kept alive by in->strings until the next call */
            const char *s = PyUnicode_Check(items[k]) ? PyUnicode_AsUTF8(items[k]) : NULL;
            if (!s) {
                if (!PyErr_Occurred())
                    PyErr_Format(PyExc_TypeError, "get_string returned a %s, not a str",
                                 Py_TYPE(items[k])->tp_name);
                st = finish(in, NULL, "fmi2GetString");
                break;
            }
            value[k] = s;
        }
        Py_XSETREF(in->strings, seq);
    }
    PyGILState_Release(g);
    return st;
}

/* ---- stepping */

/* ProjectSlave.do_step in C (components/common/fmi.py; keep the two alike) for a slave with no
 * error and out of initialisation: compute_outputs() if _dirty, step(t, h), then time = t + h and
 * _dirty = True; an exception in either is given to _report("doStep at t=<repr>", e) and the
 * result is False. Returns NULL with *handled = 0 when do_step must run (an error recorded, still
 * initialising, an attribute not readable); otherwise Py_True, Py_False or NULL with an exception. */
static PyObject *fast_do_step(Inst *in, PyObject *t, PyObject *h, double t_plus_h, int *handled) {
    PyObject *inst = in->inst;
    *handled = 0;
    PyObject *err = PyObject_GetAttr(inst, attr_name[A_ERROR]);
    if (!err) {
        PyErr_Clear();
        return NULL;
    }
    int no_error = err == Py_None;
    Py_DECREF(err);
    int init = no_error ? attr_truth(inst, A_INITIALIZING) : -1;
    int dirty = init == 0 ? attr_truth(inst, A_DIRTY) : -1;
    if (dirty < 0)
        return NULL;
    *handled = 1;
    PyObject *r = dirty ? PyObject_CallNoArgs(in->fast[F_COMPUTE]) : (Py_INCREF(Py_None), Py_None);
    if (r) {
        Py_DECREF(r);
        r = call2(in->fast[F_STEP], t, h);
    }
    if (!r) {
        if (report_pending(in, t) < 0)
            return NULL;
        Py_RETURN_FALSE;
    }
    Py_DECREF(r);
    PyObject *time = PyFloat_FromDouble(t_plus_h); /* self.time = current_time + step_size */
    int bad = !time || PyObject_SetAttr(inst, attr_name[A_TIME], time) < 0 ||
              PyObject_SetAttr(inst, attr_name[A_DIRTY], Py_True) < 0;
    Py_XDECREF(time);
    if (bad)
        return NULL;
    Py_RETURN_TRUE;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    INST(c, "fmi2DoStep");
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *t = PyFloat_FromDouble(currentCommunicationPoint);
    PyObject *h = PyFloat_FromDouble(communicationStepSize);
    PyObject *r = NULL;
    int handled = 0;
    if (t && h && in->fast_step)
        r = fast_do_step(in, t, h, currentCommunicationPoint + communicationStepSize, &handled);
    if (!handled)
        r = (t && h) ? call2(in->method[M_STEP], t, h) : NULL;
    Py_XDECREF(t);
    Py_XDECREF(h);
    int ok = r ? PyObject_IsTrue(r) : 0;
    fmi2Status st = finish(in, ok < 0 ? NULL : r, "fmi2DoStep");
    Py_XDECREF(r);
    if (st < fmi2Error && ok == 0) {
        st = fmi2Discard; /* refused without an error logged: the FMU wants to stop here */
        in->terminated = 1;
    }
    if (st <= fmi2Warning)
        in->last_successful_time = currentCommunicationPoint + communicationStepSize;
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Inst *in = (Inst *)c;
    if (in)
        emitf(in, fmi2Error, "fmi2CancelStep: doStep never returns fmi2Pending here");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Inst *in = (Inst *)c;
    if (!in || !value)
        return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = fmi2OK; /* doStep is synchronous: never pending */
        return fmi2OK;
    }
    emitf(in, fmi2Discard, "fmi2GetStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Inst *in = (Inst *)c;
    if (!in || !value)
        return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = in->last_successful_time;
        return fmi2OK;
    }
    emitf(in, fmi2Discard, "fmi2GetRealStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Inst *in = (Inst *)c;
    (void)value;
    if (in)
        emitf(in, fmi2Discard, "fmi2GetIntegerStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Inst *in = (Inst *)c;
    if (!in || !value)
        return fmi2Error;
    if (s == fmi2Terminated) {
        *value = in->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    emitf(in, fmi2Discard, "fmi2GetBooleanStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Inst *in = (Inst *)c;
    (void)value;
    if (in)
        emitf(in, fmi2Discard, "fmi2GetStringStatus: status kind %d not provided", (int)s);
    return fmi2Discard;
}

/* ---- FMU state */
static StateBox *as_box(Inst *in, fmi2FMUstate s, const char *where) {
    StateBox *b = (StateBox *)s;
    if (!b || b->magic != STATE_MAGIC) {
        emitf(in, fmi2Error, "%s: not an FMU state of this FMU", where);
        return NULL;
    }
    return b;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INST(c, "fmi2GetFMUstate");
    if (!FMUstate)
        return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *r = PyObject_CallNoArgs(in->method[M_GET_STATE]);
    fmi2Status st = finish(in, r, "fmi2GetFMUstate");
    if (st < fmi2Error) {
        StateBox *b = (StateBox *)*FMUstate;
        if (b && b->magic == STATE_MAGIC) { /* overwrite a state the master passes back */
            Py_XSETREF(b->obj, r);
            Py_CLEAR(b->bytes);
            r = NULL;
        } else if ((b = calloc(1, sizeof *b)) != NULL) {
            b->magic = STATE_MAGIC;
            b->obj = r;
            r = NULL;
            *FMUstate = b;
        } else {
            st = fmi2Error;
        }
    }
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    INST(c, "fmi2SetFMUstate");
    StateBox *b = as_box(in, FMUstate, "fmi2SetFMUstate");
    if (!b)
        return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *r = call1(in->method[M_SET_STATE], b->obj);
    fmi2Status st = finish(in, r, "fmi2SetFMUstate");
    Py_XDECREF(r);
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Inst *in = (Inst *)c;
    if (!in || !FMUstate)
        return fmi2Error;
    if (!*FMUstate)
        return fmi2OK;
    StateBox *b = as_box(in, *FMUstate, "fmi2FreeFMUstate");
    if (!b)
        return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    Py_CLEAR(b->obj);
    Py_CLEAR(b->bytes);
    PyGILState_Release(g);
    b->magic = 0;
    free(b);
    *FMUstate = NULL;
    return fmi2OK;
}

static PyObject *state_bytes(Inst *in, StateBox *b, const char *where, fmi2Status *st) {
    if (!b->bytes) {
        PyObject *r = call1(in->method[M_STATE_TO_BYTES], b->obj);
        if (r && !PyBytes_Check(r)) {
            PyErr_Format(PyExc_TypeError, "_fmu_state_to_bytes returned a %s, not bytes", Py_TYPE(r)->tp_name);
            Py_CLEAR(r);
        }
        *st = finish(in, r, where);
        if (*st >= fmi2Error) {
            Py_XDECREF(r);
            return NULL;
        }
        b->bytes = r;
    } else {
        *st = fmi2OK;
    }
    return b->bytes;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    INST(c, "fmi2SerializedFMUstateSize");
    StateBox *b = as_box(in, FMUstate, "fmi2SerializedFMUstateSize");
    if (!b || !size)
        return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st;
    PyObject *bytes = state_bytes(in, b, "fmi2SerializedFMUstateSize", &st);
    if (bytes)
        *size = (size_t)PyBytes_GET_SIZE(bytes);
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    INST(c, "fmi2SerializeFMUstate");
    StateBox *b = as_box(in, FMUstate, "fmi2SerializeFMUstate");
    if (!b || !serializedState)
        return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    fmi2Status st;
    PyObject *bytes = state_bytes(in, b, "fmi2SerializeFMUstate", &st);
    if (bytes) {
        size_t n = (size_t)PyBytes_GET_SIZE(bytes);
        if (n > size) {
            emitf(in, fmi2Error, "fmi2SerializeFMUstate: the state needs %zu bytes, the buffer has %zu", n, size);
            st = fmi2Error;
        } else {
            memcpy(serializedState, PyBytes_AS_STRING(bytes), n);
        }
    }
    PyGILState_Release(g);
    return st;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    INST(c, "fmi2DeSerializeFMUstate");
    if (!FMUstate || (!serializedState && size))
        return fmi2Error;
    PyGILState_STATE g = PyGILState_Ensure();
    PyObject *bytes = PyBytes_FromStringAndSize(serializedState, (Py_ssize_t)size);
    PyObject *r = bytes ? call1(in->method[M_STATE_FROM_BYTES], bytes) : NULL;
    fmi2Status st = finish(in, r, "fmi2DeSerializeFMUstate");
    if (st < fmi2Error) {
        StateBox *b = calloc(1, sizeof *b);
        if (b) {
            b->magic = STATE_MAGIC;
            b->obj = r;
            b->bytes = bytes;
            r = bytes = NULL;
            *FMUstate = b;
        } else {
            st = fmi2Error;
        }
    }
    Py_XDECREF(r);
    Py_XDECREF(bytes);
    PyGILState_Release(g);
    return st;
}

/* ---- not provided (the modelDescription says so: no directional derivatives, no input
 * interpolation, output derivative order 0) */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (c)
        emitf((Inst *)c, fmi2Error, "fmi2GetDirectionalDerivative is not provided");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    if (c)
        emitf((Inst *)c, fmi2Error, "fmi2SetRealInputDerivatives is not provided (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    if (c)
        emitf((Inst *)c, fmi2Error, "fmi2GetRealOutputDerivatives is not provided "
              "(maxOutputDerivativeOrder=0)");
    return fmi2Error;
}
