"""Bad input never ends in a traceback, results are never lost or mixed (issue 15).

Each case is a row of docs/reliability.md. Mostly through ``system/run.py``'s ``main`` in this
process (the exit code it would give); crashes, locks and pipes through a subprocess.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from hostile import build_hostile_c, hostile_system
from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
HOVER = ROOT / "scenarios" / "hover.toml"


@pytest.fixture(scope="module")
def fx(tmp_path_factory, fixture_fmus):
    d = tmp_path_factory.mktemp("robust_fmus")
    return {"ramp": fixture_fmus["FxRamp"], "c": build_hostile_c(d)}


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _ok_result(tmp_path, fx) -> tuple[Path, Path, dict]:
    """A complete result in tmp_path/out, from a small scenario."""
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="good.toml", stop_time=0.2)
    out = tmp_path / "out"
    assert run_main([str(p), "--out", str(out), "--no-plots"]) == 0
    return p, out, snapshot(out)


def _bad(capsys, tmp_path, fx, text: str | bytes, pattern: str, name="bad.toml"):
    """exit 2, the message, no traceback, the existing result byte for byte unchanged."""
    import re
    _, out, before = _ok_result(tmp_path, fx)
    capsys.readouterr()
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    rc = run_main([str(p), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert re.search(pattern, err, re.S), err
    assert "Traceback" not in err
    assert snapshot(out) == before
    assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(".out")) == [".out.lock"]
    return err


def _base(tmp_path, fx) -> str:
    hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="base.toml", stop_time=0.2)
    return 'extends = "base.toml"\n'


def test_non_utf8_scenario(capsys, tmp_path, fx):
    _bad(capsys, tmp_path, fx, b'description = "caf\xe9"\n', r"bad\.toml: not UTF-8 text")


def test_extends_that_is_not_a_path(capsys, tmp_path, fx):
    _bad(capsys, tmp_path, fx, "extends = 5\n", r"'extends' must be the path of a scenario file, got 5")


def test_deep_extends_chain(capsys, tmp_path, fx):
    base = _base(tmp_path, fx)
    (tmp_path / "c0.toml").write_text(base)
    for k in range(1, 200):
        (tmp_path / f"c{k}.toml").write_text(f'extends = "c{k - 1}.toml"\n')
    _bad(capsys, tmp_path, fx, 'extends = "c199.toml"\n', r"'extends' chain deeper than 32 files")


def test_tiny_step(capsys, tmp_path, fx):
    _bad(capsys, tmp_path, fx, _base(tmp_path, fx) + "step = 1e-10\n", r"step 1e-10 s is below the smallest step 1e-06 s")


@pytest.mark.parametrize("bounds,pattern", [
    ('bounds = { plantx = [0.0, 1.0] }', r"bounds key 'plantx': expected 'component.variable'"),
    ('bounds = { "bad.y" = [nan, 1.0] }', r"bounds\['bad.y'\] = \[nan, 1.0\]: low must be <= high, neither NaN"),
    ('bounds = { "bad.y" = [2.0, 1.0] }', r"bounds\['bad.y'\] = \[2.0, 1.0\]: low must be <= high"),
    ('bounds = { "bad.y" = [0.0, true] }', r"bounds\['bad.y'\] must be \[low, high\]"),
])
def test_bad_bounds(capsys, tmp_path, fx, bounds, pattern):
    _bad(capsys, tmp_path, fx, _base(tmp_path, fx) + bounds + "\n", pattern)


def test_unknown_contract_key_in_map(capsys, tmp_path, fx):
    _bad(capsys, tmp_path, fx, _base(tmp_path, fx) + '[components.bad.map]\nuu = "u"\n',
         r"components.bad.map: 'uu' is not a connector or parameter of bad in base.ssd; did you mean 'u'\?")


def test_two_contract_names_onto_one_variable(capsys, tmp_path, fx):
    _bad(capsys, tmp_path, fx, _base(tmp_path, fx) + '[components.bad.map]\nu = "u"\nmode = "u"\n',
         r"'u' and 'mode' are both mapped onto the FMU variable 'u'")


def test_bad_metrics_setting_writes_nothing(capsys, tmp_path, fx):
    _bad(capsys, tmp_path, fx, f'extends = "{HOVER}"\nstop_time = 0.1\n[metrics]\nbogus = 1\n', r"bogus")


def test_bad_isolation_settings(capsys, tmp_path, fx):
    _bad(capsys, tmp_path, fx, _base(tmp_path, fx) + '[components.bad]\nisolation = "thread"\n',
         r"components.bad.isolation must be one of 'none', 'process', got 'thread'")


def _corrupt_crc(src: Path, dest: Path) -> Path:
    """A copy with one byte of a stored member's data changed (its CRC no longer matches)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_STORED) as zout:
        for item in zin.infolist():
            zout.writestr(item.filename, zin.read(item.filename), zipfile.ZIP_STORED)
    data = bytearray(dest.read_bytes())
    at = data.index(b"<fmiModelDescription")   # inside modelDescription.xml's stored data
    data[at + 1] ^= 0x20
    dest.write_bytes(bytes(data))
    return dest


