"""What the master is given: components, links, recorded variables, bounds (FMU names and units).

A scenario's contract names and units are resolved onto these once (``scenario.resolve``);
the master and everything below it see only FMU variables.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional


DEFAULT_TIMEOUT = 30.0    # s per FMI call of an isolated FMU (our rule: 3000x a slow 10 ms step)
MAX_TIMEOUT = 3600.0      # s: the longest one FMI call of an isolated FMU may be given (our rule)


@dataclass
class VarMap:
    """Scenario mapping of a contract variable onto an FMU variable.

    contract value = factor * FMU value + offset (both directions).
    """
    name: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class ComponentConfig:
    """One component: its FMU and parameter values by FMU variable name, in the FMU's units
    (an Enumeration takes its item name)."""
    name: str
    fmu: Path
    parameters: dict[str, Any] = field(default_factory=dict)
    origin: str = ""   # where the FMU choice came from, for messages
    isolated: bool = False   # in its own worker process (isolation.py)
    timeout: float = DEFAULT_TIMEOUT   # s per FMI call when isolated


@dataclass
class Link:
    """A connection between FMU variables: dst = factor * src + offset."""
    src: str
    src_var: str
    dst: str
    dst_var: str
    factor: float = 1.0
    offset: float = 0.0
    label: str = ""


@dataclass
class Probe:
    """A recorded variable: column value = factor * FMU value + offset."""
    component: str
    variable: str
    column: str = ""
    factor: float = 1.0
    offset: float = 0.0

    def __post_init__(self):
        if not self.column:
            self.column = f"{self.component}.{self.variable}"

    @classmethod
    def parse(cls, item: str) -> "Probe":
        from .errors import ConfigurationError
        if not isinstance(item, str) or "." not in item:
            raise ConfigurationError(f"output {item!r}: expected 'component.variable'")
        comp, var = item.split(".", 1)
        return cls(comp, var)


@dataclass
class Bound:
    """The run stops when factor * FMU value + offset leaves [low, high]."""
    label: str
    component: str
    variable: str
    low: float
    high: float
    factor: float = 1.0
    offset: float = 0.0


def var_map(m) -> VarMap:
    """A scenario's ``map`` entry (a name, or {name, factor, offset}) as a VarMap."""
    return VarMap(m) if isinstance(m, str) else \
        VarMap(m["name"], float(m.get("factor", 1.0)), float(m.get("offset", 0.0)))


def fmu_parameters(values: dict, mapping: dict[str, VarMap], desc,
                   seed: Optional[int]) -> dict[str, Any]:
    """Parameter values by contract name -> by FMU name and in the FMU's units (a mapped Real:
    (value - offset) / factor); ``seed`` sets the FMU's parameter 'seed' when it has one."""
    params: dict[str, Any] = {}
    for pname, value in values.items():
        vm = mapping.get(pname)
        if vm is None:
            params[pname] = value
            continue
        fv = desc.vars.get(vm.name)
        if fv is not None and fv.type == "Real" and isinstance(value, (int, float)) \
                and not isinstance(value, bool):
            value = (float(value) - vm.offset) / vm.factor   # contract -> FMU units
        params[vm.name] = value
    if seed is not None and "seed" in desc.vars:
        params["seed"] = int(seed)
    return params
