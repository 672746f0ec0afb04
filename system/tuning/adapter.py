"""Everything the tuner needs from the rest of the project, in one place.

After a reorganisation of ``system/`` only the imports of this module change. It provides:
the scenario loading and checks (parameter names and start values read from the FMUs), one
run of a scenario in a worker process (:func:`evaluate_run`), the Dask client of the sweep
engine (``system/engine/sweep.py``), the metric names a run yields and the published Table 2
gains. Scenarios are loaded with the project's FMU library (``system/project.py``).
"""
from __future__ import annotations

import copy
import math
import os
import shutil
import socket
import time
from pathlib import Path

from quadrotor_cosim.components.common.interface import TABLE2  # noqa: F401  (re-exported)
from quadrotor_cosim.components.controller.model import LAWS  # noqa: F401  (re-exported)
from quadrotor_cosim.system.engine import ConfigurationError  # noqa: F401  (re-exported)
from quadrotor_cosim.system.engine.sweep import RUN_COLUMNS, SweepError, flatten_metrics, open_client  # noqa: F401
from quadrotor_cosim.system.project import OUT, ROOT  # noqa: F401  (re-exported)
from quadrotor_cosim.system.quadrotor.application import SWEEP_COLUMNS

# the columns a sweep tabulates for a quadrotor run: the application's metrics and the run's own
METRIC_COLUMNS = tuple(SWEEP_COLUMNS) + tuple(RUN_COLUMNS)

# Metrics computed here from a run's metrics and results (not in metrics.json):
DERIVED_METRICS = {
    # sqrt(rx^2 + ry^2 + rz^2) of the per-axis RMSEs after the transient: the RMSE of the
    # position error norm over the same samples (the per-axis means share one denominator)
    "tracking_position_rmse_after_transient_m": "position tracking RMSE after the transient [m]",
    "torque_total_variation": "sum of the total variations of tau_roll, tau_pitch, tau_yaw [N.m]",
    "peak_tilt_rad": "max(|phi|, |theta|) over the run [rad] (Remark 6: must stay below pi/2)",
    "saturated_share": "share of steps with a thrust or torque limit active (controller.saturated)",
}
# wall time and step count describe the machine, not the candidate: never an objective
UNSTABLE = {"steps", "wall_time_s", "realtime_factor"}
METRICS = tuple(c for c in METRIC_COLUMNS if c not in UNSTABLE) + tuple(DERIVED_METRICS)
LAW_KEY = "parameters.controller.law"
SATURATED = "controller.saturated"


def nest(dotted: dict) -> dict:
    """{"parameters.controller.K1_x": 1} -> {"parameters": {"controller": {"K1_x": 1}}}."""
    out: dict = {}
    for key, value in dotted.items():
        parts = key.split(".")
        d = out
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = value
    return out


NATIVE_CHOICES = (0, 2, 3)   # 0: the Python FMUs; 2, 3: the native FMI 2.0 / 3.0 builds


def blocks_label(native: int) -> str:
    """What ran the blocks, for the written tables."""
    return f"native C FMUs (FMI {native}.0)" if native else "Python FMUs"


def load(scenario, overrides: dict, native: int = 0):
    """A scenario with overrides; with ``native`` 2 or 3 every block that has a native build
    runs it (system.project.select_native, what ``run.py --native`` uses)."""
    from quadrotor_cosim.system.project import load_scenario
    return load_scenario(scenario, copy.deepcopy(overrides), native=native or False)


def ensure_fmus(scenario: Path, overrides: dict, native: int = 0) -> None:
    """Build the scenario's missing or stale FMUs (native ones with ``native``) here, before
    the cluster starts, so that workers never build the same FMU at once. Raises
    ConfigurationError on a bad scenario."""
    from quadrotor_cosim.system.project import resolve
    resolve(load(scenario, overrides, native))


def scenario_parameters(scenario: Path, overrides: dict, native: int = 0) -> dict:
    """{component: {parameter: start value}} of a scenario's FMUs, the scenario's own values
    applied (an Enumeration by its item name). Raises ConfigurationError on a bad scenario
    (builds stale project FMUs; native ones with ``native``)."""
    from quadrotor_cosim.system.project import resolve
    rs = resolve(load(scenario, overrides, native))
    out = {}
    for cfg in rs.components:
        desc = rs.descriptions[cfg.name]
        params = {}
        for v in desc.md.modelVariables:
            if v.causality == "parameter":
                params[v.name] = _start(v, desc)
        for k, val in cfg.parameters.items():
            if k in params:
                params[k] = val
        out[cfg.name] = params
    return out


