"""The text of results.csv's rows: every value as Python's shortest round-trip ``repr``.

One path (issue 23; the candidates and their times are in docs/decisions.md, "CSV text"): the
rows arrive as doubles (an ``array('d')``, the C stepping loop's blocks or the Python loop's
rows copied in); orjson, a dependency, writes a numpy view of them as JSON with Ryu's shortest
round-trip digits, the digits repr takes from dtoa, and a C pass of our own
(csvmend/csvmend.c, through ctypes) mends the two places where orjson's layout differs from
repr's and makes the JSON rows CSV lines. No Python code runs per value.

The fallback is ``repr`` itself (``repr_text``): on a machine without a C compiler, for a chunk
the C pass declines (a NaN or an infinity, which orjson writes as ``null``), and for rows that
are not all floats. The two are byte-identical (tests/test_tool.py: random doubles of every
exponent, and a run's file either way); before the fast path is used it must reproduce repr on
the probe values below, so an orjson whose float text differs falls back to repr instead of
writing other text.
"""
from __future__ import annotations

import ctypes
import threading
from array import array
from pathlib import Path
from typing import Callable, Optional

# values the fast path must write as repr does before it is used
PROBE = [0.0, -0.0, 0.1, -1 / 3, 1e16, 1e15 + 0.5, 1e-4, 1e-5, 1.5e-5, 1e-7, 5e-324,
         1.7976931348623157e308, 2.0 ** 60, 123456789.0, 1125899906842624.25, 9999999999999998.0]
MEND_SOURCE = Path(__file__).resolve().with_name("csvmend") / "csvmend.c"
_LOADED: dict = {}
_BUFFER = threading.local()          # the C pass's output buffer, one per thread, grown as needed


def repr_text(rows: list) -> bytes:
    """The CSV lines of rows by repr: ``",".join(map(repr, row))`` per row, made by one repr of
    the whole block so the per-value work runs in C, not in a Python loop. The texts of floats
    (digits, '.', 'e', '+', '-', 'nan', 'inf') hold no '[', ']' or ', '."""
    if not rows:
        return b""
    return (repr(rows)[2:-2].replace("], [", "\n").replace(", ", ",") + "\n").encode("ascii")


def text(values: array, cols: int) -> bytes:
    """The CSV lines of rows given as doubles, ``cols`` a row: what ``repr_text`` writes for the
    same rows of floats."""
    fast = formatter()
    out = fast(values, cols) if fast is not None and len(values) else None
    if out is not None:
        return out
    flat = values.tolist()
    return repr_text([flat[k:k + cols] for k in range(0, len(flat), cols)])


def formatter() -> Optional[Callable[[array, int], Optional[bytes]]]:
    """The fast path, ``(values, cols) -> bytes`` or None for a chunk it declines; None without
    it (no C compiler, or text that is not repr's on the probe). Compiled and loaded on first use
    (run_scenario asks before its timed section)."""
    if "fast" not in _LOADED:
        fast = _load()
        probe = array("d", PROBE)
        _LOADED["fast"] = fast if fast is not None and fast(probe, len(PROBE)) == repr_text([PROBE]) else None
    return _LOADED["fast"]


def _load():
    try:
        import numpy as np
        from orjson import OPT_SERIALIZE_NUMPY, dumps
        from .cbuild import build_library, engine_build_folder
        lib = build_library(MEND_SOURCE, engine_build_folder())
        mend = ctypes.CDLL(str(lib)).qc_mend if lib is not None else None
    except (ImportError, OSError, AttributeError):
        return None
    if mend is None:
        return None
    mend.restype = ctypes.c_size_t
    mend.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_size_t]

    def fast(values: array, cols: int) -> Optional[bytes]:
        js = dumps(np.frombuffer(values, dtype=np.float64).reshape(-1, cols), option=OPT_SERIALIZE_NUMPY)
        cap = len(js) + len(js) // 2 + 2           # enough for any block (csvmend.c)
        buf = getattr(_BUFFER, "buf", None)
        if buf is None or len(buf) < cap:
            buf = _BUFFER.buf = ctypes.create_string_buffer(cap)
        n = mend(js, len(js), buf, len(buf))
        return ctypes.string_at(buf, n) if n else None
    return fast
