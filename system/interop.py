"""Our systems in third-party tools: export a scenario as a standard .ssp, run it in libcosim or ECOS.

examples:
    quadrotor-cosim export helix_noise_conventional helix.ssp        # Python FMUs, configured
    quadrotor-cosim export helix_noise_conventional helix_c.ssp --native --ssv
    quadrotor-cosim interop libcosim hover --stop-time 1 --compare   # libcosim against our master
    quadrotor-cosim interop ecos hover --stop-time 1 --default-init  # ECOS's default init()

``export`` writes a self-contained SSP 1.0 archive (the scenario's parameters as one parameter
set of inline ParameterBindings, or one .ssv per component with ``--ssv``; the step size as the
OSP annotation; FMU swaps applied; mapped connections as ssc:LinearTransformation; every FMU
under resources/). ``--native`` takes, for every component whose model has a native build
``<Model>C``, that FMU instead. Every component that runs one of this project's FMUs (Python or
native) and has bound parameters is packed as a configured build (the default; ``--no-configure``
packs the FMUs as they are): the same FMU with the scenario's values as its start values, so
masters that apply no parameter set or no Enumeration (ECOS's default ``init()``, libcosim 0.0.6,
fmpy's ``simulate_ssp``) run the scenario too (docs/interoperability.md, "Configured FMUs").
A parameter such a master would not apply (an Enumeration that differs from its FMU's start, in
a component that cannot be configured) is refused for ``libcosim`` and ``ecos`` (exit 2, naming
the variable and the master) and named on stderr by ``export``.
``libcosim`` runs it in libcosim (no step-size argument: the archive carries it) and writes
results.csv in the layout of ``run``; ``--compare`` reports the largest relative difference to
our Jacobi master. ``ecos`` runs it in ECOS and compares with our Jacobi master
(``--default-init``: ECOS's ``init()`` without the parameter set's name). ``chost`` runs it in
the project's C master. The work is done by system/engine/interop.py. Exit status 2 on bad
input, 1 when a comparison exceeds 1e-9 relative.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import zipfile
from pathlib import Path


from quadrotor_cosim.system.engine import ConfigurationError
from quadrotor_cosim.system.engine.interop import (compare_ecos_with_master, compare_with_master,  # noqa: F401
                                   ecos_unapplied, export_ssp, parameter_set_name, run_ecos,
                                   run_libcosim)
from quadrotor_cosim.system.engine.results import CsvStream
from quadrotor_cosim.system.build.declarations import discover
from quadrotor_cosim.system.build.description import Configuration
from quadrotor_cosim.system.build.library import BUILD_DIR
from quadrotor_cosim.system.build.native_fmu import build_configured, content_hash
from quadrotor_cosim.system.build.python_fmu import build_configured_python
from quadrotor_cosim.system.build.toolchain import BuildError
from quadrotor_cosim.system.project import OUT, load_scenario, resolve

EXPORT_DOC = """Write a scenario's system as a self-contained SSP 1.0 archive.

examples:
    quadrotor-cosim export hover hover.ssp                 # a shipped scenario by name
    quadrotor-cosim export helix_noise_conventional helix.ssp --ssv
    quadrotor-cosim export default default_c.ssp --native  # the native blocks (no Python inside)

The scenario's parameters go in as one parameter set (inline, or one .ssv per component with
--ssv); each of this project's FMUs with bound parameters is packed configured (its start values
are the scenario's, so masters that apply no parameter set or Enumeration run the scenario too);
--no-configure packs them as they are. Exit status 2 on bad input (nothing written)."""
TOLERANCE = 1e-9   # issue 13 item 5: third-party masters against our Jacobi master
CONFIGURED_CACHE = "configured"   # folder under build/fmus of the configured native builds


def load(path: str, native: bool, stop_time=None):
    """The scenario (with the native swaps of system.project.select_native), checked as the
    Jacobi master checks it."""
    sc = load_scenario(path, overrides={"stop_time": stop_time}, native=native)
    resolve(sc).master(algorithm="jacobi")     # every check before anything is written
    return sc


def _native_model(fmu: Path, desc):
    """(native model, FMI version) when ``fmu`` is this project's native build from the current
    sources (its resources marker carries their content hash), else (None, why not)."""
    ident = desc.md.coSimulation.modelIdentifier if desc.md.coSimulation else desc.md.modelName
    src = discover().get(ident)
    if src is None or not src.native:
        return None, f"{ident} is not a native model of this project"
    try:
        with zipfile.ZipFile(fmu) as zf:
            marker = zf.read(f"resources/{ident}.txt").decode()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None, f"{Path(fmu).name} has no resources/{ident}.txt (not built by system/build/native_fmu.py)"
    if f"inputs sha256 {content_hash(src)}" not in marker:
        return None, f"{Path(fmu).name} was not built from the current sources of {ident}"
    return src, None


def _python_model(fmu: Path, desc):
    """(Python model, None) when ``fmu`` is this project's current build of a Python model (the
    build folder's file, current by the build manifest), else (None, why not)."""
    from quadrotor_cosim.system.build.library import state
    ident = desc.md.coSimulation.modelIdentifier if desc.md.coSimulation else desc.md.modelName
    src = discover().get(ident)
    if src is None or src.native:
        return None, f"{ident} is not a model of this project"
    if Path(fmu).resolve() != (BUILD_DIR / f"{ident}.fmu").resolve() or state(src) != "current":
        return None, f"{Path(fmu).name} is not this project's current build of {ident}"
    return src, None


