"""Sweep scaling: N runs on a LocalCluster of W worker processes against the same runs serially.

    python benchmarks/sweep_scaling.py [--runs 16] [--workers 2] [--scenario S] [--stop-time T]
                                       [--results benchmarks/sweep_scaling.md]

The runs are the scenario with seeds 1..N (a sweep file written to a temporary folder). Serial:
``system.sweep.run_sweep(..., serial=True)``, every run one after another in this process. Parallel:
``run_sweep(..., workers=W)`` (LocalCluster, one thread per worker process). Both walls include
everything the user waits for (the parallel one includes starting and stopping the cluster; the
cluster start-up alone is also measured). The two tables are then compared run by run (every
metric, bit for bit).
"""
from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from quadrotor_cosim.system.project import DEFAULT_SCENARIO, load_scenario
from quadrotor_cosim.system.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]

VOLATILE = {"task_wall_s", "worker", "wall_time_s", "realtime_factor"}


def _busy() -> float:
    """CPU seconds used by the whole machine so far (/proc/stat), or NaN."""
    try:
        with open("/proc/stat") as fh:
            f = fh.readline().split()[1:]
        user, nice, system, idle, iowait, irq, softirq, steal = (int(x) for x in f[:8])
        return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        return float("nan")


def _own() -> float:
    import resource
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def _rows(path):
    with open(path, newline="") as fh:
        return {r["run_id"]: r for r in csv.DictReader(fh)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/sweep_scaling.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    ap.add_argument("--stop-time", type=float, default=None, help="default: the scenario's")
    ap.add_argument("--results", default=str(ROOT / "benchmarks" / "sweep_scaling.md"),
                    help="Markdown output ('' for none)")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    stop = args.stop_time or sc.stop_time
    cmd = "python benchmarks/sweep_scaling.py " + " ".join(argv if argv is not None else sys.argv[1:])
    with tempfile.TemporaryDirectory(prefix="qcosim_scaling_") as tmp:
        tmp = Path(tmp)
        sweep = tmp / "scaling.toml"
        seeds = ", ".join(str(i) for i in range(1, args.runs + 1))
        sweep.write_text(f'scenario = "{Path(args.scenario).resolve().as_posix()}"\n'
                         f"stop_time = {stop!r}\nseeds = [{seeds}]\n")
        b0, o0 = _busy(), _own()
        t0 = time.perf_counter()
        ser = run_sweep(sweep, tmp / "serial", serial=True, progress=False, plots=False)
        t_ser = time.perf_counter() - t0
        other_ser = (_busy() - b0) - (_own() - o0)
        import dask
        from dask.distributed import Client, LocalCluster
        from quadrotor_cosim.system.engine.ensemble import LOCAL_WORKER_CONFIG
        t0 = time.perf_counter()
        with dask.config.set(LOCAL_WORKER_CONFIG):
            cl = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                              dashboard_address=None)
        Client(cl).close()
        cl.close()
        t_start = time.perf_counter() - t0
        b0, o0 = _busy(), _own()
        t0 = time.perf_counter()
        par = run_sweep(sweep, tmp / "parallel", workers=args.workers, progress=False, plots=False)
        t_par = time.perf_counter() - t0
        other_par = (_busy() - b0) - (_own() - o0)
        a, b = _rows(ser["table"]), _rows(par["table"])
        mism = [(rid, c) for rid in a for c in a[rid]
                if c not in VOLATILE and a[rid][c] != b.get(rid, {}).get(c)]
        ok = ser["ok"] == par["ok"] == args.runs and not mism
        task = [float(r["task_wall_s"]) for r in a.values()]
    speed = t_ser / t_par
    lines = [
        "# Sweep scaling",
        "",
        f"Command: `{cmd.strip()}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  ",
        f"Machine: nproc {os.cpu_count()}, Python {platform.python_version()}, {platform.platform()}  ",
        f"Runs: {args.runs} x {Path(args.scenario).name} ({stop:g} s simulated each, seeds 1..{args.runs}); "
        f"mean run {sum(task) / len(task):.2f} s in the serial sweep.",
        "",
        "| mode | wall s | speed-up |",
        "|---|---:|---:|",
        f"| serial, one process (`--serial`) | {t_ser:.1f} | 1.00 |",
        f"| LocalCluster, {args.workers} worker processes x 1 thread (incl. cluster start/stop) "
        f"| {t_par:.1f} | {speed:.2f} |",
        "",
        f"LocalCluster start + stop alone: {t_start:.1f} s. Run by run, serial and parallel tables "
        f"{'agree bit for bit on every metric' if ok else 'DIFFER: ' + repr(mism[:5])} "
        f"({ser['ok']} / {par['ok']} runs ok).  ",
        f"CPU time used by other processes on the machine meanwhile (machine busy time from "
        f"/proc/stat minus this process tree's): {other_ser:.1f} s during the serial sweep, "
        f"{other_par:.1f} s during the parallel one (the machine is shared; a busy neighbour "
        f"lowers the speed-up).",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.results:
        Path(args.results).write_text(text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
