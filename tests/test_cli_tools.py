"""Issue 26 items 3-6: inspect, validate, plot, the FMPy/cosim run options, shipped files by name,
the figures and the animation; real FMUs, real fmpy, real files of the formats named."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from quadrotor_cosim.system.build.library import ensure_built
from quadrotor_cosim.system.catalog import main as scenarios_main
from quadrotor_cosim.system.inspection import main as inspect_main
from quadrotor_cosim.system.interop import main as interop_main
from quadrotor_cosim.system.plot import main as plot_main, read_results
from quadrotor_cosim.system.run import main as run_main
from quadrotor_cosim.system.validate import main as validate_main

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmus():
    return ensure_built(["QuadrotorC", "TrajectoryC", "ASIF", "Quadrotor"])


def _csv(path: Path):
    names, data, _ = read_results(path)
    return names, data


# ----------------------------------------------------------------------------- inspect
def test_inspect_an_fmu_as_a_table_and_as_json(fmus, capsys):
    assert inspect_main([str(fmus["ASIF"]), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    v = {x["name"]: x for x in d["variables"]}
    assert d["fmi_version"] == "2.0" and d["model_identifier"] == "ASIF" and "linux64" in d["platforms"]
    assert v["x_meas"]["causality"] == "input" and v["x_meas"]["unit"] == "m"
    assert v["rule"]["type"] == "Enumeration" and set(v["rule"]["items"]) == {"variable_boundary", "switching"}
    assert inspect_main([str(fmus["ASIF"]), "--causality", "parameter", "--variables", "Q_*"]) == 0
    out = capsys.readouterr().out
    assert "Q_x" in out and "x_meas" not in out and "m2" in out


@pytest.mark.slow
def test_inspect_a_scenario_an_ssp_and_its_unpacked_folder(tmp_path, capsys):
    assert inspect_main(["helix_noise_conventional", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    params = {p["name"]: p for p in d["parameters"]}
    assert params["controller.law"]["value"] == "conventional"
    assert {"from": "plant.x", "to": "sensor.x", "factor": 1.0, "offset": 0.0} in d["connections"]
    ssp = tmp_path / "h.ssp"
    assert interop_main(["export", "hover", str(ssp)]) == 0
    capsys.readouterr()
    folder = tmp_path / "unpacked"
    zipfile.ZipFile(ssp).extractall(folder)
    for target in (ssp, folder, folder / "SystemStructure.ssd"):
        assert inspect_main([str(target), "--json"]) == 0
        s = json.loads(capsys.readouterr().out)
        assert [c["name"] for c in s["components"]] == ["plant"]
        assert s["components"][0]["parameters"]["thrust"] == pytest.approx(4.76766)


def test_inspect_refuses_a_file_that_is_none_of_them(tmp_path, capsys):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello = \n")
    assert inspect_main([str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err


# ----------------------------------------------------------------------------- validate
@pytest.mark.slow
def test_validate_fmus_systems_and_the_plant_contract(fmus, tmp_path, capsys):
    assert validate_main([str(fmus["QuadrotorC"]), "--contract", "plant"]) == 0
    assert validate_main([str(fmus["ASIF"]), "--contract", "plant"]) == 1
    out = capsys.readouterr().out
    assert "plant contract: thrust: missing" in out
    assert validate_main(["swap_plant_c", "--contract", "plant"]) == 0
    broken = tmp_path / "broken.fmu"   # the C plant without its binary and sources: cannot run here
    with zipfile.ZipFile(fmus["QuadrotorC"]) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith(("binaries/", "sources/")):
                zout.writestr(item, zin.read(item.filename))
    capsys.readouterr()
    assert validate_main([str(broken), "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert not d["ok"] and any("binaries/linux64/QuadrotorC.so" in p for p in d["problems"])
    bad = tmp_path / "bad.toml"
    bad.write_text('extends = "default.toml"\n[parameters.plant]\nm = -1.0\n')
    assert validate_main([str(bad)]) == 1
    assert "minimum" in capsys.readouterr().out


# ----------------------------------------------------------------------------- plot
def test_plot_our_csv_mat_mat5_and_hdf5_by_name_and_pattern(tmp_path, capsys):
    out = tmp_path / "run"
    assert run_main(["hover", "--stop-time", "0.5", "--no-plots", "--format", "mat", "--out", str(out)]) == 0
    names, want = _csv(out / "results.csv")
    got_names, got = _csv(out / "results.mat")           # the Dymola/OpenModelica layout, our reader
    idx = [got_names.index(n) for n in names]
    assert np.array_equal(got[:, idx], want)
    import DyMat                                         # an independent reader agrees
    assert np.array_equal(DyMat.DyMatFile(str(out / "results.mat")).data("plant.z"), want[:, names.index("plant.z")])
    for fmt in ("mat5", "hdf5"):
        if fmt == "hdf5":
            pytest.importorskip("h5py")
        o = tmp_path / fmt
        assert run_main(["hover", "--stop-time", "0.5", "--no-plots", "--format", fmt, "--out", str(o)]) == 0
        n2, d2 = _csv(o / ("results.mat" if fmt == "mat5" else "results.h5"))
        assert n2 == names and np.array_equal(d2, want)
    fig = tmp_path / "z.svg"
    assert plot_main([str(out / "results.mat"), "plant.z", "plant.rotor_*", "--out", str(fig)]) == 0
    assert fig.read_text().count("<svg") == 1 and "written" in capsys.readouterr().out
    assert plot_main([str(out / "results.csv"), "plant.nothing"]) == 2
    assert "no variable 'plant.nothing'" in capsys.readouterr().err


@pytest.mark.slow
def test_plot_another_tools_files(fmus, tmp_path, capsys):
    """FMPy's own CSV of a run of one FMU (bare variable names) and a system's result under a
    prefix, as OMSimulator writes them (root.plant.x): variables found, the figures drawn."""
    from fmpy import simulate_fmu
    from fmpy.util import write_csv
    res = simulate_fmu(str(fmus["TrajectoryC"]), stop_time=2.0, output_interval=0.01)
    fmpy_csv = tmp_path / "fmpy.csv"
    write_csv(str(fmpy_csv), res)
    fig = tmp_path / "fmpy.png"
    assert plot_main([str(fmpy_csv), "x_d", "y_*", "--out", str(fig)]) == 0 and fig.stat().st_size > 1000
    run = tmp_path / "run"
    assert run_main(["--stop-time", "1", "--no-plots", "--out", str(run)]) == 0
    text = (run / "results.csv").read_text().splitlines()
    header = ",".join(["time"] + [f"root.{c}" for c in text[0].split(",")[1:]])
    other = tmp_path / "oms.csv"
    other.write_text("\n".join([header] + text[1:]) + "\n")
    figs = tmp_path / "figs"
    capsys.readouterr()
    assert plot_main([str(other), "plant.x", "--out", str(tmp_path / "x.png")]) == 0
    assert plot_main([str(other), "--figures", "--out", str(figs)]) == 0
    written = {p.stem for p in figs.iterdir()}
    assert {"path3d", "attitude", "velocity", "rotor_speeds", "inputs", "innovations", "tracking_error",
            "estimation_error"} <= written, written


# ----------------------------------------------------------------------------- run options
def test_input_file_is_applied_as_fmpy_applies_it(fmus, tmp_path):
    """The C plant alone with its thrust from a CSV (a ramp, a step at 0.5 s given twice):
    our rows equal FMPy's simulate_fmu with the same signals to round-off (FMPy's time points are
    k * 0.01 in floating point, ours the exact decimals: the interpolated thrust differs by ~1e-17)."""
    from fmpy import simulate_fmu
    signals = np.array([(0.0, 4.0), (0.3, 4.5), (0.5, 4.8), (0.5, 6.0), (1.0, 6.0)],
                       dtype=[("time", float), ("thrust", float)])
    csv = tmp_path / "in.csv"
    csv.write_text("time,thrust\n" + "".join(f"{float(t)!r},{float(u)!r}\n" for t, u in signals))
    out = tmp_path / "ours"
    assert run_main([str(fmus["QuadrotorC"]), "--stop-time", "1", "--input-file", str(csv), "--output", "*.z",
                     "--output", "*.vz", "--out", str(out)]) == 0
    names, ours = _csv(out / "results.csv")
    theirs = simulate_fmu(str(fmus["QuadrotorC"]), stop_time=1.0, output_interval=0.01, input=signals,
                          output=["z", "vz"])
    assert names == ["time", "QuadrotorC.z", "QuadrotorC.vz"] and len(theirs) == len(ours)
    assert np.allclose(ours[:, 1], theirs["z"], rtol=0, atol=1e-12)
    assert np.allclose(ours[:, 2], theirs["vz"], rtol=0, atol=1e-12)
    late = ours[:, 0] > 0.5      # after the step: the thrust of after the event, as FMPy's
    assert np.all(np.diff(ours[late, 2]) / 0.01 > 2.0)   # 6 N on 0.486 kg: 2.5 m/s2 up (4.8 N: 0.07)
    assert not np.all(ours[:, 2] == 0)      # the thrust moved the plant: the inputs were applied


def test_start_time_step_output_interval_and_bad_values(fmus, tmp_path, capsys):
    from fmpy import simulate_fmu
    out = tmp_path / "t"
    assert run_main([str(fmus["TrajectoryC"]), "--start-time", "2", "--stop-time", "3", "--step", "0.005",
                     "--output", "*.x_d", "--output-interval", "0.05", "--out", str(out)]) == 0
    names, ours = _csv(out / "results.csv")
    assert ours[0, 0] == 2.0 and ours[-1, 0] == 3.0 and len(ours) == 21
    theirs = simulate_fmu(str(fmus["TrajectoryC"]), start_time=2.0, stop_time=3.0, output_interval=0.05,
                          step_size=0.005, output=["x_d"])
    assert np.allclose(ours[:, 1], theirs["x_d"], rtol=0, atol=1e-12)
    for bad, what in ((["--step", "0.003"], "not a whole number of 0.003 s steps"),
                      (["--output-interval", "0.015"], "--output-interval 0.015"),
                      (["--output", "plant.nothing*"], "matches no")):
        assert run_main(["hover", "--stop-time", "1", "--out", str(tmp_path / "never"), *bad]) == 2
        assert what in capsys.readouterr().err
        assert not (tmp_path / "never").exists()


def test_timeout_stops_a_paced_run_and_keeps_its_rows(tmp_path, capsys):
    """A run paced at real time cannot reach 20 s within a 1 s timeout: it stops, exit 1, its
    rows kept as an incomplete result (no wall-clock bound is asserted)."""
    out = tmp_path / "to"
    assert run_main(["hover", "--stop-time", "20", "--real-time", "1", "--timeout", "1", "--no-plots",
                     "--out", str(out)]) == 1
    assert "--timeout" in capsys.readouterr().err
    info = json.loads((out / "metrics.json").read_text())
    assert not info["complete"] and "--timeout" in info["error"] and 0 < info["steps_done"] < 2000
    assert (out / "results.incomplete.csv").is_file()


def test_unpacked_ssp_folder_and_ssd_file_run_as_the_archive(tmp_path, capsys):
    ssp = tmp_path / "h.ssp"
    assert interop_main(["export", "hover", str(ssp)]) == 0
    folder = tmp_path / "unpacked"
    zipfile.ZipFile(ssp).extractall(folder)
    runs = {}
    for label, target in (("ssp", ssp), ("folder", folder), ("ssd", folder / "SystemStructure.ssd")):
        out = tmp_path / label
        assert run_main([str(target), "--stop-time", "0.5", "--no-plots", "--out", str(out)]) == 0
        runs[label] = _csv(out / "results.csv")
    assert runs["folder"][0] == runs["ssp"][0] == runs["ssd"][0]
    assert np.array_equal(runs["folder"][1], runs["ssp"][1]) and np.array_equal(runs["ssd"][1], runs["ssp"][1])
    ssv = tmp_path / "p.ssv"
    from quadrotor_cosim.system.engine.ssp import write_ssv
    write_ssv(ssv, "p", [("thrust", "Real", 1.0)])
    assert run_main([str(ssv), "--out", str(tmp_path / "never")]) == 2
    err = capsys.readouterr().err
    assert "SSP parameter set" in err and "malformed TOML" not in err


def test_native_runs_have_their_own_default_folder(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr("quadrotor_cosim.system.run.OUT", tmp_path / "out")   # not the checkout's out/
    assert run_main(["hover", "--native", "--stop-time", "0.1", "--no-plots"]) == 0
    folder = Path(capsys.readouterr().out.strip().splitlines()[-1].split("output folder: ")[1])
    assert folder.name == "hover-native"


# ----------------------------------------------------------------------------- shipped files
def test_a_copied_scenario_and_sweep_run_where_they_are_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert scenarios_main(["copy", "hover", "my.toml"]) == 0
    assert scenarios_main(["copy", "hover", "my.toml"]) == 2           # never overwritten
    assert 'ssd = "plant_only.ssd"' in (tmp_path / "my.toml").read_text()
    assert run_main(["my.toml", "--stop-time", "0.2", "--no-plots", "--out", "o"]) == 0
    assert scenarios_main(["copy", "seeds_and_scale", "sw.toml", "--kind", "sweep"]) == 0
    from quadrotor_cosim.system.engine.sweep_file import load_sweep
    assert load_sweep(tmp_path / "sw.toml").scenario == ROOT / "scenarios" / "default.toml"
    capsys.readouterr()
    assert scenarios_main(["list"]) == 0
    out = capsys.readouterr().out
    assert "hover" in out and "seeds_and_scale" in out and "pareto" in out
    bad = tmp_path / "moved.toml"        # a relative SSD path that is not there: the hint names the fix
    bad.write_text('ssd = "../system/quadrotor/quadrotor.ssd"\nstop_time = 1.0\n')
    assert run_main([str(bad), "--out", "never"]) == 2
    assert "named by its file name alone: plant_only.ssd, quadrotor.ssd" in capsys.readouterr().err


# ----------------------------------------------------------------------------- animation
@pytest.mark.slow
@pytest.mark.parametrize("writer", ["mp4", "gif"])
def test_the_animation_decodes_to_frames_of_the_vehicle(tmp_path, monkeypatch, writer):
    from quadrotor_cosim.system.quadrotor import animation
    run = tmp_path / "run"
    assert run_main(["--stop-time", "2", "--no-plots", "--out", str(run)]) == 0   # 2 s: 25 frames in real time
    names, data = _csv(run / "results.csv")
    if writer == "gif":
        monkeypatch.setattr(animation, "ffmpeg", lambda: None)
    elif animation.ffmpeg() is None:
        pytest.skip("no ffmpeg (extra animate, or Debian's ffmpeg)")
    path = animation.animate(names, data, tmp_path)
    assert path.suffix == f".{writer}"
    if writer == "gif":
        from PIL import Image
        im = Image.open(path)
        im.seek(im.n_frames - 1)
        frame = np.asarray(im.convert("RGB"))
        assert im.n_frames == 2 * animation.FPS + 1       # real time: a frame every 1/FPS s, both ends
    else:
        iio = pytest.importorskip("imageio.v3")
        frame = iio.imread(path, index=10)
    assert frame.ndim == 3 and frame.shape[0] > 100 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 20
