"""Pack a subsystem of a scenario as one FMI 2.0 co-simulation FMU with fmpy's container FMU.

``build_container`` packs components and their links as one container FMU; ``split`` cuts a
subsystem out of a system (its inputs and outputs are the links that cross the cut);
``build_closed_loop`` packs a whole scenario (no inputs, every connected output as
``component.variable``). The command ``python -m quadrotor_cosim.system.containers`` builds the project's
containers (the application's, under system/).

fmpy 0.3.32's container (``fmpy.container_fmu``, a Rust binary ``container_fmu.so`` shipped in
the wheel) does, per its source (CATIA-Systems/FMPy ``native/container-fmu``):

* ``fmi2Instantiate``: instantiates every component in list order, then writes every container
  variable's ``start`` into the components it maps to (that is how the SSD's and scenario's
  parameter values reach the components; ``fmi2Reset`` writes them again);
* ``fmi2EnterInitializationMode``: ``setupExperiment`` + ``enterInitializationMode`` on each;
* ``fmi2ExitInitializationMode``: *one* pass over the connections in list order (get source,
  set destination at once), then ``exitInitializationMode`` on each;
* ``fmi2DoStep(t, h)``: internal fixed steps of ``fixedStepSize``: every component steps (from
  the container's own clock, ``time += fixedStepSize``), then one pass over the connections in
  list order. It reads no ModelStructure: direct feedthrough is neither detected nor refused.

Because each connection's value is set at once and our FMUs compute feedthrough outputs from
their current inputs, the *list order* of the connections decides the algorithm:

* ``gauss-seidel``: connections from outputs that depend on no input first, then by the source's
  position in the feedthrough order. After the steps the pass resolves a feedthrough chain
  A -> B -> C at t_k+1, exactly as our master's default algorithm; the pass at initialisation
  gives the same consistent t_0 values as the master's.
* ``jacobi``: the reverse (an output is read before that component's inputs are refreshed), so
  every component steps on values from the previous step, as our master's ``jacobi``; but the
  single pass at initialisation then leaves the feedthrough chain inconsistent at t_0 (our
  master iterates initial values like libcosim). See docs/interoperability.md for the numbers.

Connections with a linear transformation (scenario mappings) cannot be expressed in the
container and are refused.
"""
from __future__ import annotations

import json
import shutil
import tempfile
import uuid
from pathlib import Path

from .checks import check_links, check_names, check_parameters
from .configuration import ComponentConfig, Link
from .description import FmuDescription, describe
from .errors import ConfigurationError
from .graph import schedule
from .timebase import TimeBase

EXCHANGES = ("gauss-seidel", "jacobi")
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32"}


