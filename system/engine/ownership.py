"""What in an output folder is ours, and what may become one (issue 28; staging.py publishes).

A published result lists every file it wrote in its ``manifest.json`` (``"files"``); a result
written before that list existed is recognised by its metrics.json beside results.csv or
results.incomplete.csv and its known names. ``check_writable`` refuses, before anything is
written, an output folder that a run must not replace: a path no file system holds, a file, a
folder holding anything no run of ours wrote (a user's notes, another run's output, this run's
own inputs), a folder inside another run's output. ``commit_files`` puts a new result into an
existing folder file by file where the folder cannot be swapped whole (a mount point, a folder
that gained other files meanwhile), replacing only the files of the previous result.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Iterable, Optional

from .errors import ConfigurationError
from .paths import check_path_text

RECORD = "manifest.json"     # a published result lists its files here, under "files"
# a result written before the list existed: the files a run of ours writes
LEGACY_NAMES = frozenset({"metrics.json", "manifest.json", "results.csv", "results.incomplete.csv",
                          "results.csv.part", "results.units.json", "results.mat", "results.h5",
                          "results.rows.bin"})
# our own leftovers inside an output folder (a staging folder or lock inside a mount point, the
# rows of a crashed run): never refused, never deleted with the folder
LEFTOVER = re.compile(r"^\.qcosim-|\.crashed-\d+$")


def scenario_chain(path: Optional[Path]) -> list[Path]:
    """The scenario file and every file its 'extends' chain reads (unreadable links end it)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    from .scenario import MAX_EXTENDS
    out: list[Path] = []
    p = Path(path).resolve() if path is not None else None
    while p is not None and p.is_file() and p not in out and len(out) <= MAX_EXTENDS:
        out.append(p)
        try:
            ext = tomllib.loads(p.read_text(encoding="utf-8")).get("extends")
        except (OSError, ValueError, UnicodeDecodeError):
            break
        p = (p.parent / ext).resolve() if isinstance(ext, str) and ext and "\0" not in ext else None
    return out


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def is_result(folder: Path) -> bool:
    """A folder a run of ours published: its manifest lists its files, or (written before that
    list existed) it holds metrics.json beside results.csv or results.incomplete.csv."""
    folder = Path(folder)
    rec = _json(folder / RECORD) if (folder / RECORD).is_file() else None
    if isinstance(rec, dict) and isinstance(rec.get("files"), list):
        return True
    return (folder / "metrics.json").is_file() and (
        (folder / "results.csv").exists() or (folder / "results.incomplete.csv").exists())


def owned(folder: Path) -> set:
    """The top-level names of ``folder`` that a run of ours wrote (empty: not a result)."""
    folder = Path(folder)
    rec = _json(folder / RECORD) if (folder / RECORD).is_file() else None
    if isinstance(rec, dict) and isinstance(rec.get("files"), list):
        return {str(f).split("/", 1)[0] for f in rec["files"] if isinstance(f, str)} | {RECORD}
    if not is_result(folder):
        return set()
    names = set(LEGACY_NAMES)
    info = _json(folder / "metrics.json")
    if isinstance(info, dict):
        for v in info.values():   # the artefacts it lists (plots, the MAT/HDF5 copy)
            for item in (v if isinstance(v, list) else [v]):
                if isinstance(item, str) and "/" not in item and (folder / item).exists():
                    names.add(item)
    return names


def complete_result(folder: Path) -> bool:
    """``folder`` holds a complete result of ours (metrics.json says so)."""
    info = _json(Path(folder) / "metrics.json")
    return is_result(folder) and isinstance(info, dict) and info.get("complete") is True


def foreign_entries(folder: Path) -> list[str]:
    """Entries of an existing output folder that no run of ours wrote (leftovers excepted)."""
    ours = owned(folder)
    return sorted(p.name for p in folder.iterdir() if p.name not in ours and not LEFTOVER.search(p.name))


def _describe(folder: Path, name: str) -> str:
    p = folder / name
    if p.is_dir() and is_result(p):
        return f"{name}/ (the output of another run)"
    m = re.match(r"^\.(.+)\.(lock|staging-\d+-.*)$", name)
    if m:
        return f"{name} (another run writes into {m.group(1)}/ here)"
    return name + ("/" if p.is_dir() else "")


