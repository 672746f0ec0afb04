"""The text of CSV rows, and the writer process that can format them off the stepping process.

``format_rows`` gives each value as Python's shortest round-trip ``repr`` (the results.csv
format since issue 2). The text comes from orjson (a dependency: Ryu's shortest round-trip
digits, the digits repr gives) with its two layout differences from repr mended on the whole
block by two regular expressions, so no Python code runs per value (docs/performance.md,
section 10). Without orjson, or with ``QCOSIM_CSV_FORMATTER=python``, the same text comes from one
``repr`` of the block. The two are byte-identical (tests/test_tool.py on random doubles of every
exponent, and a check of probe values before the fast formatter is used).

CsvStream can instead send each chunk of rows, once a run has more than one chunk, as raw
doubles (8 bytes a value, packed in C) through a pipe to this file run as a process
(``QCOSIM_CSV_WRITER=1``, opt-in); it formats them with the same ``format_rows`` and appends
them to the ``.part`` file.

The writer ignores SIGINT and SIGTERM and ends at the end of its input: a Ctrl-C of the run
reaches the master, which stops between steps, and the stream then closes the pipe, waits for
the writer and publishes the file as before. Stdlib only, so it starts in a bare interpreter.

    python csv_writer.py PART_FILE N_COLUMNS [repr | fast [MEND_LIBRARY]]   # frames on stdin: int64 count, count doubles
"""
from __future__ import annotations

import ctypes
import os
import re
import signal
import struct
import sys
import threading
from array import array
from pathlib import Path
from typing import Optional

FRAME = struct.Struct("<q")     # number of doubles that follow
# values the fast formatter must write as repr does before it is used (another orjson whose
# float text differs falls back to Python's repr instead of writing different text)
PROBE = [0.0, -0.0, 0.1, -1 / 3, 1e16, 1e15 + 0.5, 1e-4, 1e-5, 1.5e-5, 1e-7, 5e-324,
         1.7976931348623157e308, 2.0 ** 60, 123456789.0, 1125899906842624.25, 9999999999999998.0]
_LOADED: dict = {}              # "fn": the fast formatter or None
# orjson's shortest round-trip digits (Ryu) differ from repr's layout in two places only
# (checked against repr on random doubles of every exponent: tests/test_tool.py):
_EXPONENT_MINUS = re.compile(rb"e-(?=\d[,\]])")   # one exponent digit: repr writes two (1e-07),
_EXPONENT_PLUS = re.compile(rb"e\+(?=\d[,\]])")  # literal replacements, no template per match
_NOT_A_NUMBER = re.compile(rb'[a-df-zA-Z"]')         # null, true, false, strings: not floats
_SMALL = re.compile(rb"0\.0000([1-9])(\d*)")       # 1e-5 <= |x| < 1e-4: repr writes 1.5e-05


def _format_repr(rows: list) -> str:
    """The same text as ``",".join(map(repr, row))`` per row but made by one ``repr`` of the
    whole block: the per-value formatting runs in C, not in a Python loop. The float texts
    (digits, '.', 'e', '+', '-', 'nan', 'inf') hold no '[', ']' or ', '."""
    text = repr(rows)
    return text[2:-2].replace("], [", "\n").replace(", ", ",") + "\n"


def _small(m) -> bytes:
    if m.string[m.start() - 1] not in b",[-":      # inside a longer number (10.00002): as it is
        return m.group(0)
    digit, rest = m.group(1), m.group(2)
    return digit + b"." + rest + b"e-05" if rest else digit + b"e-05"


def _orjson_text(dumps, rows: list) -> Optional[bytes]:
    """repr's CSV text of rows of floats from orjson's JSON of them, or None for rows that are
    not all finite floats (orjson writes NaN and inf as null, True as true: repr's text for those)."""
    if any(type(x) is not float for x in rows[0]) or any(type(x) is not float for x in rows[-1]):
        return None
    try:
        text = dumps(rows)
    except TypeError:                      # not JSON numbers (numpy scalars, objects): repr
        return None
    return _csv_of_json(text)


def _numpy_text(dumps, values: array, cols: int) -> Optional[bytes]:
    """The same text from doubles without a Python float per value: orjson writes a 2-D numpy
    view of them (its numpy option; the same digits, checked on the probe before use)."""
    import numpy as np
    from orjson import OPT_SERIALIZE_NUMPY
    return _csv_of_json(dumps(np.frombuffer(values, dtype=np.float64).reshape(-1, cols),
                              option=OPT_SERIALIZE_NUMPY))


def _csv_of_json(text: bytes) -> Optional[bytes]:
    """repr's CSV lines from orjson's JSON of rows of floats; None if there is a value that is
    not a finite float (null, true, ...). The C pass checks every character itself (the regular
    expression's search of the whole text cost as much as the pass)."""
    mend = _LOADED.get("mend")
    if mend is not None:                   # the C pass (csvmend/csvmend.c): one pass, no regex
        cap = len(text) + len(text) // 2 + 2
        buf = getattr(_BUFFER, "buf", None)
        if buf is None or len(buf) < cap:
            buf = _BUFFER.buf = ctypes.create_string_buffer(cap)
        n = mend(text, len(text), buf, len(buf))
        if n:
            return ctypes.string_at(buf, n)
    if _NOT_A_NUMBER.search(text):
        return None
    if b"e" in text:
        text = _EXPONENT_PLUS.sub(b"e+0", _EXPONENT_MINUS.sub(b"e-0", text))
    if b"0.0000" in text:
        text = _SMALL.sub(_small, text)
    return text[2:-2].replace(b"],[", b"\n") + b"\n"


