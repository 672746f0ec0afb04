"""Pack the quadrotor loop as fmpy container FMUs (system/quadrotor/containers.py).

    python -m quadrotor_cosim.system.containers [--out build/fmus] [--scenario scenarios/default.toml]
                                [--exchange gauss-seidel|jacobi]

writes ``FlightStack.fmu`` (trajectory + filter + controller; inputs ``<state>_meas``, outputs
the four controls) and ``ClosedLoop.fmu`` (all six components of the scenario's system; no
inputs; outputs every connected output as ``component.variable``). Exit status 2 on bad input.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


from quadrotor_cosim.system.engine import ConfigurationError
from quadrotor_cosim.system.engine.containers import EXCHANGES
from quadrotor_cosim.system.project import DEFAULT_SCENARIO, ROOT, load_scenario
from quadrotor_cosim.system.quadrotor.containers import build_closed_loop, build_flight_stack


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m quadrotor_cosim.system.containers", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "build" / "fmus"), help="output folder (default build/fmus)")
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    ap.add_argument("--exchange", choices=EXCHANGES,
                    help="connection order of the container's exchange (default: the scenario's algorithm)")
    args = ap.parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        out = Path(args.out)
        for path in (build_flight_stack(sc, out / "FlightStack.fmu", args.exchange),
                     build_closed_loop(sc, out / "ClosedLoop.fmu", args.exchange)):
            print(path)
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    from quadrotor_cosim.system.engine.cli import guarded
    exit_process(guarded(main))   # exit codes and no traceback (system/engine/cli.py)