class ProjectConfigurer:
    """``export_ssp``'s ``configure``: for a component that runs one of the project's FMUs
    (native: ``build_configured``; Python: ``build_configured_python``) and has bound parameters,
    the configured build of that FMU, cached under build/fmus/configured/ by content hash; its
    start values are the component's checked parameter values, Enumerations as their item names."""

    def __init__(self, scenario_name: str):
        self.scenario = scenario_name
        self.configured: dict[str, Path] = {}   # component -> configured FMU
        self.skipped: dict[str, str] = {}       # component -> why it keeps its FMU

    def will_configure(self, sc) -> list[str]:
        """The components that will be configured, without building anything; ``skipped`` says
        why the others will not."""
        from quadrotor_cosim.system.engine.checks import check_parameters
        r = resolve(sc)
        out = []
        for cfg in r.components:
            desc = r.descriptions[cfg.name]
            why = self._why_not(cfg, desc, check_parameters(desc, cfg))
            if why:
                self.skipped[cfg.name] = why
            else:
                out.append(cfg.name)
        return out

    def _source(self, cfg, desc):
        """(model source, None) or (None, why it cannot be configured)."""
        src, why = _native_model(Path(cfg.fmu), desc)
        if src is not None:
            return src, None
        py, why_py = _python_model(Path(cfg.fmu), desc)
        return (py, None) if py is not None else (None, why if "not a native model" not in why else why_py)

    def _why_not(self, cfg, desc, settings) -> str | None:
        if not settings:
            return "no parameter bound: the FMU's own starts are the scenario's"
        return self._source(cfg, desc)[1]

    def __call__(self, cfg, desc, settings):
        why = self._why_not(cfg, desc, settings)
        if why:
            self.skipped[cfg.name] = why
            return None
        src, _ = self._source(cfg, desc)
        starts = []
        for p in settings:
            v = desc.vars[p.name]
            if v.type == "Enumeration":   # the checked value is the item's integer
                value = {i: n for n, i in desc.enumeration_items(v).items()}[p.value]
            else:
                value = p.value
            starts.append((p.name, value))
        conf = Configuration(self.scenario, cfg.name, tuple(starts))
        try:
            if src.native:
                fmu = build_configured(src, conf, BUILD_DIR / CONFIGURED_CACHE)
            else:
                fmu = build_configured_python(src, conf, BUILD_DIR / CONFIGURED_CACHE)
        except BuildError as e:   # a compiler failure, not bad input: exit 1
            raise BuildError(f"component {cfg.name}: configuring {src.name}: {e}") from None
        self.configured[cfg.name] = fmu
        return fmu


NativeConfigurer = ProjectConfigurer   # the name before Python FMUs were configured too


def _configurer(args, sc) -> ProjectConfigurer | None:
    """The configurer the flags ask for (``--configure``, the default), or None."""
    if args.configure is False:
        return None
    conf = ProjectConfigurer(parameter_set_name(sc))
    if not conf.will_configure(sc):
        if args.configure:   # asked for explicitly: nothing to configure is a mistake
            raise ConfigurationError(
                f"--configure: no component of scenario {sc.name!r} runs one of this project's "
                "FMUs with bound parameters: " + "; ".join(f"{n}: {w}" for n, w in conf.skipped.items()))
        return None
    return conf


MASTERS = {"libcosim": "libcosim 0.0.6 ignores Enumeration variables (it drops their SSP bindings)",
           "ecos": "ECOS 0.7.2 cannot set Enumeration variables"}


