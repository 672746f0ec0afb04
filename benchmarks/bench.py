"""Speed of one communication step, ours against the floor and two third-party masters.

    python benchmarks/bench.py                      # default scenario, 10 s, 5 repeats
    python benchmarks/bench.py --scenario S --stop-time T --repeat N
    python benchmarks/bench.py --smoke              # 1 s, 1 repeat, quick check (tests)
    python benchmarks/bench.py --long               # also a one-hour run: peak RSS
    python benchmarks/bench.py --layer              # only our FMI layer vs pythonfmu's binary

In one process, interleaved repeats (median reported), microseconds per communication step:

  (a) floor: the model cores of the scenario called directly in one plain Python loop, no FMI,
      in the master's Gauss-Seidel data flow (benchmarks/floor.py); its last values are
      checked bit for bit against the master's;
  (b) our master (system/engine), Gauss-Seidel and Jacobi, null sink (stepping only), and
      run_scenario end to end (CSV streaming and metrics included);
  (b') (b) Gauss-Seidel with every Python FMU carrying pythonfmu 0.7.0's export binary instead of
      our FMI layer (components/pyfmu; same archive otherwise): the layer's speed-up, as a ratio
      within each repeat, and per call in the per-call table;
  (c) fmpy.ssp.simulate_ssp on the same system exported with system.interop.export_ssp
      (Jacobi, one get/set call per variable; ignores the SSD's parameter bindings, so it runs
      the FMUs' defaults; 1001 steps for 10 s); its stepping loop timed alone;
  (d) libcosim on the same .ssp (Jacobi): a tight ``simulate_until`` loop, no observer;
  (e) our master with the C plant (components/plant_c) swapped in by a scenario override
      ``[components.plant] fmu = ".../QuadrotorC.fmu"``; skipped with a message if the C plant
      or a C compiler is missing;
  (f) our master with every block native (``system.project.select_native``, what
      ``python system/run.py --native`` runs: components/native, FMI 2.0), Gauss-Seidel and
      Jacobi, null sink; its last values are compared with (b)'s;
  (g) the same native FMUs in libcosim and (h) in fmpy.ssp.simulate_ssp, from the .ssp of the
      native system (system.interop.export_ssp), as (d) and (c).

The native system's time per FMI call too, and the price of one raw ctypes call into a native
FMU (where the time that is not spent inside the FMUs goes).
  (i) our master with every FMU isolated in its own worker process (``run.py --isolate``,
      system/engine/isolation.py): one round trip per component and phase; the cost of isolation
      per step is (i) - (b) Gauss-Seidel.

Then the time per call of every FMU's fmi2DoStep, fmi2SetReal and fmi2GetReal (Gauss-Seidel,
measured around each C call), and the floor's time per model core. Results go to stdout and,
unless --smoke, to benchmarks/results.md (--results PATH to change).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from array import array
from collections import defaultdict
from pathlib import Path

from quadrotor_cosim.system.project import DEFAULT_SCENARIO, load_scenario, resolve

ROOT = Path(__file__).resolve().parents[1]

pc = time.perf_counter


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import fmpy
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform(), "fmpy": fmpy.__version__}


def _scenario(path, stop, **over):
    o = {"stop_time": stop}
    base = load_scenario(path)
    transient = float((base.metrics or {}).get("transient", 10.0))
    if transient >= stop:   # metrics.json refuses the NaN an empty "after transient" window gives
        o["metrics"] = {"transient": stop / 2}
    o.update(over)
    return load_scenario(path, o)


# ----------------------------------------------------------------------------- (a) floor
def bench_floor(sc, stop, as_shells=False):
    from quadrotor_cosim.benchmarks.floor import FloorLoop
    el, n, last = FloorLoop(sc).run(stop, as_shells=as_shells)
    return el / n * 1e6, last


# ----------------------------------------------------------------------------- (b) master
class _Marks:
    """Sink that notes the wall time at the first and the last row (loop time only)."""

    def __init__(self, t_first, t_last, inner=None):
        self.t_first, self.t_last, self.inner = t_first, t_last, inner
        self.marks = []
        self.last = None

    def __call__(self, row):
        if self.inner is not None:
            self.inner(row)
        t = row[0]
        if t == self.t_first or t == self.t_last:
            self.marks.append(pc())
            if t == self.t_last:
                self.last = row


class _BlockMarks:
    """Null block sink (the master's C loop hands rows over in blocks, as to run_scenario's sink):
    wall time at each block; the loop's time per step from the end of the first block to the end
    of the last, over the rows in between."""

    def __init__(self, width):
        self.width = width
        self.marks = []   # (time, rows so far)
        self.rows = 0
        self.last = None

    def __call__(self, row):   # the Python loop's rows (loop="python" or no compiler)
        self.block(array("d", row).tobytes())

    def block(self, data):
        self.rows += len(data) // (8 * self.width)
        self.marks.append((pc(), self.rows))
        self.last = data[-8 * self.width:]


def bench_master(sc, stop, algorithm, blocks=False, loop="auto"):
    """µs per step of the stepping loop alone, rows one by one to a null sink (``blocks``: in
    blocks, as run_scenario takes them), the master's whole run's seconds, the last row.
    ``loop="python"``: the Python stepping loop instead of the C one (system/engine/cloop.py)."""
    m = resolve(sc).master(algorithm=algorithm)
    n = m.steps_for(stop)
    sink = _BlockMarks(1 + len(m.record_names)) if blocks else _Marks(m.time_at(0), m.time_at(n))
    t0 = pc()
    m.run(stop, sink, loop=loop)
    total = pc() - t0
    if blocks:
        (ta, ra), (tb, rb) = sink.marks[0], sink.marks[-1]
        us = (tb - ta) / (rb - ra) * 1e6 if rb > ra else float("nan")
        last = dict(zip(["time"] + m.record_names, array("d", sink.last)))
    else:
        us = (sink.marks[-1] - sink.marks[0]) / n * 1e6
        last = dict(zip(["time"] + m.record_names, sink.last))
    return us, total, last


def bench_run_scenario(sc, stop):
    from quadrotor_cosim.system.run import run_scenario
    with tempfile.TemporaryDirectory(prefix="qcosim_bench_") as tmp:
        t0 = pc()
        info = run_scenario(sc, Path(tmp), plots=False)
        wall = pc() - t0
    return wall / info["steps"] * 1e6, wall, info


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


def pythonfmu_binary_variants(sc, tmp) -> dict:
    """Scenario overrides that run each Python FMU of ``sc`` with pythonfmu 0.7.0's export binary
    in place of our FMI layer (components/pyfmu): the same archive, resources and
    modelDescription, only ``binaries/linux64/<id>.so`` swapped. (b') against (b) in the same run
    is the layer's own speed-up."""
    import zipfile

    import pythonfmu
    so = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" /
          "libpythonfmu-export.so").read_bytes()
    out_dir = Path(tmp) / "pythonfmu_binary"
    out_dir.mkdir(parents=True, exist_ok=True)
    comps = {}
    for c in resolve(sc).components:
        with zipfile.ZipFile(c.fmu) as zin:
            names = zin.namelist()
            if "resources/slavemodule.txt" not in names:
                continue   # not a Python FMU
            out = out_dir / Path(c.fmu).name
            if not out.exists():
                with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
                    for n in names:
                        if n.startswith("binaries/linux64/"):
                            zout.writestr(n, so)
                        elif not n.startswith("binaries/"):
                            zout.writestr(n, zin.read(n))
        comps[c.name] = {"fmu": str(out)}
    return comps