def check_writable(folder: Path, inputs: Iterable = ()) -> None:
    """Bad input (exit 2) if ``folder`` cannot become this run's output folder, checked before
    anything is written: a path no file system holds, a path that is a file, a folder that holds
    files no run of ours wrote, one that lies inside another run's output or holds this run's own
    inputs, a parent where nothing can be written."""
    check_path_text(folder, "output folder")
    shown = Path(folder)
    real = Path(os.path.realpath(os.path.abspath(folder)))
    if real.exists() and not real.is_dir():
        raise ConfigurationError(f"output folder {shown} exists and is not a folder")
    for above in real.parents:
        if is_result(above):
            raise ConfigurationError(f"output folder {shown} lies inside {above}, the output of another "
                                     f"run (publishing that one again would delete it); choose a folder "
                                     f"outside it")
    for p in inputs:
        if p is None:
            continue
        rp = Path(os.path.realpath(os.path.abspath(p)))
        if rp == real or real in rp.parents:
            raise ConfigurationError(f"output folder {shown} contains {p}, an input of this run (a run "
                                     f"replaces its output folder); choose an output folder that does not "
                                     f"hold the run's inputs")
    probe = real.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigurationError(f"output folder {shown}: {probe} is not a folder")
    where = probe
    if real.is_dir() and not can_write(probe):
        where = real   # e.g. a mount point whose parent is not ours: staging and lock inside it
    try:
        fd, name = tempfile.mkstemp(prefix=".write-test-", dir=where)
        os.close(fd)
        os.unlink(name)
    except OSError as e:
        raise ConfigurationError(f"output folder {shown}: cannot write in {where}: {e.strerror}") from None
    if real.is_dir():
        if not os.access(real, os.W_OK | os.X_OK):
            raise ConfigurationError(f"output folder {shown} is not writable")
        foreign = foreign_entries(real)
        if foreign:
            shown_names = ", ".join(_describe(real, n) for n in foreign[:5])
            more = f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
            raise ConfigurationError(f"output folder {shown} holds files that are not the result of a "
                                     f"run of ours ({shown_names}{more}); a run replaces the folder: "
                                     f"move them away, or choose a new or empty folder")


def can_write(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


# ----------------------------------------------------------------------------- committing files
def _files(folder: Path) -> list[str]:
    """Every file below ``folder`` as a relative path, sorted."""
    out = []
    for dirpath, _dirs, names in os.walk(folder):
        for n in names:
            out.append(os.path.relpath(os.path.join(dirpath, n), folder))
    return sorted(out)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _place(src: Path, tmp: Path) -> None:
    """``src`` at ``tmp``: a hard link (same file system), else a copy verified by its sha256."""
    try:
        os.link(src, tmp)
        return
    except OSError:
        pass
    shutil.copyfile(src, tmp)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    if _sha256(src) != _sha256(tmp):
        raise OSError(errno.EIO, f"the copy of {src.name} differs from the file written", str(tmp))


def commit_files(src: Path, dest: Path) -> None:
    """Put the files of ``src`` into the existing folder ``dest`` one by one (see the module
    docstring): every file first beside its place under a temporary name, then the old
    metrics.json withdrawn, the new files renamed into place with metrics.json last, then the
    files of the previous result that the new one does not have removed. Nothing else in
    ``dest`` is touched; ``src`` stays whole until the end (a crash leaves it to be recovered)."""
    new = _files(src)
    old = owned(dest)
    tag = f".qcosim-part-{os.getpid()}-"
    placed = []
    try:
        for rel in new:
            final = dest / rel
            final.parent.mkdir(parents=True, exist_ok=True)
            tmp = final.with_name(tag + final.name)
            _place(src / rel, tmp)
            placed.append((tmp, final))
    except BaseException:
        for tmp, _ in placed:
            try:
                tmp.unlink()
            except OSError:
                pass
        raise
    if (dest / "metrics.json").is_file():
        os.unlink(dest / "metrics.json")
    placed.sort(key=lambda tf: tf[1].name == "metrics.json")
    for tmp, final in placed:
        if final.is_dir() and not final.is_symlink():
            shutil.rmtree(final)
        os.replace(tmp, final)
    keep = {rel.split(os.sep, 1)[0] for rel in new}
    for name in old - keep:
        p = dest / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        elif p.exists() or p.is_symlink():
            try:
                p.unlink()
            except OSError:
                pass
    shutil.rmtree(src, ignore_errors=True)


def list_files(folder: Path) -> None:
    """Record in ``folder``'s manifest.json every file it holds (what a later run may replace)."""
    path = Path(folder) / RECORD
    rec = _json(path) if path.is_file() else None
    if not isinstance(rec, dict):
        rec = {}
    names = [f for f in _files(folder) if f != RECORD]
    rec["files"] = sorted(set(names) | {RECORD})
    tmp = path.with_name(RECORD + ".part")
    try:
        with open(tmp, "w") as fh:
            json.dump(rec, fh, indent=2, sort_keys=True)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


