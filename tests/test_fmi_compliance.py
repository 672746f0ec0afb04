"""FMI 2.0 calling sequences of a strict master, on every FMU the project builds.

Parametrised over ``ensure_built()`` (every pythonfmu FMU and the C plant) plus the two container
FMUs of ``python -m quadrotor_cosim.system.containers``. Each check drives the FMU through fmpy's FMU2Slave
(tests/helpers.py). The matrix and the measured results are in docs/interoperability.md.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from helpers import Instance, description, unzipped

pytestmark = pytest.mark.fmu

ROOT = Path(__file__).resolve().parents[1]
H = 0.01
CONTAINERS = ("FlightStack", "ClosedLoop")


def _project_names():
    from quadrotor_cosim.system.build.declarations import FMI3_SUFFIX
    from quadrotor_cosim.system.build.declarations import discover
    return sorted(n for n in discover() if not n.endswith(FMI3_SUFFIX))   # FMI 2.0 checks


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from quadrotor_cosim.system.build.library import ensure_built
    built = dict(ensure_built())
    out = tmp_path_factory.mktemp("containers")
    subprocess.run([sys.executable, "-m", "quadrotor_cosim.system.containers", "--out", str(out)], cwd=ROOT, check=True,
                   capture_output=True, timeout=120)
    for name in CONTAINERS:
        built[name] = out / f"{name}.fmu"
        # a nested FMU that fails to instantiate makes fmpy's container runtime abort the
        # process (a Rust todo!()): try each container in a child process first
        code = ("from fmpy import simulate_fmu; "
                f"simulate_fmu({str(built[name])!r}, stop_time=0.02, output_interval=0.01); "
                "print('simulated', flush=True)")
        p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                           timeout=120)
        if "simulated" not in p.stdout:   # an exit-time abort after the run: docs/reliability.md
            BROKEN[name] = f"{name} does not run (exit status {p.returncode}): {p.stderr[-2000:]}"
    return built


BROKEN: dict[str, str] = {}


def _usable(name):
    if name in BROKEN:
        pytest.fail(BROKEN[name])


class Unit:
    """One FMU: model description, input/output value references, its log (tests/helpers.py)."""

    _cache: dict = {}

    def __init__(self, path: Path):
        self.path = Path(path)
        self.md = description(path)
        self.unzip = unzipped(path)
        mv = self.md.modelVariables
        self.inputs = [v.valueReference for v in mv if v.causality == "input" and v.type == "Real"]
        self.outputs = [v.valueReference for v in mv if v.causality == "output" and v.type == "Real"]
        self.messages: list[tuple[str, int, str]] = []

    @classmethod
    def get(cls, path):
        key = str(path)
        if key not in cls._cache:
            cls._cache[key] = cls(path)
        return cls._cache[key]

    def errors(self):
        return [m for m in self.messages if m[1] >= 3]

    def new(self, name="inst", init=True):
        """A fresh instance whose log goes to this Unit's messages (the fmpy slave)."""
        return Instance(self.path, name, init=init, log=self.messages).fmu


def initialize(s, t0=0.0):
    s.setupExperiment(startTime=t0)
    s.enterInitializationMode()
    s.exitInitializationMode()


def signal(unit: Unit, k: int):
    """Deterministic, small, time-varying input values for step k."""
    return [0.05 * math.sin(0.7 * k + 0.37 * j) for j in range(len(unit.inputs))]


def run(unit: Unit, s, k0: int, n: int, h: float = H):
    rows = []
    for k in range(k0, k0 + n):
        if unit.inputs:
            s.setReal(unit.inputs, signal(unit, k))
        s.doStep(k * h, h)
        rows.append(s.getReal(unit.outputs))
    return rows


def same(a, b):
    return all(x == y or (math.isnan(x) and math.isnan(y)) for ra, rb in zip(a, b) for x, y in zip(ra, rb)) \
        and len(a) == len(b)


ALL = _project_names() + list(CONTAINERS)


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL)
def test_validates(fmus, name):
    _usable(name)
    assert validate_fmu(str(fmus[name])) == []


@pytest.mark.parametrize("name", ALL)
def test_capability_flags_are_truthful(fmus, name):
    _usable(name)
    unit = Unit.get(fmus[name])
    cs = unit.md.coSimulation
    s = unit.new()
    try:
        run(unit, s, 0, 3)
        if cs.canGetAndSetFMUstate:
            st = s.getFMUstate()
            s.setFMUstate(st)
            if cs.canSerializeFMUstate:
                data = s.serializeFMUstate(st)
                assert isinstance(data, bytes) and len(data) > 0
                st2 = s.deSerializeFMUstate(data)
                s.setFMUstate(st2)
                s.freeFMUstate(st2)
            s.freeFMUstate(st)
        else:
            assert not cs.canSerializeFMUstate      # serialising needs get/set
            with pytest.raises(Exception):
                s.getFMUstate()                     # declared false: it really does not work
        if cs.canHandleVariableCommunicationStepSize:
            t = 3 * H
            for h in (0.02, 0.005, 0.01, 0.015):
                s.doStep(t, h)
                t += h
                assert all(math.isfinite(x) for x in s.getReal(unit.outputs))
        s.terminate()
    finally:
        s.freeInstance()
    assert not unit.errors(), unit.errors()[-3:]


