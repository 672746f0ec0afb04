"""Where the time of a step goes, per call (benchmarks/bench.py's per-call tables): every FMU's
fmi2DoStep, fmi2SetReal and fmi2GetReal through the master's instrument hook, a raw ctypes call
into a native FMU, and our FMI layer against pythonfmu's binary in raw calls into the Python plant."""
from __future__ import annotations

import ctypes
import gc
import shutil
from collections import defaultdict

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from quadrotor_cosim.benchmarks.bench_common import pc
from quadrotor_cosim.system.engine.compat import c_functions, gil_holding
from quadrotor_cosim.system.project import resolve

CALL_KINDS = {"set": "set_real", "get": "get_real", "step": "do_step"}   # column keys of the table


def bench_calls(sc, stop):
    """Time per C call, through the master's instrument hook (wraps fmi2SetReal/GetReal/DoStep)."""
    m = resolve(sc).master(algorithm="gauss-seidel")
    acc, cnt = defaultdict(float), defaultdict(int)

    def wrap(comp, kind, f):
        key = (comp, CALL_KINDS[kind])

        def timed(*args):
            t0 = pc()
            r = f(*args)
            acc[key] += pc() - t0
            cnt[key] += 1
            return r
        return timed
    m.instrument(wrap)
    n = m.steps_for(stop)
    t_first = m.time_at(0)

    def sink(row):   # count from the first row on: initialisation and phase A of t_0 excluded
        if row[0] == t_first:
            acc.clear()
            cnt.clear()
    m.run(stop, sink)
    out = {}
    for (comp, kind), s in acc.items():
        k = cnt[(comp, kind)]
        if k:
            out.setdefault(comp, {})[kind] = (k / n, s / k * 1e6, s / n * 1e6)
    return out, m.order


def ctypes_call_cost(fmu_path, n=20000):
    """µs per raw ctypes call from Python into a native FMU, as the master makes them
    (fmi2GetReal of 12 values into a preallocated array; fmi2DoStep of TrajectoryC, whose C
    work is one reference evaluation): the price of crossing into C, C work near zero."""
    fmu, _, unzip = _initialised(fmu_path, "calls")
    vrs = (ctypes.c_uint * 12)(*range(12))
    vals = (ctypes.c_double * 12)()
    funcs = c_functions(fmu)   # the C functions, bound as the master binds them
    get, step, inst = gil_holding(funcs["get"], "get"), gil_holding(funcs["step"], "step"), fmu.component
    batch = 100
    best_get = best_step = float("inf")   # the least disturbed batch: robust to a neighbour's load
    t = 0.0
    for _ in range(n // batch):
        t0 = pc()
        for _ in range(batch):
            get(inst, vrs, 12, vals)
        t1 = pc()
        for _ in range(batch):
            step(inst, t, 0.01, 1)
            t += 0.01
        t2 = pc()
        best_get, best_step = min(best_get, t1 - t0), min(best_step, t2 - t1)
    _release(fmu, unzip)
    return best_get / batch * 1e6, best_step / batch * 1e6


def layer_call_cost(fmu_path, n=20000):
    """µs per fmi2GetReal of the 12 states and per fmi2SetReal of the 4 controls of a Python plant
    FMU after initialisation, raw ctypes calls as the master makes them: neither recomputes
    anything (no output depends on an input directly, the outputs are current), so this is the
    FMI layer plus, with pythonfmu's binary, the shell's bare ``get_real``/``set_real`` (ours does
    their work in C). Run on our layer's FMU and on its pythonfmu-binary variant
    (pythonfmu_binary_variants)."""
    fmu, md, unzip = _initialised(fmu_path, "layer")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    states = ["x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot"]
    controls = ["thrust", "tau_roll", "tau_pitch", "tau_yaw"]
    gvr = (ctypes.c_uint * 12)(*[vr[n] for n in states])
    gval = (ctypes.c_double * 12)()
    svr = (ctypes.c_uint * 4)(*[vr[n] for n in controls])
    sval = (ctypes.c_double * 4)(4.7, 0.0, 0.0, 0.0)
    funcs = c_functions(fmu)
    get, set_, inst = gil_holding(funcs["get"], "get"), gil_holding(funcs["set"], "set"), fmu.component
    get(inst, gvr, 12, gval)
    batch = 100
    best_get = best_set = float("inf")
    for _ in range(n // batch):
        t0 = pc()
        for _ in range(batch):
            get(inst, gvr, 12, gval)
        t1 = pc()
        for _ in range(batch):
            set_(inst, svr, 4, sval)
        t2 = pc()
        best_get, best_set = min(best_get, t1 - t0), min(best_set, t2 - t1)
    # the same two calls made on the shell's Python object directly (found through gc: the very
    # instance the layer calls), for the layer's own share = C call - Python method
    # only the type's MRO and the instance dict are looked at: getattr on arbitrary objects runs
    # their __getattr__ (a ctypes CDLL's looks the name up with dlsym, on a closed library too)
    slave = next(o for o in gc.get_objects()
                 if any(c.__name__ == "Fmi2Slave" for c in type(o).__mro__)
                 and getattr(o, "__dict__", {}).get("instance_name") == "layer")
    gt, st = tuple(gvr), tuple(svr)
    py_get = py_set = float("inf")
    for _ in range(n // batch):
        t0 = pc()
        for _ in range(batch):
            slave.get_real(gt)
        t1 = pc()
        for _ in range(batch):
            slave.set_real(st, [4.7, 0.0, 0.0, 0.0])
        t2 = pc()
        py_get, py_set = min(py_get, t1 - t0), min(py_set, t2 - t1)
    del slave
    _release(fmu, unzip)
    return tuple(x / batch * 1e6 for x in (best_get, best_set, py_get, py_set))


def _initialised(fmu_path, name):
    """An FMI 2.0 slave of the FMU after initialisation (fmpy), its description, its folder."""
    md = read_model_description(str(fmu_path))
    unzip = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, md, unzip


def _release(fmu, unzip):
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
