"""One interface declaration, three outputs: the FMI 2.0 and FMI 3.0 modelDescription.xml of a
native FMU and the C header/table its glue uses, all from a Python FMU class's ``VARIABLES``.

Everything an importer sees comes from the ``Var`` tuple in ``components/<area>/shell.py``:
names, units (UnitDefinitions from components/common/units.py), causality, variability, start,
min/max, descriptions and direct dependencies. Value references are the declaration index, the
same as in the pythonfmu build of the class.

Choice parameters (``Var.kind == "String"`` with ``choices``) become FMI Enumerations: values
1..n in declared order; FMI 2.0: a ``SimpleType <Class>.<param>`` with Items, read and written with
fmi2Get/SetInteger; FMI 3.0: an ``EnumerationType`` read and written with fmi3Get/SetInt64.

Configured builds: ``configure(fmu_class, Configuration(...))`` is the same declaration with some
start values replaced (a scenario's parameter values); every generator here takes it in place of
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

from components.common.fmi import Var
from components.common.units import BASE_UNITS, DISPLAY_UNITS, SCALED, check_unit

BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
DEFAULT_STOP_TIME = 10.0   # our rule: DefaultExperiment stop when the class names none
DEFAULT_STEP = 0.01        # the project's communication step
STRING_MAX = 4096          # bytes of a String variable in the flat struct (with the NUL)
GENERATION_TOOL = "quadrotor-cosim components/native"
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


def declared_in(fmu_class) -> str:
    """The module declaring ``fmu_class`` as the repository names it (``components.plant.shell``):
    the installed copy is imported as ``quadrotor_cosim.components.…`` (system/import_names.py),
    and generated text must not depend on how the package was installed. A class outside the
    repository's folders (a test fixture) keeps its ``__module__``."""
    import sys
    from pathlib import Path
    module = sys.modules.get(fmu_class.__module__)
    file = getattr(module, "__file__", None)
    if file:
        root = Path(__file__).resolve().parents[2]    # the folder holding components/
        try:
            parts = Path(file).resolve().relative_to(root).with_suffix("").parts
        except ValueError:
            parts = ()
        if parts and parts[0] == "components":
            return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    return fmu_class.__module__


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
        "variableNamingConvention": "structured",
    }
    if fmi_version == 2:
        attrs = {"fmiVersion": "2.0", "guid": guid(fmu_class, model_name, 2), **attrs}
    else:
        attrs = {"fmiVersion": "3.0", "instantiationToken": guid(fmu_class, model_name, 3), **attrs}
    return {k: v for k, v in attrs.items() if v}


LOG_CATEGORIES = (
    ("logStatusWarning", "messages with status Warning"),
    ("logStatusError", "messages with status Error"),
    ("logCalls", "FMI calls (lifecycle)"),
    ("logAll", "every message"),
)


def model_description_fmi2(fmu_class, model_name: str, source_files: Sequence[str] = ()) -> str:
    decl = declaration(fmu_class)
    by_name = _check_dependencies(decl)
    root = Element("fmiModelDescription", _header_attrs(fmu_class, model_name, 2))
    cs = SubElement(root, "CoSimulation", {
        "modelIdentifier": model_name,
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
    })
    if source_files:
        sf = SubElement(cs, "SourceFiles")
        for f in source_files:
            SubElement(sf, "File", name=f)
    _unit_definitions(root, decl)
    enums = [v for v in decl if v.kind == "Enumeration"]
    if enums:
        td = SubElement(root, "TypeDefinitions")
        for v in enums:
            st = SubElement(td, "SimpleType", name=type_name(fmu_class, v.var))
            en = SubElement(st, "Enumeration")
            for k, item in enumerate(v.var.choices, 1):
                SubElement(en, "Item", name=item, value=str(k))
    lc = SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES:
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
            et = SubElement(td, "EnumerationType", name=type_name(fmu_class, v.var))
            for k, item in enumerate(v.var.choices, 1):
                SubElement(et, "Item", name=item, value=str(k))
    lc = SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES:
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


