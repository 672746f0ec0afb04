"""Input signals from a CSV file (``run --input-file``), applied as FMPy's ``simulate_fmu`` does.

The file: a header line, the first column the time in seconds (non-decreasing; a time given
twice is a discontinuity), one column per input, ``component.variable`` (for a run of a single
FMU the bare variable name is accepted too). Values are numbers; a Boolean takes 0/1 or
true/false. What FMPy's ``Input`` class does (fmpy/simulation.py), and so this module:

* a continuous Real input is interpolated linearly between the samples; an Integer, Boolean,
  Enumeration or discrete Real input holds the value of the last sample at or before the time;
* before the first sample the first value is held, after the last sample the last one;
* at a time given twice the value after the discontinuity applies at the step that starts there
  (FMPy's ``after_event=True`` before each doStep), the one before it at initialisation.

The values are set at the start time in initialisation mode (after the parameters) and at every
communication point before the point's exchange, so a feedthrough output sees them at once.
Only inputs that no connection drives may be named (a connected input would be set twice).
"""
from __future__ import annotations

import csv
import math
from bisect import bisect_left
from pathlib import Path
from typing import Optional

from .errors import ConfigurationError

_TRUE, _FALSE = ("true", "1", "1.0"), ("false", "0", "0.0")


class Signal:
    """One input's samples and how they are applied."""

    def __init__(self, component: str, variable: str, kind: str, vr: int, continuous: bool,
                 times: list[float], values: list[float], fmi3_type: str = ""):
        self.component, self.variable, self.kind, self.vr = component, variable, kind, vr
        self.continuous, self.times, self.values, self.fmi3_type = continuous, times, values, fmi3_type

    def value(self, t: float, after_event: bool):
        """The value at ``t``: FMPy's Input.interpolate, step for step."""
        ts, vs, n = self.times, self.values, len(self.times)
        if n < 2:
            return self._typed(vs[0])
        i0 = bisect_left(ts, t)          # the first sample at or after t
        if i0 == 0:
            return self._typed(vs[0])    # hold the first value
        if i0 == n:
            return self._typed(vs[-1])   # hold the last value
        if not self.continuous:
            i = i0 - 1
            if after_event:
                while i + 1 < n and (ts[i + 1] < t or _close(t, ts[i + 1])):
                    i += 1
            return self._typed(vs[i])
        if _close(t, ts[i0]) and i0 < n - 1 and _close(ts[i0], ts[i0 + 1]):   # a discontinuity at t
            if after_event:
                while i0 < n - 1 and _close(ts[i0], ts[i0 + 1]):
                    i0 += 1
            return self._typed(vs[i0])
        t0, t1 = ts[i0 - 1], ts[i0]
        w0 = (t1 - t) / (t1 - t0)        # FMPy's weights, so the values are its own
        return w0 * vs[i0 - 1] + (1 - w0) * vs[i0]

    def _typed(self, v):
        if self.kind == "Boolean":
            return bool(v)
        if self.kind in ("Integer", "Enumeration"):
            return int(v)
        return float(v)


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b)            # FMPy's test (math.isclose, its default tolerance)


def _number(text: str, kind: str, where: str) -> float:
    s = text.strip()
    if kind == "Boolean":
        if s.lower() in _TRUE:
            return 1.0
        if s.lower() in _FALSE:
            return 0.0
        raise ConfigurationError(f"{where}: {text!r} is not a Boolean (expected 0/1 or true/false)")
    try:
        x = float(s)
    except ValueError:
        raise ConfigurationError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ConfigurationError(f"{where}: {text!r} is not a finite number")
    if kind in ("Integer", "Enumeration") and x != int(x):
        raise ConfigurationError(f"{where}: {text!r} is not an integer ({kind} input)")
    return x


