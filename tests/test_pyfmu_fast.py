"""The fast paths of our FMI layer (components/pyfmu/pyfmu.c, docs/python_fmus.md, "Fast paths").

For a ProjectSlave the layer does fmi2GetReal, fmi2SetReal and fmi2DoStep in C, with the effect
of ProjectSlave.get_real / set_real / do_step. Each test drives two instances of the same FMU in
one process through the same raw FMI calls: "fast" as built, "slow" instantiated while its class
lists no fast method (``_qcosim_fast = ()``), so the layer calls the Python methods. Every
status, every value read, the log and the slave's values list and flags after every call must
be the same; and the fast instance's values must equal its own Python ``get_real``.

Driven in subprocesses: a fault in a C layer must not take pytest down.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from quadrotor_cosim.system.build.declarations import discover
from quadrotor_cosim.system.build.library import ensure_built

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None,
                                reason="no C compiler: the Python FMUs carry pythonfmu's binary")

PYTHON_FMUS = sorted(n for n, s in discover().items() if not s.native)


def _run(script: str, job: dict, timeout: float = 300) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    res = subprocess.run([sys.executable, "-c", script, json.dumps(job)], capture_output=True,
                         text=True, timeout=timeout, cwd=str(ROOT), env=env)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    assert res.returncode == 0 and lines, f"rc {res.returncode}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return json.loads(lines[-1][len("RESULT "):])


# Shared by the drivers: two instances, raw calls, a record of everything observable.
PRELUDE = textwrap.dedent(r'''
    import ctypes, gc, json, math, sys
    job = json.loads(sys.argv[1])
    sys.path.insert(0, job["tests"])
    from helpers import Instance
    from quadrotor_cosim.system.engine.compat import c_functions

    LOG = []   # (instance, status, message); fmpy's proxy sends both instances' messages here

    def slave_of(name):
        return next(o for o in gc.get_objects()
                    if any(c.__name__ == "Fmi2Slave" for c in type(o).__mro__)
                    and getattr(o, "__dict__", {}).get("instance_name") == name)

    def pair(path):
        """(fast, slow) Instances before initialisation, and their Python slaves."""
        fast = Instance(path, "fast", init=False, log=LOG)
        sf = slave_of("fast")
        cls = type(sf)
        keep = cls.__dict__.get("_qcosim_fast")
        cls._qcosim_fast = ()           # read by the layer at instantiation only
        try:
            slow = Instance(path, "slow", init=False, log=LOG)
        finally:
            cls._qcosim_fast = keep
        return fast, slow, sf, slave_of("slow")

    def h(x):
        return float(x).hex() if isinstance(x, float) else repr(x)

    def plain(text, name):
        """A message with the instance's name taken out (the two instances differ only there)."""
        return text.replace(f"({name})", "(INST)").replace(f"{name}:", "INST:") if text else text

    def snapshot(s):
        return [[h(x) for x in s.values], s._dirty, s._params_dirty, s._initializing,
                h(s.time), plain(s._error, s.instance_name)]

    class Raw:
        """Raw fmi2SetReal/GetReal/DoStep with their statuses, as the master calls them."""
        def __init__(self, inst):
            self.inst = inst
            self.f = c_functions(inst.fmu)
            self.c = inst.fmu.component
        def get(self, vrs):
            a = (ctypes.c_uint * len(vrs))(*vrs)
            v = (ctypes.c_double * len(vrs))(*([-12345.0] * len(vrs)))
            st = self.f["get"](self.c, a, len(vrs), v)
            return st, [h(x) for x in v]
        def set(self, vrs, values):
            a = (ctypes.c_uint * len(vrs))(*vrs)
            v = (ctypes.c_double * len(vrs))(*values)
            return self.f["set"](self.c, a, len(vrs), v)
        def step(self, t, dt):
            return self.f["step"](self.c, ctypes.c_double(t), ctypes.c_double(dt), 1)

    def called(fn, name):
        """Whether calling fn() runs a Python function called name (sys.setprofile)."""
        seen = []
        def prof(frame, event, arg):
            if event == "call":
                seen.append(frame.f_code.co_name)
        sys.setprofile(prof)
        try:
            fn()
        finally:
            sys.setprofile(None)
        return name in seen

    def messages(name):
        return [[s, plain(m, name)] for i, s, m in LOG if i == name]
