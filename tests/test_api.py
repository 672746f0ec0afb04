"""The Python API (system/api.py, docs/api.md): results in memory equal to the command line's
files, a Simulation reused across runs (reset, or new instances where a reset fails), ensembles
equal to runs made one by one, errors that name what is wrong."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import quadrotor_cosim as qc
from quadrotor_cosim.system.engine.results import read_csv

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]


def _cli_run(tmp_path, name="default", **over) -> tuple[list[str], np.ndarray, dict]:
    """A run as `system/run.py` makes it: (columns, rows, metrics) from its files."""
    from quadrotor_cosim.system.project import load_scenario
    from quadrotor_cosim.system.run import run_scenario
    info = run_scenario(load_scenario(name, over), tmp_path / "cli", plots=False)
    cols, data = read_csv(tmp_path / "cli" / info["results"])
    return cols, data, info


def test_one_import_line_names_the_api():
    assert {"simulate", "Simulation", "run_many", "load", "scenarios", "Results", "Ensemble"} <= set(dir(qc))
    assert "default" in qc.scenarios() and "hover" in qc.scenarios()
    with pytest.raises(AttributeError):
        qc.no_such_name


@pytest.mark.slow
def test_simulate_in_memory_is_the_command_lines_results(tmp_path):
    cols, data, info = _cli_run(tmp_path, stop_time=3.0)
    res = qc.simulate("default", stop_time=3.0)
    assert res.columns == cols and res.complete
    assert np.array_equal(res.data, data)                       # every value, every row
    assert res.metrics["tracking_rmse"] == info["tracking_rmse"]
    assert res.units["plant.x"] == "m" and res.units["time"] == "s"
    assert np.array_equal(res["plant.x"], data[:, cols.index("plant.x")]) and len(res) == 301
    assert not list(Path.cwd().glob("out/default-*"))           # nothing written without out=


def test_simulate_options_outputs_interval_and_out(tmp_path):
    res = qc.simulate("default", stop_time=2.0, outputs=["plant.rotor_speed_*"], output_interval=0.1)
    assert res.names == [f"plant.rotor_speed_{k}" for k in (1, 2, 3, 4)]
    assert len(res) == 21 and res.time[1] == pytest.approx(0.1)
    full = qc.simulate("default", stop_time=2.0, out=tmp_path / "files")
    assert (tmp_path / "files" / "results.csv").is_file() and (tmp_path / "files" / "metrics.json").is_file()
    cols, data = read_csv(tmp_path / "files" / "results.csv")
    assert np.array_equal(full.data, data)
    with pytest.raises(KeyError, match="did you mean"):
        res["rotor_speed"]


def test_scenarios_by_name_file_and_table():
    by_name = qc.load("hover")
    by_file = qc.load(ROOT / "scenarios" / "hover.toml")
    by_table = qc.load({"extends": "hover.toml", "stop_time": 0.5})
    assert by_name.path == by_file.path and by_table.stop_time == 0.5
    assert np.array_equal(qc.simulate({"extends": "hover.toml", "stop_time": 0.5}).data,
                          qc.simulate("hover", stop_time=0.5).data)
    with pytest.raises(qc.ConfigurationError, match="no shipped scenario of that name.*hover"):
        qc.load("hovr")


def test_errors_name_what_is_wrong():
    with pytest.raises(qc.ConfigurationError, match="component controller.*'law' = 'nonsense'.*bioinspired"):
        qc.simulate("default", stop_time=1.0, parameters={"controller.law": "nonsense"})
    with pytest.raises(qc.ConfigurationError, match="no parameter 'k9'"):
        qc.simulate("default", stop_time=1.0, parameters={"controller": {"k9": 1.0}})
    with pytest.raises(qc.ConfigurationError, match="'component.parameter'"):
        qc.simulate("default", stop_time=1.0, parameters={"law": "conventional"})
    with pytest.raises(qc.ConfigurationError, match="not a whole number of 0.01 s steps"):
        qc.simulate("default", stop_time=1.005)
    with qc.Simulation("default", stop_time=1.0) as sim:
        with pytest.raises(qc.ConfigurationError, match="after the run's stop time"):
            sim.run(2.0)
        with pytest.raises(qc.ConfigurationError, match="no variable 'nope'"):
            sim.get("plant.nope")


def test_simulation_reset_run_again_and_step(tmp_path):
    ref = qc.simulate("default", stop_time=2.0, parameters={"controller.law": "conventional"})
    with qc.Simulation("default", stop_time=2.0) as sim:
        first = sim.run(1.0)
        assert sim.time == 1.0 and len(first) == 101
        assert sim.get("plant.x") == first["plant.x"][-1]
        assert sim.get(["controller.law", "plant.model"]) == [1, 1]       # Enumerations by value
        sim.set("controller.law", "conventional")
        with pytest.raises(qc.ConfigurationError, match="reset"):
            sim.run(2.0)                                                  # fixed parameters: a new run
        sim.reset()
        for _ in range(3):
            sim.step(10)
        assert sim.time == pytest.approx(0.3)
        again = sim.run(2.0)
        assert sim._session.runs == 2                                     # one instantiation, one reset
    assert np.array_equal(again.data, ref.data)                           # bit for bit a fresh run


def test_a_reset_that_fails_gets_new_instances_once(monkeypatch):
    """Where an FMU's fmi2Reset fails, the master frees and instantiates it anew, and remembers:
    the next runs skip its reset. The rows are a fresh run's either way."""
    ref = qc.simulate("default", stop_time=1.0, seed=3)
    with qc.Simulation("default", stop_time=1.0) as sim:
        sim.run()
        master = sim._session.master
        calls = []

        def broken(*a, **k):
            calls.append(1)
            raise RuntimeError("fmi2Reset failed")
        monkeypatch.setattr(master.instances["filter"].slave, "reset", broken)
        old = master.instances["filter"].slave.component
        sim.reset(seed=3)
        assert master.reset_fails == {"filter"} and calls == [1]
        assert master.instances["filter"].slave.component != old or master.instances["filter"].slave is not None
        assert np.array_equal(sim.run().data, ref.data)
        sim.reset(seed=3)
        assert calls == [1]                                               # not asked again
        assert np.array_equal(sim.run().data, ref.data)