def read(path: Path, descriptions: dict, connected: set, single: Optional[str] = None) -> list[Signal]:
    """The signals of ``path`` for the components ``descriptions`` (name -> FmuDescription);
    ``connected``: the (component, input) pairs a connection drives; ``single``: the only
    component of a one-FMU run (bare variable names mean it). ConfigurationError naming the file,
    the column or the line otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ConfigurationError(f"--input-file {path}: file not found (expected a CSV of time and inputs)")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    except (UnicodeDecodeError, csv.Error) as e:
        raise ConfigurationError(f"--input-file {path}: not a CSV text file ({e})") from None
    if len(rows) < 2:
        raise ConfigurationError(f"--input-file {path}: expected a header line (time, inputs...) and at least one row")
    header = [h.strip() for h in rows[0]]
    if len(header) < 2:
        raise ConfigurationError(f"--input-file {path}: the header names no input (expected time, then "
                                 f"'component.variable' columns)")
    columns = []
    for j, name in enumerate(header[1:], start=1):
        comp, dot, var = name.partition(".")
        if single is not None and (not dot or comp not in descriptions):
            comp, var = single, name
        where = f"--input-file {path}: column {j + 1} {name!r}"
        desc = descriptions.get(comp)
        if desc is None:
            raise ConfigurationError(f"{where}: no component {comp!r} (components: {', '.join(descriptions)}); "
                                     "expected 'component.variable'")
        v = desc.vars.get(var)
        if v is None or v.causality != "input":
            inputs = sorted(n for n, x in desc.vars.items() if x.causality == "input")
            raise ConfigurationError(f"{where}: {comp} has no input {var!r} "
                                     f"(inputs: {', '.join(inputs[:20]) or 'none'}{', ...' if len(inputs) > 20 else ''})")
        if (comp, var) in connected:
            raise ConfigurationError(f"{where}: {comp}.{var} is driven by a connection of the system; an "
                                     "input file sets only unconnected inputs (drop the connection in the scenario)")
        if v.type not in ("Real", "Integer", "Boolean", "Enumeration"):
            raise ConfigurationError(f"{where}: {comp}.{var} is a {v.type} input; the file sets numbers only")
        columns.append((comp, var, v, desc))
    times: list[float] = []
    values: list[list[float]] = [[] for _ in columns]
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise ConfigurationError(f"--input-file {path}: line {i} has {len(r)} values for {len(header)} columns")
        t = _number(r[0], "Real", f"--input-file {path}: line {i}, time")
        if times and t < times[-1]:
            raise ConfigurationError(f"--input-file {path}: line {i}: time {t!r} s is before the line above's "
                                     f"{times[-1]!r} s (times must not decrease)")
        times.append(t)
        for j, (comp, var, v, _) in enumerate(columns):
            values[j].append(_number(r[j + 1], v.type, f"--input-file {path}: line {i}, {comp}.{var}"))
    out = []
    for (comp, var, v, desc), vals in zip(columns, values):
        continuous = v.type == "Real" and (v.variability or "continuous") == "continuous"
        out.append(Signal(comp, var, v.type, v.valueReference, continuous, times, vals,
                          desc.fmi3_types.get(var, "")))
    return out


class InputSignals:
    """Signals applied to a master's instances (Master.signals)."""

    def __init__(self, signals: list[Signal], path: Path):
        self.signals = list(signals)
        self.path = Path(path)
        self.by_component: dict[str, list[Signal]] = {}
        for s in self.signals:
            self.by_component.setdefault(s.component, []).append(s)

    def apply(self, instances: dict, t: float, after_event: bool, component: Optional[str] = None) -> None:
        for comp, sigs in self.by_component.items():
            if component is not None and comp != component:
                continue
            slave = instances[comp].slave
            fmi3 = instances[comp].desc.fmi_version == "3.0"
            for s in sigs:
                x = s.value(t, after_event)
                if s.kind == "Real":
                    (slave.setFloat64 if fmi3 else slave.setReal)([s.vr], [x])
                elif s.kind == "Boolean":
                    slave.setBoolean([s.vr], [x])
                elif fmi3:
                    getattr(slave, f"set{'Int64' if s.fmi3_type == 'Enumeration' else s.fmi3_type}")([s.vr], [x])
                else:
                    slave.setInteger([s.vr], [x])

    def describe(self) -> str:
        return f"{self.path.name}: {', '.join(f'{s.component}.{s.variable}' for s in self.signals)}"
