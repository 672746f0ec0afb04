"""Quadrotor co-simulation components: only what ships inside an FMU.

Each sub-package is one component folder: a plain model (``model.py``, no FMI), a thin FMU class
(``shell.py``), its C core and adapter (``model.c``, ``adapter.c``) and ``component.toml``, which
declares the FMUs the folder builds. ``common`` holds the FMI base class, the interface names and
the units; ``native`` the C glue of every native FMU; ``pyfmu`` the FMI layer of every Python FMU.
Component code imports its siblings relatively (``from ..common.fmi import ...``): an FMU packs
the folders it needs under a package name of its own (system/build/python_fmu.py).
"""
