"""FMU archives: safe extraction, one extraction per process and FMU version, cleanup.

pythonfmu binaries start a thread that keeps their library loaded, so every new extraction
folder would map one more copy of it into the process: the folder is reused (memory stays flat
over hundreds of runs), and so are the loaded ``FMU2Slave`` objects whose instance was freed
(the pool below). Every folder is removed when the process exits; folders of processes that
died without exiting (killed workers skip atexit) are removed by the next process.
"""
from __future__ import annotations

import atexit
import os
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

from .errors import ConfigurationError, SimulationError

ROOT_PREFIX = "qcosim_fmus_"   # <prefix><pid>_<random>: a dead pid's folder is an orphan

_EXTRACTED: dict[tuple, Path] = {}
_CACHE_ROOT: list[Path] = []
# loaded FMU2Slave objects whose instance was freed, per extraction folder: reusing them reuses
# the loaded library and its ctypes prototypes instead of loading them again per run
_SLAVE_POOL: dict[str, list] = {}


# caps on what an FMU archive may hold (our rule: 100x the project's largest FMU; a zip bomb is refused
# from its directory before a byte is extracted; zipfile never inflates past a member's declared size)
MAX_ENTRIES = 10_000
MAX_ENTRY_BYTES = 1 << 30      # 1 GiB uncompressed per member
MAX_TOTAL_BYTES = 2 << 30      # 2 GiB uncompressed in all


def check_members(fmu: Path, zf: zipfile.ZipFile, dest: Path | None = None) -> None:
    """Refuse absolute paths, paths escaping ``dest`` (zip slip) and archives over the caps."""
    infos = zf.infolist()
    if len(infos) > MAX_ENTRIES:
        raise ConfigurationError(f"{fmu}: {len(infos)} archive members, more than {MAX_ENTRIES}; refused")
    total = 0
    base = str((dest or Path(tempfile.gettempdir()) / "x").resolve())
    inside = base.rstrip(os.sep) + os.sep
    for info in infos:
        name = info.filename
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
            raise ConfigurationError(f"{fmu}: archive member {name!r} has an absolute path; refused")
        # lexical: zipfile writes no symbolic links, so no member can lead outside through one
        # (Path.resolve per member was a noticeable part of a cold run's resolve)
        target = os.path.normpath(os.path.join(base, name.replace("\\", "/")))
        if target != base and not target.startswith(inside):
            raise ConfigurationError(f"{fmu}: archive member {name!r} escapes the extraction folder; refused")
        if info.file_size > MAX_ENTRY_BYTES:
            raise ConfigurationError(f"{fmu}: archive member {name!r} is {info.file_size} bytes uncompressed, "
                                     f"more than {MAX_ENTRY_BYTES}; refused")
        total += info.file_size
    if total > MAX_TOTAL_BYTES:
        raise ConfigurationError(f"{fmu}: {total} bytes uncompressed in all, more than {MAX_TOTAL_BYTES}; refused")


_CHECKED: set = set()


def check_archive(fmu: Path, who: str) -> None:
    """Everything about an FMU archive that can be known before a run: members (check_members)
    and every member's CRC (a damaged FMU is bad input, exit status 2). Once per FMU version."""
    fmu = Path(fmu)
    st = fmu.stat()
    key = (str(fmu.resolve()), st.st_mtime_ns, st.st_size)
    if key in _CHECKED:
        return
    try:
        with zipfile.ZipFile(fmu) as zf:
            try:
                check_members(fmu, zf)
            except ConfigurationError as e:
                raise ConfigurationError(f"{who}: {e}") from None
            bad = _test_members(zf)
    except (ConfigurationError, KeyboardInterrupt):
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, NotImplementedError,
            ValueError, RuntimeError) as e:   # zlib.error is not an OSError: see below
        raise ConfigurationError(f"{who}: {fmu} is a damaged archive: {e}") from None
    except Exception as e:   # zlib.error (a corrupt deflate stream)
        raise ConfigurationError(f"{who}: {fmu} is a damaged archive: {type(e).__name__}: {e}") from None
    if bad is not None:
        raise ConfigurationError(f"{who}: {fmu} is a damaged archive: CRC error in member {bad!r}")
    _CHECKED.add(key)


