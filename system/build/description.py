"""The one modelDescription writer: every FMU's modelDescription.xml from its class's ``VARIABLES``.

Python FMUs (FMI 2.0, our FMI layer components/pyfmu over pythonfmu's runtime) and native FMUs
(FMI 2.0 and 3.0, the C glue of components/native) get their modelDescription here, from the
``Var`` tuple in ``components/<area>/shell.py``: names, units (UnitDefinitions from
components/common/units.py), causality, variability, start, min/max, descriptions and direct
dependencies. Value references are the declaration index (ProjectSlave registers its variables
in that order). The two kinds differ only in what their FMI layer does (``LAYERS``: the
CoSimulation capabilities and the log categories it knows).

Choice parameters (``Var.kind == "String"`` with ``choices``) become FMI Enumerations: values
1..n in declared order; FMI 2.0: a ``SimpleType <Class>.<param>`` with Items, read and written with
fmi2Get/SetInteger; FMI 3.0: an ``EnumerationType`` read and written with fmi3Get/SetInt64.

Configured builds: ``configure(fmu_class, Configuration(...))`` is the same declaration with some
start values replaced (a scenario's parameter values); every generator takes it in place of
the class, so the modelDescription starts and the C ``native_set_starts`` stay one source, and
the GUID, which hashes the declaration and the configuration, differs from the unconfigured one.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import uuid
from dataclasses import dataclass
from typing import Any, Optional, Sequence
from xml.dom import minidom
from xml.etree.ElementTree import Element, SubElement, tostring

from quadrotor_cosim.components.common.fmi import Var
from quadrotor_cosim.system.engine.packing import generation_time, source_date_epoch
from quadrotor_cosim.components.common.units import BASE_UNITS, DISPLAY_UNITS, SCALED, check_unit

BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
DEFAULT_STOP_TIME = 10.0   # our rule: DefaultExperiment stop when the class names none
DEFAULT_STEP = 0.01        # the project's communication step
STRING_MAX = 4096          # bytes of a String variable in the flat struct (with the NUL)
GENERATION_TOOL = "quadrotor-cosim"
TIME_NAME = "time"         # FMI 3.0 independent variable, value reference len(VARIABLES)


@dataclass(frozen=True)
class Variable:
    """One declared variable as the native FMU exposes it."""

    vr: int
    var: Var
    kind: str            # Real, Integer, Boolean, String, Enumeration
    variability: str

    @property
    def name(self) -> str:
        return self.var.name

    @property
    def c_name(self) -> str:
        return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in self.var.name)


def variability_of(var: Var) -> str:
    """The same rule as ProjectSlave._register (components/common/fmi.py)."""
    if var.variability is not None:
        return var.variability
    if var.causality == "parameter":
        return "fixed"
    return "continuous" if var.kind == "Real" else "discrete"


def declaration(fmu_class) -> list[Variable]:
    """The class's VARIABLES with value references (declaration index) and native kinds."""
    out = []
    seen = set()
    for i, var in enumerate(fmu_class.VARIABLES):
        if var.name in seen:
            raise ValueError(f"{fmu_class.__name__}: variable {var.name!r} declared twice")
        seen.add(var.name)
        kind = var.kind
        if kind == "String" and var.choices:
            kind = "Enumeration"
        elif kind == "Enumeration" and not var.choices:
            raise ValueError(f"{fmu_class.__name__}.{var.name}: an Enumeration needs choices")
        if kind == "Real":
            check_unit(var.unit, f"{fmu_class.__name__}.{var.name}")
        if kind not in ("Real", "Integer", "Boolean", "String", "Enumeration"):
            raise ValueError(f"{fmu_class.__name__}.{var.name}: unsupported kind {kind!r}")
        out.append(Variable(i, var, kind, variability_of(var)))
    return out


def type_name(fmu_class, var: Var) -> str:
    """Name of the enumeration type of a choice parameter: ``<Class>.<param>``."""
    return f"{fmu_class.__name__}.{var.name}"


