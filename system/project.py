"""This project's wiring of the engine: where its FMUs come from, its applications, its scenarios.

* FMU library: a scenario or SSD naming a model (``fmu = "KalmanFilter"``, ``source =
  "resources/Quadrotor.fmu"``) gets the FMU built from ``components/`` by system/build
  (missing or stale FMUs are built first).
* Native selection: ``[components.<name>] fmu = "BacksteppingControllerC"`` picks one native FMU
  per component; ``load_scenario(..., native=True)`` (``python system/run.py --native``) picks
  the native FMI 2.0 build (its ``[[native]]`` entry in the component's component.toml) for
  every component whose FMU is a project Python model with one (docs/native.md, "Selection").
* Applications: ``application = "quadrotor"`` is system/quadrotor (metrics, plots).
* Scenarios live in scenarios/; the default is scenarios/default.toml.

Command-line entry points (run.py, sweep.py, report.py, ...) load scenarios through here.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.build.declarations import FMI3_SUFFIX, discover, native_of
from quadrotor_cosim.system.build.library import ensure_built
from quadrotor_cosim.system.engine import paths, postprocess
from quadrotor_cosim.system.engine import scenario as _scenario
from quadrotor_cosim.system.engine.scenario import ResolvedSystem, Scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
DEFAULT_SCENARIO = SCENARIOS / "default.toml"
OUT = ROOT / "out" if paths.is_source_checkout(ROOT) else Path.cwd() / "out"   # installed: beside the user


class BuildLibrary:
    """The project FMUs of components/, built on demand (system/build)."""

    def names(self) -> list[str]:
        return list(discover())

    def fmu(self, name: str) -> Path:
        src = discover().get(name)
        missing = src.missing() if src is not None else []
        if missing:   # refused before anything runs: the FMU would fail at its initialisation
            raise _scenario.ScenarioError(
                f"{name} needs the Python package(s) {', '.join(missing)}, which this Python cannot "
                f"import: pip install '{DISTRIBUTION}[{missing[0]}]' (or pip install "
                f"{' '.join(missing)}; in a checkout python3 make.py setup installs every extra)")
        return ensure_built([name])[name]

    def prepare(self, names: list[str]) -> None:
        """Build the missing or stale FMUs of ``names`` at once, saying so in one line (the first
        run after an install builds every FMU it uses: about half a minute)."""
        from quadrotor_cosim.system.build.library import BUILD_DIR, read_manifest, state
        sources, manifest = discover(), read_manifest()
        todo = sorted({n for n in names if n in sources and state(sources[n], manifest) != "current"})
        if todo:
            import sys
            print(f"building {len(todo)} FMU{'s' if len(todo) > 1 else ''} ({', '.join(todo)}) into {BUILD_DIR}: "
                  "once, and again when their sources change", file=sys.stderr, flush=True)
            ensure_built(todo)


LIBRARY = BuildLibrary()


def _quadrotor():
    from quadrotor_cosim.system.quadrotor.application import QuadrotorApplication
    return QuadrotorApplication()


postprocess.register("quadrotor", _quadrotor)
paths.configure(DISTRIBUTION)
SYSTEMS = ROOT / "system" / "quadrotor"
SWEEPS = SCENARIOS / "sweeps"
TUNING = SCENARIOS / "tuning"
# kind -> folder of the shipped files of that kind, by file name (engine/scenario.locate)
SHIPPED = {"scenario": (SCENARIOS, "*.toml"), "system": (SYSTEMS, "*.ssd"),
           "sweep": (SWEEPS, "*.toml"), "tuning": (TUNING, "*.toml")}


def shipped_files(kind: str) -> dict[str, Path]:
    """The files of ``kind`` this package ships, by file name (``hover.toml``)."""
    folder, pattern = SHIPPED[kind]
    return {p.name: p for p in sorted(folder.glob(pattern))}


for _kind in SHIPPED:
    _scenario.SHIPPED[_kind] = lambda k=_kind: shipped_files(k)


def shipped_path(kind: str, name_or_path: str | Path) -> Path:
    """A file a user named: a path that exists, else a shipped file of ``kind`` by its name (with
    or without ``.toml``); ScenarioError naming what was looked for otherwise."""
    p = Path(name_or_path)
    if p.exists():
        return p
    files = shipped_files(kind)
    if p.name != str(name_or_path):   # a path, not a name
        raise _scenario.ScenarioError(f"{name_or_path}: file not found")
    for cand in (p.name, f"{p.name}.toml"):
        if cand in files:
            return files[cand]
    names = ", ".join(Path(n).stem for n in files)
    raise _scenario.ScenarioError(f"{name_or_path}: no such file, and no shipped {kind} of that name "
                                  f"(shipped: {names}; `{DISTRIBUTION} scenarios list`)")


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios this package ships, by name (``hover`` -> scenarios/hover.toml)."""
    return {p.stem: p for p in sorted(SCENARIOS.glob("*.toml"))}