''')


EQUIVALENCE_DRIVER = PRELUDE + textwrap.dedent(r'''
    import random
    fast, slow, sf, ss = pair(job["fmu"])
    md = fast.md
    reals = [v for v in md.modelVariables if v.type == "Real"]
    inputs = [v.valueReference for v in reals if v.causality == "input"]
    outputs = [v.valueReference for v in reals if v.causality == "output"]
    par = next((v for v in reals if v.causality == "parameter"), None)
    rng = random.Random(job["seed"])
    trace = {"fast": [], "slow": []}
    py_mismatch = []
    checks = {"fast_get_skips_get_real": None, "slow_get_calls_get_real": None,
              "fast_set_skips_set_real": None, "fast_step_skips_do_step": None}
    pairs = (("fast", fast, sf), ("slow", slow, ss))

    def both(op, *args):
        for name, inst, s in pairs:
            raw = Raw(inst)
            out = getattr(raw, op)(*args)
            trace[name].append([op, out, snapshot(s)])
            if name == "fast" and op == "get" and out[0] == 0:
                py = [h(x) for x in s.get_real(tuple(args[0]))]   # the Python method, same slave
                if py != out[1]:
                    py_mismatch.append([len(trace[name]), py, out[1]])

    for name, inst, s in pairs:
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
    if par is not None:     # a parameter set to its start value through the initialisation path
        both("set", [par.valueReference], [float(par.start)])
    if outputs:
        both("get", outputs)                # outputs read during initialisation (setup first)
    for name, inst, s in pairs:
        inst.fmu.exitInitializationMode()
    t, dt = 0.0, 0.01
    states = {}
    for k in range(job["steps"]):
        u = [rng.uniform(-1.0, 1.0) for _ in inputs]
        if inputs:
            both("set", inputs, u)
        if outputs:
            both("get", outputs)
            both("get", outputs[::-1])      # the same point again, other order
        if inputs:
            half = inputs[: max(1, len(inputs) // 2)]
            both("set", half, [x + 0.25 for x in u[: len(half)]])   # again before doStep
            both("get", outputs)
            both("set", inputs[-1:], [rng.uniform(-1.0, 1.0)])
            both("get", outputs[:3])
        if k == 5:
            for name, inst, s in pairs:
                states[name] = inst.fmu.getFMUstate()
        if k == 12:
            for name, inst, s in pairs:
                inst.fmu.setFMUstate(states[name])
            both("get", outputs)
        both("step", t, dt)
        t += dt
    if outputs:
        both("get", outputs)
    # the fast instance takes the C paths, the slow one calls the Python methods
    rf, rs = Raw(fast), Raw(slow)
    if outputs:
        sf._dirty = ss._dirty = False
        checks["fast_get_skips_get_real"] = not called(lambda: rf.get(outputs), "get_real")
        checks["slow_get_calls_get_real"] = called(lambda: rs.get(outputs), "get_real")
    if inputs:
        checks["fast_set_skips_set_real"] = not called(lambda: rf.set(inputs[:1], [0.5]), "set_real")
    checks["fast_step_skips_do_step"] = not called(lambda: rf.step(t, dt), "do_step")
    for name, inst, s in pairs:
        inst.fmu.freeFMUstate(states[name])
        inst.close()
    # the shells copy blocks with slice assignments: a wrong length would resize the values list
    checks["values_sizes"] = [len(sf.values), len(ss.values), len(md.modelVariables)]
    print("RESULT " + json.dumps({"trace": trace, "py_mismatch": py_mismatch, "checks": checks,
                                  "log": {n: messages(n) for n in ("fast", "slow")}}))
    sys.stdout.flush()
''')


@pytest.fixture(scope="module")
def python_fmus() -> dict[str, Path]:
    return ensure_built(PYTHON_FMUS)


@pytest.mark.fmu
@pytest.mark.slow
@pytest.mark.parametrize("model", PYTHON_FMUS)
def test_fast_paths_do_what_the_python_methods_do(python_fmus, model):
    """Random inputs, sets before and after gets at one point, a state restored: every status,
    value, log line and the slave's values and flags the same with and without the fast paths."""
    out = _run(EQUIVALENCE_DRIVER, {"fmu": str(python_fmus[model]), "tests": str(TESTS),
                                    "seed": 13, "steps": 20})
    fast, slow = out["trace"]["fast"], out["trace"]["slow"]
    assert len(fast) == len(slow) > 20
    for k, (a, b) in enumerate(zip(fast, slow)):
        assert a == b, f"{model}: call {k} ({a[0]}) differs"
    assert all(entry[1] == 0 or entry[1][0] == 0 for entry in fast), f"{model}: a call failed"
    assert out["py_mismatch"] == []
    assert out["log"]["fast"] == out["log"]["slow"]
    checks = out["checks"]
    n_fast, n_slow, n_vars = checks["values_sizes"]
    assert n_fast == n_slow == n_vars
    assert checks["fast_step_skips_do_step"] is True
    if checks["slow_get_calls_get_real"] is not None:      # FMUs with outputs
        assert checks["fast_get_skips_get_real"] is True and checks["slow_get_calls_get_real"] is True
    if checks["fast_set_skips_set_real"] is not None:      # FMUs with inputs
        assert checks["fast_set_skips_set_real"] is True


ERROR_DRIVER = PRELUDE + textwrap.dedent(r"""
    fast, slow, sf, ss = pair(job["fmu"])
    vr = fast.vr
    i, o, p, other = (vr[job[k]] for k in ("input", "output", "parameter", "other"))
    n = len(sf.values)
    res = {"fast": [], "slow": []}
    def probe(name, inst, s, label, op, *args):
        LOG.clear()
        out = getattr(Raw(inst), op)(*args)
        res[name].append([label, out, snapshot(s), messages(name)])
    for name, inst, s in (("fast", fast, sf), ("slow", slow, ss)):
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        probe(name, inst, s, "set an output in initialisation", "set", [i, o], [0.5, 1.0])
        inst.fmu.exitInitializationMode()
        probe(name, inst, s, "get out of range", "get", [o, n + 3])
        probe(name, inst, s, "get a value that is not a float", "get", [o, other, o])
        probe(name, inst, s, "set out of range", "set", [i, n + 3], [1.0, 2.0])
        probe(name, inst, s, "set an output", "set", [i, o], [1.5, 2.0])
        probe(name, inst, s, "set a parameter after initialisation", "set", [p], [3.0])
        probe(name, inst, s, "get after the errors", "get", [o, i])
        probe(name, inst, s, "step after the errors", "step", 0.0, 0.01)
        probe(name, inst, s, "get after the step", "get", [o])
        s.model = None               # compute_outputs now raises (AttributeError)
        probe(name, inst, s, "set an input after the errors", "set", [i], [0.75])
        probe(name, inst, s, "get with compute_outputs raising", "get", [o, i])
        probe(name, inst, s, "get with compute_outputs raising again", "get", [o])
    print("RESULT " + json.dumps(res))
""")

# (model, an input, an output, a Real parameter, a variable whose value is not a float:
#  a String parameter (no float: TypeError) or an Enumeration (an int: read as a float))
ERROR_CASES = [("BacksteppingController", "x", "thrust", "m", "xi_d_dot"),
               ("Sensor", "x", "x_meas", "fault_bias_onset", "fault_bias")]


@pytest.mark.fmu
@pytest.mark.parametrize("model,inp,outp,par,other", ERROR_CASES, ids=[c[0] for c in ERROR_CASES])
def test_fallbacks_give_the_python_methods_messages_and_statuses(python_fmus, model, inp, outp, par, other):
    """Out-of-range value references, a value that is not a float, an output or a parameter
    set after initialisation: the layer falls back to get_real / set_real, so the status, the
    message, what was written and what was stored are what they were before the fast paths."""
    out = _run(ERROR_DRIVER, {"fmu": str(python_fmus[model]), "tests": str(TESTS), "input": inp,
                              "output": outp, "parameter": par, "other": other})
    fast, slow = out["fast"], out["slow"]
    assert [r[0] for r in fast] == [r[0] for r in slow]
    for a, b in zip(fast, slow):
        assert a[1:] == b[1:], a[0]
    by = {r[0]: r for r in fast}

    def status(label):
        return by[label][1] if isinstance(by[label][1], int) else by[label][1][0]

    for label in ("set an output in initialisation", "get out of range", "set out of range",
                  "set an output", "set a parameter after initialisation"):
        assert status(label) == 3, (label, by[label])
        assert any(s == 3 for s, _ in by[label][3]), (label, by[label][3])
    assert any(f"{outp} cannot be set now (causality output" in m for _, m in by["set an output"][3])
    assert any(f"{par} cannot be set now (causality parameter" in m
               for _, m in by["set a parameter after initialisation"][3])
    # an Enumeration's integer is read as a float; a String parameter is a TypeError
    assert status("get a value that is not a float") == (0 if model == "BacksteppingController" else 3)
    # the instance still answers; a reported error makes every later doStep fail (ProjectSlave)
    assert status("get after the errors") == 0 and status("step after the errors") == 3
    assert any("cannot step after an error" in m for _, m in by["step after the errors"][3])
    # an exception in compute_outputs while outputs are read: fmi2Error, nothing written, the
    # text of _report("getReal", e); the outputs stay stale, so the next read tries again
    assert status("set an input after the errors") == 0
    for label in ("get with compute_outputs raising", "get with compute_outputs raising again"):
        assert status(label) == 3 and set(by[label][1][1]) == {(-12345.0).hex()}, by[label]
        assert any("getReal: AttributeError" in m for _, m in by[label][3]), by[label][3]


GAIN_DRIVER = PRELUDE + textwrap.dedent(r'''
    fast, slow, sf, ss = pair(job["fmu"])
    out = {}
    for name, inst, s in (("fast", fast, sf), ("slow", slow, ss)):
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        inst.fmu.exitInitializationMode()
        raw = Raw(inst)
        u, y, s_ = inst.vr["u"], inst.vr["y"], inst.vr["s"]
        seq = [raw.set([u], [1.0]), raw.get([y, s_]), raw.get([y, s_]),
               raw.set([u], [3.0]), raw.get([y, s_]), raw.get([y]),
               raw.step(0.0, 0.5), raw.get([y, s_]),
               raw.set([u], [-2.0]), raw.get([y, s_])]
        out[name] = [[x[0], [float.fromhex(v) for v in x[1]]] if isinstance(x, tuple) else x for x in seq]
    print("RESULT " + json.dumps(out))
''')


@pytest.mark.fmu
def test_an_input_set_again_at_the_same_point_updates_its_direct_outputs(fixture_fmus):
    """After initialisation, set(u), get(y), set(u) again, get(y) without a doStep: y = k*u
    follows the second u (set_real marks the outputs stale when the input is in some output's
    Var.depends); s, which depends on no input, only changes in doStep."""
    out = _run(GAIN_DRIVER, {"fmu": str(fixture_fmus["FxGain"]), "tests": str(TESTS)})
    assert out["fast"] == out["slow"]
    seq = out["fast"]
    assert seq[0] == 0 and seq[3] == 0 and seq[6] == 0 and seq[8] == 0
    assert seq[1] == [0, [2.0, 0.0]] and seq[2] == [0, [2.0, 0.0]]
    assert seq[4] == [0, [6.0, 0.0]] and seq[5] == [0, [6.0]]
    assert seq[7] == [0, [6.0, 1.5]]
    assert seq[9] == [0, [-4.0, 1.5]]


FAULT_DRIVER = PRELUDE + textwrap.dedent(r'''
    fast, slow, sf, ss = pair(job["fmu"])
    out = {}
    for name, inst, s in (("fast", fast, sf), ("slow", slow, ss)):
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
        inst.fmu.setReal([inst.vr["fail_time"]], [0.02])
        inst.fmu.exitInitializationMode()
        raw = Raw(inst)
        t, rows = 0.0, []
        for k in range(5):
            rows.append([raw.set([inst.vr["u"]], [k + 1.0]), raw.step(t, 0.01), raw.get([inst.vr["y"]]),
                         snapshot(s)])
            t += 0.01
        out[name] = {"rows": rows, "log": messages(name)}
    print("RESULT " + json.dumps(out))
''')


@pytest.mark.fmu
def test_an_exception_in_step_is_reported_as_do_step_reports_it(fixture_fmus):
    """FxFaulty raises in step from t = 0.02 s: the fast doStep hands the exception to _report
    with do_step's text; later steps fail with 'cannot step after an error' (do_step itself)."""
    out = _run(FAULT_DRIVER, {"fmu": str(fixture_fmus["FxFaulty"]), "tests": str(TESTS)})
    assert out["fast"] == out["slow"]
    rows, log = out["fast"]["rows"], out["fast"]["log"]
    assert [r[1] for r in rows] == [0, 0, 3, 3, 3]
    errors = [m for s, m in log if s == 3]
    assert any("doStep at t=0.02: RuntimeError: deliberate fault at t=0.03" in m for m in errors), errors
    assert any("cannot step after an error" in m for m in errors), errors
    assert rows[-1][3][5] and "deliberate fault" in rows[-1][3][5]     # _error recorded


@pytest.mark.unit
def test_a_subclass_that_overrides_a_method_keeps_it_called():
    """_qcosim_fast lists only the methods a class inherits from ProjectSlave unchanged."""
    from quadrotor_cosim.components.common.fmi import FAST_METHODS, ProjectSlave

    class Own(ProjectSlave):
        def get_real(self, vrs):
            return super().get_real(vrs)

    class Plain(ProjectSlave):
        pass

    assert ProjectSlave._qcosim_fast == FAST_METHODS
    assert Plain._qcosim_fast == FAST_METHODS
    assert Own._qcosim_fast == ("set_real", "do_step")


@pytest.mark.unit
def test_block_takes_only_consecutive_value_references():
    """The shells' slice copies rely on it: a gap or another order is refused at instantiation."""
    from quadrotor_cosim.components.common.fmi import block

    assert block([4, 5, 6]) == slice(4, 7)
    values = list(range(10))
    values[block([4, 5, 6])] = ("a", "b", "c")
    assert values == [0, 1, 2, 3, "a", "b", "c", 7, 8, 9]
    for bad in ([4, 6], [5, 4], []):
        with pytest.raises(ValueError):
            block(bad)
