"""Parameter sweeps and Monte Carlo runs of a scenario on Dask distributed.

(command line: ``python system/sweep.py SWEEP.toml [--out DIR] [--workers N] [--scheduler
tcp://HOST:PORT] [--resume] [--retry-failed] [--serial]``)

A sweep file (TOML; paths relative to it) names a base scenario and what to vary::

    description = "seeds times gain"
    scenario = "../base.toml"         # base scenario
    stop_time = 20.0                   # optional: overrides the scenario's
    seeds = [1, 2, 3, 4]               # every variant runs once per seed

    [set]                              # optional: fixed overrides for every run (dotted keys)
    "parameters.source.shape" = "ramp"

    [grid]                             # full factorial over the listed values ...
    "parameters.gain.k" = [1.0, 4.0]
    "parameters.gain.mode" = ["fast", "exact"]

    # ... or a seeded random sample instead of [grid]:
    # [random]
    # samples = 8
    # seed = 0                                    # of the sampler (not of the noise)
    # "parameters.gain.k" = [0.05, 0.2]           # uniform in [low, high] (ints: integers)
    # "parameters.gain.mode" = { choices = ["fast", "exact"] }

(scenarios/sweeps/ holds the project's sweeps.)

Keys are dotted paths into the scenario (``parameters.<component>.<name>``, ``seed``,
``stop_time``, ``algorithm``, ...). A run is one variant and one seed; its id is a hash of its
resolved overrides (base scenario file, every override, seed), so it does not depend on the order
of the runs or on the machine.

Execution: a LocalCluster of worker processes (``--workers``, default 2, one thread each:
pythonfmu FMUs run inside the worker's own Python interpreter, so one run per process at a
time), or an existing cluster with ``--scheduler``. Each task calls the sweep's *runner* (a
``module:function`` name importable in the worker, e.g. ``system.run:run_file``) in a worker
(FMUs extracted there) and returns its metrics; per-run results go to
``DIR/runs/<run id>/`` on the worker's file system. ``--serial`` runs everything in this process
without Dask (the reference the sweep is checked against).

Output in DIR (default ``out/sweeps/<sweep name>``):

* ``sweep.csv``: one row per run: run id, variant, every swept value, seed, status (ok/failed),
  error, wall time, and the metrics the scenario's application names (``Application.sweep_columns``,
  flattened ``table.key``). Rewritten atomically (temporary file, then rename) after every finished run, so an
  interrupted sweep leaves a complete table of what finished; ``--resume`` skips the runs whose
  id is already in it (``--retry-failed`` re-runs the failed ones).
* ``summary.csv`` (per variant: count, mean, std, min, max of ``Application.summary_columns``)
  and the application's figure of the distribution per variant (``Application.sweep_figure``).

A failed run (bad parameter, FMU error, divergence, lost worker) is recorded as failed with its
error; it does not stop the sweep. Exit code 0 when every run is ok, 1 if some failed, 2 on a bad
sweep file.
"""
from __future__ import annotations

import copy
import csv
import io
import math
import logging
import os
import sys
import time
from pathlib import Path
from typing import Optional

from .postprocess import Application
from .sweep_file import RUN_COLUMNS, Run, Sweep, SweepError, load_sweep, run_id  # noqa: F401

BASE_COLUMNS = ["run_id", "variant", "seed", "status", "error", "task_wall_s", "worker"]


# Dask monitoring that competes with a CPU-bound run for the worker's GIL: the statistical
# profiler samples every thread's stack every 10 ms and the event loop ticks every 20 ms. Off /
# slower for the LocalCluster (runs ~7 % faster, docs/performance.md); results are unaffected.
# For an existing cluster start the workers with the same settings, e.g.
# DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL=1s
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                       "distributed.admin.tick.interval": "1s",
                       "distributed.admin.system-monitor.interval": "2s"}




# ----------------------------------------------------------------------------- one run
def flatten_metrics(info: dict) -> dict:
    """Numbers of a run's metrics, nested tables as 'table.key' (seed and step left out)."""
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            for kk, vv in v.items():
                if isinstance(vv, (int, float)) and not isinstance(vv, bool):
                    out[f"{k}.{kk}"] = vv
        elif isinstance(v, (int, float)) and not isinstance(v, bool) and k not in ("seed", "step"):
            out[k] = v
    return out


