"""Reliability (issue 9): bad input, failing FMUs, interruption, determinism, no leaks.

Every case runs the real CLI or master on real FMUs built by the project (plus the deliberately
faulty fixture FMU). docs/reliability.md lists what each case produces.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from quadrotor_cosim.system.run import main as run_main

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
DEFAULT = ROOT / "scenarios" / "default.toml"


def _scenario(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _bad(capsys, tmp_path, args, pattern):
    out = tmp_path / "out"
    rc = run_main([*map(str, args), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2, err
    import re
    assert re.search(pattern, err, re.S), err
    # nothing that looks like a result
    assert not (out / "results.csv").exists() and not (out / "metrics.json").exists()
    return err


def test_malformed_toml_names_file_and_line(capsys, tmp_path):
    p = _scenario(tmp_path, 'ssd = "../system/quadrotor/quadrotor.ssd"\nstop_time = = 3\n')
    _bad(capsys, tmp_path, [p], r"s\.toml: malformed TOML: .*line 2")


def test_malformed_ssd_names_file_and_line(capsys, tmp_path):
    (tmp_path / "bad.ssd").write_text('<?xml version="1.0"?>\n<ssd:SystemStructureDescription\n  <oops>\n')
    p = _scenario(tmp_path, 'ssd = "bad.ssd"\nstop_time = 1.0\n')
    _bad(capsys, tmp_path, [p], r"bad\.ssd:\d+: malformed XML")


def test_ssd_that_breaks_the_schema_names_the_line(capsys, tmp_path):
    base = (ROOT / "system" / "quadrotor" / "plant_only.ssd").read_text()
    (tmp_path / "schema.ssd").write_text(base.replace("ssd:Elements>", "ssd:Elementz>"))
    p = _scenario(tmp_path, 'ssd = "schema.ssd"\nstop_time = 1.0\n')
    _bad(capsys, tmp_path, [p], r"schema\.ssd:\d+: does not conform to the SSP 1\.0 schema")
    # valid against the schema, but a parameter without a name is still refused, with its line
    (tmp_path / "noname.ssd").write_text(base.replace('name="thrust"', 'nam="thrust"'))
    p = _scenario(tmp_path, 'ssd = "noname.ssd"\nstop_time = 1.0\n', "noname.toml")
    _bad(capsys, tmp_path, [p], r"noname\.ssd:\d+: ssv:Parameter without a name")


def test_unknown_key_lists_valid_ones(capsys, tmp_path):
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\nstop_tme = 2.0\n')
    _bad(capsys, tmp_path, [p], r"unknown key 'stop_tme'; valid keys are:.*stop_time")


def test_missing_fmu_file(capsys, tmp_path):
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\n[components.plant]\nfmu = "nowhere/Vendor.fmu"\n')
    _bad(capsys, tmp_path, [p], r"components\.plant\.fmu: FMU file .*nowhere/Vendor\.fmu does not exist")


def test_file_that_is_not_an_fmu(capsys, tmp_path):
    (tmp_path / "fake.fmu").write_text("not a zip")
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\n[components.plant]\nfmu = "fake.fmu"\n')
    _bad(capsys, tmp_path, [p], r"component plant.*fake\.fmu is not an FMU \(not a zip archive\)")


def _repack(src: Path, dest: Path, edit) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dest


def test_fmi3_and_model_exchange_only_are_refused(capsys, tmp_path, project_fmus):
    q = project_fmus["Quadrotor"]
    _repack(q, tmp_path / "fmi1.fmu", lambda t: t.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\n[components.plant]\nfmu = "fmi1.fmu"\n')
    _bad(capsys, tmp_path, [p], r"fmi1\.fmu is FMI 1\.0; this master runs FMI 2\.0 and 3\.0")

    def me(t):
        import re
        return re.sub(r"<CoSimulation [^>]*/>", '<ModelExchange modelIdentifier="Quadrotor"/>', t)
    _repack(q, tmp_path / "me.fmu", me)
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\n[components.plant]\nfmu = "me.fmu"\n', "me.toml")
    _bad(capsys, tmp_path, [p], r"me\.fmu does not support co-simulation")


def test_zip_slip_is_refused_before_anything_is_written(tmp_path, project_fmus):
    from quadrotor_cosim.system.engine import ComponentConfig, ConfigurationError, Master
    evil = tmp_path / "evil.fmu"
    with zipfile.ZipFile(project_fmus["Quadrotor"]) as zin, zipfile.ZipFile(evil, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        zout.writestr("../../escaped_by_zip_slip.txt", "gotcha")
    with pytest.raises(ConfigurationError, match=r"'\.\./\.\./escaped_by_zip_slip\.txt' escapes the extraction folder"):
        Master([ComponentConfig("plant", evil)], [])   # refused when the archive is first read
    import tempfile
    assert not list(Path(tempfile.gettempdir()).glob("escaped_by_zip_slip.txt"))
    assert not list(Path(tempfile.gettempdir()).parent.glob("escaped_by_zip_slip.txt"))
    absolute = tmp_path / "abs.fmu"
    with zipfile.ZipFile(project_fmus["Quadrotor"]) as zin, zipfile.ZipFile(absolute, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        zout.writestr(zipfile.ZipInfo("/tmp/absolute_member.txt"), "gotcha")
    with pytest.raises(ConfigurationError, match="absolute path"):
        Master([ComponentConfig("plant", absolute)], [])


def test_parameter_out_of_range_or_not_finite(capsys, tmp_path):
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\n[parameters.plant]\nm = -0.5\n')
    _bad(capsys, tmp_path, [p], r"component plant: parameter 'm' = -0\.5 is below its declared minimum 1e-06 \[kg\]")
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\n[parameters.controller]\nK1_x = nan\n', "nan.toml")
    _bad(capsys, tmp_path, [p], r"component controller: parameter 'K1_x' must be finite, got nan")
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\n[parameters.plant]\nmass = 1.0\n', "typo.toml")
    _bad(capsys, tmp_path, [p], r"no parameter 'mass'")


def test_stop_time_not_a_whole_number_of_steps(capsys, tmp_path):
    _bad(capsys, tmp_path, [DEFAULT, "--stop-time", "1.005"],
         r"stop time 1\.005 s is not a whole number of 0\.01 s steps.*use e\.g\. 1 or 1\.01")


def test_failing_fmu_keeps_results_marked_incomplete(capsys, tmp_path, fixture_fmus):
    """An FMU that raises in doStep: exit 1, its name, the time and its log; rows so far kept."""
    from quadrotor_cosim.system.engine.ssp import write_ssd
    ssd = tmp_path / "faulty.ssd"
    write_ssd(ssd, "faulty",
              [{"name": "src", "source": str(fixture_fmus["FxRamp"]), "connectors": [("y", "output", "Real", "m")]},
               {"name": "bad", "source": str(fixture_fmus["FxFaulty"]),
                "connectors": [("u", "input", "Real", "m")], "parameters": [("fail_time", "Real", 0.3)]}],
              [("src", "y", "bad", "u")])
    p = _scenario(tmp_path, 'ssd = "faulty.ssd"\nstop_time = 1.0\noutputs = ["src.y", "bad.y"]\n')
    out = tmp_path / "out"
    rc = run_main([str(p), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "component bad: fmi2DoStep failed at t = 0.3 s" in err and "deliberate fault at t=0.31" in err
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] is False and "component bad" in info["error"] and info["steps_done"] == 30
    assert not (out / "results.csv").exists()
    rows = (out / "results.incomplete.csv").read_text().splitlines()
    assert rows[0] == "time,src.y,bad.y" and rows[-1].startswith("0.3,") and len(rows) == 32


@pytest.mark.slow
@pytest.mark.parametrize("sig,native", [(signal.SIGTERM, False), (signal.SIGINT, False), (signal.SIGHUP, False),
                                        (signal.SIGINT, True)])
def test_interruption_keeps_results_and_cleans_up(tmp_path, sig, native):
    """native: every block native, so the C stepping loop runs no Python between its row blocks
    but the signal check (system/engine/cloop)."""
    out = tmp_path / "out"
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    proc = subprocess.Popen([PY, str(ROOT / "system" / "run.py"), str(DEFAULT), "--stop-time", "2000",
                             "--out", str(out), "--no-plots"] + (["--native"] if native else []), cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:   # wait until rows are being written
            part = next(tmp_path.glob(".out.staging-*/results.csv.part"), None)   # staging.py
            if part is not None and part.exists() and part.stat().st_size > 200_000:
                break
            time.sleep(0.1)
        else:
            pytest.fail("the run did not start writing results")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err
    info = json.loads((out / "metrics.json").read_text())
    assert info["complete"] is False and info["steps_done"] > 100
    lines = (out / "results.incomplete.csv").read_text().splitlines()
    assert len(lines) >= info["steps_done"] and all(len(l.split(",")) == len(lines[0].split(",")) for l in lines[-3:])
    assert not (out / "results.csv").exists() and not (out / "results.csv.part").exists()
    assert list((tmp_path / "tmp").iterdir()) == []    # extraction folders removed
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out", "tmp"]   # no staging left


def _short_run(tmp_path, name, overrides=""):
    p = _scenario(tmp_path, f'extends = "{DEFAULT}"\nstop_time = 5.0\n' + overrides, f"{name}.toml")
    out = tmp_path / name
    assert run_main([str(p), "--out", str(out), "--no-plots"]) == 0
    return (out / "results.csv").read_bytes()


def test_same_scenario_and_seed_give_byte_identical_results(tmp_path, capsys):
    a = _short_run(tmp_path, "a")
    b = _short_run(tmp_path, "b")
    assert a == b
    # orders the data flow does not constrain: the three sources before or after each other
    c = _short_run(tmp_path, "c", 'order = ["disturbance", "plant", "trajectory", "sensor", "filter", "controller"]\n')
    d = _short_run(tmp_path, "d", 'order = ["plant", "trajectory", "disturbance", "sensor", "filter", "controller"]\n')
    assert a == c == d


def test_a_different_seed_changes_every_noise_channel(tmp_path, capsys):
    from quadrotor_cosim.system.engine.results import read_csv
    _short_run(tmp_path, "s1")
    _short_run(tmp_path, "s2", "seed = 2\n")
    c1, d1 = read_csv(tmp_path / "s1" / "results.csv")
    c2, d2 = read_csv(tmp_path / "s2" / "results.csv")
    noise = [c for c in c1 if c.startswith(("disturbance.w_", "disturbance.v_"))]
    assert len(noise) == 24
    for c in noise:
        i = c1.index(c)
        assert np.mean(d1[:, i] != d2[:, i]) > 0.99, c


LEAK_SCRIPT = r"""
import os, sys, threading, glob, tempfile, json
sys.path.insert(0, {root!r})
from quadrotor_cosim.system.project import load_scenario, build_system
from quadrotor_cosim.system.engine import Master
def rss():
    for l in open('/proc/self/status'):
        if l.startswith('VmRSS'):
            return int(l.split()[1])