def test_fmu_with_a_crc_error(capsys, tmp_path, fx):
    bad = _corrupt_crc(fx["c"], tmp_path / "crc.fmu")
    _bad(capsys, tmp_path, fx, _base(tmp_path, fx) + f'[components.bad]\nfmu = "{bad}"\n',
         r"crc.fmu is a damaged archive: (CRC error in member 'modelDescription.xml'|Bad CRC-32)")


@pytest.mark.parametrize("cap,value,pattern", [
    ("MAX_ENTRY_BYTES", 100, r"archive member '.*' is \d+ bytes uncompressed, more than 100; refused"),
    ("MAX_TOTAL_BYTES", 1000, r"\d+ bytes uncompressed in all, more than 1000; refused"),
    ("MAX_ENTRIES", 1, r"\d+ archive members, more than 1; refused"),
])
def test_zip_bomb_caps(capsys, tmp_path, fx, monkeypatch, cap, value, pattern):
    """The caps are read from the archive's directory before anything is extracted; lowered
    here so that a real FMU exceeds them (building a 2 GiB archive would not make the test
    better)."""
    from quadrotor_cosim.system.engine import archives
    copy = tmp_path / "capped.fmu"
    copy.write_bytes(fx["c"].read_bytes())
    monkeypatch.setattr(archives, cap, value)
    _bad(capsys, tmp_path, fx, _base(tmp_path, fx) + f'[components.bad]\nfmu = "{copy}"\n', pattern)


def test_results_csv_existing_as_a_folder(capsys, tmp_path, fx):
    p, out, _ = _ok_result(tmp_path, fx)
    (out / "results.csv").unlink()
    (out / "results.csv").mkdir()
    assert run_main([str(p), "--out", str(out), "--no-plots"]) == 0, capsys.readouterr().err
    assert (out / "results.csv").is_file()


