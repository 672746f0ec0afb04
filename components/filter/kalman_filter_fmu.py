"""pythonfmu entry point of the ``KalmanFilter`` FMU; the class lives in ``components.filter.filter_shell``.

One statement on purpose: components/common/entry.py says why.
"""
from components.common.entry import load

KalmanFilter = load(__file__, globals(), "components.filter.filter_shell", "KalmanFilter")
