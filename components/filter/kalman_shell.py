"""FMU shell of the Kalman filter (model name ``KalmanFilter``), paper eq 48-51, 54.

Same interface and core as ``ASIF`` (``asif_filter_fmu.py``); gain K = P- (P- + R)^-1.
See docs/filter.md and components/filter/filter_shell.py (timing).
"""
from components.common.fmi import ProjectSlave as Fmi2Slave
from components.filter.filter_shell import (
    filter_compute_outputs, filter_init, filter_setup, filter_step, filter_variables,
)


class KalmanFilter(Fmi2Slave):
    """Kalman filter on A = I12, B = dt, C = I12 (eq 48-51, 54)."""

    description = "Kalman filter (paper eq 48-51, 54): 12 measured states + acc_cmd in, estimates out"
    ADAPTIVE = False
    VARIABLES = filter_variables(adaptive=False)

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
