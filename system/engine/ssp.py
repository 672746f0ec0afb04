"""Read, write and pack SSP 1.0 System Structure Descriptions (SSD).

Reading validates against the SSP 1.0 XML schema shipped with fmpy and keeps
source line numbers, so an error names the file and line. Only what a flat
co-simulation system needs is read: Components (with their FMU ``source``),
their Connectors, ParameterBindings (inline ssv:ParameterSet, or an external .ssv file named
by ``source``, relative to the SSD or inside the .ssp archive; its ``prefix`` is stripped from
the parameter names), Connections (with an optional ssc:LinearTransformation) and the
DefaultExperiment. ``write_ssv`` writes a parameter file (``interop export --ssv``).
"""
from __future__ import annotations

import os
import threading
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from lxml import etree

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


class SSDError(ValueError):
    """A problem in an SSD file; the message names the file and line."""


@dataclass
class Connector:
    name: str
    kind: str
    type: str = "Real"
    unit: Optional[str] = None
    line: int = 0


@dataclass
class Component:
    name: str
    source: str
    connectors: dict[str, Connector] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)  # name -> python value
    parameter_types: dict[str, str] = field(default_factory=dict)
    line: int = 0


@dataclass
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0
    line: int = 0

    def label(self) -> str:
        return f"{self.start_element}.{self.start_connector} -> {self.end_element}.{self.end_connector}"


@dataclass
class SystemDescription:
    name: str
    path: Path
    components: dict[str, Component] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    start_time: float = 0.0
    stop_time: Optional[float] = None
    units: dict[str, dict[str, float]] = field(default_factory=dict)


_SCHEMAS = threading.local()   # name -> XMLSchema, per thread (a schema validates one tree at a time)


def _schema(name: str = "SystemStructureDescription.xsd"):
    """fmpy's copy of an SSP 1.0 schema, parsed once per thread (not once per SSD read)."""
    cache = _SCHEMAS.__dict__
    if name not in cache:
        import fmpy.ssp
        folder = Path(fmpy.ssp.__file__).parent / "schema"
        cache[name] = etree.XMLSchema(etree.parse(str(folder / name)))
    return cache[name]


def _ssv_tree(ssd_path: Path, source: str, where: str):
    """The parsed .ssv file a ParameterBinding names: beside the SSD, or inside its .ssp archive."""
    try:
        if ssd_path.suffix == ".ssp":
            with zipfile.ZipFile(ssd_path) as zf:
                tree = etree.parse(zf.open(source))
        else:
            f = ssd_path.parent / source
            if not f.is_file():
                raise SSDError(f"{where}: parameter file {f} not found")
            tree = etree.parse(str(f))
    except KeyError:
        raise SSDError(f"{where}: parameter file {source} is not in the archive") from None
    except etree.XMLSyntaxError as e:
        raise SSDError(f"{where}: {source}:{e.lineno}: malformed XML: {e.msg}") from None
    schema = _schema("SystemStructureParameterValues.xsd")
    if not schema.validate(tree.getroot()):
        err = schema.error_log.last_error
        raise SSDError(f"{where}: {source}:{err.line}: does not conform to the SSP 1.0 schema: {err.message}")
    return tree.getroot()


def _read_parameters(comp, parameters, label: str, prefix: str = "") -> None:
    for p in parameters:
        if not p.get("name"):
            raise SSDError(f"{label}:{p.sourceline}: ssv:Parameter without a name")
        pname = p.get("name")
        if prefix and pname.startswith(prefix):
            pname = pname[len(prefix):]
        for t in ("Real", "Integer", "Boolean", "String"):
            tel = p.find(f"ssv:{t}", NS)
            if tel is not None:
                comp.parameters[pname] = _value(tel, t, f"{label}:{tel.sourceline}: {comp.name}.{pname}")
                comp.parameter_types[pname] = t


def _value(el, kind: str, where: str):
    v = el.get("value")
    if v is None:
        raise SSDError(f"{where}: parameter value missing")
    try:
        if kind == "Real":
            return float(v)
        if kind == "Integer":
            return int(v)
        if kind == "Boolean":
            if v.lower() not in ("true", "false", "1", "0"):
                raise ValueError(v)
            return v.lower() in ("true", "1")
        return v
    except ValueError:
        raise SSDError(f"{where}: {v!r} is not a valid {kind}") from None


