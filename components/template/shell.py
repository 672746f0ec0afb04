"""FMU shell of the template component (model name ``TemplateLag``): declarations and hooks only.

Input ``u``, output ``y`` (no direct feedthrough: ``y`` is the state), parameters ``tau``,
``gain``, ``y0`` and the choice ``method`` (an FMI Enumeration: exact = 1, euler = 2).
"""
from ..common.fmi import ProjectSlave as Fmi2Slave
from ..common.fmi import real_in, real_out, real_par, str_par
from .model import METHODS, LagModel


class TemplateLag(Fmi2Slave):
    """First-order lag y' = (gain u - y) / tau (docs/contributing.md: the template)."""

    description = "Template component: first-order lag, the pattern every component follows"
    VARIABLES = (
        real_in("u", "1", "input"),
        real_out("y", "1", "lag output, the state (depends on no input)"),
        real_par("tau", "s", "time constant", 1.0, min=1e-9),
        real_par("gain", "1", "static gain", 1.0),
        real_par("y0", "1", "initial output", 0.0),
        str_par("method", "integration over a step: exact (u held) or euler", "exact", METHODS),
    )
    default_stop_time = 10.0    # DefaultExperiment
    default_step_size = 0.01

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._u, self._y = self.vr["u"], self.vr["y"]

    def setup(self):
        # self.p checks the declared range and returns the Enumeration's item name
        self.model = LagModel(self.p("tau"), self.p("gain"), self.p("y0"), self.p("method"))
        self.values[self._y] = self.model.y

    def step(self, t, h):
        self.values[self._y] = self.model.advance(self.values[self._u], h)