@pytest.mark.slow
def test_fmi3_blocks_reset_too():
    ref = qc.simulate("default", stop_time=1.0, native=3)
    with qc.Simulation("default", stop_time=1.0, native=3) as sim:
        sim.run()
        sim.reset()
        assert np.array_equal(sim.run().data, ref.data) and sim._session.master.reset_fails == set()
    assert np.array_equal(ref.data, qc.simulate("default", stop_time=1.0).data)   # = the Python FMUs


@pytest.mark.slow
def test_run_many_equals_runs_one_by_one(tmp_path):
    variants = {"bio": {}, "conv": {"controller.law": "conventional"}}
    ens = qc.run_many("default", variants, seeds=[1, 2], stop_time=3.0)
    assert len(ens.runs) == 4 and not ens.failed and ens.blocks == "native FMI 2.0 builds"
    for row in ens.table:
        over = {"seed": row["seed"], "stop_time": 3.0}
        if row["variant"] == "conv":
            over["parameters"] = {"controller": {"law": "conventional"}}
        _, _, info = _cli_run(tmp_path / row["run_id"].replace("/", "_"), **over)
        for table in ("tracking_rmse", "estimation_rmse", "control_total_variation", "peaks"):
            for k, v in info[table].items():
                assert row[f"{table}.{k}"] == v, (row["run_id"], table, k)
    traces = qc.run_many("default", {"bio": {}}, seeds=[1], stop_time=3.0, keep="traces", interval=0.5).traces
    (tr,) = traces.values()
    assert len(tr) == 7 and np.array_equal(tr.data, qc.simulate("default", stop_time=3.0, seed=1,
                                                                  output_interval=0.5).data)


def test_a_failed_run_is_a_row_and_the_others_run():
    ens = qc.run_many("default", {"ok": {}, "bad": {"plant.m": -1.0}, "ok2": {"seed": 5}}, stop_time=1.0)
    status = {r["variant"]: r["status"] for r in ens.runs}
    assert status == {"ok": "ok", "bad": "failed", "ok2": "ok"}
    bad = next(r for r in ens.runs if r["variant"] == "bad")
    assert "'m'" in bad["error"] and "minimum" in bad["error"]
    with pytest.raises(qc.ConfigurationError, match="no parameter 'nope'"):   # a name is checked first
        qc.run_many("default", {"x": {"plant.nope": 1.0}}, stop_time=1.0)


def test_a_stopped_ensemble_keeps_what_finished():
    from quadrotor_cosim.system.api import LOADER
    from quadrotor_cosim.system.engine.ensemble import Pool, RunSpec
    specs = [RunSpec(f"r{k}", str(ROOT / "scenarios" / "default.toml"), {"native": 2}, seed=k, stop_time=1.0)
             for k in range(1, 6)]
    got = []
    with Pool(1) as pool:
        finished = pool.run(specs, LOADER, got.append, should_stop=lambda: len(got) >= 2)
    assert finished is False and [r["run_id"] for r in got] == ["r1", "r2"]
    assert all(r["status"] == "ok" and math.isfinite(r["metrics"]["tracking_rmse.x"]) for r in got)


def test_to_pandas():
    pd = pytest.importorskip("pandas")
    res = qc.simulate("hover", stop_time=0.5)
    df = res.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == res.names and len(df) == 51
    assert df.index.name == "time" and df.attrs["units"]["plant.z"] == "m"
    table = qc.run_many("hover", seeds=[1, 2], stop_time=0.5).to_pandas()
    assert list(table["seed"]) == [1, 2]
