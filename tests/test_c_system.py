"""The whole closed loop in the C master (system/engine/cstep/fmi2_master.c), no Python in the
loop: a plan written from a scenario (system/engine/cplan.py), the linux64 build with gcc and
the win64 build with mingw-w64 under wine, each against our Python master on the same system.
Real FMUs, real compilers, real wine; docs/native.md "C master", docs/interoperability.md."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quadrotor_cosim.system.engine.cplan import (HostError, compare_rows, compile_host, encode, master_rows, run_host,
                                 write_plan)
from quadrotor_cosim.system.project import load_scenario, resolve

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"
STOP = 2.0            # s of the default scenario per run (201 rows)
STRICT = ["-Wpedantic", "-Werror"]


def native_system(stop=STOP, algorithm=None):
    sc = load_scenario(DEFAULT, overrides={"stop_time": stop}, native=True)
    return resolve(sc)


@pytest.fixture(scope="module")
def linux64(tmp_path_factory):
    try:
        return compile_host(tmp_path_factory.mktemp("chost") / "fmi2_master", "linux64", STRICT)
    except HostError as e:
        pytest.skip(str(e))


@pytest.fixture(scope="module")
def default_plan(tmp_path_factory):
    """The default scenario, every block native, 2 s, Gauss-Seidel: (system, plan)."""
    system = native_system()
    return system, write_plan(system, tmp_path_factory.mktemp("plan"))


def check_same(system, algorithm, run):
    columns, ours, _ = master_rows(system, algorithm)
    c = compare_rows(columns, ours, run.columns, run.rows)
    assert c.rows == int(STOP / 0.01) + 1 and c.columns == len(columns) > 80
    return c, columns, ours


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_linux64_closed_loop_is_bit_identical_to_our_master(linux64, tmp_path, algorithm):
    system = native_system()
    plan = write_plan(system, tmp_path, algorithm=algorithm)
    assert f"algorithm {algorithm}\n" in plan.read_text()
    run = run_host(linux64, plan)
    c, columns, ours = check_same(system, algorithm, run)
    assert c.identical == c.columns, c          # every column, every row, bit for bit
    x = columns.index("plant.x")
    assert abs(ours[-1][x] - ours[0][x]) > 0.05  # the loop really flew (towards the helix)
    assert "200 steps of 0.01 s, 6 components" in run.stderr


@pytest.mark.slow
def test_win64_closed_loop_under_wine_matches_our_master(linux64, default_plan, tmp_path):
    from quadrotor_cosim.system.engine.cplan import wine
    try:
        wine()
        exe = compile_host(tmp_path / "fmi2_master.exe", "win64", STRICT)
    except HostError as e:
        pytest.skip(f"needs x86_64-w64-mingw32-gcc (gcc-mingw-w64-x86-64) and wine (wine64): {e}")
    system, plan = default_plan
    env = dict(os.environ, WINEPREFIX=str(tmp_path / "wineprefix"), WINEDEBUG="-all")
    run = run_host(exe, plan, under_wine=True, env=env)
    c, _, _ = check_same(system, None, run)
    print(f"\nwin64 under wine ({run.wall:.1f} s wall, first start of a new prefix): {c.identical} of "
          f"{c.columns} columns bit-identical, max relative difference {c.max_rel:.3e} ({c.worst})")
    # the FMUs' win64 DLLs call the platform's libm (exp, atan, sin, cos differ from glibc in the
    # last bit for some arguments), so not every column is bit for bit; issue 13 item 6's bound:
    assert c.max_rel < 1e-9, c
    assert c.identical >= 0.5 * c.columns      # sources, sensor and most states still exact at 2 s
    linux = run_host(linux64, plan)
    assert linux.rows[0] == run.rows[0]         # t_0: the same initialisation


def test_mapped_links_and_a_pythonfmu_block_in_the_c_master(linux64, fixture_fmus, tmp_path):
    """A vendor plant (deg, deg/s: links with factor) as a pythonfmu FMU among the native blocks:
    ``connect``/``record`` lines with a linear transformation, and a non-native FMU, which needs
    libpython in the C master's process (docs/interoperability.md, "Non-Python hosts")."""
    from test_c_host import python_env
    from test_swap import VENDOR_MAP
    scen = tmp_path / "vendor.toml"
    scen.write_text(f'extends = "{DEFAULT.as_posix()}"\nstop_time = {STOP}\n[components.plant]\n'
                    f'fmu = "{fixture_fmus["FxVendorPlant"].as_posix()}"\ndrop = ["w_*"]\n' + VENDOR_MAP)
    system = resolve(load_scenario(scen, native=True))
    plan = write_plan(system, tmp_path / "plan")
    text = plan.read_text()
    assert re.search(r"^connect plant \d+ sensor \d+ 0\.017453292519943295 0\.0 ", text, re.M)
    assert re.search(r"^record plant\.phi plant \d+ 0\.017453292519943295 0\.0 ", text, re.M)
    run = run_host(linux64, plan, env=python_env())
    c, columns, ours = check_same(system, None, run)
    assert c.identical == c.columns, c
    assert max(abs(r[columns.index("plant.phi")]) for r in ours) > 1e-4   # rad, from deg


