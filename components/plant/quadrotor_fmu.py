"""pythonfmu entry point of the ``Quadrotor`` FMU; the class lives in ``components.plant.shell``.

One statement on purpose: components/common/entry.py says why.
"""
from components.common.entry import load

Quadrotor = load(__file__, globals(), "components.plant.shell", "Quadrotor")