def read_ssd(path: str | Path, validate: bool = True) -> SystemDescription:
    """Parse an SSD file (or the SystemStructure.ssd inside an .ssp archive)."""
    path = Path(path)
    if not path.is_file():
        raise SSDError(f"{path}: SSD file not found")
    try:
        if path.suffix == ".ssp":
            with zipfile.ZipFile(path) as zf:
                tree = etree.parse(zf.open("SystemStructure.ssd"))
        else:
            tree = etree.parse(str(path))
    except etree.XMLSyntaxError as e:
        raise SSDError(f"{path}:{e.lineno}: malformed XML: {e.msg}") from None
    except (zipfile.BadZipFile, KeyError) as e:
        raise SSDError(f"{path}: not a valid SSP archive ({e})") from None
    root = tree.getroot()
    if validate:
        schema = _schema()
        if not schema.validate(root):
            err = schema.error_log.last_error
            raise SSDError(f"{path}:{err.line}: does not conform to the SSP 1.0 schema: {err.message}")
    system_el = root.find("ssd:System", NS)
    sd = SystemDescription(name=system_el.get("name") or root.get("name"), path=path)
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        bu = u.find("ssc:BaseUnit", NS)
        sd.units[u.get("name")] = {k: float(v) for k, v in (bu.attrib.items() if bu is not None else [])}
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        sd.start_time = float(de.get("startTime", 0.0))
        if de.get("stopTime") is not None:
            sd.stop_time = float(de.get("stopTime"))
    if system_el.find("ssd:Elements/ssd:System", NS) is not None:
        raise SSDError(f"{path}: nested systems are not supported; flatten the system")
    for c in system_el.findall("ssd:Elements/ssd:Component", NS):
        name = c.get("name")
        comp = Component(name=name, source=c.get("source"), line=c.sourceline)
        if name in sd.components:
            raise SSDError(f"{path}:{c.sourceline}: component {name!r} defined twice")
        for con in c.findall("ssd:Connectors/ssd:Connector", NS):
            ctype, unit = "Real", None
            for t in TYPES:
                tel = con.find(f"ssc:{t}", NS)
                if tel is not None:
                    ctype, unit = t, tel.get("unit")
            comp.connectors[con.get("name")] = Connector(con.get("name"), con.get("kind"), ctype, unit,
                                                        con.sourceline)
        for pb in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if pb.get("source"):
                ssv = _ssv_tree(path, pb.get("source"), f"{path}:{pb.sourceline}")
                _read_parameters(comp, ssv.findall("ssv:Parameters/ssv:Parameter", NS),
                                 f"{path} -> {pb.get('source')}", pb.get("prefix", ""))
            _read_parameters(comp, pb.findall("ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/"
                                              "ssv:Parameter", NS), str(path), pb.get("prefix", ""))
        sd.components[name] = comp
    for con in system_el.findall("ssd:Connections/ssd:Connection", NS):
        cn = Connection(con.get("startElement"), con.get("startConnector"),
                        con.get("endElement"), con.get("endConnector"), line=con.sourceline)
        lt = con.find("ssc:LinearTransformation", NS)
        if lt is not None:
            cn.factor = float(lt.get("factor", 1.0))
            cn.offset = float(lt.get("offset", 0.0))
        for el, what in ((cn.start_element, "startElement"), (cn.end_element, "endElement")):
            if not el:
                raise SSDError(f"{path}:{con.sourceline}: connections to the system's own connectors "
                               f"are not supported ({what} missing)")
            if el not in sd.components:
                raise SSDError(f"{path}:{con.sourceline}: connection {cn.label()}: no component {el!r} "
                               f"(components: {', '.join(sd.components)})")
        sd.connections.append(cn)
    return sd