def enum_start(var: Var) -> int:
    start = var.start
    if isinstance(start, str):
        if start not in var.choices:
            raise ValueError(f"{var.name}: start {start!r} is not one of {', '.join(var.choices)}")
        return var.choices.index(start) + 1
    return int(start)


def stop_time(fmu_class) -> float:
    """The class's DefaultExperiment stop (ProjectSlave.default_stop_time), as the Python FMU's."""
    for attr in ("DEFAULT_STOP_TIME", "default_stop_time"):
        if getattr(fmu_class, attr, None) is not None:
            return float(getattr(fmu_class, attr))
    return DEFAULT_STOP_TIME


def step_size(fmu_class) -> float:
    """The class's DefaultExperiment step (ProjectSlave.default_step_size)."""
    return float(getattr(fmu_class, "default_step_size", None) or DEFAULT_STEP)


@dataclass(frozen=True)
class Configuration:
    """Start values baked into a configured build: one component's parameter values of one
    scenario (Enumerations as an item name or its value 1..n)."""

    scenario: str
    component: str
    starts: tuple[tuple[str, Any], ...]

    def describe(self) -> str:
        names = ", ".join(n for n, _ in self.starts)
        return (f"configured build: the start values of {names} are those of scenario "
                f"{self.scenario!r}, component {self.component!r}")


def _configured_start(cls_name: str, var: Var, kind: str, value):
    """``value`` checked as a start of ``var`` (the rules the glue applies to a set value)."""
    where = f"{cls_name}.{var.name}"
    if var.causality not in ("parameter", "input") or var.variability == "constant":
        raise ValueError(f"{where}: only parameters and inputs can be configured "
                         f"(causality {var.causality!r})")
    if kind == "Enumeration":
        if isinstance(value, str) and value in var.choices:
            return value
        if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(var.choices):
            return var.choices[value - 1]
        raise ValueError(f"{where}: {value!r} is not one of {', '.join(var.choices)} (or 1..{len(var.choices)})")
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise ValueError(f"{where}: expected true or false, got {value!r}")
        return value
    if kind == "String":
        if not isinstance(value, str):
            raise ValueError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            (kind == "Integer" and not isinstance(value, int)):
        raise ValueError(f"{where}: expected {'an integer' if kind == 'Integer' else 'a number'}, got {value!r}")
    x = float(value) if kind == "Real" else int(value)
    if not math.isfinite(x):
        raise ValueError(f"{where}: expected a finite value, got {value!r}")
    if (var.min is not None and x < var.min) or (var.max is not None and x > var.max):
        raise ValueError(f"{where}: {value!r} is outside its declared range [{var.min}, {var.max}]")
    return x


def configure(fmu_class, configuration: Configuration):
    """The declaration of ``fmu_class`` with ``configuration``'s start values: a subclass that
    differs only in those starts, its ``description`` (which says it is configured and from
    where) and ``CONFIGURATION`` (hashed into the GUID)."""
    kinds = {v.name: v.kind for v in declaration(fmu_class)}
    starts = dict(configuration.starts)
    unknown = sorted(set(starts) - set(kinds))
    if unknown:
        raise ValueError(f"{fmu_class.__name__}: no variable {', '.join(map(repr, unknown))} to configure")
    variables = [dataclasses.replace(var, start=_configured_start(fmu_class.__name__, var, kinds[var.name],
                                                                  starts[var.name]))
                 if var.name in starts else var for var in fmu_class.VARIABLES]
    base = getattr(fmu_class, "description", "") or ""
    note = configuration.describe()
    namespace = {"VARIABLES": variables, "CONFIGURATION": configuration,
                 "description": f"{base} ({note})" if base else note,
                 "__module__": fmu_class.__module__, "__qualname__": fmu_class.__qualname__,
                 "__doc__": fmu_class.__doc__}
    return type(fmu_class.__name__, (fmu_class,), namespace)


