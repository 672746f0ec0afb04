"""Transactional output folders: a private staging folder, a lock naming its holder, one publish.

A run writes everything into ``.<name>.staging-<pid>-<random>/`` beside its output folder (same
file system) and, at its end, swaps it with the output folder in one
``renameat2(RENAME_EXCHANGE)`` (Linux; elsewhere two renames), then removes the old one. So an
existing result is never deleted or mixed with a new one before the new one is published, and
bad input (exit status 2, found before the staging folder exists) changes nothing on disk.

What is ours (issue 28): a published result lists every file it wrote in its ``manifest.json``
(``"files"``). A run replaces only such a folder: a folder that holds anything else (a user's
notes, another run's output, the run's own inputs) is refused before anything is written, with
the names. Where the old folder cannot be swapped (a mount point, a folder that gained other
files meanwhile, a rename the file system refuses), the new result is committed file by file
(hard links or copies, each verified by its sha256, renamed into place, ``metrics.json`` last),
and only the files of the previous result are removed. A symbolic link as the output folder is
followed: its target is the folder, the link stays.

Crash-only: a failed or interrupted run never replaces a complete result; its partial result is
published beside it as ``<name>.incomplete/`` (marked incomplete), and the complete one stays as
it was. Staging folders of processes that died (a native crash, ``kill -9``) are not deleted:
they become ``<name>.crashed-<pid>`` (rows kept, see results.recover), visibly apart from the
result. A result that cannot be published stays in ``<name>.unpublished-<pid>``.

The lock is ``.<name>.lock`` beside the folder (inside it when the parent is not writable), held
with ``flock`` (released by the kernel when the holder dies, even by ``kill -9``) and holding the
holder's pid, host, start time and command: a second run into the same folder is refused with
those.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import errno
import hashlib
import os
import re
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterable, Optional

from .errors import ConfigurationError, SimulationError
from .ownership import (LEFTOVER, RECORD, can_write, foreign_entries,  # noqa: F401
                        check_writable, commit_files, complete_result, is_result, list_files, owned)
from .paths import check_path_text

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None

_RENAME_EXCHANGE = 2   # linux/fs.h


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2); False if not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD = -100
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


# ----------------------------------------------------------------------------- the staging folder
class Staging:
    """``with Staging(out_dir) as st:`` write into ``st.path``; ``st.publish(complete)`` at the end.

    Leaving the block without publishing (bad input, an exception) removes the staging folder and
    leaves the output folder as it was. The lock is held for the whole block. ``inputs``: the
    run's input files (refused inside the output folder).
    """

    def __init__(self, out_dir: Path, inputs: Iterable = ()):
        check_path_text(out_dir, "output folder")
        self.shown = Path(out_dir)
        self.out_dir = Path(os.path.realpath(os.path.abspath(out_dir)))   # a symlink's target
        self.name = self.out_dir.name
        self.parent = self.out_dir.parent
        self.inputs = [p for p in inputs if p is not None]
        self.inside = False      # staging and lock inside the output folder (a mount point, ...)
        self.lock_path = self.parent / f".{self.name}.lock"
        self.path: Path | None = None
        self._lock_fd: int | None = None
        self.published = False
        self.published_to: Optional[Path] = None
        self.recovered: list[Path] = []

    @property
    def crash_home(self) -> Path:
        """Where the next run into this folder keeps the rows if this process dies now."""
        return (self.out_dir if self.inside else self.parent) / f"{self.name}.crashed-{os.getpid()}"

    # ------------------------------------------------------------------ lock
    def _acquire(self) -> None:
        check_writable(self.shown, self.inputs)
        out = self.out_dir
        if out.is_dir() and (os.path.ismount(out) or not can_write(self.parent)
                             or os.stat(out).st_dev != os.stat(self.parent).st_dev):
            self.inside = True
            self.lock_path = out / ".qcosim-lock"
        try:
            self.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise ConfigurationError(f"output folder {self.shown}: cannot create its lock: {e.strerror}") from None
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip() or "unknown"
                finally:
                    os.close(fd)
                raise ConfigurationError(f"output folder {self.shown} is in use by another run "
                                         f"({holder}); wait for it or choose another --out") from None
        os.ftruncate(fd, 0)
        cmd = " ".join(sys.argv)[:300]
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since "
                      f"{time.strftime('%Y-%m-%d %H:%M:%S')}: {cmd}\n".encode(), 0)
        self._lock_fd = fd

    def _release(self) -> None:
        if self._lock_fd is not None:
            try:
                os.ftruncate(self._lock_fd, 0)
            except OSError:
                pass
            os.close(self._lock_fd)   # the flock goes with it; the empty file stays (no race)
            self._lock_fd = None

    # ------------------------------------------------------------------ staging
    def _staging_prefix(self) -> str:
        return ".qcosim-staging-" if self.inside else f".{self.name}.staging-"

    def _recover_orphans(self) -> None:
        """Staging folders of dead processes -> <name>.crashed-<pid> (their rows are kept)."""
        from .results import recover
        where = self.out_dir if self.inside else self.parent
        prefix = self._staging_prefix()
        pat = re.compile(re.escape(prefix) + r"(\d+)-")
        for p in where.glob(prefix + "*"):
            m = pat.match(p.name)
            if not m or not p.is_dir() or _pid_alive(int(m.group(1))):
                continue
            if not any(p.iterdir()):
                shutil.rmtree(p, ignore_errors=True)
                continue
            try:
                recover(p, m.group(1))
            except (OSError, ValueError):   # the rows stay as they are; the folder is kept anyway
                pass
            dest = where / f"{self.name}.crashed-{m.group(1)}"
            try:
                p.rename(dest)
                self.recovered.append(dest)
            except OSError:
                pass

    def __enter__(self) -> "Staging":
        self._acquire()
        try:
            self._recover_orphans()
            self.path = Path(tempfile.mkdtemp(prefix=f"{self._staging_prefix()}{os.getpid()}-",
                                              dir=self.out_dir if self.inside else self.parent))
        except OSError as e:
            self._release()
            raise ConfigurationError(f"output folder {self.shown}: cannot create a staging folder: "
                                     f"{e.strerror}") from None
        except BaseException:
            self._release()
            raise
        return self

    def publish(self, complete: bool = True) -> Path:
        """Put the staging folder in place of the output folder (see the module docstring);
        returns where it went: the output folder, or ``<name>.incomplete`` for a partial result
        beside a complete one. A result that cannot be put in place is kept in
        ``<name>.unpublished-<pid>`` (SimulationError saying so)."""
        st = self.path
        target = self.out_dir
        try:
            try:
                list_files(st)
            except OSError:   # a full disk: published without the list (the result's names still say it is ours)
                pass
            if not complete and complete_result(self.out_dir):
                target = self.parent / f"{self.name}.incomplete"
                if target.exists() and (not target.is_dir() or foreign_entries(target)):
                    target = self.parent / f"{self.name}.incomplete-{os.getpid()}"
            self._put(st, target)
        except OSError as e:
            kept = self._keep_unpublished()
            err = SimulationError(f"the results could not be put into {target}: {e.strerror or e}; "
                                  f"they are kept in {kept}")
            err.kept_in = kept
            raise err from None
        self.published = True
        self.published_to = target
        self.path = target
        return target

    def _put(self, st: Path, target: Path) -> None:
        if not os.path.lexists(target):
            try:
                os.rename(st, target)
            except OSError as e:
                if e.errno not in (errno.EXDEV, errno.EBUSY):
                    raise
                target.mkdir()
                commit_files(st, target)
            return
        if not target.is_dir():
            raise OSError(errno.EEXIST, "it exists and is not a folder (it appeared during the run)",
                          str(target))
        if self.inside or [n for n in os.listdir(target) if n not in owned(target)]:
            commit_files(st, target)    # other files there now: replace only ours
            return
        try:
            swapped = _exchange(st, target)
        except OSError as e:
            if e.errno not in (errno.EBUSY, errno.EXDEV, errno.EPERM, errno.EACCES):
                raise
            commit_files(st, target)    # e.g. a bind mount the rename cannot cross
            return
        if swapped:
            shutil.rmtree(st, ignore_errors=True)   # now the old result
            return
        old = self.parent / f".{self.name}.old-{os.getpid()}"
        shutil.rmtree(old, ignore_errors=True)
        try:
            os.rename(target, old)
        except OSError:
            commit_files(st, target)
            return
        os.rename(st, target)
        shutil.rmtree(old, ignore_errors=True)

    def _keep_unpublished(self) -> Path:
        st = self.path
        dest = self.parent / f"{self.name}.unpublished-{os.getpid()}"
        try:
            if st is not None and st.is_dir():
                os.rename(st, dest)
                self.path = None
                return dest
        except OSError:
            pass
        return st

    def __exit__(self, *exc) -> None:
        try:
            if not self.published and self.path is not None:
                shutil.rmtree(self.path, ignore_errors=True)
        finally:
            self._release()


def default_out(scenario: Path | None, out_root: Path, scenarios_root: Path) -> Path:
    """The default output folder of a scenario, never shared by two scenario files: its path
    under ``scenarios_root`` without the suffix (``scenarios/a/x.toml`` -> ``out/a/x``), else its
    stem and a hash of its absolute path (``out/x-1a2b3c4d``)."""
    if scenario is None:
        return Path(out_root) / "scenario"
    scenario = Path(scenario).resolve()
    try:
        return Path(out_root) / scenario.relative_to(Path(scenarios_root).resolve()).with_suffix("")
    except ValueError:
        digest = hashlib.sha1(str(scenario).encode()).hexdigest()[:8]
        return Path(out_root) / f"{scenario.stem}-{digest}"
