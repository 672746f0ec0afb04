"""Issue 16: the built wheel, installed (not editable) into a fresh virtual environment, runs
from another folder: scenarios, SSDs and C sources come from the package, FMUs are built into
the per-user cache, results go beside the user; nothing is installed under a generic name, and
the installed code is the repository's files as they are, importing itself only as
``quadrotor_cosim.…`` (docs/install.md, "Import names"), so a distribution of its own called
``system`` or ``components`` neither breaks it nor is replaced."""
from __future__ import annotations

import ast
import json
import re
import shlex
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    dest = tmp_path_factory.mktemp("wheel")
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(dest)],
                       capture_output=True, text=True, timeout=600)
    if p.returncode != 0 and "Could not find a version" in p.stderr:
        pytest.skip("the build backend (setuptools>=77) cannot be fetched here")
    assert p.returncode == 0, p.stderr
    (whl,) = dest.glob("quadrotor_cosim-*.whl")
    return whl


def test_wheel_has_one_top_level_package_with_the_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert tops == {"quadrotor_cosim"}, tops
    for need in ("quadrotor_cosim/scenarios/default.toml", "quadrotor_cosim/system/quadrotor/quadrotor.ssd",
                 "quadrotor_cosim/components/plant/model.c", "quadrotor_cosim/components/native/native.h",
                 "quadrotor_cosim/system/cli.py", "quadrotor_cosim/system/engine/cstep/cloop.c",
                 "quadrotor_cosim/system/engine/cstep/cstep.c", "quadrotor_cosim/system/engine/cstep/cstep.h",
                 "quadrotor_cosim/system/engine/cstep/fmi2_master.c",
                 "quadrotor_cosim/system/engine/csvmend/csvmend.c", "quadrotor_cosim/benchmarks/bench.py"):
        assert need in names, need
    assert "quadrotor_cosim/make.py" not in names
    assert "quadrotor_cosim/benchmarks/compare_trees.py" not in names   # compares checkouts only
    entry = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    assert "quadrotor-cosim = quadrotor_cosim.system.cli:console" in entry


# a stand-in for another distribution with the generic top-level names (PyPI has a `components`):
# each package notes in $FAKE_IMPORT_LOG that it was imported
FAKE_INIT = (
    "import os\n"
    "MARKER = 'fake {name}'\n"
    "if os.environ.get('FAKE_IMPORT_LOG'):\n"
    "    with open(os.environ['FAKE_IMPORT_LOG'], 'a') as f:\n"
    "        f.write('{name}\\n')\n")


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory):
    """The wheel in a fresh venv (its dependencies from this environment, no download), a fake
    distribution with packages ``system`` and ``components`` first on the path (PYTHONPATH),
    a working folder outside the checkout and a per-user cache of its own."""
    tmp = tmp_path_factory.mktemp("installed")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True, timeout=300)
    fake = tmp / "fake_generic"
    for name in ("system", "components"):
        (fake / name).mkdir(parents=True)
        (fake / name / "__init__.py").write_text(FAKE_INIT.format(name=name))
    work = tmp / "elsewhere"
    work.mkdir()
    log = tmp / "fake_imports.log"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(XDG_CACHE_HOME=str(tmp / "xdg"), PYTHONPATH=str(fake), FAKE_IMPORT_LOG=str(log))
    return {"venv": venv, "py": py, "site": Path(site), "fake": fake, "work": work, "env": env, "log": log,
            "xdg": tmp / "xdg"}


