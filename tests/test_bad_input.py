"""Every bad input refused before anything is written (issue 28, item 5).

Exit status 2 (or ConfigurationError in the API), a message naming the file, the key and what was
expected, no traceback, and nothing on disk: paths no file system can hold, ``timeout`` out of
range or without isolation, sweep and tuning values of the wrong type, a tuning objective no run
can compute, a malformed or unreachable scheduler address; a full TMPDIR named as such (exit 1,
nothing written); closed standard descriptors. Rows of docs/reliability.md (``X``).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hostile import build_hostile_c, hostile_system
from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
HOVER = ROOT / "scenarios" / "hover.toml"
DEFAULT = ROOT / "scenarios" / "default.toml"


@pytest.fixture(scope="module")
def fx(tmp_path_factory, fixture_fmus):
    d = tmp_path_factory.mktemp("bad_input_fmus")
    return {"ramp": fixture_fmus["FxRamp"], "c": build_hostile_c(d)}


def _refused(capsys, tmp_path, scenario: Path, pattern: str, *extra) -> str:
    import re
    out = tmp_path / "out"
    rc = run_main([str(scenario), "--out", str(out), "--no-plots", *extra])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert re.search(pattern, err), err
    assert "Traceback" not in err and "unexpected" not in err, err
    assert not out.exists() and not list(tmp_path.glob(".out*")), list(tmp_path.iterdir())
    return err


@pytest.mark.parametrize("key,text", [
    ("ssd", 'ssd = "good\\u0000.ssd"\nstop_time = 0.1\n'),
    ("components.bad.fmu", 'extends = "good.toml"\n[components.bad]\nfmu = "x\\u0000.fmu"\n'),
    ("extends", 'extends = "go\\u0000od.toml"\n'),
])
def test_a_nul_in_a_path_is_refused_naming_the_key(capsys, tmp_path, fx, key, text):
    hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="good.toml", stop_time=0.1)
    p = tmp_path / "nul.toml"
    p.write_text(text)
    _refused(capsys, tmp_path, p, rf"nul\.toml: '?{key}'? .*: a path cannot contain a NUL character")


def test_an_overlong_name_and_a_nul_in_the_api_are_refused(capsys, tmp_path, fx):
    import quadrotor_cosim as qc
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="good.toml", stop_time=0.1)
    rc = run_main([str(p), "--out", str(tmp_path / ("x" * 300)), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and "is 300 bytes long, more than the 255 a file system allows" in err, err
    with pytest.raises(qc.ConfigurationError, match="NUL"):
        qc.simulate(str(p), out=str(tmp_path / "a\0b"))
    with pytest.raises(qc.ConfigurationError, match="NUL"):
        qc.simulate(str(tmp_path / "go\0od.toml"))
    assert sorted(x.name for x in tmp_path.iterdir()) == ["good.ssd", "good.toml"]


@pytest.mark.parametrize("value,pattern", [
    ("1e300", r"timeout must be a number of seconds above 0 and at most 3600 \(our rule\), got 1e\+300"),
    ("0", r"timeout must be a number of seconds above 0"),
    ("-1", r"timeout must be a number of seconds above 0"),
    ('"5"', r"timeout must be a number of seconds above 0 and at most 3600 \(our rule\), got '5'"),
    ("true", r"timeout must be a number of seconds above 0"),
])
def test_a_timeout_out_of_range_is_refused(capsys, tmp_path, fx, value, pattern):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="t.toml", stop_time=0.1,
                       extra=f'[components.bad]\nisolation = "process"\ntimeout = {value}\n')
    _refused(capsys, tmp_path, p, rf"t\.toml: components\.bad\.{pattern}")


def test_a_timeout_without_isolation_is_refused_and_accepted_with_isolate(capsys, tmp_path, fx):
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="t.toml", stop_time=0.1,
                       extra="[components.bad]\ntimeout = 5\n")
    _refused(capsys, tmp_path, p, r't\.toml: components\.bad\.timeout applies to an isolated FMU only '
                                  r'\(isolation = "process"\)')
    assert run_main([str(p), "--out", str(tmp_path / "iso"), "--no-plots", "--isolate"]) == 0


SWEEPS = [
    ("scenario = 5", r"'scenario' must be the path of the base scenario, got 5"),
    ('scenario = "{h}"\ngrid = 5', r"\[grid\] must be a table of dotted keys, got 5"),
    ('scenario = "{h}"\nset = 5', r"\[set\] must be a table of dotted keys, got 5"),
    ('scenario = "{h}"\nrandom = 5', r"\[random\] must be a table of dotted keys, got 5"),
    ('scenario = "{h}"\nstop_time = "20"', r"variant base: .*hover\.toml: 'stop_time' must be a finite number, got '20'"),
    ('scenario = "{h}"\n[grid]\nstop_time = ["20", 5.0]', r"variant stop_time=20: .*'stop_time' must be a finite number"),
    ('scenario = "{h}"\n[grid]\nseed = [1.5]', r"variant seed=1\.5: .*'seed' must be a non-negative integer, got 1\.5"),
    ('scenario = "{h}"\nseeds = "a"', r"'seeds' must be a non-empty list of non-negative integers"),
    ('scenario = "{h}"\n[grid]\nalgorithm = [3]', r"variant algorithm=3: .*'algorithm' must be str, got 3"),
    ('scenario = "a\\u0000b"', r"'scenario' 'a\\x00b': a path cannot contain a NUL character"),
    ('scenario = "{h}"\n[random]\nsamples = 2\nstop_time = ["a", "b"]', r"\[random\]: 'stop_time' must be \[low, high\]"),
    ('scenario = "{h}"\n[grid]\n"parameters.plant.m" = ["heavy"]', r"variant m=heavy: parameters\.plant\.m = 'heavy': expected a number \(Real in the FMU\)"),
]


@pytest.mark.slow
@pytest.mark.parametrize("text,pattern", SWEEPS)
def test_a_sweep_file_of_the_wrong_types_is_refused_before_anything_is_written(capsys, tmp_path, text, pattern):
    import re

    from quadrotor_cosim.system import sweep
    f = tmp_path / "sw.toml"
    f.write_text(text.format(h=HOVER) + "\n")
    rc = sweep.main([str(f), "--out", str(tmp_path / "o"), "--serial", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and re.search(r"sw\.toml: " + pattern, err), err
    assert "Traceback" not in err and "unexpected" not in err
    assert not (tmp_path / "o").exists()


def test_a_non_utf8_sweep_file_is_refused(capsys, tmp_path):
    from quadrotor_cosim.system import sweep
    f = tmp_path / "sw.toml"
    f.write_bytes(b'scenario = "caf\xe9"\n')
    assert sweep.main([str(f), "--serial"]) == 2
    assert "sw.toml: not UTF-8 text (byte 15" in capsys.readouterr().err


TUNES = [
    ("scenario = 5\nseeds = [1]", r"'scenario' must be the path of the base scenario .*got 5"),
    ('scenario = "a\\u0000b"\nseeds = [1]', r"'scenario' must be the path of the base scenario \(a file name without NUL"),
    ('scenario = "{d}"\nseeds = "a"', r"'seeds' must be a non-empty list of distinct non-negative integers"),
    ('scenario = "{d}"\nseeds = [1]\ntrials = "x"', r"'trials' must be an integer >= 1, got 'x'"),
    ('scenario = "{d}"\nseeds = [1]\nstop_time = "20"', r"'stop_time' must be a positive number, got '20'"),
    ('scenario = "{d}"\nseeds = [1]\ntrials = 2\n[tune.x]\nkeys = 5\nlow = 1\nhigh = 2',
     r"tune\.x\.keys must be a non-empty list"),
    ('scenario = "{d}"\nseeds = [1]\ntrials = 2\nvalidation_scenarios = []\n[set]\n"parameters.controller.m" = "heavy"',
     r"'scenario' / \[set\]: component controller: parameter 'm' expects a number \(Real\), got 'heavy'"),
]


@pytest.mark.slow
@pytest.mark.parametrize("text,pattern", TUNES)
def test_a_tuning_spec_of_the_wrong_types_is_refused(tmp_path, text, pattern):
    import re
    f = tmp_path / "spec.toml"
    f.write_text(text.format(d=DEFAULT) + "\n")
    r = subprocess.run([PY, str(ROOT / "system" / "tune.py"), str(f), "--out", str(tmp_path / "o"), "--workers", "1"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and re.search(pattern, r.stderr), r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "o").exists()


def test_a_tuning_objective_no_run_can_compute_is_refused_before_the_budget(tmp_path):
    """5 s runs against the 10 s transient: the tracking error after it is never computed; refused
    after one check run of the base scenario, nothing written (the 50 trials never run)."""
    f = tmp_path / "spec.toml"
    f.write_text(f'scenario = "{DEFAULT}"\nseeds = [1]\ntrials = 50\nstop_time = 5.0\nvalidation_scenarios = []\n')
    r = subprocess.run([PY, str(ROOT / "system" / "tune.py"), str(f), "--out", str(tmp_path / "o"), "--workers", "1"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 2, r.stderr
    assert ("objective: metric 'tracking_position_rmse_after_transient_m' cannot be computed from this "
            "scenario's runs") in r.stderr and "stop time 5 s gives None" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


ADDRESSES = [("garbage", "expected tcp://HOST:PORT"), ("", "expected an address tcp://HOST:PORT"),
             ("tcp://127.0.0.1:99999", "port 99999 is outside 1..65535"), ("tcp://[::1", "expected tcp://HOST:PORT"),
             ("gopher://h:1", "unknown scheme 'gopher'"), ("tcp://h o:1", "no spaces or control characters"),
             ("tcp://[zz]:1", "[zz] is not an IPv6 address")]


@pytest.mark.parametrize("address,message", ADDRESSES)
def test_a_malformed_scheduler_address_is_refused_at_once(capsys, tmp_path, address, message):
    from quadrotor_cosim.system import sweep
    from quadrotor_cosim.system.engine.ensemble import EnsembleError, Pool
    f = tmp_path / "sw.toml"
    f.write_text(f'scenario = "{HOVER}"\nstop_time = 0.1\nseeds = [1]\n')
    rc = sweep.main([str(f), "--out", str(tmp_path / "o"), "--scheduler", address, "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()
    with pytest.raises(EnsembleError, match="--scheduler"):
        Pool(scheduler=address)


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_an_unreachable_scheduler_is_refused_within_the_connect_timeout_and_nothing_is_written(tmp_path):
    """A port nobody listens on: sweep, report and tune say so (exit 2) and write nothing; the
    sweep.csv written first blocked the next run before."""
    from quadrotor_cosim.system.engine.ensemble import CONNECT_TIMEOUT
    address = f"tcp://127.0.0.1:{_free_port()}"
    sw = tmp_path / "sw.toml"
    sw.write_text(f'scenario = "{HOVER}"\nstop_time = 0.1\nseeds = [1]\n')
    spec = tmp_path / "spec.toml"
    spec.write_text(f'scenario = "{DEFAULT}"\nseeds = [1]\ntrials = 1\nvalidation_scenarios = []\n')
    for tool, args in (("sweep.py", [str(sw), "--no-plots"]), ("report.py", ["--seeds", "1", "--stop-time", "0.1"]),
                       ("tune.py", [str(spec)])):
        out = tmp_path / tool
        r = subprocess.run([PY, str(ROOT / "system" / tool), *args, "--out", str(out), "--scheduler", address],
                           cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert r.returncode == 2, (tool, r.stderr)
        assert f"cannot reach the Dask scheduler at '{address}' within {CONNECT_TIMEOUT:g} s" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and not out.exists(), (tool, r.stderr)


def test_a_full_tmpdir_is_named_and_nothing_is_written(capsys, tmp_path, fx):
    mnt = tmp_path / "tmp"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {r.stderr.decode().strip()}")
    try:
        p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="t.toml", stop_time=0.1)
        proc = subprocess.run([PY, str(ROOT / "system" / "run.py"), str(p), "--out", str(tmp_path / "o"), "--no-plots"],
                              cwd=ROOT, capture_output=True, text=True, timeout=300, env=dict(os.environ, TMPDIR=str(mnt)))
        assert proc.returncode == 1, proc.stderr
        assert f"cannot extract FxRamp.fmu into the temporary folder {mnt}" in proc.stderr, proc.stderr
        assert "(TMPDIR): No space left on device" in proc.stderr and "writing the results into" not in proc.stderr
        assert not (tmp_path / "o").exists() and not list(tmp_path.glob(".o*"))
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("closed", ["0<&- 1>&-", "0<&- 1>&- 2>&-", "1>&-"])
def test_closed_standard_descriptors_with_an_isolated_fmu(tmp_path, fx, closed):
    """The worker's channel never lands on 0, 1 or 2 (it did: its traceback reached the user) and
    a closed stdout is no 'unexpected AttributeError'."""
    p = hostile_system(tmp_path, fx["ramp"], fx["c"], {"mode": 0}, name="t.toml", stop_time=0.2)
    out = tmp_path / "o"
    cmd = f"{PY} {ROOT / 'system' / 'run.py'} {p} --out {out} --no-plots --isolate {closed} 2>{tmp_path / 'err'}" \
        if "2>&-" not in closed else f"{PY} {ROOT / 'system' / 'run.py'} {p} --out {out} --no-plots --isolate {closed}"
    r = subprocess.run(["bash", "-c", cmd], cwd=ROOT, timeout=300)
    assert r.returncode == 0
    err = (tmp_path / "err").read_text() if (tmp_path / "err").exists() else ""
    assert "Traceback" not in err and "unexpected" not in err, err
    assert json.loads((out / "metrics.json").read_text())["complete"] is True
