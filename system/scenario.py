"""Scenarios: TOML data files that configure a system run.

A scenario names an SSD, may replace any component's FMU (a project FMU by
model name, or a path to any FMI 2.0 co-simulation FMU), maps a swapped FMU's
variable names and units onto the contract, sets parameters, stop time, seed,
algorithm, order and recorded outputs. ``extends`` inherits from another
scenario (tables merge key by key, the child wins). Unknown keys are errors
that list the valid ones. Every path is relative to the file that writes it.
See README "Writing a scenario".
"""
from __future__ import annotations

import copy
import fnmatch
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from .master import ALGORITHMS, ComponentConfig, ConfigurationError, Link, VarMap
from .ssp import SSDError, read_ssd

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
DEFAULT_SCENARIO = SCENARIOS / "default.toml"

TOP_KEYS = {
    "description": "what the scenario shows (text)",
    "extends": "path of a scenario this one inherits from",
    "ssd": "path of the SSP system structure file",
    "stop_time": "simulated seconds (a whole number of steps)",
    "step": "communication step in seconds (default 0.01)",
    "algorithm": f"one of {', '.join(ALGORITHMS)}",
    "order": "Gauss-Seidel order, a list of component names",
    "seed": "integer; sets the parameter 'seed' of every component that has one",
    "outputs": "list of 'component.variable' to record (default: every connected output)",
    "bounds": "table 'component.variable' = [low, high]: the run stops if a value leaves it",
    "components": "table per component: fmu, map",
    "parameters": "table per component: parameter = value",
    "metrics": "table: settings of the metrics (see system/metrics.py)",
    "plots": "true/false: write PNG plots (default true)",
}
COMPONENT_KEYS = {
    "fmu": "project model name (e.g. 'KalmanFilter') or path to an .fmu file",
    "map": "table contract_name = 'fmu_name' or {name, factor, offset}",
    "drop": "list of contract inputs this FMU does not have (wildcards allowed, e.g. 'w_*'); "
            "connections to them are removed and a warning is recorded",
}
MAP_KEYS = {"name": "FMU variable name", "factor": "contract = factor * fmu + offset",
            "offset": "contract = factor * fmu + offset"}


class ScenarioError(ConfigurationError):
    pass


def _unknown(where: str, got: dict, valid: dict) -> None:
    bad = [k for k in got if k not in valid]
    if bad:
        lines = "\n".join(f"    {k}: {v}" for k, v in valid.items())
        raise ScenarioError(f"{where}: unknown key{'s' if len(bad) > 1 else ''} "
                            f"{', '.join(repr(b) for b in bad)}; valid keys are:\n{lines}")


