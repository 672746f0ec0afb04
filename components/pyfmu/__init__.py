"""Our FMI 2.0 co-simulation C layer for the project's Python FMUs (docs/python_fmus.md)."""
