"""What every FMU entry script does, in one place.

An entry script is the file the FMI layer imports (``resources/slavemodule.txt``). The build
writes it (system/build/python_fmu.py) as one statement::

    from qcosim_<model>_<digest>.common.entry import load
    Name = load(__file__, globals(), "qcosim_<model>_<digest>.<area>.shell", "Name")

because pythonfmu 0.7.0 re-executes it at every fmi2Instantiate and never frees what the
re-execution creates (docs/reliability.md). ``qcosim_<model>_<digest>`` is the FMU's copy of
components/ under a package name unique to the FMU and its sources, so FMUs that share one
interpreter, and a host's own packages, never see each other's modules. ``load``

1. points the packages of this FMU already imported (by an earlier extraction of the same FMU,
   which a host such as fmpy may have deleted since) at this extraction's folder, so a module
   imported for the first time now is found;
2. pins the script module's dict with spare references, once: pythonfmu 0.7.0's findClass decrefs
   it (a borrowed reference) at every instantiation before ``ProjectSlave.__init__`` gives the
   reference back (``common.fmi._compensate_pythonfmu_decref``);
3. returns the FMU class from the component's shell module; with ``starts`` (a configured
   build, system/build/python_fmu.py) a subclass of it whose declared start values are those
   ``starts`` (made once per process and configuration).
"""
from __future__ import annotations

import importlib
import os
import sys

_PINNED: dict[str, list] = {}
_CONFIGURED: dict[tuple, type] = {}


def _repoint(resources: str, top: str) -> None:
    """Packages of ``top`` whose folder is gone look in this extraction's resources instead."""
    for name, mod in list(sys.modules.items()):
        if name != top and not name.startswith(top + "."):
            continue
        path = getattr(mod, "__path__", None)
        if path is None:
            continue
        here = os.path.join(resources, *name.split("."))
        if os.path.isdir(here) and here not in path:
            path.insert(0, here)


def load(script_file: str, script_globals: dict, module: str, name: str, starts: dict | None = None):
    resources = os.path.dirname(os.path.abspath(script_file))
    _repoint(resources, module.partition(".")[0])
    key = script_globals.get("__name__", script_file)
    if key not in _PINNED:
        _PINNED[key] = [script_globals] * 16
    cls = getattr(importlib.import_module(module), name)
    if not starts:
        return cls
    conf = (cls, tuple(sorted(starts.items())))
    if conf not in _CONFIGURED:
        import dataclasses
        variables = tuple(dataclasses.replace(v, start=starts[v.name]) if v.name in starts else v
                          for v in cls.VARIABLES)
        _CONFIGURED[conf] = type(cls.__name__, (cls,), {
            "VARIABLES": variables, "__module__": cls.__module__, "__qualname__": cls.__qualname__,
            "__doc__": cls.__doc__})
    return _CONFIGURED[conf]
