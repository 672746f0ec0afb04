"""Files named in a scenario, sweep or tuning spec: relative paths, or shipped files by name.

A path written in a file is relative to that file's folder. A bare file name (no folder part)
that is not beside the file names a file of that kind the distribution ships (registered in
``SHIPPED`` by the project's wiring, which the engine does not know): so a copy of a shipped
scenario, written anywhere, still finds the scenario it extends and the system it runs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional

# Shipped files by name: kind ("scenario", "system", "sweep", "tuning") -> name -> path. A
# distribution registers its own (system/project.py); the engine knows none.
SHIPPED: dict[str, Callable[[], dict[str, Path]]] = {}


def shipped(kind: str) -> dict[str, Path]:
    """The files of ``kind`` a distribution ships, by file name (``default.toml``)."""
    finder = SHIPPED.get(kind)
    return finder() if finder is not None else {}


def locate(ref: str, base: Path, kind: str) -> Path:
    """A path written in a file: relative to that file's folder ``base``; a bare file name (no
    folder part) that is not beside it names a shipped file of ``kind`` (``extends =
    "base.toml"``, ``ssd = "system.ssd"``), so a copy of a shipped file runs wherever it
    is written. The path returned may not exist (the caller says so, with ``shipped_hint``)."""
    p = (Path(base) / ref).resolve()
    if p.exists() or Path(ref).name != ref:
        return p
    files = shipped(kind)
    name = ref if ref in files else f"{ref}.toml" if f"{ref}.toml" in files else None
    return files[name] if name is not None else p


def shipped_hint(kind: str) -> str:
    """'; shipped ...: a, b (named by the file name alone)' or ''."""
    names = sorted(shipped(kind))
    if not names:
        return ""
    shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
    return f"; a shipped {kind} file is named by its file name alone: {shown}"


def library_model(source: str, ssd_dir: Path, names: list[str]) -> Optional[str]:
    """The library model an SSD source or 'fmu' value names (as _resolve_fmu finds it), else None."""
    p = Path(source)
    if p.suffix == ".fmu":
        return p.stem if p.stem in names and not (p if p.is_absolute() else ssd_dir / p).is_file() else None
    return source if source in names else None


