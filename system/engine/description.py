"""An FMU's modelDescription, read and checked once per process and FMU version.

``describe(fmu)`` returns an :class:`FmuDescription`: fmpy's ModelDescription plus what the
engine asks of it over and over (variables by name, direct feedthrough per output, the items
of Enumeration types). FMI 2.0 and FMI 3.0 co-simulation FMUs are accepted. For FMI 3.0 the
variable types are read in FMI 2.0 kinds (``Float64`` -> ``Real``, ``Int8``..``UInt64`` ->
``Integer``) so that every check, the recording and the export treat both alike; the FMI 3.0
type each variable really has (which setter it takes) stays in ``fmi3_types``. A scenario's resolution and the master share the same object, so each
modelDescription is parsed once per run (and once per process across the runs of a sweep).
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from .archives import check_archive
from .errors import ConfigurationError

_CACHE: dict[tuple, "FmuDescription"] = {}
SUPPORTED_VERSIONS = ("2.0", "3.0")
# FMI 3.0 types read as the FMI 2.0 kind the engine checks: Float32 is a Real (exchanged through
# fmi3Get/SetFloat32, compat.fmi3_functions), the integer types are Integers
FMI3_KINDS = {"Float64": "Real", "Float32": "Real",
              **{f"{s}Int{n}": "Integer" for s in ("", "U") for n in (8, 16, 32, 64)}}


@dataclass
class FmuDescription:
    path: Path
    md: object                      # fmpy.model_description.ModelDescription
    vars: dict = field(default_factory=dict)               # name -> ScalarVariable
    # output name -> input names it depends on directly (FMI: not listed = all inputs)
    feedthrough: dict[str, frozenset] = field(default_factory=dict)
    ft_inputs: frozenset = frozenset()                     # inputs some output depends on directly
    fmi_version: str = "2.0"
    fmi3_types: dict[str, str] = field(default_factory=dict)   # FMI 3.0: name -> declared type
    arrays: dict[str, list] = field(default_factory=dict)      # FMI 3.0: name -> its dimensions
    # declared by a scenario (declare_units): unit name -> (exponents, factor, offset), and
    # variable name -> its unit where the FMU gives none or another name
    declared_units: dict = field(default_factory=dict)
    var_units: dict[str, str] = field(default_factory=dict)

    @property
    def guid(self) -> str:
        return self.md.guid

    @property
    def model_identifier(self) -> str:
        return self.md.coSimulation.modelIdentifier

    def unit(self, var) -> Optional[str]:
        """The unit of a variable: a scenario's declaration, else its own or its declared type's."""
        return self.var_units.get(var.name) or var.unit or \
            (var.declaredType.unit if var.declaredType is not None else None)

    def unit_info(self, unit: Optional[str]):
        """(exponents, factor, offset) of ``unit``: a scenario's declaration, the FMU's
        UnitDefinitions, the master's table (units.py); None when unknown."""
        from .units import unit_info
        return self.declared_units.get(unit) if unit in self.declared_units else unit_info(self.md, unit)

    def enumeration_items(self, var) -> dict[str, int]:
        """Item name -> value of an Enumeration variable (FMI 2.0 / 3.0 TypeDefinitions)."""
        dt = var.declaredType
        return {it.name: int(it.value) for it in (dt.items if dt is not None else [])}

    def scalar(self, name: str, where: str) -> None:
        """ConfigurationError when ``name`` is an FMI 3.0 array variable: the master exchanges,
        records and sets scalars only."""
        if name in self.arrays:
            dims = " x ".join(str(d) for d in self.arrays[name])
            raise ConfigurationError(f"{where}: {name!r} is an array variable ({dims} values) of "
                                     f"{Path(self.path).name}; this master exchanges, records and sets "
                                     f"scalar variables only")

    def is_feedthrough_output(self, name: str) -> bool:
        return self.vars[name].causality == "output" and bool(self.feedthrough.get(name))


def _fmi_version(fmu: Path) -> Optional[str]:
    """fmiVersion of the root element, read before fmpy parses anything (fmpy mis-reads FMI 3)."""
    from lxml import etree
    with zipfile.ZipFile(fmu) as zf:
        with zf.open("modelDescription.xml") as fh:
            for _, el in etree.iterparse(fh, events=("start",)):
                return el.get("fmiVersion")
    return None