def _test_members(zf: zipfile.ZipFile):
    """The name of the first member whose CRC does not match (zipfile.testzip), read in chunks:
    a stop request (SIGINT, SIGTERM, SIGHUP) is honoured between them, however large the archive."""
    from .cache import CHUNK, check_stop
    for info in zf.infolist():
        try:
            with zf.open(info) as fh:
                while fh.read(CHUNK):
                    check_stop()
        except zipfile.BadZipFile:
            return info.filename
    return None


def safe_extract(fmu: Path, dest: Path) -> None:
    """Extract an FMU after check_members (zip slip, caps), member by member in chunks: a stop
    request (SIGINT, SIGTERM, SIGHUP) is honoured within a second however large the archive
    (KeyboardInterrupt; the caller removes the partial folder)."""
    from .cache import CHUNK, check_stop
    dest = dest.resolve()
    with zipfile.ZipFile(fmu) as zf:
        check_members(fmu, zf, dest)
        for info in zf.infolist():
            check_stop()
            target = Path(os.path.normpath(os.path.join(dest, info.filename.replace("\\", "/"))))
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src, open(target, "wb") as out:
                while True:
                    block = src.read(CHUNK)
                    if not block:
                        break
                    out.write(block)
                    check_stop()


def remove_extracted() -> None:
    """Remove every extraction folder of this process and forget the pooled slaves."""
    _SLAVE_POOL.clear()
    for root in _CACHE_ROOT:
        shutil.rmtree(root, ignore_errors=True)
    _CACHE_ROOT.clear()
    _EXTRACTED.clear()


def remove_orphaned_roots() -> None:
    """Remove extraction roots of processes that no longer exist."""
    for root in Path(tempfile.gettempdir()).glob(ROOT_PREFIX + "*"):
        m = re.match(re.escape(ROOT_PREFIX) + r"(\d+)_", root.name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)
        except ProcessLookupError:
            shutil.rmtree(root, ignore_errors=True)
        except OSError:
            pass


def extracted(fmu: Path) -> Path:
    """The FMU extracted once per process and FMU version (path, mtime, size)."""
    fmu = Path(fmu).resolve()
    st = fmu.stat()
    key = (str(fmu), st.st_mtime_ns, st.st_size)
    hit = _EXTRACTED.get(key)
    if hit is not None and (hit / "modelDescription.xml").is_file():
        return hit
    try:
        if not _CACHE_ROOT:
            remove_orphaned_roots()
            _CACHE_ROOT.append(Path(tempfile.mkdtemp(prefix=f"{ROOT_PREFIX}{os.getpid()}_")))
            atexit.register(remove_extracted)
        dest = _CACHE_ROOT[0] / f"{len(_EXTRACTED):03d}_{fmu.stem}"
        part = dest.with_name(dest.name + ".part")
        shutil.rmtree(part, ignore_errors=True)
        part.mkdir(parents=True)
        try:
            safe_extract(fmu, part)
        except BaseException:
            shutil.rmtree(part, ignore_errors=True)
            raise
        part.rename(dest)
    except OSError as e:   # the temporary folder's fault, not the output folder's
        where = _CACHE_ROOT[0] if _CACHE_ROOT else Path(tempfile.gettempdir())
        raise SimulationError(f"cannot extract {fmu.name} into the temporary folder {where} (TMPDIR): "
                              f"{e.strerror or e}") from None
    _EXTRACTED[key] = dest
    return dest


def pooled_slave(unzip: str):
    """A loaded FMU2Slave of this extraction folder whose instance was freed, or None."""
    pool = _SLAVE_POOL.get(unzip)
    return pool.pop() if pool else None


def return_slave(unzip: str, slave) -> None:
    """Keep a slave whose instance was freed for the next run of the same FMU."""
    _SLAVE_POOL.setdefault(unzip, []).append(slave)
