"""The Python API: one run, an interactive simulation, an ensemble, with results in memory.

    import quadrotor_cosim as qc

    res = qc.simulate("default", stop_time=20)          # a shipped scenario by name, a file or a table
    res.time, res["plant.x"], res.units["plant.x"]       # numpy arrays, units
    res.metrics["tracking_rmse_after_transient"]["x"]   # the application's metrics
    res.to_pandas()                                      # a DataFrame (pandas installed)

    with qc.Simulation("default", stop_time=20) as sim:  # the FMUs instantiated once
        sim.run(5.0)                                     # to t = 5 s
        sim.get("plant.z"), sim.time
        sim.set("controller.law", "conventional")        # for the next run
        sim.reset()                                      # back to t = 0 (fmi2Reset), the new values
        res = sim.run()                                  # to the scenario's stop time

    ens = qc.run_many("default", variants={"bio": {}, "conv": {"controller.law": "conventional"}},
                      seeds=range(1, 11), workers=2)
    ens.table                                            # one row per run: variant, seed, status, metrics
    ens.to_pandas()

Everything here is the command line's work without its files (system/run.py writes a result
folder; ``simulate(..., out=DIR)`` writes the same one). Errors are ConfigurationError (bad
input: the message names the scenario, component, variable or parameter, as the command line's
exit 2 does) or SimulationError (the run failed: component and time named); a failed run of an
ensemble is a row with its error, never an exception. Parameters are given by component and
contract name (``{"controller": {"law": "conventional"}}``, or dotted: ``{"controller.law": ...}``),
as a scenario's ``[parameters]`` table gives them. docs/api.md has every function, a worked
example and the measured cost model.
"""
from __future__ import annotations

import fnmatch
import itertools
import math
import time
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence, Union

from quadrotor_cosim.system import project
from quadrotor_cosim.system.engine import ConfigurationError, SimulationError, postprocess
from quadrotor_cosim.system.engine.ensemble import Pool, RunSpec, split_overrides
from quadrotor_cosim.system.engine.scenario import Scenario, resolve
from quadrotor_cosim.system.engine.session import ObserverSink, Session, Trace

__all__ = ["ConfigurationError", "Ensemble", "Results", "SimulationError", "Simulation", "grid", "load",
           "native_available", "run_many", "scenarios", "simulate"]

ScenarioLike = Union[str, Path, dict, Scenario]
LOADER = "quadrotor_cosim.system.project:load_structure"   # how an ensemble's workers load a scenario


# ----------------------------------------------------------------------------- scenarios
def scenarios() -> list[str]:
    """The names of the shipped scenarios (``simulate(name)``, ``quadrotor-cosim run NAME``)."""
    return list(project.shipped_scenarios())


def native_available() -> bool:
    """Whether the native (C) builds of the blocks can be built here (a C compiler)."""
    from quadrotor_cosim.system.build.toolchain import available_platforms, c_compiler
    import shutil
    cc = c_compiler()
    return bool(cc) and shutil.which(cc[0]) is not None and "linux64" in available_platforms()


def _nested(parameters: Optional[dict]) -> dict:
    """{component: {name: value}} from nested or dotted ("component.name") keys."""
    out: dict = {}
    for key, value in (parameters or {}).items():
        if isinstance(value, dict):
            out.setdefault(key, {}).update(value)
        elif "." in key:
            comp, _, name = key.partition(".")
            out.setdefault(comp, {})[name] = value
        else:
            raise ConfigurationError(f"parameter {key!r}: expected 'component.parameter' or a table "
                                     "{component: {parameter: value}}")
    return out


def _overrides(kw: dict) -> dict:
    """Keyword overrides of the API -> the scenario's TOML shape."""
    out = {k: v for k, v in kw.items() if v is not None and k != "parameters"}
    params = _nested(kw.get("parameters"))
    if params:
        out["parameters"] = params
    return out


def _native_flag(native) -> Union[bool, int]:
    if native in (None, False, 0):
        return False
    if native in (True, 2, 3):
        return 3 if native == 3 else 2
    raise ConfigurationError(f"native must be False, True (FMI 2.0 builds) or 3 (FMI 3.0 builds), got {native!r}")


