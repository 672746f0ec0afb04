"""Caches that are verified (issue 28, item 2).

An archive's extraction, a built FMU, a configured build and a compiled engine library each carry
the sha256 of what they were made from and of their files, are checked before use and made again
when damaged, half-written or replaced; concurrent builders are safe; the toolchain is part of an
FMU's staleness (mingw-w64 appearing gives a native FMU its win64 binary); an edited .ssp or .fmu
runs into its own output folder again. Rows of docs/reliability.md (``C``).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable


def _ssp(tmp_path: Path, fixture_fmus, k: float = -1.5, name="chain.ssp") -> Path:
    """An SSP archive: FxRamp -> FxGain(k), the FMUs under resources/."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    d = tmp_path / f"{name}.src"
    (d / "resources").mkdir(parents=True, exist_ok=True)
    for m in ("FxRamp", "FxGain"):
        shutil.copyfile(fixture_fmus[m], d / "resources" / f"{m}.fmu")
    write_ssd(d / "SystemStructure.ssd", "chain",
              [{"name": "src", "source": "resources/FxRamp.fmu", "connectors": [("y", "output", "Real", "m")]},
               {"name": "gain", "source": "resources/FxGain.fmu",
                "connectors": [("u", "input", "Real", "m"), ("y", "output", "Real", "m")],
                "parameters": [("k", "Real", k)]}],
              [("src", "y", "gain", "u")], stop_time=0.3)
    archive = tmp_path / name
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(d.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(d).as_posix())
    return archive


@pytest.fixture
def cache(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("QUADROTOR_COSIM_CACHE", str(root))
    return root


def _run(capsys, *args) -> tuple[int, str]:
    rc = run_main([*map(str, args), "--no-plots"])
    return rc, capsys.readouterr().err


def _extraction(cache: Path) -> Path:
    (folder,) = (cache / "inputs").glob("chain-ssp-*/ssp")
    return folder


@pytest.mark.parametrize("damage", ["replaced", "truncated", "half-extracted", "record"])
def test_a_damaged_archive_extraction_is_made_again(capsys, tmp_path, cache, fixture_fmus, damage):
    archive = _ssp(tmp_path, fixture_fmus)
    assert _run(capsys, archive, "--out", tmp_path / "a")[0] == 0
    reference = (tmp_path / "a" / "results.csv").read_bytes()
    folder = _extraction(cache)
    gain = folder / "resources" / "FxGain.fmu"
    if damage == "replaced":          # another FMU under the same name: a different result if used
        shutil.copyfile(fixture_fmus["FxRamp"], gain)
    elif damage == "truncated":
        gain.write_bytes(gain.read_bytes()[:100])
    elif damage == "half-extracted":
        gain.unlink()
    else:
        (folder / ".qcosim-cache.json").write_text("{")
    rc, err = _run(capsys, archive, "--out", tmp_path / "b")
    assert rc == 0, err
    assert (tmp_path / "b" / "results.csv").read_bytes() == reference
    assert (folder / "resources" / "FxGain.fmu").read_bytes() == fixture_fmus["FxGain"].read_bytes()
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".ssp.")]


@pytest.mark.slow
def test_a_dead_extractors_partial_folder_is_removed_and_concurrent_runs_agree(tmp_path, cache, fixture_fmus):
    archive = _ssp(tmp_path, fixture_fmus)
    procs = [subprocess.Popen([PY, str(ROOT / "system" / "run.py"), str(archive), "--out", str(tmp_path / f"o{i}"),
                               "--no-plots"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=dict(os.environ, QUADROTOR_COSIM_CACHE=str(cache)))
             for i in range(3)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], outs
    assert len({(tmp_path / f"o{i}" / "results.csv").read_bytes() for i in range(3)}) == 1
    work = _extraction(cache).parent
    dead = subprocess.Popen([PY, "-c", "pass"])
    dead.wait()
    leftover = work / f".ssp.part-{dead.pid}-x"
    (leftover / "resources").mkdir(parents=True)
    shutil.rmtree(_extraction(cache))                     # the next run must extract again
    proc = subprocess.run([PY, str(ROOT / "system" / "run.py"), str(archive), "--out", str(tmp_path / "o9"),
                           "--no-plots"], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, QUADROTOR_COSIM_CACHE=str(cache)))
    assert proc.returncode == 0, proc.stderr
    assert not leftover.exists()


