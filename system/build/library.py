"""The built FMUs: where they go, when one is stale, building what is missing.

``build/fmus/`` of a source checkout, the per-user cache when installed (system/engine/paths.py).
An FMU is stale when its digest (python_fmu.digest, native_fmu.content_hash: every file it is
made from, the build's own modules, the toolchain and which platforms it can build for, so an
FMU gains its win64 binary once mingw-w64 is installed) differs from the one recorded beside it
in ``manifest.json``; it is damaged when the file's sha256 differs from the one recorded when it
was built (a truncated, half-copied or replaced FMU): both are built again, never trusted.
An entry written before the sha256 was recorded is taken once its archive reads whole (every
member's CRC). ``ensure_built`` builds what is missing, stale or damaged in a fresh Python
process (``python -m quadrotor_cosim.system.build``), so a long-lived process that imported a
changed module builds from the files on disk; the builder holds ``.build.lock`` in the folder
while it decides and builds (concurrent builders: the second finds the FMUs current), and each
FMU appears by one rename. A stop request (SIGINT, SIGTERM, SIGHUP) ends a build within about a
second: the builder process is stopped, nothing half-built is left.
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
from . import toolchain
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
    """The FMU's digest, once per process for the same files on disk and the same toolchain (a
    run resolves every FMU; a compiler that appears on PATH changes it)."""
    key = (src, stats(src.files() + list(BUILD_MODULES)), toolchain.signature())
    if key not in _DIGESTS:
        if len(_DIGESTS) > 256:
            _DIGESTS.clear()
        _DIGESTS[key] = ("native-" + native_fmu.content_hash(src)) if src.native else python_fmu.digest(src)
    return _DIGESTS[key]


def read_manifest(folder: Path = BUILD_DIR) -> dict:
    path = Path(folder) / MANIFEST
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_manifest(data: dict, folder: Path = BUILD_DIR) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f"{MANIFEST}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True))
    os.replace(tmp, folder / MANIFEST)


def _entry(manifest: dict, name: str) -> tuple:
    """(digest, sha256 of the file) recorded for an FMU; sha256 None for an entry written before
    it was recorded."""
    e = manifest.get(name)
    if isinstance(e, str):
        return e, None
    if isinstance(e, dict):
        return e.get("digest"), e.get("sha256")
    return None, None


def state(src: FmuSource, manifest: dict | None = None, folder: Path | None = None) -> str:
    """``current``, ``stale`` (built from other sources or with another toolchain), ``damaged``
    (the file is not the one built), ``unverified`` (recorded before file hashes were) or
    ``not built``."""
    from quadrotor_cosim.system.engine.cache import file_sha256
    folder = BUILD_DIR if folder is None else Path(folder)
    manifest = read_manifest(folder) if manifest is None else manifest
    fmu = folder / f"{src.name}.fmu"
    recorded, sha = _entry(manifest, src.name)
    if not fmu.is_file() or recorded is None:
        return "not built"
    if recorded != digest(src):
        return "stale"
    if sha is None:
        return "unverified"
    return "current" if file_sha256(fmu) == sha else "damaged"


def is_current(src: FmuSource, manifest: dict | None = None, folder: Path | None = None) -> bool:
    return state(src, manifest, folder) == "current"


def _whole(fmu: Path) -> bool:
    """Every member of the archive reads with its CRC, and it has a modelDescription."""
    import zipfile
    try:
        with zipfile.ZipFile(fmu) as zf:
            return "modelDescription.xml" in zf.namelist() and zf.testzip() is None
    except (OSError, zipfile.BadZipFile, ValueError, EOFError, RuntimeError, NotImplementedError):
        return False
    except Exception:   # noqa: BLE001 - zlib.error: a corrupt deflate stream
        return False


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
                 in_process: bool = False, folder: Path | None = None) -> dict[str, Path]:
    """Build what is missing, stale or damaged; return model name -> FMU path (see the module
    docstring). ``folder``: another build folder (in process only)."""
    folder = BUILD_DIR if folder is None else Path(folder)
    sources = discover()
    manifest = read_manifest(folder)
    selected = sources if names is None else {n: sources[n] for n in names if n in sources}
    stale = [n for n, src in selected.items() if force or not is_current(src, manifest, folder)]
    if stale and not in_process:
        if folder != BUILD_DIR:
            raise ValueError("ensure_built: another build folder builds in process only")
        cmd = [sys.executable, "-m", "quadrotor_cosim.system.build", *(["--force"] if force else []), *stale]
        code, output = _builder(cmd)
        if code != 0:
            raise SystemExit(f"building {', '.join(stale)} failed:\n{output}")
        if not quiet:
            print(output, end="")
        return {n: folder / f"{n}.fmu" for n in selected}
    out = {}
    if stale:
        from quadrotor_cosim.system.engine.cache import locked
        with locked(folder / ".build.lock"):
            manifest = read_manifest(folder)   # another builder may have built them meanwhile
            for name in stale:
                _build_locked(selected[name], folder, force, quiet)
    for name in selected:
        out[name] = folder / f"{name}.fmu"
    return out


def _build_locked(src: FmuSource, folder: Path, force: bool, quiet: bool) -> None:
    """One FMU under the build folder's lock: adopted when recorded before hashes were and whole,
    left alone when another builder made it current, else built; its entry records the digest
    and the file's sha256."""
    from quadrotor_cosim.system.engine.cache import check_stop, file_sha256
    check_stop()
    manifest = read_manifest(folder)
    now = state(src, manifest, folder)
    fmu = folder / f"{src.name}.fmu"
    if not force and now == "current":
        return
    if not force and now == "unverified" and _whole(fmu):
        manifest[src.name] = {"digest": digest(src), "sha256": file_sha256(fmu)}
        _write_manifest(manifest, folder)
        return
    if not quiet:
        why = "" if now == "not built" else f" ({now})"
        print(f"building {src.name} from {src.declared}{why}", flush=True)
    build_one(src, folder)
    manifest = read_manifest(folder)
    manifest[src.name] = {"digest": digest(src), "sha256": file_sha256(fmu)}
    _write_manifest(manifest, folder)


def _builder(cmd: list[str]) -> tuple[int, str]:
    """Run the builder process; a stop request (signals.py) stops it within about a second
    (KeyboardInterrupt). Returns (exit status, its output)."""
    import tempfile

    from quadrotor_cosim.system.engine import signals
    with tempfile.TemporaryFile("w+") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            while True:
                try:
                    code = proc.wait(timeout=0.1)
                    break
                except subprocess.TimeoutExpired:
                    if signals.stop_requested():
                        raise KeyboardInterrupt("the build was stopped on request") from None
        finally:
            if proc.poll() is None:   # stopped, or this process is going: the builder goes first
                proc.terminate()
                try:
                    proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        log.seek(0)
        return code, log.read()


def build_fixture(folder: Path, dest_dir: Path) -> dict[str, Path]:
    """Build the FMUs a component folder outside components/ declares (test fixtures, a user's
    own component) into ``dest_dir``; model name -> path."""
    return {src.name: build_one(src, dest_dir) for src in read_folder(Path(folder))}
