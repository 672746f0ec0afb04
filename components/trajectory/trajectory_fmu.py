"""pythonfmu entry point of the ``Trajectory`` FMU; the class lives in ``components.trajectory.shell``.

One statement on purpose: components/common/entry.py says why.
"""
from components.common.entry import load

Trajectory = load(__file__, globals(), "components.trajectory.shell", "Trajectory")
