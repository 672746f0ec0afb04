"""Every workaround of a defect or a cost of the libraries below us (fmpy, pythonfmu), in one place.

* fmpy's logger proxy calls ONE process-wide Python logger (the one registered last): a single
  never-freed callback, told apart per master by the componentEnvironment pointer.
* fmpy's CDLL calls release the GIL, which a pythonfmu FMU takes straight back: the same C
  functions through GIL-holding prototypes.
* pythonfmu 0.7.0's exit-time finaliser can abort an interpreter after everything was
  written: leave the process at once (``exit_process``).
* FMI 3.0 through fmpy's FMU3Slave: its C functions take the array lengths twice and doStep
  returns four flags through pointers; ``fmi3_functions`` gives them the FMI 2.0 shape the
  master's loop calls, so the FMI 2.0 hot path stays as it is.
"""
from __future__ import annotations

import ctypes
import os
import sys
from itertools import count

from .archives import remove_extracted

# ----------------------------------------------------------------------------- FMU logging
# fmpy.logging.addLoggerProxy formats the variadic message in C and then calls the Python logger
# registered last. If that callback is garbage-collected, the next message from any FMU in the
# process jumps into freed memory. So one callback is registered and never freed; each master
# gets an id (the componentEnvironment pointer) and a list its FMUs' messages go to.
LOG_SINKS: dict[int, list] = {}
_LOG_IDS = count(1)
_LOG_CALLBACK: list = []  # the immortal CFUNCTYPE objects
LOG_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")


def new_log_id() -> int:
    return next(_LOG_IDS)


def _log_dispatch(env, instance, status, category, message):
    try:
        sink = LOG_SINKS.get(int(env or 0))
        if sink is None:
            return
        text = message.decode("utf-8", "replace") if message else ""
        name = instance.decode("utf-8", "replace") if instance else "?"
        sink.append((name, int(status), text.strip()))
        if len(sink) > 2000:
            del sink[:1000]
    except Exception:  # never raise into C
        pass


