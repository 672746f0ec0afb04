"""Checks of a scenario's tables that need no FMU (bounds, a component's table) or one FMU's
description (a mapping); every message names the file and the key. Split from scenario.py."""
from __future__ import annotations

import math
from difflib import get_close_matches

from .configuration import DEFAULT_TIMEOUT, MAX_TIMEOUT
from .description import FmuDescription
from .errors import ConfigurationError
from .paths import check_path_text


class ScenarioError(ConfigurationError):
    pass


ISOLATION_MODES = ("none", "process")
COMPONENT_KEYS = {
    "fmu": "model name of the FMU library (e.g. 'KalmanFilter') or path to an .fmu file",
    "map": "table contract_name = 'fmu_name' or {name, factor, offset}",
    "drop": "list of contract inputs this FMU does not have (wildcards allowed, e.g. 'w_*'); "
            "connections to them are removed and a warning is recorded",
    "isolation": '"process": run this FMU in its own worker process (a crash or hang of it fails '
                 'the run instead of ending it); "none" (default): in this process',
    "timeout": "seconds one FMI call of an isolated FMU may take before it is killed (default "
               f"{DEFAULT_TIMEOUT:g}, at most {MAX_TIMEOUT:g}); only with isolation = \"process\"",
    "units": "table: a unit name the FMU writes = a unit the master knows (e.g. Nm = \"N.m\") or "
             "{factor, offset, kg, m, s, A, K, mol, cd, rad}",
}
MAP_KEYS = {"name": "FMU variable name", "factor": "contract = factor * fmu + offset",
            "offset": "contract = factor * fmu + offset",
            "unit": "the FMU variable's unit, where it declares none or one the master does not know"}


def path_text(value: str, what: str) -> None:
    """A path a scenario names that no file system can hold (NUL, an overlong name): ScenarioError."""
    try:
        check_path_text(value, what)
    except ConfigurationError as e:
        raise ScenarioError(str(e)) from None


def check_timeout(where: str, name: str, cdata: dict, isolate_all: bool) -> bool:
    """Whether the component runs isolated; its ``timeout`` bounds an isolated FMU's calls only
    and is refused on an FMU in this process."""
    isolated = isolate_all or cdata.get("isolation", "none") == "process"
    if "timeout" in cdata and not isolated:
        raise ScenarioError(f"{where}: components.{name}.timeout applies to an isolated FMU only "
                            f"(isolation = \"process\"): in this process nothing can bound an FMU's "
                            f"calls; add isolation = \"process\" (or run with --isolate), or remove it")
    return isolated


def check_start(sd, sc) -> str:
    """The scenario's label for messages; an SSD whose DefaultExperiment starts elsewhere than
    0 s with a scenario that says no start_time is refused (it was ignored: the run started at 0 s)."""
    where = str(sc.path)
    if sd.start_time and "start_time" not in sc.data:
        raise ScenarioError(f"{sc.ssd_path}: its DefaultExperiment starts at startTime = {sd.start_time!r} s, and "
                            f"{where} says no start_time (it would start at 0 s): set start_time in the scenario "
                            f"(or --start-time)")
    return where


def check_paths(where: str, data: dict) -> dict:
    """``data`` once the paths a scenario's table names (ssd, extends, components.*.fmu) can be
    file names: no NUL character, no name over NAME_MAX bytes."""
    if isinstance(data.get("ssd"), str):
        path_text(data["ssd"], f"{where}: 'ssd'")
    if isinstance(data.get("extends"), str):
        path_text(data["extends"], f"{where}: 'extends'")
    for name, comp in (data.get("components") or {}).items() if isinstance(data.get("components"), dict) else ():
        if isinstance(comp, dict) and isinstance(comp.get("fmu"), str):
            path_text(comp["fmu"], f"{where}: components.{name}.fmu")
    return data


def unknown(where: str, got: dict, valid: dict) -> None:
    bad = [k for k in got if k not in valid]
    if bad:
        lines = "\n".join(f"    {k}: {v}" for k, v in valid.items())
        raise ScenarioError(f"{where}: unknown key{'s' if len(bad) > 1 else ''} "
                            f"{', '.join(repr(b) for b in bad)}; valid keys are:\n{lines}")


