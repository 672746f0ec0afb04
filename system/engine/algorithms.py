"""The co-simulation algorithms: Gauss-Seidel and Jacobi, and the stepping loop they share.

* Gauss-Seidel (default): at each communication point t_k the components are visited in the
  scheduling order (graph.schedule); outputs that depend directly on inputs are read right
  after those inputs are set, so a feedthrough chain A -> B -> C resolves within t_k.
  Then every component steps from t_k to t_k+1 with its inputs held at t_k.
* Jacobi: every component steps on the values all components had after the previous step (as
  libcosim and fmpy's simulate_ssp do): a direct-feedthrough link adds one step of delay.

The two differ only in which links are exchanged in the feedthrough pass (none for Jacobi) and
in the initial values at t_0. The hot path (docs/performance.md): per component and phase one
batched fmi2SetReal / fmi2GetReal on preallocated ctypes arrays, through GIL-holding
prototypes (compat.gil_holding), with fixed-meaning named tuples unpacked into locals.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from operator import itemgetter
from typing import Callable, NamedTuple, Optional

from .configuration import Link
from .description import FmuDescription
from .recording import Layout


class InputTransfer(NamedTuple):
    """table -> one fmi2SetReal on a component's inputs."""
    set_real: Callable
    instance: object
    vrs: object          # ctypes array of value references
    n: int
    values: object       # ctypes array the values go through
    gather: Callable     # table -> tuple of the source values
    transforms: tuple    # (index, factor, offset) of links with a linear transformation
    component: str
    src: tuple           # table slots of the sources (what gather reads)


class OutputTransfer(NamedTuple):
    """one fmi2GetReal on a component's outputs -> table[lo:hi]."""
    get_real: Callable
    instance: object
    vrs: object
    n: int
    values: object
    lo: int
    hi: int
    component: str


class FeedthroughCall(NamedTuple):
    """Phase A of a component: its feedthrough inputs, then the outputs that depend on them."""
    inputs: Optional[InputTransfer]
    outputs: Optional[OutputTransfer]


class StepCall(NamedTuple):
    """Phase B of a component: fmi2DoStep, then its other outputs."""
    do_step: Callable
    instance: object
    component: str
    outputs: Optional[OutputTransfer]


@dataclass
class ComponentPlan:
    """Which links and outputs a component exchanges in which phase (known before instantiation)."""
    name: str
    feedthrough_inputs: list[Link] = field(default_factory=list)
    held_inputs: list[Link] = field(default_factory=list)
    feedthrough_outputs: list[str] = field(default_factory=list)
    step_outputs: list[str] = field(default_factory=list)


@dataclass
class BoundComponent:
    """A component's transfers once its FMU is instantiated."""
    name: str
    feedthrough: FeedthroughCall
    held_inputs: Optional[InputTransfer]
    step: StepCall
    # (fmi3, fmiSetReal/SetFloat64, GetReal/GetFloat64, DoStep, instance) as C addresses when the
    # calls are the FMU's own C functions in this process: the C loop can make them (cloop.py)
    native: Optional[tuple] = None


class GaussSeidel:
    name = "gauss-seidel"
    resolves_feedthrough = True
    read_after_initialisation = True    # outputs read again once initialisation mode is left

    def initial_values(self, comps: list[BoundComponent], table, t0, fail) -> None:
        """Outputs at t_0, then feedthrough resolution in order, then the held inputs."""
        for c in comps:
            if c.step.outputs is not None:
                pull(c.step.outputs, table, t0, fail)
        for c in comps:
            if c.feedthrough.inputs is not None:
                push(c.feedthrough.inputs, table, t0, fail)
            if c.feedthrough.outputs is not None:
                pull(c.feedthrough.outputs, table, t0, fail)
        for c in comps:
            if c.held_inputs is not None:
                push(c.held_inputs, table, t0, fail)


