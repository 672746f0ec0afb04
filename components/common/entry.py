"""What every FMU entry script (``components/*/*_fmu.py``) does, in one place.

An entry script is the file pythonfmu's C loader imports (``resources/slavemodule.txt``). It is one
statement::

    from components.common.entry import load
    Name = load(__file__, globals(), "components.<area>.shell", "Name")

because pythonfmu 0.7.0 re-executes it at every fmi2Instantiate and never frees what the
re-execution creates (docs/reliability.md). ``load``

1. adds this FMU's packed ``resources/components`` to the ``components`` package path: every FMU
   packs its code as ``components`` (only the subpackages it needs), and in a host where several of
   our FMUs share one interpreter the first one loaded owns that package;
2. pins the script module's dict with spare references, once: pythonfmu 0.7.0's findClass decrefs
   it (a borrowed reference) at every instantiation before ``ProjectSlave.__init__`` gives the
   reference back (``components.common.fmi._compensate_pythonfmu_decref``);
3. returns the FMU class from the component's shell module.
"""
from __future__ import annotations

import importlib
import os

import components

_PINNED: dict[str, list] = {}


def load(script_file: str, script_globals: dict, module: str, name: str):
    here = os.path.join(os.path.dirname(os.path.abspath(script_file)), "components")
    if os.path.isdir(here) and here not in components.__path__:
        components.__path__.append(here)
    key = script_globals.get("__name__", script_file)
    if key not in _PINNED:
        _PINNED[key] = [script_globals] * 16
    return getattr(importlib.import_module(module), name)
