"""Our systems in third-party tools: export a scenario as a standard .ssp, run it in libcosim or ECOS.

    python -m system.interop export SCENARIO.toml OUT.ssp [--native]
    python -m system.interop libcosim SCENARIO.toml [--native] [--out DIR] [--stop-time T] [--compare]
    python -m system.interop ecos SCENARIO.toml [--native] [--stop-time T] [--default-init]

``export`` writes a self-contained SSP 1.0 archive (the scenario's parameters as one parameter
set of inline ParameterBindings, the step size as the OSP annotation, FMU swaps applied, mapped
connections as ssc:LinearTransformation, every FMU under resources/); ``--native`` takes, for
every component whose model has a native build ``<Model>C`` in components/, that FMU instead.
``libcosim`` runs it in libcosim (no step-size argument: the archive carries it) and writes
results.csv in the layout of system/run.py; ``--compare`` reports the largest relative
difference to our Jacobi master. ``ecos`` runs it in ECOS and compares with our Jacobi master
(``--default-init``: ECOS's ``init()`` without the parameter set's name).
The work is done by system/engine/interop.py. Exit status 2 on bad input, 1 when a comparison
exceeds 1e-9 relative.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from system.engine import ConfigurationError  # noqa: E402
from system.engine.interop import (compare_ecos_with_master, compare_with_master,  # noqa: E402,F401
                                   ecos_unapplied, export_ssp, parameter_set_name, run_ecos,
                                   run_libcosim)
from system.engine.results import CsvStream  # noqa: E402
from system.project import LIBRARY, OUT, load_scenario, resolve  # noqa: E402

TOLERANCE = 1e-9   # issue 13 item 5: third-party masters against our Jacobi master


def native_overrides(sc) -> dict:
    """Scenario overrides that swap every component to ``<Model>C`` where components/ has it."""
    names = set(LIBRARY.names())
    swaps = {}
    for cfg in resolve(sc).components:
        native = f"{Path(cfg.fmu).stem}C"
        if native in names:
            swaps[cfg.name] = {"fmu": native}
    return {"components": swaps} if swaps else {}


def load(path: str, native: bool, stop_time=None):
    """The scenario (with the native swaps), checked as the Jacobi master checks it."""
    sc = load_scenario(path, overrides={"stop_time": stop_time})
    if native:
        over = native_overrides(sc)
        if over:
            sc = load_scenario(path, overrides={"stop_time": stop_time, **over})
    resolve(sc).master(algorithm="jacobi")     # every check before anything is written
    return sc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m system.interop", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("export", help="write a scenario's system as a self-contained .ssp")
    e.add_argument("scenario")
    e.add_argument("out")
    e.add_argument("--ssv", action="store_true",
                   help="parameters in one .ssv file per component (ParameterBinding source) instead of inline")
    lc = sub.add_parser("libcosim", help="run a scenario in libcosim")
    lc.add_argument("scenario")
    lc.add_argument("--out", help="output folder for results.csv (default out/<name>_libcosim)")
    lc.add_argument("--compare", action="store_true", help="compare with our master's Jacobi run")
    ec = sub.add_parser("ecos", help="run a scenario in ECOS and compare with our Jacobi master")
    ec.add_argument("scenario")
    ec.add_argument("--default-init", action="store_true",
                    help="ECOS's init() without a parameter-set name (applies none)")
    for p in (e, lc, ec):
        p.add_argument("--native", action="store_true",
                       help="use the native build <Model>C of every model that has one")
    for p in (lc, ec):
        p.add_argument("--stop-time", type=float)
    # chost: the scenario through the C master, linux64 and win64 under wine (system/chost.py)
    from system import chost
    chost.add_parser(sub)
    args = ap.parse_args(argv)
    if args.cmd == "chost":
        return chost.main(args)
    try:
        sc = load(args.scenario, args.native, getattr(args, "stop_time", None))
        unapplied = ecos_unapplied(sc) if args.cmd == "ecos" else []
        if unapplied:
            raise ConfigurationError(
                f"scenario {args.scenario}: ECOS 0.7.2 cannot set Enumeration variables, and "
                f"{', '.join(unapplied)} differ from the FMU's start value")
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.cmd == "export":
        print(export_ssp(sc, Path(args.out), ssv=args.ssv))
        return 0
    try:
        return _run(args, sc)
    except (ImportError, RuntimeError) as e:    # a third-party master missing or failing
        print(f"error: {args.cmd}: {e}", file=sys.stderr)
        return 1


def _run(args, sc) -> int:
    if args.cmd == "ecos":
        names, rel, ft, _, _, t_err = compare_ecos_with_master(
            sc, parameter_set=None if args.default_init else "scenario")
        direct = [i for i, n in enumerate(names) if n not in ft]
        worst = max(direct, key=lambda i: rel[i])
        how = "default init()" if args.default_init else f"init(parameter_set={parameter_set_name(sc)!r})"
        print(f"ECOS ({how}) vs our Jacobi master over {sc.stop_time} s: max relative difference "
              f"{rel[worst]:.3e} ({names[worst]}) over the {len(direct)} outputs without direct "
              f"feedthrough; ECOS time grid off by up to {t_err:.1e} s")
        for i in (i for i, n in enumerate(names) if n in ft):
            print(f"  feedthrough output {names[i]}: {rel[i]:.3e} against our next row "
                  "(read after ECOS's exchange)")
        return 0 if rel[worst] < TOLERANCE else 1
    if args.compare:
        names, rel, _, _ = compare_with_master(sc)
        worst = max(range(len(names)), key=lambda i: rel[i])
        print(f"libcosim vs our Jacobi master over {sc.stop_time} s: max relative difference "
              f"{rel[worst]:.3e} ({names[worst]})")
        return 0 if rel[worst] < TOLERANCE else 1
    master = resolve(sc).master(algorithm="jacobi")
    out = Path(args.out) if args.out else OUT / f"{sc.name}_libcosim"
    with tempfile.TemporaryDirectory() as tmp:
        ssp = export_ssp(sc, Path(tmp) / f"{sc.name}.ssp")
        rows = run_libcosim(ssp, sc.stop_time, [(p.component, p.variable) for p in master.probes], sc.step)
    stream = CsvStream(out, master.record_names)
    for r in rows:
        for j, p in enumerate(master.probes, start=1):   # into the recorded columns' units
            r[j] = r[j] * p.factor + p.offset
        stream(r)
    print(stream.close(complete=True))
    return 0


if __name__ == "__main__":
    from system.engine import exit_process
    from system.engine.cli import guarded
    exit_process(guarded(main))   # exit codes and no traceback (system/engine/cli.py)
