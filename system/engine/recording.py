"""What is recorded and bounded: the value table's layout, the recorded columns, the bounds.

Every connected output and every recorded variable has one slot in a flat list of floats (the
table). Slots are contiguous per component and phase, so one fmi2GetReal fills a slice. A row
is [t, recorded values...] in the columns' units; a non-finite value or a value outside its
bounds stops the run (SimulationError naming variable and time).
"""
from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field
from array import array
from operator import itemgetter
from typing import Callable, Iterator

from .checks import variable
from .configuration import Bound, Link, Probe
from .description import FmuDescription
from .errors import ConfigurationError, SimulationError

RECORDABLE = ("output", "local", "parameter", "calculatedParameter", "input")


def block_rows(data: bytes, columns: int) -> Iterator[list[float]]:
    """The rows of a block, the bytes of rows x ``columns`` doubles (the C stepping loop's), as
    lists [t, values...] for sinks that take rows one by one."""
    values = array("d")
    values.frombytes(data)
    for i in range(0, len(values), columns):
        yield values[i:i + columns].tolist()


@dataclass
class Layout:
    """Slots of the value table and which outputs each component delivers in which phase."""
    slot: dict[tuple[str, str], int] = field(default_factory=dict)
    feedthrough_outputs: dict[str, list[str]] = field(default_factory=dict)  # read right after inputs
    step_outputs: dict[str, list[str]] = field(default_factory=dict)         # read after doStep
    size: int = 0


def check_probes(descs: dict[str, FmuDescription], probes: list[Probe]) -> None:
    for p in probes:
        where = f"output {p.column!r}"
        if p.component not in descs:
            raise ConfigurationError(f"{where}: no component {p.component!r} "
                                     f"(components: {', '.join(descs)})")
        v = variable(descs, p.component, p.variable, where)
        if v.causality not in RECORDABLE:
            raise ConfigurationError(f"{where}: causality {v.causality!r} cannot be recorded")
        d = descs[p.component]
        d.scalar(p.variable, where)
        fmi3_integer = d.fmi_version == "3.0" and v.type == "Integer"   # read as a double (compat.fmi3_functions)
        if v.type != "Real" and not fmi3_integer:
            raise ConfigurationError(f"{where}: only Real variables (and the integers of FMI 3.0 FMUs) can be "
                                     f"recorded; {p.component}.{p.variable} is {d.fmi3_types.get(p.variable, v.type)}")


def layout(descs: dict[str, FmuDescription], order: list[str], links: list[Link],
           probes: list[Probe], resolve_feedthrough: bool) -> Layout:
    """Slots for every link source, then every probe; feedthrough outputs first when the
    algorithm resolves feedthrough within a communication point."""
    wanted: list[tuple[str, str]] = []
    for key in [(ln.src, ln.src_var) for ln in links] + [(p.component, p.variable) for p in probes]:
        if key not in wanted:
            wanted.append(key)
    lay = Layout()
    for name in order:
        outs = [v for (cn, v) in wanted if cn == name]
        ft = [v for v in outs if descs[name].is_feedthrough_output(v)] if resolve_feedthrough else []
        lay.feedthrough_outputs[name] = ft
        lay.step_outputs[name] = [v for v in outs if v not in ft]
    n = 0
    for phase in (lay.feedthrough_outputs, lay.step_outputs):
        for name in order:
            for v in phase[name]:
                lay.slot[(name, v)] = n
                n += 1
    lay.size = n
    return lay


def default_probes(links: list[Link]) -> list[Probe]:
    """Every connected output once, in link order."""
    out: list[Probe] = []
    seen = set()
    for ln in links:
        if (ln.src, ln.src_var) not in seen:
            seen.add((ln.src, ln.src_var))
            out.append(Probe(ln.src, ln.src_var))
    return out


