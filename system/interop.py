"""Our systems in third-party tools: export a scenario as a standard .ssp and run it in libcosim.

    python -m system.interop export SCENARIO.toml OUT.ssp
    python -m system.interop libcosim SCENARIO.toml [--out DIR] [--stop-time T] [--compare]

``export`` writes a self-contained SSP 1.0 archive: ``SystemStructure.ssd`` with the scenario's
parameters (SSD bindings, scenario overrides and seed) as inline ParameterBindings, FMU swaps
applied, mapped connections as ``ssc:LinearTransformation``, and every FMU under ``resources/``.
Any SSP 1.0 importer can load it (libcosim, OMSimulator, Simulink's SSP import, ...).

``libcosim`` loads that archive with libcosim (the Open Simulation Platform's engine, PyPI
``libcosimpy``; fixed-step parallel Jacobi at 0.01 s as integer nanoseconds), records every
connected output after each step with a last-value observer and writes ``results.csv`` in the
same layout as ``system/run.py``. ``--compare`` also runs our master with ``algorithm = jacobi`` on
the same scenario and reports the largest relative difference per variable.
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from system.master import ComponentConfig, Link  # noqa: E402
from system.scenario import Scenario, build_system, load_scenario  # noqa: E402
from system.ssp import write_ssd  # noqa: E402


def _param_type(md, name):
    for v in md.modelVariables:
        if v.name == name:
            return v.type
    raise KeyError(name)


def export_ssp(sc: Scenario, out: Path) -> Path:
    """Write the scenario's system as a self-contained .ssp archive; returns its path."""
    from fmpy import read_model_description
    from lxml import etree

    from system.ssp import NS
    configs, links = build_system(sc)
    comps = []
    sources = {}
    for cfg in configs:
        md = read_model_description(str(cfg.fmu), validate=False)
        model = md.modelName
        src = f"resources/{Path(cfg.fmu).name}"
        if src in sources.values() and sources.get(cfg.name) != src and Path(cfg.fmu) != \
                next(Path(c.fmu) for c in configs if f"resources/{Path(c.fmu).name}" == src):
            src = f"resources/{cfg.name}_{Path(cfg.fmu).name}"
        sources[cfg.name] = src
        used = {ln.src_var for ln in links if ln.src == cfg.name} | {ln.dst_var for ln in links if ln.dst == cfg.name}
        cons = [(v.name, v.causality, v.type, v.unit) for v in md.modelVariables
                if v.causality in ("input", "output") and v.name in used]
        params = []
        for pname, value in cfg.parameters.items():
            fmu_name = cfg.mapping[pname].name if pname in cfg.mapping else pname
            ptype = _param_type(md, fmu_name)
            if ptype == "Real" and pname in cfg.mapping:
                vm = cfg.mapping[pname]
                value = (float(value) - vm.offset) / vm.factor
            params.append((fmu_name, "Integer" if ptype == "Enumeration" else ptype, value))
        comps.append({"name": cfg.name, "source": src, "connectors": cons, "parameters": params,
                      "model": model})
    tmp = Path(tempfile.mkdtemp(prefix="qcosim_ssp_"))
    try:
        ssd = tmp / "SystemStructure.ssd"
        write_ssd(ssd, sc.name, comps, [(ln.src, ln.src_var, ln.dst, ln.dst_var) for ln in links],
                  stop_time=sc.stop_time)
        # linear transformations of mapped connections
        if any(ln.factor != 1.0 or ln.offset != 0.0 for ln in links):
            tree = etree.parse(str(ssd))
            for el, ln in zip(tree.getroot().iterfind(".//ssd:Connection", NS), links):
                if ln.factor != 1.0 or ln.offset != 0.0:
                    etree.SubElement(el, f"{{{NS['ssc']}}}LinearTransformation",
                                     factor=repr(ln.factor), offset=repr(ln.offset))
            tree.write(str(ssd), pretty_print=True, xml_declaration=True, encoding="UTF-8")
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(out.name + ".part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(ssd, "SystemStructure.ssd")
            done = set()
            for cfg in configs:
                if sources[cfg.name] not in done:
                    zf.write(cfg.fmu, sources[cfg.name])
                    done.add(sources[cfg.name])
        part.replace(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def run_libcosim(ssp: Path, stop_time: float, record: list[tuple[str, str]], step: float = 0.01):
    """Run an .ssp in libcosim; returns rows [t, values...] after each step (t_1 .. t_N)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(step * 1e9))
    n = int(round(stop_time / step))
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {}
    refs = {}
    for info in ex.slave_infos():
        name = info.name.decode()
        index[name] = info.index
        refs[name] = {v.name.decode(): v.reference for v in ex.slave_variables(info.index)}
    plan = []  # (slave index, [value references]) grouped per slave, in record order
    order = []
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


def compare_with_master(sc: Scenario, stop_time: float | None = None):
    """libcosim against our master's Jacobi run: (columns, max relative difference per column)."""
    import numpy as np
    from system.master import Master
    stop = stop_time or sc.stop_time
    configs, links = build_system(sc)
    master = Master(configs, links, step=sc.step, algorithm="jacobi", record=sc.outputs)
    ours = []
    master.run(stop, ours.append)
    ours = np.array(ours)[1:]     # t_1 .. t_N (libcosim's observer has no t_0 row)
    record = [(n.split(".", 1)[0], n.split(".", 1)[1]) for n in master.record_names]
    # map contract names back to FMU names for libcosim
    fmu_names = []
    for comp, var in record:
        mp = next(c for c in configs if c.name == comp).mapping
        fmu_names.append((comp, mp[var].name if var in mp else var))
    with tempfile.TemporaryDirectory(prefix="qcosim_lc_") as tmp:
        ssp = export_ssp(sc, Path(tmp) / f"{sc.name}.ssp")
        theirs = np.array(run_libcosim(ssp, stop, fmu_names, sc.step))
    assert np.array_equal(ours[:, 0], theirs[:, 0]), "time grids differ"
    scale = np.maximum(np.max(np.abs(ours[:, 1:]), axis=0), 1e-300)
    rel = np.max(np.abs(ours[:, 1:] - theirs[:, 1:]), axis=0) / scale
    return master.record_names, rel, ours, theirs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m system.interop", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("export", help="write a scenario's system as a self-contained .ssp")
    e.add_argument("scenario")
    e.add_argument("out")
    lc = sub.add_parser("libcosim", help="run a scenario in libcosim")
    lc.add_argument("scenario")
    lc.add_argument("--out", help="output folder for results.csv (default out/<name>_libcosim)")
    lc.add_argument("--stop-time", type=float)
    lc.add_argument("--compare", action="store_true", help="compare with our master's Jacobi run")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario, overrides={"stop_time": getattr(args, "stop_time", None)})
    if args.cmd == "export":
        print(export_ssp(sc, Path(args.out)))
        return 0
    if args.compare:
        names, rel, _, _ = compare_with_master(sc)
        worst = max(range(len(names)), key=lambda i: rel[i])
        print(f"libcosim vs our Jacobi master over {sc.stop_time} s: max relative difference "
              f"{rel[worst]:.3e} ({names[worst]})")
        return 0 if rel[worst] < 1e-9 else 1
    from system.master import Master
    from system.results import CsvStream
    from system.scenario import ROOT
    configs, links = build_system(sc)
    names = Master(configs, links, algorithm="jacobi", record=sc.outputs).record_names
    out = Path(args.out) if args.out else ROOT / "out" / f"{sc.name}_libcosim"
    with tempfile.TemporaryDirectory() as tmp:
        ssp = export_ssp(sc, Path(tmp) / f"{sc.name}.ssp")
        rows = run_libcosim(ssp, sc.stop_time, [tuple(n.split(".", 1)) for n in names], sc.step)
    stream = CsvStream(out, names)
    for r in rows:
        stream(r)
    print(stream.close(complete=True))
    return 0


if __name__ == "__main__":
    from system.master import exit_process
    exit_process(main())
