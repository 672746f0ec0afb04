"""The stepping loop in C (system/engine/cloop.py) against the Python loop it replaces: the same rows
bit for bit, the same table afterwards, the same errors, the same rows kept before an error, on
real FMUs (Python FMUs, native FMI 2.0 and FMI 3.0 ones, linear transformations, bounds)."""
from __future__ import annotations

import shutil
from array import array

import pytest

from quadrotor_cosim.system.engine import ComponentConfig, Link, Master, SimulationError, cloop
from quadrotor_cosim.system.engine.configuration import Probe



@pytest.mark.unit
def test_c_loop_builds_where_there_is_a_compiler_and_python_headers():
    import os
    import sysconfig
    from pathlib import Path
    headers = (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file()
    if shutil.which(os.environ.get("CC", "cc")) is None or not headers:
        pytest.skip("no C compiler or no Python headers: the Python loop runs (tested everywhere below)")
    assert cloop.module() is not None and cloop.loaded_path().is_file()


def _need_c():
    if cloop.module() is None:
        pytest.skip("no C compiler or Python headers: only the Python loop exists here")


class Blocks:
    """A sink that takes rows in blocks (as run_scenario's) and one by one (the Python loop)."""

    def __init__(self, width):
        self.width, self.rows, self.blocks = width, [], 0

    def __call__(self, row):
        self.rows.append(list(row))

    def block(self, data):
        self.blocks += 1
        v = array("d")
        v.frombytes(data)
        self.rows += [v[i:i + self.width].tolist() for i in range(0, len(v), self.width)]


def _both(make, stop_time, sink_kind="rows", stop=None):
    """(result or exception, rows, table, progress calls) of the C loop and of the Python loop."""
    out = []
    for loop, ran in (("auto", "c"), ("python", "python")):
        m = make()
        if sink_kind == "rows":
            rows = []
            sink, got = rows.append, rows
        else:
            sink = Blocks(1 + len(m.record_names))
            got = sink.rows
        calls = []
        before = dict(cloop.RUNS)
        try:
            r = m.run(stop_time, sink, progress=lambda d, n: calls.append((d, n)),
                      should_stop=stop() if stop else None, loop=loop)
        except (SimulationError, KeyboardInterrupt, ZeroDivisionError) as e:
            r = (type(e).__name__, str(e), getattr(e, "component", None), getattr(e, "time", None))
        assert cloop.RUNS[ran] == before[ran] + 1, f"the {ran} loop did not run"
        out.append((r, got, list(m.table), calls))
    return out


def _chain(fixture_fmus, algorithm="gauss-seidel", bounds=None, record=None):
    comps = [ComponentConfig("src", fixture_fmus["FxRamp"], {"a": 1.0, "b": 0.5}),
             ComponentConfig("gain", fixture_fmus["FxGain"], {"k": 3.0})]
    links = [Link("src", "y", "gain", "u", label="src.y -> gain.u")]
    rec = record or ["src.y", Probe("gain", "y", factor=100.0, offset=1.0, column="gain.y_cm"), "gain.s"]
    return Master(comps, links, algorithm=algorithm, record=rec, bounds=bounds)


@pytest.mark.system
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("sink_kind", ["rows", "blocks"])
def test_same_rows_table_and_progress_with_transformations(fixture_fmus, algorithm, sink_kind):
    _need_c()
    c, py = _both(lambda: _chain(fixture_fmus, algorithm), 7.0, sink_kind)
    assert c[0] == py[0] == 700
    assert len(c[1]) == 701 and c[1] == py[1]          # every value, bit for bit (== on floats)
    assert c[2] == py[2] and c[3] == py[3]
    assert c[1][-1][0] == 7.0


@pytest.mark.system
def test_block_sink_gets_blocks_from_the_c_loop(fixture_fmus):
    _need_c()
    m = _chain(fixture_fmus)
    sink = Blocks(1 + len(m.record_names))
    m.run(10.0, sink)
    assert len(sink.rows) == 1001 and sink.blocks == -(-1001 // cloop.BLOCK_ROWS)


@pytest.mark.system
@pytest.mark.parametrize("sink_kind", ["rows", "blocks"])
def test_same_failure_and_rows_kept_when_an_fmu_fails(fixture_fmus, sink_kind):
    _need_c()

    def make(mode):
        comps = [ComponentConfig("src", fixture_fmus["FxRamp"]),
                 ComponentConfig("bad", fixture_fmus["FxFaulty"], {"fail_time": 0.5, "mode": mode})]
        return lambda: Master(comps, [Link("src", "y", "bad", "u", label="src.y -> bad.u")],
                              record=["src.y", "bad.y"])
    for mode, match in (("raise", "fmi2DoStep failed at t = 0.5 s"), ("nan", "divergence at t = 0.51 s")):
        c, py = _both(make(mode), 1.0, sink_kind)
        assert c[0][0] == "SimulationError" and match in c[0][1]
        assert c[0] == py[0], mode                        # message, component and time
        assert c[1] == py[1] and len(c[1]) in (51, 52)    # the rows before the failure, in blocks too
        assert c[3] == py[3]


@pytest.mark.system
@pytest.mark.parametrize("sink_kind", ["rows", "blocks"])
def test_same_bound_violation(fixture_fmus, sink_kind):
    _need_c()
    c, py = _both(lambda: _chain(fixture_fmus, bounds={"gain.y": (-1.0, 9.0)}), 5.0, sink_kind)
    assert c[0][0] == "SimulationError" and "gain.y" in c[0][1] and "outside its bounds" in c[0][1]
    assert c == py


def _stop_after(calls, error=False):
    """A should_stop for each run: True (or an exception) on call number calls + 1."""
    def make():
        n = [0]

        def should_stop():
            n[0] += 1
            if n[0] > calls and error:
                raise ZeroDivisionError("from the callback")
            return n[0] > calls
        return should_stop
    return make


@pytest.mark.system
@pytest.mark.parametrize("sink_kind", ["rows", "blocks"])
def test_same_stop_on_request_and_callback_errors(fixture_fmus, sink_kind):
    _need_c()
    for stop_at in (0, 37, 299):
        c, py = _both(lambda: _chain(fixture_fmus), 5.0, sink_kind, stop=_stop_after(stop_at))
        assert c[0][0] == "KeyboardInterrupt" and "on request" in c[0][1]
        assert c == py and len(c[1]) == stop_at + 1
    c, py = _both(lambda: _chain(fixture_fmus), 5.0, sink_kind, stop=_stop_after(12, error=True))
    assert c[0][0] == "ZeroDivisionError" and c == py and len(c[1]) == 13


@pytest.mark.system
def test_instrumented_or_python_loop_when_asked(fixture_fmus):
    _need_c()
    m = _chain(fixture_fmus)
    calls = []
    m.instrument(lambda comp, kind, fn: (lambda *a: (calls.append(kind), fn(*a))[1]))
    rows = []
    before = dict(cloop.RUNS)
    m.run(1.0, rows.append)
    assert len(rows) == 101 and calls.count("step") == 200   # every call through the wrappers
    assert cloop.RUNS["python"] == before["python"] + 1 and cloop.RUNS["c"] == before["c"]


@pytest.mark.system
def test_loop_python_when_asked_and_an_unknown_loop_refused(fixture_fmus):
    _need_c()
    before = dict(cloop.RUNS)
    rows = []
    assert _chain(fixture_fmus).run(1.0, rows.append, loop="python") == 100 and len(rows) == 101
    assert cloop.RUNS["python"] == before["python"] + 1 and cloop.RUNS["c"] == before["c"]
    with pytest.raises(ValueError, match="loop 'c' is not one of auto, python"):
        _chain(fixture_fmus).run(1.0, rows.append, loop="c")


def _core_run(components=(), record=(), bounds=(), n_steps=10, time_form=(0, 1, 100), table=2):
    """The compiled module's run() on a hand-made plan: the core's checks come before any FMI call,
    so no FMU is needed (the addresses are 0)."""
    return cloop.module().run([0.0] * table, list(components), list(record), list(bounds), n_steps, 0.01,
                              *time_form, lambda row: None, None, cloop.BLOCK_ROWS, None, None)


def _component(direct_in=(), direct_out=((), 0), held_in=(), step_out=((), 0)):
    return (0, 0, 0, 0, 0, list(direct_in), (list(direct_out[0]), direct_out[1]), list(held_in),
            (list(step_out[0]), step_out[1]))


@pytest.mark.unit
@pytest.mark.parametrize("plan", [
    dict(components=[_component(held_in=[(1, 2, 1.0, 0.0)])]),           # a source beyond the table
    dict(components=[_component(direct_in=[(1, -1, 1.0, 0.0)])]),        # a negative source
    dict(components=[_component(step_out=([1, 2], 1))]),                 # outputs running off the end
    dict(record=[(2, 1.0, 0.0)]),
    dict(bounds=[(5, 0.0, 1.0, 1.0, 0.0)]),
], ids=["source", "negative", "outputs", "record", "bound"])
def test_c_loop_refuses_a_slot_outside_the_table(plan):
    _need_c()
    with pytest.raises(ValueError, match="a slot outside the table"):
        _core_run(**plan)


@pytest.mark.unit
@pytest.mark.parametrize("n_steps,time_form", [(10, (0, 1, 0)), (10, (0, 1, 2 ** 53)), (-1, (0, 1, 100)),
                                               (2 ** 52, (0, 2, 100)), (1, (2 ** 53 - 1, 1, 100))])
def test_c_loop_refuses_a_time_base_it_cannot_compute_exactly(n_steps, time_form):
    """cloop.plan's rule, |t_num0| + n_steps t_inc < 2^53, in the core too (the C master's as well)."""
    _need_c()
    with pytest.raises(ValueError, match="time base"):
        _core_run(n_steps=n_steps, time_form=time_form)


@pytest.mark.unit
def test_c_loop_takes_the_last_exact_time_base():
    _need_c()
    rows = []
    r = cloop.module().run([0.0], [], [], [], 1, 0.01, 2 ** 53 - 2, 1, 100, rows.append, None, cloop.BLOCK_ROWS,
                           None, None)
    assert r == (0, 1, 0, 0, 0) and rows == [[(2 ** 53 - 2) / 100], [(2 ** 53 - 1) / 100]]


@pytest.mark.system
def test_linear_transformations_on_links_and_columns(tmp_path, fixture_fmus):
    """A vendor plant in degrees mapped onto the contract's radians: factors on its links and
    on its recorded columns (tests/test_swap.py), 1 s."""
    _need_c()
    from quadrotor_cosim.system.project import load_scenario, resolve
    from test_swap import VENDOR_MAP, _vendor_scenario
    res = resolve(load_scenario(_vendor_scenario(tmp_path, fixture_fmus, VENDOR_MAP, stop=1.0)))
    probe = res.master()
    assert probe.recorder.transforms                      # columns: deg -> rad
    assert any(ln.factor != 1.0 for p in probe.plans.values() for ln in p.feedthrough_inputs + p.held_inputs)
    c, py = _both(res.master, 1.0)
    assert c[0] == py[0] == 100 and c[1] == py[1] and c[2] == py[2]


@pytest.mark.system
@pytest.mark.parametrize("native", [None, 2, 3])
def test_quadrotor_rows_identical_python_native_and_fmi3(native):
    """The default system (Python FMUs, native FMI 2.0, native FMI 3.0) for 2 s."""
    _need_c()
    from quadrotor_cosim.system.project import load_scenario, resolve, select_native
    over = {"stop_time": 2.0, "metrics": {"transient": 1.0}}
    sc = load_scenario("scenarios/default.toml", over)
    if native is not None:
        sc = select_native(sc, native)
    res = resolve(sc)
    c, py = _both(res.master, 2.0)
    assert c[0] == py[0] == 200 and c[1] == py[1] and c[2] == py[2]
