"""pythonfmu entry point of the ``BacksteppingController`` FMU; the class lives in ``components.controller.shell``.

Kept to one import on purpose: pythonfmu 0.7.0 re-executes this file at every
fmi2Instantiate and never frees what it creates (docs/decisions.md, "pythonfmu 0.7.0").
"""
from components.controller.shell import BacksteppingController  # noqa: F401

# pythonfmu 0.7.0's findClass decrefs this module's dict once per instantiation (a borrowed
# reference) before components.common.fmi gives the reference back in __init__; these spare
# references keep the dict alive in between (docs/decisions.md, "pythonfmu 0.7.0").
_PINS = [globals()] * 16