def _literal(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def connection_order(descs: dict[str, FmuDescription], order: list[str], links: list[Link],
                     exchange: str) -> list[Link]:
    """Internal links in the order the container's single exchange pass must visit them."""
    if exchange not in EXCHANGES:
        raise ConfigurationError(f"exchange {exchange!r} is not one of {', '.join(EXCHANGES)}")
    pos = {n: i for i, n in enumerate(order)}
    n = len(pos)

    def rank(ln: Link):
        ft = bool(descs[ln.src].feedthrough.get(ln.src_var))
        if exchange == "gauss-seidel":
            return -1 if not ft else pos[ln.src]
        return n if not ft else n - 1 - pos[ln.src]

    return sorted(links, key=rank)  # stable: SSD order within a rank


def build_container(name: str, configs: list[ComponentConfig], links: list[Link], out: Path,
                    inputs: list[tuple[str, str, str]] = (), outputs: list[tuple[str, str, str]] = (),
                    step: float = 0.01, stop_time: float | None = None, exchange: str = "gauss-seidel",
                    description: str = "") -> Path:
    """Write ``out`` (an .fmu): ``configs`` connected by ``links`` inside one container FMU.

    inputs / outputs: (container variable name, component, component variable).
    Every parameter in ``cfg.parameters`` becomes a container parameter ``component.name``
    whose start value the container writes into the component at instantiation.
    """
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (CoSimulation, DefaultExperiment, ModelDescription,
                                         ModelVariable, Unknown)

    for ln in links:
        if ln.factor != 1.0 or ln.offset != 0.0:
            raise ConfigurationError(f"container {name}: connection {ln.label} has a linear "
                                     "transformation; fmpy's container cannot apply it")
    # the master's checks and its order, without a master
    TimeBase(step)                                   # a positive, finite step
    check_names(configs)
    descs = {c.name: describe(Path(c.fmu), f"container {name}: component {c.name}") for c in configs}
    check_links(descs, links)
    settings = {c.name: check_parameters(descs[c.name], c) for c in configs}
    order = schedule(descs, links)
    mds = {c.name: descs[c.name].md for c in configs}
    comps = {c.name: Component(name=c.name, filename=Path(c.fmu), modelDescription=mds[c.name])
             for c in configs}
    var = {c.name: descs[c.name].vars for c in configs}

    model_vars = [ModelVariable(name="time", type="Real", causality="independent",
                                variability="continuous", description="simulation time",
                                canHandleMultipleSetPerTimeInstant=False)]
    mappings: dict = {}
    units: dict[str, object] = {}

    def add(mv, targets):
        model_vars.append(mv)
        mappings[mv] = targets
        u = mv.unit
        if u and u not in units:
            for c, v in targets:
                for ud in mds[c.name].unitDefinitions:
                    if ud.name == u:
                        units[u] = ud
        return mv

    def unit_of(v):
        return v.unit or (v.declaredType.unit if v.declaredType else None)

    # parameters (SSD bindings, scenario values, seed) as container parameters with start values
    params = []
    for cfg in configs:
        for p in settings[cfg.name]:   # checked; an Enumeration as its item's integer
            v, ptype, value, pname = var[cfg.name][p.name], p.kind, p.value, p.name
            mv = ModelVariable(name=f"{cfg.name}.{pname}", type=ptype, causality="parameter", canHandleMultipleSetPerTimeInstant=False,
                               variability="fixed", initial="exact", start=_literal(value),
                               unit=unit_of(v) if ptype == "Real" else None,
                               description=f"{cfg.name}: {v.description or pname}")
            params.append(add(mv, [(comps[cfg.name], v)]))
    in_vars = {}
    for cname, comp, vname in inputs:
        v = var[comp][vname]
        start = v.start if v.start is not None else "0.0"
        mv = ModelVariable(name=cname, type=v.type, causality="input", variability=v.variability, canHandleMultipleSetPerTimeInstant=False,
                           start=_literal(float(start)) if v.type == "Real" else start,
                           unit=unit_of(v), description=v.description)
        in_vars[(comp, vname)] = add(mv, [(comps[comp], v)])
    out_vars = []
    for cname, comp, vname in outputs:
        v = var[comp][vname]
        mv = ModelVariable(name=cname, type=v.type, causality="output", variability=v.variability, canHandleMultipleSetPerTimeInstant=False,
                           initial="calculated", unit=unit_of(v),
                           description=f"{comp}.{vname}: {v.description or ''}".rstrip(": "))
        out_vars.append((add(mv, [(comps[comp], v)]), comp, vname))

    # ModelStructure: a container output changes with a container input only when both map to
    # the same component and that component declares the feedthrough
    md_outputs, md_initial = [], []
    for mv, comp, vname in out_vars:
        deps = [in_vars[(comp, d)] for d in sorted(descs[comp].feedthrough.get(vname, ()))
                if (comp, d) in in_vars]
        md_outputs.append(Unknown(variable=mv, dependencies=deps,
                                  dependenciesKind=["dependent"] * len(deps) if deps else None))
        ideps = deps + params
        md_initial.append(Unknown(variable=mv, dependencies=ideps,
                                  dependenciesKind=["dependent"] * len(ideps) if ideps else None))

    ordered = connection_order(descs, order, links, exchange)
    def connector(v):
        # fmpy 0.3.32 writes a connection's type verbatim ("Real"), which the container's
        # parser rejects (it expects the FMI 3 names); hand it a copy with the FMI 3 name
        return ModelVariable(name=v.name, valueReference=v.valueReference,
                             type=_FMI3_TYPE.get(v.type, v.type))

    connections = [Connection(comps[ln.src], [connector(var[ln.src][ln.src_var])],
                              comps[ln.dst], [connector(var[ln.dst][ln.dst_var])]) for ln in ordered]
    signature = json.dumps({"name": name, "exchange": exchange, "step": step,
                            "components": [(c.name, Path(c.fmu).name, mds[c.name].guid,
                                            sorted((k, _literal(x)) for k, x in c.parameters.items()))
                                           for c in configs],
                            "connections": [(ln.src, ln.src_var, ln.dst, ln.dst_var) for ln in ordered],
                            "inputs": list(inputs), "outputs": list(outputs)}, sort_keys=True)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "cosim-engine/container/" + signature)) + "}"
    md = ModelDescription(
        fmiVersion="2.0", modelName=name, instantiationToken=guid,
        description=description or f"fmpy container of {', '.join(c.name for c in configs)} "
                                   f"({exchange} exchange, fixed step {step!r} s)",
        generationTool="system.engine.containers (fmpy container_fmu)",
        unitDefinitions=list(units.values()),
        defaultExperiment=DefaultExperiment(startTime="0.0",
                                            stopTime=None if stop_time is None else repr(float(stop_time)),
                                            stepSize=repr(float(step))),
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=float(step),
                                  canHandleVariableCommunicationStepSize=False,
                                  canGetAndSetFMUstate=False, canSerializeFMUstate=False),
        modelVariables=model_vars, outputs=md_outputs, initialUnknowns=md_initial)
    config = Configuration(parallelDoStep=False, modelDescription=md, components=list(comps.values()),
                           connections=connections, variableMappings=mappings)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="qcosim_container_") as tmp:
        unzip = Path(tmp) / "unzip"
        unzip.mkdir()
        part = Path(tmp) / f"{name}.fmu"
        create_container_fmu(config, unzip, part)
        shutil.move(str(part), str(out) + ".part")
    Path(str(out) + ".part").replace(out)
    return out