def run_task(spec: dict) -> dict:
    """Run one scenario (in a worker process or here); never raises, returns a result row."""
    import socket
    t0 = time.perf_counter()
    res = {"run_id": spec["run_id"], "status": "failed", "error": "",
           "worker": f"{socket.gethostname()}:{os.getpid()}", "started": time.time()}
    try:
        import importlib
        module, function = spec["runner"].split(":")
        runner = getattr(importlib.import_module(module), function)
        info = runner(spec["scenario"], copy.deepcopy(spec["overrides"]), Path(spec["out_dir"]))
        res["metrics"] = flatten_metrics(info)
        res["status"] = "ok"
    except KeyboardInterrupt:   # the sweep was interrupted (serial mode): not a result of the run
        raise
    except BaseException as e:  # noqa: BLE001 - a failed run is a result, not a crash
        text = f"{type(e).__name__}: {e}".strip().replace("\r", " ").replace("\n", " | ")
        res["error"] = text[:1000]
    res["task_wall_s"] = time.perf_counter() - t0
    res["finished"] = time.time()
    return res


# ----------------------------------------------------------------------------- the table
def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


class Table:
    """sweep.csv: rows keyed by run id, rewritten atomically after each change."""

    def __init__(self, path: Path, keys: list[str], metric_columns: list[str]):
        self.path = Path(path)
        self.columns = BASE_COLUMNS[:2] + list(keys) + BASE_COLUMNS[2:] + list(metric_columns)
        self.rows: dict[str, dict] = {}

    def load(self) -> None:
        if not self.path.is_file():
            return
        with open(self.path, newline="") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames != self.columns:
                raise SweepError(f"{self.path}: its columns differ from this sweep's; "
                                 "use another --out or remove the table")
            for r in reader:
                if r.get("run_id") and r.get("status") in ("ok", "failed"):
                    self.rows[r["run_id"]] = r

    def add(self, run: Run, res: dict) -> None:
        row = {"run_id": run.run_id, "variant": run.variant, "seed": run.seed,
               "status": res["status"], "error": res.get("error", ""),
               "task_wall_s": res.get("task_wall_s"), "worker": res.get("worker", "")}
        for k in run.values:
            row[k] = run.values[k]
        for k, v in (res.get("metrics") or {}).items():
            if k in self.columns:
                row[k] = v
        self.rows[run.run_id] = {c: _cell(row.get(c)) for c in self.columns}

    def write(self, order: list[str]) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        w.writeheader()
        rank = {rid: i for i, rid in enumerate(order)}
        for rid in sorted(self.rows, key=lambda r: rank.get(r, len(rank))):
            w.writerow(self.rows[rid])
        tmp = self.path.with_name(self.path.name + ".part")
        with open(tmp, "w", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)