def state():
    return dict(rss=rss(), fds=len(os.listdir('/proc/self/fd')), threads=len(os.listdir('/proc/self/task')),
                tmp=len(os.listdir(tempfile.gettempdir())))
def runs(path, n, stop):
    sc = load_scenario(path, overrides={{"stop_time": stop}})
    for _ in range(n):
        comps, links = build_system(sc)
        Master(comps, links, record=sc.outputs).run(stop, lambda r: None)
runs({hover!r}, 20, 0.5); runs({default!r}, 20, 0.05)   # warm-up: caches, allocator arenas
before = state()
runs({hover!r}, 200, 0.5)
runs({default!r}, 50, 0.05)
print(json.dumps(dict(before=before, after=state())))
from quadrotor_cosim.system.engine import exit_process
exit_process(0)
"""


@pytest.mark.slow
def test_200_runs_in_one_process_do_not_leak(tmp_path):
    (tmp_path / "tmp").mkdir()
    script = LEAK_SCRIPT.format(root=str(ROOT), hover=str(ROOT / "scenarios" / "hover.toml"), default=str(DEFAULT))
    res = subprocess.run([PY, "-c", script], capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, TMPDIR=str(tmp_path / "tmp")))
    assert res.returncode == 0, res.stderr[-2000:]
    d = json.loads(res.stdout.strip().splitlines()[-1])
    b, a = d["before"], d["after"]
    assert a["fds"] == b["fds"] and a["threads"] == b["threads"] and a["tmp"] == b["tmp"], d
    assert a["rss"] < 1.10 * b["rss"], d