def guid(fmu_class, model_name: str, fmi_version: int) -> str:
    """Reproducible GUID / instantiationToken: model name, version, every declared attribute and,
    for a configured build, the configuration."""
    h = hashlib.sha256(f"{model_name}|{fmi_version}|{fmu_class.__name__}".encode())
    for v in declaration(fmu_class):
        h.update(repr((v.vr, v.kind, v.variability, v.var)).encode())
    conf = getattr(fmu_class, "CONFIGURATION", None)
    if conf is not None:
        h.update(repr(conf).encode())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def _real(x) -> str:
    x = float(x)
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _units_used(decl: Sequence[Variable]) -> list[str]:
    out: list[str] = []
    for v in decl:
        if v.kind == "Real" and v.var.unit not in out:
            out.append(v.var.unit)
    return out


def _unit_definitions(parent: Element, decl: Sequence[Variable], extra: Sequence[str] = ()) -> None:
    units = _units_used(decl)
    units += [u for u in extra if u not in units]
    if not units:
        return
    ud = SubElement(parent, "UnitDefinitions")
    for name in units:
        u = SubElement(ud, "Unit", name=name)
        exps = BASE_UNITS[name]
        base = {k: str(exps[k]) for k in BASE_ORDER if k in exps}
        if name in SCALED:
            base["factor"] = repr(SCALED[name])
        SubElement(u, "BaseUnit", base)
        for dname, factor, offset in DISPLAY_UNITS.get(name, []):
            attrs = {"name": dname, "factor": repr(factor)}
            if offset:
                attrs["offset"] = repr(offset)
            SubElement(u, "DisplayUnit", attrs)


def _check_dependencies(decl: Sequence[Variable]) -> dict[str, Variable]:
    by_name = {v.name: v for v in decl}
    for v in decl:
        for d in v.var.depends:
            if d not in by_name or by_name[d].var.causality != "input":
                raise ValueError(f"output {v.name!r} depends on {d!r}, which is not an input")
    return by_name


def _pretty(root: Element) -> str:
    text = minidom.parseString(tostring(root, encoding="unicode")).toprettyxml(indent="  ")
    return text.replace('<?xml version="1.0" ?>', '<?xml version="1.0" encoding="UTF-8"?>', 1)


def _header_attrs(fmu_class, model_name: str, fmi_version: int) -> dict:
    attrs = {
        "modelName": model_name,
        "description": getattr(fmu_class, "description", "") or model_name,
        "author": getattr(fmu_class, "author", ""),
        "version": getattr(fmu_class, "version", ""),
        "license": getattr(fmu_class, "license", ""),
        "generationTool": GENERATION_TOOL,
        # only under SOURCE_DATE_EPOCH: a build time would make two builds of the same sources differ
        "generationDateAndTime": generation_time(epoch) if (epoch := source_date_epoch()) is not None else "",
        "variableNamingConvention": "structured",
    }
    if fmi_version == 2:
        attrs = {"fmiVersion": "2.0", "guid": guid(fmu_class, model_name, 2), **attrs}
    else:
        attrs = {"fmiVersion": "3.0", "instantiationToken": guid(fmu_class, model_name, 3), **attrs}
    return {k: v for k, v in attrs.items() if v}


@dataclass(frozen=True)
class Layer:
    """What an FMI layer of ours offers: the log categories it knows and whether the FMU needs a
    tool beside it (a Python FMU: a Python with numpy, docs/python_fmus.md)."""

    categories: tuple[tuple[str, str], ...]
    needs_execution_tool: bool = False


LAYERS = {
    # components/native/native.c
    "native": Layer((("logStatusWarning", "messages with status Warning"),
                     ("logStatusError", "messages with status Error"),
                     ("logCalls", "FMI calls (lifecycle)"),
                     ("logAll", "every message"))),
    # components/pyfmu/pyfmu.c
    "python": Layer((("logStatusWarning", "messages with status Warning"),
                     ("logStatusDiscard", "messages with status Discard"),
                     ("logStatusError", "messages with status Error"),
                     ("logStatusFatal", "messages with status Fatal"),
                     ("logAll", "every message")), needs_execution_tool=True),
}


