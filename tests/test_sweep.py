"""system/sweep.py on a real Dask cluster: a scheduler and two worker processes started here on
loopback as subprocesses (bounded waits, always killed), compared run by run with the same
scenarios run serially; a failing run recorded as failed; --resume skips finished runs."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.system

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"
VOLATILE = {"task_wall_s", "worker", "wall_time_s", "realtime_factor"}

SWEEP = f"""
description = "test: 2 scales x 2 masses (one invalid) x 2 seeds, 1.5 s each"
scenario = "{DEFAULT.as_posix()}"
stop_time = 1.5
seeds = [1, 2]

[set]
"parameters.disturbance.profile" = "paper"
"metrics.transient" = 0.5

[grid]
"parameters.disturbance.scale" = [1.0, 4.0]
"parameters.plant.m" = [0.486, -1.0]
"""


def _rows(path):
    with open(path, newline="") as fh:
        return {r["run_id"]: r for r in csv.DictReader(fh)}


def _kill(procs):
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except (ProcessLookupError, PermissionError):
                p.terminate()
    deadline = time.monotonic() + 10
    for p in procs:
        try:
            p.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                p.kill()
            p.wait(timeout=5)


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """tcp address of a scheduler with two single-thread worker processes, on 127.0.0.1."""
    pytest.importorskip("distributed")
    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = []
    logs = []

    def start(args, name):
        log = open(tmp / f"{name}.log", "w")
        logs.append(log)
        p = subprocess.Popen([sys.executable, "-m"] + args, cwd=tmp, env=env, stdout=log,
                             stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(p)
        return p

    try:
        start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
               "--no-dashboard", "--scheduler-file", str(sched_file)], "scheduler")
        deadline = time.monotonic() + 60
        addr = None
        while time.monotonic() < deadline:
            if procs[0].poll() is not None:
                pytest.fail(f"dask scheduler exited: {(tmp / 'scheduler.log').read_text()[-2000:]}")
            if sched_file.is_file():
                try:
                    addr = json.loads(sched_file.read_text())["address"]
                    break
                except (ValueError, KeyError):
                    pass
            time.sleep(0.2)
        assert addr and addr.startswith("tcp://127.0.0.1:"), "scheduler did not start within 60 s"
        for i in (1, 2):
            start(["distributed.cli.dask_worker", addr, "--nthreads", "1", "--nworkers", "1",
                   "--no-dashboard", "--memory-limit", "0", "--name", f"w{i}",
                   "--local-directory", str(tmp / f"w{i}")], f"worker{i}")
        from dask.distributed import Client
        with Client(addr, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
            assert len(c.scheduler_info()["workers"]) == 2
        yield addr
    finally:
        _kill(procs)
        for log in logs:
            log.close()


@pytest.fixture(scope="module")
def sweep_run(dask_cluster, tmp_path_factory):
    from quadrotor_cosim.system.sweep import run_sweep
    tmp = tmp_path_factory.mktemp("sweep")
    sweep = tmp / "test_sweep.toml"
    sweep.write_text(SWEEP)
    res = run_sweep(sweep, tmp / "out", scheduler=dask_cluster, progress=False)
    return sweep, res


@pytest.mark.slow
def test_sweep_on_dask_equals_serial_runs(sweep_run, tmp_path):
    """Every run of the distributed sweep (native blocks, FMUs reset between runs in the workers,
    metrics streamed) equals the same scenario run serially here as a command-line run does it
    (Python FMUs, a result folder), with the same seed: every metric bit for bit."""
    from quadrotor_cosim.system.engine.ensemble import flatten_metrics
    from quadrotor_cosim.system.project import load_scenario
    from quadrotor_cosim.system.run import run_scenario
    from quadrotor_cosim.system.engine.sweep_file import load_sweep
    sweep, res = sweep_run
    assert res["runs"] == 8 and res["ran"] == 8
    assert res["ok"] == 4 and res["failed"] == 4
    assert res["blocks"] == "native FMI 2.0 builds"
    rows = _rows(res["table"])
    assert len(rows) == 8
    workers = {r["worker"] for r in rows.values()}
    assert all(not w.endswith(f":{os.getpid()}") for w in workers), "runs must run in the workers"
    assert not (res["out"] / "runs").exists()       # keep = metrics: nothing written per run
    compared = 0
    for run in load_sweep(sweep).runs:
        row = rows[run.run_id]
        assert row["seed"] == str(run.seed)
        assert row["parameters.disturbance.scale"] == repr(run.values["parameters.disturbance.scale"])
        if run.values["parameters.plant.m"] < 0:
            continue
        assert row["status"] == "ok", row["error"]
        out = tmp_path / run.run_id
        info = run_scenario(load_scenario(sweep.parent / load_sweep(sweep).scenario, run.overrides), out,
                            plots=False)
        serial = flatten_metrics(info)
        for key, value in serial.items():
            if key in row and key not in VOLATILE:
                assert row[key] == repr(value), (run.variant, run.seed, key)
                compared += 1
    assert compared >= 4 * 30
    # seeds matter and scales matter: the four ok runs are four different results
    ok = [r for r in rows.values() if r["status"] == "ok"]
    assert len({r["tracking_rmse.x"] for r in ok}) == 4


def test_keep_all_writes_each_runs_folder_as_a_single_run(tmp_path):
    """keep = "all": every run's result folder under runs/, its results.csv byte for byte the
    command-line run's."""
    from quadrotor_cosim.system.project import load_scenario
    from quadrotor_cosim.system.run import run_scenario
    from quadrotor_cosim.system.engine.sweep_file import load_sweep
    from quadrotor_cosim.system.sweep import run_sweep
    sweep = tmp_path / "all.toml"
    sweep.write_text(SWEEP.replace("[0.486, -1.0]", "[0.486]").replace("seeds = [1, 2]", "seeds = [3]"))
    res = run_sweep(sweep, tmp_path / "out", serial=True, progress=False, keep="all", plots=False)
    assert res["ok"] == res["runs"] == 2, _rows(res["table"])
    for run in load_sweep(sweep).runs:
        out = tmp_path / "single" / run.run_id
        run_scenario(load_scenario(sweep.parent / load_sweep(sweep).scenario, run.overrides), out, plots=False)
        assert (res["out"] / "runs" / run.run_id / "results.csv").read_bytes() == (out / "results.csv").read_bytes()


