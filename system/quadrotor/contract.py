"""The plant contract as a checkable table: what an external vehicle FMU must offer
(README, "Interface"; docs/vendor_plant.md), used by ``quadrotor-cosim validate --contract plant``."""
from __future__ import annotations

from quadrotor_cosim.components.common.interface import (CONTROL_NAMES, CONTROL_UNITS, DISTURBANCE_NAMES,
                                                         DISTURBANCE_UNITS, PROCESS_NOISE_NAMES, STATE_NAMES,
                                                         STATE_UNITS)

# contract name -> (causality, unit, required)
PLANT = {**{n: ("input", u, True) for n, u in zip(CONTROL_NAMES, CONTROL_UNITS)},
         **{n: ("input", u, False) for n, u in zip(DISTURBANCE_NAMES, DISTURBANCE_UNITS)},
         **{n: ("input", u, False) for n, u in zip(PROCESS_NOISE_NAMES, STATE_UNITS)},
         **{n: ("output", u, True) for n, u in zip(STATE_NAMES, STATE_UNITS)}}
CONTRACTS = {"plant": PLANT}


def check(desc, contract: str, mapping: dict | None = None) -> tuple[list[str], list[str]]:
    """(problems, notes) of the FMU ``desc`` (engine FmuDescription) against ``contract``;
    ``mapping``: a scenario's contract name -> VarMap (name, factor, offset)."""
    from quadrotor_cosim.system.engine.units import conversion_ok, needed_conversion
    from quadrotor_cosim.system.engine.description import FmuDescription  # noqa: F401 - the type
    problems, notes = [], []
    want = CONTRACTS[contract]
    for name, (causality, unit, required) in want.items():
        vm = (mapping or {}).get(name)
        fmu_name, factor, offset = (vm.name, vm.factor, vm.offset) if vm is not None else (name, 1.0, 0.0)
        v = desc.vars.get(fmu_name)
        label = name if fmu_name == name else f"{name} (mapped to {fmu_name})"
        if v is None:
            (problems if required else notes).append(
                f"{label}: missing ({causality}, [{unit}]){'' if required else '; optional: drop its connections'}")
            continue
        if v.causality != causality:
            problems.append(f"{label}: causality {v.causality}, the contract needs {causality}")
        if v.type != "Real":
            problems.append(f"{label}: type {v.type}, the contract needs Real")
            continue
        fu = desc.unit(v)
        a, b = desc.unit_info(fu), desc.unit_info(unit)
        if not fu:
            notes.append(f"{label}: declares no unit (the contract's is {unit!r}); not checked")
        elif a is None:
            problems.append(f"{label}: unit {fu!r} is not defined by the FMU and not known (declare it: units = {{ ... }})")
        elif a[0] != b[0]:
            problems.append(f"{label}: unit {fu!r} has another dimension than the contract's {unit!r}")
        else:
            # contract = factor * fmu + offset
            if not conversion_ok(a, b, factor, offset):
                f, o = needed_conversion(a, b)
                problems.append(f"{label}: unit {fu!r}, the contract's is {unit!r}: map it with factor={f!r}, offset={o!r}")
    return problems, notes
