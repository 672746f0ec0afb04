"""The co-simulation engine (system/engine: FMI and SSP, nothing of quadrotors), the build of the
FMUs (system/build), the quadrotor application (system/quadrotor), tuning (system/tuning), the
project's wiring (project.py) and the command-line entry points (run.py, sweep.py, report.py,
interop.py, containers.py, tune.py, cli.py)."""

DISTRIBUTION = "quadrotor-cosim"   # pyproject's [project] name: cache folder, pip install hints


def early_signals(entry: bool = False) -> None:
    """An entry script of this folder run as a program (``python system/run.py``): until its signal
    policy is installed (system/engine/signals.py, cli.guarded), SIGINT, SIGTERM and SIGHUP end it
    at once with exit status 130 and one line: a signal during its imports gave Python's
    KeyboardInterrupt traceback (or, for SIGTERM and SIGHUP, a silent end) before. ``entry``: the
    caller is an entry point itself (the console command)."""
    import os
    import signal
    import sys
    import threading
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if threading.current_thread() is not threading.main_thread():
        return
    if not entry and (not path or os.path.dirname(os.path.abspath(path)) != os.path.dirname(os.path.abspath(__file__))):
        return

    def interrupted(signum, frame):   # pragma: no cover - the process ends here
        try:
            os.write(2, b"interrupted\n")
        finally:
            os._exit(130)
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) in (signal.SIG_DFL, signal.default_int_handler):
            signal.signal(sig, interrupted)


early_signals()
