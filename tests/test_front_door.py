"""The front door (make.py): its decisions, unit by unit, and the first command on a clean clone.

The clean-clone test clones the committed HEAD into a temporary folder, runs
`python3 make.py run --stop-time 0.5` there with no virtual environment active (a full install
from the package registries, pip's cache reused), then runs it again and checks that nothing is
installed the second time.
"""
from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import make  # noqa: E402


# ------------------------------------------------------------------ decisions, nothing installed

@pytest.mark.unit
def test_too_old_python_is_refused_with_the_needed_version():
    msg = make.python_problem((3, 9, 18))
    assert msg is not None and "3.9" in msg and ">= 3.10" in msg
    assert make.python_problem((3, 10, 0)) is None
    assert make.python_problem((3, 13, 1)) is None


@pytest.mark.unit
def test_min_python_matches_pyproject():
    text = (ROOT / "pyproject.toml").read_text()
    m = re.search(r'^requires-python = ">=(\d+)\.(\d+)"', text, re.M)
    assert m and (int(m.group(1)), int(m.group(2))) == make.MIN_PYTHON


@pytest.mark.unit
def test_script_parses_on_old_pythons():
    """No f-strings, annotations, walrus or keyword-only arguments: a Python 3.5 (or 2.7) must
    reach python_problem() and print its message instead of a SyntaxError."""
    tree = ast.parse((ROOT / "make.py").read_text())
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.JoinedStr, ast.NamedExpr, ast.AnnAssign, ast.AsyncFunctionDef)):
            bad.append((type(node).__name__, node.lineno))
        if isinstance(node, ast.FunctionDef):
            a = node.args
            if a.kwonlyargs or a.posonlyargs or node.returns is not None or any(
                    x.annotation is not None for x in a.args):
                bad.append(("signature", node.lineno))
    assert bad == []


@pytest.mark.unit
def test_missing_venv_module_names_the_debian_package(monkeypatch):
    import builtins
    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "ensurepip":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    msg = make.venv_module_problem()
    assert msg is not None and "ensurepip" in msg and "python3-venv" in msg


@pytest.mark.unit
def test_extras_are_read_from_pyproject():
    tomllib = pytest.importorskip("tomllib")
    text = (ROOT / "pyproject.toml").read_text()
    assert make.extras_of(text) == list(tomllib.loads(text)["project"]["optional-dependencies"])


def _stamp(**kw):
    args = dict(pyproject_bytes=b"p", constraints_bytes=b"c", version_tag="3.11", extras=["test"])
    args.update(kw)
    return make.stamp_for(**args)


@pytest.mark.unit
def test_stamp_changes_with_each_input():
    base = _stamp()
    assert base == _stamp()
    for kw in (dict(pyproject_bytes=b"p2"), dict(constraints_bytes=b"c2"),
               dict(version_tag="3.12"), dict(extras=["test", "sweep"])):
        assert _stamp(**kw) != base, kw


def _fake_venv(path: Path, version="3.11.7", stamp=None, python=True):
    path.mkdir()
    (path / "pyvenv.cfg").write_text(f"home = /usr/bin\nversion = {version}\n")
    if python:
        py = Path(make.venv_python(str(path)))
        py.parent.mkdir(parents=True)
        py.write_text("")
    if stamp is not None:
        (path / make.STAMP_NAME).write_text(stamp + "\n")
    return str(path)


def _runs(_python):
    return True


@pytest.mark.unit
def test_venv_state_decisions(tmp_path):
    good = "abc"
    state = lambda venv, runs=_runs: make.venv_state(venv, good, "3.11", runs=runs)[0]  # noqa: E731
    assert state(str(tmp_path / "none")) == "create"
    (tmp_path / "empty").mkdir()
    assert state(str(tmp_path / "empty")) == "create"
    assert state(_fake_venv(tmp_path / "ok", stamp=good)) == "ok"
    assert state(_fake_venv(tmp_path / "changed", stamp="old")) == "update"
    assert state(_fake_venv(tmp_path / "partial", stamp=None)) == "recreate"
    assert state(_fake_venv(tmp_path / "nopython", stamp=good, python=False)) == "recreate"
    assert state(_fake_venv(tmp_path / "other", version="3.12.1", stamp=good)) == "recreate"
    assert state(_fake_venv(tmp_path / "dead", stamp=good), runs=lambda p: False) == "recreate"


