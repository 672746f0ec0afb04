"""Our systems in third-party tools: export a scenario as a standard .ssp, run it in libcosim and ECOS.

(command line: ``python -m quadrotor_cosim.system.interop export|libcosim|ecos ...``, system/interop.py)

``export_ssp`` writes a self-contained SSP 1.0 archive: ``SystemStructure.ssd`` with the scenario's
parameters (SSD bindings, scenario overrides and seed) as inline ParameterBindings, FMU swaps
applied, mapped connections as ``ssc:LinearTransformation``, and every FMU under ``resources/``.
What importers need beyond SSP 1.0 itself (docs/interoperability.md):

* the step size as the OSP annotation in ``ssd:DefaultExperiment``
  (``osp:Algorithm/osp:FixedStepAlgorithm baseStepSize``, the ``osp`` namespace declared on the root
  element, where libcosim looks for it), so libcosim runs it with no step-size argument;
* ONE parameter set: every component's inline ``ssv:ParameterSet`` carries the same name
  (``parameter_set_name``), because ECOS groups the sets of all components by name and applies
  one name per ``init()``. libcosim and OMSimulator apply inline bindings whatever their name.

``configure`` (a callable, optional) may hand, per component, another FMU file to pack instead of
the resolved one: the project's configured native FMUs (system/interop.py), whose start values
are the scenario's parameter values, so that importers that apply no parameter set (ECOS's
default ``init()``, fmpy's ``simulate_ssp``) run the scenario too. The SSD keeps the parameter
set either way.

``run_libcosim`` loads that archive with libcosim (the Open Simulation Platform's engine, PyPI
``libcosimpy``; fixed-step parallel Jacobi), records every connected output after each step with a
last-value observer and writes ``results.csv`` in the same layout as ``system/run.py``.
``run_ecos`` runs it in ECOS (PyPI ``ecospy``) in a subprocess (a native crash cannot take the
caller down). ``compare_with_master`` also runs our master with ``algorithm = jacobi`` on the same
scenario and reports the largest relative difference per variable.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Callable, Optional

from .checks import ParameterSetting, check_parameters
from .configuration import ComponentConfig
from .description import FmuDescription
from .scenario import Scenario, resolve
from .ssp import write_ssd, write_ssv

OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"   # notes: libcosim's SSP parser
OSP_ANNOTATION = "com.opensimulationplatform"


def parameter_set_name(sc: Scenario) -> str:
    """The one parameter set of an exported scenario: the scenario's name."""
    return sc.name


Configure = Callable[[ComponentConfig, FmuDescription, list[ParameterSetting]], Optional[Path]]