@pytest.mark.parametrize("name", ALL)
def test_reset_and_reinitialise_gives_a_fresh_run(fmus, name):
    _usable(name)
    unit = Unit.get(fmus[name])
    s = unit.new()
    try:
        first = run(unit, s, 0, 20)
        s.reset()
        initialize(s)
        again = run(unit, s, 0, 20)
        s.terminate()
    finally:
        s.freeInstance()
    assert same(first, again)


@pytest.mark.parametrize("name", ALL)
def test_two_instances_interleaved_are_independent(fmus, name):
    _usable(name)
    if unit_once(fmus[name]):
        pytest.skip("declares canBeInstantiatedOnlyOncePerProcess")
    unit = Unit.get(fmus[name])
    solo = unit.new("solo")
    try:
        ref = run(unit, solo, 0, 25)
        solo.terminate()
    finally:
        solo.freeInstance()
    a, b = unit.new("a"), unit.new("b")
    try:
        ra = run(unit, a, 0, 5)              # a is ahead by 5 steps, then they alternate
        rb = []
        for k in range(20):
            ra += run(unit, a, 5 + k, 1)
            rb += run(unit, b, k, 1)
        rb += run(unit, b, 20, 5)
        a.terminate()
        b.terminate()
    finally:
        a.freeInstance()
        b.freeInstance()
    assert same(ra, ref) and same(rb, ref)


def unit_once(path):
    return bool(description(path).coSimulation.canBeInstantiatedOnlyOncePerProcess)


@pytest.mark.parametrize("name", ALL)
def test_fmu_state_restore_and_replay(fmus, name):
    _usable(name)
    unit = Unit.get(fmus[name])
    if not unit.md.coSimulation.canGetAndSetFMUstate:
        pytest.skip("declares canGetAndSetFMUstate=false (checked in test_capability_flags_are_truthful)")
    s = unit.new()
    try:
        run(unit, s, 0, 10)
        st = s.getFMUstate()
        r1 = run(unit, s, 10, 15)
        s.setFMUstate(st)
        r2 = run(unit, s, 10, 15)
        assert same(r1, r2)
        if unit.md.coSimulation.canSerializeFMUstate:
            data = s.serializeFMUstate(st)
            st2 = s.deSerializeFMUstate(data)
            run(unit, s, 25, 3)                      # move away, then restore the deserialised copy
            s.setFMUstate(st2)
            r3 = run(unit, s, 10, 15)
            assert same(r1, r3)
            s.freeFMUstate(st2)
        # a state taken from one instance restores another instance of the same FMU
        other = unit.new("other")
        try:
            other.setFMUstate(st)
            assert same(r1, run(unit, other, 10, 15))
            other.terminate()
        finally:
            other.freeInstance()
        s.freeFMUstate(st)
        s.terminate()
    finally:
        s.freeInstance()
    assert not unit.errors(), unit.errors()[-3:]


def _open_fds():
    return len(os.listdir("/proc/self/fd"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL)
def test_many_instantiate_free_cycles(fmus, name):
    _usable(name)
    unit = Unit.get(fmus[name])
    cycles = 50 if name not in CONTAINERS else 20
    s = unit.new()               # warm-up: first load of the library and of the Python modules
    run(unit, s, 0, 1)
    s.terminate()
    s.freeInstance()
    before = _open_fds()
    for i in range(cycles):
        s = unit.new(f"c{i}")
        run(unit, s, 0, 2)
        s.terminate()
        s.freeInstance()
    after = _open_fds()
    assert after <= before, (before, after)
    assert not unit.errors(), unit.errors()[-3:]


@pytest.mark.parametrize("name", [n for n in ALL if n not in CONTAINERS])
def test_an_illegal_set_is_refused_and_a_stored_state_recovers(fmus, name):
    """Setting a fixed parameter after initialisation is refused (by fmi2SetReal's status or, for
    pythonfmu FMUs, by the next fmi2DoStep: see docs); restoring a state stored before the error
    restarts the run (FMI 2.0, 2.1.3 fmi2Error), replaying the same outputs."""
    _usable(name)
    unit = Unit.get(fmus[name])
    par = next(v for v in unit.md.modelVariables
               if v.causality == "parameter" and v.type == "Real" and v.variability == "fixed")
    s = unit.new()
    try:
        run(unit, s, 0, 5)
        st = s.getFMUstate()
        ref = run(unit, s, 5, 5)
        s.setFMUstate(st)
        refused = False
        try:
            s.setReal([par.valueReference], [float(par.start) if par.start else 1.0])
        except Exception:
            refused = True
        if not refused:
            with pytest.raises(Exception):
                run(unit, s, 5, 1)
        s.setFMUstate(st)
        assert same(run(unit, s, 5, 5), ref)
        s.freeFMUstate(st)
        s.terminate()
    finally:
        s.freeInstance()
    unit.messages.clear()
