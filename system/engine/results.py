"""Result files that are never left half-written.

Rows stream to ``results.csv.part`` in chunks (memory stays flat however long
the run). On success the file is renamed to ``results.csv``; on failure or
interruption it becomes ``results.incomplete.csv`` and ``metrics.json`` says
``"complete": false`` with the reason. JSON files are written to a temporary
name and renamed, so a reader never sees a truncated file.

Crash-only rows: every row also goes, as its doubles, to ``results.rows.bin`` the moment it
arrives (one unbuffered write per row or block: in the kernel even if the process dies next;
the C stepping loop's guard writes the rows it holds when the process crashes, cloop.py). The
journal is removed when the stream closes; after a crash ``recover`` turns it into
``results.incomplete.csv`` (the rows the text file had not reached yet included).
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

from . import csvtext
from .recording import block_rows


FLUSH_SECONDS = 1.0   # rows reach disk at least this often (wall time): a native crash loses at most that


def csv_header(columns: list[str]) -> str:
    """The header line, each name quoted as RFC 4180 requires (a comma, quote or line break)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(columns)
    return buf.getvalue()


class CsvStream:
    """Append-only CSV with a header; ``close(complete)`` publishes it. The text of the rows:
    csvtext.py."""

    def __init__(self, out_dir: Path, columns: list[str], chunk_rows: int = 2000,
                 name: str = "results", journal: bool = False):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.part = self.out_dir / f"{name}.csv.part"
        for stale in (self.out_dir / f"{name}.csv", self.out_dir / f"{name}.incomplete.csv"):
            if stale.is_file():   # a run writes into a fresh staging folder (staging.py); other users
                stale.unlink()    # (interop's libcosim results) write in place
        self._fh = open(self.part, "wb")    # the rows arrive as ASCII bytes (csvtext)
        self._fh.write(csv_header(["time"] + columns).encode("utf-8"))
        self._broken: Optional[OSError] = None   # the first write error, raised again on any later write
        try:
            self._fh.flush()                # the header on disk at once: a crashed run's rows are read by it
        except OSError as e:
            self._broken = e
        self.journal: Optional[Path] = None
        self._jfd = -1
        if journal:
            self.journal = self.out_dir / f"{name}.{JOURNAL_SUFFIX}"
            self._jfd = os.open(self.journal, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        # rows kept as doubles, each list let go at once: a chunk of lists kept alive made the
        # cyclic GC's collections cost 0.06-0.15 s over the default run (docs/performance.md)
        self._values = array("d")
        self._lists: Optional[list] = None     # ... or as lists, when the first row is not all floats
        self._pending = 0                      # rows not yet written
        self.chunk = chunk_rows
        self.rows = 0
        self.path: Path | None = None
        self.columns = 1 + len(columns)
        self._flushed = monotonic()

    def __call__(self, row: list[float]) -> None:
        if not self.rows and self._lists is None and not (
                len(row) == self.columns and all(type(x) is float for x in row)):
            self._lists = []   # not the engine's rows of floats: written by repr as they are
        if self._lists is not None:
            self._lists.append(row)
        elif len(row) != self.columns:
            raise ValueError(f"{self.part}: a row of {len(row)} values for {self.columns} columns")
        else:
            self._values.fromlist(row)
            if self._jfd >= 0:
                self._journal(array("d", row).tobytes())
        self._taken(1)

    def block(self, data: bytes) -> None:
        """Rows as the bytes of rows x columns doubles (the C stepping loop, cloop.py)."""
        if len(data) % (8 * self.columns):
            raise ValueError(f"{self.part}: a block of {len(data)} bytes for {self.columns} columns")
        if self._lists is not None:
            self._lists.extend(block_rows(data, self.columns))
        else:
            self._values.frombytes(data)
            if self._jfd >= 0:
                self._journal(data)
        self._taken(len(data) // (8 * self.columns))

    def _journal(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._jfd, view)
            view = view[n:]

    @property
    def journal_fd(self) -> int:
        """The journal's descriptor (-1 without one): the C loop's guard writes the rows it holds there
        when the process crashes (cloop.py)."""
        return self._jfd

    def _taken(self, n: int) -> None:
        self._pending += n
        self.rows += n
        if self._pending >= self.chunk or monotonic() - self._flushed >= FLUSH_SECONDS:
            self.flush()

    def flush(self) -> None:
        self._flushed = monotonic()
        if self._broken is not None:   # a write failed: the file ends mid-row, add nothing after it
            raise self._broken
        if not self._pending:
            return
        try:
            if self._lists is not None:
                self._fh.write(csvtext.repr_text(self._lists))
                self._lists.clear()
            else:
                self._fh.write(csvtext.text(self._values, self.columns))
                self._values = array("d")
            self._fh.flush()
        except OSError as e:
            self._broken = e
            raise
        self._pending = 0

    def _close_journal(self, remove: bool) -> None:
        if self._jfd >= 0:
            os.close(self._jfd)
            self._jfd = -1
            if remove and self.journal is not None:
                try:
                    self.journal.unlink()
                except OSError:
                    pass

    def close(self, complete: bool) -> Path:
        if self._fh is None:
            return self.path
        try:
            self.flush()
        except BaseException:
            self._close_journal(remove=True)   # the caller reports the write error; the journal adds nothing
            fh, self._fh = self._fh, None   # the staging file stays as it is: the caller reports the error
            try:
                fh.close()
            except OSError:                 # its buffer cannot be written either: the first error counts
                pass
            raise
        self._fh.close()
        self._fh = None
        self._close_journal(remove=True)       # every row is in the text file now
        final = self.out_dir / (f"{self.name}.csv" if complete else f"{self.name}.incomplete.csv")
        os.replace(self.part, final)
        self.path = final
        return final


JOURNAL_SUFFIX = "rows.bin"


def recover(folder: Path, pid: str = "?", name: str = "results") -> Optional[Path]:
    """The rows of a run whose process died, from its staging folder: ``results.incomplete.csv``
    made of the header of ``results.csv.part`` and every whole row of the journal (the text of
    each value as the stream writes it), and a ``metrics.json`` saying so when the run left none.
    None when there is no journal (the .part file stays as it is)."""
    folder = Path(folder)
    part, journal = folder / f"{name}.csv.part", folder / f"{name}.{JOURNAL_SUFFIX}"
    if not (part.is_file() and journal.is_file()):
        return None
    with open(part, newline="") as fh:
        header_line = fh.readline()
    cols = len(next(csv.reader([header_line]))) if header_line.endswith("\n") else 0
    if cols == 0:
        return None
    final = folder / f"{name}.incomplete.csv"
    tmp = final.with_name(final.name + ".tmp")
    rows = 0
    block = 8 * cols * 20000
    with open(journal, "rb") as src, open(tmp, "wb") as out:
        out.write(header_line.encode("utf-8"))
        carry = b""
        while True:
            data = src.read(block)
            if not data:
                break
            data = carry + data
            whole = len(data) - len(data) % (8 * cols)
            carry = data[whole:]
            values = array("d")
            values.frombytes(data[:whole])
            if values:
                out.write(csvtext.text(values, cols))
                rows += len(values) // cols
        out.flush()
        os.fsync(out.fileno())
    os.replace(tmp, final)
    part.unlink()
    journal.unlink()
    metrics = folder / "metrics.json"
    if not metrics.is_file():
        write_json(metrics, {"complete": False, "results": final.name, "steps_done": max(rows - 1, 0),
                             "error": f"the process that ran it (pid {pid}) died after {rows} rows; these "
                                      f"are the rows it had computed"})
    return final


def _sorted(obj: Any) -> Any:
    """Dicts at every level with their keys sorted (what json's sort_keys does)."""
    if isinstance(obj, dict):
        return {k: _sorted(obj[k]) for k in sorted(obj)}
    if isinstance(obj, (list, tuple)):
        return [_sorted(v) for v in obj]
    return obj


def write_json(path: Path, data: Any, sort_keys: bool = True, first: tuple = ()) -> None:
    """``data`` as indented JSON, written atomically; with ``sort_keys`` the keys sorted at every
    level, except that the top-level keys named in ``first`` come first, in that order."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    if first and sort_keys and isinstance(data, dict):
        lead = [k for k in first if k in data]
        data = {k: _sorted(data[k]) for k in lead + sorted(k for k in data if k not in lead)}
        sort_keys = False
    try:
        with open(tmp, "w") as fh:
            json.dump(data, fh, indent=2, sort_keys=sort_keys, allow_nan=False, default=_json_default)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:   # a full disk: no half-written .part left behind
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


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
