"""Quadrotor co-simulation components.

Each sub-package is one component: a plain Python model (``model.py``, no FMI)
and a thin pythonfmu shell (``*_fmu.py``, unique module stem) that exposes it
as an FMI 2.0 co-simulation FMU. ``components.common`` holds the one shared
place that declares variables with units and completes the modelDescription.
"""
