"""What every entry point does around its ``main``: exit codes, no traceback, one signal policy.

Exit codes (docs/reliability.md):

* 0 done;
* 1 the run failed (an FMU error, a divergence, a crashed or hung isolated FMU, a write error
  while running, or an unexpected exception: one line saying where and what);
* 2 bad input (scenario, SSD, FMU archive, command line, output folder); nothing is written;
* 130 interrupted by SIGINT, SIGTERM or SIGHUP (what was computed is kept, marked incomplete).

``--debug`` anywhere on the command line shows the traceback of an unexpected exception.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import io
import os
import sys
import traceback
from pathlib import Path
from typing import Callable, Optional, Sequence

from . import signals
from .errors import ConfigurationError, SimulationError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, signals.EXIT_INTERRUPTED
DEBUG_FLAG = "--debug"
_REPO = Path(__file__).resolve().parents[2]


class _PipeSafe(io.TextIOBase):
    """stdout that ignores a closed pipe (``run.py | head``) or a device it cannot write to (a
    full disk, /dev/full): the results are on disk already, so a summary that cannot be shown does
    not turn the run into a failure (our rule); stderr says so once."""

    def __init__(self, stream):
        self._stream = stream
        self.closed_pipe = False

    def write(self, s):
        if not self.closed_pipe:
            try:
                return self._stream.write(s)
            except OSError as e:
                self._close(e)
        return len(s)

    def flush(self):
        if not self.closed_pipe:
            try:
                self._stream.flush()
            except OSError as e:
                self._close(e)

    def _close(self, error: OSError):
        self.closed_pipe = True
        if not isinstance(error, BrokenPipeError):
            try:
                sys.stderr.write(f"note: the standard output cannot be written ({error.strerror or error}); "
                                 f"the messages meant for it are dropped\n")
                sys.stderr.flush()
            except (OSError, ValueError):
                pass
        try:   # later flushes (at exit) must not raise either
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, io.UnsupportedOperation):
            pass

    def fileno(self):
        return self._stream.fileno()

    def isatty(self):
        return self._stream.isatty()


def standard_streams() -> None:
    """Descriptors 0, 1 and 2 open (on /dev/null where the caller closed them) and sys.stdin,
    sys.stdout, sys.stderr set: a closed descriptor is reused by the next file this process opens
    (a result file or a worker's channel would be written as its stdout), and Python leaves the
    stream None (every print failed)."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            try:
                null = os.open(os.devnull, os.O_RDWR)
                if null != fd:
                    os.dup2(null, fd)
                    os.close(null)
            except OSError:   # pragma: no cover - nothing better to do
                pass
    for name, fd, mode in (("stdin", 0, "r"), ("stdout", 1, "w"), ("stderr", 2, "w")):
        if getattr(sys, name) is None:
            try:
                setattr(sys, name, open(fd, mode, closefd=False))
            except OSError:   # pragma: no cover
                pass


def where(exc: BaseException) -> str:
    """'file:line in function' of the innermost frame, repository-relative."""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return "?"
    fr = tb[-1]
    p = Path(fr.filename)
    try:
        p = p.resolve().relative_to(_REPO)
    except ValueError:
        p = Path(p.name)
    return f"{p}:{fr.lineno} in {fr.name}"


def system_exit_code(e: SystemExit, label: str = "") -> int:
    """The exit status of a SystemExit: argparse's usage errors are 2 and --help 0; a
    SystemExit("message") from below is bad input, its message said on stderr."""
    if e.code is None or isinstance(e.code, int):
        return e.code or 0
    print(f"{label}error: {e.code}", file=sys.stderr)
    return EXIT_BAD_INPUT


def guarded(main: Callable[[Optional[list]], int], argv: Optional[Sequence[str]] = None,
            prog: str = "", raise_now: bool = False) -> int:
    """Run ``main(argv)`` under the signal policy and the exit-code rules above; never raises."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = DEBUG_FLAG in args
    args = [a for a in args if a != DEBUG_FLAG]
    standard_streams()
    if not isinstance(sys.stdout, _PipeSafe):
        sys.stdout = _PipeSafe(sys.stdout)
    signals.reset()
    label = f"{prog}: " if prog else ""
    try:
        with signals.stop_on_signals(raise_now=raise_now):
            armed = _arm_guard()
            try:
                code = main(args)
            finally:
                if armed:
                    from . import cloop
                    cloop.unguard()
    except SystemExit as e:
        code = system_exit_code(e, label)
    except ConfigurationError as e:
        print(f"{label}error: {e}", file=sys.stderr)
        code = EXIT_BAD_INPUT
    except SimulationError as e:
        print(f"{label}error: the run failed: {e}", file=sys.stderr)
        code = EXIT_FAILED
    except KeyboardInterrupt:
        print(f"{label}interrupted", file=sys.stderr)
        code = EXIT_INTERRUPTED
    except MemoryError:
        print(f"{label}error: out of memory", file=sys.stderr)
        code = EXIT_FAILED
    except Exception as e:   # every other exception: one line, where and what
        if debug:
            traceback.print_exc()
        print(f"{label}error: unexpected {type(e).__name__} at {where(e)}: {e}"
              + ("" if debug else f" (run with {DEBUG_FLAG} for the traceback)"), file=sys.stderr)
        code = EXIT_FAILED
    if signals.received() is not None and code in (EXIT_OK, EXIT_FAILED):
        code = EXIT_INTERRUPTED
    signals.reset()   # the request belonged to this call: a later run in the process starts afresh
    return int(code)


def _arm_guard() -> bool:
    """The C guard for an in-process FMU that crashes or does not return (cloop.guard), armed
    where it can be (a compiled loop); the run (execution.py) gives it its journal."""
    try:
        from . import cloop
        return cloop.guard()
    except (ImportError, OSError):   # pragma: no cover - no compiled loop: the Python policy alone
        return False


_EXIT_GUARD: list = []


def install_exit_guard() -> None:
    """Make a C ``exit()`` called from inside an in-process FMU end the process with SIGABRT
    instead of status 0 (our rule: it is never a success).

    Only for entry points that always leave through ``compat.exit_process`` (``os._exit``, which
    skips C atexit handlers): there, the only way a C atexit handler can run is an ``exit()``
    from native code. libc's ``abort`` is registered directly: no Python runs at that point. Python's ``os._exit`` inside a pythonfmu FMU bypasses it: isolate such an
    FMU (``isolation = "process"``).
    """
    if _EXIT_GUARD or os.name != "posix":
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None)
        fn = ctypes.cast(libc.abort, ctypes.c_void_p)
        # glibc exports __cxa_atexit (atexit itself is a static stub); abort ignores the argument
        register = libc.__cxa_atexit
        register.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        if register(fn, None, None) == 0:
            _EXIT_GUARD.append(fn)
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        pass