def test_output_folder_that_is_a_file_or_not_a_result(capsys, tmp_path, fx):
    p, _, _ = _ok_result(tmp_path, fx)
    (tmp_path / "afile").write_text("x")
    assert run_main([str(p), "--out", str(tmp_path / "afile"), "--no-plots"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    assert run_main([str(p), "--out", str(tmp_path / "mine"), "--no-plots"]) == 2
    assert "holds files that are not the result of a run" in capsys.readouterr().err
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


@pytest.fixture
def tmpfs(tmp_path):
    """A mount point for a tiny tmpfs (the test runs as root); skipped where mount is refused."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    mounted = []

    def mount(opts: str) -> Path:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(mnt)], capture_output=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs: {r.stderr.decode().strip()}")
        mounted.append(mnt)
        return mnt
    yield mount
    for m in mounted:
        subprocess.run(["umount", "-l", str(m)], capture_output=True)


def test_disk_full_is_a_failure_without_traceback(capsys, tmp_path, fx, tmpfs):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="long.toml", stop_time=100.0)
    short = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="short.toml", stop_time=0.1)
    mnt = tmpfs("size=64k")
    assert run_main([str(short), "--out", str(mnt / "out"), "--no-plots"]) == 0
    before = snapshot(mnt / "out")
    capsys.readouterr()
    rc = run_main([str(p), "--out", str(mnt / "out"), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "writing the results into" in err and "No space left on device" in err
    assert "nothing could be written;" in err and "partial results kept" not in err
    assert "Traceback" not in err
    assert not [x for x in mnt.iterdir() if "staging" in x.name]   # the staging folder is gone
    assert snapshot(mnt / "out") == before                          # the old result kept


def test_read_only_output_folder(capsys, tmp_path, fx, tmpfs):
    p, _, _ = _ok_result(tmp_path, fx)
    mnt = tmpfs("size=64k,ro")
    rc = run_main([str(p), "--out", str(mnt / "out"), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write in" in err and "Read-only file system" in err, err


@pytest.mark.slow
def test_unreachable_dask_scheduler_and_out_that_is_a_file(capsys, tmp_path, monkeypatch):
    import functools

    from quadrotor_cosim.system import sweep
    from quadrotor_cosim.system.engine import sweep as engine_sweep
    sw = tmp_path / "sw.toml"
    sw.write_text(f'scenario = "{HOVER}"\nstop_time = 0.1\nseeds = [1]\n')
    monkeypatch.setattr(engine_sweep, "run_sweep", functools.partial(engine_sweep.run_sweep, connect_timeout=2))
    rc = sweep.main([str(sw), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9' within 2 s" in err, err
    (tmp_path / "f").write_text("x")
    assert sweep.main([str(sw), "--out", str(tmp_path / "f"), "--serial"]) == 2
    assert "--out" in capsys.readouterr().err and (tmp_path / "f").read_text() == "x"


def test_closed_stdout_pipe_after_a_complete_run(tmp_path, fx):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="pipe.toml", stop_time=0.2)
    r, w = os.pipe()
    os.close(r)   # the reader went away before the summary is printed
    proc = subprocess.run([PY, str(ROOT / "system" / "run.py"), str(p), "--out", str(tmp_path / "o"),
                           "--no-plots"], stdout=w, stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=120)
    os.close(w)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["complete"] is True


def test_unexpected_exception_is_one_line_and_debug_shows_the_traceback(capsys, tmp_path, fx, monkeypatch):
    from quadrotor_cosim.system.engine import execution
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="u.toml", stop_time=0.2)

    def broken(*a, **k):
        return 1 / 0
    monkeypatch.setattr(execution, "run_scenario", broken)
    assert run_main([str(p), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "error: unexpected ZeroDivisionError at tests/test_robustness.py:" in err and "in broken" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "--debug" in err
    assert run_main([str(p), "--out", str(tmp_path / "o"), "--debug"]) == 1
    assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_csv_header_with_a_comma_is_quoted(capsys, tmp_path, fx):
    import csv

    from quadrotor_cosim.system.engine.ssp import write_ssd
    write_ssd(tmp_path / "comma.ssd", "comma",
              [{"name": "src,1", "source": str(fx["ramp"]), "connectors": [("y", "output", "Real", "m")]},
               {"name": "b", "source": str(fx["c"]), "connectors": [("u", "input", "Real", "m")]}],
              [("src,1", "y", "b", "u")])
    p = tmp_path / "comma.toml"
    p.write_text('ssd = "comma.ssd"\nstop_time = 0.1\n')
    assert run_main([str(p), "--out", str(tmp_path / "o"), "--no-plots"]) == 0, capsys.readouterr().err
    with open(tmp_path / "o" / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time", "src,1.y"] and len(rows) == 12 and all(len(r) == 2 for r in rows)


def test_default_output_folders_of_same_named_scenarios_differ(tmp_path):
    from quadrotor_cosim.system.engine.staging import default_out
    sc = tmp_path / "scenarios"
    a = default_out(sc / "a" / "x.toml", tmp_path / "out", sc)
    b = default_out(sc / "b" / "x.toml", tmp_path / "out", sc)
    c = default_out(tmp_path / "elsewhere" / "x.toml", tmp_path / "out", sc)
    d = default_out(tmp_path / "other" / "x.toml", tmp_path / "out", sc)
    assert a == tmp_path / "out" / "a" / "x" and b == tmp_path / "out" / "b" / "x"
    assert len({a, b, c, d}) == 4 and c.name.startswith("x-")


def _slow_run(tmp_path, fx, out: Path, name="slow.toml"):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name=name, stop_time=100000.0)
    proc = subprocess.Popen([PY, str(ROOT / "system" / "run.py"), str(p), "--out", str(out), "--no-plots"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline:
        part = next(out.parent.glob(f".{out.name}.staging-*/results.csv.part"), None)
        if part is not None and part.stat().st_size > 50_000:
            return proc
        time.sleep(0.1)
    proc.kill()
    pytest.fail("the run did not start writing")


def test_second_run_into_a_locked_folder_is_refused_naming_the_holder(capsys, tmp_path, fx):
    p, out, before = _ok_result(tmp_path, fx)
    proc = _slow_run(tmp_path, fx, out)
    try:
        rc = run_main([str(p), "--out", str(out), "--no-plots"])
        err = capsys.readouterr().err
        assert rc == 2 and f"is in use by another run (pid {proc.pid} on " in err, err
        assert snapshot(out) == before
    finally:
        proc.kill()
        proc.wait()


def test_kill_9_during_a_run_leaves_the_old_result_intact(tmp_path, fx):
    _, out, before = _ok_result(tmp_path, fx)
    proc = _slow_run(tmp_path, fx, out)
    proc.kill()
    proc.wait()
    assert snapshot(out) == before
    assert json.loads((out / "metrics.json").read_text())["complete"] is True


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_signal_during_report_exits_130_and_cleans_up(tmp_path, sig):
    """A signal while the report's runs go (in this process, Python FMUs: a run lasts long
    enough): exit 130, one line and no traceback, no report written, no temporary folder left,
    the runs that finished before it kept in runs/metrics.partial.jsonl (nothing written after
    the signal; the Dask cases: tests/test_signals.py)."""
    import signal
    import threading
    out = tmp_path / "rep"
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    proc = subprocess.Popen([PY, str(ROOT / "system" / "report.py"), "--out", str(out), "--stop-time", "60",
                             "--seeds", "1", "--serial", "--python-blocks"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err: list[str] = []
    reader = threading.Thread(target=lambda: err.extend(iter(lambda: proc.stderr.read(1), "")), daemon=True)
    reader.start()
    try:
        deadline = time.time() + 120
        while not re.search(r"\| 1/\d+ ", "".join(err)):   # the progress bar: one run finished, the next under way
            assert time.time() < deadline and proc.poll() is None, "no run finished: " + "".join(err)[-2000:]
            time.sleep(0.05)
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=120)
        reader.join(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(err)
    assert proc.returncode == 130, text[-2000:]
    assert "Traceback" not in text and not (out / "report.md").exists()
    assert list((tmp_path / "tmp").iterdir()) == []
    runs = [json.loads(line) for line in (out / "runs" / "metrics.partial.jsonl").read_text().splitlines()]
    total = int(re.search(r"\| 1/(\d+) ", text).group(1))
    assert 1 <= len(runs) < total and all(r["metrics"]["completed"] == 1.0 for r in runs)
    assert not (out / "runs" / "metrics.json").exists()


def test_signal_while_metrics_are_written_is_not_swallowed(capsys, tmp_path, fx, monkeypatch):
    """SIGTERM after the last step (metrics, plots): the results are complete and published, and
    the exit status is 130, not 0."""
    import signal

    from quadrotor_cosim.system.engine import execution
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="m.toml", stop_time=0.2)
    original = execution.write_json

    def write_json_then_sigterm(path, data, **options):
        os.kill(os.getpid(), signal.SIGTERM)   # the policy only records it
        return original(path, data, **options)
    monkeypatch.setattr(execution, "write_json", write_json_then_sigterm)
    assert run_main([str(p), "--out", str(tmp_path / "o"), "--no-plots"]) == 130
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["complete"] is True
    from quadrotor_cosim.system.engine import signals
    assert not signals.stop_requested()   # a later run in this process is not stopped by it


def test_a_system_exit_with_a_message_is_said_not_swallowed(capsys):
    """SystemExit("...") from below (system/build.py's failed builds, bad component scripts) is
    exit 2 with its message on stderr; argparse's SystemExit(2) and --help's SystemExit(0) stay quiet."""
    from quadrotor_cosim.system.engine.cli import guarded

    def failing_build(argv):
        raise SystemExit("building QuadrotorC failed:\ncc: error: no such file")
    assert guarded(failing_build, [], prog="run") == 2
    err = capsys.readouterr().err
    assert "run: error: building QuadrotorC failed:" in err and "no such file" in err

    def usage(argv):
        raise SystemExit(2)
    assert guarded(usage, []) == 2 and capsys.readouterr().err == ""
    assert guarded(lambda argv: (_ for _ in ()).throw(SystemExit(None)), []) == 0