# ----------------------------------------------------------------------------- writing
def write_ssd(path: Path, name: str, components: list[dict], connections: list[tuple],
              stop_time: float | None = None, units: dict[str, dict] | None = None) -> None:
    """Write an SSD.

    components: dicts with ``name``, ``source``, ``connectors`` [(name, kind, type, unit)],
    ``parameters`` [(name, type, value)].
    connections: (startElement, startConnector, endElement, endConnector).
    """
    S, C, V = (f"{{{NS[k]}}}" for k in ("ssd", "ssc", "ssv"))
    root = etree.Element(S + "SystemStructureDescription", nsmap=NS, version="1.0", name=name)
    system = etree.SubElement(root, S + "System", name=name)
    elements = etree.SubElement(system, S + "Elements")
    for comp in components:
        ce = etree.SubElement(elements, S + "Component", name=comp["name"],
                              type="application/x-fmu-sharedlibrary", source=comp["source"])
        cons = etree.SubElement(ce, S + "Connectors") if comp["connectors"] else None
        for cname, kind, ctype, unit in comp["connectors"]:
            ke = etree.SubElement(cons, S + "Connector", name=cname, kind=kind)
            te = etree.SubElement(ke, C + ctype)
            if unit and ctype == "Real":
                te.set("unit", unit)
        if comp.get("ssv"):          # parameters in an external file (write_ssv)
            pbs = etree.SubElement(ce, S + "ParameterBindings")
            etree.SubElement(pbs, S + "ParameterBinding", type="application/x-ssp-parameter-set",
                             source=comp["ssv"])
        elif comp.get("parameters"):
            pbs = etree.SubElement(ce, S + "ParameterBindings")
            pb = etree.SubElement(pbs, S + "ParameterBinding")
            pv = etree.SubElement(pb, S + "ParameterValues")
            ps = etree.SubElement(pv, V + "ParameterSet", version="1.0", name=f"{comp['name']}_parameters")
            _write_parameters(etree.SubElement(ps, V + "Parameters"), comp["parameters"])
    conns = etree.SubElement(system, S + "Connections") if connections else None
    for a, b, c, d in connections:
        etree.SubElement(conns, S + "Connection", startElement=a, startConnector=b,
                         endElement=c, endConnector=d)
    if units:
        ue = etree.SubElement(root, S + "Units")
        for uname, exps in units.items():
            u = etree.SubElement(ue, C + "Unit", name=uname)
            etree.SubElement(u, C + "BaseUnit", {k: str(v) for k, v in exps.items()})
    if stop_time is not None:
        etree.SubElement(root, S + "DefaultExperiment", startTime="0.0", stopTime=repr(float(stop_time)))
    tmp = path.with_suffix(path.suffix + ".tmp")
    etree.ElementTree(root).write(str(tmp), pretty_print=True, xml_declaration=True, encoding="UTF-8")
    os.replace(tmp, path)


def _write_parameters(parent, parameters) -> None:
    V = f"{{{NS['ssv']}}}"
    for pname, ptype, value in parameters:
        pe = etree.SubElement(parent, V + "Parameter", name=pname)
        if ptype == "Boolean":
            value = "true" if value else "false"
        elif ptype == "Real":
            value = repr(float(value))
        etree.SubElement(pe, V + ptype, value=str(value))


def write_ssv(path: Path, name: str, parameters: list[tuple]) -> None:
    """An SSP 1.0 parameter values file (.ssv): ``parameters`` [(name, type, value)]."""
    V = f"{{{NS['ssv']}}}"
    root = etree.Element(V + "ParameterSet", nsmap={"ssv": NS["ssv"]}, version="1.0", name=name)
    _write_parameters(etree.SubElement(root, V + "Parameters"), parameters)
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True, encoding="UTF-8")


def pack_ssp(ssd_path: Path, fmus: dict[str, Path], out: Path) -> Path:
    """Pack an SSD and its FMUs as a standard .ssp archive (SystemStructure.ssd + resources/)."""
    sd = read_ssd(ssd_path)
    tmp = out.with_suffix(out.suffix + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(ssd_path, "SystemStructure.ssd")
        written = set()
        for comp in sd.components.values():
            src = comp.source
            if src in written:
                continue
            model = Path(src).stem
            if model not in fmus:
                raise SSDError(f"{ssd_path}: component {comp.name} needs {src}, which is not built")
            zf.write(fmus[model], src)
            written.add(src)
    os.replace(tmp, out)
    return out
