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

Execution: the ensemble driver (ensemble.py): a LocalCluster of worker processes (``--workers``,
default 2, one thread each: Python FMUs run inside the worker's own interpreter, so one run per
process at a time), an existing cluster (``--scheduler``), or this process (``--serial``, the
reference the sweep is checked against). A worker keeps each system it has opened and resets its
FMUs between runs; the runs go in batches. What a run keeps: its metrics (default; nothing is
written per run) or, with ``keep = "all"``, its result folder ``DIR/runs/<run id>/`` as a single
run writes it, on the worker's file system. The caller names the *loader* that turns the base
scenario and a run's structure overrides into a scenario in the workers (the project's FMU
library and build selection: system/sweep.py).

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

import csv
import io
import math
import os
import sys
import time
from pathlib import Path
from typing import Callable, Optional

from .ensemble import CONNECT_TIMEOUT, EnsembleError, Pool, RunSpec, check_address, split_overrides
from .errors import ConfigurationError
from .postprocess import Application
from .sweep_file import RUN_COLUMNS, Run, Sweep, SweepError, load_sweep, run_id  # noqa: F401

BASE_COLUMNS = ["run_id", "variant", "seed", "status", "error", "task_wall_s", "worker"]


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
def _result_row(res: dict) -> dict:
    """An ensemble result as the table takes it."""
    return {"status": res["status"], "error": res.get("error", ""), "metrics": res.get("metrics") or {},
            "task_wall_s": (res.get("info") or {}).get("wall_time_s"), "worker": res.get("worker", "")}


def run_sweep(sweep_file, out_dir=None, scheduler: Optional[str] = None, workers: int = 2,
              resume: bool = False, retry_failed: bool = False, serial: bool = False,
              progress: bool = True, plots: bool = True, connect_timeout: float = CONNECT_TIMEOUT,
              loader: str = "", figure_format: str = "png", keep: str = "metrics",
              structure: Optional[dict] = None, check: Optional[Callable] = None) -> dict:
    """Run a sweep; returns {"table", "ran", "skipped", "ok", "failed", "wall_s", ...}.

    ``loader``: 'module:function' importable in every worker (ensemble.py); ``structure``:
    overrides added to every run's system (the caller's, e.g. which builds run); ``check``:
    called as ``check(scenario, structure, parameters)`` for every variant before anything runs
    (bad input is SweepError then). ``keep``: "metrics" or "all" (a result folder per run)."""
    if not loader:
        raise SweepError("run_sweep needs the loader of the runs' scenarios (ensemble.py)")
    if keep not in ("metrics", "all"):
        raise SweepError(f"keep {keep!r}: a sweep keeps 'metrics' or 'all' (a result folder per run)")
    sw = load_sweep(sweep_file)
    out = Path(out_dir) if out_dir else Path.cwd() / "out" / "sweeps" / sw.name
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a folder")
    table = Table(out / "sweep.csv", sw.keys, sw.metric_columns())
    if table.path.exists() and not resume:
        raise SweepError(f"{table.path} exists: pass --resume to continue it, or choose another --out")
    specs, by_id, checked = {}, {r.run_id: r for r in sw.runs}, set()
    for r in sw.runs:
        s, params, seed, stop = split_overrides(r.overrides)
        s.update(structure or {})
        key = repr((sorted(s.items()), sorted(params.items())))
        if check is not None and key not in checked:   # every variant once, before anything runs
            try:
                check(str(sw.scenario), s, params)
            except ConfigurationError as e:
                raise SweepError(f"{sw.path}: variant {r.variant}: {e}") from None
            checked.add(key)
        specs[r.run_id] = RunSpec(r.run_id, str(sw.scenario), s, params, seed, stop, keep,
                                  out_dir=str((out / "runs" / r.run_id).resolve()) if keep == "all" else None)
    if scheduler is not None and not serial:
        try:
            check_address(scheduler)       # malformed: at once, before anything is written
        except EnsembleError as e:
            raise SweepError(str(e)) from None
    table.load()
    order = [r.run_id for r in sw.runs]
    done = {rid for rid, row in table.rows.items()
            if row["status"] == "ok" or (row["status"] == "failed" and not retry_failed)}
    todo = [specs[r.run_id] for r in sw.runs if r.run_id not in done]
    pool = None
    try:
        if todo:   # the scheduler reached (or the cluster started) before the table is written
            pool = Pool(1 if serial else workers, None if serial else scheduler, connect_timeout)
    except EnsembleError as e:
        raise SweepError(str(e)) from None
    try:
        out.mkdir(parents=True, exist_ok=True)
        table.write(order)
    except OSError as e:
        if pool is not None:
            pool.close()
        raise SweepError(f"--out {out}: cannot write the table there: {e.strerror}") from None
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), unit="run", desc=sw.name, file=sys.stderr, mininterval=0.5)
    t0 = time.perf_counter()
    counts = {"ok": 0, "failed": 0}

    def finish(res):
        table.add(by_id[res["run_id"]], _result_row(res))
        table.write(order)
        counts[res["status"]] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(ok=counts["ok"], failed=counts["failed"], refresh=False)

    try:
        if pool is not None:
            finished = pool.run(todo, loader, finish)
            where = pool.describe()
        else:
            finished, where = True, "nothing to run"
    except EnsembleError as e:
        raise SweepError(str(e)) from None
    finally:
        if bar is not None:
            bar.close()
        if pool is not None:
            pool.close()
    if not finished:
        raise KeyboardInterrupt("the sweep was stopped; finished runs are in the table")
    wall = time.perf_counter() - t0
    written = write_summary(table, out, list(dict.fromkeys(r.variant for r in sw.runs)), sw.app,
                            figure_format) if plots else []
    statuses = [table.rows[rid]["status"] for rid in order if rid in table.rows]
    return {"table": table.path, "out": out, "runs": len(sw.runs), "ran": len(todo),
            "skipped": len(sw.runs) - len(todo), "ok": statuses.count("ok"),
            "failed": statuses.count("failed"), "wall_s": wall, "files": written,
            "run_ids": order, "where": where}
