"""FMU isolation (system/engine/isolation.py) and in-process crash protection, on real hostile FMUs:
a C FMU that segfaults, aborts, calls exit(0) or hangs at a chosen time, and a third-party
pythonfmu FMU that raises or busy-loops (tests/hostile.py)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import pytest

from hostile import MODES, WHERE, build_hostile_c, build_raw_pythonfmu, hostile_system
from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
ISOLATED = 'components.bad.isolation = "process"\ncomponents.bad.timeout = 2\n'


@pytest.fixture(scope="module")
def hostile(tmp_path_factory, fixture_fmus):
    d = tmp_path_factory.mktemp("hostile_fmus")
    return {"ramp": fixture_fmus["FxRamp"], "c": build_hostile_c(d), "raw": build_raw_pythonfmu(d)}


def children() -> list[int]:
    """Live (non-zombie) child processes of this process."""
    me, out = os.getpid(), []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == me and fields[0] != "Z":
                out.append(int(p.name))
    return out


def iso_folders() -> list[Path]:
    return list(Path(tempfile.gettempdir()).glob(f"qcosim_fmus_{os.getpid()}_iso_*"))


@pytest.mark.slow
@pytest.mark.parametrize("mode,cause", [("segfault", r"crashed its worker process \(SIGSEGV\)"),
                                        ("abort", r"crashed its worker process \(SIGABRT\)"),
                                        ("exit", r"ended its worker process \(exit status 0\)"),
                                        ("hang", r"no answer within its timeout of 2 s \(hung\)")])
def test_isolated_fmu_crash_exit_or_hang_fails_the_run_and_keeps_the_rows(capsys, tmp_path, hostile, mode, cause):
    import re
    p = hostile_system(tmp_path, hostile["ramp"], hostile["c"], {"mode": MODES[mode], "fault_time": 0.5}, ISOLATED)
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc = run_main([str(p), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert time.monotonic() - t0 < 15
    assert re.search(r"component bad: fmi2DoStep failed at t = 0\.5 s: .*" + cause, err), err
    assert "Traceback" not in err
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] is False and info["steps_done"] == 50 and "component bad" in info["error"]
    rows = (out / "results.incomplete.csv").read_text().splitlines()
    assert rows[0] == "time,src.y,bad.y" and len(rows) == 52 and rows[-1].startswith("0.5,")
    assert children() == [] and iso_folders() == []


@pytest.mark.slow
@pytest.mark.parametrize("where", ["init", "terminate"])
def test_isolated_hang_in_initialisation_or_terminate_does_not_hang_the_master(capsys, tmp_path, hostile, where):
    p = hostile_system(tmp_path, hostile["ramp"], hostile["c"],
                       {"mode": MODES["hang"], "where": WHERE[where]}, ISOLATED)
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc = run_main([str(p), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert time.monotonic() - t0 < 15
    if where == "init":
        assert rc == 1 and "component bad: fmi2ExitInitializationMode failed at t = 0.0 s: no answer" in err, err
        assert json.loads((out / "metrics.json").read_text())["complete"] is False
    else:   # every row was computed; the worker that hangs in fmi2Terminate is killed after 2 s
        assert rc == 0, err
        assert json.loads((out / "metrics.json").read_text())["complete"] is True
    assert children() == [] and iso_folders() == []


@pytest.mark.slow
def test_isolation_gives_byte_identical_results(tmp_path, hostile):
    """The closed quadrotor loop (every FMU isolated) and the hostile system (mode none)."""
    default = ROOT / "scenarios" / "default.toml"
    for name, args in [("loop", [str(default), "--stop-time", "1"]),
                       ("fx", [str(hostile_system(tmp_path, hostile["ramp"], hostile["c"], {"mode": 0}))])]:
        assert run_main([*args, "--out", str(tmp_path / f"{name}_in"), "--no-plots"]) == 0
        assert run_main([*args, "--out", str(tmp_path / f"{name}_iso"), "--no-plots", "--isolate"]) == 0
        a = (tmp_path / f"{name}_in" / "results.csv").read_bytes()
        b = (tmp_path / f"{name}_iso" / "results.csv").read_bytes()
        assert a == b and len(a.splitlines()) > 100
    assert children() == [] and iso_folders() == []


@pytest.mark.slow
def test_isolated_third_party_pythonfmu_that_raises_or_loops(capsys, tmp_path, hostile):
    for k in range(3):   # in-process, such an FMU corrupted the process after a few runs
        p = hostile_system(tmp_path, hostile["ramp"], hostile["raw"], {"mode": 1, "fault_time": 0.2}, ISOLATED)
        assert run_main([str(p), "--out", str(tmp_path / f"raise{k}"), "--no-plots"]) == 1
        err = capsys.readouterr().err
        assert "component bad: fmi2DoStep failed at t = 0.2 s" in err and "third-party fault at t=0.21" in err, err
    p = hostile_system(tmp_path, hostile["ramp"], hostile["raw"], {"mode": 2, "fault_time": 0.2}, ISOLATED)
    assert run_main([str(p), "--out", str(tmp_path / "loop"), "--no-plots"]) == 1
    assert "no answer within its timeout of 2 s (hung)" in capsys.readouterr().err
    assert len((tmp_path / "loop" / "results.incomplete.csv").read_text().splitlines()) == 22
    assert children() == [] and iso_folders() == []


@pytest.mark.slow
def test_sigterm_kills_a_hung_isolated_fmu(tmp_path, hostile):
    """Killed half a second after the signal, not when its timeout ends (tests/test_signals.py
    has the case with a timeout of an hour)."""
    p = hostile_system(tmp_path, hostile["ramp"], hostile["c"], {"mode": MODES["hang"], "fault_time": 0.5},
                       'components.bad.isolation = "process"\ncomponents.bad.timeout = 6\n')
    out = tmp_path / "out"
    proc = subprocess.Popen([PY, str(ROOT / "system" / "run.py"), str(p), "--out", str(out), "--no-plots"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60     # the run has started once its staging folder has the CSV
    while time.monotonic() < deadline and not list(tmp_path.glob(".out.staging-*/results.csv.part")):
        time.sleep(0.05)
    time.sleep(2.0)   # 50 steps to the hang take well under a second; the timeout (6 s) is far
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] is False and info["steps_done"] == 50
    assert not list(Path(tempfile.gettempdir()).glob(f"qcosim_fmus_{proc.pid}_*"))


def _run_cli(p: Path, out: Path):
    return subprocess.run([PY, str(ROOT / "system" / "run.py"), str(p), "--out", str(out), "--no-plots"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["exit", "segfault"])
def test_in_process_native_crash_or_exit_is_never_success_and_keeps_old_result(tmp_path, hostile, mode):
    """In-process (the default): exit(0) from an FMU ends the process with SIGABRT (exit guard); a
    crash loses no row (the journal and the C guard, tests/test_signals.py); the existing result is
    untouched; the next run keeps the crashed run's rows in out.crashed-<pid>."""
    out = tmp_path / "out"
    ok = hostile_system(tmp_path, hostile["ramp"], hostile["c"], {"mode": 0}, "", "ok.toml", 60.0)
    assert _run_cli(ok, out).returncode == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    bad = hostile_system(tmp_path, hostile["ramp"], hostile["c"], {"mode": MODES[mode], "fault_time": 50.0},
                         "", "bad.toml", 60.0)
    p = _run_cli(bad, out)
    assert p.returncode == (-signal.SIGABRT if mode == "exit" else -signal.SIGSEGV), p.stderr
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    assert _run_cli(ok, out).returncode == 0
    crashed = list(tmp_path.glob("out.crashed-*"))
    assert len(crashed) == 1
    rows = (crashed[0] / "results.incomplete.csv").read_text().splitlines()
    assert len(rows) == 5002 and rows[-1].startswith("50.0,")   # every row to the crash (results.recover)
    assert json.loads((crashed[0] / "metrics.json").read_text())["complete"] is False


