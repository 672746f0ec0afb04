"""C sources of the engine compiled on first use: one content-addressed shared library per source.

The engine's C parts (the CSV layout pass, csvmend/; the stepping loop, cloop/) are built with the
system's C compiler (``CC``, default ``cc``) into a folder the caller names (build/engine in a
source checkout, the per-user cache when installed), under a name derived from the source's bytes
and the platform, so an edited source or another interpreter gets its own file. No compiler:
``None``, and the caller uses its pure-Python path.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence


def library_path(source: Path, folder: Path, suffix: str = ".so", salt: str = "") -> Path:
    machine = os.uname().machine if hasattr(os, "uname") else ""
    key = f"{sys.platform} {machine}" + (f" {salt}" if salt else "")
    h = hashlib.sha256(key.encode() + Path(source).read_bytes())
    return Path(folder) / f"{Path(source).stem}-{h.hexdigest()[:16]}{suffix}"


def build_library(source: Path, folder: Path, flags: Sequence[str] = (), suffix: str = ".so",
                  salt: str = "") -> Optional[Path]:
    """Compile ``source`` into ``folder`` unless it is there; None without a working compiler."""
    lib = library_path(source, folder, suffix, salt)
    if lib.is_file():
        return lib
    if os.name != "posix":
        return None
    lib.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=lib.stem + ".", suffix=".tmp", dir=lib.parent)
    os.close(fd)
    try:
        subprocess.run([os.environ.get("CC", "cc"), "-O2", "-shared", "-fPIC", *flags, str(source), "-o", tmp],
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