def callbacks(log_id: int):
    """A fresh fmi2CallbackFunctions routed to the process-wide logger (see above); keep it
    alive as long as the instance."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy
    if not _LOG_CALLBACK:
        _LOG_CALLBACK.append(fmi2CallbackLoggerTYPE(_log_dispatch))
        _LOG_CALLBACK.append(fmi2CallbackAllocateMemoryTYPE(calloc))
        _LOG_CALLBACK.append(fmi2CallbackFreeMemoryTYPE(free))
    cb = fmi2CallbackFunctions()
    cb.logger = _LOG_CALLBACK[0]
    cb.allocateMemory = _LOG_CALLBACK[1]
    cb.freeMemory = _LOG_CALLBACK[2]
    cb.componentEnvironment = log_id
    addLoggerProxy(ctypes.byref(cb))   # a fresh struct: makes our immortal callback the target
    return cb


def reset_fmpy_logger() -> None:
    """Point fmpy's logger proxy back at the never-freed callback (after code that registered
    a short-lived one, e.g. a test); messages of FMUs no master owns are then dropped."""
    callbacks(0)


# ----------------------------------------------------------------------------- GIL-holding calls
_PROTOTYPES: dict = {}


def gil_holding(fn, kind: str):
    """The same C function as ``fn`` through a ctypes prototype that keeps the GIL.

    fmpy loads FMU libraries with CDLL, whose calls release the GIL; a pythonfmu FMU takes it
    straight back (PyGILState_Ensure) to run its Python code, so every call pays a GIL
    hand-over. Same function, same arguments, same result. ``kind``: "set" or "get"
    (fmi2SetReal/fmi2GetReal) or "step" (fmi2DoStep); falls back to ``fn`` if it is not a
    ctypes function pointer.
    """
    _prototypes()
    try:
        return _PROTOTYPES[kind](ctypes.cast(fn, ctypes.c_void_p).value)
    except Exception:
        return fn


def _prototypes() -> None:
    if not _PROTOTYPES:
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference
        c_int, c_void_p = ctypes.c_int, ctypes.c_void_p
        vr, val = ctypes.POINTER(fmi2ValueReference), ctypes.POINTER(fmi2Real)
        rw = ctypes.PYFUNCTYPE(c_int, c_void_p, vr, ctypes.c_size_t, val)
        _PROTOTYPES.update(set=rw, get=rw, step=ctypes.PYFUNCTYPE(c_int, c_void_p, ctypes.c_double,
                                                                  ctypes.c_double, c_int))
        # FMI 3.0: fmi3SetFloat64/fmi3GetFloat64(instance, vrs, nvr, values, nValues) and
        # fmi3DoStep(instance, t, h, noSetFMUStatePriorToCurrentPoint, 3 x bool*, double*)
        rw3 = ctypes.PYFUNCTYPE(c_int, c_void_p, vr, ctypes.c_size_t, val, ctypes.c_size_t)
        flag = ctypes.POINTER(ctypes.c_bool)
        _PROTOTYPES.update(set3=rw3, get3=rw3, step3=ctypes.PYFUNCTYPE(
            c_int, c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool, flag, flag, flag,
            ctypes.POINTER(ctypes.c_double)))


# ----------------------------------------------------------------------------- process exit
def exit_process(code: int) -> None:
    """Leave the process with ``code`` once its work is written (docs/reliability.md).

    Native destructors of FMU libraries (pythonfmu 0.7.0's exit-time finaliser) have been seen to
    abort an interpreter at exit, after everything was written, turning a success into a crash.
    Temporary folders are removed first, as atexit would, then the process ends at once.
    """
    remove_extracted()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(int(code))


# ----------------------------------------------------------------------------- fmpy internals
def c_functions(slave) -> dict:
    """fmi2SetReal, fmi2GetReal, fmi2DoStep of an instantiated fmpy FMU2Slave as loaded C
    functions (fmpy keeps them in ``_functions``; its wrappers add a Python call per call)."""
    f = slave._functions
    return {"set": f["fmi2SetReal"], "get": f["fmi2GetReal"], "step": f["fmi2DoStep"]}


def c_addresses(slave, fmi_version: str):
    """(fmi3, set, get, doStep, instance) as C addresses of an instantiated fmpy slave, for the C
    stepping loop (cloop.py); None when they cannot be had."""
    f = getattr(slave, "_functions", None)
    names = (("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep") if fmi_version == "3.0"
             else ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep"))
    try:
        addresses = [ctypes.cast(f[n], ctypes.c_void_p).value for n in names]
        inst = ctypes.cast(slave.component, ctypes.c_void_p).value
    except (KeyError, TypeError, ctypes.ArgumentError):
        return None
    if not all(addresses) or not inst:
        return None
    return (1 if fmi_version == "3.0" else 0, *addresses, inst)


FMI3_CTYPES = {"Float32": ctypes.c_float, "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8,
               "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16, "Int32": ctypes.c_int32,
               "UInt32": ctypes.c_uint32, "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64}


def fmi3_functions(slave, log: list, name: str, types: dict | None = None) -> dict:
    """fmi3SetFloat64, fmi3GetFloat64, fmi3DoStep of an instantiated FMU3Slave with the call shape
    of fmi2SetReal(instance, vrs, n, values), fmi2GetReal and fmi2DoStep(instance, t, h, flag).

    GIL-holding prototypes as for FMI 2.0. A doStep that sets terminateSimulation counts as an
    error (status 3) with a line in ``log``; the master does not allow early return and uses no
    event mode (instantiateCoSimulation arguments), so the other flags carry nothing.

    ``types``: value reference -> declared FMI 3.0 type. A batch holding other types than
    Float64 (Float32, the integer types) is split by type, each part through its own fmi3Get/Set
    function and converted to and from the doubles of the master's table (an Int64 or UInt64
    beyond 2^53 is rounded to a double; a double set into an integer is truncated)."""
    _prototypes()
    f = slave._functions
    set3 = _PROTOTYPES["set3"](ctypes.cast(f["fmi3SetFloat64"], ctypes.c_void_p).value)
    get3 = _PROTOTYPES["get3"](ctypes.cast(f["fmi3GetFloat64"], ctypes.c_void_p).value)
    step3 = _PROTOTYPES["step3"](ctypes.cast(f["fmi3DoStep"], ctypes.c_void_p).value)
    flags = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()]
    last = ctypes.c_double()
    event, terminate, early = (ctypes.byref(x) for x in flags)
    last_ref = ctypes.byref(last)
    stop = flags[1]
    types = types or {}
    plans: dict = {}   # id(vrs) -> (vrs, parts): the master's arrays live as long as the run

    def parts(vrs, n, setter: bool):
        key = (id(vrs), setter)
        hit = plans.get(key)
        if hit is not None and hit[0] is vrs:
            return hit[1]
        by: dict = {}
        for i in range(n):
            by.setdefault(types.get(vrs[i], "Float64"), []).append(i)
        plan = None
        if set(by) != {"Float64"}:
            from fmpy.fmi3 import fmi3ValueReference
            plan = []
            for kind, idx in by.items():
                cvrs = (fmi3ValueReference * len(idx))(*[vrs[i] for i in idx])
                if kind == "Float64":
                    fn, buf = (set3 if setter else get3), (ctypes.c_double * len(idx))()
                else:
                    fn = f[f"fmi3{'Set' if setter else 'Get'}{kind}"]
                    buf = (FMI3_CTYPES[kind] * len(idx))()
                plan.append((kind, idx, cvrs, buf, fn))
        plans[key] = (vrs, plan)
        return plan

    def set_real(instance, vrs, n, values):
        plan = parts(vrs, n, True)
        if plan is None:
            return set3(instance, vrs, n, values, n)
        worst = 0
        for kind, idx, cvrs, buf, fn in plan:
            for j, i in enumerate(idx):
                buf[j] = values[i] if kind in ("Float64", "Float32") else int(values[i])
            worst = max(worst, fn(instance, cvrs, len(idx), buf, len(idx)))
        return worst

    def get_real(instance, vrs, n, values):
        plan = parts(vrs, n, False)
        if plan is None:
            return get3(instance, vrs, n, values, n)
        worst = 0
        for kind, idx, cvrs, buf, fn in plan:
            st = fn(instance, cvrs, len(idx), buf, len(idx))
            worst = max(worst, st)
            if st <= 1:
                for j, i in enumerate(idx):
                    values[i] = float(buf[j])
        return worst

    def do_step(instance, t, h, no_set_prior):
        st = step3(instance, t, h, no_set_prior, event, terminate, early, last_ref)
        if stop.value and st <= 1:
            log.append((name, 3, f"fmi3DoStep at t = {t!r} s asked to terminate the simulation"))
            return 3
        return st

    return {"set": set_real, "get": get_real, "step": do_step}


def fmi3_logger(log: list, name: str):
    """A logMessage callback for fmi3InstantiateCoSimulation that appends to ``log`` as the FMI
    2.0 logger does (FMI 3.0 passes the formatted message: no variadic proxy needed)."""
    def log_message(env, status, category, message):
        try:
            text = message.decode("utf-8", "replace") if message else ""
            log.append((name, int(status), text.strip()))
            if len(log) > 2000:
                del log[:1000]
        except Exception:  # never raise into C
            pass
    return log_message
