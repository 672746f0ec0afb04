"""Output folders that never delete what is not ours (issue 28, item 1).

A result lists its files in manifest.json; a run replaces only such a folder and refuses one
that holds anything else, its own inputs, or lies inside another run's output; mount points
(a real tmpfs, a real bind mount) and symbolic links keep every computed result; a failed or
interrupted run never replaces a complete result; a failure of the MAT/HDF5 copy never touches
the complete CSV. Each case is a row of docs/reliability.md (``O``).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hostile import build_hostile_c, hostile_system
from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


@pytest.fixture(scope="module")
def fx(tmp_path_factory, fixture_fmus):
    d = tmp_path_factory.mktemp("out_fmus")
    return {"ramp": fixture_fmus["FxRamp"], "c": build_hostile_c(d), "faulty": fixture_fmus["FxFaulty"]}


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _good(tmp_path, fx, name="good.toml", stop_time=0.2) -> Path:
    return hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name=name, stop_time=stop_time)


def _run(capsys, *args) -> tuple[int, str]:
    rc = run_main([*map(str, args), "--no-plots"])
    return rc, capsys.readouterr().err


@pytest.fixture
def mount(tmp_path):
    """mount(kind, where, *options): a real tmpfs or bind mount (the tests run as root); skipped
    where mounting is refused."""
    mounted = []

    def do(args: list[str], where: Path) -> Path:
        where.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(["mount", *args, str(where)], capture_output=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount ({' '.join(args)}): {r.stderr.decode().strip()}")
        mounted.append(where)
        return where
    yield do
    for m in reversed(mounted):
        subprocess.run(["umount", "-l", str(m)], capture_output=True)


def test_a_result_lists_its_files_and_the_next_run_replaces_only_those(capsys, tmp_path, fx):
    p = _good(tmp_path, fx)
    out = tmp_path / "out"
    assert _run(capsys, p, "--out", out, "--format", "mat")[0] == 0
    listed = json.loads((out / "manifest.json").read_text())["files"]
    assert listed == sorted(x.name for x in out.iterdir()) and "results.mat" in listed
    assert _run(capsys, p, "--out", out)[0] == 0
    assert not (out / "results.mat").exists()          # ours from the run before: replaced
    assert json.loads((out / "manifest.json").read_text())["files"] == sorted(x.name for x in out.iterdir())


def test_a_users_file_in_a_result_folder_is_named_and_nothing_is_touched(capsys, tmp_path, fx):
    p = _good(tmp_path, fx)
    out = tmp_path / "out"
    assert _run(capsys, p, "--out", out)[0] == 0
    (out / "notes.txt").write_text("keep me")
    (out / "figures").mkdir()
    before = snapshot(out)
    rc, err = _run(capsys, p, "--out", out)
    assert rc == 2 and "holds files that are not the result of a run of ours (figures/, notes.txt)" in err, err
    assert "Traceback" not in err and snapshot(out) == before


def test_an_output_folder_holding_the_runs_own_inputs_is_refused(capsys, tmp_path, fx):
    """The scenario (and its SSD) inside the folder it would replace, in an empty folder too."""
    out = tmp_path / "out"
    out.mkdir()
    p = _good(out, fx, name="inside.toml")
    before = snapshot(out)
    rc, err = _run(capsys, p, "--out", out)
    assert rc == 2 and f"contains {p.resolve()}, an input of this run" in err, err
    assert snapshot(out) == before
    fmu_home = tmp_path / "fmus"
    fmu_home.mkdir()
    (fmu_home / "FxRamp.fmu").write_bytes(fx["ramp"].read_bytes())   # an FMU inside --out
    q = hostile_system(tmp_path, fmu_home / "FxRamp.fmu", fx["c"], {"mode": 0}, name="q.toml", stop_time=0.1)
    rc, err = _run(capsys, q, "--out", fmu_home)
    assert rc == 2 and "FxRamp.fmu, an input of this run" in err and (fmu_home / "FxRamp.fmu").is_file(), err


def test_an_output_folder_inside_or_around_another_runs_output_is_refused(capsys, tmp_path, fx):
    p = _good(tmp_path, fx)
    outer = tmp_path / "outer"
    assert _run(capsys, p, "--out", outer)[0] == 0
    before = snapshot(outer)
    rc, err = _run(capsys, p, "--out", outer / "inner")
    assert rc == 2 and f"lies inside {outer}, the output of another run" in err, err
    assert snapshot(outer) == before and not (outer / "inner").exists()
    around = tmp_path / "around"
    assert _run(capsys, p, "--out", around / "run1")[0] == 0
    rc, err = _run(capsys, p, "--out", around)
    assert rc == 2 and "run1/ (the output of another run)" in err, err
    assert (around / "run1" / "results.csv").is_file()


def test_a_run_published_inside_a_running_runs_folder_survives_its_publish(capsys, tmp_path, fx):
    """The outer folder did not exist when its run started, so nothing could be refused: the
    inner run publishes into it meanwhile; the outer run then commits file by file and the inner
    result stays (both labelled: the outer interrupted, the inner complete)."""
    slow = _good(tmp_path, fx, name="slow.toml", stop_time=100000.0)
    outer = tmp_path / "o"
    proc = subprocess.Popen([PY, str(ROOT / "system" / "run.py"), str(slow), "--out", str(outer), "--no-plots"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob(".o.staging-*/results.csv.part")):
            assert time.monotonic() < deadline and proc.poll() is None, "the outer run did not start"
            time.sleep(0.05)
        assert _run(capsys, _good(tmp_path, fx), "--out", outer / "inner")[0] == 0
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert json.loads((outer / "metrics.json").read_text())["complete"] is False
    assert json.loads((outer / "inner" / "metrics.json").read_text())["complete"] is True
    assert (outer / "inner" / "results.csv").is_file() and (outer / "results.incomplete.csv").is_file()


@pytest.mark.parametrize("kind", ["tmpfs", "bind"])
def test_a_mount_point_as_output_folder_keeps_every_result(capsys, tmp_path, fx, mount, kind):
    """A mount point cannot be renamed (EBUSY): the result is committed into it file by file.
    tmpfs: its own file system (staging inside it); bind: the same file system, where the rename
    fails only when tried."""
    p = _good(tmp_path, fx)
    out = tmp_path / "mnt"
    if kind == "tmpfs":
        mount(["-t", "tmpfs", "-o", "size=4m", "tmpfs"], out)
    else:
        src = tmp_path / "bindsrc"
        src.mkdir()
        mount(["--bind", str(src)], out)
    for _ in range(2):
        rc, err = _run(capsys, p, "--out", out)
        assert rc == 0 and "Traceback" not in err, err
        assert json.loads((out / "metrics.json").read_text())["complete"] is True
        assert len((out / "results.csv").read_text().splitlines()) == 22
    assert not [x for x in out.iterdir() if "staging" in x.name or "part" in x.name]
    assert not [x for x in tmp_path.iterdir() if "staging" in x.name or "unpublished" in x.name]


def test_a_symlinked_output_folder_stays_a_link_to_the_result(capsys, tmp_path, fx):
    p = _good(tmp_path, fx)
    target = tmp_path / "real"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    for _ in range(2):
        assert _run(capsys, p, "--out", link)[0] == 0
        assert link.is_symlink() and os.readlink(link) == str(target)
        assert (target / "results.csv").is_file()
    assert not [x for x in tmp_path.iterdir() if "staging" in x.name or x.name.startswith(".link")]


def _faulty(tmp_path, fx) -> Path:
    from quadrotor_cosim.system.engine.ssp import write_ssd
    write_ssd(tmp_path / "faulty.ssd", "faulty",
              [{"name": "src", "source": str(fx["ramp"]), "connectors": [("y", "output", "Real", "m")]},
               {"name": "bad", "source": str(fx["faulty"]), "connectors": [("u", "input", "Real", "m")],
                "parameters": [("fail_time", "Real", 0.3)]}],
              [("src", "y", "bad", "u")])
    p = tmp_path / "faulty.toml"
    p.write_text('ssd = "faulty.ssd"\nstop_time = 1.0\noutputs = ["src.y", "bad.y"]\n')
    return p


def test_a_failed_run_keeps_the_complete_result_and_puts_its_rows_beside_it(capsys, tmp_path, fx):
    """Crash-only: the previous complete result and the new partial one, both labelled."""
    out = tmp_path / "out"
    assert _run(capsys, _good(tmp_path, fx), "--out", out)[0] == 0
    before = snapshot(out)
    rc, err = _run(capsys, _faulty(tmp_path, fx), "--out", out)
    assert rc == 1 and "component bad: fmi2DoStep failed at t = 0.3 s" in err, err
    beside = tmp_path / "out.incomplete"
    assert f"partial results kept in {beside}; the complete result in {out} is unchanged" in err, err
    assert snapshot(out) == before
    assert json.loads((beside / "metrics.json").read_text())["complete"] is False
    assert len((beside / "results.incomplete.csv").read_text().splitlines()) == 32
    # the next complete run replaces the complete result; the partial one stays, labelled
    assert _run(capsys, _good(tmp_path, fx), "--out", out)[0] == 0
    assert (beside / "results.incomplete.csv").is_file()


def test_a_comma_in_a_component_name_reaches_every_format(capsys, tmp_path, fx):
    """The MAT v5, Dymola MAT and HDF5 copies read the RFC 4180 header (the complete result was
    deleted before)."""
    import h5py
    import scipy.io

    from quadrotor_cosim.system.engine.ssp import write_ssd
    write_ssd(tmp_path / "comma.ssd", "comma",
              [{"name": "src,1", "source": str(fx["ramp"]), "connectors": [("y", "output", "Real", "m")]},
               {"name": "b", "source": str(fx["c"]), "connectors": [("u", "input", "Real", "m")]}],
              [("src,1", "y", "b", "u")])
    p = tmp_path / "comma.toml"
    p.write_text('ssd = "comma.ssd"\nstop_time = 0.1\n')
    for fmt in ("mat5", "mat", "hdf5"):
        out = tmp_path / fmt
        rc, err = _run(capsys, p, "--out", out, "--format", fmt)
        assert rc == 0, err
        assert (out / "results.csv").is_file()
    m = scipy.io.loadmat(tmp_path / "mat5" / "results.mat")
    assert [str(x[0]) for x in m["names"].ravel()] == ["time", "src,1.y"] and m["data"].shape == (11, 2)
    with h5py.File(tmp_path / "hdf5" / "results.h5") as f:
        assert list(f["results"].attrs["names"]) == ["time", "src,1.y"] and f["results/src,1.y"].shape == (11,)


def _used_bytes(folder: Path) -> int:
    st = os.statvfs(folder)
    return (st.f_blocks - st.f_bfree) * st.f_frsize


def test_a_mat_copy_that_does_not_fit_leaves_the_complete_csv(capsys, tmp_path, mount):
    """A tmpfs sized for the run's CSV, metrics and manifest but not for its MAT copy (measured
    on the default scenario's two rows: the MAT file holds every column's description): exit 1,
    the complete results.csv and metrics.json published, no partial MAT file."""
    scenario = ROOT / "scenarios" / "default.toml"
    probe = mount(["-t", "tmpfs", "-o", "size=8m", "tmpfs"], tmp_path / "probe")
    assert _run(capsys, scenario, "--out", probe / "o", "--stop-time", "0.01")[0] == 0
    csv_only = _used_bytes(probe)
    assert _run(capsys, scenario, "--out", probe / "m", "--stop-time", "0.01", "--format", "mat")[0] == 0
    mat = (probe / "m" / "results.mat").stat().st_size
    page = 4096
    assert mat > 6 * page, "the MAT copy must be larger than the slack given below"
    small = mount(["-t", "tmpfs", "-o", f"size={csv_only + 3 * page}", "tmpfs"], tmp_path / "small")
    rc, err = _run(capsys, scenario, "--out", small / "o", "--stop-time", "0.01", "--format", "mat")
    assert rc == 1 and "--format mat copy failed: No space left on device" in err, err
    assert "the complete results.csv and metrics.json are in" in err and "Traceback" not in err
    info = json.loads((small / "o" / "metrics.json").read_text())
    assert info["complete"] is True and "No space left on device" in info["format_error"]
    assert len((small / "o" / "results.csv").read_text().splitlines()) == 3
    assert not list((small / "o").glob("*.part")) and not (small / "o" / "results.mat").exists()


def test_a_full_stdout_after_a_complete_run_is_still_exit_0(tmp_path, fx):
    p = _good(tmp_path, fx)
    with open("/dev/full", "w") as full:
        proc = subprocess.run([PY, str(ROOT / "system" / "run.py"), str(p), "--out", str(tmp_path / "o"),
                               "--no-plots"], stdout=full, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                              timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "the standard output cannot be written (No space left on device)" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["complete"] is True
