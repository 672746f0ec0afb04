"""The third-party masters of benchmarks/bench.py on the same system: (c) and (h) fmpy's
simulate_ssp, (d) and (g) libcosim, (j) ECOS, (k) fmpy's container FMU; each from the .ssp our
export writes (bench_common.ssp_of) or, for (k), a container of the native FMUs."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from quadrotor_cosim.benchmarks.bench_common import pc

def bench_fmpy(ssp, stop, step):
    """simulate_ssp's simulation loop only: from the end of the last FMU instantiation to the
    start of the first free (fmpy.ssp.simulation's own functions, wrapped for the call)."""
    import fmpy.ssp.simulation as S
    marks = {}
    inst, free = S.instantiate_fmu, S.free_fmu

    def timed_inst(*a, **k):
        r = inst(*a, **k)
        marks["loop_start"] = pc()
        return r

    def timed_free(*a, **k):
        marks.setdefault("loop_end", pc())
        return free(*a, **k)
    S.instantiate_fmu, S.free_fmu = timed_inst, timed_free
    try:
        t0 = pc()
        rows = S.simulate_ssp(str(ssp), stop_time=stop, step_size=step)
        wall = pc() - t0
    finally:
        S.instantiate_fmu, S.free_fmu = inst, free
    n = len(rows)
    return (marks["loop_end"] - marks["loop_start"]) / n * 1e6, n, wall


def bench_libcosim(ssp, stop, step):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(step * 1e9))
    n = int(round(stop / step))
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    t0 = pc()
    if not ex.step(1):       # first step: libcosim initialises here
        raise RuntimeError("libcosim: first step failed")
    t1 = pc()
    if not ex.simulate_until(n * step_ns):
        raise RuntimeError("libcosim: simulate_until failed")
    t2 = pc()
    del ex
    return (t2 - t1) / (n - 1) * 1e6, t2 - t0


_ECOS_TIMER = r"""
import json, os, sys, time
job = json.loads(sys.argv[1])
from ecospy import EcosSimulation
sim = EcosSimulation(ssp_path=job["ssp"], step_size=job["step"])
sim.init(parameter_set=job["parameter_set"])
sim.step(1)                       # the first step apart, as for libcosim
t0 = time.perf_counter()
sim.step(job["steps"] - 1)        # ECOS's own loop, no observer
t1 = time.perf_counter()
print(json.dumps({"us": (t1 - t0) / (job["steps"] - 1) * 1e6, "t": sim.get_time()}))
sys.stdout.flush()
os._exit(0)
"""


def bench_ecos(ssp, stop, step, parameter_set):
    """ECOS (ecospy, C++) stepping an .ssp for stop s in one call, no observer, in its own process
    (the environment interop's ECOS runner uses); µs per step after the first."""
    from quadrotor_cosim.system.engine.interop import ecos_environment
    n = int(round(stop / step))
    job = {"ssp": str(ssp), "step": step, "steps": n, "parameter_set": parameter_set}
    res = subprocess.run([sys.executable, "-c", _ECOS_TIMER, json.dumps(job)], capture_output=True,
                         text=True, timeout=600, env=ecos_environment())
    if res.returncode != 0:
        raise RuntimeError(f"ECOS: exit {res.returncode}: {res.stderr.strip()[-500:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if abs(out["t"] - stop) > 1e-6:
        raise RuntimeError(f"ECOS ended at t = {out['t']!r}, not {stop!r}")
    return out["us"]


def build_native_container(sc, tmp) -> Path:
    """The whole system as one fmpy container FMU (its C master inside the FMU)."""
    from quadrotor_cosim.system.engine.containers import build_closed_loop
    return build_closed_loop(sc, Path(tmp) / "ClosedLoopNative.fmu")


def bench_container(fmu_path, stop, step):
    """fmpy's container FMU (a C master) over the native FMUs: one raw fmi2DoStep per
    communication step from Python (about 0.5 µs of it is the ctypes call), outputs not read."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from quadrotor_cosim.system.engine.compat import c_functions, gil_holding
    md = read_model_description(str(fmu_path))
    unzip = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="container")
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0, stopTime=stop)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        step_fn, inst = gil_holding(c_functions(fmu)["step"], "step"), fmu.component
        n = int(round(stop / step))
        t = 0.0
        if step_fn(inst, t, step, 1) > 1:
            raise RuntimeError("container: first doStep failed")
        t0 = pc()
        for k in range(1, n):
            if step_fn(inst, k * step, step, 1) > 1:
                raise RuntimeError(f"container: doStep failed at step {k}")
        t1 = pc()
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return (t1 - t0) / (n - 1) * 1e6