@pytest.mark.parametrize("kind", ["ssp", "fmu"])
def test_an_edited_archive_reruns_into_its_own_folder(capsys, tmp_path, cache, fixture_fmus, kind):
    """The result belongs to the archive's path, not to its content: an edit runs into the same
    --out (it was refused as 'another scenario' before) and has the same default folder."""
    from quadrotor_cosim.system.engine import inputs, manifest, staging
    from quadrotor_cosim.system.project import OUT, SCENARIOS, load_scenario, resolve
    if kind == "ssp":
        path = _ssp(tmp_path, fixture_fmus, k=-1.5)
    else:
        path = tmp_path / "gain.fmu"
        shutil.copyfile(fixture_fmus["FxRamp"], path)
    out = tmp_path / "o"
    assert _run(capsys, path, "--out", out)[0] == 0
    first = (out / "results.csv").read_bytes()
    default_before = staging.default_out(inputs.load(str(path), {}, [], load_scenario, resolve).source, OUT, SCENARIOS)
    if kind == "ssp":
        _ssp(tmp_path, fixture_fmus, k=4.0)                 # the same path, other content
    else:
        shutil.copyfile(fixture_fmus["FxGain"], path)
    rc, err = _run(capsys, path, "--out", out)
    assert rc == 0, err
    assert (out / "results.csv").read_bytes() != first
    assert json.loads((out / "metrics.json").read_text())["input"] == str(path.resolve())
    sc = inputs.load(str(path), {}, [], load_scenario, resolve)
    assert sc.source == path.resolve()
    assert manifest.distinct_folder(staging.default_out(sc.source, OUT, SCENARIOS), sc.source) == default_before


@pytest.fixture(scope="module")
def build_folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fmu_builds")


