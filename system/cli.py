"""The console command ``quadrotor-cosim``: one entry point over the project's commands.

    quadrotor-cosim run [NAME | SCENARIO.toml | MODEL.ssp | MODEL.fmu | SYSTEM.ssd | FOLDER] [options]
    quadrotor-cosim scenarios list|show|copy   # the shipped scenarios, sweeps and tuning specs
    quadrotor-cosim inspect FILE               # variables, parameters, connections (--json)
    quadrotor-cosim validate FILE              # FMI / SSP / scenario checks (--contract plant)
    quadrotor-cosim plot RESULTS [VARIABLES]   # CSV, MAT, HDF5 results, ours or another tool's
    quadrotor-cosim report [options]           # the paper's figures and tables
    quadrotor-cosim sweep NAME | SWEEP.toml    # parameter sweeps and Monte Carlo runs
    quadrotor-cosim tune NAME | SPEC.toml      # gain tuning
    quadrotor-cosim export SCENARIO OUT.ssp    # a self-contained .ssp
    quadrotor-cosim interop ...                # export, libcosim, ecos, chost
    quadrotor-cosim build [--list]             # the FMUs
    quadrotor-cosim bench [options]            # the benchmark of the master
    quadrotor-cosim info                       # versions, folders, optional extras

Each subcommand hands its arguments to its module's ``main`` (``quadrotor-cosim run --help``).
A missing optional package is one line naming the ``pip install`` that fixes it (exit status
2), never a traceback. docs/cli.md names each command's FMPy, OMSimulator and cosim equivalent.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys

from quadrotor_cosim.system import DISTRIBUTION
# subcommand -> (module, arguments put first, what it does)
COMMANDS = {
    "run": ("quadrotor_cosim.system.run", [], "co-simulate a scenario, an .ssp, an .fmu, an .ssd or a folder"),
    "scenarios": ("quadrotor_cosim.system.catalog", [], "list, show or copy the shipped scenarios, sweeps, tuning specs"),
    "inspect": ("quadrotor_cosim.system.inspection", [], "variables, parameters, connections of an FMU, SSP, SSD, scenario"),
    "validate": ("quadrotor_cosim.system.validate", [], "FMI, SSP and scenario checks (and the plant contract)"),
    "plot": ("quadrotor_cosim.system.plot", [], "figures of results (CSV, MAT, HDF5; ours or another tool's)"),
    "report": ("quadrotor_cosim.system.report", [], "the paper's figures and tables"),
    "sweep": ("quadrotor_cosim.system.sweep", [], "parameter sweeps and Monte Carlo runs"),
    "export": ("quadrotor_cosim.system.interop", ["export"], "a scenario as a self-contained .ssp (and .ssv)"),
    "interop": ("quadrotor_cosim.system.interop", [], "export / run in libcosim / compare"),
    "build": ("quadrotor_cosim.system.build.__main__", [], "build the FMUs (--list: which are current)"),
    "bench": ("quadrotor_cosim.benchmarks.bench", [], "the benchmark of the master"),
    "tune": ("quadrotor_cosim.system.tune", [], "tune controller or filter parameters"),
    "info": (None, [], "versions, folders and optional extras"),
}
# optional package (top-level import name) -> the extra of pyproject.toml that installs it
EXTRAS = {"dask": "sweep", "distributed": "sweep", "libcosimpy": "interop", "h5py": "hdf5",
          "optuna": "tune", "rotorpy": "rotorpy", "imageio": "animate", "imageio_ffmpeg": "animate"}


def extra_line(top: str, extra: str | None = None) -> str:
    """The one line that names the pip install of an optional package."""
    return f"error: this needs the optional package {top!r}: pip install '{DISTRIBUTION}[{extra or EXTRAS[top]}]'"


def missing_extra(e: ModuleNotFoundError) -> str | None:
    """The one-line fix of a missing optional package, None if it is not one."""
    top = (e.name or "").split(".")[0]
    if top in EXTRAS:
        return extra_line(top)
    return None


def require(*modules: str, extra: str | None = None) -> str | None:
    """The one-line fix for the first of ``modules`` that does not import (missing, or failing
    on import: an ImportError of any kind), None when all import. ``extra``: the extra to name
    (default: the module's own in EXTRAS)."""
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError:
            return extra_line(module.split(".")[0], extra)
    return None


def info() -> int:
    from quadrotor_cosim.system.engine import paths
    from quadrotor_cosim.system.engine.manifest import package_versions
    from quadrotor_cosim.system import project
    root = project.ROOT
    print(f"{DISTRIBUTION} {package_versions().get(DISTRIBUTION) or '(not installed: source checkout)'}")
    print(f"package folder: {root}"
          f" ({'source checkout' if paths.is_source_checkout(root) else 'installed'})")
    from quadrotor_cosim.system.build.library import BUILD_DIR
    print(f"FMU builds: {BUILD_DIR}")
    print(f"cache: {paths.cache_root()}")
    print(f"scenarios: {', '.join(sorted(p.stem for p in project.SCENARIOS.glob('*.toml')))}")
    for name, version in package_versions().items():
        if name != DISTRIBUTION:
            print(f"  {name:12s} {version or '-'}")
    for top, extra in EXTRAS.items():
        if importlib.util.find_spec(top) is None:
            print(f"optional: {top} missing (pip install '{DISTRIBUTION}[{extra}]')")
    return 0


def usage() -> str:
    lines = [f"usage: {DISTRIBUTION} COMMAND [ARGS...]   ({DISTRIBUTION} COMMAND --help)", "", "commands:"]
    lines += [f"  {name:9s} {what}" for name, (_, _, what) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0 if argv else 2
    if argv[0] == "--version":
        from quadrotor_cosim.system.engine.manifest import package_versions
        print(package_versions().get(DISTRIBUTION) or "source checkout")
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        print(f"error: unknown command {cmd!r}\n{usage()}", file=sys.stderr)
        return 2
    module, first, _ = COMMANDS[cmd]
    try:
        if module is None:
            return info()
        if importlib.util.find_spec(module) is None:
            print(f"error: '{cmd}' is not part of this version ({module} is missing)", file=sys.stderr)
            return 2
        mod = importlib.import_module(module)
        sys.argv = [f"{DISTRIBUTION} {cmd}"] + rest    # the run's manifest records this command line
        return int(mod.main(first + rest) or 0)
    except ModuleNotFoundError as e:
        msg = missing_extra(e)
        if msg is None:
            raise
        print(msg, file=sys.stderr)
        return 2


def console() -> None:
    """[project.scripts] entry point."""
    import os
    import sys

    from quadrotor_cosim.system import early_signals
    early_signals(entry=True)      # a signal during the imports below: exit 130, one line
    from quadrotor_cosim.system.engine import cli as engine_cli
    from quadrotor_cosim.system.engine import exit_process
    engine_cli.install_exit_guard()   # a C exit() inside an in-process FMU is never a success
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:   # `quadrotor-cosim info | head`: the reader left; no traceback, none at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 0
    except SystemExit as e:   # argparse's --help and usage errors in the commands without `guarded`:
        # leave through exit_process too, or the exit guard's C atexit handler turns them into SIGABRT
        code = engine_cli.system_exit_code(e, f"{DISTRIBUTION}: ")
        sys.stdout.flush()
    exit_process(code)


if __name__ == "__main__":
    console()
