"""The built FMUs: where they go, when one is stale, building what is missing.

``build/fmus/`` of a source checkout, the per-user cache when installed (system/engine/paths.py).
An FMU is stale when its digest (python_fmu.digest, native_fmu.content_hash: every file it is
made from, the build's own modules, the toolchain) differs from the one recorded beside it in
``manifest.json``. ``ensure_built`` builds what is missing or stale in a fresh Python process
(``python -m quadrotor_cosim.system.build``), so a long-lived process that imported a changed
module builds from the files on disk.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.engine import paths

from . import native_fmu, python_fmu
from .declarations import (BUILD_MODULES, COMPONENTS, DeclarationError, FmuSource, discover, read_folder,
                           stats)
from .toolchain import BuildError

MANIFEST = "manifest.json"


def build_dir() -> Path:
    """build/fmus/ of a source checkout; the per-user cache when installed."""
    root = COMPONENTS.parent
    if paths.is_source_checkout(root):
        return root / "build" / "fmus"
    paths.configure(DISTRIBUTION)
    return paths.cache_root() / "fmus"


BUILD_DIR = build_dir()
_DIGESTS: dict = {}      # (model, its inputs' (path, mtime, size)) -> digest, per process


def digest(src: FmuSource) -> str:
    """The FMU's digest, once per process for the same files on disk (a run resolves every FMU)."""
    key = (src, stats(src.files() + list(BUILD_MODULES)), os.environ.get("CC"), os.environ.get("MINGW_CC"))
    if key not in _DIGESTS:
        if len(_DIGESTS) > 256:
            _DIGESTS.clear()
        _DIGESTS[key] = ("native-" + native_fmu.content_hash(src)) if src.native else python_fmu.digest(src)
    return _DIGESTS[key]


def read_manifest(folder: Path = BUILD_DIR) -> dict:
    path = Path(folder) / MANIFEST
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def _write_manifest(data: dict, folder: Path = BUILD_DIR) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f"{MANIFEST}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    os.replace(tmp, folder / MANIFEST)


def state(src: FmuSource, manifest: dict | None = None) -> str:
    """``current``, ``stale`` (built from other sources) or ``not built``."""
    manifest = read_manifest() if manifest is None else manifest
    if not (BUILD_DIR / f"{src.name}.fmu").is_file() or src.name not in manifest:
        return "not built"
    return "current" if manifest[src.name] == digest(src) else "stale"


def is_current(src: FmuSource, manifest: dict | None = None) -> bool:
    return state(src, manifest) == "current"


def build_one(src: FmuSource, dest_dir: Path | None = None) -> Path:
    """Build one FMU into dest_dir (default build/fmus); the file appears only when complete."""
    dest = Path(dest_dir if dest_dir is not None else BUILD_DIR) / f"{src.name}.fmu"
    try:
        if src.native:
            return native_fmu.build_native(src, dest)
        return python_fmu.build_python(src, dest)
    except (BuildError, DeclarationError) as e:
        raise SystemExit(f"{src.name}: {e}") from None


def ensure_built(names: list[str] | None = None, force: bool = False, quiet: bool = True,
                 in_process: bool = False) -> dict[str, Path]:
    """Build what is missing or stale; return model name -> FMU path (see the module docstring)."""
    sources = discover()
    manifest = read_manifest()
    selected = sources if names is None else {n: sources[n] for n in names if n in sources}
    stale = [n for n, src in selected.items() if force or not is_current(src, manifest)]
    if stale and not in_process:
        cmd = [sys.executable, "-m", "quadrotor_cosim.system.build", *(["--force"] if force else []), *stale]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise SystemExit(f"building {', '.join(stale)} failed:\n{res.stdout}{res.stderr}")
        if not quiet:
            print(res.stdout, end="")
        return {n: BUILD_DIR / f"{n}.fmu" for n in selected}
    out = {}
    for name, src in selected.items():
        if name in stale:
            if not quiet:
                print(f"building {name} from {src.declared}", flush=True)
            build_one(src)
            manifest = read_manifest()   # another builder may have written it meanwhile
            manifest[name] = digest(src)
            _write_manifest(manifest)
        out[name] = BUILD_DIR / f"{name}.fmu"
    return out


def build_fixture(folder: Path, dest_dir: Path) -> dict[str, Path]:
    """Build the FMUs a component folder outside components/ declares (test fixtures, a user's
    own component) into ``dest_dir``; model name -> path."""
    return {src.name: build_one(src, dest_dir) for src in read_folder(Path(folder))}
