"""Verified caches (issue 28): what a cache entry was made from is recorded in it, and checked
before every use.

An entry (an extracted archive, a built FMU, a compiled library) carries the sha256 of its source
and of each of its files; ``tree_ok`` re-hashes the files (once per process for an unchanged
file: path, mtime, size) and a damaged, half-written or replaced entry is made again, never
trusted. Entries are made under a lock (``locked``: flock, waiting for another maker, a stop
request honoured while waiting) into a temporary name and renamed into place, so concurrent
makers of the same entry are safe and a reader never sees half of one. Long hashes and waits
check the stop request of the one signal policy (signals.py) and raise KeyboardInterrupt.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

from . import signals

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None

RECORD = ".qcosim-cache.json"   # inside an extracted tree: its source's sha256, every file's sha256
CHUNK = 1 << 20
_KNOWN: dict = {}    # (path, mtime_ns, size) -> sha256, per process


def check_stop() -> None:
    """KeyboardInterrupt once a stop was requested (SIGINT, SIGTERM, SIGHUP: signals.py)."""
    if signals.stop_requested():
        raise KeyboardInterrupt("stopped on request")


def file_sha256(path: Path) -> str:
    """sha256 of a file, read in chunks (a stop request is honoured between them); once per
    process for an unchanged file."""
    path = Path(path)
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    hit = _KNOWN.get(key)
    if hit is not None:
        return hit
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            check_stop()
            block = fh.read(CHUNK)
            if not block:
                break
            h.update(block)
    if len(_KNOWN) > 4096:
        _KNOWN.clear()
    _KNOWN[key] = h.hexdigest()
    return _KNOWN[key]


@contextmanager
def locked(path: Path):
    """Hold an exclusive flock on ``path`` (created) for the block; waits for another holder,
    honouring a stop request while it waits."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        if fcntl is not None:
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    check_stop()
                    time.sleep(0.05)
        yield
    finally:
        os.close(fd)   # the flock goes with it


def _files(folder: Path) -> list[str]:
    out = []
    for dirpath, _dirs, names in os.walk(folder):
        for n in names:
            rel = os.path.relpath(os.path.join(dirpath, n), folder)
            if rel != RECORD:
                out.append(rel)
    return sorted(out)


def record_tree(folder: Path, source_sha256: str) -> None:
    """Write the record of a freshly made tree (before it is renamed into place)."""
    folder = Path(folder)
    rec = {"source_sha256": source_sha256, "files": {rel: file_sha256(folder / rel) for rel in _files(folder)}}
    (folder / RECORD).write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")


def tree_ok(folder: Path, source_sha256: str) -> bool:
    """The tree is whole and made from this source: its record names the source's sha256, it
    holds exactly the recorded files, each with its recorded sha256."""
    folder = Path(folder)
    try:
        rec = json.loads((folder / RECORD).read_text())
        files = rec["files"]
        if rec.get("source_sha256") != source_sha256 or sorted(files) != _files(folder):
            return False
        return all(file_sha256(folder / rel) == sha for rel, sha in files.items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False


def replace_tree(tmp: Path, folder: Path) -> None:
    """Put the made tree ``tmp`` in place of ``folder`` (a damaged one is moved away first)."""
    tmp, folder = Path(tmp), Path(folder)
    old: Optional[Path] = None
    if os.path.lexists(folder):
        old = folder.with_name(f".{folder.name}.bad-{os.getpid()}-{time.monotonic_ns()}")
        os.rename(folder, old)
    os.rename(tmp, folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def remove_dead(parent: Path, prefix: str) -> None:
    """Remove half-made entries ``<prefix><pid>-...`` of processes that no longer exist."""
    for p in Path(parent).glob(prefix + "*"):
        pid = p.name[len(prefix):].split("-", 1)[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
        except OSError:
            pass