class Jacobi(GaussSeidel):
    """``initial_exchange``: "consistent" (default) iterates set-all/get-all passes at t_0, one per
    component, as libcosim does (with no algebraic loop they reach the consistent values at t_0);
    "single-pass" does one get-all/set-all pass and reads nothing after initialisation, as fmpy's
    container FMU does (system/engine/containers.py)."""
    name = "jacobi"
    resolves_feedthrough = False
    INITIAL_EXCHANGES = ("consistent", "single-pass")

    def __init__(self, initial_exchange: str = "consistent"):
        from .errors import ConfigurationError
        if initial_exchange not in self.INITIAL_EXCHANGES:
            raise ConfigurationError(f"initial exchange {initial_exchange!r} is not one of "
                                     f"{', '.join(self.INITIAL_EXCHANGES)}")
        self.iterate = initial_exchange == "consistent"
        self.read_after_initialisation = self.iterate

    def initial_values(self, comps: list[BoundComponent], table, t0, fail) -> None:
        super().initial_values(comps, table, t0, fail)
        for _ in range(len(comps) if self.iterate else 0):
            for c in comps:
                if c.step.outputs is not None:
                    pull(c.step.outputs, table, t0, fail)
            for c in comps:
                if c.held_inputs is not None:
                    push(c.held_inputs, table, t0, fail)


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}
LOOPS = ("auto", "python")   # communication_loop: the C loop where it can run, or the Python one


def plan_components(descs: dict[str, FmuDescription], order: list[str], links: list[Link],
                    lay: Layout, algorithm) -> dict[str, ComponentPlan]:
    incoming: dict[str, list[Link]] = {n: [] for n in descs}
    for ln in links:
        incoming[ln.dst].append(ln)
    plans = {}
    for name in order:
        ft_in = descs[name].ft_inputs if algorithm.resolves_feedthrough else frozenset()
        a = [ln for ln in incoming[name] if ln.dst_var in ft_in]
        b = [ln for ln in incoming[name] if ln.dst_var not in ft_in]
        plans[name] = ComponentPlan(name, a, b, list(lay.feedthrough_outputs[name]),
                                    list(lay.step_outputs[name]))
    return plans


def _arrays(vrs: list[int]):
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference
    n = len(vrs)
    return (fmi2ValueReference * n)(*vrs), (fmi2Real * n)()


def input_transfer(set_real, instance, desc: FmuDescription, links: list[Link], lay: Layout,
                   name: str) -> Optional[InputTransfer]:
    if not links:
        return None
    vrs, values = _arrays([desc.vars[ln.dst_var].valueReference for ln in links])
    src = [lay.slot[(ln.src, ln.src_var)] for ln in links]
    gather = itemgetter(*src) if len(src) > 1 else (lambda t, i=src[0]: (t[i],))
    tf = tuple((j, ln.factor, ln.offset) for j, ln in enumerate(links)
               if ln.factor != 1.0 or ln.offset != 0.0)
    return InputTransfer(set_real, instance, vrs, len(links), values, gather, tf, name, tuple(src))


def output_transfer(get_real, instance, desc: FmuDescription, outs: list[str], lay: Layout,
                    name: str) -> Optional[OutputTransfer]:
    if not outs:
        return None
    vrs, values = _arrays([desc.vars[v].valueReference for v in outs])
    slots = [lay.slot[(name, v)] for v in outs]
    assert slots == list(range(slots[0], slots[0] + len(slots))), "slots of a phase are contiguous"
    return OutputTransfer(get_real, instance, vrs, len(outs), values, slots[0], slots[0] + len(outs), name)


def push(tr: InputTransfer, table, t: float, fail) -> None:
    set_real, instance, vrs, n, values, gather, transforms, name, _src = tr
    values[:] = gather(table)
    for j, fac, off in transforms:
        values[j] = values[j] * fac + off
    st = set_real(instance, vrs, n, values)
    if st > 1:
        fail(name, "fmi2SetReal", t, st)


def pull(tr: OutputTransfer, table, t: float, fail) -> None:
    get_real, instance, vrs, n, values, lo, hi, name = tr
    st = get_real(instance, vrs, n, values)
    if st > 1:
        fail(name, "fmi2GetReal", t, st)
    table[lo:hi] = values[:]  # a list first: slicing a ctypes array into a list item by item is 3x slower


