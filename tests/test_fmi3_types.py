"""FMI 3.0 and SSP completeness (issue 28, item 6).

A real FMI 3.0 FMU (tests/fixtures/types_fmi3: Float64, Float32, Int32, UInt64, Boolean and an
array) run alone records its outputs; Float32 variables are exchanged, recorded and set, the
integer types set and recorded; an array and an integer connection are refused before the run
naming the variable; an SSD's DefaultExperiment startTime is honoured (an .ssp) or refused (a
scenario that says no start_time). Rows of docs/reliability.md (``F``).
"""
from __future__ import annotations

import csv
import shutil
import zipfile
from pathlib import Path

import pytest

from hostile import build_types_fmi3
from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, fixture_fmus):
    d = tmp_path_factory.mktemp("types3")
    return {"types": build_types_fmi3(d), "ramp": fixture_fmus["FxRamp"], "gain": fixture_fmus["FxGain"]}


def _rows(path: Path) -> tuple[list[str], list[list[float]]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [[float(x) for x in r] for r in rows[1:]]


def test_an_fmi3_fmu_run_alone_records_its_outputs(capsys, tmp_path, fmus):
    """Float64, Float32 and the integers (as doubles); the array output is not a column. It
    recorded only time before."""
    rc = run_main([str(fmus["types"]), "--out", str(tmp_path / "o"), "--no-plots"])
    assert rc == 0, capsys.readouterr().err
    header, rows = _rows(tmp_path / "o" / "results.csv")
    assert header == ["time", "FxTypes3.y", "FxTypes3.y32", "FxTypes3.count", "FxTypes3.total"]
    assert len(rows) == 6                      # its DefaultExperiment: 0.5 s at 0.1 s
    for k, (t, y, y32, count, total) in enumerate(rows):
        assert (y, y32, count, total) == (1.5, 0.75, 2.0 * k, 7.0 + 2 * k)


@pytest.mark.slow
def test_a_native_fmi3_fmu_run_alone_records_its_outputs(capsys, tmp_path):
    from quadrotor_cosim.system.build.library import ensure_built
    fmu = ensure_built(["TrajectoryC_FMI3"])["TrajectoryC_FMI3"]
    assert run_main([str(fmu), "--out", str(tmp_path / "o"), "--no-plots", "--stop-time", "0.1"]) == 0
    header, rows = _rows(tmp_path / "o" / "results.csv")
    assert len(header) > 10, header                     # every Float64 output, not time alone
    assert len(rows) == 11 and any(any(v != 0.0 for v in r[1:]) for r in rows)


def _system(tmp_path: Path, fmus, extra_links=(), scenario_extra: str = "", name="s") -> Path:
    """FxRamp (FMI 2.0, Float64 y) -> FxTypes3.u32 (Float32) and .u; FxTypes3.y32 (Float32) ->
    FxGain.u (FMI 2.0)."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    write_ssd(tmp_path / f"{name}.ssd", name,
              [{"name": "src", "source": str(fmus["ramp"]), "connectors": [("y", "output", "Real", "m")]},
               {"name": "t3", "source": str(fmus["types"]),
                "connectors": [("u", "input", "Real", None), ("u32", "input", "Real", None),
                               ("y", "output", "Real", None), ("y32", "output", "Real", None),
                               ("count", "output", "Integer", None), ("arr", "output", "Real", None)]},
               {"name": "gain", "source": str(fmus["gain"]),
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")]}],
              [("src", "y", "t3", "u"), ("src", "y", "t3", "u32"), ("t3", "y32", "gain", "u"), *extra_links])
    p = tmp_path / f"{name}.toml"
    p.write_text(f'ssd = "{name}.ssd"\nstop_time = 0.3\n' + scenario_extra)
    return p


def test_float32_and_integer_variables_are_exchanged_set_and_recorded(capsys, tmp_path, fmus):
    p = _system(tmp_path, fmus, scenario_extra='outputs = ["t3.y", "t3.count", "t3.total", "gain.y"]\n'
                                               '[parameters.t3]\nk = 2.0\nn = 3\nbig = 1099511627776\nflag = true\n')
    rc = run_main([str(p), "--out", str(tmp_path / "o"), "--no-plots"])
    assert rc == 0, capsys.readouterr().err
    header, rows = _rows(tmp_path / "o" / "results.csv")
    col = {n: i for i, n in enumerate(header)}
    import numpy as np

    from quadrotor_cosim.system.engine.description import describe
    k = float(describe(fmus["gain"], "gain").vars["k"].start)
    for r in rows:
        u = r[col["src.y"]]
        assert r[col["t3.y32"]] == float(np.float32(np.float32(u) + np.float32(0.5)))   # Float32 in and out
        assert r[col["gain.y"]] == k * r[col["t3.y32"]]        # a Float32 output into an FMI 2.0 input
        assert r[col["t3.y"]] == 2.0 * u                       # the Float32 parameter k = 2
    steps = [r[col["t3.count"]] for r in rows]
    assert steps == [3.0 * k for k in range(len(rows))]        # the Int32 parameter n = 3
    assert [r[col["t3.total"]] for r in rows] == [2.0 ** 40 + s for s in steps]   # UInt64 big = 2^40


@pytest.mark.parametrize("change,pattern", [
    ('outputs = ["t3.arr"]\n', r"'arr' is an array variable \(3 values\) of FxTypes3\.fmu; this master exchanges, "
                               r"records and sets scalar variables only"),
])
def test_an_array_variable_is_refused_naming_it(capsys, tmp_path, fmus, change, pattern):
    import re
    p = _system(tmp_path, fmus, scenario_extra=change)
    rc = run_main([str(p), "--out", str(tmp_path / "o"), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and re.search(pattern, err), err
    assert not (tmp_path / "o").exists()


def test_an_array_or_integer_connection_is_refused_naming_the_variable(capsys, tmp_path, fmus):
    for link, pattern in ((("t3", "arr", "gain", "u"), "'arr' is an array variable (3 values)"),
                          (("t3", "count", "gain", "u"), "type mismatch, t3.count is Int32 and gain.u is Real")):
        from quadrotor_cosim.system.engine.ssp import write_ssd
        write_ssd(tmp_path / "bad.ssd", "bad",
                  [{"name": "t3", "source": str(fmus["types"]),
                    "connectors": [("arr", "output", "Real", None), ("count", "output", "Integer", None)]},
                   {"name": "gain", "source": str(fmus["gain"]), "connectors": [("u", "input", "Real", "m")]}],
                  [link])
        (tmp_path / "bad.toml").write_text('ssd = "bad.ssd"\nstop_time = 0.1\n')
        rc = run_main([str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o"), "--no-plots"])
        err = capsys.readouterr().err
        assert rc == 2 and pattern in err, err


def _with_start(ssd: Path, start: float, stop: float) -> None:
    text = ssd.read_text()
    assert 'startTime="0.0"' in text
    ssd.write_text(text.replace('startTime="0.0"', f'startTime="{start!r}"').replace(
        'stopTime="0.3"', f'stopTime="{stop!r}"'))


def test_an_ssd_start_time_is_refused_unless_the_scenario_says_one(capsys, tmp_path, fixture_fmus):
    from quadrotor_cosim.system.engine.ssp import write_ssd
    write_ssd(tmp_path / "st.ssd", "st",
              [{"name": "src", "source": str(fixture_fmus["FxRamp"]), "connectors": [("y", "output", "Real", "m")]},
               {"name": "gain", "source": str(fixture_fmus["FxGain"]),
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")]}],
              [("src", "y", "gain", "u")], stop_time=0.3)
    _with_start(tmp_path / "st.ssd", 1.0, 1.3)
    (tmp_path / "st.toml").write_text('ssd = "st.ssd"\nstop_time = 1.3\n')
    rc = run_main([str(tmp_path / "st.toml"), "--out", str(tmp_path / "o"), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and "st.ssd: its DefaultExperiment starts at startTime = 1.0 s" in err, err
    assert "says no start_time (it would start at 0 s)" in err and not (tmp_path / "o").exists()
    (tmp_path / "st.toml").write_text('ssd = "st.ssd"\nstart_time = 1.0\nstop_time = 1.3\n')
    assert run_main([str(tmp_path / "st.toml"), "--out", str(tmp_path / "o"), "--no-plots"]) == 0
    _, rows = _rows(tmp_path / "o" / "results.csv")
    assert rows[0][0] == 1.0 and rows[-1][0] == 1.3


def test_an_ssp_default_experiment_is_honoured(capsys, tmp_path, fixture_fmus):
    """An .ssp runs from its startTime to its stopTime (the start was ignored before)."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    src = tmp_path / "src"
    (src / "resources").mkdir(parents=True)
    for m in ("FxRamp", "FxGain"):
        shutil.copyfile(fixture_fmus[m], src / "resources" / f"{m}.fmu")
    write_ssd(src / "SystemStructure.ssd", "st",
              [{"name": "src", "source": "resources/FxRamp.fmu", "connectors": [("y", "output", "Real", "m")]},
               {"name": "gain", "source": "resources/FxGain.fmu",
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")]}],
              [("src", "y", "gain", "u")], stop_time=0.3)
    _with_start(src / "SystemStructure.ssd", 2.0, 2.5)
    archive = tmp_path / "st.ssp"
    with zipfile.ZipFile(archive, "w") as zf:
        for f in sorted(src.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(src).as_posix())
    rc = run_main([str(archive), "--out", str(tmp_path / "o"), "--no-plots"])
    assert rc == 0, capsys.readouterr().err
    _, rows = _rows(tmp_path / "o" / "results.csv")
    assert rows[0][0] == 2.0 and rows[-1][0] == 2.5 and len(rows) == 51
