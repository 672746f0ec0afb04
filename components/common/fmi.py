"""The one shared place that declares FMU variables: the base class of every Python FMU.

Every FMU shell of the project subclasses :class:`ProjectSlave`. It

* declares its variables once, as a tuple of :class:`Var` (name, causality, SI
  unit, description, paper symbol, start, range, direct dependencies), from which the build
  writes the modelDescription of the Python FMU and of its native build alike
  (system/build/description.py: units, Enumerations, DefaultExperiment, truthful
  ModelStructure);
* gets fast batched ``get_real``/``set_real`` on a flat list indexed by value
  reference (pythonfmu's default walks a Python getter per variable);
* gets parameter checking (finite, declared range, enumeration items) with an
  error that names the FMU, the parameter and what was expected;
* declares choice parameters (``str_par(..., choices=...)``) as FMI 2.0 Enumerations,
  values 1..n in declared order, set and read through fmi2SetInteger/fmi2GetInteger; inside
  the model ``self.p(name)`` returns the item name;
* gets FMU state get/set/serialise by deep copy of the model object.

pythonfmu's C loader finds the FMU class by the text ``class X(Fmi2Slave):``,
so FMU scripts import this class *as* ``Fmi2Slave``::

    from ..common.fmi import ProjectSlave as Fmi2Slave, Var

    class Quadrotor(Fmi2Slave):
        VARIABLES = (...)

Hooks a subclass implements:

* ``setup(self)``: build ``self.model`` from the parameters (``self.p(name)``);
  called when initialisation ends, and during initialisation when outputs are
  read after parameters changed;
* ``step(self, t, h)``: advance the model over one communication step;
* ``compute_outputs(self)``: write outputs into ``self.values``. Called lazily
  before outputs are read whenever inputs or state changed, so an output that
  depends on an input directly (declared in ``Var.depends``) is always current.
"""
from __future__ import annotations

import copy
import math
import pickle
from dataclasses import dataclass
from typing import Any, Optional, Sequence

from pythonfmu import Fmi2Slave as _PythonFmuSlave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from .units import check_unit

FMI_LAYER = "qcosim-pyfmu"   # the fmi_layer keyword our C layer (components/pyfmu/pyfmu.c) passes


@dataclass(frozen=True)
class Var:
    """One FMU variable.

    causality: ``input``, ``output``, ``parameter`` or ``local``.
    kind: ``Real``, ``Integer``, ``Boolean``, ``String`` or ``Enumeration``.
    depends: for outputs, the names of the inputs it depends on *directly*
    (within the same communication point). Empty means it depends on no input.
    choices: for Enumeration parameters, the item names (values 1..n in this order);
    ``start`` is an item name.
    """

    name: str
    causality: str
    unit: str = "1"
    description: str = ""
    start: Any = 0.0
    kind: str = "Real"
    symbol: Optional[str] = None
    min: Optional[float] = None
    max: Optional[float] = None
    depends: tuple[str, ...] = ()
    choices: tuple[str, ...] = ()
    variability: Optional[str] = None

    def full_description(self) -> str:
        text = self.description
        if self.symbol:
            text = f"{text} [paper: {self.symbol}]" if text else f"[paper: {self.symbol}]"
        if self.choices:
            text = f"{text} (one of: {', '.join(self.choices)})"
        return text

    def item_value(self, name: str) -> int:
        """FMI value of an Enumeration item: 1..n in declared order."""
        return self.choices.index(name) + 1


def real_in(name, unit, description, start=0.0, symbol=None):
    return Var(name, "input", unit, description, float(start), symbol=symbol)


def real_out(name, unit, description, depends=(), symbol=None):
    return Var(name, "output", unit, description, None, symbol=symbol, depends=tuple(depends))


def real_par(name, unit, description, start, symbol=None, min=None, max=None):
    return Var(name, "parameter", unit, description, float(start), symbol=symbol, min=min, max=max)


def int_par(name, description, start, min=None, max=None):
    return Var(name, "parameter", "1", description, int(start), kind="Integer", min=min, max=max)


def bool_par(name, description, start):
    return Var(name, "parameter", "1", description, bool(start), kind="Boolean")


def str_par(name, description, start, choices=()):
    """A String parameter; with ``choices``, an Enumeration whose items are the choices."""
    if choices:
        if str(start) not in choices:
            raise ValueError(f"parameter {name!r}: start {start!r} is not one of {choices}")
        return Var(name, "parameter", "1", description, str(start), kind="Enumeration",
                   choices=tuple(choices))
    return Var(name, "parameter", "1", description, str(start), kind="String")


_CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
    "local": Fmi2Causality.local,
}
# pythonfmu 0.7 has no Enumeration variable: an Integer is registered (fmi2Set/GetInteger reach
# set_integer/get_integer); the modelDescription declares it an Enumeration (system/build/description.py)
_KIND = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String, "Enumeration": Integer}


def _compensate_pythonfmu_decref(cls, resources) -> None:
    """Work around a reference-count bug of pythonfmu 0.7.0's C loader.

    On every fmi2Instantiate its ``findClass`` calls ``Py_DECREF`` on the module dict
    returned by ``PyModule_GetDict`` (a *borrowed* reference). Each instantiation so
    steals one reference from the FMU script module's ``__dict__``; once they run out
    the dict is freed and the process crashes (a script defining no functions crashes
    on its second instantiation). Giving one reference back here, per instance, makes
    the count right; an extra one (pythonfmu's Reset re-runs ``__init__``) only keeps
    an already long-lived dict alive. Remove when pythonfmu fixes findClass.
    """
    import ctypes
    import sys
    name = None
    if resources:
        try:
            with open(f"{resources}/slavemodule.txt") as fh:
                name = fh.readline().strip()
        except OSError:
            name = None
    module = sys.modules.get(name or cls.__module__)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(vars(module)))


def block(vrs: Sequence[int]) -> slice:
    """The slice of ``ProjectSlave.values`` that holds these value references.

    They must be consecutive and in order (value references follow the declaration order): a
    shell copies such a block with one slice read or slice assignment instead of a loop over
    the value references. Anything else is a declaration error, raised at instantiation."""
    vrs = list(vrs)
    if not vrs or vrs != list(range(vrs[0], vrs[0] + len(vrs))):
        raise ValueError(f"value references {vrs} are not one consecutive block")
    return slice(vrs[0], vrs[0] + len(vrs))


class ParameterError(ValueError):
    """A parameter value that the FMU cannot accept."""


# methods our C layer may bypass by doing the same in C (components/pyfmu/pyfmu.c, docs/python_fmus.md)
FAST_METHODS = ("get_real", "set_real", "do_step")