# ----------------------------------------------------------------------------- (c) fmpy
def _ssp(sc, tmp):
    from quadrotor_cosim.system.interop import export_ssp
    return export_ssp(sc, Path(tmp) / f"{sc.name}.ssp")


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


# ----------------------------------------------------------------------------- (d) libcosim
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


# ----------------------------------------------------------------------------- (e) C plant
# ----------------------------------------------------------------------------- (j) ECOS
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


# ----------------------------------------------------------------------------- (k) container FMU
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
        import shutil
        shutil.rmtree(unzip, ignore_errors=True)
    return (t1 - t0) / (n - 1) * 1e6


def native_scenario(path, stop, **over):
    from quadrotor_cosim.system.project import select_native
    return select_native(_scenario(path, stop, **over))


def ctypes_call_cost(fmu_path, n=20000):
    """µs per raw ctypes call from Python into a native FMU, as the master makes them
    (fmi2GetReal of 12 values into a preallocated array; fmi2DoStep of TrajectoryC, whose C
    work is one reference evaluation): the price of crossing into C, C work near zero."""
    import ctypes
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(fmu_path))
    unzip = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="calls")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    from quadrotor_cosim.system.engine.compat import c_functions, gil_holding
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
    fmu.terminate()
    fmu.freeInstance()
    import shutil
    shutil.rmtree(unzip, ignore_errors=True)
    return best_get / batch * 1e6, best_step / batch * 1e6


def layer_call_cost(fmu_path, n=20000):
    """µs per fmi2GetReal of the 12 states and per fmi2SetReal of the 4 controls of a Python plant
    FMU after initialisation, raw ctypes calls as the master makes them: neither recomputes
    anything (no output depends on an input directly, the outputs are current), so this is the
    FMI layer plus, with pythonfmu's binary, the shell's bare ``get_real``/``set_real`` (ours does
    their work in C). Run on our layer's FMU and on its pythonfmu-binary variant
    (pythonfmu_binary_variants)."""
    import ctypes
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="layer")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    from quadrotor_cosim.system.engine.compat import c_functions, gil_holding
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
    import gc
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
    fmu.terminate()
    fmu.freeInstance()
    import shutil
    shutil.rmtree(unzip, ignore_errors=True)
    return tuple(x / batch * 1e6 for x in (best_get, best_set, py_get, py_set))


def build_c_plant(tmp):
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    try:
        return build_native(source("QuadrotorC"), Path(tmp) / "QuadrotorC.fmu"), None
    except Exception as e:
        return None, f"C plant not built: {type(e).__name__}: {str(e).splitlines()[0]}"


# ----------------------------------------------------------------------------- long run
_LONG_CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, sys.argv[1])
from pathlib import Path
from quadrotor_cosim.system.engine.execution import run_scenario
from quadrotor_cosim.system.project import load_scenario
samples = []
def rss_mb():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * 4096 / 2**20
sc = load_scenario(sys.argv[2], {"stop_time": float(sys.argv[3]), "plots": False})
every = max(int(float(sys.argv[4]) / sc.step), 1)
after_stream = {}
t0 = time.perf_counter()
def prog(done, total):
    if done % every == 0 or done == total:
        samples.append((done * sc.step, rss_mb()))
    if done == total:   # the stream is complete: metrics were accumulated along the way
        after_stream['rss_mb'] = rss_mb()
        after_stream['peak_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        after_stream['wall_s'] = time.perf_counter() - t0
info = run_scenario(sc, Path(sys.argv[5]), progress=prog, plots=False)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"samples": samples, "peak_mb": peak, "stream": after_stream,
                  "wall_s": time.perf_counter() - t0, "steps": info["steps"],
                  "csv_mb": (Path(sys.argv[5]) / info["results"]).stat().st_size / 2**20}))