def communication_loop(comps: list[BoundComponent], table: list, n_steps: int, h: float,
                       time_form: tuple[int, int, int], recorder, sink: Callable, fail: Callable,
                       progress: Optional[Callable] = None,
                       should_stop: Optional[Callable] = None, log: Optional[list] = None,
                       loop: str = "auto", before_point: Optional[Callable[[float], None]] = None) -> int:
    """Steps 0..n_steps: phase A (feedthrough), the row to ``sink``, phase B (held inputs, doStep).
    Returns the number of steps done. ``loop="auto"``: in C where it can run (cloop.py: the same
    calls, values and errors), else in Python (python_loop); ``loop="python"``: in Python.
    ``before_point(t)``: called at every point before its exchange (input signals, inputfile.py;
    the Python loop then)."""
    from . import cloop
    if loop not in LOOPS:
        raise ValueError(f"loop {loop!r} is not one of {', '.join(LOOPS)}")
    mod = cloop.module() if loop == "auto" and before_point is None else None
    spec = cloop.plan(comps, recorder, time_form, n_steps) if mod is not None else None
    if spec is not None:
        cloop.RUNS["c"] += 1
        return cloop.run(mod, spec, comps, table, n_steps, h, time_form, recorder, sink, fail,
                         progress, should_stop, log)
    cloop.RUNS["python"] += 1
    in_process = [c.name for c in comps   # the C guard names these (cloop.calling); not isolated ones
                  if not getattr(getattr(c.step.do_step, "__self__", None), "isolated", False)]
    cloop.calling(f"one of {', '.join(in_process)}: stepping in the Python loop" if in_process else None)
    try:
        return python_loop(comps, table, n_steps, h, time_form, recorder.gather(), recorder.transforms,
                           recorder.check, sink, fail, progress, should_stop, before_point)
    finally:
        cloop.calling(None)


def python_loop(comps: list[BoundComponent], table: list, n_steps: int, h: float,
                time_form: tuple[int, int, int], gather_row: Callable, row_transforms,
                check_row: Callable, sink: Callable, fail: Callable,
                progress: Optional[Callable] = None,
                should_stop: Optional[Callable] = None,
                before_point: Optional[Callable[[float], None]] = None) -> int:
    """The stepping loop in Python: the reference the C loop is tested against."""
    phase_a = [c.feedthrough for c in comps if c.feedthrough.inputs or c.feedthrough.outputs]
    held = [c.held_inputs for c in comps if c.held_inputs is not None]
    steps = [c.step for c in comps]
    t_num0, t_inc, t_den = time_form
    done = 0
    for k in range(n_steps + 1):
        t = (t_num0 + k * t_inc) / t_den   # == TimeBase.time_at(k), exactly
        if before_point is not None:
            before_point(t)
        for inputs, outputs in phase_a:
            if inputs is not None:
                set_real, instance, vrs, n, values, gather, transforms, name, _src = inputs
                values[:] = gather(table)
                for j, fac, off in transforms:
                    values[j] = values[j] * fac + off
                st = set_real(instance, vrs, n, values)
                if st > 1:
                    fail(name, "fmi2SetReal", t, st)
            if outputs is not None:
                get_real, instance, vrs, n, values, lo, hi, name = outputs
                st = get_real(instance, vrs, n, values)
                if st > 1:
                    fail(name, "fmi2GetReal", t, st)
                table[lo:hi] = values[:]  # a list first: slicing a ctypes array into a list item by item is 3x slower
        row = [t, *gather_row(table)]
        for j, fac, off in row_transforms:
            row[j] = row[j] * fac + off
        check_row(row, table, t)
        sink(row)
        if k == n_steps:
            break
        if should_stop is not None and should_stop():
            raise KeyboardInterrupt(f"stopped at t = {t!r} s on request")
        for set_real, instance, vrs, n, values, gather, transforms, name, _src in held:
            values[:] = gather(table)
            for j, fac, off in transforms:
                values[j] = values[j] * fac + off
            st = set_real(instance, vrs, n, values)
            if st > 1:
                fail(name, "fmi2SetReal", t, st)
        for do_step, instance, name, outputs in steps:
            st = do_step(instance, t, h, 1)
            if st > 1:
                fail(name, "fmi2DoStep", t, st)
            if outputs is not None:
                get_real, instance, vrs, n, values, lo, hi, name = outputs
                st = get_real(instance, vrs, n, values)
                if st > 1:
                    fail(name, "fmi2GetReal", t + h, st)
                table[lo:hi] = values[:]  # a list first: slicing a ctypes array into a list item by item is 3x slower
        done = k + 1
        if progress is not None:
            progress(done, n_steps)
    return done
