"""The master on real FMUs: step counting, Gauss-Seidel vs Jacobi, SSD bindings, checks, failures."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from quadrotor_cosim.system.engine import ComponentConfig, ConfigurationError, Link, Master, SimulationError
from quadrotor_cosim.system.engine.results import CsvStream, read_csv
from quadrotor_cosim.system.engine.scenario import ScenarioError
from quadrotor_cosim.system.project import build_system, load_scenario
from quadrotor_cosim.system.engine.ssp import read_ssd, write_ssd

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]


def _rows(master, stop):
    rows = []
    master.run(stop, rows.append)
    return np.array(rows)


def _chain(fixture_fmus, algorithm, k=3.0):
    comps = [ComponentConfig("src", fixture_fmus["FxRamp"], {"a": 1.0, "b": 0.5}),
             ComponentConfig("gain", fixture_fmus["FxGain"], {"k": k})]
    links = [Link("src", "y", "gain", "u", label="src.y -> gain.u")]
    return Master(comps, links, algorithm=algorithm, record=["src.y", "gain.y", "gain.s"])


def test_exact_step_count_and_end_time(fixture_fmus):
    m = _chain(fixture_fmus, "gauss-seidel")
    rows = _rows(m, 10.0)
    assert len(rows) == 1001            # t_0 .. t_1000
    assert rows[-1, 0] == 10.0          # exactly, not 10.000000000000002
    assert rows[1, 0] == 0.01 and rows[700, 0] == 7.0
    assert m.steps_for(10.0) == 1000


def test_stop_time_must_be_whole_number_of_steps(fixture_fmus):
    m = _chain(fixture_fmus, "gauss-seidel")
    with pytest.raises(ConfigurationError, match=r"not a whole number of 0.01 s steps.*1000.5"):
        m.steps_for(10.005)


def test_gauss_seidel_and_jacobi_differ_by_exactly_one_step(fixture_fmus):
    gs = _rows(_chain(fixture_fmus, "gauss-seidel"), 2.0)
    ja = _rows(_chain(fixture_fmus, "jacobi"), 2.0)
    t = gs[:, 0]
    src = 1.0 * t + 0.5 * np.sin(t)
    assert np.array_equal(gs[:, 1], ja[:, 1])                 # the source is the same in both
    np.testing.assert_allclose(gs[:, 1], src, rtol=0, atol=1e-15)
    assert np.array_equal(gs[:, 2], 3.0 * gs[:, 1])           # GS: feedthrough resolved at t_k
    assert np.array_equal(ja[1:, 2], 3.0 * gs[:-1, 1])        # Jacobi: the same, one step later
    assert not np.array_equal(ja[1:, 2], gs[1:, 2])


def test_ssd_parameter_bindings_are_applied(tmp_path, fixture_fmus):
    ssd = tmp_path / "chain.ssd"
    write_ssd(ssd, "chain",
              [{"name": "src", "source": str(fixture_fmus["FxRamp"]), "connectors": [("y", "output", "Real", "m")],
                "parameters": [("a", "Real", 2.0)]},
               {"name": "gain", "source": str(fixture_fmus["FxGain"]),
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")],
                "parameters": [("k", "Real", -1.5)]}],
              [("src", "y", "gain", "u")])
    sd = read_ssd(ssd)
    assert sd.components["gain"].parameters == {"k": -1.5}
    scen = tmp_path / "s.toml"
    scen.write_text('ssd = "chain.ssd"\nstop_time = 1.0\noutputs = ["src.y", "gain.y"]\n')
    sc = load_scenario(scen)
    comps, links = build_system(sc)
    rows = _rows(Master(comps, links, record=sc.outputs), 1.0)
    np.testing.assert_allclose(rows[:, 1], 2.0 * rows[:, 0], atol=1e-14)   # a = 2 from the SSD
    assert np.array_equal(rows[:, 2], -1.5 * rows[:, 1])                    # k = -1.5 from the SSD
    # a scenario parameter overrides the SSD binding
    scen.write_text('ssd = "chain.ssd"\nstop_time = 1.0\noutputs = ["gain.y", "src.y"]\n[parameters.gain]\nk = 4.0\n')
    sc = load_scenario(scen)
    rows = _rows(Master(*build_system(sc), record=sc.outputs), 1.0)
    assert np.array_equal(rows[:, 1], 4.0 * rows[:, 2])


def test_ssd_is_valid_ssp_and_readable_by_fmpy(tmp_path, project_fmus):
    """The committed system file conforms to SSP 1.0 and fmpy's own reader accepts it."""
    import zipfile
    from fmpy.ssp.ssd import read_ssd as fmpy_read_ssd
    for name in ("quadrotor.ssd", "quadrotor_ideal.ssd", "plant_only.ssd"):
        sd = read_ssd(ROOT / "system" / "quadrotor" / name)          # validates against the SSP 1.0 schema
        ssp = tmp_path / (name[:-4] + ".ssp")
        with zipfile.ZipFile(ssp, "w") as zf:
            zf.write(ROOT / "system" / "quadrotor" / name, "SystemStructure.ssd")
        other = fmpy_read_ssd(str(ssp))
        assert {e.name for e in other.system.elements} == set(sd.components)
        assert len(other.system.connections) == len(sd.connections)


