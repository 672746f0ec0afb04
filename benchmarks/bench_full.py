"""The full benchmark of benchmarks/bench.py: every variant, (a) to (k), in each of the repeats
(interleaved, so a burst of load touches all of them), then the per-call and per-core tables, the
raw call costs, the real-time figures, --long and the end-to-end section. What it measured goes
to bench_report.py as one ``Measured``."""
from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from quadrotor_cosim.benchmarks.bench_calls import bench_calls, ctypes_call_cost, layer_call_cost
from quadrotor_cosim.benchmarks.bench_common import machine, native_scenario, scenario, ssp_of
from quadrotor_cosim.benchmarks.bench_end_to_end import bench_end_to_end
from quadrotor_cosim.benchmarks.bench_long import rss_profile
from quadrotor_cosim.benchmarks.bench_others import (bench_container, bench_ecos, bench_fmpy, bench_libcosim,
                                                     build_native_container)
from quadrotor_cosim.benchmarks.bench_ours import (bench_floor, bench_master, bench_run_scenario, build_c_plant,
                                                   pythonfmu_binary_variants)
from quadrotor_cosim.benchmarks.floor import FloorLoop
from quadrotor_cosim.system.engine.interop import parameter_set_name
from quadrotor_cosim.system.project import load_scenario, resolve


@dataclass
class Systems:
    """The scenarios and files the variants run: the scenario as it is (sc), with Jacobi, every
    FMU isolated, the C plant (None if it could not be built), pythonfmu's binary, every block
    native (Gauss-Seidel, Jacobi); the .ssp of the Python and the native system."""
    scen: Path
    stop: float
    sc: object
    notes: list
    tmp: str = field(default_factory=lambda: tempfile.mkdtemp(prefix="qcosim_bench_"))
    tmp_nat: str = field(default_factory=lambda: tempfile.mkdtemp(prefix="qcosim_bench_native_"))
    container: Optional[Path] = None

    def __post_init__(self):
        scen, stop = self.scen, self.stop
        self.sc_jac = scenario(scen, stop, algorithm="jacobi")
        self.sc_iso = scenario(scen, stop)
        self.sc_iso.isolate_all = True   # as run.py --isolate
        self.ssp = ssp_of(self.sc, self.tmp)
        c_fmu, c_msg = build_c_plant(self.tmp)
        self.sc_c = scenario(scen, stop, components={"plant": {"fmu": str(c_fmu)}}) if c_fmu else None
        if c_msg:
            self.notes.append(f"(e) skipped: {c_msg}")
        self.sc_pf = scenario(scen, stop, components=pythonfmu_binary_variants(self.sc, self.tmp))
        self.sc_nat = native_scenario(scen, stop)
        self.sc_nat_jac = native_scenario(scen, stop, algorithm="jacobi")
        self.ssp_nat = ssp_of(self.sc_nat, self.tmp_nat)

    def container_fmu(self) -> Path:
        """The native system as one fmpy container FMU, built on first use."""
        if self.container is None:
            self.container = build_native_container(self.sc_nat, self.tmp_nat)
        return self.container


@dataclass
class Measured:
    """What the full benchmark measured: everything results.md shows."""
    scen: Path
    stop: float
    reps: int
    cmd: str
    sc: object
    info: dict
    load0: float
    R: dict
    notes: list
    checks: dict                  # floor, pythonfmu-binary and native checks, the last (b) row
    med: dict = field(default_factory=dict)
    mins: dict = field(default_factory=dict)
    calls: dict = field(default_factory=dict)       # per FMU and call kind: (calls per step, µs per call, µs per step)
    calls_pf: dict = field(default_factory=dict)
    calls_nat: dict = field(default_factory=dict)
    order: list = field(default_factory=list)
    parts: dict = field(default_factory=dict)       # the floor's µs per model core and step
    call_get: float = 0.0
    call_step: float = 0.0
    lc_ours: tuple = ()
    lc_pf: tuple = ()
    rtf_rows: list = field(default_factory=list)
    long: Optional[dict] = None
    long_time: Optional[float] = None
    e2e: Optional[dict] = None
    date: str = ""                # when the tables are complete but the end-to-end section
    load1: float = 0.0            # the load average then