@pytest.mark.unit
def test_a_folder_that_is_not_a_venv_is_never_deleted(tmp_path):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert make.venv_state(str(foreign), "abc", "3.11", runs=_runs)[0] == "foreign"
    afile = tmp_path / "afile"
    afile.write_text("")
    assert make.venv_state(str(afile), "abc", "3.11", runs=_runs)[0] == "foreign"


@pytest.mark.unit
def test_broken_venv_python_is_detected(tmp_path):
    assert not make.python_runs(str(tmp_path / "no-such-python"))
    assert make.python_runs(sys.executable)


@pytest.mark.unit
def test_native_notes_name_the_debian_packages():
    none = make.native_notes(which=lambda exe: None, environ={})
    assert len(none) == 2
    assert "apt-get install gcc)" in none[0] and "gcc-mingw-w64-x86-64" in none[1]
    assert make.native_notes(which=lambda exe: "/bin/" + exe, environ={}) == []
    only_gcc = make.native_notes(which=lambda exe: "/bin/gcc" if exe == "gcc" else None, environ={})
    assert len(only_gcc) == 1 and "mingw" in only_gcc[0]


@pytest.mark.unit
def test_constraints_lines_drop_the_project_and_mark_the_python():
    freeze = ("# Editable Git install with no remote (quadrotor-cosim==0.1.0)\n"
              "-e /somewhere/quadrotor-cosim\n"
              "numpy==2.4.6\nquadrotor_cosim==0.1.0\nFMPy==0.3.32\n")
    assert make.constraints_lines(freeze, "3.11") == [
        'FMPy==0.3.32 ; python_version == "3.11"', 'numpy==2.4.6 ; python_version == "3.11"']


@pytest.mark.unit
def test_committed_constraints_pin_every_dependency_exactly():
    """constraints.txt holds exact pins for the declared dependencies (pythonfmu's own pin
    agrees with pyproject's)."""
    lines = [ln for ln in (ROOT / "constraints.txt").read_text().splitlines()
             if ln and not ln.startswith("#")]
    pins = {}
    for ln in lines:
        m = re.match(r'^([A-Za-z0-9._-]+)==([^ ;]+) ; python_version == "\d+\.\d+"$', ln)
        assert m, ln
        pins[re.sub(r"[-_.]+", "-", m.group(1)).lower()] = m.group(2)
    assert make.PROJECT_NAME not in pins
    for name in ("fmpy", "pythonfmu", "numpy", "scipy", "matplotlib", "tqdm", "lxml", "pytest",
                 "hypothesis", "libcosimpy", "dask", "distributed"):
        assert name in pins, name
    assert pins["pythonfmu"] == "0.7.0" and pins["libcosimpy"] == "0.0.6"


@pytest.mark.unit
def test_unknown_verb_is_refused(capsys):
    assert make.main(["fly"]) == 2
    assert "unknown command 'fly'" in capsys.readouterr().err


# ------------------------------------------------------------------ the first command, clean clone

