"""pythonfmu entry point of the ``DisturbanceGenerator`` FMU; the class lives in ``components.disturbance.shell``.

Kept to one import on purpose: pythonfmu 0.7.0 re-executes this file at every
fmi2Instantiate and never frees what it creates (docs/decisions.md, "pythonfmu 0.7.0").
"""
import os as _os

import components as _components

# Every FMU packs its code as the package ``components`` (only the subpackages it needs). In a
# host where several of our FMUs share one interpreter, the first one loaded owns that package:
# add this FMU's copy to its search path so the subpackages it brings are found.
_HERE = _os.path.join(_os.path.dirname(_os.path.abspath(__file__)), "components")
if _os.path.isdir(_HERE) and _HERE not in _components.__path__:
    _components.__path__.append(_HERE)

from components.disturbance.shell import DisturbanceGenerator  # noqa: F401

# pythonfmu 0.7.0's findClass decrefs this module's dict once per instantiation (a borrowed
# reference) before components.common.fmi gives the reference back in __init__; these spare
# references keep the dict alive in between (docs/decisions.md, "pythonfmu 0.7.0").
_PINS = [globals()] * 16