def scenario_path(name_or_path: str | Path) -> Path:
    """A scenario file: a path that exists, else a shipped scenario's name (with or without
    ``.toml``); ScenarioError naming what was looked for otherwise."""
    from quadrotor_cosim.system.engine.validation import path_text
    path_text(str(name_or_path), "scenario")
    p = Path(name_or_path)
    if p.is_file():
        return p
    return shipped_path("scenario", name_or_path)


def load_scenario(path: str | Path | dict | None = None, overrides: Optional[dict] = None,
                  native: bool | int = False) -> Scenario:
    """A scenario with the project's FMU library: a file, a shipped scenario's name (default
    ``default``) or a table of the TOML's shape (its relative paths start in scenarios/, so
    ``extends = "default.toml"`` names a shipped one); with ``native`` (True or 2: the FMI 2.0
    builds, 3: the FMI 3.0 builds), every block that has a native build runs it (select_native)."""
    if isinstance(path, dict):
        sc = _scenario.load_scenario(path, overrides, library=LIBRARY, base=SCENARIOS)
    else:
        sc = _scenario.load_scenario(scenario_path(path) if path is not None else DEFAULT_SCENARIO,
                                     overrides, library=LIBRARY)
    if not native:
        return sc
    return select_native(sc, 3 if native == 3 else 2)


def check_run(scenario: str | dict, structure: dict, parameters: dict) -> None:
    """A run of an ensemble checked in the client before anything runs: its system resolves and
    every parameter it sets names a parameter of its component and has the type it declares
    (ConfigurationError naming it otherwise). A value of the right type outside its declared
    range is the run's failure, recorded with it."""
    system = resolve(load_structure(scenario, structure))
    for comp, values in (parameters or {}).items():
        if comp not in system.descriptions:
            raise _scenario.ScenarioError(f"parameters.{comp}: no component {comp!r} "
                                          f"(components: {', '.join(system.descriptions)})")
        desc, mapping = system.descriptions[comp], system.mappings.get(comp, {})
        known = sorted(n for n, v in desc.vars.items() if v.causality == "parameter")
        for name in values:
            fmu_name = mapping[name].name if name in mapping else name
            v = desc.vars.get(fmu_name)
            if v is None or v.causality != "parameter":
                raise _scenario.ScenarioError(f"parameters.{comp}.{name}: {comp} has no parameter {fmu_name!r} "
                                              f"(parameters: {', '.join(known)})")
            value = values[name]
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            fits = {"Real": number, "Integer": isinstance(value, int) and not isinstance(value, bool),
                    "Boolean": isinstance(value, bool), "String": isinstance(value, str),
                    "Enumeration": isinstance(value, str) or (isinstance(value, int) and not isinstance(value, bool))}
            if not fits.get(v.type, True):
                what = {"Real": "a number", "Integer": "an integer", "Boolean": "true or false", "String": "a text",
                        "Enumeration": "an item name or value"}[v.type]
                raise _scenario.ScenarioError(f"parameters.{comp}.{name} = {value!r}: expected {what} "
                                              f"({v.type} in the FMU)")


def load_structure(scenario: str | dict, structure: dict) -> Scenario:
    """The ensembles' loader (system/engine/ensemble.py): ``structure`` holds the scenario
    overrides that make the system, and ``native`` (False, 2 or 3) for the blocks' builds."""
    structure = dict(structure)
    native = structure.pop("native", False)
    return load_scenario(scenario, structure, native=native)


def select_native(sc: Scenario, fmi_version: int = 2) -> Scenario:
    """Every component whose FMU is a project Python model (by name in the scenario, or the SSD's
    ``resources/<Model>.fmu``) runs that model's native build instead: ``<Model>C`` (FMI 2.0)
    or ``<Model>C_FMI3`` (FMI 3.0). An FMU given as a file path in the scenario is kept."""
    if fmi_version not in (2, 3):
        raise _scenario.ScenarioError(f"native FMI version must be 2 or 3, got {fmi_version!r}")
    suffix = FMI3_SUFFIX if fmi_version == 3 else ""
    from quadrotor_cosim.system.engine.ssp import SSDError, read_ssd
    try:
        sd = read_ssd(sc.ssd_path)
    except SSDError as e:
        raise _scenario.ScenarioError(str(e)) from None
    comps = sc.data.setdefault("components", {})
    natives = native_of()
    for name, comp in sd.components.items():
        chosen = comps.get(name, {}).get("fmu")
        model = chosen if chosen is not None else Path(comp.source or "").stem
        if model in natives:
            comps.setdefault(name, {})["fmu"] = natives[model] + suffix
    return sc


def resolve(sc: Scenario) -> ResolvedSystem:
    return _scenario.resolve(sc)


def build_system(sc: Scenario):
    return _scenario.build_system(sc)