def _merge(base: dict, child: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in child.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _load_toml(path: Path) -> dict:
    if not path.is_file():
        raise ScenarioError(f"{path}: scenario file not found")
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: malformed TOML: {e}") from None


def _resolve_paths(data: dict, base: Path) -> dict:
    """Make file paths absolute relative to the file that wrote them."""
    data = copy.deepcopy(data)
    if "ssd" in data and isinstance(data["ssd"], str):
        data["ssd"] = str((base / data["ssd"]).resolve())
    for comp in (data.get("components") or {}).values():
        if isinstance(comp, dict) and isinstance(comp.get("fmu"), str) and comp["fmu"].endswith(".fmu"):
            comp["fmu"] = str((base / comp["fmu"]).resolve())
    return data


def load_raw(path: Path, _seen: Optional[list] = None) -> dict:
    path = Path(path).resolve()
    seen = _seen or []
    if path in seen:
        raise ScenarioError(f"{path}: 'extends' forms a cycle: {' -> '.join(map(str, seen + [path]))}")
    data = _resolve_paths(_load_toml(path), path.parent)
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a table")
    _unknown(str(path), data, TOP_KEYS)
    if "extends" in data:
        parent = (path.parent / data.pop("extends")).resolve()
        data = _merge(load_raw(parent, seen + [path]), data)
    return data


@dataclass
class Scenario:
    path: Optional[Path]
    data: dict
    ssd_path: Path
    stop_time: float
    step: float = 0.01
    algorithm: str = "gauss-seidel"
    order: Optional[list[str]] = None
    seed: Optional[int] = None
    outputs: Optional[list[str]] = None
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    plots: bool = True
    description: str = ""
    dropped: list = field(default_factory=list)  # connection labels removed by 'drop'

    @property
    def name(self) -> str:
        return self.path.stem if self.path else "scenario"


def load_scenario(path: str | Path | None = None, overrides: Optional[dict] = None) -> Scenario:
    """Load and check a scenario; ``overrides`` (same shape as the TOML) win."""
    path = Path(path) if path is not None else DEFAULT_SCENARIO
    data = load_raw(path)
    if overrides:
        data = _merge(data, {k: v for k, v in overrides.items() if v is not None})
    where = str(path)

    def need(key, kind, default=None):
        if key not in data:
            if default is None:
                raise ScenarioError(f"{where}: missing key {key!r} ({TOP_KEYS[key]})")
            return default
        v = data[key]
        if kind is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"{where}: {key!r} must be a finite number, got {v!r}")
            return float(v)
        if not isinstance(v, kind):
            raise ScenarioError(f"{where}: {key!r} must be {kind.__name__}, got {v!r}")
        return v

    ssd = Path(need("ssd", str))
    stop = need("stop_time", float)
    step = need("step", float, 0.01)
    if stop <= 0 or step <= 0:
        raise ScenarioError(f"{where}: stop_time and step must be positive")
    algorithm = need("algorithm", str, "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise ScenarioError(f"{where}: algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    order = data.get("order")
    if order is not None and not (isinstance(order, list) and all(isinstance(x, str) for x in order)):
        raise ScenarioError(f"{where}: 'order' must be a list of component names")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ScenarioError(f"{where}: 'seed' must be a non-negative integer, got {seed!r}")
    outputs = data.get("outputs")
    if outputs is not None and not (isinstance(outputs, list) and all(isinstance(x, str) for x in outputs)):
        raise ScenarioError(f"{where}: 'outputs' must be a list of 'component.variable' strings")
    bounds = {}
    for k, v in (data.get("bounds") or {}).items():
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)):
            raise ScenarioError(f"{where}: bounds[{k!r}] must be [low, high]")
        bounds[k] = (float(v[0]), float(v[1]))
    for comp, cdata in (data.get("components") or {}).items():
        if not isinstance(cdata, dict):
            raise ScenarioError(f"{where}: components.{comp} must be a table")
        _unknown(f"{where}: components.{comp}", cdata, COMPONENT_KEYS)
        for cname, m in (cdata.get("map") or {}).items():
            if isinstance(m, dict):
                _unknown(f"{where}: components.{comp}.map.{cname}", m, MAP_KEYS)
                if "name" not in m:
                    raise ScenarioError(f"{where}: components.{comp}.map.{cname} needs 'name'")
                for key in ("factor", "offset"):
                    if key in m and (isinstance(m[key], bool) or not isinstance(m[key], (int, float))):
                        raise ScenarioError(f"{where}: components.{comp}.map.{cname}.{key} must be a number")
                if m.get("factor", 1.0) == 0:
                    raise ScenarioError(f"{where}: components.{comp}.map.{cname}.factor must not be 0")
            elif not isinstance(m, str):
                raise ScenarioError(f"{where}: components.{comp}.map.{cname} must be a name or a table")
        drop = cdata.get("drop", [])
        if not (isinstance(drop, list) and all(isinstance(x, str) for x in drop)):
            raise ScenarioError(f"{where}: components.{comp}.drop must be a list of input names")
    for comp, pdata in (data.get("parameters") or {}).items():
        if not isinstance(pdata, dict):
            raise ScenarioError(f"{where}: parameters.{comp} must be a table of parameter = value")
    return Scenario(path=Path(path).resolve(), data=data, ssd_path=ssd, stop_time=stop, step=step,
                    algorithm=algorithm, order=order, seed=seed, outputs=outputs, bounds=bounds,
                    metrics=dict(data.get("metrics") or {}), plots=bool(data.get("plots", True)),
                    description=str(data.get("description", "")))


