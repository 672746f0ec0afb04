"""Scenarios: TOML data files that configure a run, resolved once onto FMU names and units.

A scenario names an SSD, may replace any component's FMU (a model name of the FMU library, or
a path to any FMI 2.0 or 3.0 co-simulation FMU), maps a swapped FMU's variable names and units onto
the contract, sets parameters, stop time, seed, algorithm, order, recorded outputs and bounds,
and may name an application (``application = "..."``, a registered post-processing) whose
settings table ``[metrics]`` is the application's to check. ``extends`` inherits from another
scenario (tables merge key by key, the child wins). Unknown keys are errors that list the valid
ones. Every path is relative to the file that writes it.

``resolve`` applies the contract-to-FMU mapping in one place (links, parameters, recorded
outputs, bounds) and checks every parameter against its FMU's declaration (type, range,
Enumeration items) before anything is instantiated.
"""
from __future__ import annotations

import copy
import fnmatch
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Protocol

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from .checks import check_parameters
from .configuration import (DEFAULT_TIMEOUT, Bound, ComponentConfig, Link, Probe, VarMap, fmu_parameters,
                            var_map)
from .description import FmuDescription, declare_units, describe
from .errors import ConfigurationError
from .master import ALGORITHMS, Master
from .recording import default_probes, expand_outputs
from .references import SHIPPED, library_model, locate, shipped, shipped_hint  # noqa: F401
from .ssp import SSDError, read_ssd
from .validation import (COMPONENT_KEYS, MAP_KEYS, MAX_STEPS, MIN_STEP, ScenarioError, check_bounds,  # noqa: F401
                         check_times, check_component_table, check_mapping, check_paths, check_start,
                         check_timeout, unknown)

MAX_EXTENDS = 32          # depth of an 'extends' chain (our rule: deeper is a mistake, not a design)

TOP_KEYS = {
    "description": "what the scenario shows (text)",
    "extends": "path of a scenario this one inherits from",
    "ssd": "path of the SSP system structure file",
    "start_time": "simulated time the run starts at, in seconds (default 0)",
    "stop_time": "simulated time the run stops at, in seconds (a whole number of steps after the start)",
    "step": "communication step in seconds (default 0.01)",
    "algorithm": f"one of {', '.join(ALGORITHMS)}",
    "order": "Gauss-Seidel order, a list of component names",
    "seed": "integer; sets the parameter 'seed' of every component that has one",
    "outputs": "list of 'component.variable' recorded besides every connected output (wildcards over "
               "outputs allowed, e.g. 'tank.level_*')",
    "optional_outputs": "like outputs, where the components have them (a swapped-in FMU need not)",
    "bounds": "table 'component.variable' = [low, high]: the run stops if a value leaves it",
    "components": "table per component: fmu, map, drop",
    "parameters": "table per component: parameter = value",
    "application": "name of the post-processing that turns the rows into metrics (registered with postprocess.register)",
    "metrics": "table: settings of the application's metrics (checked by the application)",
    "plots": "true/false: let the application write plots (default true)",
    "figure_format": "png (300 dpi), svg or pdf: the file format of the application's figures",
}
FIGURE_FORMATS = ("png", "svg", "pdf")


class FmuLibrary(Protocol):
    """Where FMUs named by model name come from (the project's build, a folder, ...)."""

    def names(self) -> list[str]: ...

    def fmu(self, name: str) -> Path: ...


def merge(base: dict, child: dict) -> dict:
    """Tables merged key by key, the child wins."""
    out = copy.deepcopy(base)
    for k, v in child.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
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
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); TOML files are UTF-8") from None
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read: {e.strerror}") from None