def test_plan_folder_with_spaces_percent_hash_and_non_ascii(linux64, tmp_path):
    """Folders percent-encoded in the plan, the resource URI percent-encoded by the C master and
    decoded by every FMU to its own folder."""
    system = native_system(stop=0.1)
    folder = tmp_path / "a plan #1 100% é"
    plan = write_plan(system, folder)
    assert "component plant fmus/QuadrotorC " in plan.read_text()
    assert encode("a plan #1 100% é") == "a%20plan%20%231%20100%25%20%C3%A9"
    res = subprocess.run([str(linux64), plan.name, "--verbose"], cwd=folder, capture_output=True, timeout=60)
    assert res.returncode == 0, res.stderr[-2000:]
    log = res.stderr.decode()
    for stem in ("QuadrotorC", "ASIFC", "BacksteppingControllerC"):
        assert f"resources at {folder.resolve() / 'fmus' / stem / 'resources'}" in log
    columns, ours, _ = master_rows(system)
    rows = [[float(x) for x in line.split(",")] for line in res.stdout.decode().splitlines()[1:]]
    assert rows == ours


def _plan_lines(default_plan):
    return default_plan[1].read_text().splitlines()


def _index(lines, prefix):
    return next(i for i, line in enumerate(lines) if line.startswith(prefix))


def _edits():
    """(id, edit(lines) -> line number the message must name, expected message part)."""
    def replace(prefix, new):
        def edit(lines):
            i = _index(lines, prefix)
            lines[i] = new(lines[i])
            return i + 1
        return edit

    def append(new):
        def edit(lines):
            lines.append(new)
            return len(lines)
        return edit

    def swap_components(lines):   # the controller's block before the ASIF's: a direct link backwards
        a, b = _index(lines, "component filter "), _index(lines, "component controller ")
        end = lines.index("", b)
        lines[a:a] = [lines.pop(b) for _ in range(end - b)]
        return _index(lines, "connect filter ") + 1   # first link filter -> controller

    return [
        ("header", replace("fmi2-plan", lambda s: "fmi2-plan 2"), "expected the header 'fmi2-plan 1'"),
        ("unknown", append("connection plant 0 sensor 0"), "unknown statement 'connection'"),
        ("number", replace("step ", lambda s: "step 0.01x"), "step: expected a number, got '0.01x'"),
        ("whole", replace("stop ", lambda s: "stop 2.005"), "stop time 2.005 s is not a whole number of 0.01 s steps"),
        ("fraction", replace("step ", lambda s: "step 0.01 1/50"), "the fraction 1/50 is not the step 0.01"),
        ("undeclared", append("connect plant 0 nowhere 0"), "connect: no component 'nowhere' declared above"),
        ("twice", append("connect plant 0 sensor 0"), "is driven twice"),
        ("escape", replace("component plant ", lambda s: s.replace("fmus/", "fmus%G/")), "malformed %XX"),
        ("folder", replace("component plant ", lambda s: s.replace("fmus/QuadrotorC", "fmus/Missing")),
         "component plant: folder"),
        ("type", append("parameter plant Float 0 1"), "type 'Float' is not one of Real"),
        ("order", swap_components, "must come first (Gauss-Seidel order"),
    ]


@pytest.mark.parametrize("edit,expected", [e[1:] for e in _edits()], ids=[e[0] for e in _edits()])
def test_bad_plan_line_exits_2_naming_the_line(linux64, default_plan, tmp_path, edit, expected):
    lines = _plan_lines(default_plan)
    line = edit(lines)
    plan = default_plan[1].parent / f"bad_{tmp_path.name}.txt"
    plan.write_text("\n".join(lines) + "\n")
    try:
        res = subprocess.run([str(linux64), plan.name], cwd=plan.parent, capture_output=True, text=True, timeout=60)
    finally:
        plan.unlink()
    assert res.returncode == 2 and res.stdout == "", res.stderr
    assert f"{plan.name}:{line}: " in res.stderr and expected in res.stderr, res.stderr