@pytest.mark.parametrize("damage", ["truncated", "replaced", "flipped"])
def test_a_damaged_built_fmu_is_rebuilt(build_folder, damage):
    """The build folder's manifest records every FMU's sha256: a bad file is built again (the
    installed package's per-user cache is the same code with another folder)."""
    from quadrotor_cosim.system.build import library
    from quadrotor_cosim.system.build.declarations import discover
    src = discover()["Sensor"]
    fmu = library.ensure_built(["Sensor"], in_process=True, folder=build_folder)["Sensor"]
    good = fmu.read_bytes()
    assert library.state(src, folder=build_folder) == "current"
    if damage == "truncated":
        fmu.write_bytes(good[: len(good) // 2])
    elif damage == "replaced":
        other = library.ensure_built(["Trajectory"], in_process=True, folder=build_folder)["Trajectory"]
        fmu.write_bytes(other.read_bytes())
    else:
        data = bytearray(good)
        data[len(data) // 2] ^= 0x01
        fmu.write_bytes(bytes(data))
    assert library.state(src, folder=build_folder) == "damaged"
    library.ensure_built(["Sensor"], in_process=True, folder=build_folder)
    assert library.state(src, folder=build_folder) == "current"
    with zipfile.ZipFile(fmu) as zf:
        assert zf.testzip() is None and "modelDescription.xml" in zf.namelist()
    entry = json.loads((build_folder / "manifest.json").read_text())["Sensor"]
    assert set(entry) == {"digest", "sha256"}


def test_an_entry_recorded_before_hashes_is_adopted_when_whole_and_rebuilt_when_not(build_folder):
    from quadrotor_cosim.system.build import library
    from quadrotor_cosim.system.build.declarations import discover
    src = discover()["Sensor"]
    fmu = library.ensure_built(["Sensor"], in_process=True, folder=build_folder)["Sensor"]
    manifest = library.read_manifest(build_folder)
    manifest["Sensor"] = manifest["Sensor"]["digest"]           # the old format: the digest alone
    library._write_manifest(manifest, build_folder)
    assert library.state(src, folder=build_folder) == "unverified"
    mtime = fmu.stat().st_mtime_ns
    library.ensure_built(["Sensor"], in_process=True, folder=build_folder)
    assert library.state(src, folder=build_folder) == "current" and fmu.stat().st_mtime_ns == mtime   # adopted
    manifest = library.read_manifest(build_folder)
    manifest["Sensor"] = manifest["Sensor"]["digest"]
    library._write_manifest(manifest, build_folder)
    fmu.write_bytes(fmu.read_bytes()[:-200])                 # and now not whole
    library.ensure_built(["Sensor"], in_process=True, folder=build_folder)
    assert library.state(src, folder=build_folder) == "current"
    with zipfile.ZipFile(fmu) as zf:
        assert zf.testzip() is None


@pytest.mark.slow
def test_concurrent_builders_build_once_and_agree(tmp_path):
    code = ("import sys; from pathlib import Path; from quadrotor_cosim.system.build.library import ensure_built; "
            "ensure_built(['Trajectory'], quiet=False, in_process=True, folder=Path(sys.argv[1]))")
    procs = [subprocess.Popen([PY, "-c", code, str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], outs
    assert sum(o.count("building Trajectory") for o, _ in outs) == 1, outs
    from quadrotor_cosim.system.build import library
    from quadrotor_cosim.system.build.declarations import discover
    assert library.state(discover()["Trajectory"], folder=tmp_path) == "current"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".build.lock", "Trajectory.fmu", "manifest.json"]


@pytest.mark.slow
def test_an_fmu_gains_its_win64_binary_when_mingw_appears(tmp_path, monkeypatch):
    """PATH without the cross compiler, then with it: the same native FMU is stale (the
    toolchain is part of its digest, also within one process) and is rebuilt with win64."""
    from quadrotor_cosim.system.build import library, toolchain
    from quadrotor_cosim.system.build.declarations import discover
    real = shutil.which(toolchain.MINGW)
    if real is None:
        pytest.skip("no x86_64-w64-mingw32-gcc (Debian package gcc-mingw-w64-x86-64)")
    bare = tmp_path / "bin"
    bare.mkdir()
    for folder in os.environ["PATH"].split(os.pathsep):
        for tool in (Path(folder).iterdir() if Path(folder).is_dir() else []):
            if not tool.name.startswith("x86_64-w64-mingw32") and not (bare / tool.name).exists():
                (bare / tool.name).symlink_to(tool)
    src = discover()["SensorC"]
    out = tmp_path / "fmus"
    monkeypatch.setenv("PATH", str(bare))
    monkeypatch.delenv("MINGW_CC", raising=False)
    assert toolchain.available_platforms() == ["linux64"]
    fmu = library.ensure_built(["SensorC"], in_process=True, folder=out)["SensorC"]
    with zipfile.ZipFile(fmu) as zf:
        assert not [n for n in zf.namelist() if n.startswith("binaries/win64/")]
    assert library.state(src, folder=out) == "current"
    monkeypatch.setenv("PATH", str(Path(real).parent) + os.pathsep + str(bare))
    assert library.state(src, folder=out) == "stale"
    library.ensure_built(["SensorC"], in_process=True, folder=out)
    with zipfile.ZipFile(fmu) as zf:
        assert "binaries/win64/SensorC.dll" in zf.namelist()
    assert library.state(src, folder=out) == "current"


def test_a_damaged_engine_library_is_compiled_again(tmp_path):
    from quadrotor_cosim.system.engine import cbuild, csvtext
    lib = cbuild.build_library(csvtext.MEND_SOURCE, tmp_path)
    if lib is None:
        pytest.skip("no C compiler")
    good = lib.read_bytes()
    assert (lib.with_name(lib.name + ".sha256")).read_text().strip() == __import__("hashlib").sha256(good).hexdigest()
    lib.write_bytes(good[:1000])
    again = cbuild.build_library(csvtext.MEND_SOURCE, tmp_path)
    assert again == lib and lib.read_bytes() != good[:1000] and len(lib.read_bytes()) > 1000
