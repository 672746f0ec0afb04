"""Values into an FMU through the setter of their declared type, FMI 2.0 and FMI 3.0.

A checked parameter setting (checks.ParameterSetting) goes through fmi2SetReal/Integer/Boolean/
String, or for FMI 3.0 through the setter of the variable's own type: Float64 or Float32, Int8 to
UInt64 (an Enumeration through fmi3SetInt64), Boolean, String. A component whose exchanged
variables are not all Float64 (Float32, the integer types) is stepped by the Python loop with
typed batches (compat.fmi3_functions), not by the C loop, whose calls are fmi3Get/SetFloat64.
"""
from __future__ import annotations

from typing import Optional

from .errors import SimulationError


def set_parameters(slave, desc, parameters) -> Optional[str]:
    """Set every parameter; None, or what failed ("setting parameter 'k' = 2.0") for the caller's
    failure message. A SimulationError of an isolated FMU (its crash or hang) is raised as it is."""
    fmi3 = desc.fmi_version == "3.0"
    for p in parameters:
        declared = desc.fmi3_types.get(p.name, "") if fmi3 else ""
        try:
            if p.kind == "Real":
                setter = "setFloat32" if declared == "Float32" else "setFloat64" if fmi3 else "setReal"
            elif p.kind == "Integer":
                setter = ("setInt64" if declared == "Enumeration" else f"set{declared}") if fmi3 else "setInteger"
            elif p.kind == "Boolean":
                setter = "setBoolean"
            else:
                setter = "setString"
            getattr(slave, setter)([p.value_reference], [p.value])
        except SimulationError:
            raise
        except Exception:   # noqa: BLE001 - fmpy raises on an error status
            return f"setting parameter {p.name!r} = {p.value!r}"
    return None


def fmi3_value_types(desc) -> dict:
    """value reference -> declared FMI 3.0 type of a description's scalar variables."""
    return {v.valueReference: desc.fmi3_types.get(v.name, "Float64") for v in desc.vars.values()
            if v.name not in desc.arrays}


def typed_calls(desc, plan) -> bool:
    """A component's transfers (algorithms.ComponentPlan) hold FMI 3.0 variables that are not
    Float64: they go through typed batches, not the C loop (see the module docstring)."""
    if desc.fmi_version != "3.0":
        return False
    names = [ln.dst_var for ln in plan.feedthrough_inputs + plan.held_inputs] + \
        list(plan.feedthrough_outputs) + list(plan.step_outputs)
    return any(desc.fmi3_types.get(n, "Float64") != "Float64" for n in names)
