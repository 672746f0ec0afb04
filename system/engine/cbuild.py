"""C sources of the engine compiled on first use: one content-addressed shared library each.

The engine's C parts (the CSV layout pass, csvmend/; the stepping loop, cstep/cloop.c with the
core cstep/cstep.c) are built with the system's C compiler (``CC``, default ``cc``) into a folder
the caller names (build/engine in a source checkout, the per-user cache when installed), under a
name derived from the bytes of every source and header and the platform, so an edited file or
another interpreter gets its own library. No compiler: ``None``, and the caller uses its
pure-Python path. A library carries the sha256 it was written with (``<library>.sha256``) and is
checked against it before use: a truncated or replaced library is compiled again (cache.py);
compilers of the same library take turns (a lock) and each renames a whole file.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence, Union


Sources = Union[Path, Sequence[Path]]


def _files(sources: Sources) -> list[Path]:
    return [Path(sources)] if isinstance(sources, (str, os.PathLike)) else [Path(s) for s in sources]


def library_path(sources: Sources, folder: Path, suffix: str = ".so", salt: str = "") -> Path:
    """Where the library of ``sources`` (one file or several; headers among them are hashed,
    not compiled) goes: named after the first, keyed by every file's name and bytes."""
    files = _files(sources)
    machine = os.uname().machine if hasattr(os, "uname") else ""
    key = f"{sys.platform} {machine}" + (f" {salt}" if salt else "")
    h = hashlib.sha256(key.encode())
    for f in files:
        data = f.read_bytes()
        h.update(f"\0{f.name}\0{len(data)}\0".encode() + data)
    return Path(folder) / f"{files[0].stem}-{h.hexdigest()[:16]}{suffix}"


def build_library(sources: Sources, folder: Path, flags: Sequence[str] = (), suffix: str = ".so",
                  salt: str = "") -> Optional[Path]:
    """Compile ``sources`` into one library in ``folder`` unless it is there; None without a
    working compiler."""
    from .cache import locked
    lib = library_path(sources, folder, suffix, salt)
    if _intact(lib):
        return lib
    if os.name != "posix":
        return None
    compiled = [str(f) for f in _files(sources) if f.suffix != ".h"]
    lib.parent.mkdir(parents=True, exist_ok=True)
    with locked(lib.parent / ".build.lock"):
        if _intact(lib):        # another process compiled it meanwhile
            return lib
        fd, tmp = tempfile.mkstemp(prefix=lib.stem + ".", suffix=".tmp", dir=lib.parent)
        os.close(fd)
        try:
            subprocess.run([os.environ.get("CC", "cc"), "-O2", "-shared", "-fPIC", *flags, *compiled, "-o", tmp],
                           check=True, capture_output=True, timeout=120)
            sidecar = lib.with_name(lib.name + ".sha256")
            part = sidecar.with_name(sidecar.name + ".tmp")
            part.write_text(_sha256(Path(tmp)) + "\n")
            os.replace(part, sidecar)
            os.replace(tmp, lib)    # a whole file, after the hash it must have
        except (OSError, subprocess.SubprocessError):
            return None
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return lib


def _sha256(path: Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


_INTACT: dict = {}   # (path, mtime_ns, size) of a library found whole, per process


def _intact(lib: Path) -> bool:
    """The library exists and has the sha256 it was written with."""
    try:
        st = lib.stat()
        key = (str(lib), st.st_mtime_ns, st.st_size)
        if key in _INTACT:
            return True
        ok = lib.with_name(lib.name + ".sha256").read_text().strip() == _sha256(lib)
    except OSError:
        return False
    if ok:
        _INTACT[key] = True
    return ok


def engine_build_folder() -> Path:
    """build/engine of a source checkout, else the per-user cache's engine folder."""
    from . import paths
    root = Path(__file__).resolve().parents[2]
    return root / "build" / "engine" if paths.is_source_checkout(root) else paths.cache_root() / "engine"