"""


def rss_profile(scenario, stop, sample_every, keep_dir=None) -> dict:
    """Run ``run_scenario`` to ``stop`` in a fresh process; RSS samples over simulated time,
    the peak RSS of the streaming phase and of the whole run (metrics included)."""
    with tempfile.TemporaryDirectory(prefix="qcosim_long_") as tmp:
        out = keep_dir or tmp
        res = subprocess.run([sys.executable, "-c", _LONG_CHILD, str(ROOT), str(scenario), repr(stop),
                              repr(sample_every), str(out)], capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"long run failed:\n{res.stderr[-3000:]}")
        return json.loads(res.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- main
def fmt(x, nd=1):
    return "-" if x is None else f"{x:,.{nd}f}"


def bench_end_to_end(scen, reps: int) -> dict:
    """The full scenario: run_scenario without plots (setup, CSV, metrics, manifest: the whole)
    against the stepping loop alone (master.run with a null sink, first to last row), interleaved
    repeats, medians; run_scenario also with the CSV text made by Python's repr (the formatter
    before issue 16's C one) in the same repeats. Issue 16's target: the ratio at most 1.3."""
    from quadrotor_cosim.system.engine import csvtext
    full = load_scenario(scen)
    R = defaultdict(list)
    cpu = time.process_time
    for _ in range(reps):
        c0 = cpu()
        us, total, _ = bench_master(full, full.stop_time, "gauss-seidel", blocks=True)
        R["master_cpu_s"].append(cpu() - c0)
        R["loop_blocks_s"].append(us * 1e-6 * round(full.stop_time / full.step))   # bench_master: µs per step
        R["master_s"].append(total)
        us_rows, _, _ = bench_master(full, full.stop_time, "gauss-seidel")
        R["loop_rows_s"].append(us_rows * 1e-6 * round(full.stop_time / full.step))
        # the loop alone: the faster of the two sinks in this repeat (the ratio's denominator)
        R["loop_s"].append(min(R["loop_blocks_s"][-1], R["loop_rows_s"][-1]))
        c0 = cpu()
        _, wall, _ = bench_run_scenario(full, full.stop_time)
        R["run_cpu_s"].append(cpu() - c0)
        R["run_s"].append(wall)
        c0 = cpu()
        with repr_text_only():
            _, wall, _ = bench_run_scenario(full, full.stop_time)
        R["run_py_cpu_s"].append(cpu() - c0)
        R["run_py_s"].append(wall)
        chunks, cols = _chunks_of(full)
        R["format_s"].append(_time_csv_text(chunks, cols))
        with repr_text_only():
            R["format_py_s"].append(_time_csv_text(chunks, cols))
    med = {k: statistics.median(v) for k, v in R.items()}
    med["ratios"] = [r / lp for r, lp in zip(R["run_s"], R["loop_s"])]
    med["ratio"] = statistics.median(med["ratios"])
    med["min_ratio"] = min(R["run_s"]) / min(R["loop_s"])   # least disturbed of each: robust to bursts of load
    med["py_ratios"] = [r / lp for r, lp in zip(R["run_py_s"], R["loop_s"])]
    med["py_ratio"] = statistics.median(med["py_ratios"])
    med["cpu_ratio"] = statistics.median(r / m for r, m in zip(R["run_cpu_s"], R["master_cpu_s"]))
    med["py_cpu_ratio"] = statistics.median(r / m for r, m in zip(R["run_py_cpu_s"], R["master_cpu_s"]))
    med["stop_time"] = full.stop_time
    med["formatter"] = "orjson + layout fix" if csvtext.formatter() is not None else "Python repr (no C compiler)"
    return med


# what run_scenario does besides stepping: (module, attribute, label); CPU seconds of each
E2E_PARTS = [("quadrotor_cosim.system.engine.execution", "resolve", "resolve (FMU freshness check, descriptions)"),
             ("quadrotor_cosim.system.engine.master", "Master.instantiate", "instantiate the FMUs"),
             ("quadrotor_cosim.system.engine.master", "Master.initialise", "initialise"),
             ("quadrotor_cosim.system.engine.execution", "write_manifest", "manifest.json (hashes, versions, git)"),
             ("quadrotor_cosim.system.engine.execution", "column_units", "column units"),
             ("quadrotor_cosim.system.engine.results", "CsvStream.__call__", "CSV: rows taken in one by one (the flushes included)"),
             ("quadrotor_cosim.system.engine.results", "CsvStream.block", "CSV: row blocks taken in as doubles (the flushes included)"),
             ("quadrotor_cosim.system.engine.csvtext", "text", "CSV text of the rows (in the flushes)"),
             ("quadrotor_cosim.system.engine.csvtext", "repr_text", "CSV text by repr (the fallback: no C compiler, a NaN)"),
             ("quadrotor_cosim.system.engine.results", "CsvStream.close", "CSV close and rename (last chunk included)"),
             ("quadrotor_cosim.system.quadrotor.metrics", "StreamingMetrics.__call__", "metrics: rows taken in one by one"),
             ("quadrotor_cosim.system.quadrotor.metrics", "StreamingMetrics.block", "metrics: row blocks taken in (numpy sums included)"),
             ("quadrotor_cosim.system.quadrotor.metrics", "StreamingMetrics.result", "metrics: result"),
             ("quadrotor_cosim.system.engine.execution", "write_json", "metrics.json")]


def end_to_end_parts(scen) -> list[tuple[str, float]]:
    """CPU seconds of each part of one run_scenario (no plots) of the full scenario, timed by
    wrapping the functions (E2E_PARTS) for that run only; and the whole run's CPU seconds."""
    import importlib
    full = load_scenario(scen)
    spent, saved = defaultdict(float), []
    for mod_name, attr, label in E2E_PARTS:
        owner = importlib.import_module(mod_name)
        *path, name = attr.split(".")
        for p in path:
            owner = getattr(owner, p)
        f = getattr(owner, name)
        saved.append((owner, name, f))

        def timed(*a, _f=f, _label=label, **k):
            c0 = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                spent[_label] += time.process_time() - c0
        setattr(owner, name, timed)
    try:
        c0 = time.process_time()
        bench_run_scenario(full, full.stop_time)
        whole = time.process_time() - c0
    finally:
        for owner, name, f in saved:
            setattr(owner, name, f)
    return [(label, spent[label]) for _, _, label in E2E_PARTS] + [("run_scenario, whole", whole)]


def repr_text_only():
    """``with repr_text_only():`` the CSV text by its fallback, repr (as without a C compiler)."""
    from unittest import mock
    from quadrotor_cosim.system.engine import csvtext
    return mock.patch.object(csvtext, "formatter", lambda: None)