class ProjectSlave(_PythonFmuSlave):
    """Base class of every project FMU (see module docstring)."""

    VARIABLES: tuple[Var, ...] = ()
    # Read by our C layer at instantiation: the methods it may replace by C of the same effect
    # on the plain attributes values, _settable, _ft_mask, _dirty, _initializing, _params_dirty,
    # _error, time. A subclass that overrides one of them keeps that one called (__init_subclass__).
    _qcosim_fast: tuple[str, ...] = FAST_METHODS
    # DefaultExperiment of the modelDescription (start 0); a shell sets what suits it
    default_stop_time = 10.0
    default_step_size = 0.01
    author = "quadrotor-cosim project"
    license = "MIT"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # the project's own FMI layer (components/pyfmu) says so; pythonfmu's binary needs the fix
        if kwargs.get("fmi_layer") != FMI_LAYER:
            _compensate_pythonfmu_decref(type(self), kwargs.get("resources"))
        self.values: list = []
        self.vr: dict[str, int] = {}
        self._decl: list[Var] = []
        self._settable = bytearray()  # 1 where set_real is allowed now
        self._fixed: list[int] = []  # parameters: settable only before initialisation ends
        self._initializing = True
        self._params_dirty = True
        self._dirty = True
        self.model = None
        self.time = 0.0
        self._error: Optional[str] = None  # first error; every later doStep fails with it
        for var in self.VARIABLES:
            self._register(var)
        # 1 at each input that some output depends on directly (Var.depends): setting one after
        # initialisation makes the outputs stale (set_real; the C layer reads it too)
        used = {d for var in self._decl if var.causality == "output" for d in var.depends}
        self._ft_mask = bytes(var.name in used for var in self._decl)

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._qcosim_fast = tuple(m for m in FAST_METHODS
                                 if getattr(cls, m) is getattr(ProjectSlave, m))

    # ------------------------------------------------------------------ declaration
    def _register(self, var: Var) -> None:
        if var.name in self.vr:
            raise ValueError(f"{type(self).__name__}: variable {var.name!r} declared twice")
        if var.kind == "Real":
            check_unit(var.unit, f"{type(self).__name__}.{var.name}")
        index = len(self.values)
        if var.kind == "Enumeration":
            self.values.append(var.item_value(var.start))
        else:
            self.values.append(var.start if var.start is not None else 0.0)
        self._settable.append(1 if var.causality in ("input", "parameter") else 0)
        if var.causality == "parameter":
            self._fixed.append(index)
        variability = var.variability
        if variability is None:
            if var.causality == "parameter":
                variability = "fixed"
            elif var.kind == "Real":
                variability = "continuous"
            else:
                variability = "discrete"
        kwargs = dict(
            causality=_CAUSALITY[var.causality],
            description=var.full_description() or None,
            variability=getattr(Fmi2Variability, variability),
            getter=lambda i=index: self.values[i],
        )
        if var.causality in ("input", "parameter"):
            kwargs["setter"] = lambda x, i=index: self._set_one(i, x)
        if var.causality == "output":
            kwargs["initial"] = Fmi2Initial.calculated
        pyvar = _KIND[var.kind](var.name, **kwargs)
        self.register_variable(pyvar, nested=False)
        assert pyvar.value_reference == index
        self.vr[var.name] = index
        self._decl.append(var)

    def _set_one(self, i: int, x) -> None:
        if not self._settable[i]:
            raise ValueError(
                f"{self.instance_name}: {self._decl[i].name} cannot be set now "
                f"(causality {self._decl[i].causality}, after initialisation)"
            )
        var = self._decl[i]
        if var.kind == "Enumeration":
            x = self._enum_value(var, x)
        self.values[i] = x
        self._dirty = True
        if self._decl[i].causality == "parameter":
            self._params_dirty = True

    def _enum_value(self, var: Var, x) -> int:
        """An Enumeration value (1..n, or an item name from fmi2SetString) as its integer."""
        if isinstance(x, str) and x in var.choices:
            return var.item_value(x)
        if not isinstance(x, str) and int(x) == x and 1 <= int(x) <= len(var.choices):
            return int(x)
        items = ", ".join(f"{k + 1} = {c}" for k, c in enumerate(var.choices))
        raise ParameterError(f"{type(self).__name__} ({self.instance_name}): parameter {var.name!r} = "
                             f"{x!r} is not an item of {self.modelName}.{var.name} ({items})")

    # ------------------------------------------------------------------ parameters
    def p(self, name: str):
        """Current value of a parameter, checked against its declaration."""
        i = self.vr[name]
        var = self._decl[i]
        x = self.values[i]
        where = f"{type(self).__name__} ({self.instance_name}): parameter {name!r}"
        if var.kind == "Real":
            x = float(x)
            if not math.isfinite(x):
                raise ParameterError(f"{where} must be finite, got {x!r}")
            if var.min is not None and x < var.min:
                raise ParameterError(f"{where} = {x!r} is below its minimum {var.min!r} [{var.unit}]")
            if var.max is not None and x > var.max:
                raise ParameterError(f"{where} = {x!r} is above its maximum {var.max!r} [{var.unit}]")
        elif var.kind == "Integer":
            x = int(x)
            if var.min is not None and x < var.min:
                raise ParameterError(f"{where} = {x!r} is below its minimum {var.min!r}")
            if var.max is not None and x > var.max:
                raise ParameterError(f"{where} = {x!r} is above its maximum {var.max!r}")
        elif var.kind == "Enumeration":
            x = var.choices[x - 1]   # _set_one admits 1..n only
        elif var.kind == "String":
            x = str(x)
        return x

    def p_list(self, name: str) -> list[float]:
        """A String parameter holding a list of numbers (comma/space separated)."""
        text = self.p(name).replace(",", " ").replace(";", " ")
        try:
            out = [float(s) for s in text.split()]
        except ValueError:
            raise ParameterError(
                f"{type(self).__name__} ({self.instance_name}): parameter {name!r} = {text!r} "
                "must be a list of numbers separated by spaces or commas"
            ) from None
        if not all(math.isfinite(x) for x in out):
            raise ParameterError(f"{type(self).__name__}: parameter {name!r} has a non-finite entry")
        return out

    # ------------------------------------------------------------------ hooks
    def setup(self) -> None:  # pragma: no cover - every FMU overrides
        raise NotImplementedError

    def step(self, t: float, h: float) -> None:  # pragma: no cover
        raise NotImplementedError

    def compute_outputs(self) -> None:
        """Write outputs into self.values; default: nothing (step writes them)."""

    # ------------------------------------------------------------------ FMI calls
    def _ensure_setup(self) -> None:
        if self._params_dirty or self.model is None:
            self.setup()
            self._params_dirty = False
            self._dirty = True

    def _report(self, where: str, e: BaseException) -> None:
        """Record and log an error instead of raising into pythonfmu's C layer.

        pythonfmu 0.7.0's ``handle_py_exception`` decrefs the instance and class and
        its destructor decrefs them again, so an exception that reaches C corrupts
        memory when the FMU is freed. The error is logged through the FMI logger and
        every later doStep returns an error status.
        """
        msg = f"{type(self).__name__} ({self.instance_name}) {where}: {type(e).__name__}: {e}"
        if self._error is None:
            self._error = msg
        self.log(msg, Fmi2Status.error)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = float(start_time)

    def enter_initialization_mode(self):
        self._initializing = True

    def exit_initialization_mode(self):
        try:
            self._ensure_setup()
            self._initializing = False
            for i in self._fixed:
                self._settable[i] = 0
            if self._dirty:
                self.compute_outputs()
                self._dirty = False
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("exitInitializationMode", e)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._error is not None:
            self.log(f"{type(self).__name__} ({self.instance_name}) cannot step after an error: "
                     f"{self._error}", Fmi2Status.error)
            return False
        try:
            if self._initializing:  # tolerate masters that skip exitInitializationMode
                self.exit_initialization_mode()
                if self._error is not None:
                    return False
            if self._dirty:
                self.compute_outputs()
            self.step(current_time, step_size)
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report(f"doStep at t={current_time!r}", e)
            return False
        self.time = current_time + step_size
        self._dirty = True
        return True

    def _refresh(self) -> bool:
        """Bring the outputs up to date before they are read (get_real; our C layer calls it
        when _dirty is true). False after an error (reported)."""
        try:
            if self._initializing:
                self._ensure_setup()
            self.compute_outputs()
            self._dirty = False
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("getReal", e)
            return False
        return True

    def get_real(self, vrs):
        if self._dirty and not self._refresh():
            return [math.nan] * len(vrs)
        try:
            return list(map(self.values.__getitem__, vrs))
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("getReal", e)
            return [math.nan] * len(vrs)

    def set_real(self, vrs, values):
        v = self.values
        ok = self._settable
        try:
            for i, x in zip(vrs, values):
                if not ok[i]:
                    self._set_one(i, x)  # raises with a message
                v[i] = x
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("setReal", e)
        if self._initializing:
            self._dirty = True
            self._params_dirty = True
        elif not self._dirty:
            # outputs are recomputed only when an input that some output depends on directly
            # (Var.depends) was set: compute_outputs is a function of exactly those inputs and
            # the state (docs/performance.md); e.g. the filter's acc_cmd_* feed only step()
            ft = self._ft_mask
            for i in vrs:
                if ft[i]:
                    self._dirty = True
                    break

    def _set_many(self, vrs, values, conv, where):
        try:
            for i, x in zip(vrs, values):
                self._set_one(i, conv(x))
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report(where, e)
        if self._initializing:
            self._params_dirty = True

    def get_integer(self, vrs):
        try:
            return [int(self.values[i]) for i in vrs]
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("getInteger", e)
            return [0] * len(vrs)

    def get_boolean(self, vrs):
        try:
            return [bool(self.values[i]) for i in vrs]
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("getBoolean", e)
            return [False] * len(vrs)

    def set_integer(self, vrs, values):
        self._set_many(vrs, values, int, "setInteger")

    def set_boolean(self, vrs, values):
        self._set_many(vrs, values, bool, "setBoolean")

    def set_string(self, vrs, values):
        self._set_many(vrs, values, str, "setString")

    def get_string(self, vrs):
        try:
            out = []
            for i in vrs:
                var = self._decl[i]
                out.append(var.choices[self.values[i] - 1] if var.kind == "Enumeration"
                           else str(self.values[i]))
            return out
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("getString", e)
            return [""] * len(vrs)

    def terminate(self):
        pass

    # FMU state: values, model object and flags, deep-copied (pickle to serialise)
    def _get_fmu_state(self):
        try:
            return self._snapshot()
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("getFMUstate", e)
            return None

    def _set_fmu_state(self, state):
        try:
            if state is None:
                raise ValueError("no valid FMU state (getFMUstate had failed)")
            self._restore(state)
        except BaseException as e:  # noqa: B036 - nothing may reach pythonfmu's C layer
            self._report("setFMUstate", e)

    def _snapshot(self):
        return copy.deepcopy(
            {"values": self.values, "model": self.model, "time": self.time,
             "init": self._initializing, "settable": bytes(self._settable),
             "dirty": self._dirty, "pdirty": self._params_dirty,
             "error": self._error, "extra": self.extra_state()}
        )

    def _restore(self, state):
        s = copy.deepcopy(state)
        self.values[:] = s["values"]
        self.model = s["model"]
        self.time = s["time"]
        self._initializing = s["init"]
        self._settable[:] = s["settable"]
        self._dirty = s["dirty"]
        self._params_dirty = s["pdirty"]
        # FMI 2.0 (2.1.3, fmi2Error): a master may restart from a state stored before the
        # error; restoring that state clears the error (a state stored after one keeps it)
        self._error = s.get("error")
        self.set_extra_state(s["extra"])

    def extra_state(self):
        """State kept outside self.model and self.values (override if any)."""
        return None

    def set_extra_state(self, extra) -> None:
        pass

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state, protocol=4)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        return pickle.loads(state)
