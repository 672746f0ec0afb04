"""Many runs of scenarios at the cost of their simulation: the one driver of sweeps, the report
and tuning, in this process or on a Dask cluster.

A run is a :class:`RunSpec`: a scenario file, the overrides that make its system (``structure``:
anything a scenario says but the per-run keys), and the per-run keys ``parameters``, ``seed``
and ``stop_time``. A worker (this process, or a Dask worker process) keeps one open
session.Session per system it has seen, so a run costs a reset of the FMUs and the stepping: no
scenario is resolved, no FMU extracted or instantiated again. What a run keeps is chosen:
``metrics`` (the application's metrics, streamed: no row is kept), ``traces`` (the rows in memory
too, every ``interval`` seconds) or ``all`` (a result folder as a single run writes it:
execution.run_scenario). Runs go to the workers in batches (one task per batch, ``batch_size``).

The engine knows no project: the caller names a *loader*, ``"module:function"`` importable in
every worker, called as ``function(scenario_path, structure) -> scenario.Scenario``.

A run that fails (bad parameter, FMU error, divergence, a lost worker) is a result: status
``failed``, its error, and whatever metrics it computed before (``complete`` false); it does not
stop the others. A stop request (signals.stop_requested, or the caller's ``should_stop``) stops
within about a second: pending tasks are cancelled, every finished run has been reported, and no
result that arrives after it is; the worker processes of a LocalCluster are stopped at once (a
running task cannot be interrupted otherwise). The workers of a LocalCluster ignore SIGINT (a
terminal's Ctrl-C reaches its whole process group): the client decides, and no worker prints a
traceback. A scheduler address is checked before anything runs: malformed at once, unreachable
within ``CONNECT_TIMEOUT`` seconds (EnsembleError, nothing written). The clusters: cluster.py.
"""
from __future__ import annotations

import copy
import importlib
import json
import logging
import math
import os
import socket
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

from . import signals
from .cluster import (CONNECT_TIMEOUT, LOCAL_WORKER_CONFIG, EnsembleError,  # noqa: F401
                      check_address, kill_workers, open_client)
from .errors import SimulationError

KEEP = ("metrics", "traces", "all")
PER_RUN = ("parameters", "seed", "stop_time")   # the keys a run may change on an open session
SESSIONS_PER_WORKER = 8      # open systems a worker keeps (least recently used closed first; our rule)

@dataclass
class RunSpec:
    """One run of an ensemble (see the module docstring); ``tag``: the caller's, returned as is."""
    run_id: str
    scenario: Any        # a file's path, or a scenario table
    structure: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    seed: Optional[int] = None
    stop_time: Optional[float] = None
    keep: str = "metrics"
    interval: Optional[float] = None
    out_dir: Optional[str] = None
    tag: Any = None

    def check(self) -> None:
        if self.keep not in KEEP:
            raise EnsembleError(f"run {self.run_id}: keep {self.keep!r} is not one of {', '.join(KEEP)}")
        if self.keep == "all" and not self.out_dir:
            raise EnsembleError(f"run {self.run_id}: keep 'all' needs an output folder")


def split_overrides(overrides: dict) -> tuple[dict, dict, Optional[int], Optional[float]]:
    """Scenario overrides -> (structure, parameters, seed, stop_time)."""
    structure = {k: v for k, v in overrides.items() if k not in PER_RUN}
    return structure, copy.deepcopy(overrides.get("parameters") or {}), overrides.get("seed"), \
        overrides.get("stop_time")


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


# ----------------------------------------------------------------------------- the worker's side
_SESSIONS: "OrderedDict[tuple, Any]" = OrderedDict()   # per process: (loader, scenario, structure) -> Session


def _loader(name: str) -> Callable:
    module, _, function = name.partition(":")
    return getattr(importlib.import_module(module), function)


def system_key(spec: RunSpec) -> str:
    """What makes a run's system: its scenario (a file or a table) and structure overrides."""
    return json.dumps([spec.scenario, spec.structure], sort_keys=True, default=str)


def _session(loader: str, spec: RunSpec):
    from .scenario import resolve
    from .session import Session
    key = (loader, system_key(spec))
    if key in _SESSIONS:
        _SESSIONS.move_to_end(key)
        return _SESSIONS[key]
    sc = _loader(loader)(spec.scenario, copy.deepcopy(spec.structure))
    session = Session(resolve(sc))
    _SESSIONS[key] = session
    while len(_SESSIONS) > SESSIONS_PER_WORKER:
        _SESSIONS.popitem(last=False)[1].close()
    return session