@pytest.mark.slow
def test_installed_command_runs_from_another_folder(installed):
    venv, site, work, env = installed["venv"], installed["site"], installed["work"], installed["env"]
    p = subprocess.run([str(venv / "bin" / "quadrotor-cosim"), "run", "--stop-time", "1", "--no-plots"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    out = work / "out" / "default"
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] and info["steps"] == 100
    man = json.loads((out / "manifest.json").read_text())
    fmus = {c["fmu"] for c in man["components"].values()}
    assert all(f.startswith(str(installed["xdg"] / "quadrotor-cosim" / "fmus")) for f in fmus), fmus
    assert str(ROOT) not in json.dumps(man["files"])          # the package's own scenario, not ours
    assert not list(Path(site, "quadrotor_cosim").rglob("*.fmu"))   # nothing built into site-packages
    assert not list(Path(site, "quadrotor_cosim").rglob("*.so"))
    import shutil
    if shutil.which(os.environ.get("CC", "cc")):    # the engine's C parts built into the cache
        engine = installed["xdg"] / "quadrotor-cosim" / "engine"
        assert list(engine.glob("cloop-*.so")) and list(engine.glob("csvmend-*.so")), \
            sorted(p.name for p in engine.glob("*"))
    # the fake `system` and `components` came first on the path, and nothing of the run (the
    # command, the FMU builds in their subprocess, the FMUs) imported them
    assert not installed["log"].exists(), installed["log"].read_text()
    p = subprocess.run([str(venv / "bin" / "quadrotor-cosim"), "nonsense"], cwd=work, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "unknown command" in p.stderr


LIBRARY_USE = r"""
import json, sys
if sys.argv[1] == "fake first":
    import components, system
    import quadrotor_cosim.system.run, quadrotor_cosim.system.cli
else:
    import quadrotor_cosim.system.run, quadrotor_cosim.system.cli
    import components, system
import quadrotor_cosim.components.plant.shell
print(json.dumps({
    "components": [components.MARKER, components.__file__], "system": [system.MARKER, system.__file__],
    "ours": [quadrotor_cosim.system.run.__file__, quadrotor_cosim.components.plant.shell.__file__],
    "same": [sys.modules["components"] is components, sys.modules["system"] is system],
    "bare_modules": sorted(m for m in sys.modules if m.split(".")[0] in ("system", "components", "benchmarks")),
    "path": sys.path}))
"""


@pytest.mark.parametrize("order", ["fake first", "ours first"])
def test_installed_package_imports_beside_a_distribution_with_the_generic_names(installed, order):
    p = subprocess.run([str(installed["py"]), "-c", LIBRARY_USE, order], cwd=installed["work"],
                       env=installed["env"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    fake = str(installed["fake"])
    assert got["components"] == ["fake components", str(Path(fake, "components", "__init__.py"))]
    assert got["system"] == ["fake system", str(Path(fake, "system", "__init__.py"))]
    assert all(f.startswith(str(installed["site"] / "quadrotor_cosim")) for f in got["ours"]), got["ours"]
    assert got["same"] == [True, True]                  # neither replaced by ours
    assert got["bare_modules"] == ["components", "system"], got["bare_modules"]   # only the fake ones
    # importing the console command's module put no folder of ours on sys.path
    assert not [e for e in got["path"] if e.rstrip("/").endswith("quadrotor_cosim")], got["path"]


FMPY_RUN = r"""
import json, math, sys
import components, system          # the fake distribution, imported first by the host
import fmpy
out = {}
for fmu in sys.argv[1:]:
    res = fmpy.simulate_fmu(fmu, stop_time=0.05, output_interval=0.01, validate=False)
    out[fmu] = [len(res), sum(not math.isfinite(float(x)) for row in res for x in list(row)[1:])]
out["host"] = [sys.modules["components"].MARKER, sys.modules["system"].MARKER]
print(json.dumps(out))
"""


def _python_fmus(folder: Path) -> dict[str, Path]:
    out = {}
    for fmu in sorted(folder.glob("*.fmu")):
        with zipfile.ZipFile(fmu) as zf:
            if any(n.endswith("slavemodule.txt") for n in zf.namelist()):
                out[fmu.stem] = fmu
    return out


def test_python_fmus_built_by_the_installed_package_run_in_plain_fmpy(installed):
    """The FMUs the installed package built (the run above) pack their code as
    qcosim_<model>_<digest>, run in a plain fmpy process whose host imported its own `components`
    and `system` first, and are the checkout's build of the same model: the same package name
    (digest), GUID and every file byte for byte."""
    cache = installed["xdg"] / "quadrotor-cosim" / "fmus"
    if not cache.is_dir():
        subprocess.run([str(installed["venv"] / "bin" / "quadrotor-cosim"), "build", "Quadrotor", "ASIF"],
                       cwd=installed["work"], env=installed["env"], check=True, timeout=600)
    fmus = _python_fmus(cache)
    assert {"Quadrotor", "ASIF"} <= set(fmus), sorted(fmus)
    p = subprocess.run([str(installed["py"]), "-c", FMPY_RUN, *map(str, fmus.values())], cwd=installed["work"],
                       env=installed["env"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    assert got.pop("host") == ["fake components", "fake system"]
    assert all(rows == 6 and nans == 0 for rows, nans in got.values()), got

    from quadrotor_cosim.system.build.library import ensure_built
    checkout = ensure_built(sorted(fmus))
    for name, fmu in fmus.items():
        mine, theirs = _contents(fmu), _contents(checkout[name])
        (package,) = {n.split("/")[1] for n in mine if n.startswith("resources/qcosim_") and n.count("/") >= 2}
        assert package.startswith(f"qcosim_{name.lower()}_"), package
        assert sorted(mine) == sorted(theirs), name
        assert [n for n in mine if mine[n] != theirs[n]] == [], name
        assert not [n for n, data in mine.items() if n.endswith(".py") and b"quadrotor_cosim" in data], name


def _contents(fmu: Path) -> dict[str, bytes]:
    """Every file of the FMU."""
    with zipfile.ZipFile(fmu) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def test_no_module_in_the_wheel_imports_a_bare_generic_name(wheel):
    """Every module of the wheel, parsed: no absolute import of ``system``, ``components`` or
    ``benchmarks`` (only ``quadrotor_cosim.…``)."""
    bad, seen = [], 0
    with zipfile.ZipFile(wheel) as zf:
        for name in zf.namelist():
            if not name.endswith(".py"):
                continue
            seen += 1
            tree = ast.parse(zf.read(name), name)
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    mods = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level:
                    mods = [node.module or ""]
                else:
                    continue
                bad += [f"{name}:{node.lineno}: {m}" for m in mods
                        if m.split(".")[0] in ("system", "components", "benchmarks")]
    assert seen > 100, seen
    assert not bad, "\n".join(bad)


def test_the_wheels_modules_are_the_repositorys_files(wheel):
    """No rewriting at build time: every module and data file of the wheel is the checkout's file
    byte for byte."""
    compared = 0
    with zipfile.ZipFile(wheel) as zf:
        for name in zf.namelist():
            if not name.startswith("quadrotor_cosim/") or ".dist-info/" in name:
                continue
            assert zf.read(name) == (ROOT / name.split("/", 1)[1]).read_bytes(), name
            compared += 1
    assert compared > 150, compared


def test_native_content_hash_of_the_installed_package_is_the_checkouts(installed):
    """A native FMU's content hash (its staleness key, written into resources/<model>.txt) is
    the same from the installed package as from the checkout (files are named relative to the
    folder holding components/, and they are the same files)."""
    code = ("import json\nfrom quadrotor_cosim.system.build.native_fmu import content_hash\n"
            "from quadrotor_cosim.system.build.declarations import source\n"
            "print(json.dumps([content_hash(source(m)) for m in MODELS]))").replace("MODELS", repr(NATIVE_MODELS))
    p = subprocess.run([str(installed["py"]), "-c", code], cwd=installed["work"], env=installed["env"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    from quadrotor_cosim.system.build.declarations import source
    from quadrotor_cosim.system.build.native_fmu import content_hash
    assert json.loads(p.stdout.strip().splitlines()[-1]) == [content_hash(source(m)) for m in NATIVE_MODELS]


NATIVE_MODELS = ("QuadrotorC", "QuadrotorC_FMI3", "ASIFC", "ASIFC_FMI3")


# every command's help, as an installed user sees it: the program's name, each option described,
# and every example line run as written, in order, in a fresh folder (issue 26 item 4)
HELP_COMMANDS = ["run", "scenarios", "inspect", "validate", "plot", "export", "interop", "interop chost",
                 "build", "sweep", "tune", "report", "bench"]


def _example_lines(text: str) -> list[str]:
    return [line.strip() for line in text.splitlines() if line.strip().startswith("quadrotor-cosim ")]


def _undescribed_options(text: str) -> list[str]:
    """Option lines of an argparse help with no description on the line or the next one."""
    lines = text.splitlines()
    bad = []
    for i, line in enumerate(lines):
        m = re.match(r"^  (-\w, )?(--[\w-]+)", line)
        if not m or m.group(2) == "--help":
            continue
        rest = line[m.end():]
        described = re.search(r"\S\s{2,}\S", line.strip()) is not None or \
            (i + 1 < len(lines) and re.match(r"^\s{10,}\S", lines[i + 1]) and not lines[i + 1].lstrip().startswith("-"))
        if not described and not rest.strip().endswith("}"):
            bad.append(line.strip())
    return bad


@pytest.mark.slow
@pytest.mark.parametrize("command", HELP_COMMANDS)
def test_every_help_names_the_installed_program_describes_each_option_and_its_examples_run(installed, command, tmp_path):
    exe = installed["venv"] / "bin" / "quadrotor-cosim"
    env = dict(installed["env"])
    p = subprocess.run([str(exe), *command.split(), "--help"], cwd=installed["work"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    text = p.stdout
    assert text.startswith((f"usage: quadrotor-cosim {command}", f"usage: quadrotor-cosim interop {command}")), text[:200]
    assert "system/run.py" not in text and "python system/" not in text, text
    assert not _undescribed_options(text), _undescribed_options(text)
    examples = _example_lines(text)
    assert examples, f"quadrotor-cosim {command} --help shows no example"
    work = tmp_path / "work"
    work.mkdir()
    for line in examples:
        argv = shlex.split(line, comments=True)
        q = subprocess.run([str(exe), *argv[1:]], cwd=work, env=env, capture_output=True, text=True,
                           timeout=1200, stdin=subprocess.DEVNULL)
        assert q.returncode == 0, f"{line}\n{q.stdout[-3000:]}\n{q.stderr[-3000:]}"
        assert "Traceback" not in q.stderr and "Port 8787" not in q.stderr, f"{line}\n{q.stderr[-3000:]}"
