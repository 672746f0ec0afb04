"""One signal policy everywhere and crash-only rows (issue 28, items 3 and 4).

Real signals to real processes: an in-process FMU that does not return is named and the process
ends with 130 a second after the signal; a native crash in process leaves every row computed
before it on disk and says where the next run keeps them; an isolated FMU's call is cut short
by a signal whatever its timeout; a slow real-time pace, a large archive's extraction and a
build stop on a signal; a signal during the imports is one line; Dask workers print no
traceback on Ctrl-C; the report with Dask stops on SIGTERM, SIGINT and SIGHUP and writes nothing
after it. Rows of docs/reliability.md (``G``). No assertion on wall time: timeouts are generous
bounds only.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from hostile import MODES, build_hostile_c, hostile_system

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
RUN = [PY, str(ROOT / "system" / "run.py")]


@pytest.fixture(scope="module")
def fx(tmp_path_factory, fixture_fmus):
    d = tmp_path_factory.mktemp("signal_fmus")
    return {"ramp": fixture_fmus["FxRamp"], "c": build_hostile_c(d)}


def _cpu_ticks(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])     # utime + stime


def _wait_until(cond, proc, what: str, limit: float = 120.0) -> None:
    deadline = time.monotonic() + limit
    while not cond():
        if proc.poll() is not None:
            pytest.fail(f"the process ended before {what}: {proc.communicate()}")
        assert time.monotonic() < deadline, f"not {what} within {limit} s"
        time.sleep(0.02)


def _hung_in_do_step(proc, tmp_path: Path) -> None:
    """Until the run is inside the hostile FMU's endless doStep: its first block of rows is in the
    journal and it keeps burning CPU for a second more (a run that is not hung ends at once)."""
    journal = lambda: next(tmp_path.glob(".out.staging-*/results.rows.bin"), None)   # noqa: E731
    _wait_until(lambda: journal() is not None and journal().stat().st_size >= 256 * 3 * 8, proc, "the rows")
    start = _cpu_ticks(proc.pid)
    hz = os.sysconf("SC_CLK_TCK")
    _wait_until(lambda: _cpu_ticks(proc.pid) - start >= hz, proc, "hung")


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_an_in_process_fmu_that_does_not_return_is_named_and_the_rows_are_kept(tmp_path, fx, sig):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": MODES["hang"], "fault_time": 3.0},
                       name="hang.toml", stop_time=3.01)
    out = tmp_path / "out"
    proc = subprocess.Popen(RUN + [str(p), "--out", str(out), "--no-plots"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _hung_in_do_step(proc, tmp_path)
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert f"interrupted ({sig}): component bad did not return from fmi2DoStep (communication point 300)" in err
    assert 'run it with isolation = "process"' in err and f"{out}.crashed-{proc.pid}" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    ok = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="ok.toml", stop_time=0.1)
    nxt = subprocess.run(RUN + [str(ok), "--out", str(out), "--no-plots"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert nxt.returncode == 0 and f"rows of a run that died were kept in {out}.crashed-{proc.pid}" in nxt.stdout, \
        nxt.stdout + nxt.stderr
    rows = (tmp_path / f"out.crashed-{proc.pid}" / "results.incomplete.csv").read_text().splitlines()
    assert len(rows) == 302 and rows[-1].startswith("3.0,"), rows[-3:]   # every row to the hang: t = 0 .. 3


@pytest.mark.parametrize("mode,sig", [("segfault", signal.SIGSEGV), ("abort", signal.SIGABRT),
                                      ("exit", signal.SIGABRT)])
@pytest.mark.slow
def test_a_native_crash_in_process_keeps_every_row_and_says_where(tmp_path, fx, mode, sig):
    """The C guard writes the rows the C loop holds; the journal has every row before; the
    next run makes them results.incomplete.csv. exit(0) is turned into SIGABRT (exit guard)."""
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": MODES[mode], "fault_time": 30.0},
                       name="crash.toml", stop_time=60.0)
    out = tmp_path / "out"
    proc = subprocess.run(RUN + [str(p), "--out", str(out), "--no-plots"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == -sig, proc.stderr
    name = signal.Signals(sig).name
    assert f"error: the process crashed ({name}" in proc.stderr, proc.stderr
    assert "in fmi2DoStep of component bad (communication point 3000)" in proc.stderr, proc.stderr
    assert "the rows computed so far are on disk" in proc.stderr and "Traceback" not in proc.stderr
    ok = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="ok.toml", stop_time=0.1)
    assert subprocess.run(RUN + [str(ok), "--out", str(out), "--no-plots"], cwd=ROOT, capture_output=True,
                          timeout=300).returncode == 0
    (crashed,) = tmp_path.glob("out.crashed-*")
    rows = (crashed / "results.incomplete.csv").read_text().splitlines()
    assert len(rows) == 3002 and rows[-1].startswith("30.0,"), rows[-2:]
    info = json.loads((crashed / "metrics.json").read_text())
    assert info["complete"] is False and info["steps_done"] == 3000
    assert not (crashed / "results.rows.bin").exists() and not (crashed / "results.csv.part").exists()


def test_the_console_command_turns_an_fmus_exit_into_sigabrt(tmp_path, fx):
    """`quadrotor-cosim run` (the installed entry point) has the exit guard too: an FMU's C
    exit() is never a success, nor a status of its own choosing (it was its exit status)."""
    exe = Path(PY).with_name("quadrotor-cosim")
    if not exe.is_file():
        pytest.skip("no quadrotor-cosim console script beside this Python")
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": MODES["exit"], "fault_time": 0.5},
                       name="exit.toml", stop_time=1.0)
    proc = subprocess.run([str(exe), "run", str(p), "--out", str(tmp_path / "o"), "--no-plots"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == -signal.SIGABRT, (proc.returncode, proc.stderr)
    assert "error: the process crashed (SIGABRT" in proc.stderr



@pytest.mark.parametrize("args, code", [(["build", "--help"], 0), (["interop", "chost", "--help"], 0),
                                        (["bench", "--help"], 0), (["export", "--no-such-option"], 2)])
def test_the_exit_guard_leaves_argparse_exits_alone(args, code):
    """The commands whose argparse exits by SystemExit (--help, a usage error) leave through the
    same exit as the others, so the exit guard's C handler never turns them into SIGABRT."""
    exe = Path(PY).with_name("quadrotor-cosim")
    if not exe.is_file():
        pytest.skip("no quadrotor-cosim console script beside this Python")
    proc = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == code, (proc.returncode, proc.stderr[-2000:])
    assert "usage: quadrotor-cosim" in (proc.stdout + proc.stderr) and "Traceback" not in proc.stderr

