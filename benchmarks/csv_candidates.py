"""The candidates for results.csv's text, timed on the default run's rows (issue 23, item 1).

    python benchmarks/csv_candidates.py [--repeat N]

The rows are the default scenario's (63 s, 6301 rows of the recorded columns), taken from the
stepping loop as run_scenario's stream takes them (blocks of doubles, CsvStream.block) and cut
into the stream's chunks (a flush every 2000 rows or more: 8 blocks of 256). Each candidate turns
every chunk into bytes; its text is checked against repr's (byte for byte) and its time is the
median (and minimum) over --repeat passes over all the chunks, in one process, the candidates
alternated within each pass. Written for the one measurement recorded in docs/decisions.md
("CSV text"); the candidates that were not kept are deleted after it.
"""
from __future__ import annotations

import argparse
import importlib.machinery
import importlib.util
import os
import statistics
import sysconfig
import tempfile
import time
from array import array
from pathlib import Path

from quadrotor_cosim.system.engine import csv_writer
from quadrotor_cosim.system.engine.cbuild import build_library
from quadrotor_cosim.system.project import DEFAULT_SCENARIO, load_scenario, resolve

# two C candidates as a CPython extension: PyOS_double_to_string per value (CPython's own repr),
# and the mend pass of csvmend/csvmend.c called as a Python function instead of through ctypes
EXTENSION = r"""
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

static PyObject *repr_text(PyObject *self, PyObject *args) {
    Py_buffer b;
    Py_ssize_t cols;
    if (!PyArg_ParseTuple(args, "y*n", &b, &cols)) return NULL;
    Py_ssize_t n = b.len / 8;
    const double *x = b.buf;
    PyObject *out = PyBytes_FromStringAndSize(NULL, n * 25 + 1);
    if (!out) { PyBuffer_Release(&b); return NULL; }
    char *o = PyBytes_AS_STRING(out);
    for (Py_ssize_t i = 0; i < n; i++) {
        char *s = PyOS_double_to_string(x[i], 'r', 0, Py_DTSF_ADD_DOT_0, NULL);
        if (!s) { Py_DECREF(out); PyBuffer_Release(&b); return NULL; }
        size_t k = strlen(s);
        memcpy(o, s, k);
        o += k;
        PyMem_Free(s);
        *o++ = (i + 1) % cols ? ',' : '\n';
    }
    PyBuffer_Release(&b);
    if (_PyBytes_Resize(&out, o - PyBytes_AS_STRING(out)) < 0) return NULL;
    return out;
}

size_t qc_mend(const char *in, size_t n, char *out, size_t cap);

static PyObject *mend(PyObject *self, PyObject *arg) {
    char *in;
    Py_ssize_t n;
    if (PyBytes_AsStringAndSize(arg, &in, &n) < 0) return NULL;
    Py_ssize_t cap = n + n / 2 + 2;
    PyObject *out = PyBytes_FromStringAndSize(NULL, cap);
    if (!out) return NULL;
    size_t k = qc_mend(in, (size_t)n, PyBytes_AS_STRING(out), (size_t)cap);
    if (!k) { Py_DECREF(out); Py_RETURN_NONE; }
    if (_PyBytes_Resize(&out, (Py_ssize_t)k) < 0) return NULL;
    return out;
}

static PyMethodDef methods[] = {
    {"repr_text", repr_text, METH_VARARGS, NULL},
    {"mend", mend, METH_O, NULL},
    {NULL, NULL, 0, NULL},
};
static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "qcosim_csv_candidates", NULL, -1, methods,
                                    NULL, NULL, NULL, NULL};
PyMODINIT_FUNC PyInit_qcosim_csv_candidates(void) { return PyModule_Create(&module); }
"""


