"""The stepping loop in C (cstep/cloop.c over the core cstep/cstep.c), where it can run;
algorithms.python_loop otherwise.

The C loop makes the calls the Python loop makes, in the same order, on the same values, and
reports the same failures (this module raises them from the values the C loop stops at); rows are
bit-identical (tests/test_cloop.py runs both on the same systems). It runs when every component's
FMI functions are the FMU's own C functions (FMI 2.0 or 3.0 in this process: not instrumented, not
in a worker process), the time base is exact in 53-bit integers, and a C compiler built the module
(cbuild.py; once per source and interpreter). ``Master.run(..., loop="python")`` asks for the
Python loop. The standalone C master (cstep/fmi2_master.c, cplan.py) steps with the same core.

Rows go to the sink one by one as lists, or, when the sink has a ``block`` method, in blocks:
``sink.block(data)`` with ``data`` the bytes of ``rows x columns`` doubles in row order (the rows
of a block exist nowhere as Python objects). The rows computed before a failure or a stop reach the
sink before the error is raised.
"""
from __future__ import annotations

import sysconfig
from pathlib import Path
from typing import Callable, Optional

from .errors import SimulationError

CSTEP = Path(__file__).resolve().with_name("cstep")
SOURCES = (CSTEP / "cloop.c", CSTEP / "cstep.c", CSTEP / "cstep.h")   # the binding first: its name
BLOCK_ROWS = 256          # rows per block handed to a block sink
_CODES = ("done", "call failed", "row check", "stop", "terminate")
_CALLS = ("fmi2SetReal", "fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2GetReal")   # by kind (cstep.h)
_LOADED: dict = {}
RUNS = {"c": 0, "python": 0}   # loops run in this process, by kind (tests, benchmark notes)


def module():
    """The compiled loop, or None (no compiler, no Python headers)."""
    if "module" not in _LOADED:
        _LOADED["module"] = _load()
    return _LOADED["module"]


