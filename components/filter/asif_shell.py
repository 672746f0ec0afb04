"""FMU shell of the adaptive sliding innovation filter (model name ``ASIF``), eq 48-57.

Same interface and core as ``KalmanFilter`` plus the adaptive-rule parameters
``gamma`` and ``window``. See docs/filter.md and components/filter/filter_shell.py.
"""
from components.common.fmi import ProjectSlave as Fmi2Slave
from components.filter.filter_shell import (
    filter_compute_outputs, filter_init, filter_setup, filter_step, filter_variables,
)


class ASIF(Fmi2Slave):
    """Adaptive sliding innovation filter (eq 48-57, rule in docs/filter.md)."""

    description = "Adaptive sliding innovation filter (paper eq 48-57): estimates + diagnostics"
    ADAPTIVE = True
    VARIABLES = filter_variables(adaptive=True)

    # Hooks are real methods of this module on purpose: pythonfmu 0.7 drops one reference to
    # this module's globals per instantiation and re-imports the module, whose functions hold
    # references to them; with no function here a second instantiation in the same process
    # crashed (docs/filter.md, "FMU notes").
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        filter_init(self)

    def setup(self):
        filter_setup(self)

    def compute_outputs(self):
        filter_compute_outputs(self)

    def step(self, t, h):
        filter_step(self, t, h)
