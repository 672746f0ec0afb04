"""Checking a system before anything runs: links, causality, types, units, parameters.

Every function raises ConfigurationError naming the connection, component or parameter and
what was expected; nothing is instantiated before they pass.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .configuration import ComponentConfig, Link
from .description import FmuDescription
from .errors import ConfigurationError
from .units import conversion_ok, needed_conversion


def _hint(name: str, candidates) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.6)
    return f"; did you mean {', '.join(repr(x) for x in close)}?" if close else ""


def variable(descs: dict[str, FmuDescription], comp: str, var: str, where: str):
    """The declared variable ``comp.var``, or an error with close matches."""
    d = descs[comp]
    if var not in d.vars:
        raise ConfigurationError(f"{where}: component {comp!r} ({Path(d.path).name}) has no variable "
                                 f"{var!r}{_hint(var, d.vars)}")
    return d.vars[var]


def _declared(desc: FmuDescription, name: str, v) -> str:
    """The type as the FMU declares it (FMI 3.0: Int32, UInt64, ...)."""
    return desc.fmi3_types.get(name, v.type)


def check_links(descs: dict[str, FmuDescription], links: list[Link]) -> list[str]:
    """Both ends exist, output -> input, Real to Real, compatible units, every input driven once.
    Returns warnings (ends that declare no unit)."""
    warnings: list[str] = []
    for ln in links:
        for comp in (ln.src, ln.dst):
            if comp not in descs:
                raise ConfigurationError(f"connection {ln.label}: no component {comp!r} "
                                         f"(components: {', '.join(descs)})")
        where = f"connection {ln.label}"
        sv = variable(descs, ln.src, ln.src_var, where)
        dv = variable(descs, ln.dst, ln.dst_var, where)
        if sv.causality != "output":
            raise ConfigurationError(f"{where}: {ln.src}.{ln.src_var} has causality {sv.causality!r}, "
                                     "expected 'output'")
        if dv.causality != "input":
            raise ConfigurationError(f"{where}: {ln.dst}.{ln.dst_var} has causality {dv.causality!r}, "
                                     "expected 'input'")
        if sv.type != dv.type:
            raise ConfigurationError(f"{where}: type mismatch, {ln.src}.{ln.src_var} is "
                                     f"{_declared(descs[ln.src], ln.src_var, sv)} and {ln.dst}.{ln.dst_var} is "
                                     f"{_declared(descs[ln.dst], ln.dst_var, dv)}")
        if sv.type != "Real":
            raise ConfigurationError(f"{where}: only Real connections are supported ({sv.type} given: "
                                     f"{ln.src}.{ln.src_var} is {_declared(descs[ln.src], ln.src_var, sv)})")
        descs[ln.src].scalar(ln.src_var, where)
        descs[ln.dst].scalar(ln.dst_var, where)
        warning = check_units(descs, ln, sv, dv)
        if warning:
            warnings.append(warning)
    targets: dict[tuple[str, str], str] = {}
    for ln in links:
        key = (ln.dst, ln.dst_var)
        if key in targets:
            raise ConfigurationError(
                f"input {ln.dst}.{ln.dst_var} is driven twice: by {targets[key]} and by {ln.label}")
        targets[key] = ln.label
    return warnings


def _toml_key(name: str) -> str:
    import re
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else '"' + name.replace('"', '\\"') + '"'


def check_units(descs: dict[str, FmuDescription], ln: Link, sv, dv) -> str | None:
    """Refuse a link whose factor/offset does not convert the source unit into the target's."""
    us, ut = descs[ln.src].unit(sv), descs[ln.dst].unit(dv)
    if not us or not ut:
        missing = f"{ln.src}.{ln.src_var}" if not us else f"{ln.dst}.{ln.dst_var}"
        return f"connection {ln.label}: {missing} declares no unit; not checked"
    a, b = descs[ln.src].unit_info(us), descs[ln.dst].unit_info(ut)
    if a is None or b is None:
        if us == ut and ln.factor == 1.0 and ln.offset == 0.0:
            return None
        unknown, comp = (us, ln.src) if a is None else (ut, ln.dst)
        raise ConfigurationError(
            f"connection {ln.label}: unit {unknown!r} is not defined by its FMU and not known to "
            f"the master; cannot check {us!r} -> {ut!r} (declare it in the scenario: "
            f"[components.{comp}] units = {{ {_toml_key(unknown)} = \"N.m\" }}, a unit the master knows, "
            f"or {{ factor = 1.0, kg = 1, m = 2, s = -2 }})")
    if a[0] != b[0]:
        raise ConfigurationError(
            f"connection {ln.label}: unit mismatch, {ln.src}.{ln.src_var} is in {us!r} and "
            f"{ln.dst}.{ln.dst_var} is in {ut!r} (different dimensions)")
    if not conversion_ok(a, b, ln.factor, ln.offset):
        need_f, need_o = needed_conversion(a, b)
        raise ConfigurationError(
            f"connection {ln.label}: unit mismatch, {ln.src}.{ln.src_var} is in {us!r} and "
            f"{ln.dst}.{ln.dst_var} is in {ut!r}; the conversion needs factor={need_f!r}, "
            f"offset={need_o!r} (map the variable with factor/offset in the scenario)")
    return None


