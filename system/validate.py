"""Check an FMU, an SSP archive, an SSD or a scenario before running it.

examples:
    quadrotor-cosim validate hover                          # a shipped scenario: every check of the master
    quadrotor-cosim validate swap_plant_c --contract plant  # ... and its plant against the plant contract
    quadrotor-cosim export hover hover.ssp
    quadrotor-cosim validate hover.ssp                      # SSP 1.0 schema, sources, connections, each FMU
    quadrotor-cosim build QuadrotorC --out fmus
    quadrotor-cosim validate fmus/QuadrotorC.fmu --contract plant
    quadrotor-cosim validate fmus/QuadrotorC.fmu --json

An FMU: fmpy's checks of the modelDescription (the FMI schema, value references, units, model
structure: what ``fmpy validate`` prints), the archive's members, a binary for this platform (or
sources to build one), and that the master accepts it (FMI 2.0/3.0 co-simulation). An SSD or
SSP: the SSP 1.0 schema, every component's source, every connection's ends, causality, types and
units (the master's checks, before anything runs), and each FMU as above. A scenario: the same
for its resolved system, its parameters against their declarations. ``--contract plant``: the
FMU (or the scenario's plant through its map) offers the plant contract (README, "Interface"):
the inputs thrust, tau_* and the 12 states out, their causality, type and units.
Exit status 0 no problem, 1 problems found (listed), 2 a file that cannot be read as any of these.
"""
from __future__ import annotations

import argparse
import json
import platform
import zipfile
from pathlib import Path

from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.engine import ConfigurationError, cli


def _this_platform(fmi_version: str) -> tuple[str, str]:
    system = {"Linux": ("linux64", "x86_64-linux", ".so"), "Windows": ("win64", "x86_64-windows", ".dll"),
              "Darwin": ("darwin64", "x86_64-darwin", ".dylib")}.get(platform.system(), ("linux64", "x86_64-linux", ".so"))
    return (system[0] if fmi_version.startswith("2") else system[1]), system[2]


def check_fmu(path: Path, who: str = "") -> list[str]:
    """Problems of one FMU file (empty: none)."""
    from fmpy.validation import validate_fmu
    from quadrotor_cosim.system.engine.description import describe
    label = who or path.name
    problems = []
    try:
        found = validate_fmu(str(path))
    except Exception as e:   # fmpy raises on an archive it cannot open
        return [f"{label}: {e}"]
    problems += [f"{label}: {p.strip()}" for p in found]
    try:
        desc = describe(path, label)
    except ConfigurationError as e:
        return problems + [str(e)]
    folder, suffix = _this_platform(desc.fmi_version)
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    binary = f"binaries/{folder}/{desc.model_identifier}{suffix}"
    if binary not in names and not any(n.startswith("sources/") for n in names):
        problems.append(f"{label}: no {binary} and no sources/ to build one: it cannot run here")
    return problems


def check_contract(desc, contract: str, mapping=None, who: str = "") -> tuple[list[str], list[str]]:
    from quadrotor_cosim.system.quadrotor.contract import check
    problems, notes = check(desc, contract, mapping)
    label = f"{who}: " if who else ""
    return [f"{label}{contract} contract: {p}" for p in problems], [f"{label}{contract} contract: {n}" for n in notes]


def check_system(scenario_path: Path, contract: str | None) -> tuple[list[str], list[str]]:
    """A scenario (or the scenario made for an SSD/SSP): load, resolve, the master's checks, each FMU."""
    from quadrotor_cosim.system.project import load_scenario, resolve
    problems, notes = [], []
    try:
        sc = load_scenario(scenario_path)
        r = resolve(sc)
        master = r.master()
    except ConfigurationError as e:
        return [str(e)], notes
    notes += [f"warning: {w}" for w in master.warnings]
    seen = set()
    for cfg in r.components:
        if str(cfg.fmu) not in seen:
            seen.add(str(cfg.fmu))
            problems += check_fmu(Path(cfg.fmu), f"component {cfg.name} ({Path(cfg.fmu).name})")
    if contract:
        if "plant" not in r.descriptions:
            problems.append(f"--contract {contract}: the system has no component named 'plant' "
                            f"(components: {', '.join(r.descriptions)})")
        else:
            p, n = check_contract(r.descriptions["plant"], contract, r.mappings.get("plant"), "component plant")
            problems, notes = problems + p, notes + n
    return problems, notes


def validate(target: str, contract: str | None = None) -> tuple[str, list[str], list[str]]:
    """(kind, problems, notes) of a file or a shipped scenario's name."""
    from quadrotor_cosim.system.engine.inputs import kind_of, scenario_for
    from quadrotor_cosim.system.project import shipped_path
    p = Path(target)
    if not p.exists():
        p = shipped_path("scenario", target)
    kind = kind_of(p)
    if kind == "fmu-folder":
        p, kind = scenario_for(p), "fmu"   # packed into the cache, then checked as that archive
        from quadrotor_cosim.system.engine.scenario import load_raw
        from quadrotor_cosim.system.engine.ssp import read_ssd
        ssd = read_ssd(load_raw(p)["ssd"])
        p = Path(next(iter(ssd.components.values())).source)
    if kind == "fmu":
        problems = check_fmu(p)
        notes: list[str] = []
        if contract and not problems:
            from quadrotor_cosim.system.engine.description import describe
            problems, notes = check_contract(describe(p, p.name), contract, None, p.name)
        return kind, problems, notes
    if kind == "ssp" or kind == "ssd":
        from quadrotor_cosim.system.engine.ssp import SSDError, read_ssd
        try:
            read_ssd(p / "SystemStructure.ssd" if p.is_dir() else p)
        except SSDError as e:
            return kind, [str(e)], []
    problems, notes = check_system(scenario_for(p), contract)
    return kind, problems, notes


def main(argv=None) -> int:
    return cli.guarded(_main, argv)


def _main(argv) -> int:
    from quadrotor_cosim.system.quadrotor.contract import CONTRACTS
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} validate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", help="an .fmu (or unpacked folder), an .ssp, an .ssd, a scenario .toml or a shipped scenario's name")
    ap.add_argument("--contract", choices=sorted(CONTRACTS), help="also check the interface contract (plant)")
    ap.add_argument("--json", action="store_true", help="the result as one JSON document")
    args = ap.parse_args(argv)
    kind, problems, notes = validate(args.file, args.contract)
    if args.json:
        print(json.dumps({"file": args.file, "kind": kind, "ok": not problems, "problems": problems, "notes": notes},
                         indent=2))
    else:
        for n in notes:
            print(f"note: {n}")
        for p in problems:
            print(f"problem: {p}")
        print(f"{args.file} ({kind}): " + ("no problems found" if not problems else f"{len(problems)} problem(s)"))
    return 0 if not problems else 1


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    exit_process(main())