def _plain_environment() -> dict:
    """The caller's environment without any active virtual environment."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "PYTHONHOME", "PYTHONPATH") and not k.startswith("PYTEST")}
    venv_bin = os.path.dirname(sys.executable)
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if os.path.abspath(p) != os.path.abspath(venv_bin))
    return env


def _base_python() -> str:
    """A Python outside any virtual environment (the one this test's venv was made from)."""
    base = getattr(sys, "_base_executable", None)
    if base and os.path.isfile(base) and not base.startswith(sys.prefix + os.sep):
        return base
    found = shutil.which("python3", path=_plain_environment()["PATH"])
    if not found:
        pytest.skip("no Python outside the virtual environment")
    return found


@pytest.mark.interop
@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_first_command_on_a_clean_clone_beside_a_concurrent_set_up(tmp_path):
    """The README's first command on a fresh clone, from another folder, while a second
    `make.py setup` starts at the same time (issue 28 item 7: one sets up, the other waits and finds
    it ready; the .venv was left unusable before while one said 'ready'); the second run is up to
    date; numpy uninstalled from the .venv: the next call installs it again (it said 'up to date').
    One clean clone for all of it: each set-up is a minute of pip."""
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    python = _base_python()
    env = _plain_environment()
    elsewhere = tmp_path / "elsewhere"          # any current folder will do
    elsewhere.mkdir()
    cmd = [python, str(clone / "make.py"), "run", "--stop-time", "0.5", "--no-plots"]
    setup = [python, str(clone / "make.py"), "setup"]

    t0 = time.perf_counter()
    other = subprocess.Popen(setup, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = subprocess.run(cmd, cwd=elsewhere, env=env, capture_output=True, text=True, timeout=1800)
    t_first = time.perf_counter() - t0
    other_out = other.communicate(timeout=1800)[0]
    out = first.stdout + first.stderr
    assert first.returncode == 0, out[-4000:]
    assert other.returncode == 0, other_out[-4000:]
    joined = out + "\n" + other_out
    assert joined.count("make.py: environment ready: .venv") == 1, joined[-3000:]
    assert "make.py: environment up to date" in joined and "waiting for another set-up" in joined, joined[-3000:]
    m = re.search(r"^output folder: (.+)$", first.stdout, re.M)
    assert m, first.stdout
    results = Path(m.group(1).strip())
    assert results.is_relative_to(clone)
    csv = results / "results.csv"
    assert csv.is_file()
    rows = csv.read_text().splitlines()
    assert rows[0].startswith("time,") and len(rows) == 1 + 51   # 0.5 s at 0.01 s, both ends
    assert (clone / ".venv" / make.STAMP_NAME).is_file()

    t0 = time.perf_counter()
    second = subprocess.run(cmd, cwd=elsewhere, env=env, capture_output=True, text=True,
                            timeout=600)
    t_second = time.perf_counter() - t0
    out2 = second.stdout + second.stderr
    assert second.returncode == 0, out2[-4000:]
    assert "make.py: environment up to date" in out2
    assert "pip install" not in out2 and "Collecting" not in out2 and "creating .venv" not in out2
    assert re.search(r"^output folder: ", second.stdout, re.M)
    print(f"\nclean clone: first run {t_first:.1f} s, second run {t_second:.1f} s")

    py = clone / ".venv" / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "uninstall", "-y", "-q", "numpy"], check=True, timeout=300)
    again = subprocess.run(setup, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1800)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "numpy" in again.stderr and "is missing from .venv" in again.stderr, again.stderr[-3000:]
    assert subprocess.run([str(py), "-c", "import numpy"], timeout=120).returncode == 0


@pytest.mark.unit
def test_too_old_python_stops_before_anything_is_made(monkeypatch, tmp_path):
    monkeypatch.setattr(make.sys, "version_info", (3, 9, 18, "final", 0))
    monkeypatch.setattr(make, "VENV", str(tmp_path / ".venv"))
    with pytest.raises(make.FrontDoorError) as e:
        make.ensure_environment()
    assert e.value.code == 2 and "3.9 is too old" in str(e.value)
    assert not (tmp_path / ".venv").exists()


@pytest.mark.interop
@pytest.mark.slow
def test_pip_failure_says_what_failed_and_leaves_no_stamp(tmp_path):
    """A project whose install cannot succeed (no package index reachable): exit 1, a message
    naming the step, no stamp; the next call treats the .venv as partial."""
    repo = tmp_path / "repo"
    repo.mkdir()
    shutil.copy2(ROOT / "make.py", repo / "make.py")
    (repo / "pyproject.toml").write_text('[project]\nname = "x"\nversion = "0"\n'
                                         'requires-python = ">=3.10"\n')
    (repo / "constraints.txt").write_text("")
    env = _plain_environment()
    env.update(PIP_NO_INDEX="1", PIP_CONFIG_FILE=os.devnull, PIP_FIND_LINKS="")
    cmd = [_base_python(), str(repo / "make.py"), "setup"]
    res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 1, res.stderr
    assert re.search(r"make\.py: error: (installing the dependencies|upgrading pip in \.venv) "
                     r"failed \(exit \d+\)", res.stderr), res.stderr
    assert "Traceback" not in res.stderr.split("make.py: error:")[-1]
    assert (repo / ".venv" / "pyvenv.cfg").is_file()
    assert not (repo / ".venv" / make.STAMP_NAME).exists()
    again = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 1 and "partial" in again.stderr, again.stderr