# ---------------------------------------------------------------------------- C
_C_TYPE = {"Real": "double", "Integer": "int32_t", "Boolean": "int32_t", "Enumeration": "int32_t"}
_C_KIND = {"Real": "NATIVE_REAL", "Integer": "NATIVE_INTEGER", "Boolean": "NATIVE_BOOLEAN",
           "String": "NATIVE_STRING", "Enumeration": "NATIVE_ENUMERATION"}
_C_CAUSALITY = {"parameter": "NATIVE_PARAMETER", "input": "NATIVE_INPUT", "output": "NATIVE_OUTPUT",
                "local": "NATIVE_LOCAL"}


def _c_str(text: str) -> str:
    out = []
    for ch in text.encode("utf-8"):
        c = chr(ch)
        if c in '"\\':
            out.append("\\" + c)
        elif 32 <= ch < 127:
            out.append(c)
        else:
            out.append(f"\\{ch:03o}")
    return '"' + "".join(out) + '"'


def _c_double(x: float) -> str:
    x = float(x)
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "-HUGE_VAL"
    return repr(x) if ("e" in repr(x) or "." in repr(x)) else repr(x) + ".0"


def c_header(fmu_class, model_name: str, fmi_version: int) -> str:
    """variables.h: the flat struct of every variable, value references, enumeration values."""
    decl = declaration(fmu_class)
    lines = [
        f"/* Generated by components/native/interface.py from {declared_in(fmu_class)}."
        f"{fmu_class.__name__}; do not edit. */",
        "#ifndef NATIVE_VARIABLES_H",
        "#define NATIVE_VARIABLES_H",
        "",
        "#include <stdint.h>",
        "",
        f"#define MODEL_IDENTIFIER {_c_str(model_name)}",
        f"#define MODEL_GUID {_c_str(guid(fmu_class, model_name, fmi_version))}",
        f"#define NATIVE_FMI_VERSION {fmi_version}",
        f"#define NATIVE_N_VARIABLES {len(decl)}",
        f"#define NATIVE_STRING_MAX {STRING_MAX}",
        *([f"#define NATIVE_VR_TIME {len(decl)} /* FMI 3.0 independent variable */"] if fmi_version == 3 else []),
        "",
        "/* value references: the declaration index, as in the pythonfmu FMU */",
        "enum {",
    ]
    lines += [f"    VR_{v.c_name} = {v.vr}," for v in decl]
    lines += ["};", ""]
    for v in decl:
        if v.kind == "Enumeration":
            lines.append(f"/* {type_name(fmu_class, v.var)} */")
            lines.append("enum {")
            lines += [f"    {v.c_name.upper()}_{''.join(c if c.isalnum() else '_' for c in item).upper()}"
                      f" = {k}," for k, item in enumerate(v.var.choices, 1)]
            lines += ["};", ""]
    lines += ["/* every FMI variable, by name (Boolean as 0/1, Enumeration as its value) */",
              "typedef struct {"]
    for v in decl:
        unit = f" [{v.var.unit}]" if v.kind == "Real" else ""
        comment = f"/* vr {v.vr}, {v.var.causality}{unit} */"
        if v.kind == "String":
            lines.append(f"    char {v.c_name}[NATIVE_STRING_MAX]; {comment}")
        else:
            lines.append(f"    {_C_TYPE[v.kind]} {v.c_name}; {comment}")
    lines += ["} ModelVariables;", ""]
    # the Real inputs, outputs and parameters as flat arrays in declaration order: the order the
    # C cores take them in (their model.h); straight-line code, no loop over the table per step
    groups = _real_groups(decl)
    lines.append("/* Real variables in declaration order (flat arrays of the cores' model.h) */")
    for what, members in groups.items():
        lines.append(f"#define NATIVE_N_REAL_{what.upper()}S {len(members)}")
    lines += ["void native_real_inputs(const ModelVariables *v, double *in);",
              "void native_real_parameters(const ModelVariables *v, double *par);",
              "void native_write_real_outputs(ModelVariables *v, const double *out);", "",
              "/* which variables exist (a model file shared by two declarations tests these) */"]
    lines += [f"#define NATIVE_HAS_{v.c_name} 1" for v in decl]
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def _real_groups(decl) -> dict[str, list]:
    return {what: [v for v in decl if v.kind == "Real" and v.var.causality == what]
            for what in ("input", "output", "parameter")}