def model_description_fmi2(fmu_class, model_name: str, source_files: Sequence[str] = (),
                           layer: str = "native") -> str:
    decl = declaration(fmu_class)
    by_name = _check_dependencies(decl)
    kind = LAYERS[layer]
    root = Element("fmiModelDescription", _header_attrs(fmu_class, model_name, 2))
    capabilities = {"modelIdentifier": model_name}
    if kind.needs_execution_tool:
        capabilities["needsExecutionTool"] = "true"
    capabilities.update({
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
    })
    cs = SubElement(root, "CoSimulation", capabilities)
    if source_files:
        sf = SubElement(cs, "SourceFiles")
        for f in source_files:
            SubElement(sf, "File", name=f)
    _unit_definitions(root, decl)
    enums = [v for v in decl if v.kind == "Enumeration"]
    if enums:
        td = SubElement(root, "TypeDefinitions")
        for v in enums:
            st = SubElement(td, "SimpleType", name=type_name(fmu_class, v.var), description=v.var.description)
            en = SubElement(st, "Enumeration")
            for k, item in enumerate(v.var.choices, 1):
                SubElement(en, "Item", name=item, value=str(k))
    lc = SubElement(root, "LogCategories")
    for name, desc in kind.categories:
        SubElement(lc, "Category", name=name, description=desc)
    SubElement(root, "DefaultExperiment", startTime="0", stopTime=_real(stop_time(fmu_class)),
               stepSize=_real(step_size(fmu_class)))
    mv = SubElement(root, "ModelVariables")
    for v in decl:
        var = v.var
        attrs = {"name": var.name, "valueReference": str(v.vr)}
        if var.full_description():
            attrs["description"] = var.full_description()
        attrs["causality"] = var.causality
        attrs["variability"] = v.variability
        if var.causality == "output":
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        child: dict[str, str] = {}
        has_start = var.causality != "output" and var.start is not None
        if v.kind == "Enumeration":
            child["declaredType"] = type_name(fmu_class, var)
        if has_start:
            if v.kind == "Real":
                child["start"] = _real(var.start)
            elif v.kind == "Integer":
                child["start"] = str(int(var.start))
            elif v.kind == "Enumeration":
                child["start"] = str(enum_start(var))
            elif v.kind == "Boolean":
                child["start"] = "true" if var.start else "false"
            else:
                child["start"] = str(var.start)
        if v.kind == "Real":
            child["unit"] = var.unit
        if v.kind in ("Real", "Integer"):
            if var.min is not None:
                child["min"] = _real(var.min) if v.kind == "Real" else str(int(var.min))
            if var.max is not None:
                child["max"] = _real(var.max) if v.kind == "Real" else str(int(var.max))
        SubElement(sv, v.kind, child)
    ms = SubElement(root, "ModelStructure")
    outputs = [v for v in decl if v.var.causality == "output"]
    if outputs:
        out_el = SubElement(ms, "Outputs")
        for v in outputs:
            attrs = {"index": str(v.vr + 1),
                     "dependencies": " ".join(str(by_name[d].vr + 1) for d in v.var.depends)}
            if v.var.depends:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in v.var.depends)
            SubElement(out_el, "Unknown", attrs)
        # the same rule as complete_model_description: an initial output may depend on its
        # direct inputs and on every parameter
        init_el = SubElement(ms, "InitialUnknowns")
        params = [p.vr + 1 for p in decl if p.var.causality == "parameter"]
        for v in outputs:
            deps = sorted(set([by_name[d].vr + 1 for d in v.var.depends] + params))
            attrs = {"index": str(v.vr + 1), "dependencies": " ".join(map(str, deps))}
            if deps:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
            SubElement(init_el, "Unknown", attrs)
    return _pretty(root)


_FMI3_KIND = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String",
              "Enumeration": "Enumeration"}