@pytest.mark.unit
def test_licence_and_version_agree_everywhere():
    """LICENSE, pyproject, CITATION.cff and the FMUs' license/version attributes say the same."""
    yaml = pytest.importorskip("yaml")
    tomllib = pytest.importorskip("tomllib")
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    from quadrotor_cosim.components.common.fmi import ProjectSlave
    from quadrotor_cosim.system.build.description import model_description_fmi2
    from quadrotor_cosim.components.plant.shell import Quadrotor
    plant_c = model_description_fmi2(Quadrotor, "QuadrotorC")   # the native plant's, generated
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
    assert "the quadrotor-cosim contributors" in (ROOT / "LICENSE").read_text()
    assert meta["license"] == cff["license"] == ProjectSlave.license == "MIT"
    assert 'license="MIT"' in plant_c
    assert meta["version"] == str(cff["version"]) == ProjectSlave.version
    assert cff["cff-version"] == "1.2.0"
    assert cff["preferred-citation"]["title"].startswith("Bioinspired backstepping sliding mode")


@pytest.mark.unit
def test_a_note_is_said_once_per_environment_and_again_when_its_cause_returns(tmp_path):
    seen = str(tmp_path / make.NOTES_NAME)
    assert make.unseen_notes(["no mingw"], seen) == ["no mingw"]
    assert make.unseen_notes(["no mingw"], seen) == []              # the second call is silent
    assert make.unseen_notes([], seen) == []                         # mingw installed: forgotten
    assert make.unseen_notes(["no mingw"], seen) == ["no mingw"]     # removed again: said again


# ----------------------------------------------------------------------------- issue 28, item 7
@pytest.mark.unit
def test_a_hanging_venv_python_is_bounded_and_the_venv_made_anew(tmp_path, monkeypatch):
    """A .venv whose Python never answers (a real process that sleeps): the probe kills it after
    PROBE_TIMEOUT (lowered here) and the .venv is to be made anew; make.py hung before."""
    monkeypatch.setattr(make, "PROBE_TIMEOUT", 2)
    venv = _fake_venv(tmp_path / "hangs", stamp="x")
    py = Path(make.venv_python(venv))
    py.write_text("#!/bin/sh\nexec sleep 600\n")
    py.chmod(0o755)
    action, reason = make.venv_state(venv, "x", "3.11")
    assert action == "recreate" and "does not answer within 2 s" in reason, reason


@pytest.mark.unit
def test_the_stamp_checks_what_it_claims(tmp_path):
    """The stamp lists every distribution the set-up installed; one missing or at another version
    in the venv (checked by the venv's own Python, a real one here) is an update, not 'up to date'."""
    venv = _fake_venv(tmp_path / "v", stamp=None, python=False)
    py = Path(make.venv_python(venv))
    py.parent.mkdir(parents=True)
    py.write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')   # a working Python: this test's packages
    py.chmod(0o755)
    have = make.installed_distributions(str(py))
    assert have and "numpy" in have
    stamp = Path(venv) / make.STAMP_NAME
    stamp.write_text(make.stamp_text("good", have))
    assert make.venv_state(venv, "good", "3.11") == ("ok", "environment up to date")
    stamp.write_text(make.stamp_text("good", {**have, "nosuchpkg": "1.0"}))
    assert make.venv_state(venv, "good", "3.11") == ("update", "nosuchpkg 1.0 is missing from .venv")
    stamp.write_text(make.stamp_text("good", {**have, "numpy": "0.0.1"}))
    action, reason = make.venv_state(venv, "good", "3.11")
    assert action == "update" and reason == f"numpy is {have['numpy']} in .venv, the set-up installed 0.0.1"


@pytest.mark.unit
@pytest.mark.slow
def test_a_second_set_up_waits_for_the_first(tmp_path):
    """Two make.py processes at once: the second waits on .venv.lock (a real flock held by a
    real process here) and says for whom."""
    repo = tmp_path / "repo"
    repo.mkdir()
    shutil.copy2(ROOT / "make.py", repo / "make.py")
    holder = subprocess.Popen([sys.executable, "-c",
                               "import fcntl, os, sys, time\n"
                               f"fd = os.open({str(repo / make.LOCK_NAME)!r}, os.O_RDWR | os.O_CREAT)\n"
                               "fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, b'pid 4242')\n"
                               "print('held', flush=True); time.sleep(3)\n"], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    code = (f"import sys; sys.path.insert(0, {str(repo)!r}); import make\n"
            f"with make.SetupLock({str(repo / make.LOCK_NAME)!r}):\n    print('got it', flush=True)\n")
    waiter = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    holder.wait(timeout=60)
    assert waiter.returncode == 0 and waiter.stdout.strip() == "got it", waiter.stderr
    assert "waiting for another set-up of .venv to finish (pid 4242)" in waiter.stderr