class _Chunks:
    """Block sink keeping the rows as CsvStream flushes them: chunks of at least 2000 rows of
    doubles, made of the stepping loop's blocks."""

    def __init__(self, width):
        self.width, self.chunks = width, [array("d")]

    def __call__(self, row):   # the Python loop's rows (no compiler)
        self.block(array("d", row).tobytes())

    def block(self, data):
        self.chunks[-1].frombytes(data)
        if len(self.chunks[-1]) >= 2000 * self.width:
            self.chunks.append(array("d"))


def _chunks_of(sc) -> tuple[list, int]:
    """The rows of one run as the CSV stream's chunks of doubles, and the row width."""
    m = resolve(sc).master()
    sink = _Chunks(1 + len(m.record_names))
    m.run(sc.stop_time, sink)
    return [c for c in sink.chunks if len(c)], sink.width


def _time_csv_text(chunks, cols) -> float:
    """Seconds csvtext.text takes for the chunks of one run (the CSV's text)."""
    from quadrotor_cosim.system.engine import csvtext
    t0 = pc()
    for c in chunks:
        csvtext.text(c, cols)
    return pc() - t0


def end_to_end_lines(e: dict) -> list[str]:
    return ["| run | wall s (median) | sim s / wall s |", "|---|---:|---:|",
            f"| stepping loop alone (master.run, null sink taking blocks as run_scenario's does) | "
            f"{e['loop_blocks_s']:.2f} | {e['stop_time'] / e['loop_blocks_s']:.0f} |",
            f"| stepping loop alone, rows one by one as lists to a null sink | {e['loop_rows_s']:.2f} | "
            f"{e['stop_time'] / e['loop_rows_s']:.0f} |",
            f"| master.run, null sink, incl. instantiation and initialisation | {e['master_s']:.2f} | "
            f"{e['stop_time'] / e['master_s']:.0f} |",
            f"| run_scenario without plots (CSV, metrics, manifest, units, setup) | {e['run_s']:.2f} | "
            f"{e['stop_time'] / e['run_s']:.0f} |",
            f"| the same, CSV text by Python's repr (the formatter before) | {e['run_py_s']:.2f} | "
            f"{e['stop_time'] / e['run_py_s']:.0f} |",
            f"| formatting the CSV rows alone, {e['formatter']} | {e['format_s']:.3f} | |",
            f"| formatting the CSV rows alone, Python repr | {e['format_py_s']:.3f} | |",
            "",
            f"run_scenario / stepping loop (the faster of its two rows in each repeat): {e['ratio']:.2f} "
            f"(median of the per-repeat ratios "
            f"{', '.join(f'{r:.2f}' for r in e['ratios'])}; target 1.3, issue 16; ratio of the minima "
            f"{e['min_ratio']:.2f}); CSV text by "
            f"Python's repr: {e['py_ratio']:.2f} ({', '.join(f'{r:.2f}' for r in e['py_ratios'])})  ",
            f"CPU time of this process, run_scenario / master.run incl. setup: {e['cpu_ratio']:.2f} "
            f"({e['run_cpu_s']:.2f} / {e['master_cpu_s']:.2f} s; less sensitive to other processes' load); "
            f"CSV text by Python's repr: {e['py_cpu_ratio']:.2f} "
            f"({e['run_py_cpu_s']:.2f} s)"]