def _resolve_fmu(source: str, ssd_dir: Path, who: str) -> Path:
    """An SSD source or scenario 'fmu' value -> FMU file (project FMUs built on demand)."""
    from .build import discover, ensure_built
    p = Path(source)
    if p.suffix == ".fmu":
        cand = p if p.is_absolute() else ssd_dir / p
        if cand.is_file():
            return cand
        model = p.stem
        if model in discover():   # resources/NAME.fmu of a project FMU
            return ensure_built([model])[model]
        raise ConfigurationError(f"{who}: FMU file {cand} does not exist")
    projects = discover()
    if source in projects:
        return ensure_built([source])[source]
    raise ConfigurationError(f"{who}: {source!r} is neither an .fmu path nor a project FMU "
                             f"(project FMUs: {', '.join(sorted(projects))})")


def build_system(sc: Scenario) -> tuple[list[ComponentConfig], list[Link]]:
    """Components and links of a scenario: SSD + FMU swaps + mappings + parameters."""
    try:
        sd = read_ssd(sc.ssd_path)
    except SSDError as e:
        raise ScenarioError(str(e)) from None
    where = str(sc.path)
    comps_data = sc.data.get("components") or {}
    params_data = sc.data.get("parameters") or {}
    for name in list(comps_data) + list(params_data):
        if name not in sd.components:
            raise ScenarioError(f"{where}: no component {name!r} in {sc.ssd_path.name} "
                                f"(components: {', '.join(sd.components)})")
    configs = []
    for name, comp in sd.components.items():
        cdata = comps_data.get(name, {})
        if "fmu" in cdata:
            fmu = _resolve_fmu(cdata["fmu"], sc.ssd_path.parent, f"{where}: components.{name}.fmu")
            origin = f" (from {where})"
        else:
            if not comp.source:
                raise ScenarioError(f"{sc.ssd_path}:{comp.line}: component {name} has no source")
            fmu = _resolve_fmu(comp.source, sc.ssd_path.parent, f"{sc.ssd_path}:{comp.line}: {name}")
            origin = f" (source {comp.source} in {sc.ssd_path.name})"
        mapping = {}
        for cname, m in (cdata.get("map") or {}).items():
            mapping[cname] = VarMap(m) if isinstance(m, str) else \
                VarMap(m["name"], float(m.get("factor", 1.0)), float(m.get("offset", 0.0)))
        params = dict(comp.parameters)
        params.update(params_data.get(name, {}))
        configs.append(ComponentConfig(name, fmu, params, mapping, origin))
    if sc.seed is not None:
        from .master import load_description
        for cfg in configs:
            md = load_description(Path(cfg.fmu), f"component {cfg.name}{cfg.origin}")
            if "seed" in {v.name for v in md.modelVariables}:
                cfg.parameters["seed"] = int(sc.seed)
    by_name = {c.name: c for c in configs}
    links = []
    dropped: list[str] = []
    for cn in list(sd.connections):
        patterns = (comps_data.get(cn.end_element) or {}).get("drop", [])
        if any(fnmatch.fnmatchcase(cn.end_connector, pat) for pat in patterns):
            dropped.append(cn.label())
    for name, cdata in comps_data.items():
        for pat in cdata.get("drop", []):
            if not any(cn.end_element == name and fnmatch.fnmatchcase(cn.end_connector, pat)
                       for cn in sd.connections):
                raise ScenarioError(f"{where}: components.{name}.drop: {pat!r} matches no connected "
                                    f"input of {name} in {sc.ssd_path.name}")
    sc.dropped = dropped
    for cn in sd.connections:
        if cn.label() in dropped:
            continue
        src, dst = by_name[cn.start_element], by_name[cn.end_element]
        s_map = src.mapping.get(cn.start_connector)
        d_map = dst.mapping.get(cn.end_connector)
        # contract_src = fs*fmu_src + os; target_contract = f*contract_src + o; fmu_dst = (tc - od)/fd
        f, o = cn.factor, cn.offset
        if s_map is not None:
            f, o = f * s_map.factor, f * s_map.offset + o
        if d_map is not None:
            f, o = f / d_map.factor, (o - d_map.offset) / d_map.factor
        links.append(Link(src.name, s_map.name if s_map else cn.start_connector,
                          dst.name, d_map.name if d_map else cn.end_connector, f, o,
                          label=f"{cn.label()} ({sc.ssd_path.name}:{cn.line})"))
    return configs, links
