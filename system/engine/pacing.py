"""Real-time pacing: the master waits for the wall clock, as libcosim's ``--real-time`` does.

Communication point k is due at ``t0 + k * step / factor`` of the wall clock (factor 1: real
time, 2: twice as fast), t0 being the wall time of the first point. A point that arrives before
its deadline sleeps until it (never a busy wait), so simulated time never runs ahead of the
wall clock; one that arrives after it is an overrun and goes on at once (the deadlines stay on
the fixed grid, so one late step does not shift the rest). The lateness of every point (when
it goes on, minus its deadline: the overrun, or the overshoot of the sleep) gives the jitter
figures (p50, p99, max) in metrics.json under ``real_time``. A rule of our own. The factor is
a number from ``MIN_FACTOR`` to ``MAX_FACTOR`` (our rule: at 1e-9 a 0.01 s step waited 115 days);
with ``should_stop`` a wait looks at it every ``SLICE`` seconds and a stop request ends it
(KeyboardInterrupt), however long the period.
"""
from __future__ import annotations

import math
import time
from typing import Callable, Optional

from .errors import ConfigurationError


MIN_FACTOR, MAX_FACTOR = 1e-3, 1e6
SLICE = 0.1   # s: a long wait looks at the stop request this often


def check_factor(factor) -> float:
    """The real-time factor as a float, or ConfigurationError naming the range."""
    if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not math.isfinite(factor) \
            or not MIN_FACTOR <= factor <= MAX_FACTOR:
        raise ConfigurationError(f"--real-time: the factor must be a number from {MIN_FACTOR:g} to {MAX_FACTOR:g} "
                                 f"(x real time), got {factor!r}")
    return float(factor)


class Pacer:
    """Called once per recorded row (one per communication point); sleeps to the next deadline."""

    def __init__(self, step: float, factor: float = 1.0,
                 clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep,
                 should_stop: Optional[Callable[[], bool]] = None):
        factor = check_factor(factor)
        self.should_stop = should_stop
        self.period = step / factor
        self.factor = float(factor)
        self.clock, self.sleep = clock, sleep
        self.t0: float | None = None
        self.k = 0
        self.late: list[float] = []     # seconds each point arrived after its deadline (>= 0)
        self.overruns = 0
        self.last: float | None = None  # wall time the last point went on

    def __call__(self, row=None) -> None:
        now = self.clock()
        if self.t0 is None:              # the first point (t_0) starts the wall clock
            self.t0 = now
        else:
            deadline = self.t0 + self.k * self.period
            if now > deadline:
                self.overruns += 1       # the previous step took longer than its period
            else:
                self._wait(deadline - now)   # wait for this point's deadline
                now = self.clock()
            self.late.append(max(now - deadline, 0.0))   # overrun, or the sleep's overshoot
        self.last = now
        self.k += 1

    def _wait(self, seconds: float) -> None:
        if self.should_stop is None:
            self.sleep(seconds)
            return
        end = self.clock() + seconds
        while True:
            if self.should_stop():
                raise KeyboardInterrupt("stopped on request while waiting for the wall clock")
            left = end - self.clock()
            if left <= 0:
                return
            self.sleep(min(SLICE, left))

    def report(self) -> dict:
        """Overruns and lateness percentiles in milliseconds (metrics.json ``real_time``)."""
        late = sorted(self.late)

        def pct(p):
            if not late:
                return 0.0
            return 1e3 * late[min(len(late) - 1, int(math.ceil(p / 100 * len(late))) - 1)]
        return {"factor": self.factor, "period_s": self.period, "points": len(late),
                "span_s": (self.last - self.t0) if self.t0 is not None else 0.0,   # first to last point
                "overruns": self.overruns,
                "lateness_ms": {"p50": pct(50), "p99": pct(99), "max": 1e3 * late[-1] if late else 0.0}}