def layer_main(scen: Path, stop: float, reps: int) -> int:
    """Our FMI layer against pythonfmu 0.7.0's binary, alternated in one process (--layer)."""
    load0 = os.getloadavg()[0]
    sc = _scenario(scen, stop)
    tmp = tempfile.mkdtemp(prefix="qcosim_bench_layer_")
    sc_pf = _scenario(scen, stop, components=pythonfmu_binary_variants(sc, tmp))
    R = defaultdict(list)
    for r in range(reps):
        R["a"].append(bench_floor(sc, stop)[0])
        ours = bench_master(sc, stop, "gauss-seidel")[0]
        pf = bench_master(sc_pf, stop, "gauss-seidel")[0]
        R["b"].append(ours)
        R["b_pf"].append(pf)
        R["ratio"].append(pf / ours)
    plant = next(c.fmu for c in resolve(sc).components if c.name == "plant")
    plant_pf = next(c.fmu for c in resolve(sc_pf).components if c.name == "plant")
    costs = [(layer_call_cost(plant), layer_call_cost(plant_pf)) for _ in range(3)]
    lo = [min(c[0][i] for c in costs) for i in range(4)]
    lp = [min(c[1][i] for c in costs) for i in range(4)]
    med = {k: statistics.median(v) for k, v in R.items()}
    mn = {k: min(v) for k, v in R.items()}
    print(f"FMI layer comparison: {scen.name}, {stop:g} s, {reps} alternated repeats, "
          f"load average (1 min) before / after {load0:.2f} / {os.getloadavg()[0]:.2f}")
    print(f"(a) floor          µs/step median {med['a']:.1f}  min {mn['a']:.1f}")
    print(f"(b) our layer      µs/step median {med['b']:.1f}  min {mn['b']:.1f}  ratio to (a) {med['b'] / med['a']:.2f}"
          f" (minima {mn['b'] / mn['a']:.2f})")
    print(f"(b') pythonfmu's   µs/step median {med['b_pf']:.1f}  min {mn['b_pf']:.1f}  ratio to (a) "
          f"{med['b_pf'] / med['a']:.2f} (minima {mn['b_pf'] / mn['a']:.2f})")
    print(f"(b') / (b) within each repeat: median {med['ratio']:.3f} (min {min(R['ratio']):.3f}, max "
          f"{max(R['ratio']):.3f}); ratio of the minima {mn['b_pf'] / mn['b']:.3f}")
    print(f"raw calls into the Python plant: getReal(12) ours {lo[0]:.2f} / pythonfmu's {lp[0]:.2f} µs, "
          f"setReal(4) {lo[1]:.2f} / {lp[1]:.2f} µs; the Python get_real / set_real alone {lo[2]:.2f} / {lo[3]:.2f} µs "
          "(pythonfmu's binary calls them; ours does their work in C)")
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/bench.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help="scenario TOML (default: scenarios/default.toml)")
    ap.add_argument("--stop-time", type=float, default=None, help="simulated seconds per measurement (default 10, smoke 1)")
    ap.add_argument("--repeat", type=int, default=None, help="interleaved repeats, median reported (default 5, smoke 1)")
    ap.add_argument("--smoke", action="store_true", help="quick check: 1 s, 1 repeat, results.md not written")
    ap.add_argument("--long", action="store_true", help="also a one-hour simulated run: peak RSS")
    ap.add_argument("--long-time", type=float, default=3600.0, help="simulated seconds of --long (default 3600)")
    ap.add_argument("--results", help="Markdown output (default benchmarks/results.md; none with --smoke)")
    ap.add_argument("--end-to-end", action="store_true",
                    help="only run_scenario against the stepping loop on the full scenario (prints, writes nothing)")
    ap.add_argument("--layer", action="store_true",
                    help="only the FMI-layer comparison: (a), (b) and (b') alternated --repeat times "
                         "(default 15) and the per-call costs (prints, writes nothing)")
    args = ap.parse_args(argv)
    if args.layer:
        return layer_main(Path(args.scenario), args.stop_time or 5.0, args.repeat or 15)
    if args.end_to_end:
        load0 = os.getloadavg()[0]
        e = bench_end_to_end(Path(args.scenario), args.repeat or 3)
        print("\n".join(end_to_end_lines(e)))
        print("\nCPU seconds of the parts of one more run_scenario (functions wrapped for that run):\n")
        print("| part | CPU s |\n|---|---:|")
        for label, sec in end_to_end_parts(Path(args.scenario)):
            print(f"| {label} | {sec:.3f} |")
        print(f"load average (1 min) before / after: {load0:.2f} / {os.getloadavg()[0]:.2f}")
        return 0
    stop = args.stop_time or (1.0 if args.smoke else 10.0)
    reps = args.repeat or (1 if args.smoke else 5)
    scen = Path(args.scenario)
    sc = _scenario(scen, stop)
    sc_jac = _scenario(scen, stop, algorithm="jacobi")
    sc_iso = _scenario(scen, stop)
    sc_iso.isolate_all = True   # as run.py --isolate
    cmd = "python benchmarks/bench.py " + " ".join(argv if argv is not None else sys.argv[1:])
    info = machine()
    load0 = os.getloadavg()[0]
    print(f"# benchmark: {scen.name}, {stop:g} s simulated, {round(stop / sc.step)} steps of {sc.step:g} s, "
          f"{reps} repeat(s)", file=sys.stderr)

    tmp = tempfile.mkdtemp(prefix="qcosim_bench_")
    notes = []
    ssp = _ssp(sc, tmp)
    c_fmu, c_msg = build_c_plant(tmp)
    sc_c = _scenario(scen, stop, components={"plant": {"fmu": str(c_fmu)}}) if c_fmu else None
    if c_msg:
        notes.append(f"(e) skipped: {c_msg}")
    sc_pf = _scenario(scen, stop, components=pythonfmu_binary_variants(sc, tmp))
    pf_check = None
    sc_nat = native_scenario(scen, stop)
    sc_nat_jac = native_scenario(scen, stop, algorithm="jacobi")
    native_check = None
    tmp_nat = tempfile.mkdtemp(prefix="qcosim_bench_native_")
    ssp_nat = _ssp(sc_nat, tmp_nat)
    R = defaultdict(list)
    check = None
    container_nat = None
    for r in range(reps):
        us, last_floor = bench_floor(sc, stop)
        R["a"].append(us)
        us, last_shells = bench_floor(sc, stop, as_shells=True)
        R["a_shells"].append(us)
        us, total, last_gs = bench_master(sc, stop, "gauss-seidel")
        R["b_gs"].append(us)
        R["b_gs_total"].append(total)
        if check is None:
            common = [k for k in last_floor if k in last_gs]
            bad = [k for k in common if last_floor[k] != last_gs[k] or last_shells[k] != last_gs[k]]
            check = (len(common), bad)
        us, total, _ = bench_master(sc, stop, "gauss-seidel", loop="python")
        R["b_gs_py"].append(us)
        us, total, last_pf = bench_master(sc_pf, stop, "gauss-seidel")
        R["b_pf"].append(us)
        R["ratio_pf_b"].append(us / R["b_gs"][-1])   # the same repeat: both under the same load
        if pf_check is None:
            pf_check = [k for k in last_gs if last_gs[k] != last_pf.get(k)]
        us, total, _ = bench_master(sc_jac, stop, "jacobi")
        R["b_j"].append(us)
        us, wall, _ = bench_run_scenario(sc, stop)
        R["b_run"].append(us)
        R["b_run_wall"].append(wall)
        try:
            us, n_fmpy, wall = bench_fmpy(ssp, stop, sc.step)
            R["c"].append(us)
            R["c_steps"].append(n_fmpy)
        except Exception as e:
            if r == 0:
                notes.append(f"(c) failed: {type(e).__name__}: {e}")
        try:
            us, wall = bench_libcosim(ssp, stop, sc.step)
            R["d"].append(us)
        except Exception as e:
            if r == 0:
                notes.append(f"(d) failed: {type(e).__name__}: {e}")
        if sc_c is not None:
            us, total, _ = bench_master(sc_c, stop, "gauss-seidel")
            R["e"].append(us)
        us, total, last_nat = bench_master(sc_nat, stop, "gauss-seidel")
        R["f_gs"].append(us)
        R["ratio_b_f"].append(R["b_gs"][-1] / us)   # the same repeat: both under the same load
        if native_check is None:
            native_check = [k for k in last_gs if last_gs[k] != last_nat.get(k)]
        us, total, _ = bench_master(sc_nat, stop, "gauss-seidel", loop="python")
        R["f_gs_py"].append(us)
        us, total, _ = bench_master(sc_nat_jac, stop, "jacobi")
        R["f_j"].append(us)
        try:
            us, wall = bench_libcosim(ssp_nat, stop, sc.step)
            R["g"].append(us)
        except Exception as e:
            if r == 0:
                notes.append(f"(g) failed: {type(e).__name__}: {e}")
        try:
            us, n_fmpy, wall = bench_fmpy(ssp_nat, stop, sc.step)
            R["h"].append(us)
        except Exception as e:
            if r == 0:
                notes.append(f"(h) failed: {type(e).__name__}: {e}")
        try:
            from quadrotor_cosim.system.engine.interop import parameter_set_name
            R["j"].append(bench_ecos(ssp_nat, stop, sc.step, parameter_set_name(sc_nat)))
        except Exception as e:
            if r == 0:
                notes.append(f"(j) failed: {type(e).__name__}: {e}")
        try:
            if container_nat is None:
                container_nat = build_native_container(sc_nat, tmp_nat)
            R["k"].append(bench_container(container_nat, stop, sc.step))
        except Exception as e:
            if r == 0:
                notes.append(f"(k) failed: {type(e).__name__}: {e}")
        us, total, last_iso = bench_master(sc_iso, stop, "gauss-seidel")
        R["i"].append(us)
        if r == 0 and last_iso != last_gs:
            notes.append("(i) MISMATCH: the isolated run's last values differ from (b)'s")
        print(f"  repeat {r + 1}/{reps} done", file=sys.stderr)
    med = {k: statistics.median(v) for k, v in R.items() if v}
    mins = {k: min(v) for k, v in R.items() if v}
    from quadrotor_cosim.benchmarks.floor import FloorLoop
    calls, parts, calls_nat, calls_pf = {}, {}, {}, {}
    for r in range(reps):   # hot-spot tables: minimum over the repeats (least disturbed)
        for table, scn in ((calls, sc), (calls_pf, sc_pf), (calls_nat, sc_nat)):
            c_r, order = bench_calls(scn, stop)
            for comp, d in c_r.items():
                for kind, v in d.items():
                    old_v = table.setdefault(comp, {}).get(kind)
                    if old_v is None or v[1] < old_v[1]:
                        table[comp][kind] = v
        el, n, _, p_r = FloorLoop(sc).run(stop, timed_parts=True)
        for k, v in p_r.items():
            parts[k] = min(parts.get(k, float("inf")), v / n * 1e6)

    from quadrotor_cosim.system.build.library import ensure_built
    call_get, call_step = min(ctypes_call_cost(ensure_built(["TrajectoryC"])["TrajectoryC"]) for _ in range(reps))
    plant_ours = next(c.fmu for c in resolve(sc).components if c.name == "plant")
    plant_pf = resolve(sc_pf).components
    plant_pf = next(c.fmu for c in plant_pf if c.name == "plant")
    layer_costs = []
    for _ in range(reps):   # interleaved: ours, pythonfmu's, per repeat
        layer_costs.append((layer_call_cost(plant_ours), layer_call_cost(plant_pf)))
    lc_ours = tuple(min(x[0][i] for x in layer_costs) for i in range(4))
    lc_pf = tuple(min(x[1][i] for x in layer_costs) for i in range(4))

    # one-core real-time figure on the full default scenario (stepping, and end to end)
    full = load_scenario(scen)
    rtf_rows = []
    if not args.smoke:
        us_full, total_full, _ = bench_master(full, full.stop_time, "gauss-seidel")
        us_run, wall_run, _ = bench_run_scenario(full, full.stop_time)
        rtf_rows = [(f"master.run, {full.stop_time:g} s, null sink", total_full, full.stop_time / total_full),
                    (f"run_scenario, {full.stop_time:g} s (CSV + metrics)", wall_run, full.stop_time / wall_run)]

    long = None
    if args.long:
        print(f"  long run: {args.long_time:g} s simulated ...", file=sys.stderr)
        long = rss_profile(scen, args.long_time, sample_every=args.long_time / 12)

    # ------------------------------------------------------------------ table
    a = med["a"]
    L = []
    L.append(f"# Benchmark: {scen.name} ({scen.relative_to(ROOT) if scen.is_absolute() and ROOT in scen.parents else scen})")
    L.append("")
    L.append(f"Command: `{cmd.strip()}`  ")
    L.append(f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  ")
    L.append(f"Machine: nproc {info['nproc']}, {info['cpu']}, Python {info['python']}, fmpy {info['fmpy']}, "
             f"{info['platform']}  ")
    L.append(f"Run: {stop:g} s simulated at {sc.step:g} s ({round(stop / sc.step)} steps), median of {reps} "
             f"interleaved repeat(s), one process, one core.")
    L.append("")
    L.append(f"Load average (1 min) before / after: {load0:.2f} / {os.getloadavg()[0]:.2f} "
             "(the machine is shared; other processes' load inflates every figure).")
    L.append("")
    L.append("| variant | µs / step (median) | min | ratio to (a) | sim s / wall s |")
    L.append("|---|---:|---:|---:|---:|")

    def row(label, key):
        v = med.get(key)
        if v is None:
            L.append(f"| {label} | - | - | - | - |")
            return
        L.append(f"| {label} | {fmt(v)} | {fmt(mins[key])} | {v / a:.2f} | {sc.step / (v * 1e-6):,.0f} |")
    row("(a) floor: model cores in one Python loop, no FMI", "a")
    row("(a') floor redoing what the FMU shells redid in doStep before their caches (measure, posterior)", "a_shells")
    row("(b) our master, Gauss-Seidel (null sink)", "b_gs")
    row('(b) the same, the Python stepping loop (loop="python")', "b_gs_py")
    row("(b') our master, Gauss-Seidel, Python FMUs with pythonfmu 0.7.0's binary (null sink)", "b_pf")
    row("(b) our master, Jacobi (null sink)", "b_j")
    row("(b) run_scenario, Gauss-Seidel (CSV + metrics, incl. setup)", "b_run")
    row("(c) fmpy simulate_ssp (Jacobi, per-variable calls)", "c")
    row("(d) libcosim simulate_until (Jacobi, no observer)", "d")
    row("(e) our master, Gauss-Seidel, C plant (null sink)", "e")
    row("(f) our master, Gauss-Seidel, every block native (null sink)", "f_gs")
    row('(f) the same, the Python stepping loop (loop="python")', "f_gs_py")
    row("(f) our master, Jacobi, every block native (null sink)", "f_j")
    row("(g) libcosim simulate_until, every block native (Jacobi, no observer)", "g")
    row("(h) fmpy simulate_ssp, every block native (Jacobi, per-variable calls)", "h")
    row("(j) ECOS (ecospy), every block native (step(n) in one call, no observer)", "j")
    row("(k) fmpy's container FMU, every block native (one doStep per step from Python)", "k")
    L.append("")
    from quadrotor_cosim.system.engine import cloop
    L.append(f"Stepping loop: {'C (system/engine/cloop.py)' if cloop.RUNS['c'] else 'Python (no C loop here)'}; "
             "rows marked 'Python stepping loop' run the reference loop in the same repeats.  ")
    L.append(f"All-Python (b) over the no-FMI floor (a): {med['b_gs'] / a:.2f}x, minima {mins['b_gs'] / mins['a']:.2f}x "
             f"(target at most 2.0x); with the Python stepping loop {med['b_gs_py'] / a:.2f}x; "
             f"with pythonfmu's binary (b') {med['b_pf'] / a:.2f}x.  ")
    if "ratio_pf_b" in med:
        L.append(f"pythonfmu's binary (b') over our FMI layer (b), Gauss-Seidel, ratio within each repeat: "
                 f"median {med['ratio_pf_b']:.2f}x (repeats: {', '.join(f'{x:.2f}' for x in R['ratio_pf_b'])}); "
                 f"last step's {len(last_gs)} recorded values "
                 f"{'bit-identical' if not pf_check else 'DIFFERENT in ' + ', '.join(pf_check[:6])}.  ")
    if "ratio_b_f" in med:
        rb = R["ratio_b_f"]
        L.append(f"All-Python (b) over all-native (f), Gauss-Seidel, ratio within each repeat: median "
                 f"{med['ratio_b_f']:.2f}x (repeats: {', '.join(f'{x:.2f}' for x in rb)}; target at least 4x).  ")
    if native_check is not None:
        L.append(f"Native check: the last step's {len(last_gs)} recorded values of (f) against (b): "
                 f"{'all bit-identical' if not native_check else 'DIFFERENT in ' + ', '.join(native_check[:6])}.  ")
    row("(i) our master, Gauss-Seidel, every FMU isolated (null sink)", "i")
    L.append("")
    if "i" in med:
        n_fmus = len(resolve(sc).components)
        L.append(f"Isolation cost: (i) - (b) = {fmt(med['i'] - med['b_gs'])} µs per step for {n_fmus} isolated "
                 f"FMUs ({fmt((med['i'] - med['b_gs']) / n_fmus)} µs per FMU and step; minima: "
                 f"{fmt(mins['i'] - mins['b_gs'])} µs per step; every call is a round trip to another "
                 f"process, so it suffers most from a loaded machine); (i)'s last values "
                 f"{'equal' if not any(n.startswith('(i) MISMATCH') for n in notes) else 'DIFFER from'} (b)'s.  ")
    if check:
        nc, bad = check
        L.append(f"Floor check: {nc} values of the last step of (a) and (a') compared with the master's Gauss-Seidel run, "
                 f"{'all bit-identical' if not bad else 'MISMATCH in ' + ', '.join(bad[:6])}.  ")
    if "c_steps" in med:
        L.append(f"(c) took {int(med['c_steps'])} steps for {stop:g} s (fmpy accumulates `time += step`); "
                 "it ignores the SSD's parameter bindings, so its FMUs run their defaults.  ")
    for nt in notes:
        L.append(f"{nt}  ")
    if not args.smoke:
        L.append("")
        L.append("End to end, full scenario (`--end-to-end` alone runs only this):")
        L.append("")
        L += end_to_end_lines(bench_end_to_end(scen, reps))
    if rtf_rows:
        L.append("")
        L.append("One core, full default scenario:")
        L.append("")
        L.append("| run | wall s | sim s / wall s |")
        L.append("|---|---:|---:|")
        for label, wall, rtf in rtf_rows:
            L.append(f"| {label} | {wall:.2f} | {rtf:.0f} |")
    L.append("")
    L.append("Time per FMI call (Gauss-Seidel, measured around each C call, minimum over the repeats; "
             "includes our FMI layer, components/pyfmu, and the FMU's Python):")
    L.append("")
    L.append("| component | doStep µs/call | setReal calls/step × µs | getReal calls/step × µs | µs / step |")
    L.append("|---|---:|---:|---:|---:|")
    tot = 0.0
    for comp in order:
        d = calls.get(comp, {})
        s = sum(v[2] for v in d.values())
        tot += s

        def cell(kind):
            v = d.get(kind)
            return "-" if v is None else f"{v[0]:.0f} × {v[1]:.1f}"
        ds = d.get("do_step")
        L.append(f"| {comp} | {fmt(ds[1]) if ds else '-'} | {cell('set_real')} | {cell('get_real')} | {fmt(s)} |")
    L.append(f"| all FMI calls | | | | {fmt(tot)} |")
    L.append("")
    L.append("Our FMI layer against pythonfmu 0.7.0's binary in the same FMUs (b'), µs per step of each "
             "call kind (calls per step × µs per call: ours / pythonfmu's):")
    L.append("")
    L.append("| component | doStep µs | setReal | getReal | µs / step ours | µs / step pythonfmu | pythonfmu / ours |")
    L.append("|---|---:|---:|---:|---:|---:|---:|")
    tot_pf = 0.0
    tot_ours = 0.0
    for comp in order:
        d, e = calls.get(comp, {}), calls_pf.get(comp, {})
        s_o, s_p = sum(v[2] for v in d.values()), sum(v[2] for v in e.values())
        tot_ours += s_o
        tot_pf += s_p

        def pair(kind, d=d, e=e):
            a_, b_ = d.get(kind), e.get(kind)
            if a_ is None or b_ is None:
                return "-"
            return f"{a_[0]:.0f} × {a_[1]:.1f} / {b_[1]:.1f}"
        L.append(f"| {comp} | {pair('do_step')} | {pair('set_real')} | {pair('get_real')} | {fmt(s_o)} | "
                 f"{fmt(s_p)} | {s_p / s_o if s_o else float('nan'):.2f} |")
    L.append(f"| all FMI calls | | | | {fmt(tot_ours)} | {fmt(tot_pf)} | "
             f"{tot_pf / tot_ours if tot_ours else float('nan'):.2f} |")
    L.append("")
    L.append(f"The layer alone (a raw ctypes call into the Python plant FMU that recomputes nothing, fastest "
             f"batch of 100, minimum over the repeats): fmi2GetReal of 12 values {lc_ours[0]:.2f} µs with our "
             f"layer, {lc_pf[0]:.2f} µs with pythonfmu's ({lc_pf[0] / lc_ours[0]:.2f}x); fmi2SetReal of 4 "
             f"values {lc_ours[1]:.2f} µs against {lc_pf[1]:.2f} µs ({lc_pf[1] / lc_ours[1]:.2f}x). Both include "
             f"the ctypes call (about {call_get:.2f} µs into a native FMU, below); pythonfmu's calls the "
             f"shell's Python get_real/set_real ({lc_ours[2]:.2f} / {lc_ours[3]:.2f} µs called directly), ours "
             f"reads and writes the shell's values list in C (docs/python_fmus.md, fast paths): the layers' "
             f"own share is about {lc_ours[0] - call_get:.2f} µs (ours) and "
             f"{lc_pf[0] - lc_ours[2] - call_get:.2f} µs (pythonfmu's) per getReal.")
    L.append("")
    L.append("The same for the all-native system (f) (fmpy's ctypes call included):")
    L.append("")
    L.append("| component | doStep µs/call | setReal calls/step × µs | getReal calls/step × µs | µs / step |")
    L.append("|---|---:|---:|---:|---:|")
    tot_nat = 0.0
    for comp in order:
        d = calls_nat.get(comp, {})
        s_ = sum(v[2] for v in d.values())
        tot_nat += s_
        ds = d.get("do_step")

        def cell_n(kind, d=d):
            v = d.get(kind)
            return "-" if v is None else f"{v[0]:.0f} × {v[1]:.1f}"
        L.append(f"| {comp} | {fmt(ds[1]) if ds else '-'} | {cell_n('set_real')} | {cell_n('get_real')} | {fmt(s_)} |")
    L.append(f"| all FMI calls | | | | {fmt(tot_nat)} |")
    if "f_gs_py" in mins:   # the timed calls go through the Python loop (an instrumented master)
        L.append(f"| Python stepping loop outside the FMI calls: (f) Python loop's minimum minus the calls | | | | "
                 f"{fmt(mins['f_gs_py'] - tot_nat)} |")
    L.append("")
    n_calls = sum(v[0] for d in calls_nat.values() for v in d.values())
    L.append(f"A raw ctypes call from Python into a native FMU, C work near zero (TrajectoryC, fastest "
             f"batch of 100 calls): fmi2GetReal of 12 values {call_get:.2f} µs, fmi2DoStep {call_step:.2f} "
             f"µs. The native system makes {n_calls:.0f} FMI calls per step: about "
             f"{n_calls * (call_get + call_step) / 2:.1f} µs/step is the price of crossing into C from "
             f"Python, the rest of the calls' {fmt(tot_nat)} µs is the models' C work and the timing "
             "wrapper, and the Python loop's own work between the calls (gathering inputs from the value "
             "table, the row, the bounds check) is the line above. The C stepping loop makes neither the "
             f"crossings nor that work: (f) with it, {fmt(mins.get('f_gs', float('nan')))} µs/step at its "
             "minimum, is the models' C work, the row and the null sink.")
    L.append("")
    L.append("Floor, time per model core and step (timed loop, so slightly above (a); minimum over the "
             "repeats):")
    L.append("")
    L.append("| core | µs / step |")
    L.append("|---|---:|")
    names = {"trajectory": "trajectory r(t)", "disturbance": "disturbance d(t), noise w, v",
             "sensor": "sensor measure", "filter": "filter update (posterior)", "controller": "controller compute",
             "plant": "plant RK4 step", "advance": "sensor commit, filter predict, controller advance, noise advance"}
    for k, v in parts.items():
        L.append(f"| {names.get(k, k)} | {fmt(v)} |")
    if long:
        L.append("")
        L.append(f"Long run (`--long`): run_scenario of {args.long_time:g} s simulated ({long['steps']} steps, "
                 f"results.csv {long['csv_mb']:.0f} MB) in a fresh process, {long['wall_s']:.0f} s wall.")
        L.append("")
        L.append("| simulated s | RSS MB |")
        L.append("|---:|---:|")
        for t, m in long["samples"]:
            L.append(f"| {t:g} | {m:.1f} |")
        L.append("")
        st = long.get("stream", {})
        L.append(f"Peak RSS while streaming (before metrics): {st.get('peak_mb', float('nan')):.0f} MB; "
                 f"peak RSS of the whole run including metrics and plots (both stream results.csv): "
                 f"{long['peak_mb']:.0f} MB.")
    text = "\n".join(L) + "\n"
    print(text)
    out = args.results or (None if args.smoke else str(ROOT / "benchmarks" / "results.md"))
    if out:
        Path(out).write_text(text)
        print(f"written: {out}", file=sys.stderr)
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.rmtree(tmp_nat, ignore_errors=True)
    return 0


if __name__ == "__main__":
    rc = main()
    # Leave without interpreter finalisation once the results are written: tearing down the
    # third-party FMU libraries at exit has sporadically aborted ("corrupted double-linked list",
    # docs/reliability.md); exit_process also removes the FMU extraction folders.
    from quadrotor_cosim.system.engine import exit_process
    exit_process(rc)