_BUFFER = threading.local()                 # one output buffer per thread, grown as needed
MEND_SOURCE = Path(__file__).resolve().with_name("csvmend") / "csvmend.c"


def mend_library_path(folder: Path) -> Path:
    """Where the mend library built from the current source lives in ``folder`` (content hash)."""
    from .cbuild import library_path
    return library_path(MEND_SOURCE, folder)


def build_mend(folder: Path) -> Optional[Path]:
    """Compile csvmend.c into ``folder`` unless it is there; None without a working compiler."""
    from .cbuild import build_library
    return build_library(MEND_SOURCE, folder)


def _load_mend(lib: Optional[Path] = None):
    """The C layout pass, or None (no compiler, QCOSIM_CSV_FORMATTER=regex): the regular
    expressions then do the same (tests/test_tool.py checks both against repr)."""
    if os.environ.get("QCOSIM_CSV_FORMATTER", "fast") == "regex":
        return None
    try:
        if lib is None:
            from .cbuild import engine_build_folder
            lib = build_mend(engine_build_folder())
        if lib is None:
            return None
        fn = ctypes.CDLL(str(lib)).qc_mend
    except (OSError, AttributeError, ImportError):   # ImportError: run as a bare script
        return None
    fn.restype = ctypes.c_size_t
    fn.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_size_t]
    _LOADED["mend_path"] = lib
    return fn


def fast_formatter(mend_library: Optional[Path] = None):
    """The fast formatter (orjson, the dependency), or None: orjson missing,
    QCOSIM_CSV_FORMATTER=python, or an orjson whose float text is not repr's on the probe values."""
    if "fn" not in _LOADED:
        fn = None
        if os.environ.get("QCOSIM_CSV_FORMATTER", "fast") != "python":
            try:
                from orjson import dumps
            except ImportError:
                dumps = None
            _LOADED["mend"] = None
            if dumps is not None:
                expected = _format_repr([PROBE]).encode("ascii")
                _LOADED["mend"] = _load_mend(mend_library)
                if _LOADED["mend"] is not None and _orjson_text(dumps, [PROBE]) != expected:
                    _LOADED["mend"] = None      # a C pass that is not repr's: the regular expressions
                if _orjson_text(dumps, [PROBE]) == expected:
                    def fn(rows, dumps=dumps):
                        return _orjson_text(dumps, rows)
                    _LOADED["np"] = _numpy_formatter(dumps, expected)
        _LOADED["fn"] = fn
    return _LOADED["fn"]


def _numpy_formatter(dumps, expected: bytes):
    """format_values' path through numpy, or None (no numpy, or text that is not repr's)."""
    try:
        def fn(values, cols, dumps=dumps):
            return _numpy_text(dumps, values, cols)
        return fn if fn(array("d", PROBE), len(PROBE)) == expected else None
    except (ImportError, TypeError, ValueError, AttributeError):
        return None


def repr_text(rows: list) -> str:
    """The text of rows by Python's repr alone (what the fast formatter must reproduce)."""
    return _format_repr(rows) if rows else ""


def fast_text(rows: list) -> Optional[bytes]:
    """The bytes of rows by the fast formatter; None without it (or for rows it does not take)."""
    fn = fast_formatter()
    return fn(rows) if fn is not None and rows else None


class python_formatter:
    """``with python_formatter():`` format by repr alone (as without orjson), then restore."""

    def __enter__(self):
        fast_formatter()
        self.saved = dict(_LOADED)
        _LOADED.update(fn=None, np=None)
        return self

    def __exit__(self, *exc):
        _LOADED.clear()
        _LOADED.update(self.saved)


def mend_library() -> Optional[Path]:
    """The file of the C layout pass in use (None: the regular expressions mend the layout)."""
    return _LOADED.get("mend_path") if c_mend_loaded() else None


def numpy_path_loaded() -> bool:
    """Whether format_values writes doubles through orjson's numpy option (no float objects)."""
    fast_formatter()
    return _LOADED.get("np") is not None


def c_mend_loaded() -> bool:
    """Whether the C layout pass is in use (else the regular expressions mend the layout)."""
    fast_formatter()
    return _LOADED.get("mend") is not None


class regex_mends:
    """``with regex_mends():`` the layout mended by the regular expressions (as without a
    compiler), then the C pass again."""

    def __enter__(self):
        fast_formatter()
        self.saved = _LOADED.get("mend")
        _LOADED["mend"] = None
        return self

    def __exit__(self, *exc):
        _LOADED["mend"] = self.saved


def format_block(rows: list) -> bytes:
    """The bytes of ``format_rows(rows)`` (ASCII)."""
    if not rows:
        return b""
    fn = fast_formatter()
    if fn is not None:
        text = fn(rows)
        if text is not None:
            return text
    return _format_repr(rows).encode("ascii")


def format_values(values: array, cols: int) -> bytes:
    """The bytes of rows given as doubles, ``cols`` a row (what ``format_block`` writes for the
    same rows of floats)."""
    fast_formatter()
    np_fn = _LOADED.get("np")
    if np_fn is not None and len(values):
        text = np_fn(values, cols)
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
    if len(argv) > 2 and argv[2] == "repr":     # the parent formats by repr: so does the writer
        _LOADED["fn"] = None
    elif len(argv) > 3:                          # the C pass the parent built (a bare script
        fast_formatter(Path(argv[3]))            # cannot find the build folder itself)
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
