"""Our master's rows of benchmarks/bench.py: (a) the floor, the stepping loop with a null sink
((b), (b'), (e), (f), (i): the scenario decides which FMUs), run_scenario whole; the variants
of a system with pythonfmu's binary (b') and with the C plant (e)."""
from __future__ import annotations

import tempfile
from array import array
from pathlib import Path

from quadrotor_cosim.system.project import resolve
from quadrotor_cosim.benchmarks.bench_common import pc
from quadrotor_cosim.benchmarks.floor import FloorLoop


def bench_floor(sc, stop, as_shells=False):
    """(a): µs per step of the model cores in one plain Python loop (floor.py), its last values."""
    el, n, last = FloorLoop(sc).run(stop, as_shells=as_shells)
    return el / n * 1e6, last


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


def build_c_plant(tmp):
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    try:
        return build_native(source("QuadrotorC"), Path(tmp) / "QuadrotorC.fmu"), None
    except Exception as e:
        return None, f"C plant not built: {type(e).__name__}: {str(e).splitlines()[0]}"


