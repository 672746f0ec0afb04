"""The two ways a run can fail: bad input (nothing runs) and a failure while running."""
from __future__ import annotations

from typing import Iterable


class ConfigurationError(ValueError):
    """The system cannot run as configured; the message says what and where (exit status 2)."""


class SimulationError(RuntimeError):
    """A component failed or the run diverged; carries where and when (exit status 1)."""

    def __init__(self, message: str, component: str | None = None, time: float | None = None,
                 log: Iterable[str] = ()):
        self.component = component
        self.time = time
        self.log = list(log)
        text = message
        if self.log:
            text += "\n  FMU log:\n    " + "\n    ".join(self.log[-8:])
        super().__init__(text)


class OutputError(SimulationError):
    """A complete run whose secondary output (a MAT or HDF5 copy) could not be written; the
    complete CSV and metrics are published (exit status 1)."""
