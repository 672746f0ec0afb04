"""The native FMI layer as a user meets it: fmpy simulate, fmpy compile from the packed sources,
resource paths with spaces, non-ASCII, '%' and '#', the build CLI's errors, the content hash."""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import simulate_fmu  # noqa: E402

from native_driver import Driver, log_collector  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.slow, pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")]
OUTPUTS = ["x", "y", "z", "vz", "phi", "theta", "psi", "rotor_speed_1"]
INPUTS = ["thrust", "tau_roll", "tau_pitch", "tau_yaw"]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    out = tmp_path_factory.mktemp("native_fmi")
    return {2: build_native(source("QuadrotorC"), out / "QuadrotorC.fmu"),
            3: build_native(source("QuadrotorC_FMI3"), out / "QuadrotorC_FMI3.fmu")}


@pytest.fixture(scope="module", autouse=True)
def _cleanup():
    yield
    Driver.cleanup()


def flight(path, unzip=None, logger=None, n=300):
    """300 steps with time-varying thrust and torques (sin/cos in every derivative)."""
    d = Driver(path, "flight", {"model": "rigid_body", "phi_0": 0.1, "psi_0": 0.4}, INPUTS, OUTPUTS,
               logger=logger, unzip=unzip)
    rows = [d.outputs()]
    for k in range(n):
        t = 0.01 * k
        rows.append(d.step([4.8 + 0.5 * math.sin(t), 1e-3 * math.cos(3 * t), -1e-3 * math.sin(2 * t), 1e-4]))
    d.close()
    return np.array(rows)


@pytest.mark.fmu
@pytest.mark.parametrize("version", [2, 3])
def test_simulate_fmu_runs_both_versions(fmus, version):
    res = simulate_fmu(str(fmus[version]), stop_time=1.0, output=["z", "vz"])
    assert len(res) == 101 and res["time"][-1] == pytest.approx(1.0)
    assert -4.91 < res["z"][-1] < -4.89  # free fall with drag: z(1 s) a little above -g/2


@pytest.mark.fmu
def test_fmi2_and_fmi3_builds_agree_bit_for_bit(fmus):
    assert np.array_equal(flight(fmus[2]), flight(fmus[3]))


def _strip_binaries(src: Path, dest: Path) -> Path:
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as b:
        for name in a.namelist():
            if not name.startswith("binaries/"):
                b.writestr(name, a.read(name))
    return dest


@pytest.mark.interop
@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy compile needs cmake")
@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_compile_rebuilds_from_the_packed_sources(fmus, tmp_path, version):
    """An FMU with its binaries removed, rebuilt by `fmpy compile` (CMake, all warnings as errors),
    runs and gives the same numbers as our build."""
    src = _strip_binaries(fmus[version], tmp_path / fmus[version].name)
    res = subprocess.run([sys.executable, "-m", "fmpy.cli", "compile", "--all-warnings", "--warning-as-error",
                          str(src)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    with zipfile.ZipFile(src) as zf:
        assert any(n.startswith("binaries/") and n.endswith(".so") for n in zf.namelist())
    ours, rebuilt = flight(fmus[version]), flight(src)
    diff = float(np.max(np.abs(ours - rebuilt)))
    print(f"\nFMI {version}: fmpy compile vs our build, max abs diff {diff:.3e}")
    assert diff == 0.0


# directory names a user's extraction folder may have; fmpy passes FMI 2.0 a percent-encoded
# file URI (pathlib.Path.as_uri) and FMI 3.0 the plain path
ODD_NAMES = ["with space", "n\u00e4tive \u00fc\u00df \u6f22\u5b57", "100%", "a#b", "mix %20 # %zz \u00e9"]


@pytest.mark.fmu
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ODD_NAMES, ids=["space", "non-ascii", "percent", "hash", "mixed"])
def test_resource_folder_under_odd_paths(fmus, tmp_path, version, name):
    unzip = tmp_path / name / "fmu"
    messages = []
    rows = flight(fmus[version], unzip=unzip, logger=log_collector(version == 3, messages), n=20)
    assert np.all(np.isfinite(rows))
    texts = [m for _, _, m in messages]
    if version == 2:  # FMI 2.0 messages are printf formats: '%' arrives doubled
        texts = [t.replace("%%", "%") for t in texts]
    found = [t for t in texts if "resources at " in t]
    assert found, texts
    where = found[0].split("resources at ", 1)[1]
    assert Path(where) == unzip / "resources", (where, str(unzip))
    assert not [t for t in texts if "cannot read" in t or "not a file URI" in t], texts
    assert np.array_equal(rows, flight(fmus[version], n=20))


@pytest.mark.fmu
@pytest.mark.parametrize("version", [2, 3])
def test_missing_resources_are_reported(fmus, tmp_path, version):
    unzip = tmp_path / "moved"
    with zipfile.ZipFile(fmus[version]) as zf:
        zf.extractall(unzip)
    shutil.rmtree(unzip / "resources")
    messages = []
    Driver._dirs[(str(fmus[version]), str(unzip))] = (fmpy.read_model_description(str(fmus[version])), str(unzip))
    d = Driver(fmus[version], "nores", {}, INPUTS, OUTPUTS, logger=log_collector(version == 3, messages),
               unzip=unzip)
    d.close()
    assert any(s == 1 and "cannot read" in m for s, _, m in messages), messages


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "quadrotor_cosim.system.build", *args], cwd=ROOT,
                          capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.fmu