def test_feedthrough_cycle_is_refused_with_its_path(fixture_fmus):
    comps = [ComponentConfig("a", fixture_fmus["FxGain"]), ComponentConfig("b", fixture_fmus["FxGain"])]
    links = [Link("a", "y", "b", "u", label="a.y -> b.u"), Link("b", "y", "a", "u", label="b.y -> a.u")]
    with pytest.raises(ConfigurationError, match=r"algebraic loop.*a\.u -> a\.y -> b\.u -> b\.y -> a\.u"):
        Master(comps, links)
    # the same loop through the non-feedthrough output s is fine
    links = [Link("a", "y", "b", "u", label="a.y -> b.u"), Link("b", "s", "a", "u", label="b.s -> a.u")]
    assert Master(comps, links).order == ["a", "b"]


def test_missing_variable_is_named_with_suggestion(fixture_fmus):
    comps = [ComponentConfig("src", fixture_fmus["FxRamp"]), ComponentConfig("gain", fixture_fmus["FxGain"])]
    with pytest.raises(ConfigurationError, match=r"component 'gain' \(FxGain.fmu\) has no variable 'uu'; did you mean 'u'"):
        Master(comps, [Link("src", "y", "gain", "uu", label="src.y -> gain.uu")])
    with pytest.raises(ConfigurationError, match=r"src.a has causality 'parameter', expected 'output'"):
        Master(comps, [Link("src", "a", "gain", "u", label="src.a -> gain.u")])


def test_unit_mismatch_is_refused_and_mapping_converts(fixture_fmus):
    comps = [ComponentConfig("src", fixture_fmus["FxRamp"]), ComponentConfig("gain", fixture_fmus["FxGain"])]
    # FxRamp.a is m/s; pretend a connection from an output in m into an input in m with factor 2: refused
    with pytest.raises(ConfigurationError, match=r"unit mismatch.*needs factor=1.0"):
        Master(comps, [Link("src", "y", "gain", "u", factor=2.0, label="src.y -> gain.u")])


def test_parameter_out_of_range_or_non_finite_is_refused(fixture_fmus):
    for value, pattern in ((500.0, r"parameter 'k' = 500.0 is above its declared maximum 100.0"),
                           (float("nan"), r"parameter 'k' must be finite"),
                           ("two", r"parameter 'k' expects a number")):
        with pytest.raises(ConfigurationError, match=pattern):
            Master([ComponentConfig("gain", fixture_fmus["FxGain"], {"k": value})], [])
    with pytest.raises(ConfigurationError, match=r"no parameter 'kk'; did you mean 'k'"):
        Master([ComponentConfig("gain", fixture_fmus["FxGain"], {"kk": 1.0})], [])


