"""Ensembles at the cost of the simulation: sweep runs, the full report and a tuning study,
as ratios against the stepping loop alone, measured in the same run (issue 24).

    python benchmarks/ensemble.py                       # every part; the table to benchmarks/ensemble.md
    python benchmarks/ensemble.py --part run --repeat 9 # one part: run | rates | report | plant | vehicles | tune
    python benchmarks/ensemble.py --results ''          # print only

Parts (the default scenario, 63 s, native FMI 2.0 blocks unless said):
* run: the stepping loop alone (an open session, no sink) against one ensemble run keeping its
  metrics (reset, initialisation, the loop, the streamed metrics: what a sweep run costs in a
  worker) and keeping its rows too, medians of ``--repeat`` alternated repeats, and where the
  difference goes (the reset and initialisation, the metrics).
* rates: runs per second of 40 runs on 1 worker (this process), a LocalCluster of 2 worker
  processes (its start timed apart) and an external scheduler with two workers
  (``dask scheduler`` and ``dask worker`` on 127.0.0.1, started here).
* report: ``system/report.py`` whole (21 scenarios x 20 seeds x 63 s, 2 workers) as a process:
  wall time, bytes written to disk (the tree's write_bytes, getrusage ru_oublock x 512) and kept
  (the output folder's size).
* plant: the stepping loop of the default scenario (10 s) with each plant in the same run: our
  plant's native build (the ensembles' default), its Python FMU, RotorPy's (RotorPyQuadrotor, the
  Table 1 vehicle) as people run it (solve_ivp RK45, aero and motor lag on) and with aero and
  motor lag off, solve_ivp and fixed-step RK4; per-step cost and ratios to our plants.
* vehicles: ``system/vehicles.py`` whole (the report section on RotorPy's vehicles) as a
  process: wall time, against the report's 20 s.
* tune: a 1000-run study (``scenarios/tuning/default.toml``: 3 seeds per candidate, 334
  candidates, 2 workers, no validation) as a process: wall time.
The machine is shared: the load average is printed with every part; compare ratios within a part.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import resource
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "scenarios" / "default.toml"
TARGETS = {"run": 1.5, "report_s": 20.0, "report_written_mb": 200.0, "report_kept_mb": 50.0, "tune_s": 40.0}


def loadavg() -> str:
    with open("/proc/loadavg") as fh:
        return " ".join(fh.read().split()[:3])


# ----------------------------------------------------------------------------- run
def part_run(repeat: int) -> list[str]:
    from quadrotor_cosim.system.api import LOADER
    from quadrotor_cosim.system.engine import ensemble
    from quadrotor_cosim.system.engine.ensemble import RunSpec
    from quadrotor_cosim.system.project import load_structure, resolve
    from quadrotor_cosim.system.engine.session import Session
    structure = {"native": 2}
    sc = load_structure(str(DEFAULT), structure)
    session = Session(resolve(sc))
    n = session.steps_to(sc.stop_time)
    spec = RunSpec("bench", str(DEFAULT), structure, seed=1, stop_time=sc.stop_time)
    ensemble.run_one(LOADER, spec)                       # the worker's session opened once
    traces = RunSpec("bench-t", str(DEFAULT), structure, seed=1, stop_time=sc.stop_time, keep="traces")
    loop, start, run, trace = [], [], [], []
    load0 = loadavg()
    for _ in range(repeat):                              # alternated, so a drift hits all alike
        t0 = time.perf_counter()
        session.start({}, 1, sc.stop_time)
        t1 = time.perf_counter()
        session.advance_to(n, [])
        t2 = time.perf_counter()
        start.append(t1 - t0)
        loop.append(t2 - t1)
        t0 = time.perf_counter()
        res = ensemble.run_one(LOADER, spec)
        run.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        ensemble.run_one(LOADER, traces)
        trace.append(time.perf_counter() - t0)
        assert res["status"] == "ok", res["error"]
    session.close()
    ensemble.close_sessions()
    med = statistics.median
    ratio = med(r / lp for r, lp in zip(run, loop))
    return [f"### One run (default scenario, {n} steps, native FMI 2.0 blocks; {repeat} alternated repeats; "
            f"load {load0} -> {loadavg()})", "",
            "| what | median ms | per step µs |", "|---|---:|---:|",
            f"| the stepping loop alone (open session, no sink) | {1e3 * med(loop):.2f} | {1e6 * med(loop) / n:.2f} |",
            f"| reset and initialise the 6 FMUs | {1e3 * med(start):.2f} | |",
            f"| an ensemble run keeping its metrics (what a sweep run costs) | {1e3 * med(run):.2f} | "
            f"{1e6 * med(run) / n:.2f} |",
            f"| an ensemble run keeping its rows too | {1e3 * med(trace):.2f} | {1e6 * med(trace) / n:.2f} |", "",
            f"Sweep run over the stepping loop: **{ratio:.2f}x** (median of the per-repeat ratios; target at most "
            f"{TARGETS['run']}x). The rest: reset and initialisation {1e3 * med(start):.2f} ms, the streamed "
            f"metrics and the run's own bookkeeping {1e3 * (med(run) - med(loop) - med(start)):.2f} ms.", ""]


# ----------------------------------------------------------------------------- rates
def _ensemble(pool, runs: int):
    from quadrotor_cosim.system.api import run_many
    t0 = time.perf_counter()
    ens = run_many("default", seeds=range(1, runs + 1), native=True, pool=pool)
    wall = time.perf_counter() - t0
    assert not ens.failed, ens.failed[:1]
    return wall


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def part_rates(runs: int = 40) -> list[str]:
    from quadrotor_cosim.system.engine.ensemble import Pool
    rows = []
    load0 = loadavg()
    with Pool(1) as pool:
        _ensemble(pool, 2)                                   # the session opened once, not timed
        rows.append(("1 worker (this process)", 0.0, _ensemble(pool, runs)))
    t0 = time.perf_counter()
    with Pool(2) as pool:
        start = time.perf_counter() - t0
        _ensemble(pool, 4)                                   # each worker opens its session
        rows.append(("LocalCluster, 2 worker processes", start, _ensemble(pool, runs)))
    port = _free_port()
    bindir = Path(sys.executable).parent
    procs = [subprocess.Popen([str(bindir / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", "127.0.0.1:0"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    addr = f"tcp://127.0.0.1:{port}"
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([str(bindir / "dask"), "worker", addr, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          start_new_session=True))
        t0 = time.perf_counter()
        from dask.distributed import Client
        with Client(addr, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        start = time.perf_counter() - t0
        with Pool(1, addr) as pool:
            _ensemble(pool, 4)
            rows.append((f"external scheduler ({addr}), 2 workers", start, _ensemble(pool, runs)))
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        for p in procs:
            p.wait(timeout=30)
    out = [f"### Runs per second ({runs} runs of the default scenario, 63 s, native FMI 2.0 blocks, metrics "
           f"kept; warm workers; load {load0} -> {loadavg()})", "",
           "| where | start s (not counted) | wall s | runs/s |", "|---|---:|---:|---:|"]
    out += [f"| {w} | {s:.2f} | {wall:.2f} | {runs / wall:.1f} |" for w, s, wall in rows]
    return out + [""]


# ----------------------------------------------------------------------------- processes
def _tree_written_bytes(cmd, cwd) -> tuple[float, float, int]:
    """(wall s, bytes the process tree dirtied on disk, exit status) of a command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_oublock
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    written = (resource.getrusage(resource.RUSAGE_CHILDREN).ru_oublock - before) * 512
    if res.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(map(str, cmd))} exited {res.returncode}:\n{res.stderr[-2000:]}")
    return wall, written, res.returncode


