"""Sensor: measured states z = x + v (the paper's measured states P~ of eq 51) with faults.

Plain Python, no FMI. Per channel (one of the 12 states), in this order:

1. ``z = x + v``                                  (eq 51: measured state)
2. scale fault from its onset:   ``z = k * z``    (k: scale factor)
3. bias fault from its onset:    ``z = z + b``
4. stuck-at fault from its onset: ``z = c``       (c: the stuck value)
5. dropout fault from its onset: ``z = held``     (the last output before the dropout)
6. a non-finite z (NaN/inf from the inputs or the fault arithmetic) is
   replaced by ``held``: the output is never NaN.

``held`` is the last output written by :meth:`SensorModel.commit` (0.0 before
the first commit). :meth:`measure` is pure; the FMU calls ``commit`` in
``step()`` with the output at the step's start time, so reading outputs any
number of times never changes the result.

Faults are described by a text per kind, e.g. ``"x=0.5, phi=0.02@3"``:
channel ``=`` value, optionally ``@`` onset time [s] (default: the kind's
onset parameter); dropout takes channel names only (``"vx@2, y"``).
"""
from __future__ import annotations

import math
import re

from ..common.interface import STATE_NAMES

FAULT_KINDS = ("scale", "bias", "stuck", "dropout")  # application order

# tolerance of the onset comparison: master times are sums of step sizes
ONSET_EPS = 1e-9

_ENTRY = re.compile(r"^(?P<ch>[A-Za-z_]+)(?:=(?P<val>[^@]+))?(?:@(?P<on>.+))?$")


class FaultSpecError(ValueError):
    """A fault description that cannot be parsed."""


def parse_faults(kind: str, text: str, default_onset: float = 0.0):
    """``"x=0.5, phi=0.02@3"`` -> [(channel index, value, onset)] (value None for dropout)."""
    if kind not in FAULT_KINDS:
        raise FaultSpecError(f"unknown fault kind {kind!r}")
    out = []
    seen = set()
    for raw in re.split(r"[,;\s]+", text.strip()):
        if not raw:
            continue
        m = _ENTRY.match(raw)
        if not m:
            raise FaultSpecError(f"fault_{kind}: cannot read entry {raw!r} "
                                 "(expected channel=value[@onset])")
        ch, val, on = m.group("ch"), m.group("val"), m.group("on")
        if ch not in STATE_NAMES:
            raise FaultSpecError(f"fault_{kind}: {ch!r} is not a state ({', '.join(STATE_NAMES)})")
        if ch in seen:
            raise FaultSpecError(f"fault_{kind}: channel {ch!r} listed twice")
        seen.add(ch)
        if kind == "dropout":
            if val is not None:
                raise FaultSpecError(f"fault_dropout: entry {raw!r} takes no value (channel[@onset])")
            value = None
        else:
            if val is None:
                raise FaultSpecError(f"fault_{kind}: entry {raw!r} needs a value (channel=value)")
            value = _number(kind, raw, val)
        onset = default_onset if on is None else _number(kind, raw, on)
        out.append((STATE_NAMES.index(ch), value, onset))
    return out


def _number(kind, raw, s):
    try:
        x = float(s)
    except ValueError:
        raise FaultSpecError(f"fault_{kind}: {s!r} in {raw!r} is not a number") from None
    if not math.isfinite(x):
        raise FaultSpecError(f"fault_{kind}: {s!r} in {raw!r} is not finite")
    return x


class SensorModel:
    """Measured states with per-channel faults and a last-good-value hold."""

    def __init__(self, faults=None, initial_hold=(0.0,) * 12):
        # faults: {kind: [(channel, value, onset)]}
        faults = faults or {}
        ops = []  # (channel, kind, value, onset - eps), in application order
        for kind in FAULT_KINDS:
            for ch, value, onset in faults.get(kind, ()):
                ops.append((ch, kind, value, onset - ONSET_EPS))
        ops.sort(key=lambda o: (o[0], FAULT_KINDS.index(o[1])))
        self.ops = tuple(ops)
        self.held = list(float(x) for x in initial_hold)

    def measure(self, t, x, v):
        """Outputs at time t for true states x and noise v (does not change state)."""
        z = [a + b for a, b in zip(x, v)]  # eq 51: measured state = true + noise
        held = self.held
        for ch, kind, value, onset in self.ops:
            if t < onset:
                continue
            if kind == "scale":
                z[ch] = value * z[ch]
            elif kind == "bias":
                z[ch] = z[ch] + value
            elif kind == "stuck":
                z[ch] = value
            else:  # dropout
                z[ch] = held[ch]
        for i in range(12):
            zi = z[i]
            if zi - zi != 0.0:  # NaN or +-inf
                z[i] = held[i]
        return z

    def commit(self, z):
        """Remember the outputs z (all finite) as the last good values."""
        self.held = list(z)