def model_description_fmi3(fmu_class, model_name: str) -> str:
    decl = declaration(fmu_class)
    by_name = _check_dependencies(decl)
    root = Element("fmiModelDescription", _header_attrs(fmu_class, model_name, 3))
    SubElement(root, "CoSimulation", {
        "modelIdentifier": model_name,
        "canHandleVariableCommunicationStepSize": "true",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesIntermediateUpdate": "false",
        "hasEventMode": "false",
    })
    _unit_definitions(root, decl, extra=("s",))  # "s": the unit of time
    enums = [v for v in decl if v.kind == "Enumeration"]
    if enums:
        td = SubElement(root, "TypeDefinitions")
        for v in enums:
            et = SubElement(td, "EnumerationType", name=type_name(fmu_class, v.var), description=v.var.description)
            for k, item in enumerate(v.var.choices, 1):
                SubElement(et, "Item", name=item, value=str(k))
    lc = SubElement(root, "LogCategories")
    for name, desc in LAYERS["native"].categories:
        SubElement(lc, "Category", name=name, description=desc)
    SubElement(root, "DefaultExperiment", startTime="0", stopTime=_real(stop_time(fmu_class)),
               stepSize=_real(step_size(fmu_class)))
    mv = SubElement(root, "ModelVariables")
    if any(v.name == TIME_NAME for v in decl):
        raise ValueError(f"{fmu_class.__name__}: FMI 3.0 needs the name {TIME_NAME!r} for the independent variable")
    for v in decl:
        var = v.var
        attrs = {"name": var.name, "valueReference": str(v.vr)}
        if var.full_description():
            attrs["description"] = var.full_description()
        attrs["causality"] = var.causality
        attrs["variability"] = v.variability
        if v.kind == "Enumeration":
            attrs["declaredType"] = type_name(fmu_class, var)
        if var.causality == "output":
            attrs["initial"] = "calculated"
        has_start = var.causality != "output" and var.start is not None
        if has_start and v.kind != "String":
            if v.kind == "Real":
                attrs["start"] = _real(var.start)
            elif v.kind == "Integer":
                attrs["start"] = str(int(var.start))
            elif v.kind == "Enumeration":
                attrs["start"] = str(enum_start(var))
            else:
                attrs["start"] = "true" if var.start else "false"
        if v.kind == "Real":
            attrs["unit"] = var.unit
        if v.kind in ("Real", "Integer"):
            if var.min is not None:
                attrs["min"] = _real(var.min) if v.kind == "Real" else str(int(var.min))
            if var.max is not None:
                attrs["max"] = _real(var.max) if v.kind == "Real" else str(int(var.max))
        el = SubElement(mv, _FMI3_KIND[v.kind], attrs)
        if has_start and v.kind == "String":
            SubElement(el, "Start", value=str(var.start))
    # FMI 3.0 (2.4.7.4) requires exactly one independent variable; it follows the declaration
    SubElement(mv, "Float64", name=TIME_NAME, valueReference=str(len(decl)),
               description="simulation time", causality="independent", variability="continuous",
               unit="s")
    ms = SubElement(root, "ModelStructure")
    outputs = [v for v in decl if v.var.causality == "output"]
    params = [p.vr for p in decl if p.var.causality == "parameter"]
    for v in outputs:
        deps = [by_name[d].vr for d in v.var.depends]
        attrs = {"valueReference": str(v.vr), "dependencies": " ".join(map(str, deps))}
        if deps:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
        SubElement(ms, "Output", attrs)
    for v in outputs:
        deps = sorted(set([by_name[d].vr for d in v.var.depends] + params))
        attrs = {"valueReference": str(v.vr), "dependencies": " ".join(map(str, deps))}
        if deps:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
        SubElement(ms, "InitialUnknown", attrs)
    return _pretty(root)


def build_description_fmi3(model_name: str, source_files: Sequence[str]) -> str:
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    bc = SubElement(root, "BuildConfiguration", modelIdentifier=model_name)
    sfs = SubElement(bc, "SourceFileSet", language="C99")
    for f in source_files:
        SubElement(sfs, "SourceFile", name=f)
    return _pretty(root)