def describe(fmu: Path, who: str) -> FmuDescription:
    """Read and check a modelDescription: FMI 2.0 or 3.0 with co-simulation. ``who`` starts messages."""
    from fmpy import read_model_description
    fmu = Path(fmu)
    if not fmu.is_file():
        raise ConfigurationError(f"{who}: FMU file {fmu} does not exist")
    st = fmu.stat()
    key = (str(fmu.resolve()), st.st_mtime_ns, st.st_size)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    if not zipfile.is_zipfile(fmu):
        raise ConfigurationError(f"{who}: {fmu} is not an FMU (not a zip archive)")
    check_archive(fmu, who)   # members, caps, CRC: before anything is written or extracted
    try:
        with zipfile.ZipFile(fmu) as zf:
            if "modelDescription.xml" not in zf.namelist():
                raise ConfigurationError(f"{who}: {fmu} is not an FMU (no modelDescription.xml)")
        version = _fmi_version(fmu)
        if version not in SUPPORTED_VERSIONS:
            raise ConfigurationError(f"{who}: {fmu} is FMI {version}; this master runs FMI "
                                     f"{' and '.join(SUPPORTED_VERSIONS)}")
        md = read_model_description(str(fmu), validate=False)
    except ConfigurationError:
        raise
    except Exception as e:
        raise ConfigurationError(f"{who}: {fmu}: cannot read modelDescription.xml: {e}") from None
    if md.fmiVersion not in SUPPORTED_VERSIONS:
        raise ConfigurationError(f"{who}: {fmu} is FMI {md.fmiVersion}; this master runs FMI "
                                 f"{' and '.join(SUPPORTED_VERSIONS)}")
    if md.coSimulation is None:
        raise ConfigurationError(f"{who}: {fmu} does not support co-simulation (model exchange only)")
    desc = FmuDescription(path=fmu, md=md, vars={v.name: v for v in md.modelVariables},
                          fmi_version=md.fmiVersion)
    if md.fmiVersion == "3.0":
        for v in md.modelVariables:
            desc.fmi3_types[v.name] = v.type
            v.type = FMI3_KINDS.get(v.type, v.type)
            if getattr(v, "dimensions", None):
                desc.arrays[v.name] = [d.start if d.start is not None else f"the value of vr {d.valueReference}"
                                       for d in v.dimensions]
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    ft: dict[str, frozenset] = {}
    for u in md.outputs:
        deps = inputs if u.dependencies is None else {d.name for d in u.dependencies if d.name in inputs}
        ft[u.variable.name] = frozenset(deps)
    for v in md.modelVariables:
        if v.causality == "output" and v.name not in ft:
            ft[v.name] = frozenset(inputs)
    desc.feedthrough = ft
    desc.ft_inputs = frozenset().union(*ft.values()) if ft else frozenset()
    _CACHE[key] = desc
    return desc


def forget_descriptions() -> None:
    """Drop every cached description (the next ``describe`` reads the file again)."""
    _CACHE.clear()


def declare_units(desc: FmuDescription, units: Optional[dict], mapping: Optional[dict], where: str) -> FmuDescription:
    """A copy of ``desc`` (the cached one is shared) with a scenario's unit declarations:
    ``units`` maps a unit name the FMU writes to a unit the master knows (``Nm = "N.m"``) or to
    ``{factor, offset, kg, m, s, A, K, mol, cd, rad}`` (SI = factor * value + offset);
    a ``mapping`` entry's ``unit`` gives its FMU variable's unit. ConfigurationError naming the
    entry otherwise."""
    import dataclasses

    from .units import BASE, KNOWN_UNITS, unit_info
    var_units = {m["name"]: m["unit"] for m in (mapping or {}).values() if isinstance(m, dict) and "unit" in m}
    declared = {}
    for name, spec in (units or {}).items():
        w = f"{where}.units.{name}"
        if isinstance(spec, str):
            info = unit_info(desc.md, spec) if spec != name else None
            if info is None:
                raise ConfigurationError(f"{w} = {spec!r}: not a unit the master knows (known: "
                                         f"{', '.join(KNOWN_UNITS)}); or give {{factor, offset, kg, m, s, ...}}")
        elif isinstance(spec, dict):
            bad = sorted(set(spec) - set(BASE) - {"factor", "offset"})
            if bad:
                raise ConfigurationError(f"{w}: unknown key {bad[0]!r} (expected factor, offset and the "
                                         f"SI base exponents {', '.join(BASE)})")
            try:
                exps = tuple(int(spec.get(k, 0)) for k in BASE)
                info = (exps, float(spec.get("factor", 1.0)), float(spec.get("offset", 0.0)))
            except (TypeError, ValueError):
                raise ConfigurationError(f"{w}: exponents are integers, factor and offset numbers") from None
            if info[1] == 0:
                raise ConfigurationError(f"{w}: factor must not be 0")
        else:
            raise ConfigurationError(f"{w}: expected a unit name or a table {{factor, offset, kg, m, s, ...}}")
        declared[name] = info
    for var, unit in (var_units or {}).items():
        if var not in desc.vars:
            raise ConfigurationError(f"{where}: map: {desc.path.name} has no variable {var!r}")
    if not declared and not var_units:
        return desc
    return dataclasses.replace(desc, declared_units={**desc.declared_units, **declared},
                               var_units={**desc.var_units, **(var_units or {})})
