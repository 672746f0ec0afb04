"""The master's lifecycle: check, instantiate, initialise, step, free (FMI 2.0 and 3.0 co-simulation).

Given components (FMU file and parameter values by FMU variable name) and links, ``Master``

1. checks everything before anything runs (checks.py): links, causality, types, units, every
   parameter against its declaration; refuses an algebraic loop and derives the order (graph.py);
2. instantiates, applies the parameters, initialises with start values propagated along the
   links (the algorithm's initial values), and steps at a fixed communication step counted in
   integers (timebase.py) with Gauss-Seidel or Jacobi (algorithms.py);
3. frees every FMU on every exit path (extraction folders and loaded libraries are kept per
   process for the next run, archives.py).

FMI 2.0 and FMI 3.0 components mix in one system: an FMI 3.0 FMU runs through fmpy's FMU3Slave
(instantiateCoSimulation without event mode or early return, enterInitializationMode with the
start and stop time, fmi3Set/GetFloat64, fmi3DoStep) with the same checks, recording and time
base; its C functions are given the FMI 2.0 call shape (compat.fmi3_functions), so the loop is
one for both.

Hooks for tools (benchmarks, tests): ``instrument`` wraps the FMU's C functions before the run;
``initial_exchange="single-pass"`` gives Jacobi the initialisation of fmpy's container FMU.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Iterable, Optional, Union

from . import algorithms as alg
from . import archives, cloop, compat
from .checks import ParameterSetting, check_links, check_names, check_parameters
from .configuration import Bound, ComponentConfig, Link, Probe
from .description import FmuDescription, describe
from .errors import ConfigurationError, SimulationError
from .graph import schedule
from .setters import fmi3_value_types, set_parameters, typed_calls
from .recording import Recorder, check_probes, default_probes, expand_outputs, layout
from .timebase import TimeBase

ALGORITHMS = tuple(alg.ALGORITHMS)
# wrap(component, kind, fn) -> fn, kind in "set", "get", "step" (fmi2SetReal, GetReal, DoStep)
Instrument = Callable[[str, str, Callable], Callable]


class Instance:
    """One instantiated component: its slave and C functions, for the run's duration."""

    def __init__(self, cfg: ComponentConfig, desc: FmuDescription, parameters: list[ParameterSetting]):
        self.cfg = cfg
        self.name = cfg.name
        self.desc = desc
        self.parameters = parameters
        self.slave = None
        self.unzip: Optional[str] = None
        self.initialized = False
        self.callbacks = None
        self.functions: dict[str, Callable] = {}