def _attempt(notes: list, first: bool, label: str, fn):
    """``fn()``, or None if it raises (noted in the first repeat): a third-party master that is
    missing or fails leaves its row empty, not the benchmark."""
    try:
        return fn()
    except Exception as e:
        if first:
            notes.append(f"({label}) failed: {type(e).__name__}: {e}")
        return None


def _python_system(s: Systems, R: dict, checks: dict) -> None:
    """(a), (a'), (b) Gauss-Seidel with both loops, (b'), (b) Jacobi, run_scenario."""
    sc, stop = s.sc, s.stop
    us, last_floor = bench_floor(sc, stop)
    R["a"].append(us)
    us, last_shells = bench_floor(sc, stop, as_shells=True)
    R["a_shells"].append(us)
    us, total, last_gs = bench_master(sc, stop, "gauss-seidel")
    R["b_gs"].append(us)
    R["b_gs_total"].append(total)
    checks["last_gs"] = last_gs
    if "floor" not in checks:
        common = [k for k in last_floor if k in last_gs]
        bad = [k for k in common if last_floor[k] != last_gs[k] or last_shells[k] != last_gs[k]]
        checks["floor"] = (len(common), bad)
    us, total, _ = bench_master(sc, stop, "gauss-seidel", loop="python")
    R["b_gs_py"].append(us)
    us, total, last_pf = bench_master(s.sc_pf, stop, "gauss-seidel")
    R["b_pf"].append(us)
    R["ratio_pf_b"].append(us / R["b_gs"][-1])   # the same repeat: both under the same load
    if "pf" not in checks:
        checks["pf"] = [k for k in last_gs if last_gs[k] != last_pf.get(k)]
    us, total, _ = bench_master(s.sc_jac, stop, "jacobi")
    R["b_j"].append(us)
    us, wall, _ = bench_run_scenario(sc, stop)
    R["b_run"].append(us)
    R["b_run_wall"].append(wall)


def _third_party_python(s: Systems, R: dict, first: bool) -> None:
    """(c) fmpy and (d) libcosim on the Python system's .ssp."""
    res = _attempt(s.notes, first, "c", lambda: bench_fmpy(s.ssp, s.stop, s.sc.step))
    if res is not None:
        R["c"].append(res[0])
        R["c_steps"].append(res[1])
    res = _attempt(s.notes, first, "d", lambda: bench_libcosim(s.ssp, s.stop, s.sc.step))
    if res is not None:
        R["d"].append(res[0])


def _native_system(s: Systems, R: dict, checks: dict) -> None:
    """(e) the C plant, (f) every block native: Gauss-Seidel with both loops, Jacobi."""
    stop = s.stop
    if s.sc_c is not None:
        us, total, _ = bench_master(s.sc_c, stop, "gauss-seidel")
        R["e"].append(us)
    us, total, last_nat = bench_master(s.sc_nat, stop, "gauss-seidel")
    R["f_gs"].append(us)
    R["ratio_b_f"].append(R["b_gs"][-1] / us)   # the same repeat: both under the same load
    if "native" not in checks:
        checks["native"] = [k for k in checks["last_gs"] if checks["last_gs"][k] != last_nat.get(k)]
    us, total, _ = bench_master(s.sc_nat, stop, "gauss-seidel", loop="python")
    R["f_gs_py"].append(us)
    us, total, _ = bench_master(s.sc_nat_jac, stop, "jacobi")
    R["f_j"].append(us)


def _third_party_native(s: Systems, R: dict, first: bool) -> None:
    """(g) libcosim, (h) fmpy, (j) ECOS on the native system's .ssp, (k) its container FMU."""
    step = s.sc.step
    for key, fn in (("g", lambda: bench_libcosim(s.ssp_nat, s.stop, step)[0]),
                    ("h", lambda: bench_fmpy(s.ssp_nat, s.stop, step)[0]),
                    ("j", lambda: bench_ecos(s.ssp_nat, s.stop, step, parameter_set_name(s.sc_nat))),
                    ("k", lambda: bench_container(s.container_fmu(), s.stop, step))):
        us = _attempt(s.notes, first, key, fn)
        if us is not None:
            R[key].append(us)