def _start(v, desc=None):
    s = v.start
    if s is None:
        return None
    if v.type == "Enumeration":   # the item's name, as a scenario gives it
        items = {val: name for name, val in (desc.enumeration_items(v) if desc else {}).items()}
        try:
            return items.get(int(s), s)
        except (TypeError, ValueError):
            return s
    if v.type == "Real":
        return float(s)
    if v.type == "Integer":
        return int(s)
    if v.type == "Boolean":
        return s in (True, "true", "1", 1)
    return s


def stop_time_of(scenario: Path, overrides: dict) -> float:
    from quadrotor_cosim.system.project import load_scenario
    return load_scenario(scenario, copy.deepcopy(overrides)).stop_time


# per worker process: (scenario, native, component swaps) -> ({component: FMU file}, record
# controller.saturated?). The driver built every FMU before the cluster started; resolving a
# library FMU by name re-hashes its sources on every run (for the native FMUs about 40 % of a
# profiled 63 s run, docs/tuning.md 6.1), so each worker resolves a scenario once and then
# names the FMU files.
_PINNED: dict = {}


def _pin(sc, key) -> None:
    """Name the FMU files of the scenario's components (resolved once per worker and key) and
    record controller.saturated besides the default outputs (a scenario's ``outputs`` are added
    to every connected output) when the controller has it: the saturation share is computed
    from it."""
    if key not in _PINNED:
        from quadrotor_cosim.system.project import resolve
        rs = resolve(sc)
        files = {cfg.name: str(rs.descriptions[cfg.name].path) for cfg in rs.components}
        comp, var = SATURATED.split(".")
        desc = rs.descriptions.get(comp)
        v = desc.vars.get(var) if desc is not None else None
        saturated = (v is not None and v.causality == "output" and var not in rs.mappings.get(comp, {}))
        _PINNED[key] = (files, saturated)
    files, saturated = _PINNED[key]
    comps = sc.data.setdefault("components", {})
    for name, path in files.items():
        comps.setdefault(name, {})["fmu"] = path
    if saturated and not (sc.outputs is not None and SATURATED in sc.outputs):
        sc.outputs = list(sc.outputs or []) + [SATURATED]


def _saturated_share(results: Path):
    import numpy as np
    with open(results) as fh:
        header = fh.readline().strip().split(",")
    if SATURATED not in header:
        return None
    col = np.loadtxt(results, delimiter=",", skiprows=1, usecols=[header.index(SATURATED)], ndmin=1)
    return float(np.mean(col > 0.5)) if col.size else None


def derived(metrics: dict) -> dict:
    """The DERIVED_METRICS that follow from the flattened metrics of a run."""
    out = {}
    r = [metrics.get(f"tracking_rmse_after_transient.{a}") for a in ("x", "y", "z")]
    if all(isinstance(x, float) for x in r):
        out["tracking_position_rmse_after_transient_m"] = math.sqrt(sum(x * x for x in r))
    tv = [metrics.get(f"control_total_variation.{u}") for u in ("tau_roll", "tau_pitch", "tau_yaw")]
    if all(isinstance(x, float) for x in tv):
        out["torque_total_variation"] = sum(tv)
    tilt = [metrics.get(f"peaks.{a}") for a in ("phi", "theta")]
    if all(isinstance(x, float) for x in tilt):
        out["peak_tilt_rad"] = max(tilt)
    return out


def evaluate_run(task: dict) -> dict:
    """One run (in a worker process or here); never raises (a failed run is a result).

    task: {"scenario": path, "overrides": nested overrides, "out_dir": folder (removed after
    the run unless task["keep"]), "native": 0, 2 or 3 (optional, see :func:`load`)}.
    Returns {"status": "ok"/"failed", "error", "metrics", "wall_s", "worker"}.
    """
    t0 = time.perf_counter()
    res = {"status": "failed", "error": "", "metrics": {},
           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    out = Path(task["out_dir"])
    try:
        from quadrotor_cosim.system.run import run_scenario
        native = task.get("native", 0)
        sc = load(task["scenario"], task["overrides"], native)
        _pin(sc, (str(task["scenario"]), native, repr(task["overrides"].get("components"))))
        info = run_scenario(sc, out, plots=False)
        m = flatten_metrics(info)
        m.update(derived(m))
        share = _saturated_share(out / info["results"])
        if share is not None:
            m["saturated_share"] = share
        res["metrics"] = {k: v for k, v in m.items() if k not in UNSTABLE}
        res["status"] = "ok"
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - divergence, FMU error: a result of the candidate
        res["error"] = f"{type(e).__name__}: {e}".replace("\n", " | ")[:500]
    finally:
        if not task.get("keep"):
            shutil.rmtree(out, ignore_errors=True)
    res["wall_s"] = time.perf_counter() - t0
    return res
