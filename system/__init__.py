"""The co-simulation engine (system/engine: FMI and SSP, nothing of quadrotors), the build of the
FMUs (system/build), the quadrotor application (system/quadrotor), tuning (system/tuning), the
project's wiring (project.py) and the command-line entry points (run.py, sweep.py, report.py,
interop.py, containers.py, tune.py, cli.py)."""

DISTRIBUTION = "quadrotor-cosim"   # pyproject's [project] name: cache folder, pip install hints
