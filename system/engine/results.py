"""Result files that are never left half-written.

Rows stream to ``results.csv.part`` in chunks (memory stays flat however long
the run). On success the file is renamed to ``results.csv``; on failure or
interruption it becomes ``results.incomplete.csv`` and ``metrics.json`` says
``"complete": false`` with the reason. JSON files are written to a temporary
name and renamed, so a reader never sees a truncated file.
"""
from __future__ import annotations

import csv
import io
import json
import os
from array import array
from pathlib import Path
from time import monotonic
from typing import Any, Optional

from .recording import block_rows
from .csv_writer import FRAME, format_block, format_rows, format_values, pack  # noqa: F401 (format_rows: the text API)


FLUSH_SECONDS = 1.0   # rows reach disk at least this often (wall time): a native crash loses at most that


def csv_header(columns: list[str]) -> str:
    """The header line, each name quoted as RFC 4180 requires (a comma, quote or line break)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(columns)
    return buf.getvalue()


class CsvStream:
    """Append-only CSV with a header; ``close(complete)`` publishes it."""

    def __init__(self, out_dir: Path, columns: list[str], chunk_rows: int = 2000,
                 name: str = "results"):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.part = self.out_dir / f"{name}.csv.part"
        for stale in (self.out_dir / f"{name}.csv", self.out_dir / f"{name}.incomplete.csv"):
            if stale.is_file():   # a run writes into a fresh staging folder (staging.py); other users
                stale.unlink()    # (interop's libcosim results) write in place
        self._fh = open(self.part, "wb")    # the rows arrive as ASCII bytes (csv_writer.format_block)
        self._fh.write(csv_header(["time"] + columns).encode("utf-8"))
        self._buf: list[list[float]] = []   # rows as lists (text by repr) ...
        self._values: Optional[array] = None  # ... or as doubles (no lists kept alive for the cyclic GC)
        self._pending = 0                      # rows not yet written
        self._mode: Optional[str] = None       # "values" or "lists": the first row decides
        self.chunk = chunk_rows
        self.rows = 0
        self.path: Path | None = None
        self.columns = 1 + len(columns)
        self._writer = None           # csv_writer process, from the second chunk on
        # opt-in (QCOSIM_CSV_WRITER=1): measured slower end to end on a busy 2-core machine
        # (docs/performance.md), and rows handed to it reach the disk later than FLUSH_SECONDS
        self.offload = os.environ.get("QCOSIM_CSV_WRITER", "0") == "1"
        self._broken: Optional[OSError] = None   # the first write error, raised again on any later write
        self._flushed = monotonic()

    def __call__(self, row: list[float]) -> None:
        if self._mode == "values":
            # kept as doubles and the list let go at once: a chunk of lists kept alive made the
            # cyclic GC's collections cost 0.06-0.15 s over the default run (docs/performance.md)
            if len(row) != self.columns:
                raise ValueError(f"{self.part}: a row of {len(row)} values for {self.columns} columns")
            self._values.fromlist(row)
        elif self._mode == "lists":
            self._buf.append(row)
        else:
            self._first(row)
        self._taken(1)

    def _taken(self, n: int) -> None:
        self._pending += n
        self.rows += n
        if self._pending >= self.chunk or monotonic() - self._flushed >= FLUSH_SECONDS:
            self.flush()

    def block(self, data: bytes) -> None:
        """Rows as the bytes of rows x columns doubles (the C stepping loop, cloop.py)."""
        if len(data) % (8 * self.columns):
            raise ValueError(f"{self.part}: a block of {len(data)} bytes for {self.columns} columns")
        n = len(data) // (8 * self.columns)
        if self._mode is None:
            from . import csv_writer
            self._mode = "values" if csv_writer.fast_formatter() is not None else "lists"
            if self._mode == "values":
                self._values = array("d")
        if self._mode == "values":
            self._values.frombytes(data)
        else:
            self._buf.extend(block_rows(data, self.columns))
        self._taken(n)

    def _first(self, row: list[float]) -> None:
        """The fast formatter takes rows of floats: the engine's rows are floats throughout (the
        master's from fmi2GetReal, libcosim's), so the first row's types decide for the stream."""
        from . import csv_writer
        if (csv_writer.fast_formatter() is not None and len(row) == self.columns
                and all(type(x) is float for x in row)):
            self._mode = "values"
            self._values = array("d", row)
        else:
            self._mode = "lists"
            self._buf.append(row)

    def flush(self, last: bool = False) -> None:
        self._flushed = monotonic()
        if self._broken is not None:   # a write failed: the file ends mid-row, add nothing after it
            raise self._broken
        if not self._pending:
            return
        try:
            self._flush(last)
        except OSError as e:
            self._broken = e
            raise

    def _flush(self, last: bool) -> None:
        if self._writer is None and self.offload and not last:
            self._start_writer()
        if self._writer is not None:
            try:
                if self._values is not None:
                    self._writer.stdin.write(FRAME.pack(len(self._values)) + self._values.tobytes())
                else:
                    self._writer.stdin.write(pack(self._buf))
                self._writer.stdin.flush()   # the rows leave this process now (a crash keeps them)
            except OSError as e:          # the writer died: its exit status says why
                self._stop_writer()
                raise OSError(f"{self.part}: the CSV writer process failed ({e})") from None
        elif self._values is not None:
            self._fh.write(format_values(self._values, self.columns))
            self._fh.flush()
        else:
            self._fh.write(format_block(self._buf))
            self._fh.flush()
        self._buf.clear()
        if self._values is not None:
            self._values = array("d")
        self._pending = 0

    def _start_writer(self) -> None:
        import subprocess
        import sys
        from . import csv_writer
        self._fh.flush()
        mend = csv_writer.mend_library()
        how = (["fast"] + ([str(mend)] if mend else [])) if csv_writer.fast_formatter() is not None else ["repr"]
        try:
            self._writer = subprocess.Popen([sys.executable, csv_writer.__file__, str(self.part),
                                             str(self.columns)] + how,
                                            stdin=subprocess.PIPE)
        except OSError:                   # no process to spare: format here
            self._writer = None

    def _stop_writer(self) -> None:
        w, self._writer = self._writer, None
        try:
            w.stdin.close()
        except OSError:
            pass
        if w.wait() != 0:
            raise OSError(f"{self.part}: the CSV writer process ended with status {w.returncode}")

    def close(self, complete: bool) -> Path:
        if self._fh is None:
            return self.path
        try:
            self.flush(last=True)
            if self._writer is not None:
                self._stop_writer()
        except BaseException:
            fh, self._fh = self._fh, None   # the staging file stays as it is: the caller reports the error
            try:
                fh.close()
            except OSError:                 # its buffer cannot be written either: the first error counts
                pass
            raise
        self._fh.close()
        self._fh = None
        final = self.out_dir / (f"{self.name}.csv" if complete else f"{self.name}.incomplete.csv")
        os.replace(self.part, final)
        self.path = final
        return final


def write_json(path: Path, data: Any, sort_keys: bool = True) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=2, sort_keys=sort_keys, allow_nan=False, default=_json_default)
        fh.write("\n")
    os.replace(tmp, path)


def _json_default(x):
    try:
        import numpy as np
        if isinstance(x, np.generic):
            return x.item()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {x!r}")


def read_csv(path: Path):
    """(columns, numpy array) of a results CSV."""
    import numpy as np
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, data


def read_csv_columns(path: Path, columns=None, max_rows: int = 20000):
    """(columns, array) with only the given columns and at most ~max_rows rows (evenly strided,
    the last row always kept): what plots need from a CSV of any length, in flat memory."""
    import numpy as np
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
        n = sum(1 for _ in fh)
    cols = [c for c in header if columns is None or c in columns]
    idx = [header.index(c) for c in cols]
    stride = max(1, -(-n // max_rows))
    with open(path, newline="") as fh:
        next(csv.reader(fh))
        lines = [line for k, line in enumerate(fh) if k % stride == 0 or k == n - 1]
    if not lines:
        return cols, np.zeros((0, len(cols)))
    return cols, np.loadtxt(lines, delimiter=",", usecols=idx, ndmin=2, dtype=float)