def _size(folder: Path) -> int:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())


def part_report() -> list[str]:
    load0 = loadavg()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "report"
        wall, written, _ = _tree_written_bytes([sys.executable, str(ROOT / "system" / "report.py"), "--out", str(out)],
                                               ROOT)
        kept = _size(out)
    mb = 1e6
    return [f"### The full report ({ 'python system/report.py' }: 21 scenarios x 20 seeds x 63 s, 2 workers, native "
            f"blocks; load {load0} -> {loadavg()})", "",
            "| wall s | written MB | kept MB |", "|---:|---:|---:|",
            f"| {wall:.1f} | {written / mb:.1f} | {kept / mb:.1f} |", "",
            f"Targets: at most {TARGETS['report_s']:g} s, {TARGETS['report_written_mb']:g} MB written, "
            f"{TARGETS['report_kept_mb']:g} MB kept.", ""]


def part_plant(seconds: float = 10.0, repeat: int = 3) -> list[str]:
    from quadrotor_cosim.system.project import load_structure, resolve
    from quadrotor_cosim.system.engine.session import Session
    rotorpy = {"components": {"plant": {"fmu": "RotorPyQuadrotor"}}}
    variants = {   # label -> (structure, plant parameters); "python_plant": the other blocks native
        "our plant, native (QuadrotorC)": ({"native": 2}, {}),
        "our plant, Python FMU (Quadrotor)": ({"native": 2, "python_plant": True}, {}),
        "RotorPy, RK45, aero and motor lag on (its default)": ({"native": 2, **rotorpy}, {}),
        "RotorPy, RK45, aero and motor lag off": ({"native": 2, **rotorpy}, {"aero": False, "motor_dynamics": False}),
        "RotorPy, RK4 (1 step), aero and motor lag off": ({"native": 2, **rotorpy},
                                                          {"aero": False, "motor_dynamics": False, "integrator": "rk4"}),
    }
    load0 = loadavg()
    sessions = {}
    for label, (structure, params) in variants.items():
        structure = dict(structure)
        python_plant = structure.pop("python_plant", False)
        sc = load_structure(str(DEFAULT), structure)
        if python_plant:     # native selection replaces every project model, the plant too: undo it
            sc.data["components"]["plant"]["fmu"] = "Quadrotor"
        sessions[label] = (Session(resolve(sc)), params)
    times: dict = {label: [] for label in variants}
    n = 0
    for _ in range(repeat):                              # alternated, so a drift hits all alike
        for label, (session, params) in sessions.items():
            session.start({"plant": params} if params else {}, 1, seconds)
            n = session.steps_to(seconds)
            t0 = time.perf_counter()
            session.advance_to(n, [])
            times[label].append(time.perf_counter() - t0)
    for session, _ in sessions.values():
        session.close()
    med = {label: statistics.median(ts) for label, ts in times.items()}
    ours_c, ours_py = med["our plant, native (QuadrotorC)"], med["our plant, Python FMU (Quadrotor)"]
    lines = [f"### The plants (default scenario, {n} steps, the other blocks native FMI 2.0; median of {repeat} "
             f"alternated repeats; load {load0} -> {loadavg()})", "",
             "| plant | loop ms | per step µs | / our native plant's loop | / our Python plant's loop |",
             "|---|---:|---:|---:|---:|"]
    for label, t in med.items():
        lines.append(f"| {label} | {1e3 * t:.1f} | {1e6 * t / n:.1f} | {t / ours_c:.0f}x | {t / ours_py:.1f}x |")
    return lines + ["", "The whole loop per step (six FMUs); the RotorPy rows' difference to the native row is "
                    "RotorPy's cost.", ""]