def _extension(folder: Path):
    src = folder / "qcosim_csv_candidates.c"
    src.write_text(EXTENSION)
    include = sysconfig.get_paths()["include"]
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    lib = build_library([src, csv_writer.MEND_SOURCE], folder, flags=["-I", include], suffix=suffix)
    if lib is None:
        raise SystemExit("no C compiler: the C candidates cannot be built")
    loader = importlib.machinery.ExtensionFileLoader("qcosim_csv_candidates", str(lib))
    spec = importlib.util.spec_from_file_location("qcosim_csv_candidates", str(lib), loader=loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


class _Blocks:
    def __init__(self):
        self.data = []

    def __call__(self, row):   # the Python loop's rows, should the C loop not run here
        self.data.append(array("d", row).tobytes())

    def block(self, data):
        self.data.append(data)


def default_chunks() -> tuple[list[array], int]:
    """The default run's rows as the CSV stream's chunks of doubles, and the row width."""
    sc = load_scenario(DEFAULT_SCENARIO)
    m = resolve(sc).master()
    sink = _Blocks()
    m.run(sc.stop_time, sink)
    cols = 1 + len(m.record_names)
    chunks, cur = [], array("d")
    for data in sink.data:
        cur.frombytes(data)
        if len(cur) >= 2000 * cols:
            chunks.append(cur)
            cur = array("d")
    if len(cur):
        chunks.append(cur)
    return chunks, cols


def _rows(values: array, cols: int) -> list:
    flat = values.tolist()
    return [flat[k:k + cols] for k in range(0, len(flat), cols)]


def candidates(ext) -> dict:
    import numpy as np
    import orjson

    def numpy_ext_mend(values, cols):
        return ext.mend(orjson.dumps(np.frombuffer(values, dtype=np.float64).reshape(-1, cols),
                                     option=orjson.OPT_SERIALIZE_NUMPY))

    def numpy_regex(values, cols):
        with csv_writer.regex_mends():
            return csv_writer.format_values(values, cols)

    return {
        "orjson numpy + C mend through ctypes (main's default)": csv_writer.format_values,
        "orjson numpy + C mend as a CPython function": numpy_ext_mend,
        "orjson numpy + regular-expression mends": numpy_regex,
        "orjson of lists + C mend": lambda v, c: csv_writer.format_block(_rows(v, c)),
        "C formatter: PyOS_double_to_string per value (CPython extension)": ext.repr_text,
        "repr of lists": lambda v, c: csv_writer.repr_text(_rows(v, c)).encode("ascii"),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/csv_candidates.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7, help="passes over the rows (default 7)")
    args = ap.parse_args(argv)
    assert csv_writer.c_mend_loaded() and csv_writer.numpy_path_loaded(), "the C mend and numpy path must load"
    load0 = os.getloadavg()[0]
    chunks, cols = default_chunks()
    with tempfile.TemporaryDirectory(prefix="qcosim_csv_") as tmp:
        ext = _extension(Path(tmp))
    cands = candidates(ext)
    expected = [csv_writer.repr_text(_rows(v, cols)).encode("ascii") for v in chunks]
    for name, fn in cands.items():
        got = [fn(v, cols) for v in chunks]
        assert got == expected, f"{name}: not repr's text"
    times = {name: [] for name in cands}
    for _ in range(args.repeat):
        for name, fn in cands.items():
            t0 = time.perf_counter()
            for v in chunks:
                fn(v, cols)
            times[name].append(time.perf_counter() - t0)
    n_rows = sum(len(v) for v in chunks) // cols
    print(f"default run: {n_rows} rows x {cols} columns in {len(chunks)} chunks, "
          f"{sum(len(e) for e in expected) / 1e6:.1f} MB of text; every candidate's bytes are repr's")
    print("\n| candidate | s, median (min) |\n|---|---:|")
    for name, ts in times.items():
        print(f"| {name} | {statistics.median(ts):.3f} ({min(ts):.3f}) |")
    print(f"\n{args.repeat} passes; load average (1 min) before / after: {load0:.2f} / {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