def test_build_cli_refuses_bad_input_before_writing(tmp_path):
    out = tmp_path / "out"
    res = _cli("Bogus", "--out", str(out))
    assert res.returncode == 2 and "no FMU named 'Bogus'" in res.stderr and "Traceback" not in res.stderr
    res = _cli("QuadrotorC", "--out", str(out), "--platform", "win32")
    assert res.returncode == 2 and "--platform" in res.stderr
    (tmp_path / "a_file").write_text("")
    res = _cli("QuadrotorC", "--out", str(tmp_path / "a_file"))
    assert res.returncode == 2 and "is a file" in res.stderr
    res = _cli("QuadrotorC", "--platform", "linux64")
    assert res.returncode == 2 and "--platform goes with --out" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.fmu
def test_failed_compile_leaves_no_file(tmp_path):
    env = dict(os.environ, CC="false", MINGW_CC="false")
    res = _cli("QuadrotorC", "--platform", "linux64", "--out", str(tmp_path), env=env)
    assert res.returncode == 1 and "compiling for linux64 failed" in res.stderr and "Traceback" not in res.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.fmu
def test_cli_builds_fmi3_by_name(tmp_path):
    res = _cli("QuadrotorC_FMI3", "--platform", "linux64", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    md = fmpy.read_model_description(str(tmp_path / "QuadrotorC_FMI3.fmu"))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "QuadrotorC_FMI3"


@pytest.mark.fmu
def test_content_hash_tracks_inputs():
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import content_hash
    a2, a3 = content_hash(source("QuadrotorC")), content_hash(source("QuadrotorC_FMI3"))
    assert a2 == content_hash(source("QuadrotorC")) and a2 != a3 and len(a2) == 64


@pytest.mark.fmu
@pytest.mark.skipif(shutil.which("x86_64-w64-mingw32-gcc") is None, reason="no mingw-w64")
@pytest.mark.parametrize("version", [2, 3])
def test_win64_binary_in_the_same_fmu(fmus, version):
    folder = "win64" if version == 2 else "x86_64-windows"
    ident = "QuadrotorC" if version == 2 else "QuadrotorC_FMI3"
    with zipfile.ZipFile(fmus[version]) as zf:
        dll = zf.read(f"binaries/{folder}/{ident}.dll")
    assert dll[:2] == b"MZ"
    # the FMI functions are exported by name
    assert b"fmi2DoStep" in dll if version == 2 else b"fmi3DoStep" in dll


@pytest.mark.fmu
def test_builds_are_reproducible_whatever_the_folder(tmp_path):
    """Two builds of the same sources into differently named folders: every member of the FMU
    byte-identical, the win64 DLL included (mingw's linker otherwise stamps the build time and
    picks an image base hashed from the output path)."""
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    from quadrotor_cosim.system.build.toolchain import available_platforms
    members = []
    for folder in ("one", "an other folder"):
        fmu = build_native(source("SensorC"), tmp_path / folder / "SensorC.fmu")
        with zipfile.ZipFile(fmu) as zf:
            members.append({n: zf.read(n) for n in zf.namelist()})
    assert members[0].keys() == members[1].keys()
    assert [n for n in members[0] if members[0][n] != members[1][n]] == []
    if "win64" in available_platforms():
        assert members[0]["binaries/win64/SensorC.dll"][:2] == b"MZ"


URI_CASES = [  # (URI, path or None)
    ("file:///data/a%20b/resources", "/data/a b/resources"),
    ("file://localhost/data/x", "/data/x"),
    ("file:/data/x", "/data/x"),
    ("file:///data/100%25/%23%C3%A9", "/data/100%/#\u00e9"),
    ("file:///data/bad%zz%2", "/data/bad%zz%2"),        # not an escape: kept as written
    ("file:///C:/fmus/me/fmu", "C:/fmus/me/fmu"),   # Windows drive (RFC 8089 E.2)
    ("file://server/share/x", None),                  # a remote host: not a local path
    ("http://example.com/x", None),
    ("/data/plain/path", None),
]


@pytest.mark.fmu
def test_resource_uri_decoding_in_the_packed_sources(fmus, tmp_path):
    """native_uri_to_path, compiled from the FMU's own sources/ with a small C driver."""
    with zipfile.ZipFile(fmus[2]) as zf:
        for name in zf.namelist():
            if name.startswith("sources/"):
                zf.extract(name, tmp_path)
    src = tmp_path / "sources"
    (src / "uri_main.c").write_text(
        '#include <stdio.h>\n#include <stdlib.h>\n#include "native.h"\n'
        "int main(int argc, char **argv) {\n"
        "    for (int i = 1; i < argc; i++) {\n"
        "        char *p = native_uri_to_path(argv[i]);\n"
        '        printf("%s\\n", p ? p : "<null>");\n'
        "        free(p);\n"
        "    }\n"
        "    return 0;\n}\n", encoding="utf-8")
    exe = tmp_path / "uri"
    c_files = [str(p) for p in sorted(src.glob("*.c")) if p.name not in ("fmi2Functions.c",)]
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(src), "-o", str(exe),
                    *c_files, "-lm"], check=True, capture_output=True, text=True)
    res = subprocess.run([str(exe), *[u for u, _ in URI_CASES]], capture_output=True, timeout=30)
    got = res.stdout.decode("utf-8").splitlines()
    assert got == [p if p is not None else "<null>" for _, p in URI_CASES]


