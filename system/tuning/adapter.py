"""Everything the tuner needs from the rest of the project, in one place.

After a reorganisation of ``system/`` only the imports of this module change. It provides:
the scenario loading and checks (parameter names and start values read from the FMUs), the
evaluation of candidates on the ensemble driver (:func:`evaluate`: system/engine/ensemble.py,
the FMUs of a scenario instantiated once per worker and reset between runs, metrics streamed),
the metric names a run yields and the published Table 2 gains. Scenarios are loaded with the
project's FMU library (``system/project.py``).
"""
from __future__ import annotations

import copy
from pathlib import Path

from quadrotor_cosim.components.common.interface import TABLE2  # noqa: F401  (re-exported)
from quadrotor_cosim.components.controller.model import LAWS  # noqa: F401  (re-exported)
from quadrotor_cosim.system.engine import ConfigurationError  # noqa: F401  (re-exported)
from quadrotor_cosim.system.engine.ensemble import EnsembleError, Pool, RunSpec, split_overrides  # noqa: F401
from quadrotor_cosim.system.engine.sweep import RUN_COLUMNS
from quadrotor_cosim.system.project import OUT, ROOT  # noqa: F401  (re-exported)
from quadrotor_cosim.system.quadrotor.application import SWEEP_COLUMNS

# the columns a sweep tabulates for a quadrotor run: the application's metrics and the run's own
METRIC_COLUMNS = tuple(SWEEP_COLUMNS) + tuple(RUN_COLUMNS)

# Metrics computed here from a run's metrics and results (not in metrics.json; the position
# RMSE after the transient, tracking_position_rmse_after_transient_m, is: system/quadrotor/metrics.py):
DERIVED_METRICS = {
    "torque_total_variation": "sum of the total variations of tau_roll, tau_pitch, tau_yaw [N.m]",
    "peak_tilt_rad": "max(|phi|, |theta|) over the run [rad] (Remark 6: must stay below pi/2)",
    "saturated_share": "share of steps with a thrust or torque limit active (controller.saturated)",
}
# wall time and step count describe the machine, not the candidate: never an objective
UNSTABLE = {"steps", "wall_time_s", "realtime_factor", "cpu_s"}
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


_SATURATED: dict = {}   # (scenario, structure) -> whether its controller has the saturated output


def _with_saturated(scenario: str, structure: dict) -> dict:
    """The structure with controller.saturated recorded besides the default outputs (a
    scenario's ``outputs`` add to every connected output) when the controller has it: the
    metrics then give its share of steps (saturated_share). Decided once per system, here."""
    key = repr((scenario, sorted(structure.items(), key=lambda kv: kv[0])))
    if key not in _SATURATED:
        from quadrotor_cosim.system.project import load_structure, resolve
        rs = resolve(load_structure(scenario, structure))
        comp, var = SATURATED.split(".")
        desc = rs.descriptions.get(comp)
        v = desc.vars.get(var) if desc is not None else None
        _SATURATED[key] = (v is not None and v.causality == "output" and var not in rs.mappings.get(comp, {})
                           and SATURATED not in (rs.scenario.outputs or []))
    if not _SATURATED[key]:
        return structure
    return {**structure, "outputs": list(structure.get("outputs") or []) + [SATURATED]}


def derived(metrics: dict) -> dict:
    """The DERIVED_METRICS that follow from the flattened metrics of a run."""
    out = {}
    tv = [metrics.get(f"control_total_variation.{u}") for u in ("tau_roll", "tau_pitch", "tau_yaw")]
    if all(isinstance(x, float) for x in tv):
        out["torque_total_variation"] = sum(tv)
    tilt = [metrics.get(f"peaks.{a}") for a in ("phi", "theta")]
    if all(isinstance(x, float) for x in tilt):
        out["peak_tilt_rad"] = max(tilt)
    return out


LOADER = "quadrotor_cosim.system.project:load_structure"


def evaluate(pool, tasks: list[dict], tag: str) -> list[dict]:
    """Every task run once on ``pool`` (ensemble.Pool); results in the order of tasks, each
    {"status": "ok"/"failed", "error", "metrics" (flat, derived ones added, machine figures
    left out), "wall_s", "worker"}. task: {"scenario": path, "overrides": nested overrides,
    "native": 0, 2 or 3}. Raises KeyboardInterrupt when a stop request ended the runs."""
    specs = []
    for i, task in enumerate(tasks):
        structure, params, seed, stop = split_overrides(copy.deepcopy(task["overrides"]))
        structure["native"] = task.get("native", 0) or False
        structure = _with_saturated(str(task["scenario"]), structure)
        specs.append(RunSpec(f"{tag}-{i}", str(task["scenario"]), structure, params, seed, stop, tag=i))
    results: list = [None] * len(tasks)

    def finish(res: dict) -> None:
        m = dict(res.get("metrics") or {})
        ok = res["status"] == "ok"
        if ok:
            m.update(derived(m))
        results[res["tag"]] = {"status": res["status"], "error": res.get("error", "")[:500],
                               "metrics": {k: v for k, v in m.items() if k not in UNSTABLE} if ok else {},
                               "wall_s": (res.get("info") or {}).get("wall_time_s"), "worker": res.get("worker", "")}

    if not pool.run(specs, LOADER, finish):
        raise KeyboardInterrupt("the candidates' runs were stopped")
    return results