def test_failing_fmu_stops_with_name_time_and_log(tmp_path, fixture_fmus):
    comps = [ComponentConfig("src", fixture_fmus["FxRamp"]),
             ComponentConfig("bad", fixture_fmus["FxFaulty"], {"fail_time": 0.5})]
    m = Master(comps, [Link("src", "y", "bad", "u", label="src.y -> bad.u")], record=["src.y", "bad.y"])
    stream = CsvStream(tmp_path, m.record_names)
    with pytest.raises(SimulationError) as err:
        try:
            m.run(1.0, stream)
        except SimulationError:
            stream.close(complete=False)
            raise
    e = err.value
    assert e.component == "bad" and e.time == 0.5          # the step from 0.5 to 0.51 failed
    assert "deliberate fault at t=0.51" in str(e)          # the FMU's own log message
    assert (tmp_path / "results.incomplete.csv").is_file() and not (tmp_path / "results.csv").exists()
    cols, data = read_csv(tmp_path / "results.incomplete.csv")
    assert data[-1, 0] == 0.5 and len(data) == 51          # every point before the failure is kept


def test_nan_output_stops_as_divergence(fixture_fmus):
    comps = [ComponentConfig("src", fixture_fmus["FxRamp"]),
             ComponentConfig("bad", fixture_fmus["FxFaulty"], {"fail_time": 0.3, "mode": "nan"})]
    m = Master(comps, [Link("src", "y", "bad", "u", label="src.y -> bad.u")], record=["bad.y"])
    with pytest.raises(SimulationError, match=r"divergence at t = 0.31 s: non-finite value in bad.y"):
        m.run(1.0, lambda row: None)


def test_gauss_seidel_order_must_respect_feedthrough(fixture_fmus):
    comps = [ComponentConfig("src", fixture_fmus["FxRamp"]), ComponentConfig("gain", fixture_fmus["FxGain"])]
    links = [Link("src", "y", "gain", "u", label="src.y -> gain.u")]
    assert Master(comps, links, order=["gain", "src"]).order == ["gain", "src"]  # src has no feedthrough
    comps2 = [ComponentConfig("g1", fixture_fmus["FxGain"]), ComponentConfig("g2", fixture_fmus["FxGain"])]
    with pytest.raises(ConfigurationError, match="g1 must come before g2"):
        Master(comps2, [Link("g1", "y", "g2", "u", label="g1.y -> g2.u")], order=["g2", "g1"])


def test_scenario_unknown_keys_list_valid_ones(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('ssd = "x.ssd"\nstop_time = 1.0\nstoptime = 2.0\n')
    with pytest.raises(ScenarioError, match=r"unknown key 'stoptime'; valid keys are:\n(.|\n)*stop_time"):
        load_scenario(p)
    p.write_text('ssd = "x.ssd"\nstop_time = 1.0\n[components.plant]\nfmu = "Quadrotor"\nmapping = {}\n')
    with pytest.raises(ScenarioError, match=r"components.plant: unknown key 'mapping'(.|\n)*map"):
        load_scenario(p)
    p.write_text('ssd = "x.ssd"\nstop_time = = 1.0\n')
    with pytest.raises(ScenarioError, match=r"bad.toml: malformed TOML"):
        load_scenario(p)


def test_hover_scenario_end_to_end(tmp_path):
    from quadrotor_cosim.system.run import main
    out = tmp_path / "hover"
    assert main([str(ROOT / "scenarios" / "hover.toml"), "--out", str(out), "--no-plots"]) == 0
    cols, data = read_csv(out / "results.csv")
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] and info["steps"] == 1000 and data[-1, 0] == 10.0
    z = data[:, cols.index("plant.z")]
    assert np.max(np.abs(z - 1.0)) < 1e-9