def test_rows_reach_disk_once_per_second(tmp_path):
    from quadrotor_cosim.system.engine import results
    st = results.CsvStream(tmp_path, ["a"])
    st([0.0, 1.0])
    time.sleep(results.FLUSH_SECONDS + 0.1)
    st([0.01, 2.0])
    assert st.part.read_text().splitlines() == ["time,a", "0.0,1.0", "0.01,2.0"]
    st.close(complete=True)


def test_huge_finite_outputs_are_not_a_divergence(capsys, tmp_path, hostile):
    """Two outputs of 1e308 overflow a sum of the row, not the per-value finiteness check."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    huge = [("mode", "Integer", MODES["huge"]), ("fault_time", "Real", 0.0)]
    write_ssd(tmp_path / "huge.ssd", "huge",
              [{"name": "src", "source": str(hostile["ramp"]), "connectors": [("y", "output", "Real", "m")]},
               *({"name": n, "source": str(hostile["c"]), "connectors": [("u", "input", "Real", "m")],
                  "parameters": huge} for n in ("b1", "b2"))],
              [("src", "y", "b1", "u"), ("src", "y", "b2", "u")])
    p = tmp_path / "huge.toml"
    p.write_text('ssd = "huge.ssd"\nstop_time = 0.1\noutputs = ["src.y", "b1.y", "b2.y"]\n')
    assert run_main([str(p), "--out", str(tmp_path / "out"), "--no-plots"]) == 0, capsys.readouterr().err
    last = (tmp_path / "out" / "results.csv").read_text().splitlines()[-1]
    assert last.endswith(",1e+308,1e+308")


@pytest.mark.slow
def test_one_round_trip_per_component_and_phase(monkeypatch):
    """The closed quadrotor loop, every FMU isolated: per step, one round trip per component
    that has a feedthrough phase plus one per fmi2DoStep (buffered sets, prefetched outputs)."""
    from quadrotor_cosim.system.engine import isolation
    from quadrotor_cosim.system.project import load_scenario, resolve
    sc = load_scenario(ROOT / "scenarios" / "default.toml", overrides={"stop_time": 1.0})
    sc.isolate_all = True
    counts = {"n": 0}
    original = isolation.IsolatedSlave._call

    def counted(self, msg, what, t=None):
        if msg[0] in ("get", "step"):
            counts["n"] += 1
        return original(self, msg, what, t)
    monkeypatch.setattr(isolation.IsolatedSlave, "_call", counted)
    m = resolve(sc).master()
    marks = []
    m.run(1.0, lambda row: marks.append(counts["n"]))
    per_step = {marks[k + 1] - marks[k] for k in range(5, len(marks) - 1)}
    phase_a = sum(1 for p in m.plans.values() if p.feedthrough_inputs or p.feedthrough_outputs)
    assert per_step == {phase_a + len(m.plans)}, (per_step, phase_a, len(m.plans))
    assert children() == []


def test_isolated_fmu_that_cannot_be_loaded_leaves_nothing(capsys, tmp_path, hostile):
    """An FMU without a binary for this platform: its worker reports the load error and ends."""
    nobin = tmp_path / "NoBinary.fmu"
    with zipfile.ZipFile(hostile["c"]) as zin, zipfile.ZipFile(nobin, "w") as zout:
        zout.writestr("modelDescription.xml", zin.read("modelDescription.xml"))
    p = hostile_system(tmp_path, hostile["ramp"], nobin, {"mode": 0}, ISOLATED)
    assert run_main([str(p), "--out", str(tmp_path / "out"), "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert "component bad: cannot load NoBinary.fmu in its worker process" in err and "Traceback" not in err, err
    assert children() == [] and iso_folders() == []


def test_kill_9_of_the_master_takes_its_workers_along(tmp_path, hostile):
    """PR_SET_PDEATHSIG: a master killed without any chance to clean up leaves no worker running."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    p = hostile_system(tmp_path, hostile["ramp"], hostile["c"], {"mode": 0},
                       'components.bad.isolation = "process"\n', stop_time=100000.0)
    out = tmp_path / "out"
    proc = subprocess.Popen([PY, str(ROOT / "system" / "run.py"), str(p), "--out", str(out), "--no-plots"],
                            cwd=ROOT, env=dict(os.environ, TMPDIR=str(tmp)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    marker = f"TMPDIR={tmp}".encode()

    def workers():
        found = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit() and int(d.name) != proc.pid:
                try:
                    if marker in (d / "environ").read_bytes().split(b"\0"):
                        found.append(int(d.name))
                except OSError:
                    pass
        return found
    deadline = time.time() + 60
    while not (workers() and list(tmp_path.glob(".out.staging-*/results.csv.part"))):
        assert time.time() < deadline and proc.poll() is None, "the isolated run did not start"
        time.sleep(0.1)
    proc.kill()
    proc.wait()
    deadline = time.time() + 10
    while workers() and time.time() < deadline:
        time.sleep(0.1)
    assert workers() == []
