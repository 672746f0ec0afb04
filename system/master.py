"""Fixed-step FMI 2.0 co-simulation master on fmpy's FMU2Slave.

The master knows FMI and SSP, not quadrotors. Given components (an FMU file,
parameter values, an optional variable mapping) and connections, it

1. checks every connection before anything runs: both variables exist (with
   close-match suggestions), causality output -> input, same type, compatible
   units (SI base exponents and scale, with the connection's linear transform);
2. refuses a cycle of direct feedthrough (from each FMU's ModelStructure),
   naming the loop;
3. instantiates, applies parameters, initialises with start values propagated
   along connections, and steps at a fixed communication step counted in
   integers (t_k = k * step exactly, 10 s at 0.01 s is 1000 steps ending at 10.0);
4. frees every FMU and extracted folder on every exit path.

Algorithms (docs/master.md):

* ``gauss-seidel`` (default). At each communication point t_k the components
  are visited one after another in a deterministic order; each reads the
  values its predecessors just produced. Outputs that an FMU declares as
  depending directly on inputs are read right after their inputs are set, so
  a chain sensor -> filter -> controller is resolved within the same t_k.
  Then every component steps from t_k to t_k+1 with its inputs held at t_k.
  The default order is a topological order of the direct-feedthrough graph
  (ties: SSD order); a scenario may give another, which must respect it.
* ``jacobi``: every component steps on the values all components had after
  the previous step (as libcosim and fmpy's simulate_ssp do): a direct
  feedthrough link then adds one step of delay.

Hot path: per component and phase one batched fmi2SetReal / fmi2GetReal on
preallocated ctypes arrays, calling fmpy's loaded C functions directly.
"""
from __future__ import annotations

import ctypes
import difflib
import math
import os
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass, field
from fractions import Fraction
from operator import itemgetter
from pathlib import Path
from typing import Any, Callable, Iterable, Optional

ALGORITHMS = ("gauss-seidel", "jacobi")

# units that third-party FMUs commonly use without defining them:
# name -> (exponents kg, m, s, A, K, mol, cd, rad), factor to SI, offset
_KNOWN_UNITS = {
    "deg": ((0, 0, 0, 0, 0, 0, 0, 1), math.pi / 180.0, 0.0),
    "deg/s": ((0, 0, -1, 0, 0, 0, 0, 1), math.pi / 180.0, 0.0),
    "deg/s2": ((0, 0, -2, 0, 0, 0, 0, 1), math.pi / 180.0, 0.0),
    "rpm": ((0, 0, -1, 0, 0, 0, 0, 1), 2.0 * math.pi / 60.0, 0.0),
    "mm": ((0, 1, 0, 0, 0, 0, 0, 0), 1e-3, 0.0),
    "cm": ((0, 1, 0, 0, 0, 0, 0, 0), 1e-2, 0.0),
    "km": ((0, 1, 0, 0, 0, 0, 0, 0), 1e3, 0.0),
    "ft": ((0, 1, 0, 0, 0, 0, 0, 0), 0.3048, 0.0),
    "km/h": ((0, 1, -1, 0, 0, 0, 0, 0), 1.0 / 3.6, 0.0),
    "g": ((1, 0, 0, 0, 0, 0, 0, 0), 1e-3, 0.0),
    "kN": ((1, 1, -2, 0, 0, 0, 0, 0), 1e3, 0.0),
    "mN.m": ((1, 2, -2, 0, 0, 0, 0, 0), 1e-3, 0.0),
    "ms": ((0, 0, 1, 0, 0, 0, 0, 0), 1e-3, 0.0),
    "degC": ((0, 0, 0, 0, 1, 0, 0, 0), 1.0, 273.15),
}


class ConfigurationError(ValueError):
    """The system cannot run as configured; the message says what and where."""


class SimulationError(RuntimeError):
    """A component failed or the run diverged; carries where and when."""

    def __init__(self, message: str, component: str | None = None, time: float | None = None,
                 log: Iterable[str] = ()):
        self.component = component
        self.time = time
        self.log = list(log)
        text = message
        if self.log:
            text += "\n  FMU log:\n    " + "\n    ".join(self.log[-8:])
        super().__init__(text)


@dataclass
class VarMap:
    """Scenario mapping of a contract variable onto an FMU variable.

    contract value = factor * FMU value + offset (both directions).
    """
    name: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class ComponentConfig:
    name: str
    fmu: Path
    parameters: dict[str, Any] = field(default_factory=dict)
    mapping: dict[str, VarMap] = field(default_factory=dict)
    origin: str = ""   # where the FMU choice came from, for messages


@dataclass
class Link:
    """A resolved connection between FMU variables (after scenario mapping)."""
    src: str
    src_var: str
    dst: str
    dst_var: str
    factor: float = 1.0
    offset: float = 0.0
    label: str = ""


# ----------------------------------------------------------------------------- FMU files
def safe_extract(fmu: Path, dest: Path) -> None:
    """Extract an FMU, refusing absolute paths or paths escaping ``dest`` (zip slip)."""
    dest = dest.resolve()
    with zipfile.ZipFile(fmu) as zf:
        for info in zf.infolist():
            name = info.filename
            if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
                raise ConfigurationError(f"{fmu}: archive member {name!r} has an absolute path; refused")
            target = (dest / name).resolve()
            if target != dest and dest not in target.parents:
                raise ConfigurationError(f"{fmu}: archive member {name!r} escapes the extraction folder; refused")
        zf.extractall(dest)