def export_ssp(sc: Scenario, out: Path, ssv: bool = False, configure: Optional[Configure] = None) -> Path:
    """Write the scenario's system as a self-contained .ssp archive; returns its path.
    ``ssv``: each component's parameters in resources/<component>.ssv (a ParameterBinding
    ``source``, what fmpy's simulate_ssp and other SSP tools read) instead of inline.
    ``configure(component, description, checked parameters)``: an FMU file to pack for that
    component instead of its own, or None (see the module docstring)."""
    r = resolve(sc)
    configs, links = r.components, r.links
    comps = []
    packed: dict[str, Path] = {}   # archive name -> file
    for cfg in configs:
        desc = r.descriptions[cfg.name]
        md = desc.md
        model = md.modelName
        # checked values in FMU names and units; an Enumeration as its integer
        settings = check_parameters(desc, cfg)
        file = Path(cfg.fmu)
        if configure is not None:
            file = configure(cfg, desc, settings) or file
        src = f"resources/{Path(cfg.fmu).name}"
        if packed.get(src, file) != file:   # another file under that name: the component's own
            src = f"resources/{cfg.name}_{Path(cfg.fmu).name}"
        packed[src] = file
        used = {ln.src_var for ln in links if ln.src == cfg.name} | {ln.dst_var for ln in links if ln.dst == cfg.name}
        cons = [(v.name, v.causality, v.type, v.unit) for v in md.modelVariables
                if v.causality in ("input", "output") and v.name in used]
        params = [(p.name, p.kind, p.value) for p in settings]
        comps.append({"name": cfg.name, "source": src, "connectors": cons, "parameters": params,
                      "model": model, "ssv": f"resources/{cfg.name}.ssv" if ssv and params else None})
    tmp = Path(tempfile.mkdtemp(prefix="qcosim_ssp_"))
    try:
        ssd = tmp / "SystemStructure.ssd"
        write_ssd(ssd, sc.name, comps, [(ln.src, ln.src_var, ln.dst, ln.dst_var) for ln in links],
                  stop_time=sc.stop_time)
        _complete_ssd(ssd, links, sc.step, parameter_set_name(sc))
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(out.name + ".part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(ssd, "SystemStructure.ssd")
            for comp in comps:
                if comp["ssv"]:
                    write_ssv(tmp / f"{comp['name']}.ssv", parameter_set_name(sc), comp["parameters"])
                    zf.write(tmp / f"{comp['name']}.ssv", comp["ssv"])
            for src, file in packed.items():
                zf.write(file, src)
        part.replace(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _complete_ssd(ssd: Path, links, step: float, set_name: str) -> None:
    """Linear transformations, one parameter set name, the OSP step-size annotation."""
    from lxml import etree

    from .ssp import NS
    tree = etree.parse(str(ssd))
    old = tree.getroot()
    # the osp prefix must be declared on the root element (libcosim matches prefixed tag names)
    root = etree.Element(old.tag, nsmap={**old.nsmap, "osp": OSP_NS}, attrib=dict(old.attrib))
    root.extend(list(old))
    for el, ln in zip(root.iterfind(".//ssd:Connection", NS), links):
        if ln.factor != 1.0 or ln.offset != 0.0:
            etree.SubElement(el, f"{{{NS['ssc']}}}LinearTransformation",
                             factor=repr(ln.factor), offset=repr(ln.offset))
    for ps in root.iterfind(".//ssv:ParameterSet", NS):
        ps.set("name", set_name)
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        de = etree.SubElement(root, f"{{{NS['ssd']}}}DefaultExperiment", startTime="0.0")
    anns = etree.SubElement(de, f"{{{NS['ssd']}}}Annotations")
    ann = etree.SubElement(anns, f"{{{NS['ssc']}}}Annotation", type=OSP_ANNOTATION)
    alg = etree.SubElement(ann, f"{{{OSP_NS}}}Algorithm")
    etree.SubElement(alg, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=repr(float(step)))
    etree.ElementTree(root).write(str(ssd), pretty_print=True, xml_declaration=True, encoding="UTF-8")


def run_libcosim(ssp: Path, stop_time: float, record: list[tuple[str, str]], step: float = 0.01,
                 pass_step: bool = False):
    """Run an .ssp in libcosim; returns rows [t, values...] after each step (t_1 .. t_N).

    The step size comes from the archive's OSP annotation; ``pass_step`` hands it to
    ``from_ssp_file`` as well (archives without the annotation need it)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(step * 1e9))
    n = int(round(stop_time / step))
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns) if pass_step else \
        CosimExecution.from_ssp_file(str(ssp))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {}
    refs = {}
    for info in ex.slave_infos():
        name = info.name.decode()
        index[name] = info.index
        refs[name] = {v.name.decode(): v.reference for v in ex.slave_variables(info.index)}
    plan = []  # (slave index, value reference) in record order
    for comp, var in record:
        plan.append((index[comp], refs[comp][var]))
    by_slave: dict[int, list[int]] = {}
    for si, vr in plan:
        by_slave.setdefault(si, []).append(vr)
    rows = []
    for k in range(1, n + 1):
        if not ex.step(1):
            raise RuntimeError(f"libcosim: step {k} (t = {k * step:g} s) failed")
        vals = {si: obs.last_real_values(si, vrs) for si, vrs in by_slave.items()}
        pos = {si: 0 for si in by_slave}
        row = [k * step_ns / 1e9]
        for si, _ in plan:
            row.append(vals[si][pos[si]])
            pos[si] += 1
        rows.append(row)
    del obs
    del ex
    return rows


def _master_rows(sc: Scenario, stop: float):
    """Our master's Jacobi run: (master, rows t_1 .. t_N) (third-party observers have no t_0 row)."""
    import numpy as np
    master = resolve(sc).master(algorithm="jacobi")
    ours = []
    master.run(stop, ours.append)
    return master, np.array(ours)[1:]


def _relative(master, ours, theirs):
    """Their rows into the recorded columns' units; max relative difference per column."""
    import numpy as np
    for j, p in enumerate(master.probes, start=1):
        theirs[:, j] = theirs[:, j] * p.factor + p.offset
    scale = np.maximum(np.max(np.abs(ours[:, 1:]), axis=0), 1e-300)
    return np.max(np.abs(ours[:, 1:] - theirs[:, 1:]), axis=0) / scale


def compare_with_master(sc: Scenario, stop_time: float | None = None, pass_step: bool = False,
                        configure: Optional[Configure] = None):
    """libcosim against our master's Jacobi run: (columns, max relative difference per column,
    our rows, libcosim's rows). libcosim takes the step size from the archive unless ``pass_step``;
    ``configure`` as in export_ssp."""
    import numpy as np
    stop = stop_time or sc.stop_time
    master, ours = _master_rows(sc, stop)
    with tempfile.TemporaryDirectory(prefix="qcosim_lc_") as tmp:
        ssp = export_ssp(sc, Path(tmp) / f"{sc.name}.ssp", configure=configure)
        theirs = np.array(run_libcosim(ssp, stop, [(p.component, p.variable) for p in master.probes],
                                       sc.step, pass_step=pass_step))
    assert np.array_equal(ours[:, 0], theirs[:, 0]), "time grids differ"
    return master.record_names, _relative(master, ours, theirs), ours, theirs


# ----------------------------------------------------------------------------- ECOS
# Runs in a subprocess: argv[1] = JSON job. Rows after each step: [ECOS time, values...].
_ECOS_DRIVER = r"""
import json, os, sys
import numpy as np
job = json.loads(sys.argv[1])
from ecospy import EcosSimulation
sim = EcosSimulation(ssp_path=job["ssp"], step_size=job["step"])
if job["parameter_set"] is None:
    sim.init()
else:
    sim.init(parameter_set=job["parameter_set"])
ids = job["record"]
get = sim.get_real
rows = []
for k in range(job["steps"]):
    sim.step(1)
    rows.append([sim.get_time(), *[get(i) for i in ids]])
np.save(job["out"], np.array(rows))
sys.stdout.flush()
os._exit(0)   # FMU libraries' exit-time finalisers (docs/reliability.md)
"""


def ecos_environment() -> dict:
    """The environment ECOS needs: libtbb.so.12 from the ``tbb`` wheel in this Python's ``lib``."""
    libs = [Path(sys.prefix) / "lib"] + [Path(p).parents[2] / "lib" for p in sys.path
                                           if p.endswith("site-packages") and len(Path(p).parents) > 2]
    found = [str(d) for d in dict.fromkeys(libs) if (d / "libtbb.so.12").exists()] or [str(libs[0])]
    old = os.environ.get("LD_LIBRARY_PATH", "")
    return dict(os.environ, LD_LIBRARY_PATH=os.pathsep.join(found) + (os.pathsep + old if old else ""))


def run_ecos(ssp: Path, stop_time: float, record: list[tuple[str, str]], step: float = 0.01,
             parameter_set: str | None = None, timeout: float = 900):
    """Run an .ssp in ECOS (``ecospy``) in a subprocess; rows [t, values...] after each step.

    ``parameter_set``: the name given to ``init()``; None is ECOS's default ``init()``, which
    applies no parameter set (ECOS 0.7.2, see docs/interoperability.md)."""
    import numpy as np
    n = int(round(stop_time / step))
    with tempfile.TemporaryDirectory(prefix="qcosim_ecos_") as tmp:
        out = Path(tmp) / "rows.npy"
        job = {"ssp": str(ssp), "step": step, "steps": n, "parameter_set": parameter_set,
               "record": [f"{c}::{v}" for c, v in record], "out": str(out)}
        res = subprocess.run([sys.executable, "-c", _ECOS_DRIVER, json.dumps(job)],
                             capture_output=True, text=True, timeout=timeout, env=ecos_environment())
        if res.returncode != 0 or not out.is_file():
            raise RuntimeError(f"ECOS run of {Path(ssp).name} failed (exit {res.returncode}): "
                               f"{res.stderr.strip()[-2000:]}")
        return np.load(out)


def ecos_unapplied(sc: Scenario, configured=()) -> list[str]:
    """Parameters ECOS 0.7.2 cannot apply: Enumeration values other than the FMU's start (ECOS
    registers no Enumeration variables and skips them with a warning). Components named in
    ``configured`` are exported as FMUs whose starts are the scenario's values: none of theirs."""
    r = resolve(sc)
    out = []
    for cfg in r.components:
        if cfg.name in configured:
            continue
        d = r.descriptions[cfg.name]
        for p in check_parameters(d, cfg):
            v = d.vars[p.name]
            if v.type == "Enumeration" and str(p.value) != str(v.start) and \
                    d.enumeration_items(v).get(str(v.start)) != p.value:
                out.append(f"{cfg.name}.{p.name}")
    return out


def compare_ecos_with_master(sc: Scenario, stop_time: float | None = None,
                             parameter_set: str | None = "scenario", configure: Optional[Configure] = None):
    """ECOS against our master's Jacobi run.

    Returns (columns, max relative difference per column, feedthrough column names, our rows,
    ECOS's rows, max |t_ECOS - t_k|). ``parameter_set="scenario"`` initialises ECOS with the
    archive's one set; None is ECOS's default ``init()``; ``configure`` as in export_ssp.

    ECOS reads its outputs after each step's exchange, so an output that depends directly on an
    input is recomputed from the inputs just set: for a stateless component that is the value
    our master records one step later; for a stateful one the value mixes the new inputs with
    the state and has no counterpart in our table (the same holds for fmpy's container,
    docs/interoperability.md). The differences of feedthrough
    columns are therefore given with ECOS's rows shifted one step (row k against our row k+1)
    and are listed apart; every other column is compared row by row."""
    import numpy as np
    stop = stop_time or sc.stop_time
    master, ours = _master_rows(sc, stop)
    name = parameter_set_name(sc) if parameter_set == "scenario" else parameter_set
    with tempfile.TemporaryDirectory(prefix="qcosim_ecos_") as tmp:
        ssp = export_ssp(sc, Path(tmp) / f"{sc.name}.ssp", configure=configure)
        theirs = run_ecos(ssp, stop, [(p.component, p.variable) for p in master.probes], sc.step, name)
    assert theirs.shape == ours.shape, (theirs.shape, ours.shape)
    t_err = float(np.max(np.abs(theirs[:, 0] - ours[:, 0])))
    theirs[:, 0] = ours[:, 0]
    ft = [j for j, p in enumerate(master.probes, start=1)
          if master.descriptions[p.component].is_feedthrough_output(p.variable)]
    rel = _relative(master, ours, theirs.copy())
    if ft:
        shifted = _relative(master, ours[1:], theirs[:-1].copy())
        rel[[j - 1 for j in ft]] = shifted[[j - 1 for j in ft]]
    return master.record_names, rel, [master.record_names[j - 1] for j in ft], ours, theirs, t_err