def _load():
    import importlib.machinery
    import importlib.util
    from .cbuild import build_library, engine_build_folder
    include = sysconfig.get_paths().get("include")
    if not include or not (Path(include) / "Python.h").is_file():
        return None
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    lib = build_library(SOURCES, engine_build_folder(), flags=["-ffp-contract=off", "-I", include],
                        suffix=suffix, salt=suffix)
    if lib is None:
        return None
    try:
        loader = importlib.machinery.ExtensionFileLoader("qcosim_cloop", str(lib))
        spec = importlib.util.spec_from_file_location("qcosim_cloop", str(lib), loader=loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
    except (ImportError, OSError):
        return None
    _LOADED["path"] = lib
    return mod


# ----------------------------------------------------------------------------- the guard
GRACE_S = 1.0    # a stop request that finds an FMU call still under way this long after: exit 130


def guard(journal_fd: int = -1, note: str = "", grace: float = GRACE_S) -> bool:
    """Arm the C guard of this process (cstep/cloop.c): a native crash writes the rows the C loop
    holds to ``journal_fd`` (the run's journal, results.py) and one line naming the FMU call under
    way and ``note`` (where the rows are), then ends the process by its signal; a stop request
    that finds an FMU call still under way ``grace`` seconds later (an in-process FMU that does
    not return) writes those rows and one line naming the FMU with the hint to isolate it, then
    exit status 130. Again while armed: a new journal and note. False where it cannot be armed
    (no compiled loop, not POSIX)."""
    import threading
    mod = module()
    if mod is None or threading.current_thread() is not threading.main_thread():
        return False
    return bool(mod.guard_arm(int(journal_fd), str(note), float(grace)))


def unguard() -> None:
    """Disarm the guard: the signal handlers it replaced are back."""
    mod = _LOADED.get("module")
    if mod is not None:
        mod.guard_disarm()


def calling(what: Optional[str]) -> None:
    """Mark the FMU call this process is about to make from Python (``"gain: fmi2Instantiate"``),
    or none (None): what the guard names when the call does not return or crashes."""
    mod = _LOADED.get("module")
    if mod is not None:
        mod.guard_calling(what)


class marked:
    """``with marked("gain: fmi2Instantiate"):`` the call marked (calling) for the block; None
    marks nothing (an isolated FMU: its own watchdog)."""
    __slots__ = ("what",)

    def __init__(self, what: Optional[str]):
        self.what = what

    def __enter__(self):
        if self.what is not None:
            calling(self.what)
        return self

    def __exit__(self, *exc):
        if self.what is not None:
            calling(None)


def loaded_path() -> Optional[Path]:
    """The compiled module's file once loaded (for the benchmark's and tests' notes)."""
    return _LOADED.get("path")


def _inputs(tr) -> list:
    """[(vr, source slot, factor, offset)...] of an InputTransfer (or None); the C loop applies a
    transform that is not (1, 0), as python_loop applies tr.transforms."""
    if tr is None:
        return []
    fo = {j: (float(f), float(o)) for j, f, o in tr.transforms}
    return [(vr, src, *fo.get(j, (1.0, 0.0))) for j, (vr, src) in enumerate(zip(tr.vrs, tr.src))]


def _outputs(tr) -> tuple:
    """([vr...], first table slot) of an OutputTransfer (or None)."""
    return ([], 0) if tr is None else (list(tr.vrs), tr.lo)


def plan(comps, recorder, time_form, n_steps: int):
    """The C loop's arguments for ``comps`` (algorithms.BoundComponent), or None when the C loop
    cannot run them (see the module docstring)."""
    if any(c.native is None for c in comps):
        return None
    t_num0, t_inc, t_den = time_form
    lim = 2 ** 53
    if not (0 < t_den < lim and t_inc >= 0 and abs(t_num0) + n_steps * t_inc < lim):
        return None
    components = [(*c.native, _inputs(c.feedthrough.inputs), _outputs(c.feedthrough.outputs),
                   _inputs(c.held_inputs), _outputs(c.step.outputs)) for c in comps]
    fo = {j: (float(f), float(o)) for j, f, o in recorder.transforms}   # j: the row's column
    return dict(components=components,
                record=[(slot, *fo.get(j + 1, (1.0, 0.0))) for j, slot in enumerate(recorder.slots)],
                bounds=[(slot, float(lo), float(hi), float(fac), float(off))
                        for _label, slot, lo, hi, fac, off in recorder.bounds])


def run(mod, spec: dict, comps, table: list, n_steps: int, h: float, time_form, recorder,
        sink: Callable, fail: Callable, progress: Optional[Callable], should_stop: Optional[Callable],
        log: Optional[list]) -> int:
    """Run the C loop; returns the steps done or raises what the Python loop raises."""
    t_num0, t_inc, t_den = time_form
    block = getattr(sink, "block", None)
    code, k, kind, index, status = mod.run(
        table, spec["components"], spec["record"], spec["bounds"], n_steps, float(h), t_num0, t_inc, t_den, sink,
        block if callable(block) else None, BLOCK_ROWS, progress, should_stop, [c.name for c in comps])
    if code == 0:
        return k
    t = (t_num0 + k * t_inc) / t_den
    if code == 1 or code == 4:   # a call of component ``index`` failed; kind: which (cstep.h)
        name, what = comps[index].name, _CALLS[kind]
        if kind == 4:            # the outputs after the step: their time
            t = t + h
        if code == 4 and log is not None:   # as compat.fmi3_functions logs it
            log.append((name, 3, f"fmi3DoStep at t = {t!r} s asked to terminate the simulation"))
        fail(name, what, t, status)
    elif code == 2:
        row = [t, *recorder.gather()(table)]
        for j, fac, off in recorder.transforms:
            row[j] = row[j] * fac + off
        recorder.check(row, table, t)
    elif code == 3:
        raise KeyboardInterrupt(f"stopped at t = {t!r} s on request")
    raise SimulationError(f"the C stepping loop stopped at t = {t!r} s with code {code} "
                          f"({_CODES[code] if 0 <= code < len(_CODES) else '?'}) that the engine did "
                          "not expect", None, t)