@pytest.mark.slow
def test_failing_run_is_recorded_not_lost(sweep_run):
    sweep, res = sweep_run
    failed = [r for r in _rows(res["table"]).values() if r["status"] == "failed"]
    assert len(failed) == 4
    for r in failed:
        assert r["parameters.plant.m"] == "-1.0"
        assert "'m'" in r["error"] and "minimum" in r["error"], r["error"]
        assert r["tracking_rmse.x"] == ""


@pytest.mark.slow
def test_resume_skips_finished_runs(sweep_run):
    from quadrotor_cosim.system.sweep import SweepError, run_sweep
    sweep, res = sweep_run
    table = res["table"]
    before = _rows(table)
    # drop one finished ok run from the table, as if the sweep had been interrupted before it
    victim = next(rid for rid, r in before.items() if r["status"] == "ok")
    with open(table, newline="") as fh:
        lines = fh.read().splitlines(keepends=True)
    table.write_text("".join(l for l in lines if not l.startswith(victim)))
    with pytest.raises(SweepError, match="--resume"):
        run_sweep(sweep, res["out"], serial=True, progress=False)
    again = run_sweep(sweep, res["out"], serial=True, resume=True, progress=False, plots=False)
    assert again["ran"] == 1 and again["skipped"] == 7
    after = _rows(table)
    assert set(after) == set(before)
    for c, v in before[victim].items():
        if c not in VOLATILE:
            assert after[victim][c] == v, c
    for rid in before:
        if rid != victim:
            assert after[rid] == before[rid]     # untouched
    # --retry-failed runs the failed ones again (and they fail again)
    retry = run_sweep(sweep, res["out"], serial=True, resume=True, retry_failed=True,
                      progress=False, plots=False)
    assert retry["ran"] == 4 and retry["failed"] == 4
    assert (res["out"] / "summary.csv").is_file() and (res["out"] / "metrics_by_parameter.png").is_file()


def test_sweep_file_random_sample_is_seeded(tmp_path):
    from quadrotor_cosim.system.engine.sweep_file import SweepError, load_sweep
    text = f"""
scenario = "{DEFAULT.as_posix()}"
seeds = [3, 4]
[random]
samples = 5
seed = 11
"parameters.controller.K1_x" = [0.05, 0.2]
"parameters.controller.law" = {{ choices = ["bioinspired", "conventional"] }}
"parameters.sensor.fault_bias_onset" = [1, 5]
"""
    f = tmp_path / "r.toml"
    f.write_text(text)
    a, b = load_sweep(f), load_sweep(f)
    assert len(a.runs) == 10
    assert [r.run_id for r in a.runs] == [r.run_id for r in b.runs]
    assert [r.values for r in a.runs] == [r.values for r in b.runs]
    for r in a.runs:
        assert 0.05 <= r.values["parameters.controller.K1_x"] <= 0.2
        assert r.values["parameters.controller.law"] in ("bioinspired", "conventional")
        assert isinstance(r.values["parameters.sensor.fault_bias_onset"], int)
        assert r.overrides["parameters"]["controller"]["K1_x"] == r.values["parameters.controller.K1_x"]
        assert r.overrides["seed"] == r.seed
    f.write_text(text.replace("seed = 11", "seed = 12"))
    assert [r.values for r in load_sweep(f).runs] != [r.values for r in a.runs]
    f.write_text(text.replace('"parameters.controller.K1_x"', '"controller.K1_x"'))
    with pytest.raises(SweepError, match="controller.K1_x"):
        load_sweep(f)


@pytest.mark.slow
def test_sigterm_stops_a_sweep_and_resume_finishes_it(tmp_path):
    """SIGTERM during a (serial) sweep: exit 130, the finished runs are in the table, the
    interrupted one is not recorded, temporary folders are removed, and --resume completes it."""
    import signal
    import subprocess
    import sys
    import time
    root = Path(__file__).resolve().parents[1]
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'scenario = "{(root / "scenarios" / "default.toml").as_posix()}"\nseeds = [1, 2, 3]\n'
                     '[set]\n"stop_time" = 150.0\n')
    out = tmp_path / "out"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    cmd = [sys.executable, str(root / "system" / "sweep.py"), str(sweep), "--out", str(out), "--serial", "--no-plots",
           "--python-blocks"]   # the Python FMUs: a run lasts long enough to be interrupted in
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        table = out / "sweep.csv"
        while time.time() < deadline:
            if table.exists() and table.read_text().count(",ok,") >= 1:
                break
            time.sleep(0.2)
        else:
            pytest.fail("no run finished")
        time.sleep(0.3)                         # inside the second run (a run takes over 1 s)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    rows = table.read_text()
    assert rows.count(",ok,") == 1 and ",failed," not in rows
    assert not any(p.name.startswith("qcosim_") for p in tmp.iterdir())
    res = subprocess.run(cmd + ["--resume"], cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert table.read_text().count(",ok,") == 3
    assert "2 run now, 1 skipped" in res.stdout