def main(argv=None) -> int:
    from quadrotor_cosim.system import DISTRIBUTION
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} interop", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("export", help="write a scenario's system as a self-contained .ssp",
                       description=EXPORT_DOC, formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("scenario", help="a shipped scenario's name or a scenario .toml")
    e.add_argument("out", help="the .ssp archive to write")
    e.add_argument("--ssv", action="store_true",
                   help="parameters in one .ssv file per component (ParameterBinding source) instead of inline")
    lc = sub.add_parser("libcosim", help="run a scenario in libcosim")
    lc.add_argument("scenario", help="a shipped scenario's name or a scenario .toml")
    lc.add_argument("--out", help="output folder for results.csv (default out/<name>_libcosim)")
    lc.add_argument("--compare", action="store_true", help="compare with our master's Jacobi run")
    ec = sub.add_parser("ecos", help="run a scenario in ECOS and compare with our Jacobi master")
    ec.add_argument("scenario", help="a shipped scenario's name or a scenario .toml")
    ec.add_argument("--default-init", action="store_true",
                    help="ECOS's init() without a parameter-set name (applies none)")
    for p in (e, lc, ec):
        p.add_argument("--native", action="store_true",
                       help="use the native build <Model>C of every model that has one")
        p.add_argument("--configure", action=argparse.BooleanOptionalAction, default=None,
                       help="pack this project's FMUs with the scenario's parameter values as their start "
                            "values (default: on; --no-configure packs them as they are)")
    for p in (lc, ec):
        p.add_argument("--stop-time", type=float, help="stop time [s] (default: the scenario's)")
    # chost: the scenario through the C master, linux64 and win64 under wine (system/chost.py)
    from quadrotor_cosim.system import chost
    chost.add_parser(sub)
    args = ap.parse_args(argv)
    if args.cmd == "chost":
        return chost.main(args)
    try:
        sc = load(args.scenario, args.native, getattr(args, "stop_time", None))
        configure = _configurer(args, sc)
        configured = [] if configure is None else [c.name for c in resolve(sc).components
                                                   if c.name not in configure.skipped]
        unapplied = ecos_unapplied(sc, configured)
        if unapplied:
            if configure is None:
                remedy = "configured FMUs carry them as start values (export without --no-configure)"
            else:
                remedy = "not configurable: " + "; ".join(
                    f"{n}: {configure.skipped[n]}" for n in sorted({u.split('.')[0] for u in unapplied}))
            what = f"{', '.join(unapplied)} differ{'s' if len(unapplied) == 1 else ''} from the FMU's start value"
            if args.cmd in MASTERS:
                raise ConfigurationError(f"scenario {args.scenario}: {MASTERS[args.cmd]}, and {what}; {remedy}")
            print(f"warning: {what}: in libcosim and ECOS the archive would run the FMU's start "
                  f"({MASTERS['libcosim']}; {MASTERS['ecos']}); {remedy}", file=sys.stderr)
        if args.cmd == "export":
            print(export_ssp(sc, Path(args.out), ssv=args.ssv, configure=configure))
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except RuntimeError as e:    # a configured build that did not compile
        print(f"error: {args.cmd}: {e}", file=sys.stderr)
        return 1
    if configure is not None:
        kept = ", ".join(f"{n} ({w})" for n, w in configure.skipped.items())
        print(f"configured ({parameter_set_name(sc)!r}): {', '.join(configured)}"
              + (f"; packed as they are: {kept}" if kept else ""), file=sys.stderr)
    if args.cmd == "export":
        return 0
    try:
        return _run(args, sc, configure)
    except (ImportError, RuntimeError) as e:    # a third-party master missing or failing
        print(f"error: {args.cmd}: {e}", file=sys.stderr)
        return 1


def _run(args, sc, configure) -> int:
    if args.cmd == "ecos":
        names, rel, ft, _, _, t_err = compare_ecos_with_master(
            sc, parameter_set=None if args.default_init else "scenario", configure=configure)
        direct = [i for i, n in enumerate(names) if n not in ft]
        worst = max(direct, key=lambda i: rel[i])
        how = "default init()" if args.default_init else f"init(parameter_set={parameter_set_name(sc)!r})"
        what = "configured" if configure is not None else "unconfigured"
        print(f"ECOS ({how}, {what} FMUs) vs our Jacobi master over {sc.stop_time} s: max relative "
              f"difference {rel[worst]:.3e} ({names[worst]}) over the {len(direct)} outputs without direct "
              f"feedthrough; ECOS time grid off by up to {t_err:.1e} s")
        for i in (i for i, n in enumerate(names) if n in ft):
            print(f"  feedthrough output {names[i]}: {rel[i]:.3e} against our next row "
                  "(read after ECOS's exchange)")
        return 0 if rel[worst] < TOLERANCE else 1
    if args.compare:
        names, rel, _, _ = compare_with_master(sc, configure=configure)
        worst = max(range(len(names)), key=lambda i: rel[i])
        print(f"libcosim vs our Jacobi master over {sc.stop_time} s: max relative difference "
              f"{rel[worst]:.3e} ({names[worst]})")
        return 0 if rel[worst] < TOLERANCE else 1
    master = resolve(sc).master(algorithm="jacobi")
    out = Path(args.out) if args.out else OUT / f"{sc.name}_libcosim"
    with tempfile.TemporaryDirectory() as tmp:
        ssp = export_ssp(sc, Path(tmp) / f"{sc.name}.ssp", configure=configure)
        rows = run_libcosim(ssp, sc.stop_time, [(p.component, p.variable) for p in master.probes], sc.step)
    stream = CsvStream(out, master.record_names)
    for r in rows:
        for j, p in enumerate(master.probes, start=1):   # into the recorded columns' units
            r[j] = r[j] * p.factor + p.offset
        stream(r)
    print(stream.close(complete=True))
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    from quadrotor_cosim.system.engine.cli import guarded
    exit_process(guarded(main))   # exit codes and no traceback (system/engine/cli.py)