# ----------------------------------------------------------------------------- FMU logging
# fmpy's logger proxy (fmpy.logging.addLoggerProxy) formats the variadic message in C and then
# calls ONE process-wide Python logger: the one registered last. If that Python callback is
# garbage-collected, the next message from any FMU in the process jumps into freed memory.
# So the master registers a single, never-freed callback and tells its masters apart by the
# componentEnvironment pointer (an id per Master), re-registering it before every instantiation.
_LOG_SINKS: dict[int, list] = {}
_LOG_IDS = iter(range(1, 1 << 62))
_LOG_CALLBACK: list = []  # the immortal CFUNCTYPE object


def _log_dispatch(env, instance, status, category, message):
    try:
        sink = _LOG_SINKS.get(int(env or 0))
        if sink is None:
            return
        text = message.decode("utf-8", "replace") if message else ""
        name = instance.decode("utf-8", "replace") if instance else "?"
        sink.append((name, int(status), text.strip()))
        if len(sink) > 2000:
            del sink[:1000]
    except Exception:  # never raise into C
        pass


def _callbacks(log_id: int):
    """A fresh fmi2CallbackFunctions routed to the process-wide logger (see above)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy
    if not _LOG_CALLBACK:
        _LOG_CALLBACK.append(fmi2CallbackLoggerTYPE(_log_dispatch))
        _LOG_CALLBACK.append(fmi2CallbackAllocateMemoryTYPE(calloc))
        _LOG_CALLBACK.append(fmi2CallbackFreeMemoryTYPE(free))
    cb = fmi2CallbackFunctions()
    cb.logger = _LOG_CALLBACK[0]
    cb.allocateMemory = _LOG_CALLBACK[1]
    cb.freeMemory = _LOG_CALLBACK[2]
    cb.componentEnvironment = log_id
    addLoggerProxy(ctypes.byref(cb))   # a fresh struct: makes our immortal callback the target
    return cb


def exit_process(code: int) -> None:
    """Leave the process with ``code`` once its work is written (docs/reliability.md).

    Native destructors of FMU libraries (pythonfmu 0.7.0's exit-time finaliser) have been seen to
    abort an interpreter at exit, after everything was written, turning a success into a crash.
    Temporary folders are removed first, as atexit would, then the process ends at once.
    """
    _cleanup_cache()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(int(code))


def reset_fmpy_logger() -> None:
    """Point fmpy's logger proxy back at the never-freed callback (after code that registered
    a short-lived one, e.g. a test); messages of FMUs no master owns are then dropped."""
    _callbacks(0)


_EXTRACTED: dict[tuple, Path] = {}
_CACHE_ROOT: list[Path] = []
# loaded FMU2Slave objects whose instance was freed, per extraction folder: reusing them
# reuses the loaded library and its ctypes prototypes instead of loading them again per run
_SLAVE_POOL: dict[str, list] = {}


def _cleanup_cache() -> None:
    _SLAVE_POOL.clear()
    for root in _CACHE_ROOT:
        shutil.rmtree(root, ignore_errors=True)
    _CACHE_ROOT.clear()
    _EXTRACTED.clear()


def _remove_orphaned_roots() -> None:
    """Remove extraction roots of processes that no longer exist (killed workers skip atexit)."""
    import re
    for root in Path(tempfile.gettempdir()).glob("qcosim_fmus_*"):
        m = re.match(r"qcosim_fmus_(\d+)_", root.name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)
        except ProcessLookupError:
            shutil.rmtree(root, ignore_errors=True)
        except OSError:
            pass


def extracted(fmu: Path) -> Path:
    """The FMU extracted once per process and FMU version (path, mtime, size).

    pythonfmu binaries start a thread that keeps their library loaded, so every new
    extraction folder would map one more copy of it into the process: reusing the
    folder makes repeated runs reuse the loaded library (memory stays flat over
    hundreds of runs). The cache folder is removed when the process exits.
    """
    import atexit
    fmu = Path(fmu).resolve()
    st = fmu.stat()
    key = (str(fmu), st.st_mtime_ns, st.st_size)
    hit = _EXTRACTED.get(key)
    if hit is not None and (hit / "modelDescription.xml").is_file():
        return hit
    if not _CACHE_ROOT:
        _remove_orphaned_roots()
        _CACHE_ROOT.append(Path(tempfile.mkdtemp(prefix=f"qcosim_fmus_{os.getpid()}_")))
        atexit.register(_cleanup_cache)
    dest = _CACHE_ROOT[0] / f"{len(_EXTRACTED):03d}_{fmu.stem}"
    part = dest.with_name(dest.name + ".part")
    shutil.rmtree(part, ignore_errors=True)
    part.mkdir(parents=True)
    try:
        safe_extract(fmu, part)
    except BaseException:
        shutil.rmtree(part, ignore_errors=True)
        raise
    part.rename(dest)
    _EXTRACTED[key] = dest
    return dest


def load_description(fmu: Path, who: str):
    """Read and check a modelDescription: FMI 2.0 with co-simulation."""
    from fmpy import read_model_description
    if not fmu.is_file():
        raise ConfigurationError(f"{who}: FMU file {fmu} does not exist")
    if not zipfile.is_zipfile(fmu):
        raise ConfigurationError(f"{who}: {fmu} is not an FMU (not a zip archive)")
    try:
        with zipfile.ZipFile(fmu) as zf:
            if "modelDescription.xml" not in zf.namelist():
                raise ConfigurationError(f"{who}: {fmu} is not an FMU (no modelDescription.xml)")
            from lxml import etree
            root = etree.fromstring(zf.read("modelDescription.xml"))
        version = root.get("fmiVersion")
        if version != "2.0":
            raise ConfigurationError(f"{who}: {fmu} is FMI {version}; this master runs FMI 2.0 only")
        md = read_model_description(str(fmu), validate=False)
    except ConfigurationError:
        raise
    except Exception as e:
        raise ConfigurationError(f"{who}: {fmu}: cannot read modelDescription.xml: {e}") from None
    if md.fmiVersion != "2.0":
        raise ConfigurationError(f"{who}: {fmu} is FMI {md.fmiVersion}; this master runs FMI 2.0 only")
    if md.coSimulation is None:
        raise ConfigurationError(f"{who}: {fmu} does not support co-simulation (model exchange only)")
    return md


def _unit_info(md, unit: Optional[str]):
    if not unit:
        return None
    for u in md.unitDefinitions:
        if u.name == unit and u.baseUnit is not None:
            b = u.baseUnit
            exps = tuple(int(getattr(b, k, 0) or 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
            return exps, float(b.factor or 1.0), float(b.offset or 0.0)
    from components.common.units import BASE_UNITS, SCALED  # our own SI table
    if unit in BASE_UNITS:
        e = BASE_UNITS[unit]
        return (tuple(e.get(k, 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")),
                SCALED.get(unit, 1.0), 0.0)
    return _KNOWN_UNITS.get(unit)


# ----------------------------------------------------------------------------- runtime
class _Comp:
    """Runtime state of one instantiated component."""

    def __init__(self, cfg: ComponentConfig, md, index: int):
        self.cfg = cfg
        self.name = cfg.name
        self.md = md
        self.index = index
        self.vars = {v.name: v for v in md.modelVariables}
        self.slave = None
        self.unzip: Optional[str] = None
        self.initialized = False
        # output name -> set of input names it depends on directly (None = all inputs)
        inputs = {v.name for v in md.modelVariables if v.causality == "input"}
        self.feedthrough: dict[str, set[str]] = {}
        for u in md.outputs:
            if u.dependencies is None:
                self.feedthrough[u.variable.name] = set(inputs)
            else:
                self.feedthrough[u.variable.name] = {d.name for d in u.dependencies if d.name in inputs}
        for v in md.modelVariables:
            if v.causality == "output" and v.name not in self.feedthrough:
                self.feedthrough[v.name] = set(inputs)  # not listed: FMI says depends on all

    def ft_inputs(self) -> set[str]:
        out: set[str] = set()
        for deps in self.feedthrough.values():
            out |= deps
        return out


class _Batch:
    """Preallocated ctypes arrays for one batched get/set."""

    def __init__(self, vrs: list[int]):
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference
        n = len(vrs)
        self.n = n
        self.vr = (fmi2ValueReference * n)(*vrs)
        self.val = (fmi2Real * n)()

    _protos = None

    @staticmethod
    def fast(fn, kind: str):
        """The same C function as ``fn`` through a ctypes prototype that keeps the GIL.

        fmpy loads FMU libraries with CDLL, whose calls release the GIL; a pythonfmu FMU
        takes it straight back (PyGILState_Ensure) to run its Python code, so every call
        pays a GIL hand-over. Same function, same arguments, same result. ``kind``: "set",
        "get" or "step"; falls back to ``fn`` if it is not a ctypes function pointer.
        """
        if _Batch._protos is None:
            from fmpy.fmi2 import fmi2Real, fmi2ValueReference
            c_int, c_void_p = ctypes.c_int, ctypes.c_void_p
            vr, val = ctypes.POINTER(fmi2ValueReference), ctypes.POINTER(fmi2Real)
            rw = ctypes.PYFUNCTYPE(c_int, c_void_p, vr, ctypes.c_size_t, val)
            _Batch._protos = {"set": rw, "get": rw,
                              "step": ctypes.PYFUNCTYPE(c_int, c_void_p, ctypes.c_double,
                                                        ctypes.c_double, c_int)}
        try:
            return _Batch._protos[kind](ctypes.cast(fn, ctypes.c_void_p).value)
        except Exception:
            return fn


class Master:
    """Fixed-step master; see the module docstring."""

    def __init__(self, components: list[ComponentConfig], links: list[Link], step: float = 0.01,
                 algorithm: str = "gauss-seidel", order: Optional[list[str]] = None,
                 record: Optional[list[str]] = None, start_time: float = 0.0,
                 bounds: Optional[dict[str, tuple[float, float]]] = None):
        if algorithm not in ALGORITHMS:
            raise ConfigurationError(f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise ConfigurationError(f"communication step {step!r} must be a positive number of seconds")
        self.step_size = float(step)
        self._step_frac = Fraction(repr(float(step))).limit_denominator(10**9)
        self.algorithm = algorithm
        self.start_time = float(start_time)
        self.configs = components
        self.links = links
        self.record_request = record
        self.bounds = dict(bounds or {})
        self.warnings: list[str] = []
        self.log: list[tuple[str, int, str]] = []
        names = [c.name for c in components]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ConfigurationError(f"component names used twice: {', '.join(sorted(dup))}")
        self.comps: dict[str, _Comp] = {}
        for i, cfg in enumerate(components):
            md = load_description(Path(cfg.fmu), f"component {cfg.name}{cfg.origin}")
            self.comps[cfg.name] = _Comp(cfg, md, i)
        self._check_links()
        self._check_parameters()
        self.order = self._derive_order(order)
        self._plan()

    # ------------------------------------------------------------------ checks
    def _var(self, comp: str, var: str, what: str, label: str):
        c = self.comps[comp]
        if var not in c.vars:
            close = difflib.get_close_matches(var, list(c.vars), n=3, cutoff=0.6)
            hint = f"; did you mean {', '.join(repr(x) for x in close)}?" if close else ""
            raise ConfigurationError(
                f"connection {label}: component {comp!r} ({Path(c.cfg.fmu).name}) has no variable "
                f"{var!r}{hint}")
        return c.vars[var]

    def _check_links(self) -> None:
        for ln in self.links:
            for comp in (ln.src, ln.dst):
                if comp not in self.comps:
                    raise ConfigurationError(f"connection {ln.label}: no component {comp!r} "
                                             f"(components: {', '.join(self.comps)})")
            sv = self._var(ln.src, ln.src_var, "output", ln.label)
            dv = self._var(ln.dst, ln.dst_var, "input", ln.label)
            if sv.causality != "output":
                raise ConfigurationError(
                    f"connection {ln.label}: {ln.src}.{ln.src_var} has causality {sv.causality!r}, "
                    "expected 'output'")
            if dv.causality != "input":
                raise ConfigurationError(
                    f"connection {ln.label}: {ln.dst}.{ln.dst_var} has causality {dv.causality!r}, "
                    "expected 'input'")
            if sv.type != dv.type:
                raise ConfigurationError(
                    f"connection {ln.label}: type mismatch, {ln.src}.{ln.src_var} is {sv.type} and "
                    f"{ln.dst}.{ln.dst_var} is {dv.type}")
            if sv.type != "Real":
                raise ConfigurationError(
                    f"connection {ln.label}: only Real connections are supported ({sv.type} given)")
            self._check_units(ln, sv, dv)
        targets: dict[tuple[str, str], str] = {}
        for ln in self.links:
            key = (ln.dst, ln.dst_var)
            if key in targets:
                raise ConfigurationError(
                    f"input {ln.dst}.{ln.dst_var} is driven twice: by {targets[key]} and by {ln.label}")
            targets[key] = ln.label

    def _check_units(self, ln: Link, sv, dv) -> None:
        us, ut = sv.unit or (sv.declaredType.unit if sv.declaredType else None), \
            dv.unit or (dv.declaredType.unit if dv.declaredType else None)
        if not us or not ut:
            missing = f"{ln.src}.{ln.src_var}" if not us else f"{ln.dst}.{ln.dst_var}"
            self.warnings.append(f"connection {ln.label}: {missing} declares no unit; not checked")
            return
        a = _unit_info(self.comps[ln.src].md, us)
        b = _unit_info(self.comps[ln.dst].md, ut)
        if a is None or b is None:
            if us == ut and ln.factor == 1.0 and ln.offset == 0.0:
                return
            unknown = us if a is None else ut
            raise ConfigurationError(
                f"connection {ln.label}: unit {unknown!r} is not defined by its FMU and not known to "
                f"the master; cannot check {us!r} -> {ut!r}")
        (ea, fa, oa), (eb, fb, ob) = a, b
        if ea != eb:
            raise ConfigurationError(
                f"connection {ln.label}: unit mismatch, {ln.src}.{ln.src_var} is in {us!r} and "
                f"{ln.dst}.{ln.dst_var} is in {ut!r} (different dimensions)")
        # target = f*source + o must satisfy fb*target + ob == fa*source + oa
        ok = (math.isclose(fb * ln.factor, fa, rel_tol=1e-9)
              and math.isclose(fb * ln.offset + ob, oa, rel_tol=1e-9, abs_tol=1e-12))
        if not ok:
            need_f, need_o = fa / fb, (oa - ob) / fb
            raise ConfigurationError(
                f"connection {ln.label}: unit mismatch, {ln.src}.{ln.src_var} is in {us!r} and "
                f"{ln.dst}.{ln.dst_var} is in {ut!r}; the conversion needs factor={need_f!r}, "
                f"offset={need_o!r} (map the variable with factor/offset in the scenario)")

    def _check_parameters(self) -> None:
        for c in self.comps.values():
            for pname, value in c.cfg.parameters.items():
                fmu_name = c.cfg.mapping[pname].name if pname in c.cfg.mapping else pname
                if fmu_name not in c.vars:
                    close = difflib.get_close_matches(fmu_name, [v for v, mv in c.vars.items()
                                                                 if mv.causality in ("parameter", "input")],
                                                      n=3, cutoff=0.6)
                    hint = f"; did you mean {', '.join(repr(x) for x in close)}?" if close else ""
                    raise ConfigurationError(
                        f"component {c.name} ({Path(c.cfg.fmu).name}): no parameter {fmu_name!r}{hint}")
                v = c.vars[fmu_name]
                if v.causality not in ("parameter", "input"):
                    raise ConfigurationError(
                        f"component {c.name}: {fmu_name!r} has causality {v.causality!r}; only parameters "
                        "and inputs can be set")
                if v.variability == "constant":
                    raise ConfigurationError(f"component {c.name}: {fmu_name!r} is a constant")
                where = f"component {c.name}: parameter {fmu_name!r}"
                if v.type == "Real":
                    if isinstance(value, bool) or not isinstance(value, (int, float)):
                        raise ConfigurationError(f"{where} expects a number (Real), got {value!r}")
                    x = float(value)
                    if not math.isfinite(x):
                        raise ConfigurationError(f"{where} must be finite, got {value!r}")
                    lo = float(v.min) if v.min is not None else None
                    hi = float(v.max) if v.max is not None else None
                    if lo is not None and x < lo:
                        raise ConfigurationError(f"{where} = {x!r} is below its declared minimum {lo!r}"
                                                 f"{' [' + v.unit + ']' if v.unit else ''}")
                    if hi is not None and x > hi:
                        raise ConfigurationError(f"{where} = {x!r} is above its declared maximum {hi!r}"
                                                 f"{' [' + v.unit + ']' if v.unit else ''}")
                elif v.type in ("Integer", "Enumeration"):
                    if isinstance(value, bool) or not isinstance(value, int):
                        raise ConfigurationError(f"{where} expects an integer, got {value!r}")
                    if v.min is not None and value < int(v.min):
                        raise ConfigurationError(f"{where} = {value} is below its declared minimum {v.min}")
                    if v.max is not None and value > int(v.max):
                        raise ConfigurationError(f"{where} = {value} is above its declared maximum {v.max}")
                elif v.type == "Boolean":
                    if not isinstance(value, bool):
                        raise ConfigurationError(f"{where} expects true or false, got {value!r}")
                elif v.type == "String":
                    if not isinstance(value, str):
                        raise ConfigurationError(f"{where} expects a string, got {value!r}")

    # ------------------------------------------------------------------ ordering
    def _ft_edges(self) -> dict[str, set[str]]:
        """Component graph: A -> B when B must read A's value within the same t_k."""
        edges: dict[str, set[str]] = {n: set() for n in self.comps}
        for ln in self.links:
            src, dst = self.comps[ln.src], self.comps[ln.dst]
            if src.feedthrough.get(ln.src_var) and ln.dst_var in dst.ft_inputs():
                edges[ln.src].add(ln.dst)
        return edges

    def _find_loop(self) -> Optional[list[str]]:
        """A cycle of direct feedthrough at variable level, or None."""
        graph: dict[tuple, list[tuple]] = {}
        for ln in self.links:
            graph.setdefault((ln.src, ln.src_var), []).append((ln.dst, ln.dst_var))
        for c in self.comps.values():
            for out, deps in c.feedthrough.items():
                for d in deps:
                    graph.setdefault((c.name, d), []).append((c.name, out))
        color: dict[tuple, int] = {}
        stack: list[tuple] = []

        def visit(node):
            color[node] = 1
            stack.append(node)
            for nxt in graph.get(node, []):
                if color.get(nxt) == 1:
                    return stack[stack.index(nxt):] + [nxt]
                if color.get(nxt) is None:
                    found = visit(nxt)
                    if found:
                        return found
            stack.pop()
            color[node] = 2
            return None

        for node in sorted(graph):
            if color.get(node) is None:
                found = visit(node)
                if found:
                    return [f"{a}.{b}" for a, b in found]
        return None

    def _derive_order(self, order: Optional[list[str]]) -> list[str]:
        loop = self._find_loop()
        if loop:
            raise ConfigurationError("algebraic loop: a cycle of direct feedthrough "
                                     + " -> ".join(loop) + "; break it with a component whose outputs "
                                     "do not depend directly on its inputs")
        edges = self._ft_edges()
        if order is not None:
            unknown = [n for n in order if n not in self.comps]
            missing = [n for n in self.comps if n not in order]
            if unknown or missing or len(set(order)) != len(order):
                raise ConfigurationError(
                    f"order {order}: must list each component exactly once "
                    f"(unknown: {unknown or 'none'}, missing: {missing or 'none'})")
            pos = {n: i for i, n in enumerate(order)}
            for a, targets in edges.items():
                for b in targets:
                    if pos[a] > pos[b]:
                        raise ConfigurationError(
                            f"order {order}: {b} reads an output of {a} that depends directly on "
                            f"{a}'s inputs, so {a} must come before {b}")
            return list(order)
        indeg = {n: 0 for n in self.comps}
        for a, targets in edges.items():
            for b in targets:
                indeg[b] += 1
        ready = [n for n in self.comps if indeg[n] == 0]
        out = []
        while ready:
            ready.sort(key=lambda n: self.comps[n].index)  # ties: SSD order
            n = ready.pop(0)
            out.append(n)
            for b in sorted(edges[n]):
                indeg[b] -= 1
                if indeg[b] == 0:
                    ready.append(b)
        if len(out) != len(self.comps):
            rest = [n for n in self.comps if n not in out]
            raise ConfigurationError(f"components {rest} feed each other through direct feedthrough of "
                                     "different variables; give an explicit order")
        return out

    # ------------------------------------------------------------------ planning
    def _plan(self) -> None:
        """Allocate table slots and per-component batches."""
        gs = self.algorithm == "gauss-seidel"
        wanted: list[tuple[str, str]] = []
        for ln in self.links:
            if (ln.src, ln.src_var) not in wanted:
                wanted.append((ln.src, ln.src_var))
        self.record_names: list[str] = []
        if self.record_request is None:
            rec = list(wanted)
        else:
            rec = []
            for item in self.record_request:
                if "." not in item:
                    raise ConfigurationError(f"output {item!r}: expected 'component.variable'")
                comp, var = item.split(".", 1)
                if comp not in self.comps:
                    raise ConfigurationError(f"output {item!r}: no component {comp!r} "
                                             f"(components: {', '.join(self.comps)})")
                mp = self.comps[comp].cfg.mapping
                fmu_var = mp[var].name if var in mp else var
                v = self._var(comp, fmu_var, "output", f"output {item!r}")
                if v.causality not in ("output", "local", "parameter", "calculatedParameter", "input"):
                    raise ConfigurationError(f"output {item!r}: causality {v.causality!r} cannot be recorded")
                if v.type != "Real":
                    raise ConfigurationError(f"output {item!r}: only Real variables can be recorded")
                rec.append((comp, fmu_var))
                if (comp, fmu_var) not in wanted:
                    wanted.append((comp, fmu_var))
        # slot allocation: contiguous per component and phase
        self.slot: dict[tuple[str, str], int] = {}
        self._phase_outputs: dict[str, dict[str, list[str]]] = {}
        for name in self.order:
            c = self.comps[name]
            outs = [v for (cn, v) in wanted if cn == name]
            ft = [v for v in outs if self._is_ft_output(c, v)]
            nft = [v for v in outs if v not in ft]
            if not gs:
                ft, nft = [], outs
            self._phase_outputs[name] = {"ft": ft, "nft": nft}
        n = 0
        for phase in ("ft", "nft"):
            for name in self.order:
                for v in self._phase_outputs[name][phase]:
                    self.slot[(name, v)] = n
                    n += 1
        self.table = [0.0] * n
        # names of recorded columns, in the contract's names when mapped
        self.record_slots = [self.slot[k] for k in rec]
        inv = {}
        for c in self.comps.values():
            for contract, vm in c.cfg.mapping.items():
                inv[(c.name, vm.name)] = contract
        self.record_names = [f"{comp}.{inv.get((comp, var), var)}" for comp, var in rec]
        # recorded values are in the contract's units: contract = factor * FMU value + offset
        self._rec_tf = []
        for j, (comp, var) in enumerate(rec):
            contract = inv.get((comp, var))
            if contract is not None:
                vm = self.comps[comp].cfg.mapping[contract]
                if vm.factor != 1.0 or vm.offset != 0.0:
                    self._rec_tf.append((j + 1, vm.factor, vm.offset))
        # per-component plans
        incoming: dict[str, list[Link]] = {n: [] for n in self.comps}
        for ln in self.links:
            incoming[ln.dst].append(ln)
        self.plan = {}
        for name in self.order:
            c = self.comps[name]
            ft_in = c.ft_inputs()
            a_links = [ln for ln in incoming[name] if gs and ln.dst_var in ft_in]
            b_links = [ln for ln in incoming[name] if ln not in a_links]
            p = {}
            for key, lns in (("a_in", a_links), ("b_in", b_links)):
                p[key] = self._in_batch(c, lns)
            for key, outs in (("a_out", self._phase_outputs[name]["ft"]),
                              ("b_out", self._phase_outputs[name]["nft"])):
                p[key] = self._out_batch(c, outs)
            self.plan[name] = p
        # bounds on recorded or connected outputs: component.variable -> (lo, hi)
        self._bounds = []
        for item, (lo, hi) in self.bounds.items():
            comp, var = item.split(".", 1)
            mp = self.comps[comp].cfg.mapping if comp in self.comps else {}
            key = (comp, mp[var].name if var in mp else var)
            if key not in self.slot:
                raise ConfigurationError(f"bound on {item!r}: not a recorded or connected output")
            fac, off = (mp[var].factor, mp[var].offset) if var in mp else (1.0, 0.0)
            self._bounds.append((item, self.slot[key], float(lo), float(hi), fac, off))

    def _is_ft_output(self, c: _Comp, var: str) -> bool:
        v = c.vars[var]
        if v.causality != "output":
            return False
        return bool(c.feedthrough.get(var))

    def _in_batch(self, c: _Comp, links: list[Link]):
        if not links:
            return None
        b = _Batch([c.vars[ln.dst_var].valueReference for ln in links])
        src = [self.slot[(ln.src, ln.src_var)] for ln in links]
        b.get = itemgetter(*src) if len(src) > 1 else (lambda t, i=src[0]: (t[i],))
        b.tf = [(j, ln.factor, ln.offset) for j, ln in enumerate(links)
                if ln.factor != 1.0 or ln.offset != 0.0]
        return b

    def _out_batch(self, c: _Comp, outs: list[str]):
        if not outs:
            return None
        b = _Batch([c.vars[v].valueReference for v in outs])
        slots = [self.slot[(c.name, v)] for v in outs]
        assert slots == list(range(slots[0], slots[0] + len(slots)))
        b.lo, b.hi = slots[0], slots[0] + len(slots)
        return b

    # ------------------------------------------------------------------ FMI plumbing
    def _log_for(self, name: str) -> list[str]:
        labels = ["ok", "warning", "discard", "error", "fatal", "pending"]
        return [f"[{labels[s] if 0 <= s < 6 else s}] {m}" for (n, s, m) in self.log if n == name]

    def _fail(self, comp: str, what: str, t: float, status: Optional[int] = None):
        st = f" (status {status})" if status is not None else ""
        raise SimulationError(f"component {comp}: {what} failed at t = {t!r} s{st}", comp, t,
                              self._log_for(comp))

    def _instantiate(self) -> None:
        from fmpy.fmi2 import FMU2Slave
        if not hasattr(self, "_log_id"):
            self._log_id = next(_LOG_IDS)
        _LOG_SINKS[self._log_id] = self.log
        for name in self.order:
            c = self.comps[name]
            c.unzip = str(extracted(Path(c.cfg.fmu)))
            try:
                pool = _SLAVE_POOL.setdefault(c.unzip, [])
                if pool:
                    c.slave = pool.pop()
                    c.slave.instanceName = name
                else:
                    c.slave = FMU2Slave(guid=c.md.guid, unzipDirectory=c.unzip,
                                        modelIdentifier=c.md.coSimulation.modelIdentifier, instanceName=name)
                c.callbacks = _callbacks(self._log_id)   # kept alive as long as the instance
                c.slave.instantiate(callbacks=c.callbacks, loggingOn=True)
            except Exception as e:
                c.slave = None
                raise SimulationError(f"component {name}: cannot instantiate {Path(c.cfg.fmu).name}: {e}",
                                      name, self.start_time, self._log_for(name)) from None
            f = c.slave._functions
            c.set_real = f["fmi2SetReal"]
            c.get_real = f["fmi2GetReal"]
            c.do_step = f["fmi2DoStep"]
            c.ptr = c.slave.component

    def _apply_parameters(self, c: _Comp) -> None:
        for pname, value in c.cfg.parameters.items():
            fmu_name = c.cfg.mapping[pname].name if pname in c.cfg.mapping else pname
            v = c.vars[fmu_name]
            try:
                if v.type == "Real":
                    x = float(value)
                    if pname in c.cfg.mapping:
                        vm = c.cfg.mapping[pname]
                        x = (x - vm.offset) / vm.factor
                    c.slave.setReal([v.valueReference], [x])
                elif v.type in ("Integer", "Enumeration"):
                    c.slave.setInteger([v.valueReference], [int(value)])
                elif v.type == "Boolean":
                    c.slave.setBoolean([v.valueReference], [bool(value)])
                else:
                    c.slave.setString([v.valueReference], [str(value)])
            except Exception:
                self._fail(c.name, f"setting parameter {fmu_name!r} = {value!r}", self.start_time)

    def _set(self, c: _Comp, b: _Batch, t: float) -> None:
        b.val[:] = b.get(self.table)
        for j, fac, off in b.tf:
            b.val[j] = b.val[j] * fac + off
        st = c.set_real(c.ptr, b.vr, b.n, b.val)
        if st > 1:
            self._fail(c.name, "fmi2SetReal", t, st)

    def _get(self, c: _Comp, b: _Batch, t: float) -> None:
        st = c.get_real(c.ptr, b.vr, b.n, b.val)
        if st > 1:
            self._fail(c.name, "fmi2GetReal", t, st)
        self.table[b.lo:b.hi] = b.val

    # ------------------------------------------------------------------ running
    def steps_for(self, stop_time: float) -> int:
        span = Fraction(repr(float(stop_time))) - Fraction(repr(self.start_time))
        n = span / self._step_frac
        if n.denominator != 1 or n < 0:
            k = float(n)
            raise ConfigurationError(
                f"stop time {stop_time!r} s is not a whole number of {self.step_size!r} s steps from "
                f"{self.start_time!r} s ({k:.6g} steps); use e.g. {float(math.floor(k) * self._step_frac):g} "
                f"or {float(math.ceil(k) * self._step_frac):g}")
        return int(n)

    def time_at(self, k: int) -> float:
        return float(Fraction(repr(self.start_time)) + k * self._step_frac)

    def run(self, stop_time: float, sink: Callable[[list[float]], None],
            progress: Optional[Callable[[int, int], None]] = None,
            should_stop: Optional[Callable[[], bool]] = None) -> int:
        """Run to stop_time, calling ``sink(row)`` with [t, recorded values...] per point.

        Returns the number of steps done. Everything is freed on every exit path.
        """
        n_steps = self.steps_for(stop_time)
        done = 0
        try:
            self._instantiate()
            self._initialize(float(stop_time))
            gs = self.algorithm == "gauss-seidel"
            # Hot path (docs/performance.md): the plans flattened into tuples of locals; the
            # same C functions called through GIL-holding prototypes (_Batch.fast); t_k as one
            # correctly rounded integer division, equal to float(Fraction) (time_at).
            table = self.table
            h = self.step_size
            a_ops, b_sets, b_steps = [], [], []
            for name in self.order:
                c, p = self.comps[name], self.plan[name]
                set_fn = _Batch.fast(c.set_real, "set")
                get_fn = _Batch.fast(c.get_real, "get")
                b = p["a_in"] if gs else None
                if b is not None:
                    a_ops.append((True, set_fn, c.ptr, b.vr, b.n, b.val, b.get, tuple(b.tf), name))
                b = p["a_out"] if gs else None
                if b is not None:
                    a_ops.append((False, get_fn, c.ptr, b.vr, b.n, b.val, b.lo, b.hi, name))
                b = p["b_in"]
                if b is not None:
                    b_sets.append((set_fn, c.ptr, b.vr, b.n, b.val, b.get, tuple(b.tf), name))
                b = p["b_out"]
                step_fn = _Batch.fast(c.do_step, "step")
                if b is not None:
                    b_steps.append((step_fn, c.ptr, name, get_fn, b.vr, b.n, b.val, b.lo, b.hi))
                else:
                    b_steps.append((step_fn, c.ptr, name, None, None, 0, None, 0, 0))
            slots = self.record_slots
            rec = itemgetter(*slots) if len(slots) > 1 else \
                ((lambda t, i=slots[0]: (t[i],)) if slots else (lambda t: ()))
            check_row = self._check_row
            rec_tf = self._rec_tf
            fail = self._fail
            s0 = Fraction(repr(self.start_time))
            num, den = self._step_frac.numerator, self._step_frac.denominator
            t_num0, t_inc, t_den = s0.numerator * den, num * s0.denominator, s0.denominator * den
            for k in range(n_steps + 1):
                t = (t_num0 + k * t_inc) / t_den   # == self.time_at(k), exactly
                for is_set, fn, ptr, vr, n, val, x1, x2, name in a_ops:
                    # phase A: resolve direct feedthrough at t_k
                    if is_set:
                        val[:] = x1(table)
                        for j, fac, off in x2:
                            val[j] = val[j] * fac + off
                        st = fn(ptr, vr, n, val)
                        if st > 1:
                            fail(name, "fmi2SetReal", t, st)
                    else:
                        st = fn(ptr, vr, n, val)
                        if st > 1:
                            fail(name, "fmi2GetReal", t, st)
                        table[x1:x2] = val
                row = [t, *rec(table)]
                for j, fac, off in rec_tf:
                    row[j] = row[j] * fac + off
                check_row(row, t)
                sink(row)
                if k == n_steps:
                    break
                if should_stop is not None and should_stop():
                    raise KeyboardInterrupt(f"stopped at t = {t!r} s on request")
                for fn, ptr, vr, n, val, get, tf, name in b_sets:
                    # phase B: inputs held at t_k, then every component steps
                    val[:] = get(table)
                    for j, fac, off in tf:
                        val[j] = val[j] * fac + off
                    st = fn(ptr, vr, n, val)
                    if st > 1:
                        fail(name, "fmi2SetReal", t, st)
                for step_fn, ptr, name, get_fn, vr, n, val, lo, hi in b_steps:
                    st = step_fn(ptr, t, h, 1)
                    if st > 1:
                        fail(name, "fmi2DoStep", t, st)
                    if get_fn is not None:
                        st = get_fn(ptr, vr, n, val)
                        if st > 1:
                            fail(name, "fmi2GetReal", t + h, st)
                        table[lo:hi] = val
                done = k + 1
                if progress is not None:
                    progress(done, n_steps)
            return done
        finally:
            self._free()

    def _initialize(self, stop_time: float) -> None:
        t0 = self.start_time
        for name in self.order:
            c = self.comps[name]
            try:
                c.slave.setupExperiment(startTime=t0, stopTime=stop_time)
                c.slave.enterInitializationMode()
            except Exception:
                self._fail(name, "entering initialisation", t0)
            self._apply_parameters(c)
        # initial outputs, then feedthrough resolution in order, then held inputs
        for name in self.order:
            c, p = self.comps[name], self.plan[name]
            if p["b_out"] is not None:
                self._get(c, p["b_out"], t0)
        for name in self.order:
            c, p = self.comps[name], self.plan[name]
            if p["a_in"] is not None:
                self._set(c, p["a_in"], t0)
            if p["a_out"] is not None:
                self._get(c, p["a_out"], t0)
        for name in self.order:
            c, p = self.comps[name], self.plan[name]
            if p["b_in"] is not None:
                self._set(c, p["b_in"], t0)
        if self.algorithm == "jacobi":
            # initial-value iteration, as libcosim does: with no algebraic loop, as many
            # set-all/get-all passes as components reach the consistent values at t_0
            for _ in range(len(self.order)):
                for name in self.order:
                    c, p = self.comps[name], self.plan[name]
                    if p["b_out"] is not None:
                        self._get(c, p["b_out"], t0)
                for name in self.order:
                    c, p = self.comps[name], self.plan[name]
                    if p["b_in"] is not None:
                        self._set(c, p["b_in"], t0)
        for name in self.order:
            c = self.comps[name]
            try:
                c.slave.exitInitializationMode()
            except Exception:
                self._fail(name, "exitInitializationMode", t0)
            c.initialized = True
            if any(n == name and st >= 3 for n, st, _ in self.log):
                self._fail(name, "initialisation", t0)
            p = self.plan[name]
            if p["b_out"] is not None:
                self._get(c, p["b_out"], t0)

    def _check_row(self, row: list[float], t: float) -> None:
        if not math.isfinite(sum(row)):
            bad = [self.record_names[i] for i, x in enumerate(row[1:]) if not math.isfinite(x)]
            raise SimulationError(f"divergence at t = {t!r} s: non-finite value in {', '.join(bad[:6])}",
                                  bad[0].split(".")[0] if bad else None, t)
        for item, slot, lo, hi, fac, off in self._bounds:
            x = self.table[slot] * fac + off
            if not (lo <= x <= hi):
                raise SimulationError(f"divergence at t = {t!r} s: {item} = {x!r} is outside its "
                                      f"bounds [{lo!r}, {hi!r}]", item.split(".")[0], t)

    def _free(self) -> None:
        for c in self.comps.values():
            if c.slave is None:
                continue
            try:
                if c.initialized:
                    c.slave.terminate()
            except Exception:
                pass
            try:
                if c.slave.component:   # free the instance, keep the loaded library for reuse
                    c.slave.fmi2FreeInstance(c.slave.component)
                c.slave.component = None
                _SLAVE_POOL.setdefault(c.unzip, []).append(c.slave)
            except Exception:
                pass
            c.slave = None
            c.initialized = False
        _LOG_SINKS.pop(getattr(self, "_log_id", 0), None)
