"""The one signal policy of every entry point (run, report, sweep, tune).

SIGINT, SIGTERM and SIGHUP only set a flag: an exception raised inside a handler could surface
inside an FMU's Python code (pythonfmu FMUs run in this interpreter) and corrupt its C layer. The
master checks the flag at every step boundary, stops, frees every FMU and keeps the rows computed
so far; long waits and loops check it too (an isolated FMU's call: its worker killed about a
second after the request, isolation.py; pacing; archive extraction and hashing; builds; a Dask
ensemble: its tasks cancelled, its workers stopped). An in-process FMU that does not return
cannot run Python again: the C guard (cloop.guard) names it and ends the process with 130 a
second after the request. An entry point that received one of them ends with exit status 130,
even if its work then completed (cli.guarded). Where no FMU code runs in this process (the Dask
client of a sweep) the handler may raise KeyboardInterrupt at once (``raise_now``).

Before the policy is installed (the imports of an entry script) the three signals end the process
with 130 and one line instead of Python's KeyboardInterrupt traceback (system/__init__.py).
"""
from __future__ import annotations

import signal
from contextlib import contextmanager

STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
EXIT_INTERRUPTED = 130

_STATE = {"signal": None, "raise_now": False, "installed": 0}


def on_signal(signum, frame) -> None:
    """Record the request (see the module docstring)."""
    _STATE["signal"] = signum
    if _STATE["raise_now"]:
        raise KeyboardInterrupt(f"signal {signum}")


def stop_requested() -> bool:
    """True once SIGINT/SIGTERM/SIGHUP arrived (the master's ``should_stop``)."""
    return _STATE["signal"] is not None


def received():
    """The signal number received, or None."""
    return _STATE["signal"]


def reset() -> None:
    _STATE["signal"] = None


@contextmanager
def stop_on_signals(raise_now: bool = False):
    """Install the policy for the duration of the block, then restore the previous handlers."""
    old = {}
    for s in STOP_SIGNALS:
        try:
            old[s] = signal.signal(s, on_signal)
        except ValueError:   # not the main thread: the caller's policy applies
            pass
    previous = _STATE["raise_now"]
    _STATE["raise_now"] = raise_now
    _STATE["installed"] += 1 if old else 0
    try:
        yield
    finally:
        _STATE["raise_now"] = previous
        _STATE["installed"] -= 1 if old else 0
        for s, h in old.items():
            signal.signal(s, h)


def installed() -> bool:
    """The policy is installed by this process's entry point (cli.guarded)."""
    return _STATE["installed"] > 0


def set_raise_now(value: bool) -> None:
    """Switch between flag-only and raise-at-once inside an installed policy."""
    _STATE["raise_now"] = bool(value)
