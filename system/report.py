"""Reproduce the paper's Section 4 by one command: run every experiment, compare with the paper.

    quadrotor-cosim report                   # all scenarios, full length, into out/report/
    quadrotor-cosim report --out DIR --stop-time 5   # shortened (a smoke run)

Writes DIR/report.md, DIR/tables.json and each run's folder under DIR/runs/<scenario>/
(system/quadrotor/report/ does the work). Exit status 2 on bad input, 1 on an
unexpected error, 130 on SIGINT/SIGTERM/SIGHUP (the runs so far kept).
"""
from __future__ import annotations



from quadrotor_cosim.system.engine import cli
from quadrotor_cosim.system.quadrotor.report.command import main as _main


def main(argv=None) -> int:
    """The command line (exit codes, signals, no traceback: system/engine/cli.py)."""
    return cli.guarded(_main, argv)


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    cli.install_exit_guard()
    exit_process(main())
