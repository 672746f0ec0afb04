"""pythonfmu entry point of the ``BacksteppingController`` FMU; the class lives in ``components.controller.shell``.

One statement on purpose: components/common/entry.py says why.
"""
from components.common.entry import load

BacksteppingController = load(__file__, globals(), "components.controller.shell", "BacksteppingController")