def _gather_functions(decl) -> list[str]:
    groups = _real_groups(decl)
    lines = ["void native_real_inputs(const ModelVariables *v, double *in) {"]
    lines += [f"    in[{k}] = v->{v.c_name};" for k, v in enumerate(groups["input"])] or ["    (void)v; (void)in;"]
    lines += ["}", "", "void native_real_parameters(const ModelVariables *v, double *par) {"]
    lines += [f"    par[{k}] = v->{v.c_name};" for k, v in enumerate(groups["parameter"])] or ["    (void)v; (void)par;"]
    lines += ["}", "", "void native_write_real_outputs(ModelVariables *v, const double *out) {"]
    lines += [f"    v->{v.c_name} = out[{k}];" for k, v in enumerate(groups["output"])] or ["    (void)v; (void)out;"]
    lines += ["}", ""]
    return lines


def c_table(fmu_class, model_name: str) -> str:
    """variables.c: the table the glue uses to get/set/check variables by value reference."""
    decl = declaration(fmu_class)
    by_name = {v.name: v for v in decl}
    feeds = {d for v in decl for d in v.var.depends}
    lines = [
        f"/* Generated by components/native/interface.py from {declared_in(fmu_class)}."
        f"{fmu_class.__name__}; do not edit. */",
        "#include <math.h>",
        "#include <stddef.h>",
        "#include <string.h>",
        '#include "native.h"',
        "",
    ]
    for v in decl:
        if v.kind == "Enumeration":
            items = ", ".join(_c_str(c) for c in v.var.choices)
            lines.append(f"static const char *const ITEMS_{v.c_name}[] = {{{items}}};")
    lines += ["", "const NativeVariable NATIVE_VARIABLES[NATIVE_N_VARIABLES] = {"]
    for v in decl:
        var = v.var
        lo = var.min if var.min is not None else None
        hi = var.max if var.max is not None else None
        if v.kind == "Enumeration":
            lo, hi = 1, len(var.choices)
        items = f"ITEMS_{v.c_name}" if v.kind == "Enumeration" else "NULL"
        n_items = len(var.choices) if v.kind == "Enumeration" else 0
        lines.append(
            f"    {{{_c_str(var.name)}, {_C_KIND[v.kind]}, {_C_CAUSALITY[var.causality]}, "
            f"{1 if v.variability in ('fixed', 'constant') else 0}, "
            f"offsetof(ModelVariables, {v.c_name}), "
            f"{0 if lo is None else 1}, {0 if hi is None else 1}, "
            f"{_c_double(lo if lo is not None else 0.0)}, {_c_double(hi if hi is not None else 0.0)}, "
            f"{n_items}, {items}, {1 if var.name in feeds else 0}}},")
    lines += ["};", "", "void native_set_starts(ModelVariables *v) {", "    memset(v, 0, sizeof *v);"]
    for v in decl:
        var = v.var
        if var.start is None:
            continue
        if v.kind == "Real":
            lines.append(f"    v->{v.c_name} = {_c_double(var.start)};")
        elif v.kind == "Integer":
            lines.append(f"    v->{v.c_name} = {int(var.start)};")
        elif v.kind == "Boolean":
            lines.append(f"    v->{v.c_name} = {1 if var.start else 0};")
        elif v.kind == "Enumeration":
            lines.append(f"    v->{v.c_name} = {enum_start(var)};")
        else:
            text = str(var.start)
            if len(text.encode()) >= STRING_MAX:
                raise ValueError(f"{var.name}: start longer than {STRING_MAX - 1} bytes")
            lines.append(f"    strcpy(v->{v.c_name}, {_c_str(text)});")
    del by_name
    lines += ["}", ""]
    lines += _gather_functions(decl)
    return "\n".join(lines)


def python_class(spec: str):
    """``"components.plant.shell:Quadrotor"`` -> the class."""
    import importlib
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def describe(v: Variable) -> Optional[str]:
    return v.var.full_description() or None