def split(configs: list[ComponentConfig], links: list[Link], members):
    """(components inside, links inside, inputs, outputs) of the subsystem ``members``: inputs and
    outputs (container name, component, variable) are the links crossing the cut, qualified as
    'component.variable' where a name would repeat."""
    members = list(members)
    unknown = [m for m in members if m not in {c.name for c in configs}]
    if unknown:
        raise ConfigurationError(f"no component(s) {unknown} in the system")
    inside = [c for c in configs if c.name in members]
    internal = [ln for ln in links if ln.src in members and ln.dst in members]
    ins = [(ln.dst_var, ln.dst, ln.dst_var) for ln in links if ln.dst in members and ln.src not in members]
    outs = []
    for ln in links:
        if ln.src in members and ln.dst not in members and (ln.src_var, ln.src, ln.src_var) not in outs:
            outs.append((ln.src_var, ln.src, ln.src_var))
    for what, lst in (("input", ins), ("output", outs)):
        names = [x[0] for x in lst]
        if len(set(names)) != len(names):   # same variable name on two components: qualify
            lst[:] = [(f"{c}.{v}", c, v) for _, c, v in lst]
    return inside, internal, ins, outs


def closed_loop_outputs(links: list[Link]) -> list[tuple[str, str, str]]:
    outs = []
    for ln in links:
        item = (f"{ln.src}.{ln.src_var}", ln.src, ln.src_var)
        if item not in outs:
            outs.append(item)
    return outs


def unmapped(sc, what: str):
    """(components, links) of a scenario whose FMUs need no variable mapping (the container
    cannot apply one)."""
    from .scenario import resolve
    r = resolve(sc)
    for comp, mapping in r.mappings.items():
        if mapping:
            raise ConfigurationError(f"container {what}: component {comp} uses a variable mapping; "
                                     "fmpy's container cannot apply it")
    return r.components, r.links


def build_closed_loop(sc, out: Path, exchange: str | None = None) -> Path:
    """The whole system of a scenario as one container FMU with no inputs."""
    configs, links = unmapped(sc, "ClosedLoop")
    return build_container("ClosedLoop", configs, links, out, outputs=closed_loop_outputs(links),
                           step=sc.step, stop_time=sc.stop_time, exchange=exchange or sc.algorithm,
                           description="Closed loop of " + sc.name + " (all components; no inputs)")