def load(scenario: ScenarioLike = "default", *, native=False, parameters: Optional[dict] = None,
         **overrides) -> Scenario:
    """A checked scenario: a shipped scenario's name, a TOML file, or a table of the TOML's shape
    (relative paths from scenarios/, so ``{"extends": "default.toml", ...}`` works); keyword
    overrides as in the TOML (``stop_time``, ``seed``, ``algorithm``, ``outputs``, ``components``,
    ...), ``parameters`` by component and contract name; ``native`` True: every block that has a
    native build runs it (3: the FMI 3.0 builds)."""
    if isinstance(scenario, Scenario):
        if overrides or parameters or native:
            raise ConfigurationError("a loaded Scenario takes no overrides: load() it again with them")
        return scenario
    return project.load_scenario(scenario, _overrides({**overrides, "parameters": parameters}),
                                 native=_native_flag(native))


# ----------------------------------------------------------------------------- results
class Results:
    """One run's rows in memory: ``time`` and a column per recorded variable (numpy arrays, SI
    units in ``units``), ``metrics`` (the application's), ``warnings``, ``complete`` and
    ``error`` (a run that failed keeps the rows it computed)."""

    def __init__(self, columns: list[str], units: dict, data, info: dict):
        self.columns = list(columns)
        self.units = dict(units)
        self.data = data              # rows x columns, 'time' first
        self.info = info
        self._index = {c: j for j, c in enumerate(self.columns)}

    @property
    def time(self):
        return self.data[:, 0]

    @property
    def names(self) -> list[str]:
        return self.columns[1:]

    def __getitem__(self, name: str):
        if name not in self._index:
            close = fnmatch.filter(self.columns, f"*{name}*")[:5]
            raise KeyError(f"no column {name!r}" + (f" (did you mean {', '.join(close)}?)" if close else ""))
        return self.data[:, self._index[name]]

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def __len__(self) -> int:
        return len(self.data)

    def select(self, patterns: Sequence[str]) -> "Results":
        """The columns matching any of ``patterns`` (fnmatch: ``plant.*``), time always."""
        keep = ["time"] + [c for c in self.columns[1:] if any(fnmatch.fnmatchcase(c, p) for p in patterns)]
        if len(keep) == 1:
            raise KeyError(f"no column matches {', '.join(patterns)}")
        idx = [self._index[c] for c in keep]
        return Results(keep, {c: self.units.get(c, "") for c in keep}, self.data[:, idx], self.info)

    @property
    def metrics(self) -> dict:
        skip = ("warnings", "error", "complete", "steps", "wall_time_s", "cpu_s", "realtime_factor")
        return {k: v for k, v in self.info.items() if k not in skip and not isinstance(v, (str, list))}

    @property
    def warnings(self) -> list[str]:
        return list(self.info.get("warnings", []))

    @property
    def complete(self) -> bool:
        return bool(self.info.get("complete", False))

    @property
    def error(self) -> str:
        return str(self.info.get("error", ""))

    def to_pandas(self):
        """A pandas DataFrame indexed by time (``attrs['units']``: the units)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas needs pandas: pip install pandas") from None
        df = pd.DataFrame(self.data[:, 1:], columns=self.columns[1:], index=pd.Index(self.time, name="time"))
        df.attrs["units"] = {c: self.units.get(c, "") for c in self.columns[1:]}
        return df

    def __repr__(self) -> str:
        state = "complete" if self.complete else f"failed: {self.error}"
        span = f"t = 0 .. {self.time[-1]:g} s" if len(self) else "no rows"
        return f"<Results {len(self)} rows x {len(self.columns) - 1} columns, {span}, {state}>"


def _every(session: Session, output_interval: Optional[float]) -> int:
    if output_interval is None:
        return 1
    return max(1, session.master.steps_for(output_interval))


# ----------------------------------------------------------------------------- one run
def simulate(scenario: ScenarioLike = "default", *, stop_time: Optional[float] = None,
             seed: Optional[int] = None, parameters: Optional[dict] = None, native=False,
             outputs: Optional[Sequence[str]] = None, output_interval: Optional[float] = None,
             out: Optional[Union[str, Path]] = None, progress: bool = False, **overrides) -> Results:
    """Run a scenario once; the rows and metrics in memory. ``outputs``: recorded variables to
    add to the default set, patterns allowed (``plant.rotor_speed_*``), and the columns the
    result keeps; ``output_interval``: keep a row every so many seconds (a whole number of
    steps); ``out``: also write the result folder a command-line run writes (results.csv,
    metrics.json, manifest.json). A run that fails raises SimulationError (``out``: the partial
    result is kept there, as on the command line)."""
    sc = load(scenario, native=native, parameters=parameters, stop_time=stop_time, seed=seed,
              outputs=list(outputs) if outputs else None, **overrides)
    if out is not None:
        return _simulate_to_folder(sc, Path(out), outputs, output_interval, progress)
    with Simulation(sc) as sim:
        res = sim.run(sc.stop_time, output_interval=output_interval)
    return res.select(outputs) if outputs else res


def _simulate_to_folder(sc: Scenario, out: Path, outputs, output_interval, progress) -> Results:
    from quadrotor_cosim.system.engine import execution, signals
    system = resolve(sc)
    master = system.master()
    from quadrotor_cosim.system.engine.formats import column_units
    columns = ["time", *master.record_names]
    every = 1 if output_interval is None else max(1, master.steps_for(output_interval))
    trace = Trace(columns, column_units(system, master.record_names), every)
    info = execution.run_scenario(sc, out, progress=progress, plots=False,
                                  should_stop=signals.stop_requested, trace=trace)
    res = Results(trace.columns, trace.units, trace.array(), info)
    return res.select(outputs) if outputs else res


class Simulation:
    """A scenario held open: set parameters, run to a time, step, read any variable, reset and
    run again, without extracting or instantiating the FMUs again (fmi2Reset / fmi3Reset; an
    FMU whose reset fails gets a new instance, detected once). The first ``run``/``step``
    starts the run; ``reset()`` starts a new one at t = 0 with the parameters set since. The
    FMUs are told the scenario's stop time: give ``stop_time=`` to run further."""

    def __init__(self, scenario: ScenarioLike = "default", *, native=False, parameters: Optional[dict] = None,
                 **overrides):
        self.scenario = load(scenario, native=native, parameters=parameters, **overrides)
        self.system = resolve(self.scenario)
        self._session = Session(self.system)
        self._parameters: dict = {}
        self._seed: Optional[int] = None
        self._observer = None
        self._trace: Optional[Trace] = None
        self._every = 1
        self._started = False
        self._pending = False       # parameters set since the run started
        self._failed: Optional[str] = None

    # ------------------------------------------------------------------ what it runs
    @property
    def columns(self) -> list[str]:
        return list(self._session.columns)

    @property
    def units(self) -> dict:
        return dict(self._session.units)

    @property
    def components(self) -> list[str]:
        return list(self._session.master.order)

    @property
    def stop_time(self) -> float:
        return self.scenario.stop_time

    @property
    def time(self) -> float:
        """The time the system stands at (0 before the first run)."""
        return self._session.time() if self._started else self._session.master.start_time

    def parameters(self, component: str) -> dict:
        """The parameter values a component starts with (FMU names; the values set here over the
        scenario's)."""
        values = self.system.parameters_for(self._parameters, self._seed)
        if component not in values:
            raise ConfigurationError(f"no component {component!r} (components: {', '.join(values)})")
        return values[component]

    def set(self, name: Union[str, dict], value: Any = None) -> None:
        """Parameters for the next run: ``set("controller.law", "conventional")`` or
        ``set({"controller": {"law": "conventional"}})``; checked now against the FMU's declaration
        (type, range, items). They apply at the next ``reset()`` (or the first run)."""
        new = _nested(name if isinstance(name, dict) else {name: value})
        merged = {c: {**self._parameters.get(c, {}), **v} for c, v in {**self._parameters, **new}.items()}
        self._session.master.configure(self.system.parameters_for(merged, self._seed))   # checks, raises
        self._parameters = merged
        if self._started:
            self._pending = True

    def _start(self) -> None:
        # the FMUs are told the scenario's stop time, as a command-line run tells them
        self._session.start(self._parameters, self._seed, self.scenario.stop_time)
        self._observer = postprocess.make_observer(self.scenario, False)
        self._observer.start(self._session.columns)
        self._trace = Trace(self._session.columns, self._session.units, self._every)
        self._started, self._pending, self._failed = True, False, None

    def reset(self, seed: Optional[int] = None) -> None:
        """Back to the start time: the FMUs reset and initialised with the current parameters
        (and ``seed``, default the scenario's); the rows so far are dropped."""
        self._seed = seed
        self._start()

    # ------------------------------------------------------------------ stepping
    def run(self, until: Optional[float] = None, output_interval: Optional[float] = None) -> Results:
        """Step to ``until`` seconds (default the scenario's stop time); the whole run so far
        as Results. ``output_interval`` (first run or after reset only): keep a row every so
        many seconds."""
        target = self.stop_time if until is None else float(until)
        if not self._started:
            self._every = _every(self._session, output_interval)
            self._start()
        elif output_interval is not None and _every(self._session, output_interval) != self._every:
            if self._trace.rows:
                raise ConfigurationError("output_interval applies from a run's start: reset() first")
            self._every = _every(self._session, output_interval)
            self._trace = Trace(self._session.columns, self._session.units, self._every)
        return self._advance(self._session.steps_to(target))

    def step(self, n: int = 1) -> Results:
        """``n`` communication steps from the current time."""
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigurationError(f"step takes a whole number of steps >= 1, got {n!r}")
        if not self._started:
            self._start()
        return self._advance(self._session.k + n)

    def _advance(self, k: int) -> Results:
        if self._pending:
            raise ConfigurationError("parameters were set during this run: reset() starts a run with them")
        if self._failed:
            raise SimulationError(f"the run failed ({self._failed}): reset() starts a new one", None, self.time)
        try:
            self._session.advance_to(k, [ObserverSink(self._observer, len(self._session.columns)), self._trace])
        except SimulationError as e:
            self._failed = str(e)
            raise
        return self.results

    @property
    def results(self) -> Results:
        """The rows and metrics of the run so far."""
        if self._trace is None:
            raise SimulationError("nothing has run yet", None, 0.0)
        complete = self._failed is None
        info = {"complete": complete, "error": self._failed or "", "steps": max(self._trace.rows - 1, 0),
                "warnings": list(self._session.master.warnings)}
        try:
            info.update(self._observer.result(complete=complete))
        except Exception:   # noqa: BLE001 - too few rows for the application's metrics yet
            pass
        return Results(self._trace.columns, self._trace.units, self._trace.array(), info)

    def get(self, names: Union[str, Sequence[str]]):
        """The current value of ``"component.variable"`` (any type), or a list for a list."""
        if not self._started:
            self._start()
        if isinstance(names, str):
            return self._session.get([names])[0]
        return self._session.get(list(names))

    def close(self) -> None:
        self._session.close()
        self._started = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        return f"<Simulation {self.scenario.name}: {len(self.components)} components, t = {self.time:g} s>"