def expand_outputs(descs: dict[str, FmuDescription], mappings: dict, items: list[str], where: str,
                   required: bool = True) -> list[str]:
    """Scenario outputs with wildcards ('comp.nis_*', '*.y') expanded over the outputs of the
    components (by contract name where a mapping gives one, else the FMU's name), in FMU order;
    a pattern that matches nothing is an error. Names without wildcards are kept as they are
    (checked later). With ``required`` False (optional_outputs) whatever matches no Real output
    is left out, names and patterns alike."""
    out: list[str] = []
    for item in items:
        if not isinstance(item, str) or not any(ch in item for ch in "*?["):
            if required or _has_output(descs, mappings, item):
                out.append(item)
            continue
        if "." not in item:
            raise ConfigurationError(f"{where}: output {item!r}: expected 'component.variable'")
        cpat, vpat = item.split(".", 1)
        hits = []
        for comp in [c for c in descs if fnmatch.fnmatchcase(c, cpat)]:
            contract = {vm.name: name for name, vm in mappings.get(comp, {}).items()}
            for v in descs[comp].md.modelVariables:
                name = contract.get(v.name, v.name)
                if v.causality == "output" and v.type == "Real" and v.name not in descs[comp].arrays \
                        and fnmatch.fnmatchcase(name, vpat):
                    hits.append(f"{comp}.{name}")
        if not hits and required:
            raise ConfigurationError(f"{where}: output pattern {item!r} matches no Real output "
                                     f"(components: {', '.join(descs)})")
        out += [h for h in hits if h not in out]
    return out


def _has_output(descs: dict, mappings: dict, item: str) -> bool:
    comp, _, name = item.partition(".")
    if comp not in descs:
        return False
    vm = mappings.get(comp, {}).get(name)
    fmu_name = vm.name if vm is not None else name
    return any(v.name == fmu_name and v.causality == "output" and v.type == "Real"
               for v in descs[comp].md.modelVariables)


class Recorder:
    """Builds rows from the table and checks them (finite, within bounds)."""

    def __init__(self, lay: Layout, probes: list[Probe], bounds: list[Bound]):
        self.columns = [p.column for p in probes]
        dup = sorted({c for c in self.columns if self.columns.count(c) > 1})
        if dup:
            raise ConfigurationError(f"outputs recorded twice: {', '.join(dup)}")
        self.slots = [lay.slot[(p.component, p.variable)] for p in probes]
        # (row index, factor, offset) of columns recorded in other units than the FMU's
        self.transforms = [(j + 1, p.factor, p.offset) for j, p in enumerate(probes)
                           if p.factor != 1.0 or p.offset != 0.0]
        self.bounds = []
        for b in bounds:
            key = (b.component, b.variable)
            if key not in lay.slot:
                raise ConfigurationError(f"bound on {b.label!r}: not a recorded or connected output")
            if not b.low <= b.high:
                raise ConfigurationError(f"bound on {b.label!r}: low {b.low!r} is above high {b.high!r}")
            self.bounds.append((b.label, lay.slot[key], b.low, b.high, b.factor, b.offset))

    def gather(self) -> Callable:
        """table -> tuple of recorded values."""
        s = self.slots
        if len(s) > 1:
            return itemgetter(*s)
        if s:
            return lambda t, i=s[0]: (t[i],)
        return lambda t: ()

    def check(self, row: list[float], table: list[float], t: float) -> None:
        # a finite sum means every value is finite (fast path); a non-finite one is checked per
        # value, since finite values such as 1e308 + 1e308 overflow the sum
        if not math.isfinite(sum(row)) and not all(map(math.isfinite, row)):
            bad = [self.columns[i] for i, x in enumerate(row[1:]) if not math.isfinite(x)]
            raise SimulationError(f"divergence at t = {t!r} s: non-finite value in {', '.join(bad[:6])}",
                                  bad[0].split(".")[0] if bad else None, t)
        for label, slot, lo, hi, fac, off in self.bounds:
            x = table[slot] * fac + off
            if not (lo <= x <= hi):
                raise SimulationError(f"divergence at t = {t!r} s: {label} = {x!r} is outside its "
                                      f"bounds [{lo!r}, {hi!r}]", label.split(".")[0], t)