def repeats(s: Systems, reps: int) -> tuple[dict, dict]:
    """Every variant once per repeat, in a fixed order; the series and the checks."""
    R, checks = defaultdict(list), {}
    for r in range(reps):
        _python_system(s, R, checks)
        _third_party_python(s, R, r == 0)
        _native_system(s, R, checks)
        _third_party_native(s, R, r == 0)
        us, total, last_iso = bench_master(s.sc_iso, s.stop, "gauss-seidel")
        R["i"].append(us)
        if r == 0 and last_iso != checks["last_gs"]:
            s.notes.append("(i) MISMATCH: the isolated run's last values differ from (b)'s")
        print(f"  repeat {r + 1}/{reps} done", file=sys.stderr)
    return R, checks


def hot_spots(s: Systems, reps: int, m: Measured) -> None:
    """The per-call tables of the Python, pythonfmu-binary and native systems and the floor's
    per-core table: minimum over the repeats (the least disturbed)."""
    for _ in range(reps):
        for table, scn in ((m.calls, s.sc), (m.calls_pf, s.sc_pf), (m.calls_nat, s.sc_nat)):
            c_r, m.order = bench_calls(scn, s.stop)
            for comp, d in c_r.items():
                for kind, v in d.items():
                    old_v = table.setdefault(comp, {}).get(kind)
                    if old_v is None or v[1] < old_v[1]:
                        table[comp][kind] = v
        el, n, _, p_r = FloorLoop(s.sc).run(s.stop, timed_parts=True)
        for k, v in p_r.items():
            m.parts[k] = min(m.parts.get(k, float("inf")), v / n * 1e6)


def call_costs(s: Systems, reps: int, m: Measured) -> None:
    """A raw ctypes call into a native FMU; raw calls into the Python plant with our layer and
    with pythonfmu's binary, interleaved per repeat."""
    from quadrotor_cosim.system.build.library import ensure_built
    m.call_get, m.call_step = min(ctypes_call_cost(ensure_built(["TrajectoryC"])["TrajectoryC"]) for _ in range(reps))
    plant_ours = next(c.fmu for c in resolve(s.sc).components if c.name == "plant")
    plant_pf = next(c.fmu for c in resolve(s.sc_pf).components if c.name == "plant")
    layer_costs = []
    for _ in range(reps):   # interleaved: ours, pythonfmu's, per repeat
        layer_costs.append((layer_call_cost(plant_ours), layer_call_cost(plant_pf)))
    m.lc_ours = tuple(min(x[0][i] for x in layer_costs) for i in range(4))
    m.lc_pf = tuple(min(x[1][i] for x in layer_costs) for i in range(4))


def real_time_rows(scen: Path) -> list:
    """One-core real-time figures on the full scenario (stepping, and end to end)."""
    full = load_scenario(scen)
    us_full, total_full, _ = bench_master(full, full.stop_time, "gauss-seidel")
    us_run, wall_run, _ = bench_run_scenario(full, full.stop_time)
    return [(f"master.run, {full.stop_time:g} s, null sink", total_full, full.stop_time / total_full),
            (f"run_scenario, {full.stop_time:g} s (CSV + metrics)", wall_run, full.stop_time / wall_run)]


def run(scen: Path, stop: float, reps: int, smoke: bool, long_time: Optional[float], cmd: str) -> Measured:
    """The whole benchmark (``long_time``: also --long's run); its temporary folders are removed."""
    import shutil
    sc = scenario(scen, stop)
    info = machine()
    load0 = os.getloadavg()[0]
    print(f"# benchmark: {scen.name}, {stop:g} s simulated, {round(stop / sc.step)} steps of {sc.step:g} s, "
          f"{reps} repeat(s)", file=sys.stderr)
    s = Systems(scen, stop, sc, notes=[])
    try:
        R, checks = repeats(s, reps)
        m = Measured(scen, stop, reps, cmd, sc, info, load0, R, s.notes, checks)
        m.med = {k: statistics.median(v) for k, v in R.items() if v}
        m.mins = {k: min(v) for k, v in R.items() if v}
        hot_spots(s, reps, m)
        call_costs(s, reps, m)
        if not smoke:
            m.rtf_rows = real_time_rows(scen)
        if long_time is not None:
            print(f"  long run: {long_time:g} s simulated ...", file=sys.stderr)
            m.long, m.long_time = rss_profile(scen, long_time, sample_every=long_time / 12), long_time
        m.date, m.load1 = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), os.getloadavg()[0]
        if not smoke:
            m.e2e = bench_end_to_end(scen, reps)
    finally:
        shutil.rmtree(s.tmp, ignore_errors=True)
        shutil.rmtree(s.tmp_nat, ignore_errors=True)
    return m