# ----------------------------------------------------------------------------- ensembles
class Ensemble:
    """The runs of ``run_many``: ``runs`` (one dict per run: run_id, variant, seed, status,
    error, metrics, info), ``table`` (flat rows), ``traces`` (run_id -> Results, with
    keep="traces"), ``failed``, ``interrupted``, ``wall_s``, ``blocks`` (which builds ran)."""

    def __init__(self, runs: list[dict], wall_s: float, pool: str, blocks: str, interrupted: bool):
        self.runs = runs
        self.wall_s = wall_s
        self.pool = pool
        self.blocks = blocks
        self.interrupted = interrupted

    @property
    def table(self) -> list[dict]:
        rows = []
        for r in self.runs:
            row = {"run_id": r["run_id"], "variant": r["variant"], "seed": r["seed"], "status": r["status"],
                   "error": r.get("error", "")}
            row.update(r.get("metrics", {}))
            rows.append(row)
        return rows

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.runs if r["status"] != "ok"]

    @property
    def traces(self) -> dict:
        return {r["run_id"]: Results(r["trace"]["columns"], r["trace"]["units"], r["trace"]["data"], r["info"])
                for r in self.runs if r.get("trace") is not None}

    def to_pandas(self):
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_pandas needs pandas: pip install pandas") from None
        return pd.DataFrame(self.table)

    def __repr__(self) -> str:
        done = len(self.runs) - len(self.failed)
        rate = len(self.runs) / self.wall_s if self.wall_s > 0 else math.inf
        return (f"<Ensemble {len(self.runs)} runs ({done} ok, {len(self.failed)} failed"
                f"{', interrupted' if self.interrupted else ''}) in {self.wall_s:.2f} s, {rate:.1f} runs/s; "
                f"{self.blocks}; {self.pool}>")


