"""Build a C model core into a shared library once per session and load it with ctypes.

    lib = load_core("controller")                     # components/controller/model.c
    lib = load_core(["components/trajectory/model.c", "components/native/parse_float.c"])
    lib = load_core("controller", extra_c="...")      # plus test-only C (sizeof/offsetof probes)

compiles the C files (paths relative to the repository; each one's folder is on the include
path) with the project's bit-identity flags into a temporary .so and returns the ``ctypes.CDLL``;
the same (sources, defines, extra_c) is built once per test session. Tests skip with the reason
when no C compiler is found.
"""
from __future__ import annotations

import atexit
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import ctypes

import pytest

ROOT = Path(__file__).resolve().parents[1]
# no FMA contraction, no fast-math, libm's sin/cos (never a builtin): the same bits as Python
CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fno-builtin-sin", "-fno-builtin-cos",
          "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror")

_BUILD_DIR = None


def compiler():
    """The C compiler to use ($CC, else cc/gcc/clang on PATH), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def _build_dir() -> Path:
    global _BUILD_DIR
    if _BUILD_DIR is None:
        _BUILD_DIR = Path(tempfile.mkdtemp(prefix="native_core_"))
        atexit.register(shutil.rmtree, _BUILD_DIR, True)
    return _BUILD_DIR


def _sources(area_or_sources) -> tuple:
    """An area name ("filter") means components/<area>/model.c; else a list of C files."""
    if isinstance(area_or_sources, str):
        return (f"components/{area_or_sources}/model.c",)
    return tuple(area_or_sources)


@functools.lru_cache(maxsize=None)
def _build(sources: tuple, defines: tuple, extra_c: str = "") -> str:
    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler found (set CC or install cc/gcc/clang)")
    paths = [ROOT / s for s in sources]
    key = hashlib.sha256(repr((sources, defines, extra_c)).encode()
                         + b"".join(p.read_bytes() for p in paths)).hexdigest()[:16]
    out = _build_dir() / f"core_{key}.so"
    includes = dict.fromkeys(f"-I{p.parent}" for p in paths)   # each source's folder
    if extra_c:
        probe = _build_dir() / f"core_{key}_extra.c"
        probe.write_text(f'#include "model.h"\n{extra_c}\n')
        paths.append(probe)
    cmd = [cc, *CFLAGS, *includes, *(f"-D{d}" for d in defines), "-o", str(out),
           *map(str, paths), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"compiling {', '.join(sources)} failed:\n{res.stderr}")
    return str(out)


def load_core(area_or_sources, defines=(), extra_c: str = ""):
    """ctypes.CDLL of the core of an area, or built from repository-relative C files."""
    return ctypes.CDLL(_build(_sources(area_or_sources), tuple(defines), extra_c))


def warnings_of(area: str) -> str:
    """Compiler diagnostics of components/<area>/model.c as strict C99 ('' when clean)."""
    cc = compiler()
    if cc is None:
        pytest.skip("no C compiler found (set CC or install cc/gcc/clang)")
    rc, text = compile_strict(_sources(area), cc)
    return text if rc != 0 or text else ""


# ---------------------------------------------------------------- drivers of both sides
class PyShell:
    """A project shell class (the Python FMU's class) driven in-process like an FMU."""

    def __init__(self, cls, params=None, start_time=0.0):
        self.decl = {v.name: v for v in cls.VARIABLES}
        f = self.fmu = cls(instance_name="py", resources=None)
        f.setup_experiment(start_time)
        f.enter_initialization_mode()
        for name, value in (params or {}).items():
            kind, vr = self.decl[name].kind, [f.vr[name]]
            if kind == "Enumeration":   # an item name or its value 1..n
                kind = "String" if isinstance(value, str) else "Integer"
            {"Real": f.set_real, "Integer": f.set_integer, "Boolean": f.set_boolean,
             "String": f.set_string}[kind](vr, [value])
        f.exit_initialization_mode()
        self.error = f._error
        self.in_vr = [f.vr[v.name] for v in cls.VARIABLES if v.causality == "input"]
        self.out_vr = [f.vr[v.name] for v in cls.VARIABLES if v.causality == "output"]

    def outputs(self, inputs=()):
        if self.in_vr:
            self.fmu.set_real(self.in_vr, list(inputs))
        return self.fmu.get_real(self.out_vr)

    def step(self, t, h):
        assert self.fmu.do_step(t, h), self.fmu._error


class CCore:
    """A C model core through ctypes: <prefix>_check/_init/_outputs/_step on one struct."""

    def __init__(self, lib, prefix, params_type, n_inputs, n_outputs):
        self.lib, self.prefix = lib, prefix
        self.params_type = params_type
        self.n_in, self.n_out = n_inputs, n_outputs
        getattr(lib, prefix + "_size").restype = ctypes.c_size_t
        getattr(lib, prefix + "_params_size").restype = ctypes.c_size_t
        self.size = getattr(lib, prefix + "_size")()
        # the ctypes mirror of the params struct must have the C layout
        assert ctypes.sizeof(params_type) == getattr(lib, prefix + "_params_size")()
        self._check = getattr(lib, prefix + "_check")
        self._init = getattr(lib, prefix + "_init")
        self._outputs = getattr(lib, prefix + "_outputs")
        self._step = getattr(lib, prefix + "_step")
        for fn in (self._outputs, self._step):
            fn.restype = None
        self._outputs.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p]
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_void_p]
        self._in = (ctypes.c_double * max(n_inputs, 1))()
        self._out = (ctypes.c_double * n_outputs)()

    def check(self, params):
        """(return code, message) of <prefix>_check."""
        msg = ctypes.create_string_buffer(512)
        rc = self._check(ctypes.byref(params), msg, ctypes.c_size_t(len(msg)))
        return rc, msg.value.decode()

    def new(self, params):
        """An initialised model (a byte buffer of the struct's size)."""
        rc, msg = self.check(params)
        assert rc == 0, msg
        m = ctypes.create_string_buffer(self.size)
        self._init(m, ctypes.byref(params))
        return m

    def outputs(self, m, t, inputs=()):
        self._in[:len(inputs)] = list(inputs)
        self._outputs(m, t, self._in, self._out)
        return self._out[:]

    def step(self, m, t, h, inputs=()):
        self._in[:len(inputs)] = list(inputs)
        self._step(m, t, h, self._in)

    def copy_state(self, m):
        """FMU state of the core: a byte copy of its struct."""
        c = ctypes.create_string_buffer(self.size)
        ctypes.memmove(c, m, self.size)
        return c


def choice_code(cls, name, value):
    """int code 1..n of a choice parameter's value, in the order of its declared choices."""
    var = next(v for v in cls.VARIABLES if v.name == name)
    return var.choices.index(value) + 1


def defaults(cls):
    """{parameter name: declared start} of a shell class."""
    return {v.name: v.start for v in cls.VARIABLES if v.causality == "parameter"}


def compile_strict(sources, cc, defines=()):
    """Compile sources to objects with ``cc`` as strict C99 (-Wall -Wextra -Wpedantic -Werror);
    returns (exit code, compiler messages)."""
    paths = [ROOT / s for s in sources]
    includes = dict.fromkeys(f"-I{p.parent}" for p in paths)
    out = []
    for p in paths:
        obj = _build_dir() / (p.stem + "_strict.o")
        res = subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra",
                              "-Wpedantic", "-Werror", *includes, *(f"-D{d}" for d in defines),
                              "-c", str(p), "-o", str(obj)], capture_output=True, text=True)
        out.append(res.stderr)
        if res.returncode != 0:
            return res.returncode, "".join(out)
    return 0, "".join(out)


STRICT_COMPILERS = [c for c in ("cc", "x86_64-w64-mingw32-gcc") if shutil.which(c)]
