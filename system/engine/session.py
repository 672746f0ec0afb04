"""A system held open for repeated and interactive runs: results in memory, FMUs reused.

A :class:`Session` instantiates the FMUs of a resolved system once. Every ``start`` after the
first resets them (fmi2Reset / fmi3Reset; an FMU whose reset fails gets new instances from then
on, master.Master.reset) and initialises them with the run's parameters, checked before any FMU
sees them; ``advance_to(k)`` steps the system to communication point k, handing the rows to the
sinks: a :class:`Trace` (the rows in memory, every ``every``-th one), an application's observer
(the metrics), or both. ``get`` reads any variable at the current point. A run started anew gives
the same rows, bit for bit, as a new master on the same system (tests/test_session.py).
"""
from __future__ import annotations

from array import array
from typing import Callable, Optional, Sequence

from .errors import ConfigurationError, SimulationError
from .formats import column_units


class Trace:
    """Rows [t, recorded values...] kept in memory as doubles, every ``every``-th point
    (``every`` = 1: all); ``columns`` and ``units`` name them. ``array()``: a numpy array
    (rows x columns); ``rows`` their number."""

    def __init__(self, columns: list[str], units: dict[str, str], every: int = 1):
        if every < 1:
            raise ConfigurationError(f"a trace keeps every n-th point, n >= 1 (got {every})")
        self.columns = list(columns)
        self.units = dict(units)
        self.every = int(every)
        self.n = len(self.columns)
        self._values = array("d")
        self._seen = 0          # points offered, kept or not

    def __call__(self, row: list[float]) -> None:
        if self._seen % self.every == 0:
            self._values.extend(row)
        self._seen += 1

    def block(self, data: bytes) -> None:
        rows = len(data) // (8 * self.n)
        if self.every == 1:
            self._values.frombytes(data)
        else:
            block = array("d")
            block.frombytes(data)
            first = (-self._seen) % self.every   # the first row of the block to keep
            for r in range(first, rows, self.every):
                self._values.extend(block[r * self.n:(r + 1) * self.n])
        self._seen += rows

    @property
    def rows(self) -> int:
        return len(self._values) // self.n

    def array(self):
        import numpy as np
        return np.frombuffer(self._values, dtype=np.float64).reshape(-1, self.n).copy()


class Tee:
    """Rows and blocks to several sinks; ``skip_first`` drops the first row (the point a
    continued advance stands at, whose row the sinks already have)."""

    def __init__(self, sinks: Sequence, columns: int, skip_first: bool = False):
        self.sinks = [s for s in sinks if s is not None]
        self.columns = columns
        self.skip = skip_first
        self.calls = [s for s in self.sinks]
        self.blocks = [getattr(s, "block", None) or _rows_of(s, columns) for s in self.sinks]

    def __call__(self, row: list[float]) -> None:
        if self.skip:
            self.skip = False
            return
        for s in self.calls:
            s(row)

    def block(self, data: bytes) -> None:
        if self.skip:
            self.skip = False
            data = data[8 * self.columns:]
            if not data:
                return
        for b in self.blocks:
            b(data)


class ObserverSink:
    """An application's observer (postprocess.Observer) as a row and block sink."""

    def __init__(self, observer, columns: int):
        self.observe, self.observe_block, self.columns = observer.observe, observer.observe_block, columns

    def __call__(self, row) -> None:
        self.observe(row)

    def block(self, data: bytes) -> None:
        self.observe_block(data, self.columns)


def _rows_of(sink, columns: int) -> Callable[[bytes], None]:
    from .recording import block_rows

    def block(data: bytes) -> None:
        for row in block_rows(data, columns):
            sink(row)
    return block


class Session:
    """One resolved system (scenario.ResolvedSystem), its FMUs instantiated once."""

    def __init__(self, system, algorithm: Optional[str] = None, record=None):
        self.system = system
        self.master = system.master(algorithm=algorithm, record=record)
        self.columns = ["time", *self.master.record_names]
        self.units = column_units(system, self.master.record_names)
        self.k: Optional[int] = None     # the point the system stands at; None before start
        self.stop_time: Optional[float] = None
        self.runs = 0                    # starts so far (the first instantiates, later ones reset)
        self._rows_out = False           # the row of point k has been handed on

    # ------------------------------------------------------------------ lifecycle
    def start(self, parameters: Optional[dict] = None, seed: Optional[int] = None,
              stop_time: Optional[float] = None) -> None:
        """A new run from the start time: ``parameters`` ({component: {contract name: value}})
        over the scenario's, ``seed`` (default the scenario's); ``stop_time`` is what the FMUs are
        told (None: no stop time, for interactive use)."""
        self.master.configure(self.system.parameters_for(parameters, seed))
        if stop_time is not None:
            self.master.steps_for(stop_time)   # a whole number of steps, or ConfigurationError
        self.k = None
        self.master.start(stop_time)
        self.k, self.stop_time, self._rows_out = 0, stop_time, False
        self.runs += 1

    def steps_to(self, t: float) -> int:
        return self.master.steps_for(t)

    def time(self) -> float:
        return self.master.time_at(self.k or 0)

    def advance_to(self, k: int, sinks: Sequence, progress=None, should_stop=None) -> int:
        """Step to point ``k``; every row from the current point (unless already handed on) to
        ``k`` goes to each of ``sinks``. Returns the steps done."""
        if self.k is None:
            raise SimulationError("the session is not started (start() first)", None, 0.0)
        if k < self.k:
            raise ConfigurationError(f"point {k} is behind the current one ({self.k}); start() again to rerun")
        if self.stop_time is not None and k > self.master.steps_for(self.stop_time):
            raise ConfigurationError(f"t = {self.master.time_at(k)!r} s is after the run's stop time "
                                     f"{self.stop_time!r} s (the FMUs were told it: a longer stop_time to go further)")
        tee = Tee(sinks, len(self.columns), skip_first=self._rows_out)
        k0 = self.k
        try:
            done = self.master.advance(k0, k, tee, progress, should_stop)
        except BaseException:
            self.k = None      # mid-step: only a new start() makes the state known again
            raise
        self.k, self._rows_out = k, True
        return done

    def close(self) -> None:
        self.master.close()
        self.k = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ variables
    def get(self, names: Sequence[str]) -> list:
        """The current values of ``component.variable`` names (FMU names; any type; a mapped
        contract name of a swapped FMU in contract units)."""
        out = []
        for item in names:
            comp, _, var = item.partition(".")
            inst = self.master.instances.get(comp)
            if inst is None or inst.slave is None:
                raise ConfigurationError(f"{item!r}: no component {comp!r} running "
                                         f"(components: {', '.join(self.master.order)})")
            vm = self.system.mappings.get(comp, {}).get(var)
            fmu_var = vm.name if vm is not None else var
            v = inst.desc.vars.get(fmu_var)
            if v is None:
                raise ConfigurationError(f"{item!r}: {comp} has no variable {fmu_var!r}")
            value = _read(inst, v)
            if vm is not None and v.type == "Real":
                value = vm.factor * value + vm.offset
            out.append(value)
        return out


def _read(inst, v):
    s, vr = inst.slave, [v.valueReference]
    fmi3 = inst.desc.fmi_version == "3.0"
    if v.type == "Real":
        return (s.getFloat64 if fmi3 else s.getReal)(vr)[0]
    if v.type in ("Integer", "Enumeration"):
        return (s.getInt64 if fmi3 and v.type == "Enumeration" else s.getInt32 if fmi3 else s.getInteger)(vr)[0]
    if v.type == "Boolean":
        return bool(s.getBoolean(vr)[0])
    return s.getString(vr)[0]

