"""pythonfmu entry point of the ``DisturbanceGenerator`` FMU; the class lives in ``components.disturbance.shell``.

One statement on purpose: components/common/entry.py says why.
"""
from components.common.entry import load

DisturbanceGenerator = load(__file__, globals(), "components.disturbance.shell", "DisturbanceGenerator")
