"""What an FMU, an SSP archive, an SSD or a scenario holds: variables, parameters, connections.

examples:
    quadrotor-cosim inspect hover                       # a shipped scenario: components, parameters, connections
    quadrotor-cosim inspect default --component filter  # ... and one component's FMU variables
    quadrotor-cosim export hover hover.ssp
    quadrotor-cosim inspect hover.ssp                   # the SSD inside: components, connectors, bindings
    quadrotor-cosim inspect hover.ssp --json            # the same as one JSON document
    quadrotor-cosim build Quadrotor --out fmus
    quadrotor-cosim inspect fmus/Quadrotor.fmu --causality parameter
    quadrotor-cosim inspect fmus/Quadrotor.fmu --variables 'rotor_speed_*' --json

An FMU (a .fmu, an unpacked folder or its modelDescription.xml): FMI version, model name and
identifier, GUID, generation tool, platforms, default experiment, and every variable with its
causality, variability, type, unit, start, range and description (Enumerations with their
items). An SSD (a .ssd, an .ssp, an unpacked SSP folder): its components with their sources,
connectors and parameter bindings, its connections and default experiment. A scenario (a
shipped name or a .toml): the resolved system, each component's FMU, every parameter it sets
(with its unit), the connections with their transformations, the recorded outputs, the time
settings. FMPy's ``fmpy info`` and cosim's ``inspect`` do this for one FMU.
Exit status 0; 2 for a file that is none of these (naming it and what was expected).
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import zipfile
from pathlib import Path

from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.engine import ConfigurationError, cli


def _platforms(path: Path) -> list[str]:
    names = []
    if path.is_dir():
        names = [p.relative_to(path).as_posix() for p in (path / "binaries").glob("*/*") if p.is_file()]
    elif zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as zf:
            names = [n for n in zf.namelist() if n.startswith("binaries/") and not n.endswith("/")]
    return sorted({n.split("/")[1] for n in names if n.count("/") >= 2})


def _value(x):
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    return str(x)


def fmu_info(path: Path) -> dict:
    """The modelDescription of an FMU (archive, folder or XML file) as a table of facts."""
    from fmpy import read_model_description
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as e:   # fmpy raises plain Exceptions on bad input
        raise ConfigurationError(f"{path}: cannot read a modelDescription ({e})") from None
    de = md.defaultExperiment
    units = {u.name: ({k: getattr(u.baseUnit, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad",
                                                          "factor", "offset") if getattr(u.baseUnit, k, None)}
                      if u.baseUnit is not None else {}) for u in md.unitDefinitions}
    variables = []
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        row = {"name": v.name, "causality": v.causality, "variability": v.variability, "type": v.type,
               "unit": unit or "", "start": _value(v.start), "min": _value(v.min), "max": _value(v.max),
               "description": v.description or "", "value_reference": v.valueReference}
        if v.type == "Enumeration" and v.declaredType is not None:
            row["items"] = {it.name: int(it.value) for it in v.declaredType.items}
        variables.append(row)
    cs = md.coSimulation
    return {"kind": "fmu", "file": str(path), "fmi_version": md.fmiVersion, "model_name": md.modelName,
            "model_identifier": cs.modelIdentifier if cs else None,
            "interfaces": [k for k, x in (("co-simulation", cs), ("model exchange", md.modelExchange)) if x],
            "guid": md.guid, "generation_tool": md.generationTool, "description": md.description or "",
            "needs_execution_tool": bool(getattr(cs, "needsExecutionTool", False)) if cs else False,
            "platforms": _platforms(path),
            "default_experiment": {k: getattr(de, k) for k in ("startTime", "stopTime", "stepSize", "tolerance")
                                   if de is not None and getattr(de, k) is not None},
            "units": units, "variables": variables}


def ssd_info(path: Path) -> dict:
    """An SSD file, an .ssp archive or an unpacked SSP folder."""
    from quadrotor_cosim.system.engine.ssp import SSDError, read_ssd
    ssd = path / "SystemStructure.ssd" if path.is_dir() else path
    try:
        sd = read_ssd(ssd)
    except SSDError as e:
        raise ConfigurationError(str(e)) from None
    comps = []
    for name, c in sd.components.items():
        comps.append({"name": name, "source": c.source,
                      "connectors": [{"name": k.name, "kind": k.kind, "type": k.type, "unit": k.unit or ""}
                                     for k in c.connectors.values()],
                      "parameters": {k: _value(v) for k, v in c.parameters.items()}})
    conns = [{"from": f"{cn.start_element}.{cn.start_connector}", "to": f"{cn.end_element}.{cn.end_connector}",
              "factor": cn.factor, "offset": cn.offset} for cn in sd.connections]
    return {"kind": "ssp" if path.suffix == ".ssp" else "ssd", "file": str(path), "system": sd.name,
            "default_experiment": {"startTime": sd.start_time, "stopTime": sd.stop_time},
            "components": comps, "connections": conns}


def scenario_info(path: Path, component: str | None = None) -> dict:
    from quadrotor_cosim.system.project import load_scenario, resolve
    sc = load_scenario(path)
    r = resolve(sc)
    comps, params = [], []
    for cfg in r.components:
        d = r.descriptions[cfg.name]
        comps.append({"name": cfg.name, "fmu": str(cfg.fmu), "model": d.md.modelName, "fmi_version": d.fmi_version})
        for p in r.settings.get(cfg.name, []):
            v = d.vars[p.name]
            value = p.value
            if v.type == "Enumeration":
                value = {i: n for n, i in d.enumeration_items(v).items()}.get(p.value, p.value)
            params.append({"name": f"{cfg.name}.{p.name}", "value": _value(value), "type": v.type,
                           "unit": d.unit(v) or "", "start": _value(v.start)})
    master = r.master()
    out = {"kind": "scenario", "file": str(sc.path), "description": sc.description, "ssd": str(sc.ssd_path),
           "start_time": sc.start_time, "stop_time": sc.stop_time, "step": sc.step, "algorithm": sc.algorithm,
           "order": master.order, "seed": sc.seed, "components": comps, "parameters": params,
           "connections": [{"from": f"{ln.src}.{ln.src_var}", "to": f"{ln.dst}.{ln.dst_var}",
                            "factor": ln.factor, "offset": ln.offset} for ln in r.links],
           "outputs": master.record_names}
    if component is not None:
        if component not in r.descriptions:
            raise ConfigurationError(f"--component {component!r}: no such component in {sc.name} "
                                     f"(components: {', '.join(r.descriptions)})")
        out["component"] = fmu_info(Path(r.descriptions[component].path))
    return out


def info(target: str, component: str | None = None) -> dict:
    """The facts of ``target`` by what it is (inputs.kind_of tells them apart by content)."""
    from quadrotor_cosim.system.engine.inputs import kind_of
    from quadrotor_cosim.system.project import shipped_path
    p = Path(target)
    if not p.exists():
        p = shipped_path("scenario", target)
    kind = kind_of(p)
    if kind in ("fmu", "fmu-folder"):
        return fmu_info(p if kind == "fmu" or p.is_dir() or p.name == "modelDescription.xml" else p.parent)
    if kind in ("ssp", "ssd"):
        return ssd_info(p)
    return scenario_info(p, component)


def _filter(variables: list[dict], causality, patterns) -> list[dict]:
    out = [v for v in variables if not causality or v["causality"] in causality]
    if patterns:
        out = [v for v in out if any(fnmatch.fnmatchcase(v["name"], pat) for pat in patterns)]
    return out


def _table(rows: list[list], header: list[str]) -> str:
    cells = [header] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [min(max(len(r[j]) for r in cells), 48) for j in range(len(header))]
    lines = []
    for i, r in enumerate(cells):
        lines.append("  ".join(c[:w].ljust(w) for c, w in zip(r, widths)).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _variables_table(variables: list[dict]) -> str:
    return _table([[v["name"], v["causality"], v["variability"], v["type"], v["unit"],
                    v["start"] if "items" not in v else f"{v['start']} ({'|'.join(v['items'])})",
                    "" if v["min"] is None and v["max"] is None else f"[{v['min'] or ''}, {v['max'] or ''}]",
                    v["description"]] for v in variables],
                  ["name", "causality", "variability", "type", "unit", "start", "range", "description"])


def text(d: dict) -> str:
    if d["kind"] == "fmu":
        de = ", ".join(f"{k} {v}" for k, v in d["default_experiment"].items()) or "none"
        head = [f"{d['file']}: FMI {d['fmi_version']} {', '.join(d['interfaces'])} FMU",
                f"  model {d['model_name']} (identifier {d['model_identifier']}), GUID {d['guid']}",
                f"  generated by {d['generation_tool'] or '?'}; platforms: {', '.join(d['platforms']) or 'none'}"
                + ("; needs an execution tool (Python)" if d["needs_execution_tool"] else ""),
                f"  default experiment: {de}", f"  {len(d['variables'])} variables:"]
        return "\n".join(head) + "\n" + _variables_table(d["variables"])
    if d["kind"] in ("ssd", "ssp"):
        lines = [f"{d['file']}: SSP system {d['system']!r}, default experiment "
                 f"{d['default_experiment']['startTime']} .. {d['default_experiment']['stopTime']} s",
                 _table([[c["name"], c["source"], len(c["connectors"]), len(c["parameters"])] for c in d["components"]],
                        ["component", "source", "connectors", "bound parameters"]), "",
                 _table([[c["name"], k["name"], k["kind"], k["type"], k["unit"]]
                         for c in d["components"] for k in c["connectors"]],
                        ["component", "connector", "kind", "type", "unit"]), "",
                 _table([[c["name"], k, v] for c in d["components"] for k, v in c["parameters"].items()],
                        ["component", "parameter", "value"]), ""]
    else:
        lines = [f"{d['file']}: scenario, {d['description']}",
                 f"  {d['start_time']} .. {d['stop_time']} s at {d['step']} s, {d['algorithm']}, order "
                 f"{' -> '.join(d['order'])}, seed {d['seed']}",
                 _table([[c["name"], c["model"], c["fmi_version"], c["fmu"]] for c in d["components"]],
                        ["component", "model", "FMI", "FMU"]), "",
                 _table([[p["name"], p["value"], p["type"], p["unit"], p["start"]] for p in d["parameters"]],
                        ["parameter", "value", "type", "unit", "FMU start"]), ""]
    lines.append(_table([[c["from"], c["to"], "" if c["factor"] == 1.0 and c["offset"] == 0.0
                          else f"x {c['factor']:g} + {c['offset']:g}"] for c in d["connections"]],
                        ["from", "to", "transformation"]))
    if d["kind"] == "scenario":
        lines.append(f"\nrecorded outputs ({len(d['outputs'])}): {', '.join(d['outputs'])}")
        if "component" in d:
            lines.append("\n" + text(d["component"]))
    return "\n".join(lines)


def main(argv=None) -> int:
    return cli.guarded(_main, argv)


def _main(argv) -> int:
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} inspect", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", help="an .fmu (or unpacked folder), an .ssp, an .ssd, a scenario .toml or a shipped scenario's name")
    ap.add_argument("--json", action="store_true", help="one JSON document instead of tables")
    ap.add_argument("--component", metavar="NAME", help="a scenario's: also this component's FMU variables")
    ap.add_argument("--causality", action="append", choices=("parameter", "calculatedParameter", "input", "output",
                                                             "local", "independent", "structuralParameter"),
                    help="only variables of this causality (repeatable)")
    ap.add_argument("--variables", action="append", metavar="PATTERN", help="only variables matching (repeatable)")
    args = ap.parse_args(argv)
    d = info(args.file, args.component)
    for fmu in [d] + ([d["component"]] if "component" in d else []):
        if fmu.get("kind") == "fmu":
            fmu["variables"] = _filter(fmu["variables"], args.causality, args.variables)
    print(json.dumps(d, indent=2, default=str) if args.json else text(d))
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    exit_process(main())