def _worker(pid: int):
    """The isolation worker process of ``pid`` (isolation.worker_main), or None."""
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            try:
                if "worker_main" in Path(f"/proc/{child}/cmdline").read_text():
                    return int(child)
            except OSError:
                pass
    return None


@pytest.mark.slow
def test_a_signal_cuts_an_isolated_fmus_call_short_whatever_its_timeout(tmp_path, fx):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": MODES["hang"], "fault_time": 0.5},
                       extra='[components.bad]\nisolation = "process"\ntimeout = 3600\n',
                       name="iso.toml", stop_time=1.0)
    out = tmp_path / "out"
    proc = subprocess.Popen(RUN + [str(p), "--out", str(out), "--no-plots"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_until(lambda: _worker(proc.pid) is not None, proc, "the worker started")
        worker = _worker(proc.pid)
        _wait_until(lambda: _cpu_ticks(worker) >= os.sysconf("SC_CLK_TCK"), proc, "the worker hung")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)   # a bound far below the call's 3600 s timeout
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted; partial results kept in" in err and "Traceback" not in err, err
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] is False and "component bad did not answer fmi2DoStep" in info["error"]
    assert "within 0.5 s of the request; its worker process was killed" in info["error"]


@pytest.mark.slow
def test_a_real_time_factor_out_of_range_is_refused_and_a_slow_pace_stops_on_sigterm(tmp_path, fx):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="rt.toml", stop_time=10.0,
                       extra="step = 1.0\n")
    for bad in ("1e-9", "0", "-1", "nan", "1e9"):
        r = subprocess.run(RUN + [str(p), "--out", str(tmp_path / "o"), "--real-time", bad], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "expected a number from 0.001 to 1e+06" in r.stderr, r.stderr
        assert not (tmp_path / "o").exists()
    out = tmp_path / "slow"          # 1 s steps at 0.001 x real time: 1000 s per step
    proc = subprocess.Popen(RUN + [str(p), "--out", str(out), "--no-plots", "--real-time", "0.001"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    journal = lambda: next(tmp_path.glob(".slow.staging-*/results.rows.bin"), None)   # noqa: E731
    try:
        _wait_until(lambda: journal() is not None and journal().stat().st_size >= 3 * 8, proc, "pacing")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)   # a bound far below the 1000 s the point waits
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert json.loads((out / "metrics.json").read_text())["complete"] is False


@pytest.mark.slow
def test_a_signal_during_a_large_archives_extraction_stops_it_and_leaves_no_half_entry(tmp_path, fx):
    """An .ssp with a 900 MB member (zeros, deflated to about 1 MB): the signal arrives while it
    is being checked or extracted; exit 130, one line, no partial extraction left in the cache."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    src = tmp_path / "src"
    (src / "resources").mkdir(parents=True)
    (src / "resources" / "FxRamp.fmu").write_bytes(fx["ramp"].read_bytes())
    write_ssd(src / "SystemStructure.ssd", "big",
              [{"name": "src", "source": "resources/FxRamp.fmu", "connectors": [("y", "output", "Real", "m")]}],
              [], stop_time=0.1)
    archive = tmp_path / "big.ssp"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src / "SystemStructure.ssd", "SystemStructure.ssd")
        zf.write(src / "resources" / "FxRamp.fmu", "resources/FxRamp.fmu")
        with zf.open("resources/padding.bin", "w", force_zip64=True) as fh:
            block = bytes(1 << 20)
            for _ in range(900):
                fh.write(block)
    cache = tmp_path / "cache"
    env = dict(os.environ, QUADROTOR_COSIM_CACHE=str(cache))
    proc = subprocess.Popen(RUN + [str(archive), "--out", str(tmp_path / "o"), "--no-plots"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_until(lambda: any(p.stat().st_size > 0 for p in cache.glob("inputs/*/.ssp.part-*/resources/padding.bin")),
                    proc, "extracting")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    (work,) = cache.glob("inputs/big-ssp-*")
    assert sorted(p.name for p in work.iterdir()) == [".lock"], list(work.iterdir())   # no ssp/, no .ssp.part-*
    assert not (tmp_path / "o").exists()


def test_a_signal_stops_a_build_and_its_builder(tmp_path):
    """The builder process of ensure_built (here one that would take a minute) is stopped with
    the caller: KeyboardInterrupt, exit 130, the builder gone."""
    code = ("import sys\n"
            "from quadrotor_cosim.system.build import library\n"
            "from quadrotor_cosim.system.engine import cli\n"
            "def main(argv):\n"
            "    library._builder([sys.executable, '-c', 'import os, time; print(os.getpid(), flush=True); "
            "time.sleep(60)'])\n"
            "    return 0\n"
            "sys.exit(cli.guarded(main, []))\n")
    script = tmp_path / "builder.py"
    script.write_text(code)
    proc = subprocess.Popen([PY, str(script)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        children = lambda: subprocess.run(["pgrep", "-f", "time.sleep\\(60\\)"], capture_output=True,   # noqa: E731
                                          text=True).stdout.split()
        _wait_until(lambda: children(), proc, "the builder started")
        builder = children()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and err.strip() == "interrupted", err
    for pid in builder:
        assert not Path(f"/proc/{pid}").exists() or "State:\tZ" in Path(f"/proc/{pid}/status").read_text()


def _catches_sigterm(pid: int) -> bool:
    try:
        caught = int(Path(f"/proc/{pid}/status").read_text().split("SigCgt:")[1].split()[0], 16)
    except (OSError, IndexError):
        return False
    return bool(caught & (1 << (signal.SIGTERM - 1)))


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_during_the_imports_is_one_line_and_130(tmp_path, sig):
    """From the moment the entry script's early handler is in place (it catches SIGTERM, which a
    bare Python does not): before, SIGINT gave a KeyboardInterrupt traceback."""
    proc = subprocess.Popen(RUN + [str(ROOT / "scenarios" / "default.toml"), "--out", str(tmp_path / "o")],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_until(lambda: _catches_sigterm(proc.pid), proc, "the handler installed", 60)
        proc.send_signal(getattr(signal, sig))
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (proc.returncode, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted") and "Traceback" not in err, err


def _group_run(cmd, tmp_path, progress: str, env=None):
    """cmd in its own session (as a terminal's job); the process once the regular expression
    ``progress`` matches its stderr."""
    err_path = tmp_path / "stderr.txt"
    err = open(err_path, "w")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err, text=True,
                            start_new_session=True, env=env)
    _wait_until(lambda: re.search(progress, err_path.read_text().replace("\r", "\n")), proc, progress, 300)
    return proc, err, err_path


@pytest.mark.slow
def test_ctrl_c_on_a_dask_sweep_prints_no_worker_traceback(tmp_path):
    sw = tmp_path / "sw.toml"
    sw.write_text(f'scenario = "{ROOT / "scenarios" / "hover.toml"}"\nstop_time = 60.0\n'
                  f'seeds = [{", ".join(str(k) for k in range(1, 41))}]\n')   # 40 runs: minutes of work
    out = tmp_path / "o"
    proc, fh, err_path = _group_run([PY, str(ROOT / "system" / "sweep.py"), str(sw), "--out", str(out),
                                     "--no-plots", "--python-blocks", "--workers", "2"], tmp_path, r" [1-9]\d*/40 ")
    # (the first runs finished: runs go in batches, so the bar may jump past 1)
    try:
        os.killpg(proc.pid, signal.SIGINT)          # Ctrl-C: to every process of the job
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        fh.close()
    err = err_path.read_text()
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert "interrupted; finished runs are in the table, continue with --resume" in err
    rows = (out / "sweep.csv").read_text().splitlines()
    assert 2 <= len(rows) < 41


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT", "SIGHUP"])
def test_the_report_with_dask_stops_on_every_signal_and_writes_nothing_after_it(tmp_path, sig):
    out = tmp_path / "rep"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    proc, fh, err_path = _group_run([PY, str(ROOT / "system" / "report.py"), "--out", str(out), "--stop-time", "60",
                                     "--seeds", "4", "--workers", "2"], tmp_path, r" 1/\d+ ", env)
    try:
        if sig == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        fh.close()
    err = err_path.read_text()
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert "interrupted: no report written (the finished runs are in runs/metrics.partial.jsonl)" in err
    assert not (out / "report.md").exists()
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["metrics.partial.jsonl"]
    finished = [json.loads(line) for line in (out / "runs" / "metrics.partial.jsonl").read_text().splitlines()]
    total = int(re.search(r" 1/(\d+) ", err.replace("\r", "\n")).group(1))   # the report's runs
    assert 1 <= len(finished) < total and all(r["metrics"]["completed"] == 1.0 for r in finished)
    assert not list(tmp.glob("qcosim_*"))                         # the workers' extraction folders
    assert not list(tmp.glob("dask-scratch-space/worker-*"))       # the killed workers' folders