def part_vehicles() -> list[str]:
    load0 = loadavg()
    with tempfile.TemporaryDirectory() as tmp:
        wall, _, code = _tree_written_bytes([sys.executable, str(ROOT / "system" / "vehicles.py"), "--out",
                                             str(Path(tmp) / "v")], ROOT)
    return [f"### The report section on RotorPy's vehicles (`python system/vehicles.py`: 195 runs of 20 s, "
            f"2 workers; load {load0} -> {loadavg()})", "",
            f"Wall {wall:.1f} s (exit {code}); the report's own target is {TARGETS['report_s']:g} s.", ""]


def part_tune(runs: int = 1000) -> list[str]:
    load0 = loadavg()
    seeds = 3   # scenarios/tuning/default.toml
    trials = -(-runs // seeds)
    with tempfile.TemporaryDirectory() as tmp:
        wall, _, code = _tree_written_bytes([sys.executable, str(ROOT / "system" / "tune.py"),
                                             str(ROOT / "scenarios" / "tuning" / "default.toml"), "--out", str(Path(tmp) / "t"),
                                             "--trials", str(trials), "--no-validate", "--native", "--workers", "2"], ROOT)
    return [f"### A tuning study of {trials * seeds} runs ({trials} candidates x {seeds} seeds, TPE, batch 4, "
            f"2 workers, native blocks, no validation; load {load0} -> {loadavg()})", "",
            f"Wall {wall:.1f} s ({trials * seeds / wall:.1f} runs/s; exit {code}); target at most "
            f"{TARGETS['tune_s']:g} s for 1000 runs.", ""]


PARTS = {"run": None, "rates": part_rates, "report": part_report, "plant": part_plant, "vehicles": part_vehicles,
         "tune": part_tune}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--part", choices=["all", *PARTS], default="all")
    ap.add_argument("--repeat", type=int, default=7, help="repeats of the 'run' part (default 7)")
    ap.add_argument("--results", default=str(ROOT / "benchmarks" / "ensemble.md"),
                    help="markdown file for the tables ('' to print only)")
    args = ap.parse_args(argv)
    if shutil.which(os.environ.get("CC", "cc")) is None:
        print("ensemble.py: the native blocks need a C compiler (cc)", file=sys.stderr)
        return 2
    parts = list(PARTS) if args.part == "all" else [args.part]
    lines = ["# Ensemble benchmark", "",
             f"Command: `python benchmarks/ensemble.py{'' if args.part == 'all' else ' --part ' + args.part}`  ",
             f"Date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC  ",
             f"Machine: nproc {os.cpu_count()}, Python {platform.python_version()}, {platform.platform()}", ""]
    for part in parts:
        chunk = part_run(args.repeat) if part == "run" else PARTS[part]()
        print("\n".join(chunk), flush=True)
        lines += chunk
    if args.results:
        Path(args.results).write_text("\n".join(lines) + "\n")
        print(f"written: {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