def _variants(variants) -> dict[str, dict]:
    if variants is None:
        return {"base": {}}
    if isinstance(variants, dict):
        return {str(k): dict(v) for k, v in variants.items()}
    return {f"v{i}": dict(v) for i, v in enumerate(variants)}


def _variant_overrides(v: dict) -> dict:
    """A variant's keys (TOML shape, dotted parameter keys, or API keywords) -> overrides."""
    out, params = {}, {}
    for k, val in v.items():
        if k == "parameters":
            params.update({c: dict(p) for c, p in _nested(val).items()})
        elif k.startswith("parameters."):
            comp, _, name = k[len("parameters."):].partition(".")
            params.setdefault(comp, {})[name] = val
        elif "." in k:
            comp, _, name = k.partition(".")
            params.setdefault(comp, {})[name] = val
        else:
            out[k] = val
    if params:
        out["parameters"] = params
    return out


def grid(**axes: Iterable) -> dict[str, dict]:
    """Variants of a full factorial: ``grid(**{"controller.law": ["bioinspired", "conventional"]})``."""
    keys = list(axes)
    out = {}
    for values in itertools.product(*(list(axes[k]) for k in keys)):
        out[",".join(f"{k}={v}" for k, v in zip(keys, values))] = dict(zip(keys, values))
    return out