# ----------------------------------------------------------------------------- summary, plots
def _num(s):
    try:
        x = float(s)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def write_summary(table: Table, out_dir: Path, variants: list[str],
                  app: Optional[Application] = None, figure_format: str = "png") -> list[Path]:
    """summary.csv (per variant: runs, mean, std, min, max of the application's summary columns)
    and the application's figure in ``figure_format`` (a format the application offers)."""
    ok = [r for r in table.rows.values() if r["status"] == "ok"]
    by: dict[str, list[dict]] = {}
    for r in ok:
        by.setdefault(r["variant"], []).append(r)
    order = [v for v in variants if v in by] + sorted(v for v in by if v not in variants)
    cols = list(app.summary_columns) if app else []
    lines = ["variant,runs,metric,mean,std,min,max"]
    for v in order:
        for c in cols:
            xs = [x for x in (_num(r.get(c)) for r in by[v]) if x is not None]
            if not xs:
                continue
            mean = sum(xs) / len(xs)
            std = math.sqrt(sum((x - mean) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
            lines.append(f"\"{v}\",{len(xs)},{c},{mean!r},{std!r},{min(xs)!r},{max(xs)!r}")
    written = []
    summary = out_dir / "summary.csv"
    tmp = summary.with_name(summary.name + ".part")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, summary)
    written.append(summary)
    if order and app is not None:
        figure = app.sweep_figure({v: by[v] for v in order}, order, out_dir, figure_format=figure_format)
        if figure is not None:
            written.append(figure)
    return written


# ----------------------------------------------------------------------------- running
def open_client(scheduler: Optional[str] = None, workers: int = 2, connect_timeout: float = 30.0):
    """(client, cluster): a Dask client of an existing scheduler (cluster None), or of a new
    LocalCluster of ``workers`` one-thread worker processes (close both when done).

    Raises SweepError when the scheduler cannot be reached within ``connect_timeout`` seconds."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        try:
            return Client(scheduler, timeout=connect_timeout), None
        except (OSError, TimeoutError, ValueError) as e:   # nothing ran: bad address (exit 2)
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                             f"{connect_timeout:g} s: {type(e).__name__}: {e}") from None
    import dask
    with dask.config.set(LOCAL_WORKER_CONFIG):   # forwarded to the worker processes
        # silence_logs: the worker processes share this process's stderr, and their shutdown
        # races (a heartbeat to a closing scheduler) print tracebacks at the user; a run's own
        # failure is a row of the result table, not a log line
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.CRITICAL)
    try:
        return Client(cluster), cluster
    except BaseException:
        cluster.close()
        raise


def run_sweep(sweep_file, out_dir=None, scheduler: Optional[str] = None, workers: int = 2,
              resume: bool = False, retry_failed: bool = False, serial: bool = False,
              progress: bool = True, plots: bool = True, connect_timeout: float = 30.0,
              runner: str = "quadrotor_cosim.system.engine.execution:run_file", figure_format: str = "png") -> dict:
    """Run a sweep; returns {"table", "ran", "skipped", "ok", "failed", "wall_s", ...}.

    ``runner``: 'module:function' importable in every worker, called as
    ``function(scenario_path, overrides, out_dir) -> metrics dict``."""
    sw = load_sweep(sweep_file)
    out = Path(out_dir) if out_dir else Path.cwd() / "out" / "sweeps" / sw.name
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SweepError(f"--out {out}: cannot create the folder: {e.strerror}") from None
    table = Table(out / "sweep.csv", sw.keys, sw.metric_columns())
    if table.path.exists() and not resume:
        raise SweepError(f"{table.path} exists: pass --resume to continue it, or choose another --out")
    table.load()
    order = [r.run_id for r in sw.runs]
    done = {rid for rid, row in table.rows.items()
            if row["status"] == "ok" or (row["status"] == "failed" and not retry_failed)}
    todo = [r for r in sw.runs if r.run_id not in done]
    specs = {r.run_id: {"run_id": r.run_id, "runner": runner, "scenario": str(sw.scenario),
                        "overrides": r.overrides,
                        "out_dir": str((out / "runs" / r.run_id).resolve())} for r in todo}
    by_id = {r.run_id: r for r in sw.runs}
    table.write(order)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="run", desc=sw.name, file=sys.stderr, mininterval=0.5)
    t0 = time.perf_counter()
    counts = {"ok": 0, "failed": 0}

    def finish(res):
        table.add(by_id[res["run_id"]], res)
        table.write(order)
        counts[res["status"]] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(ok=counts["ok"], failed=counts["failed"], refresh=False)

    client = cluster = None
    try:
        if serial or not todo:
            for r in todo:
                finish(run_task(specs[r.run_id]))
        else:
            from dask.distributed import as_completed
            from quadrotor_cosim.system.engine.sweep import run_task as task   # importable by reference in workers
            client, cluster = open_client(scheduler, workers, connect_timeout)
            futures = {}
            for r in todo:
                fut = client.submit(task, specs[r.run_id], key=f"qcosim-run-{r.run_id}-{os.getpid()}",
                                    pure=False, retries=0)
                futures[fut] = r.run_id
            for fut in as_completed(futures):
                rid = futures[fut]
                try:
                    res = fut.result()
                except BaseException as e:  # noqa: BLE001 - e.g. the worker died (KilledWorker)
                    res = {"run_id": rid, "status": "failed",
                           "error": f"{type(e).__name__}: {e}".replace("\n", " | ")[:1000]}
                finish(res)
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    wall = time.perf_counter() - t0
    written = write_summary(table, out, list(dict.fromkeys(r.variant for r in sw.runs)), sw.app,
                            figure_format) if plots else []
    statuses = [table.rows[rid]["status"] for rid in order if rid in table.rows]
    return {"table": table.path, "out": out, "runs": len(sw.runs), "ran": len(todo),
            "skipped": len(sw.runs) - len(todo), "ok": statuses.count("ok"),
            "failed": statuses.count("failed"), "wall_s": wall, "files": written,
            "run_ids": order}