def _drop(session) -> None:
    for key, s in list(_SESSIONS.items()):
        if s is session:
            del _SESSIONS[key]
    try:
        session.close()
    except Exception:   # noqa: BLE001 - it failed already; the next run builds a new one
        pass


def _error_text(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}".strip().replace("\r", " ").replace("\n", " | ")[:1000]


def run_one(loader: str, spec: RunSpec, should_stop=None) -> dict:
    """One run in this process (see the module docstring); never raises but for a stop request."""
    from .postprocess import make_observer
    from .session import ObserverSink, Trace
    res = {"run_id": spec.run_id, "tag": spec.tag, "status": "failed", "error": "", "info": {},
           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    wall0, cpu0 = time.perf_counter(), time.process_time()
    session = None
    try:
        spec.check()
        if spec.keep == "all":
            res["info"] = _run_to_folder(loader, spec, should_stop)
        else:
            session = _session(loader, spec)
            sc = session.system.scenario
            stop = float(sc.stop_time if spec.stop_time is None else spec.stop_time)
            observer = make_observer(sc, False)
            observer.start(session.columns)
            trace = None
            if spec.keep == "traces":
                every = 1 if spec.interval is None else session.master.steps_for(spec.interval)
                trace = Trace(session.columns, session.units, max(every, 1))
            info = {"complete": False, "steps": 0, "error": ""}
            session.start(spec.parameters, spec.seed, stop)
            try:
                n = session.steps_to(stop)
                done = session.advance_to(n, [ObserverSink(observer, len(session.columns)), trace],
                                          should_stop=should_stop)
                info.update(complete=True, steps=done)
                wall = time.perf_counter() - wall0
                info["realtime_factor"] = stop / wall if wall > 0 else None
            except SimulationError as e:
                info.update(error=_error_text(e), steps=max(session.k or 0, 0))
                _drop(session)
                session = None
            try:
                info.update(observer.result(complete=info["complete"]))
            except Exception:   # noqa: BLE001 - too few rows for the metrics: the run's error is what matters
                pass
            info["warnings"] = list(getattr(session, "master", None).warnings if session else [])
            res["info"] = info
            if trace is not None:
                res["trace"] = {"columns": trace.columns, "units": trace.units, "data": trace.array()}
        complete = bool(res["info"].get("complete"))
        res["status"] = "ok" if complete else "failed"
        res["error"] = res["info"].get("error", "") if not complete else ""
    except KeyboardInterrupt:
        if session is not None:
            _drop(session)
        raise
    except BaseException as e:  # noqa: BLE001 - a failed run is a result, not a crash
        res["error"] = _error_text(e)
        if session is not None:
            _drop(session)
    res["info"].update(wall_time_s=time.perf_counter() - wall0, cpu_s=time.process_time() - cpu0)
    res["metrics"] = flatten_metrics(res["info"])
    return res


def _run_to_folder(loader: str, spec: RunSpec, should_stop) -> dict:
    """keep = "all": the run as a single run writes it (results.csv, metrics.json, ...)."""
    import json as _json

    from .execution import run_scenario
    overrides = dict(spec.structure)
    if spec.parameters:
        overrides["parameters"] = {**overrides.get("parameters", {}), **spec.parameters}
    if spec.seed is not None:
        overrides["seed"] = spec.seed
    if spec.stop_time is not None:
        overrides["stop_time"] = spec.stop_time
    sc = _loader(loader)(spec.scenario, overrides)
    out = Path(spec.out_dir)
    try:
        return run_scenario(sc, out, plots=False, should_stop=should_stop)
    except SimulationError:
        metrics = out / "metrics.json"
        if metrics.is_file():   # the partial result it published
            return _json.loads(metrics.read_text())
        raise


def run_batch(loader: str, specs: list[dict]) -> list[dict]:
    """A worker's task: the runs of ``specs`` (RunSpec fields) in order."""
    return [run_one(loader, RunSpec(**s)) for s in specs]


def close_sessions() -> None:
    """Close every session this process keeps (tests, the end of a serial ensemble)."""
    while _SESSIONS:
        _SESSIONS.popitem()[1].close()


# ----------------------------------------------------------------------------- the driver
class Pool:
    """Where the runs go: this process (``workers`` 1 and no scheduler), a LocalCluster of
    ``workers`` processes, or an existing Dask ``scheduler``. Open once, ``run`` as often as
    needed (a tuning study runs one batch of candidates after another on the same workers)."""

    def __init__(self, workers: int = 2, scheduler: Optional[str] = None,
                 connect_timeout: float = CONNECT_TIMEOUT):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise EnsembleError(f"workers must be a whole number >= 1, got {workers!r}")
        self.workers, self.scheduler = workers, scheduler
        self.client = self.cluster = None
        self.stopped = False
        if scheduler is not None or workers > 1:
            self.client, self.cluster = open_client(scheduler, workers, connect_timeout)
            self.workers = len(self.client.scheduler_info().get("workers", {})) or workers
        self.tasks = 0

    @property
    def local(self) -> bool:
        return self.client is None

    def describe(self) -> str:
        if self.local:
            return "this process"
        return f"Dask scheduler {self.scheduler} ({self.workers} workers)" if self.scheduler else \
            f"a local Dask cluster of {self.workers} worker processes"

    def run(self, specs: list[RunSpec], loader: str, on_result: Callable[[dict], None],
            batch_size: Optional[int] = None, should_stop: Optional[Callable[[], bool]] = None) -> bool:
        """Run ``specs``; ``on_result(result)`` for each as it finishes. Returns False when a stop
        request ended it early (what finished was reported), True otherwise."""
        should_stop = should_stop or signals.stop_requested
        for s in specs:
            s.check()
        if not specs:
            return True
        if self.local:
            for s in specs:
                if should_stop():
                    self.stopped = True
                    return False
                try:
                    res = run_one(loader, s, should_stop)
                except KeyboardInterrupt:
                    self.stopped = True
                    return False
                if should_stop():   # stopped during the run: its partial result is not reported
                    self.stopped = True
                    return False
                on_result(res)
            return True
        finished = self._run_dask(specs, loader, on_result, batch_size, should_stop)
        self.stopped = self.stopped or not finished
        return finished

    def _batches(self, specs: list[RunSpec], batch_size: Optional[int]) -> list[list[RunSpec]]:
        """Runs of one system together (one worker opens it once), about four tasks per worker."""
        if batch_size is None:
            batch_size = max(1, min(32, math.ceil(len(specs) / (4 * max(self.workers, 1)))))
        groups: dict = {}
        for s in specs:
            groups.setdefault(system_key(s), []).append(s)
        return [g[i:i + batch_size] for g in groups.values() for i in range(0, len(g), batch_size)]

    def _run_dask(self, specs, loader, on_result, batch_size, should_stop) -> bool:
        from dask.distributed import wait
        futures = {}
        for batch in self._batches(specs, batch_size):
            self.tasks += 1
            fut = self.client.submit(run_batch, loader, [asdict(s) for s in batch], pure=False, retries=0,
                                     key=f"qcosim-batch-{os.getpid()}-{self.tasks}")
            futures[fut] = batch
        pending = set(futures)
        try:
            while pending:
                if should_stop():
                    return False
                try:   # a short wait, so a stop request is seen within about a second
                    done, pending = wait(pending, timeout=0.2, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    continue
                for fut in done:
                    try:
                        results = fut.result()
                    except BaseException as e:  # noqa: BLE001 - e.g. the worker died (KilledWorker)
                        results = [{"run_id": s.run_id, "tag": s.tag, "status": "failed", "info": {},
                                    "metrics": {}, "error": _error_text(e)} for s in futures[fut]]
                    for r in results:
                        on_result(r)
            return True
        finally:
            if pending:
                try:
                    self.client.cancel(list(pending))
                except Exception:  # noqa: BLE001 - the client may already be closing
                    pass

    def close(self) -> None:
        """Close the client and the LocalCluster; after a stop request its worker processes are
        killed first (a running task cannot be interrupted), and their extraction folders removed."""
        stopped = self.stopped or signals.stop_requested()
        quiet = logging.getLogger("distributed")
        level = quiet.level
        if stopped:   # the scheduler logs the killed workers' closed channels (with a traceback): not ours
            quiet.setLevel(logging.CRITICAL + 1)
        dirs = kill_workers(self.cluster) if stopped and self.cluster is not None else []
        try:
            if self.client is not None:
                self.client.close(timeout=10 if stopped else None)
            if self.cluster is not None:
                self.cluster.close(timeout=10 if stopped else None)
        except Exception:  # noqa: BLE001 - a stopped cluster's shutdown races; nothing of ours is lost
            if not stopped:
                raise
        finally:
            self.client = self.cluster = None
            close_sessions()
            quiet.setLevel(level)
        if stopped:
            import shutil

            from .archives import remove_orphaned_roots
            remove_orphaned_roots()
            for d in dirs:   # what the killed workers could not release themselves
                shutil.rmtree(d, ignore_errors=True)
                Path(d + ".dirlock").unlink(missing_ok=True)


    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
