"""Compile the Python FMUs' FMI 2.0 layer (``components/pyfmu/pyfmu.c``) against the running Python.

``compile_layer()`` returns the path of the compiled linux64 library (compiled once per process
and signature, into a temporary folder) or ``None`` with the reason when there is no C compiler,
no Python headers or not linux64: python_fmu.py then keeps pythonfmu's binary. ``signature()``
is what the FMU's digest takes from here: the C source, the flags, the Python version and the
libpython linked (this module is in every digest as one of the build's modules).

The library links the running Python's libpython (``sysconfig``: ``LIBDIR``, ``INSTSONAME``)
with that folder as its run path, so a C host finds it without ``LD_PRELOAD``; with a static
Python (``Py_ENABLE_SHARED`` 0) it links none and takes the symbols from the host executable,
as pythonfmu's binary does. ``-z nodelete``: the library (and with it libpython) stays mapped
after ``dlclose``, since the interpreter it may have started is never finalised.

Where that Python's installation is (``_python_home``, ``-DQPY_...``): its prefix, and the
standard library, the python executable, exec_prefix and the prefix as seen from libpython's
folder, each relative to it. The layer starts Python with that home in a C host, so the first
``python3`` on the host's PATH does not pick the standard library (docs/python_fmus.md, "Which
Python a host gets").
"""
from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from .declarations import PYFMU_SOURCE as SOURCE
from .toolchain import c_compiler as _compiler, fmi_headers

CFLAGS = ["-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra", "-fvisibility=hidden"]
LDFLAGS = ["-Wl,-z,nodelete", "-ldl", "-lpthread"]

_COMPILED: dict[str, Path] = {}


def _python_link() -> tuple[list[str], str]:
    """Linker arguments for libpython and its soname ("" when the Python is static)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return [], ""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    ldlib = sysconfig.get_config_var("LDLIBRARY") or ""          # libpython3.11.so
    soname = sysconfig.get_config_var("INSTSONAME") or ldlib     # libpython3.11.so.1.0
    name = ldlib[3:].split(".so")[0] if ldlib.startswith("lib") else ""
    if not name:
        return [], ""
    return [f"-L{libdir}", f"-l{name}", f"-Wl,-rpath,{libdir}"], soname


def _c_string(text: str) -> str:
    """text as a C string literal (the value of a -D macro)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _python_home() -> list[str]:
    """-D flags naming this Python's installation for pyfmu.c: the base prefix (a venv's python
    runs the base installation's libpython), and relative to it what the layer checks and uses at
    run time, so that a moved installation is still found from where its libpython is now."""
    real = os.path.realpath
    prefix = real(sys.base_prefix)
    stdlib = real(os.path.dirname(os.__file__))
    # the base installation's python (a venv's python is only a link to it): its folder, and
    # the versioned name every installation has
    base_exe = getattr(sys, "_base_executable", "") or sys.executable
    exe = os.path.join(os.path.dirname(base_exe) if base_exe else os.path.join(prefix, "bin"),
                       f"python{sys.version_info[0]}.{sys.version_info[1]}")
    flags = {"QPY_PREFIX": prefix,
             "QPY_EXEC_PREFIX_REL": os.path.relpath(real(sys.base_exec_prefix), prefix),
             "QPY_STDLIB_REL": os.path.relpath(stdlib, prefix),
             "QPY_EXECUTABLE_REL": os.path.relpath(real(os.path.dirname(exe)), prefix) + "/" +
                                   os.path.basename(exe)}
    libdir = sysconfig.get_config_var("LIBDIR")
    if libdir:
        flags["QPY_LIB_TO_PREFIX"] = os.path.relpath(prefix, real(libdir))
    return [f"-D{k}={_c_string(v)}" for k, v in flags.items()]


def command(out: Path) -> list[str]:
    """The compiler's command line, run in the source's folder: the source by name, so the
    library does not carry the path of the checkout or of the installed package (its symbol
    table names it)."""
    link, soname = _python_link()
    return (_compiler() + CFLAGS + [f'-DQPY_LIBPYTHON="{soname}"'] + _python_home() +
                                   ["-I", sysconfig.get_paths()["include"], "-I", str(fmi_headers()),
                                    SOURCE.name, "-o", str(out)] + link + LDFLAGS)


def unavailable() -> str | None:
    """Why the layer cannot be compiled here (None when it can)."""
    if not (sys.platform.startswith("linux") and sys.maxsize > 2**32):
        return f"the Python FMU layer is built for linux64 only (this is {sys.platform})"
    cc = _compiler()
    if not cc or shutil.which(cc[0]) is None:
        return f"no C compiler {cc[0] if cc else ''!r} (Debian package gcc)"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        return "no Python.h for this Python (Debian package python3-dev)"
    return None


def signature() -> str:
    """SHA-256 of everything the compiled layer depends on (or of the fallback's reason). Where
    fmpy's FMI headers sit is not part of it (the command line is hashed with their folder by
    name, the headers by content), so a checkout and the installed package agree."""
    h = hashlib.sha256()
    why = unavailable()
    h.update((why or "compiled").encode())
    h.update(SOURCE.read_bytes())
    h.update(sys.version.encode())
    if why is None:
        inc = fmi_headers()
        cmd = ["FMI_HEADERS" if a == str(inc) else a for a in command(Path("out.so"))]
        h.update(" ".join(cmd).encode())
        for header in sorted(inc.glob("fmi2*.h")):
            h.update(header.name.encode() + header.read_bytes())
    return h.hexdigest()


def compile_layer() -> tuple[Path | None, str | None]:
    """(path of the compiled library, None) or (None, reason)."""
    why = unavailable()
    if why:
        return None, why
    sig = signature()
    if sig in _COMPILED and _COMPILED[sig].is_file():
        return _COMPILED[sig], None
    tmp = Path(tempfile.mkdtemp(prefix="qcosim_pyfmu_"))
    atexit.register(shutil.rmtree, tmp, True)
    out = tmp / "pyfmu.so"
    res = subprocess.run(command(out), cwd=SOURCE.parent, capture_output=True, text=True)
    if res.returncode != 0:
        return None, f"compiling {SOURCE.name} failed:\n{res.stdout}{res.stderr}"
    if res.stderr.strip():
        print(res.stderr, file=sys.stderr, end="")
    _COMPILED[sig] = out
    return out, None