def _resolve_paths(data: dict, base: Path, where: str = "") -> dict:
    """Make file paths absolute relative to the file that wrote them (``locate``)."""
    data = copy.deepcopy(data)
    if "ssd" in data and isinstance(data["ssd"], str):
        data["ssd"] = str(locate(data["ssd"], base, "system"))
    for comp in (data.get("components") or {}).values():
        if isinstance(comp, dict) and isinstance(comp.get("fmu"), str) and comp["fmu"].endswith(".fmu"):
            comp["fmu"] = str((base / comp["fmu"]).resolve())
    return data


def load_raw(path: Path, _seen: Optional[list] = None) -> dict:
    path = Path(path).resolve()
    seen = _seen or []
    if path in seen:
        raise ScenarioError(f"{path}: 'extends' forms a cycle: {' -> '.join(map(str, seen + [path]))}")
    if len(seen) >= MAX_EXTENDS:
        raise ScenarioError(f"{seen[0]}: 'extends' chain deeper than {MAX_EXTENDS} files (at {path})")
    return _raw(_load_toml(path), path.parent, str(path), seen + [path])


def _raw(data, base: Path, where: str, seen: list) -> dict:
    """A scenario's table with its paths made absolute and its 'extends' chain merged in."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a table")
    unknown(where, data, TOP_KEYS)
    data = _resolve_paths(check_paths(where, data), base, where)   # no NUL, no overlong name first
    if "extends" in data:
        ext = data.pop("extends")
        if not isinstance(ext, str) or not ext:
            raise ScenarioError(f"{where}: 'extends' must be the path of a scenario file, got {ext!r}")
        parent = locate(ext, base, "scenario")
        if not parent.is_file():
            raise ScenarioError(f"{where}: extends {ext!r}: no such file {parent} (paths are relative "
                                f"to the scenario's folder{shipped_hint('scenario')})")
        data = merge(load_raw(parent, seen), data)
    return data


DATA_LABEL = "<scenario data>"   # the ``path`` of a scenario given as a table, for messages


@dataclass
class Scenario:
    path: Optional[Path]
    data: dict
    ssd_path: Path
    stop_time: float
    step: float = 0.01
    start_time: float = 0.0
    algorithm: str = "gauss-seidel"
    order: Optional[list[str]] = None
    seed: Optional[int] = None
    outputs: Optional[list[str]] = None
    optional_outputs: list[str] = field(default_factory=list)
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    application: Optional[str] = None
    metrics: dict = field(default_factory=dict)   # the application's settings, opaque here
    plots: bool = True
    figure_format: str = "png"
    description: str = ""
    library: Optional[FmuLibrary] = None
    dropped: list = field(default_factory=list)   # connection labels removed by 'drop'
    isolate_all: bool = False   # every FMU in its own worker process (run.py --isolate)
    source: Optional[Path] = None   # the .ssp or .fmu this scenario was made for (inputs.py)

    @property
    def name(self) -> str:
        return self.path.stem if self.path else "scenario"


def load_scenario(path: str | Path | dict, overrides: Optional[dict] = None,
                  library: Optional[FmuLibrary] = None, base: Optional[Path] = None) -> Scenario:
    """Load and check a scenario: a TOML file, or a table of the same shape (``base``: the folder
    its relative paths start from, default the current one); ``overrides`` (same shape) win.
    The application's settings are checked here too (postprocess.check_settings), before anything runs."""
    from .postprocess import check_settings
    if isinstance(path, dict):
        base = Path(base if base is not None else Path.cwd()).resolve()
        data = _raw(copy.deepcopy(path), base, DATA_LABEL, [])
        path = base / DATA_LABEL
    else:
        data = load_raw(Path(path))
    if overrides:
        data = merge(data, {k: v for k, v in overrides.items() if v is not None})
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
    start = float(data["start_time"]) if "start_time" in data else 0.0
    if "start_time" in data:
        need("start_time", float)
    check_times(where, start, stop, step)
    algorithm = need("algorithm", str, "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise ScenarioError(f"{where}: algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ScenarioError(f"{where}: 'seed' must be a non-negative integer, got {seed!r}")
    order, outputs, optional = data.get("order"), data.get("outputs"), data.get("optional_outputs", [])
    for key, val, what in (("order", [] if order is None else order, "component names"),
                           ("outputs", [] if outputs is None else outputs, "'component.variable' strings"),
                           ("optional_outputs", optional, "'component.variable' strings")):
        if not (isinstance(val, list) and all(isinstance(x, str) for x in val)):
            raise ScenarioError(f"{where}: '{key}' must be a list of {what}")
    bounds = check_bounds(where, data.get("bounds"))
    for comp, cdata in (data.get("components") or {}).items():
        check_component_table(where, comp, cdata)
    for comp, pdata in (data.get("parameters") or {}).items():
        if not isinstance(pdata, dict):
            raise ScenarioError(f"{where}: parameters.{comp} must be a table of parameter = value")
    application = data.get("application")
    if application is not None and not isinstance(application, str):
        raise ScenarioError(f"{where}: 'application' must be the name of an application, got {application!r}")
    metrics = data.get("metrics")
    if metrics is not None and not isinstance(metrics, dict):
        raise ScenarioError(f"{where}: [metrics] must be a table")
    plots = data.get("plots", True)
    if not isinstance(plots, bool):
        raise ScenarioError(f"{where}: 'plots' must be true or false, got {plots!r}")
    figure_format = data.get("figure_format", "png")
    if figure_format not in FIGURE_FORMATS:
        raise ScenarioError(f"{where}: 'figure_format' must be one of {', '.join(FIGURE_FORMATS)}, "
                            f"got {figure_format!r}")
    check_settings(application, dict(metrics or {}), where)
    if not ssd.is_file():   # after the keys: a misspelt key is named first
        raise ScenarioError(f"{where}: ssd: no such file {ssd} (paths are relative to the file that "
                            f"writes them{shipped_hint('system')})")
    return Scenario(path=Path(path).resolve(), data=data, ssd_path=ssd, stop_time=stop, step=step,
                    start_time=start, algorithm=algorithm, order=order, seed=seed, outputs=outputs,
                    optional_outputs=list(optional), bounds=bounds, application=application,
                    metrics=dict(metrics or {}), plots=plots, figure_format=figure_format,
                    description=str(data.get("description", "")), library=library)


# ----------------------------------------------------------------------------- resolution
@dataclass
class ResolvedSystem:
    """A scenario on FMU names and units, every parameter checked: what the master runs."""
    scenario: Scenario
    components: list[ComponentConfig]
    links: list[Link]
    descriptions: dict[str, FmuDescription]
    probes: Optional[list[Probe]]          # None: every connected output (contract names)
    bounds: list[Bound]
    mappings: dict[str, dict[str, VarMap]]
    dropped: list[str]
    settings: dict = field(default_factory=dict)   # component -> its checked parameter settings
    ssd_parameters: dict = field(default_factory=dict)   # component -> the SSD's parameter bindings

    def master(self, algorithm: Optional[str] = None, record=None, **kw) -> Master:
        sc = self.scenario
        algorithm = algorithm or sc.algorithm
        order = kw.pop("order", sc.order if algorithm == sc.algorithm else None)
        kw.setdefault("start_time", sc.start_time)
        return Master(self.components, self.links, step=sc.step, algorithm=algorithm, order=order,
                      record=self.probes if record is None else record, bounds=self.bounds,
                      descriptions=self.descriptions, settings=self.settings or None, **kw)

    def parameters_for(self, parameters: Optional[dict] = None, seed: Optional[int] = None) -> dict:
        """Component -> every parameter value by FMU name (FMU units) of this system with
        ``parameters`` ({component: {contract name: value}}) over the scenario's and ``seed``
        (default the scenario's) set, as ``resolve`` computes them; unchecked."""
        data = self.scenario.data.get("parameters") or {}
        parameters = parameters or {}
        unknown = sorted(set(parameters) - set(self.descriptions))
        if unknown:
            raise ScenarioError(f"{self.scenario.path}: no component {', '.join(map(repr, unknown))} "
                                f"(components: {', '.join(self.descriptions)})")
        seed = self.scenario.seed if seed is None else seed
        return {c.name: fmu_parameters({**self.ssd_parameters.get(c.name, {}), **data.get(c.name, {}),
                                        **parameters.get(c.name, {})},
                                       self.mappings.get(c.name, {}), self.descriptions[c.name], seed)
                for c in self.components}


def _resolve_fmu(source: str, ssd_dir: Path, who: str, library: Optional[FmuLibrary],
                 names: list[str]) -> Path:
    """An SSD source or scenario 'fmu' value -> FMU file (library FMUs built on demand);
    ``names``: the library's models (asked once per resolve)."""
    p = Path(source)
    if p.suffix == ".fmu":
        cand = p if p.is_absolute() else ssd_dir / p
        if cand.is_file():
            return cand
        if p.stem in names:   # resources/NAME.fmu of a library FMU
            return library.fmu(p.stem)
        raise ConfigurationError(f"{who}: FMU file {cand} does not exist")
    if source in names:
        return library.fmu(source)
    raise ConfigurationError(f"{who}: {source!r} is neither an .fmu path nor a model of the FMU "
                             f"library (models: {', '.join(sorted(names)) or 'none'})")


def resolve(sc: Scenario) -> ResolvedSystem:
    """The scenario on FMU names and units: SSD + FMU swaps + mappings + parameters, checked."""
    try:
        sd = read_ssd(sc.ssd_path)
    except SSDError as e:
        raise ScenarioError(str(e)) from None
    where = check_start(sd, sc)   # str(sc.path)
    comps_data = sc.data.get("components") or {}
    params_data = sc.data.get("parameters") or {}
    for name in list(comps_data) + list(params_data):
        if name not in sd.components:
            raise ScenarioError(f"{where}: no component {name!r} in {sc.ssd_path.name} "
                                f"(components: {', '.join(sd.components)})")
    configs, descs, mappings, settings = [], {}, {}, {}
    names = list(sc.library.names()) if sc.library is not None else []
    prepare = getattr(sc.library, "prepare", None)
    if prepare is not None:   # the library's models this system uses, made at once (one line)
        prepare([m for m in (library_model(comps_data.get(n, {}).get("fmu") or c.source or "", sc.ssd_path.parent,
                                            names) for n, c in sd.components.items()) if m])
    for name, comp in sd.components.items():
        cdata = comps_data.get(name, {})
        if "fmu" in cdata:
            fmu = _resolve_fmu(cdata["fmu"], sc.ssd_path.parent, f"{where}: components.{name}.fmu", sc.library,
                               names)
            origin = f" (from {where})"
        else:
            if not comp.source:
                raise ScenarioError(f"{sc.ssd_path}:{comp.line}: component {name} has no source")
            fmu = _resolve_fmu(comp.source, sc.ssd_path.parent, f"{sc.ssd_path}:{comp.line}: {name}",
                               sc.library, names)
            origin = f" (source {comp.source} in {sc.ssd_path.name})"
        desc = describe(Path(fmu), f"component {name}{origin}")
        desc = declare_units(desc, cdata.get("units"), cdata.get("map"), f"{where}: components.{name}")
        mapping = {c: var_map(m) for c, m in (cdata.get("map") or {}).items()}
        check_mapping(where, name, comp, desc, mapping, sc.ssd_path.name)
        params = fmu_parameters({**comp.parameters, **params_data.get(name, {})}, mapping, desc, sc.seed)
        isolated = check_timeout(where, name, cdata, sc.isolate_all)
        cfg = ComponentConfig(name, Path(fmu), params, origin, isolated=isolated,
                              timeout=float(cdata.get("timeout", DEFAULT_TIMEOUT)))
        settings[name] = check_parameters(desc, cfg)   # type, range, items: before anything is instantiated
        configs.append(cfg)
        descs[name] = desc
        mappings[name] = mapping
    links, dropped = _links(sc, sd, comps_data, mappings)
    sc.dropped = dropped

    def to_fmu(item: str, what: str):
        if "." not in item:
            raise ScenarioError(f"{where}: {what} {item!r}: expected 'component.variable'")
        comp, var = item.split(".", 1)
        vm = mappings.get(comp, {}).get(var)
        return (comp, var, 1.0, 0.0) if vm is None else (comp, vm.name, vm.factor, vm.offset)

    if any(mappings.values()):
        inverse = {(c, vm.name): (contract, vm) for c, m in mappings.items() for contract, vm in m.items()}
        probes = []
        for ln in links:
            key = (ln.src, ln.src_var)
            if any(p.component == ln.src and p.variable == ln.src_var for p in probes):
                continue
            contract, vm = inverse.get(key, (ln.src_var, VarMap(ln.src_var)))
            probes.append(Probe(ln.src, ln.src_var, f"{ln.src}.{contract}", vm.factor, vm.offset))
    else:
        probes = None
    if sc.outputs is not None or sc.optional_outputs:   # added to the default set, wildcards over outputs
        probes = list(probes if probes is not None else default_probes(links))
        items = list(dict.fromkeys(expand_outputs(descs, mappings, sc.outputs or [], where) + expand_outputs(
            descs, mappings, sc.optional_outputs, where, required=False)))   # once each
        probes += [Probe(c, v, item, f, o) for item in items for c, v, f, o in [to_fmu(item, "output")]
                   if item not in {p.column for p in probes}]
    bounds = [Bound(item, c, v, lo, hi, f, o) for item, (lo, hi) in sc.bounds.items()
              for c, v, f, o in [to_fmu(item, "bound")]]
    return ResolvedSystem(sc, configs, links, descs, probes, bounds, mappings, dropped, settings,
                          {n: dict(c.parameters) for n, c in sd.components.items()})


def _links(sc: Scenario, sd, comps_data: dict, mappings: dict) -> tuple[list[Link], list[str]]:
    where = str(sc.path)
    dropped: list[str] = []
    for cn in sd.connections:
        patterns = (comps_data.get(cn.end_element) or {}).get("drop", [])
        if any(fnmatch.fnmatchcase(cn.end_connector, pat) for pat in patterns):
            dropped.append(cn.label())
    for name, cdata in comps_data.items():
        for pat in cdata.get("drop", []):
            if not any(cn.end_element == name and fnmatch.fnmatchcase(cn.end_connector, pat)
                       for cn in sd.connections):
                raise ScenarioError(f"{where}: components.{name}.drop: {pat!r} matches no connected "
                                    f"input of {name} in {sc.ssd_path.name}")
    links = []
    for cn in sd.connections:
        if cn.label() in dropped:
            continue
        s_map = mappings[cn.start_element].get(cn.start_connector)
        d_map = mappings[cn.end_element].get(cn.end_connector)
        # contract_src = fs*fmu_src + os; target_contract = f*contract_src + o; fmu_dst = (tc - od)/fd
        f, o = cn.factor, cn.offset
        if s_map is not None:
            f, o = f * s_map.factor, f * s_map.offset + o
        if d_map is not None:
            f, o = f / d_map.factor, (o - d_map.offset) / d_map.factor
        links.append(Link(cn.start_element, s_map.name if s_map else cn.start_connector,
                          cn.end_element, d_map.name if d_map else cn.end_connector, f, o,
                          label=f"{cn.label()} ({sc.ssd_path.name}:{cn.line})"))
    return links, dropped


def build_system(sc: Scenario) -> tuple[list[ComponentConfig], list[Link]]:
    """Components and links of a resolved scenario (for tools that build their own master)."""
    r = resolve(sc)
    return r.components, r.links
