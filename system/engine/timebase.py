"""The time base: communication points counted in integers, t_k = t_0 + k h exactly.

10 s at 0.01 s is 1000 steps ending at 10.0: t_k is computed from the step as a fraction,
never by adding h up (fmpy's simulate_ssp accumulates ``time += h`` and overshoots).
"""
from __future__ import annotations

import math
from fractions import Fraction

from .errors import ConfigurationError


class TimeBase:
    def __init__(self, step: float, start: float = 0.0):
        if isinstance(step, bool) or not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise ConfigurationError(f"communication step {step!r} must be a positive number of seconds")
        self.step = float(step)
        self.start = float(start)
        self.step_fraction = Fraction(repr(self.step)).limit_denominator(10**9)
        self._start_fraction = Fraction(repr(self.start))

    def steps_for(self, stop_time: float) -> int:
        """Whole number of steps from the start to ``stop_time``; else an error with nearby times."""
        n = (Fraction(repr(float(stop_time))) - self._start_fraction) / self.step_fraction
        if n.denominator != 1 or n < 0:
            k = float(n)
            raise ConfigurationError(
                f"stop time {stop_time!r} s is not a whole number of {self.step!r} s steps from "
                f"{self.start!r} s ({k:.6g} steps); use e.g. "
                f"{float(self._start_fraction + math.floor(k) * self.step_fraction):g} "
                f"or {float(self._start_fraction + math.ceil(k) * self.step_fraction):g}")
        return int(n)

    def time_at(self, k: int) -> float:
        return float(self._start_fraction + k * self.step_fraction)

    def integer_form(self) -> tuple[int, int, int]:
        """(a, b, c) with t_k = (a + k b) / c: one correctly rounded integer division per step,
        equal to :meth:`time_at` (the hot loop's form)."""
        s0, h = self._start_fraction, self.step_fraction
        return s0.numerator * h.denominator, h.numerator * s0.denominator, s0.denominator * h.denominator
