"""pythonfmu entry point of the ``Sensor`` FMU; the class lives in ``components.sensor.shell``.

One statement on purpose: components/common/entry.py says why.
"""
from components.common.entry import load

Sensor = load(__file__, globals(), "components.sensor.shell", "Sensor")
