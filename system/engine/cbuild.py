"""C sources of the engine compiled on first use: one content-addressed shared library each.

The engine's C parts (the CSV layout pass, csvmend/; the stepping loop, cstep/cloop.c with the
core cstep/cstep.c) are built with the system's C compiler (``CC``, default ``cc``) into a folder
the caller names (build/engine in a source checkout, the per-user cache when installed), under a
name derived from the bytes of every source and header and the platform, so an edited file or
another interpreter gets its own library. No compiler: ``None``, and the caller uses its
pure-Python path.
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
    lib = library_path(sources, folder, suffix, salt)
    if lib.is_file():
        return lib
    if os.name != "posix":
        return None
    compiled = [str(f) for f in _files(sources) if f.suffix != ".h"]
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=lib.stem + ".", suffix=".tmp", dir=lib.parent)
    os.close(fd)
    try:
        subprocess.run([os.environ.get("CC", "cc"), "-O2", "-shared", "-fPIC", *flags, *compiled, "-o", tmp],
                       check=True, capture_output=True, timeout=120)
        os.replace(tmp, lib)        # concurrent builders each rename a whole file
    except (OSError, subprocess.SubprocessError):
        return None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def engine_build_folder() -> Path:
    """build/engine of a source checkout, else the per-user cache's engine folder."""
    from . import paths
    root = Path(__file__).resolve().parents[2]
    return root / "build" / "engine" if paths.is_source_checkout(root) else paths.cache_root() / "engine"
