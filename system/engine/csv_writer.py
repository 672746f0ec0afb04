"""The text of CSV rows, and the writer process that can format them off the stepping process.

``format_rows`` gives each value as Python's shortest round-trip ``repr`` (the results.csv
format since issue 2). It runs the C formatter of ``rowfmt/`` (Ryu's shortest digits laid out
as CPython's repr: rowfmt/rowfmt.c), compiled once into the build folder (a source checkout's
``build/engine/``, else the per-user cache) and loaded with ctypes: 0.065 s of CPU instead of
0.75 s for the 636 000 values of the default run (docs/performance.md, section 9). Without a C compiler, or
with ``QCOSIM_CSV_FORMATTER=python``, the same text comes from one ``repr`` of the block. The
two are byte-identical (tests/test_tool.py, and a check of known values when the library loads).

CsvStream can instead send each chunk of rows, once a run has more than one chunk, as raw
doubles (8 bytes a value, packed in C) through a pipe to this file run as a process
(``QCOSIM_CSV_WRITER=1``, opt-in); it formats them with the same ``format_rows`` and appends
them to the ``.part`` file.

The writer ignores SIGINT and SIGTERM and ends at the end of its input: a Ctrl-C of the run
reaches the master, which stops between steps, and the stream then closes the pipe, waits for
the writer and publishes the file as before. Stdlib only, so it starts in a bare interpreter.

    python csv_writer.py PART_FILE N_COLUMNS [FORMATTER_LIBRARY]   # frames on stdin: int64 count, count doubles
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import signal
import struct
import subprocess
import sys
import tempfile
import threading
from array import array
from pathlib import Path
from typing import Optional

FRAME = struct.Struct("<q")     # number of doubles that follow
SOURCE = Path(__file__).resolve().with_name("rowfmt")
MAX_VALUE_CHARS = 24            # "-1.2345678901234567e-308"; rowfmt.c's QC_MAX_VALUE_CHARS
# values the library must format as repr does before it is used (a miscompiled or foreign
# library falls back to Python's repr instead of writing different text)
PROBE = [0.0, -0.0, 0.1, -1 / 3, 1e16, 1e15 + 0.5, 1e-4, 1e-5, 5e-324, 1.7976931348623157e308,
         2.0 ** 60, 123456789.0, float("nan"), float("inf"), -float("inf"), 1125899906842624.25]
_LOADED: dict = {}              # "fn": the ctypes function or None, "path": its library


def _format_repr(rows: list) -> str:
    """The same text as ``",".join(map(repr, row))`` per row but made by one ``repr`` of the
    whole block: the per-value formatting runs in C, not in a Python loop. The float texts
    (digits, '.', 'e', '+', '-', 'nan', 'inf') hold no '[', ']' or ', '."""
    text = repr(rows)
    return text[2:-2].replace("], [", "\n").replace(", ", ",") + "\n"


def _bind(path: Path):
    fn = ctypes.CDLL(str(path)).qc_format_rows
    fn.restype = ctypes.c_size_t
    fn.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_size_t]
    text = _call(fn, [PROBE])
    if text is None or bytes(text) != _format_repr([PROBE]).encode("ascii"):
        return None
    return fn


def _call(fn, rows: list) -> Optional[memoryview]:
    """The C formatter's text of rows of floats. array('d') would also take ints and bools (and
    write 1.0 where repr writes 1 or True): a chunk whose first or last row holds anything but
    floats goes to repr (the engine's rows are floats throughout: the master's and libcosim's)."""
    cols = len(rows[0])
    if any(type(x) is not float for x in rows[0]) or any(type(x) is not float for x in rows[-1]):
        return None
    values = array("d")
    try:
        for row in rows:                    # the fastest copy of lists of floats into doubles
            values.fromlist(row)
    except TypeError:                       # not numbers: repr says what they are
        return None
    if len(values) != cols * len(rows):     # rows of unequal length: not a CSV block of ours
        return None
    return _call_values(fn, values, cols)


_BUFFER = threading.local()                 # one output buffer per thread, grown as needed


def _call_values(fn, values: array, cols: int) -> Optional[memoryview]:
    """The text of ``values`` (row after row, ``cols`` a row) by the C formatter, as a view of
    this thread's buffer (valid until its next call)."""
    if not values or len(values) % cols:
        return None
    cap = len(values) * (MAX_VALUE_CHARS + 1) + 1
    buf = getattr(_BUFFER, "buf", None)
    if buf is None or len(buf) < cap:
        buf = _BUFFER.buf = ctypes.create_string_buffer(cap)
    n = fn(values.buffer_info()[0], len(values) // cols, cols, buf, len(buf))
    return memoryview(buf).cast("B")[:n] if n else None


def library_path(folder: Path) -> Path:
    """Where the library built from the current sources lives in ``folder`` (content hash)."""
    h = hashlib.sha256(f"{sys.platform} {os.uname().machine if hasattr(os, 'uname') else ''}".encode())
    for f in [SOURCE / "rowfmt.c"] + sorted((SOURCE / "ryu").iterdir()):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return Path(folder) / f"rowfmt-{h.hexdigest()[:16]}.so"


def build(folder: Path) -> Optional[Path]:
    """Compile rowfmt.c into ``folder`` unless it is there; None without a working compiler."""
    lib = library_path(folder)
    if lib.is_file():
        return lib
    if os.name != "posix":
        return None
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=lib.stem + ".", suffix=".tmp", dir=lib.parent)
    os.close(fd)
    cc = os.environ.get("CC", "cc")
    try:
        subprocess.run([cc, "-O2", "-shared", "-fPIC", "-I", str(SOURCE), str(SOURCE / "rowfmt.c"),
                        "-o", tmp], check=True, capture_output=True, timeout=120)
        os.replace(tmp, lib)        # concurrent builders each rename a whole file
    except (OSError, subprocess.SubprocessError):
        return None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def _default_folder() -> Path:
    from . import paths
    root = Path(__file__).resolve().parents[2]
    return root / "build" / "engine" if paths.is_source_checkout(root) else paths.cache_root() / "engine"


def native_formatter(path: Optional[Path] = None):
    """The C formatter (built on first use), or None: no compiler, QCOSIM_CSV_FORMATTER=python,
    or a library that does not reproduce repr on the probe values."""
    if "fn" not in _LOADED:
        fn = None
        if os.environ.get("QCOSIM_CSV_FORMATTER", "c") != "python":
            try:
                lib = path if path is not None else build(_default_folder())
                fn = _bind(lib) if lib is not None else None
                _LOADED["path"] = lib if fn is not None else None
            except (OSError, AttributeError, ImportError):
                fn = None
        _LOADED["fn"] = fn
    return _LOADED["fn"]


def native_library() -> Optional[Path]:
    """The file of the C formatter in use (None: formatting by repr)."""
    return _LOADED.get("path") if native_formatter() is not None else None


def repr_text(rows: list) -> str:
    """The text of rows by Python's repr alone (what the C formatter must reproduce)."""
    return _format_repr(rows) if rows else ""


def native_text(rows: list) -> Optional[bytes]:
    """The bytes of rows by the C formatter; None without it (or for rows it does not take)."""
    fn = native_formatter()
    text = _call(fn, rows) if fn is not None and rows else None
    return None if text is None else bytes(text)


class python_formatter:
    """``with python_formatter():`` format by repr alone (as without a compiler), then restore."""

    def __enter__(self):
        native_formatter()
        self.saved = dict(_LOADED)
        _LOADED.update(fn=None, path=None)
        return self

    def __exit__(self, *exc):
        _LOADED.clear()
        _LOADED.update(self.saved)


def format_block(rows: list):
    """The bytes of ``format_rows(rows)`` (ASCII): a view of a reused buffer when the C
    formatter made them, valid until the next call in this thread (write it at once)."""
    if not rows:
        return b""
    fn = native_formatter()
    if fn is not None:
        text = _call(fn, rows)
        if text is not None:
            return text
    return _format_repr(rows).encode("ascii")


def format_values(values: array, cols: int):
    """The bytes of rows given as doubles, ``cols`` a row (what ``format_block`` writes for the
    same rows of floats): the C formatter's view of its buffer, or repr's text without it."""
    fn = native_formatter()
    text = _call_values(fn, values, cols) if fn is not None else None
    if text is not None:
        return text
    flat = values.tolist()
    return format_block([flat[k:k + cols] for k in range(0, len(flat), cols)])


def format_rows(rows: list) -> str:
    """CSV lines of rows of floats: each value as ``repr``, ',' between, '\\n' after each row."""
    return bytes(format_block(rows)).decode("ascii")


def pack(rows: list) -> bytes:
    """A frame of rows for the writer: count, then the doubles row after row."""
    values = array("d", [x for row in rows for x in row])
    return FRAME.pack(len(values)) + values.tobytes()


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    path, n = argv[0], int(argv[1])
    if len(argv) > 2:                  # the library the parent process loaded
        native_formatter(Path(argv[2]))
    else:
        _LOADED["fn"] = None
    inp = sys.stdin.buffer
    with open(path, "ab") as fh:
        while True:
            head = inp.read(FRAME.size)
            if len(head) < FRAME.size:
                return 0
            (count,) = FRAME.unpack(head)
            values = array("d")
            values.frombytes(inp.read(8 * count))
            fh.write(format_values(values, n))
            fh.flush()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