def check_bounds(where: str, raw_bounds) -> dict:
    """'component.variable' = [low, high]: finite or infinite numbers, low <= high, no NaN."""
    bounds = {}
    raw_bounds = raw_bounds or {}
    if not isinstance(raw_bounds, dict):
        raise ScenarioError(f"{where}: 'bounds' must be a table 'component.variable' = [low, high]")
    for k, v in raw_bounds.items():
        if "." not in k or k.startswith(".") or k.endswith("."):
            raise ScenarioError(f"{where}: bounds key {k!r}: expected 'component.variable' (quote it: "
                                f"\"component.variable\" = [low, high])")
        if not (isinstance(v, list) and len(v) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise ScenarioError(f"{where}: bounds[{k!r}] must be [low, high], got {v!r}")
        lo, hi = float(v[0]), float(v[1])
        if math.isnan(lo) or math.isnan(hi) or not lo <= hi:
            raise ScenarioError(f"{where}: bounds[{k!r}] = [{lo!r}, {hi!r}]: low must be <= high, neither NaN")
        bounds[k] = (lo, hi)
    return bounds


def check_component_table(where: str, comp: str, cdata) -> None:
    """[components.NAME]: its keys and their values."""
    if not isinstance(cdata, dict):
        raise ScenarioError(f"{where}: components.{comp} must be a table")
    unknown(f"{where}: components.{comp}", cdata, COMPONENT_KEYS)
    for cname, m in (cdata.get("map") or {}).items():
        if isinstance(m, dict):
            unknown(f"{where}: components.{comp}.map.{cname}", m, MAP_KEYS)
            if "name" not in m:
                raise ScenarioError(f"{where}: components.{comp}.map.{cname} needs 'name'")
            for key in ("factor", "offset"):
                if key in m and (isinstance(m[key], bool) or not isinstance(m[key], (int, float))):
                    raise ScenarioError(f"{where}: components.{comp}.map.{cname}.{key} must be a number")
            if "unit" in m and not isinstance(m["unit"], str):
                raise ScenarioError(f"{where}: components.{comp}.map.{cname}.unit must be a unit name")
            if m.get("factor", 1.0) == 0:
                raise ScenarioError(f"{where}: components.{comp}.map.{cname}.factor must not be 0")
        elif not isinstance(m, str):
            raise ScenarioError(f"{where}: components.{comp}.map.{cname} must be a name or a table")
    if not isinstance(cdata.get("units", {}), dict):
        raise ScenarioError(f"{where}: components.{comp}.units must be a table unit = unit or {{factor, ...}}")
    drop = cdata.get("drop", [])
    if not (isinstance(drop, list) and all(isinstance(x, str) for x in drop)):
        raise ScenarioError(f"{where}: components.{comp}.drop must be a list of input names")
    if cdata.get("isolation", "none") not in ISOLATION_MODES:
        raise ScenarioError(f"{where}: components.{comp}.isolation must be one of "
                            f"{', '.join(map(repr, ISOLATION_MODES))}, got {cdata['isolation']!r}")
    tmo = cdata.get("timeout", DEFAULT_TIMEOUT)
    if isinstance(tmo, bool) or not isinstance(tmo, (int, float)) or not (0 < tmo <= MAX_TIMEOUT):
        raise ScenarioError(f"{where}: components.{comp}.timeout must be a number of seconds above 0 and at "
                            f"most {MAX_TIMEOUT:g} (our rule), got {tmo!r}")


def check_mapping(where: str, name: str, comp, desc: FmuDescription, mapping: dict, ssd: str) -> None:
    """A map key must be a contract name of the component (a connector or a parameter of it in
    the SSD), each value an FMU variable, and no two contract names onto one FMU variable."""
    contract = set(comp.connectors) | set(comp.parameters)
    onto: dict[str, str] = {}
    for cname, vm in mapping.items():
        if cname not in contract:
            close = get_close_matches(cname, sorted(contract), n=3)
            raise ScenarioError(f"{where}: components.{name}.map: {cname!r} is not a connector or parameter "
                                f"of {name} in {ssd}" + (f"; did you mean {', '.join(map(repr, close))}?"
                                                         if close else ""))
        if vm.name not in desc.vars:
            continue   # reported with close matches by the link and parameter checks
        if vm.name in onto:
            raise ScenarioError(f"{where}: components.{name}.map: {onto[vm.name]!r} and {cname!r} are both "
                                f"mapped onto the FMU variable {vm.name!r}")
        onto[vm.name] = cname




MIN_STEP = 1e-6           # s (our rule: the time base counts steps in fractions down to 1e-9 s)
MAX_STEPS = 10**9         # communication points of one run (our rule)


def check_times(where: str, start: float, stop: float, step: float) -> None:
    """Start, stop and step of a run: positive, in order, a whole number of steps."""
    from .errors import ConfigurationError
    if stop <= 0 or step <= 0:
        raise ScenarioError(f"{where}: stop_time and step must be positive")
    if stop <= start:
        raise ScenarioError(f"{where}: stop_time {stop!r} s must be after start_time {start!r} s")
    if step < MIN_STEP:
        raise ScenarioError(f"{where}: step {step!r} s is below the smallest step {MIN_STEP:g} s")
    if (stop - start) / step > MAX_STEPS:
        raise ScenarioError(f"{where}: (stop_time - start_time) / step = {(stop - start) / step:.3g} "
                            f"communication points; at most {MAX_STEPS:.0e} per run")
    from .timebase import TimeBase
    try:   # a whole number of steps: said here, naming the file, before anything is resolved
        TimeBase(step, start).steps_for(stop)
    except ConfigurationError as e:
        raise ScenarioError(f"{where}: step {step!r} s: {e}") from None