def test_fmi_error_and_divergence_exit_1_naming_component_and_function(linux64, default_plan, tmp_path):
    system, plan = default_plan
    lines = _plan_lines(default_plan)
    m = system.descriptions["plant"].vars["m"].valueReference
    bad = plan.parent / f"fmi_{tmp_path.name}.txt"
    bad.write_text("\n".join(lines + [f"parameter plant Real {m} -1"]) + "\n")   # our checks refuse it
    res = subprocess.run([str(linux64), bad.name], cwd=plan.parent, capture_output=True, text=True, timeout=60)
    assert res.returncode == 1, res.stderr
    assert "parameter 'm' = -1 is below its minimum" in res.stderr            # the FMU's own log
    assert re.search(r"component plant: fmi2\w+ failed at t = 0 s \(status 3\)", res.stderr), res.stderr
    bounded = [re.sub(r"^(bound plant\.z plant \d+) \S+ ", r"\1 -0.001 ", s) for s in lines]
    bad.write_text("\n".join(bounded) + "\n")
    res = subprocess.run([str(linux64), bad.name], cwd=plan.parent, capture_output=True, text=True, timeout=60)
    bad.unlink()
    assert res.returncode == 1 and "divergence at t = 0.01 s: plant.z = " in res.stderr, res.stderr
    assert len(res.stdout.splitlines()) == 2                                     # header and t_0


@pytest.mark.slow
def test_chost_command(tmp_path):
    """``python -m quadrotor_cosim.system.interop chost``: the plan, the build, the run and the comparison; bad
    input exits 2 before anything is written."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quadrotor_cosim.system.interop", "chost", str(DEFAULT), "--native", "--stop-time", "0.5",
           "--compare", "--out", str(out)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    if res.returncode == 1 and "no linux64 C compiler" in res.stderr:
        pytest.skip(res.stderr)
    assert res.returncode == 0, res.stderr[-3000:]
    header = (out / "results_linux64.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and len(header) > 100 and (out / "plan.txt").is_file()
    n = len(header)       # every recorded column, the optional ones (filter variances, rotor speeds) too
    assert f"linux64 vs our master over 51 rows: {n} of {n} columns bit-identical; bit for bit" in res.stdout
    res = subprocess.run(cmd[:-4] + ["0.005", "--out", str(tmp_path / "bad")], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 2 and "stop time 0.005 s is not a whole number" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and not (tmp_path / "bad").exists()


def test_what_the_c_master_cannot_run_is_refused_before_anything_is_written(tmp_path):
    """An FMI 3.0 component, and an FMU without the binary of a platform asked for (exit status 2
    material in ``chost``): ConfigurationError naming component and file, no folder written."""
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import build_native
    from quadrotor_cosim.system.engine import ConfigurationError
    fmi3 = load_scenario(DEFAULT, overrides={"stop_time": 0.1, "components": {"plant": {"fmu": "QuadrotorC_FMI3"}}},
                         native=True)
    with pytest.raises(ConfigurationError, match=r"component plant: QuadrotorC_FMI3\.fmu is FMI 3\.0; the C master "
                                                 r"runs FMI 2\.0"):
        write_plan(resolve(fmi3), tmp_path / "fmi3")
    linux_only = build_native(source("QuadrotorC"), tmp_path / "QuadrotorC.fmu", platforms=["linux64"])
    sc = load_scenario(DEFAULT, overrides={"stop_time": 0.1, "components": {"plant": {"fmu": str(linux_only)}}},
                       native=True)
    with pytest.raises(ConfigurationError, match=r"component plant: QuadrotorC\.fmu has no "
                                                 r"binaries/win64/QuadrotorC\.dll"):
        write_plan(resolve(sc), tmp_path / "win", platforms=["linux64", "win64"])
    assert not (tmp_path / "fmi3").exists() and not (tmp_path / "win").exists()
    assert write_plan(resolve(sc), tmp_path / "linux", platforms=["linux64"]).is_file()


@pytest.mark.slow
@pytest.mark.skipif(not os.access("/usr/lib/wine/wine64", os.X_OK), reason="no Debian wine64 loader")
def test_wine_is_found_without_a_launcher_on_path(tmp_path, monkeypatch):
    """Debian 12's wine64 package alone puts no `wine` on PATH: its loader is used, and it runs a
    win64 program."""
    from quadrotor_cosim.system.engine.cplan import DEBIAN_WINE64, wine
    mingw = shutil.which("x86_64-w64-mingw32-gcc")
    if mingw is None:
        pytest.skip("needs x86_64-w64-mingw32-gcc (gcc-mingw-w64-x86-64)")
    (tmp_path / "hello.c").write_text('#include <stdio.h>\nint main(void) { puts("hello from win64"); return 0; }\n')
    subprocess.run([mingw, str(tmp_path / "hello.c"), "-o", str(tmp_path / "hello.exe")], check=True)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert wine() == DEBIAN_WINE64
    run = subprocess.run([wine(), str(tmp_path / "hello.exe")], capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, WINEDEBUG="-all"))
    assert run.returncode == 0 and "hello from win64" in run.stdout, run.stderr[-2000:]
