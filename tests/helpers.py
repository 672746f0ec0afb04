"""The one FMU driver of the tests: an FMU instance driven through fmpy as a master would.

    with Instance(path, "plant", {"z_0": 2.0, "model": "rigid_body"}) as fmu:
        fmu.set_real(["thrust"], [4.77])
        fmu.step(0.01)
        x = fmu.get_real(STATE_NAMES)

``Instance`` instantiates, runs setupExperiment / enterInitializationMode, sets the parameters
typed by their declaration (an Enumeration takes its item name or its value) and leaves
initialisation; ``init=False`` stops after instantiation so a test can drive those calls itself.
``log=[]`` collects the FMU's log messages as (instance, status, message).
Value references of a list of names are looked up once and reused (the batched calls a master
makes). Each FMU is extracted once per process (``unzipped``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

_UNZIPPED: dict[str, str] = {}
_DESCRIPTIONS: dict[str, object] = {}


def description(path) -> object:
    """fmpy's model description of an FMU, read once per process."""
    key = str(path)
    if key not in _DESCRIPTIONS:
        _DESCRIPTIONS[key] = read_model_description(key)
    return _DESCRIPTIONS[key]


def unzipped(path) -> str:
    """The extraction folder of an FMU, extracted once per process."""
    key = str(path)
    if key not in _UNZIPPED or not Path(_UNZIPPED[key]).is_dir():
        _UNZIPPED[key] = extract(key)
    return _UNZIPPED[key]


_LOGGERS: dict[int, tuple] = {}   # id(sink) -> (sink, function pointers), kept for the process
_STRUCTS: list = []                # every callback struct handed out (fmpy's proxy may call it)


def log_callbacks(sink: list):
    """FMI callbacks whose logger appends (instance, status, message) to ``sink``.

    fmpy's logger proxy calls the Python logger registered last, process-wide, so the struct is
    registered here, just before the instantiation that uses it, and never freed; one set of
    function pointers per sink."""
    import ctypes

    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    entry = _LOGGERS.get(id(sink))
    if entry is None or entry[0] is not sink:
        def log(env, instance, status, category, message):
            try:
                sink.append(((instance or b"").decode(errors="replace"), int(status),
                             (message or b"").decode(errors="replace")))
            except Exception:  # never raise into C
                pass

        entry = _LOGGERS[id(sink)] = (sink, (fmi2CallbackLoggerTYPE(log), fmi2CallbackAllocateMemoryTYPE(calloc),
                                             fmi2CallbackFreeMemoryTYPE(free)))
    cb = fmi2CallbackFunctions()
    cb.logger, cb.allocateMemory, cb.freeMemory = entry[1]
    addLoggerProxy(ctypes.byref(cb))
    _STRUCTS.append(cb)
    return cb


def cleanup() -> None:
    """Remove the extraction folders (conftest calls it before the process leaves)."""
    import shutil
    for folder in _UNZIPPED.values():
        shutil.rmtree(folder, ignore_errors=True)
    _UNZIPPED.clear()


class Instance:
    """One FMU instance (see module docstring)."""

    def __init__(self, path, name: str = "inst", params: Optional[Mapping] = None, *,
                 init: bool = True, start_time: float = 0.0, callbacks=None, log: Optional[list] = None):
        self.path = str(path)
        self.md = description(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.vars.items()}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped(path),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if log is not None and callbacks is None:
            callbacks = log_callbacks(log)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=log is not None or callbacks is not None)
        self.t = float(start_time)
        self._refs: dict[tuple, list[int]] = {}
        self._open = True
        if init:
            self.initialize(params or {}, start_time)
        elif params:
            raise ValueError("params need init=True (or call initialize)")

    # ---------------------------------------------------------------- set-up
    def initialize(self, params: Optional[Mapping] = None, start_time: Optional[float] = None) -> None:
        """setupExperiment, enterInitializationMode, the parameters, exitInitializationMode."""
        if start_time is not None:
            self.t = float(start_time)
        self.fmu.setupExperiment(startTime=self.t)
        self.fmu.enterInitializationMode()
        self.set(params or {})
        self.fmu.exitInitializationMode()

    def set(self, values: Mapping) -> None:
        """Set variables by name, each through the setter of its declared type."""
        for name, value in values.items():
            v = self.vars[name]
            r = [v.valueReference]
            if v.type == "Real":
                self.fmu.setReal(r, [float(value)])
            elif v.type == "Integer":
                self.fmu.setInteger(r, [int(value)])
            elif v.type == "Enumeration":
                self.fmu.setInteger(r, [self.item_value(name, value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(r, [bool(value)])
            else:
                self.fmu.setString(r, [str(value)])

    def item_value(self, name: str, value) -> int:
        """The FMI value of an Enumeration item given by name (a number passes through)."""
        if not isinstance(value, str):
            return int(value)
        items = {it.name: int(it.value) for it in self.vars[name].declaredType.items}
        return items[value]

    # ---------------------------------------------------------------- values
    def refs(self, names: Sequence[str]) -> list[int]:
        key = tuple(names)
        r = self._refs.get(key)
        if r is None:
            r = self._refs[key] = [self.vr[n] for n in key]
        return r

    def set_real(self, names: Sequence[str], values: Iterable[float]) -> None:
        self.fmu.setReal(self.refs(names), list(values))

    def get_real(self, names: Sequence[str]) -> list[float]:
        return self.fmu.getReal(self.refs(names))

    def value(self, name: str):
        """One variable's value through the getter of its declared type."""
        v = self.vars[name]
        r = [v.valueReference]
        if v.type == "Real":
            return self.fmu.getReal(r)[0]
        if v.type in ("Integer", "Enumeration"):
            return self.fmu.getInteger(r)[0]
        if v.type == "Boolean":
            return self.fmu.getBoolean(r)[0]
        return self.fmu.getString(r)[0].decode()

    # ---------------------------------------------------------------- time
    def step(self, h: float, t: Optional[float] = None) -> None:
        """doStep from the current time (or ``t``) over h; the time is then t + h."""
        if t is not None:
            self.t = t
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t = self.t + h

    # ---------------------------------------------------------------- end
    def close(self) -> None:
        if self._open:
            self._open = False
            self.fmu.terminate()
            self.fmu.freeInstance()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def wine_or_none() -> Optional[str]:
    """The wine launcher the project uses (system/engine/cplan.py: wine, wine64 on PATH, else
    Debian's wine64 loader), or None."""
    from quadrotor_cosim.system.engine.cplan import HostError, wine
    try:
        return wine()
    except HostError:
        return None


# ---------------------------------------------------------------- the native builds of the project
def _native_pairs() -> dict[str, str]:
    from quadrotor_cosim.system.build.declarations import native_of
    return {native: python for python, native in native_of().items()}


PYTHON_MODEL = _native_pairs()       # native FMI 2.0 model -> the Python model of its declaration
NATIVE_OF = {p: n for n, p in PYTHON_MODEL.items()}   # Python model -> its native FMI 2.0 model
NATIVE = tuple(PYTHON_MODEL)


def identifier(native: str, version: int) -> str:
    """``QuadrotorC`` as FMI ``version``: ``QuadrotorC`` or ``QuadrotorC_FMI3``."""
    from quadrotor_cosim.system.build.declarations import FMI3_SUFFIX
    return native if version == 2 else native + FMI3_SUFFIX


_CLASSES: dict = {}


def declaration(model: str):
    """The FMU class of a model (Python or native), as the build reads it."""
    if model not in _CLASSES:
        from quadrotor_cosim.system.build.declarations import load_class, source
        _CLASSES[model] = load_class(source(model))
    return _CLASSES[model]