@pytest.mark.fmu
def test_fmi3_independent_variable_time(fmus):
    d = Driver(fmus[3], "time", {}, INPUTS, OUTPUTS)
    tv = d.vars["time"]
    assert tv.causality == "independent" and tv.valueReference == len(d.md.modelVariables) - 1
    for _ in range(7):
        d.do_step(0.25)
    assert d.fmu.getFloat64([tv.valueReference]) == [1.75]
    d.close()


@pytest.mark.fmu
def test_source_date_epoch_makes_the_fmu_file_reproducible(tmp_path, monkeypatch):
    """With SOURCE_DATE_EPOCH (reproducible-builds.org) two builds in different folders are the
    same file byte for byte (member times, permissions); a malformed value is exit 2 naming it,
    with nothing written."""
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    a = build_native(source("TrajectoryC_FMI3"), tmp_path / "a" / "T.fmu")
    b = build_native(source("TrajectoryC_FMI3"), tmp_path / "b b" / "T.fmu")
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as zf:
        assert {i.date_time for i in zf.infolist()} == {(2023, 11, 14, 22, 13, 20)}
    res = _cli("TrajectoryC", "--out", str(tmp_path / "c"), env=dict(os.environ, SOURCE_DATE_EPOCH="yesterday"))
    assert res.returncode == 2 and "SOURCE_DATE_EPOCH='yesterday'" in res.stderr, res.stderr
    assert not (tmp_path / "c").exists()