def run_many(scenario: Union[str, Path, dict] = "default", variants=None, seeds: Optional[Iterable[int]] = None,
             *, keep: str = "metrics", interval: Optional[float] = None, native=None, workers: int = 1,
             scheduler: Optional[str] = None, out: Optional[Union[str, Path]] = None,
             batch_size: Optional[int] = None, progress: bool = False, pool: Optional[Pool] = None,
             stop_time: Optional[float] = None) -> Ensemble:
    """Run every variant once per seed. ``variants``: {name: overrides} or a list of overrides
    (keys as in a scenario, ``"controller.law"``-style parameters); ``seeds``: the noise seeds
    (default: the scenario's). ``keep``: "metrics" (default: nothing kept but the metrics),
    "traces" (the rows too, every ``interval`` seconds) or "all" (a result folder per run under
    ``out``). ``native`` (default: where the builds can be made, native.md): every block that has
    a native build runs it, bit-identical to the Python FMUs; False keeps the Python FMUs.
    ``workers`` processes (1: this process) or a Dask ``scheduler`` address; ``pool``: an open
    Pool to reuse. A failed run is a row with its error; a stop request (Ctrl-C) returns what
    finished, ``interrupted`` set."""
    if isinstance(scenario, Scenario):
        raise ConfigurationError("run_many takes a scenario's name, file or table (each worker loads it)")
    native_flag = _native_flag(native_available() if native is None else native)
    source = scenario if isinstance(scenario, dict) else str(project.scenario_path(scenario))
    variants = _variants(variants)
    seed_list = [None] if seeds is None else [int(s) for s in seeds]
    if keep == "all" and out is None:
        raise ConfigurationError("keep='all' writes a result folder per run: give out=DIR")
    specs = []
    for name, v in variants.items():
        structure, params, seed, stop = split_overrides(_variant_overrides(v))
        structure["native"] = native_flag
        project.check_run(source, structure, params)   # bad input: before anything runs
        for s in seed_list:
            run_seed = s if s is not None else seed
            run_id = f"{name}/seed_{run_seed}" if run_seed is not None else name
            specs.append(RunSpec(run_id=run_id, scenario=source, structure=structure, parameters=params,
                                 seed=run_seed, stop_time=stop if stop is not None else stop_time, keep=keep,
                                 interval=interval, tag=(name, run_seed),
                                 out_dir=str(Path(out) / "runs" / name / f"seed_{run_seed}") if keep == "all" else None))
    results: list[dict] = []
    bar = None
    if progress:
        import sys
        from tqdm import tqdm
        bar = tqdm(total=len(specs), unit="run", file=sys.stderr, mininterval=0.5)

    def on_result(r: dict) -> None:
        r["variant"], r["seed"] = r.pop("tag")
        results.append(r)
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    own = pool is None
    pool = pool or Pool(workers, scheduler)
    try:
        finished = pool.run(specs, LOADER, on_result, batch_size=batch_size)
        where = pool.describe()
    finally:
        if own:
            pool.close()
        if bar is not None:
            bar.close()
    order = {s.run_id: i for i, s in enumerate(specs)}
    results.sort(key=lambda r: order.get(r["run_id"], len(order)))
    blocks = {False: "Python FMUs", 2: "native FMI 2.0 builds", 3: "native FMI 3.0 builds"}[native_flag]
    return Ensemble(results, time.perf_counter() - t0, where, blocks, not finished)
