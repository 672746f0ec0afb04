"""SI units used on every FMU boundary, as FMI 2.0 UnitDefinitions.

Each unit is written as it appears in the ``unit`` attribute and maps to the
exponents of the SI base units (plus ``rad``, which FMI 2.0 lists as a base
unit). Display units (deg, rpm) are offered to tools that show them; values on
the wire are always SI.
"""
from __future__ import annotations

import math

# unit name -> base-unit exponents (kg, m, s, A, K, mol, cd, rad)
BASE_UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/s": {"kg": 1, "s": -1},
    # rotor thrust factor: thrust = k_d * Omega^2  ->  N / (rad/s)^2
    "N.s2/rad2": {"kg": 1, "m": 1, "rad": -2},
    # rotor drag factor and rotational friction: torque per (rad/s)^2
    "N.m.s2/rad2": {"kg": 1, "m": 2, "rad": -2},
    # variances of the 12 states (noise covariances Q and R)
    "m2": {"m": 2},
    "m2/s2": {"m": 2, "s": -2},
    "rad2": {"rad": 2},
    "rad2/s2": {"rad": 2, "s": -2},
    "Hz": {"s": -1},
    "1/s": {"s": -1},
    "1/m": {"m": -1},
}

# units that are a scaled SI unit (for FMUs that model a vendor's conventions, e.g. the
# test fixtures): unit name -> factor to the SI unit of BASE_UNITS' exponents
SCALED: dict[str, float] = {
    "deg": math.pi / 180.0,
    "deg/s": math.pi / 180.0,
    "rpm": 2.0 * math.pi / 60.0,
    "kN": 1e3,
    "mm": 1e-3,
}
BASE_UNITS.update({"deg": {"rad": 1}, "deg/s": {"rad": 1, "s": -1}, "rpm": {"rad": 1, "s": -1},
                   "kN": {"kg": 1, "m": 1, "s": -2}, "mm": {"m": 1}})

# unit name -> [(display unit, factor, offset)], display = factor * SI + offset
DISPLAY_UNITS: dict[str, list[tuple[str, float, float]]] = {
    "rad": [("deg", 180.0 / math.pi, 0.0)],
    "rad/s": [("deg/s", 180.0 / math.pi, 0.0), ("rpm", 60.0 / (2.0 * math.pi), 0.0)],
    "rad/s2": [("deg/s2", 180.0 / math.pi, 0.0)],
}

# variance unit of a state unit (used for Q, R and covariance diagnostics)
SQUARED = {"m": "m2", "m/s": "m2/s2", "rad": "rad2", "rad/s": "rad2/s2"}


def check_unit(unit: str, where: str) -> None:
    if unit not in BASE_UNITS:
        raise ValueError(
            f"{where}: unit {unit!r} is not in components/common/units.py "
            f"(known: {', '.join(sorted(BASE_UNITS))})"
        )