class Master:
    """Fixed-step master; see the module docstring."""

    def __init__(self, components: list[ComponentConfig], links: list[Link], step: float = 0.01,
                 algorithm: str = "gauss-seidel", order: Optional[list[str]] = None,
                 record: Optional[Iterable[Union[str, Probe]]] = None, start_time: float = 0.0,
                 bounds: Union[None, dict[str, tuple[float, float]], list[Bound]] = None,
                 descriptions: Optional[dict[str, FmuDescription]] = None,
                 initial_exchange: str = "consistent", settings: Optional[dict] = None):
        if algorithm not in alg.ALGORITHMS:
            raise ConfigurationError(f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
        if algorithm != "jacobi" and initial_exchange != "consistent":
            raise ConfigurationError(f"initial exchange {initial_exchange!r} applies to jacobi only")
        self.algorithm = algorithm
        self.method = alg.Jacobi(initial_exchange) if algorithm == "jacobi" else alg.GaussSeidel()
        self.timebase = TimeBase(step, start_time)
        self.step_size = self.timebase.step
        self.start_time = self.timebase.start
        self.configs = list(components)
        self.links = list(links)
        self.log: list[tuple[str, int, str]] = []
        self._log_id = compat.new_log_id()
        self._instrument: Optional[Instrument] = None
        check_names(self.configs)
        descriptions = descriptions or {}
        self.descriptions: dict[str, FmuDescription] = {
            c.name: descriptions.get(c.name) or describe(Path(c.fmu), f"component {c.name}{c.origin}")
            for c in self.configs}
        self.warnings: list[str] = check_links(self.descriptions, self.links)
        # a resolved scenario has checked its parameters already (``settings``); checked once
        self.instances = {c.name: Instance(c, self.descriptions[c.name],
                                           settings[c.name] if settings and c.name in settings
                                           else check_parameters(self.descriptions[c.name], c))
                          for c in self.configs}
        self.order = schedule(self.descriptions, self.links, order)
        probes = default_probes(self.links) if record is None else \
            [p if isinstance(p, Probe) else Probe.parse(p) for item in record
             for p in ([item] if isinstance(item, Probe) else expand_outputs(self.descriptions, {}, [item], "record"))]
        check_probes(self.descriptions, probes)
        self.probes = probes
        if isinstance(bounds, dict):
            bounds = [_bound(k, lo, hi) for k, (lo, hi) in bounds.items()]
        self.layout = layout(self.descriptions, self.order, self.links, probes,
                             self.method.resolves_feedthrough)
        self.recorder = Recorder(self.layout, probes, list(bounds or []))
        self.record_names = self.recorder.columns
        self.plans = alg.plan_components(self.descriptions, self.order, self.links, self.layout, self.method)
        self.table = [0.0] * self.layout.size
        self.bound: Optional[list[alg.BoundComponent]] = None   # the instances' transfers, once started
        self.reset_fails: set[str] = set()   # components whose reset failed: new instances instead
        self.signals = None          # inputfile.InputSignals: unconnected inputs from a file
        self.debug_logging = False   # fmi2SetDebugLogging(on) after instantiation (run --fmu-logging)

    # ------------------------------------------------------------------ public
    def steps_for(self, stop_time: float) -> int:
        return self.timebase.steps_for(stop_time)

    def time_at(self, k: int) -> float:
        return self.timebase.time_at(k)

    def instrument(self, wrap: Optional[Instrument]) -> None:
        """Have ``wrap(component, kind, fn)`` replace each C function before the next run."""
        self._instrument = wrap

    def log_of(self, name: str) -> list[str]:
        """The FMU log lines of one component, as '[status] message'."""
        labels = compat.LOG_LABELS
        return [f"[{labels[s] if 0 <= s < 6 else s}] {m}" for (n, s, m) in self.log if n == name]

    def fail(self, comp: str, what: str, t: float, status: Optional[int] = None):
        st = f" (status {status})" if status is not None else ""
        d = self.descriptions.get(comp)
        if d is not None and d.fmi_version == "3.0":   # the loop names the FMI 2.0 calls
            for a, b in _FMI3_CALLS:
                what = what.replace(a, b)
        raise SimulationError(f"component {comp}: {what} failed at t = {t!r} s{st}", comp, t,
                              self.log_of(comp))

    def run(self, stop_time: float, sink: Callable[[list[float]], None],
            progress: Optional[Callable[[int, int], None]] = None,
            should_stop: Optional[Callable[[], bool]] = None, loop: str = "auto") -> int:
        """Run to stop_time, calling ``sink(row)`` with [t, recorded values...] per point.

        Returns the number of steps done. Everything is freed on every exit path. ``loop``:
        "auto" steps in C where it can, "python" in the Python reference loop (the same rows;
        algorithms.communication_loop).
        """
        n_steps = self.steps_for(stop_time)
        try:
            self.start(float(stop_time))
            return self.advance(0, n_steps, sink, progress, should_stop, loop)
        finally:
            self.free()

    def start(self, stop_time: Optional[float]) -> None:
        """Instantiate (first time) or reset (later) every FMU, then initialise it with its
        parameters: the system stands at the start time, ready for ``advance`` from k = 0.
        ``stop_time`` None: the FMUs are told no stop time (an interactive session)."""
        if self.bound is None:
            self.instantiate()
            self.bound = self.bind()
        elif any(c.initialized for c in self.instances.values()):
            del self.log[:]    # the FMUs' messages of the new run only (the list is the log sink's)
            self.reset()
        self.table[:] = [0.0] * len(self.table)   # as a new master's: nothing of the last run
        self.initialise(self.bound, None if stop_time is None else float(stop_time))

    def advance(self, k0: int, k1: int, sink: Callable, progress=None, should_stop=None,
                loop: str = "auto") -> int:
        """Points k0..k1 of the started system: the row of every point to ``sink`` and the steps
        between them (the row at k0 again when the system already stands there: its exchange is
        made again with the same values). Returns the steps done."""
        a, b, c = self.timebase.integer_form()
        before = None
        if self.signals is not None:
            def before(t, apply=self.signals.apply, instances=self.instances):
                apply(instances, t, True)
        return alg.communication_loop(self.bound, self.table, k1 - k0, self.step_size, (a + k0 * b, b, c),
                                      self.recorder, sink, self.fail, progress, should_stop, self.log, loop,
                                      before)

    def reset(self) -> None:
        """Every FMU back to its instantiated state for a new run: fmi2Reset / fmi3Reset, or, for
        an FMU whose reset failed once (remembered for the master's life), a new instance."""
        fresh = False
        for name in self.order:
            c = self.instances[name]
            if c.slave is None:
                continue
            if c.initialized and name not in self.reset_fails:
                try:
                    with _mark(c, "fmi2Reset"):
                        c.slave.reset()
                    c.initialized = False
                    continue
                except Exception:   # noqa: BLE001 - any failure: this FMU gets new instances
                    self.reset_fails.add(name)
            self._free_one(c)
            self._instantiate_one(c)
            fresh = True
        if fresh:   # new instances: new C addresses
            self.bound = self.bind()

    def configure(self, parameters: dict[str, dict]) -> None:
        """The parameter values of the next ``start`` (component -> every value by FMU name, as
        ResolvedSystem.parameters_for gives them; a component not named keeps its own), checked
        against the declarations now: nothing of a bad value reaches an FMU."""
        for name, values in parameters.items():
            if name not in self.instances:
                raise ConfigurationError(f"no component {name!r} (components: {', '.join(self.order)})")
            c = self.instances[name]
            c.parameters = check_parameters(c.desc, ComponentConfig(name, c.cfg.fmu, dict(values), c.cfg.origin))

    def close(self) -> None:
        """Free every FMU (the extraction folders and libraries stay for the next master)."""
        self.free()

        # ------------------------------------------------------------------ lifecycle
    def instantiate(self) -> None:
        compat.LOG_SINKS[self._log_id] = self.log
        for name in self.order:
            self._instantiate_one(self.instances[name])

    def _instantiate_one(self, c: Instance) -> None:
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave
        name = c.name
        fmi3 = c.desc.fmi_version == "3.0"
        if c.cfg.isolated:
            if fmi3:   # the worker process drives FMI 2.0 slaves only
                raise SimulationError(f"component {name}: isolation = \"process\" runs FMI 2.0 "
                                      "FMUs only; this one is FMI 3.0", name, self.start_time)
            self._instantiate_isolated(c)
            return
        c.unzip = str(archives.extracted(Path(c.cfg.fmu)))
        try:
            c.slave = archives.pooled_slave(c.unzip)
            if c.slave is not None:
                c.slave.instanceName = name
            else:
                with _mark(c, "loading its library"):
                    c.slave = (FMU3Slave if fmi3 else FMU2Slave)(
                        guid=c.desc.guid, unzipDirectory=c.unzip,
                        modelIdentifier=c.desc.model_identifier, instanceName=name)
            with _mark(c, "fmi3InstantiateCoSimulation" if fmi3 else "fmi2Instantiate"):
                if fmi3:   # fmpy keeps the callback alive on the slave
                    c.slave.instantiate(loggingOn=True, logMessage=compat.fmi3_logger(self.log, name))
                else:
                    c.callbacks = compat.callbacks(self._log_id)   # kept alive as long as the instance
                    c.slave.instantiate(callbacks=c.callbacks, loggingOn=True)
        except Exception as e:
            c.slave = None
            raise SimulationError(f"component {name}: cannot instantiate {Path(c.cfg.fmu).name}: {e}",
                                  name, self.start_time, self.log_of(name)) from None
        c.functions = compat.fmi3_functions(c.slave, self.log, name, fmi3_value_types(c.desc)) if fmi3 else \
            compat.c_functions(c.slave)
        if self._instrument is not None:
            c.functions = {k: self._instrument(name, k, f) for k, f in c.functions.items()}
        try:   # every category (FMPy's --debug-logging)
            _ = self.debug_logging and c.slave.setDebugLogging(True, [])
        except Exception as e:   # noqa: BLE001 - an FMU may refuse: say so, run on
            self.log.append((name, 1, f"fmi{'3' if fmi3 else '2'}SetDebugLogging refused: {e}"))

    def _instantiate_isolated(self, c: Instance) -> None:
        """The component in its own worker process (isolation.py), same interface."""
        from .isolation import IsolatedSlave
        try:
            c.slave = IsolatedSlave(Path(c.cfg.fmu), c.desc.guid, c.desc.model_identifier, c.name,
                                    self.log, c.cfg.timeout)
        except SimulationError:
            raise
        except Exception as e:
            raise SimulationError(f"component {c.name}: cannot load {Path(c.cfg.fmu).name} in its worker "
                                  f"process: {e}", c.name, self.start_time, self.log_of(c.name)) from None
        try:
            c.slave.instantiate(loggingOn=True)
        except SimulationError:
            raise
        except Exception as e:
            raise SimulationError(f"component {c.name}: cannot instantiate {Path(c.cfg.fmu).name}: {e}",
                                  c.name, self.start_time, self.log_of(c.name)) from None
        c.functions = c.slave.functions()
        if self._instrument is not None:
            c.functions = {k: self._instrument(c.name, k, f) for k, f in c.functions.items()}

    def bind(self) -> list[alg.BoundComponent]:
        """The transfers of every component, in order, on its instance's C functions."""
        out = []
        for name in self.order:
            c, p = self.instances[name], self.plans[name]
            # FMI 3.0 functions come GIL-holding already (compat.fmi3_functions)
            hold = compat.gil_holding if c.desc.fmi_version == "2.0" else (lambda fn, kind: fn)
            set_real = hold(c.functions["set"], "set")
            get_real = hold(c.functions["get"], "get")
            do_step = hold(c.functions["step"], "step")
            ptr = c.slave.component
            ft = alg.FeedthroughCall(
                alg.input_transfer(set_real, ptr, c.desc, p.feedthrough_inputs, self.layout, name),
                alg.output_transfer(get_real, ptr, c.desc, p.feedthrough_outputs, self.layout, name))
            held = alg.input_transfer(set_real, ptr, c.desc, p.held_inputs, self.layout, name)
            step = alg.StepCall(do_step, ptr, name,
                                alg.output_transfer(get_real, ptr, c.desc, p.step_outputs, self.layout, name))
            native = None
            if self._instrument is None and not c.cfg.isolated and not typed_calls(c.desc, p):
                native = compat.c_addresses(c.slave, c.desc.fmi_version)
            out.append(alg.BoundComponent(name, ft, held, step, native))
        return out

    def apply_parameters(self, c: Instance) -> None:
        """Every checked parameter of ``c`` through the setter of its declared type (setters.py)."""
        what = set_parameters(c.slave, c.desc, c.parameters)
        if what is not None:
            self.fail(c.name, what, self.start_time)

    def initialise(self, comps: list[alg.BoundComponent], stop_time: Optional[float]) -> None:
        t0 = self.start_time
        for name in self.order:
            c = self.instances[name]
            try:
                with _mark(c, "entering initialisation"):
                    if c.desc.fmi_version == "3.0":
                        c.slave.enterInitializationMode(startTime=t0, stopTime=stop_time)
                    else:
                        c.slave.setupExperiment(startTime=t0, stopTime=stop_time)
                        c.slave.enterInitializationMode()
            except SimulationError:   # an isolated FMU's crash or hang: its own cause
                raise
            except Exception:
                self.fail(name, "entering initialisation", t0)
            with _mark(c, "setting its parameters"):
                self.apply_parameters(c)
            if self.signals is not None:   # as FMPy: after the start values, in initialisation mode
                try:
                    self.signals.apply(self.instances, t0, False, name)
                except Exception:
                    self.fail(name, f"setting the inputs of {self.signals.path.name}", t0)
        with cloop.marked(None if all(c.cfg.isolated for c in self.instances.values())
                          else f"{', '.join(self.order)}: the initial exchange"):
            self.method.initial_values(comps, self.table, t0, self.fail)
        for bc in comps:
            c = self.instances[bc.name]
            try:
                with _mark(c, "fmi2ExitInitializationMode"):
                    c.slave.exitInitializationMode()
            except SimulationError:   # an isolated FMU's crash or hang: its own cause
                raise
            except Exception:
                self.fail(bc.name, "exitInitializationMode", t0)
            c.initialized = True
            if any(n == bc.name and st >= 3 for n, st, _ in self.log):
                self.fail(bc.name, "initialisation", t0)
            if bc.step.outputs is not None and self.method.read_after_initialisation:
                alg.pull(bc.step.outputs, self.table, t0, self.fail)

    def free(self) -> None:
        for c in self.instances.values():
            self._free_one(c)
        self.bound = None
        compat.LOG_SINKS.pop(self._log_id, None)

    def _free_one(self, c: Instance) -> None:
        if c.slave is None:
            return
        try:
            if c.initialized:
                with _mark(c, "fmi2Terminate"):
                    c.slave.terminate()
        except (Exception, KeyboardInterrupt):   # a stopped isolated FMU: freed below all the same
            pass
        if getattr(c.slave, "isolated", False):   # its worker process goes with it
            try:
                c.slave.fmi2FreeInstance(c.slave.component)
            finally:
                c.slave.close()
            c.slave = None
            c.initialized = False
            return
        try:
            if c.slave.component:   # free the instance, keep the loaded library for reuse
                with _mark(c, "fmi2FreeInstance"):
                    if c.desc.fmi_version == "3.0":
                        c.slave.fmi3FreeInstance(c.slave.component)
                    else:
                        c.slave.fmi2FreeInstance(c.slave.component)
            c.slave.component = None
            archives.return_slave(c.unzip, c.slave)
        except Exception:
            pass
        c.slave = None
        c.initialized = False


def _mark(c: Instance, what: str):
    """An FMU call made from Python, marked for the C guard (cloop.marked); not an isolated one."""
    return cloop.marked(None if c.cfg.isolated else f"{c.name}: {what}")


_FMI3_CALLS = (("fmi2SetReal", "fmi3SetFloat64"), ("fmi2GetReal", "fmi3GetFloat64"),
               ("fmi2DoStep", "fmi3DoStep"))


def _bound(key: str, low: float, high: float) -> Bound:
    """A bound given as 'component.variable' = (low, high), FMU names."""
    if "." not in key:
        raise ConfigurationError(f"bound {key!r}: expected 'component.variable'")
    comp, var = key.split(".", 1)
    return Bound(key, comp, var, float(low), float(high))
