"""Studies: model-level experiments behind the docs (no FMI). Never packed into an FMU.

    python -m quadrotor_cosim.studies.closed_loop       # controller stability investigation (docs/controller.md)
    python -m quadrotor_cosim.studies.qr_order_study    # Q/R order and Tables 3/4 (docs/filter.md)
"""
