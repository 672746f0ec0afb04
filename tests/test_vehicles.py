"""The report section on RotorPy's vehicles (system/vehicles.py, system/quadrotor/vehicles.py).

A two-cell study (our plant and the Hummingbird, two seeds, 10.5 s) through the section's own
driver: its numbers are those of runs made one by one through the API, its paired differences
are the per-seed differences, its text names what ran; the command refuses bad input before
anything is written.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rotorpy", reason="the optional extra rotorpy is not installed")

from quadrotor_cosim.system.quadrotor import vehicles as study  # noqa: E402

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
STOP = 10.5      # 0.5 s after the transient: enough for an RMSE after it


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("vehicles")
    p = study.Plan([1, 2], STOP, [study.Cell("main", "ours"), study.Cell("main", "hummingbird", "full", "vehicle")])
    saved = study.run(p, workers=1, progress=False)
    md = study.write(saved, out, "python system/vehicles.py (test)")
    return saved, md


@pytest.mark.slow
def test_numbers_are_those_of_single_runs(small):
    import quadrotor_cosim as qc
    saved, _ = small
    cell = study.Cell("main", "hummingbird", "full", "vehicle")
    for seed in (1, 2):
        one = qc.simulate("default", stop_time=STOP, seed=seed, parameters=study.overrides(cell)["parameters"],
                          components={"plant": {"fmu": study.PLANT_FMU}}, native=qc.native_available())
        r = one.metrics["tracking_rmse_after_transient"]
        assert saved["runs"][cell.name][str(seed)]["tracking"] == math.sqrt(r["x"] ** 2 + r["y"] ** 2 + r["z"] ** 2)
        e = one.metrics["estimation_rmse"]
        assert saved["runs"][cell.name][str(seed)]["est_position"] == math.sqrt(e["x"] ** 2 + e["y"] ** 2 + e["z"] ** 2)


@pytest.mark.slow
def test_paired_differences_are_per_seed(small):
    saved, _ = small
    cell = study.Cell("main", "hummingbird", "full", "vehicle")
    st = study.cell_stats(saved, cell, "tracking")
    mine, base = saved["runs"][cell.name], saved["runs"]["main/ours"]
    diffs = [mine[s]["tracking"] - base[s]["tracking"] for s in ("1", "2")]
    assert st["paired"]["differences"] == diffs
    assert st["paired"]["mean_difference"] == pytest.approx(sum(diffs) / 2, rel=1e-15)
    assert st["n"] == 2 and st["runs"] == 2


@pytest.mark.slow
def test_text_and_saved_runs(small):
    saved, md = small
    text = md.read_text()
    assert "| Hummingbird | on | on | the vehicle |" in text
    assert "our plant (`paper`, Table 1)" in text
    assert "2 runs on RotorPy" in text
    assert "ms per 0.01 s step" in text
    back = json.loads((md.parent / "runs.json").read_text())
    assert back["runs"] == json.loads(json.dumps(saved["runs"]))
    # the text again from the saved runs, without running: the same text
    again = study.write(back, md.parent / "again", "python system/vehicles.py (test)")
    assert again.read_text() == text


@pytest.mark.parametrize("args, expected", [
    (["--stop-time", "8"], "must be above the 10 s transient"),
    (["--seeds", "0"], "--seeds and --workers must be >= 1"),
    (["--tuning", "no/such/folder"], "no validation.md, validation.csv and evaluations.csv there"),
    (["--vehicles", "zeppelin"], "invalid choice"),
])
def test_bad_input_is_exit_2_before_anything_is_written(tmp_path, args, expected):
    out = tmp_path / "v"
    p = subprocess.run([sys.executable, "system/vehicles.py", "--out", str(out), *args], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stdout + p.stderr
    assert expected in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()