@dataclass(frozen=True)
class ParameterSetting:
    """A checked parameter value as the FMI call takes it (kind: Real, Integer, Boolean, String)."""
    name: str
    value_reference: int
    kind: str
    value: Any


def _number_range(where: str, x, v, unit: str | None, kind=float) -> None:
    u = f" [{unit}]" if unit else ""
    lo, hi = (kind(v.min) if v.min is not None else None), (kind(v.max) if v.max is not None else None)
    if lo is not None and x < lo:
        raise ConfigurationError(f"{where} = {x!r} is below its declared minimum {lo!r}{u}")
    if hi is not None and x > hi:
        raise ConfigurationError(f"{where} = {x!r} is above its declared maximum {hi!r}{u}")


def check_parameter(desc: FmuDescription, component: str, name: str, value) -> ParameterSetting:
    """One parameter value checked against its FMU's declaration: it exists, may be set, has the
    declared type, lies in [min, max], names an item of its Enumeration."""
    if name not in desc.vars:
        settable = [n for n, v in desc.vars.items() if v.causality in ("parameter", "input")]
        raise ConfigurationError(f"component {component} ({Path(desc.path).name}): no parameter "
                                 f"{name!r}{_hint(name, settable)}")
    v = desc.vars[name]
    if v.causality not in ("parameter", "input"):
        raise ConfigurationError(f"component {component}: {name!r} has causality {v.causality!r}; "
                                 "only parameters and inputs can be set")
    if v.variability == "constant":
        raise ConfigurationError(f"component {component}: {name!r} is a constant")
    where = f"component {component}: parameter {name!r}"
    desc.scalar(name, where)
    vr = v.valueReference
    if v.type == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigurationError(f"{where} expects a number (Real), got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise ConfigurationError(f"{where} must be finite, got {value!r}")
        _number_range(where, x, v, desc.unit(v))
        return ParameterSetting(name, vr, "Real", x)
    if v.type == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigurationError(f"{where} expects an integer, got {value!r}")
        _number_range(where, value, v, None, int)
        return ParameterSetting(name, vr, "Integer", int(value))
    if v.type == "Enumeration":
        items = desc.enumeration_items(v)
        allowed = ", ".join(repr(k) for k in items) or "none declared"
        if isinstance(value, str) and value in items:
            return ParameterSetting(name, vr, "Integer", items[value])
        if not isinstance(value, bool) and isinstance(value, int) and value in items.values():
            return ParameterSetting(name, vr, "Integer", int(value))
        raise ConfigurationError(f"{where} = {value!r} is not one of its allowed values: {allowed}"
                                 f"{_hint(value, items) if isinstance(value, str) else ''}")
    if v.type == "Boolean":
        if not isinstance(value, bool):
            raise ConfigurationError(f"{where} expects true or false, got {value!r}")
        return ParameterSetting(name, vr, "Boolean", value)
    if v.type == "String":
        if not isinstance(value, str):
            raise ConfigurationError(f"{where} expects a string, got {value!r}")
        return ParameterSetting(name, vr, "String", value)
    raise ConfigurationError(f"{where}: parameters of type {v.type} are not supported")


def check_parameters(desc: FmuDescription, cfg: ComponentConfig) -> list[ParameterSetting]:
    """Every parameter of a component, checked (see check_parameter)."""
    return [check_parameter(desc, cfg.name, name, value) for name, value in cfg.parameters.items()]


def check_names(configs: list[ComponentConfig]) -> None:
    names = [c.name for c in configs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigurationError(f"component names used twice: {', '.join(dup)}")
