"""The paper's experiments on external vehicles: RotorPy's multirotors as the plant.

    python system/vehicles.py                          # the section: out/vehicles/vehicles.md
    python system/vehicles.py --out docs/report/vehicles    # the committed one (a few minutes)
    python system/vehicles.py --seeds 3 --stop-time 15 --vehicles hummingbird
    python system/vehicles.py --from-runs DIR [--tuning out/tuning/crazyflie]   # text again, no runs

The main job, the disturbance scenario and the KF estimation scenario on RotorPy's model of
Table 1's vehicle, the Hummingbird and the Crazyflie, aerodynamics and motor dynamics on and
off, the controller with Table 1's vehicle model and with the vehicle's; our plant on the same
seeds for paired differences; a motor-lag sweep (system/quadrotor/vehicles.py says what runs).
Writes DIR/vehicles.md, its figures and DIR/runs.json. Needs the extra rotorpy.

Exit codes: 0 done, 2 bad input (nothing written), 130 interrupted (nothing written).
"""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def main(argv=None) -> int:
    from quadrotor_cosim.system.engine import cli
    return cli.guarded(_main, argv, prog="vehicles")


def _main(argv) -> int:
    from quadrotor_cosim.system.quadrotor import vehicles as study
    ap = argparse.ArgumentParser(prog="python system/vehicles.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/vehicles", help="output folder (default out/vehicles)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N per configuration (default 5)")
    ap.add_argument("--stop-time", type=float, default=20.0,
                    help="stop time of every run [s] (default 20; the transient ends at 10 s)")
    ap.add_argument("--vehicles", nargs="+", choices=list(study.VEHICLES), default=list(study.VEHICLES),
                    help="the RotorPy vehicles (default: all three)")
    ap.add_argument("--no-lag-sweep", action="store_true", help="leave out the motor-lag sweep")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    ap.add_argument("--from-runs", metavar="DIR", help="write the text again from DIR/runs.json (no runs)")
    ap.add_argument("--tuning", metavar="DIR", help="a tune.py output folder (its validation on held-out seeds "
                    "is added)")
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.workers < 1:
        print("vehicles: error: --seeds and --workers must be >= 1", file=sys.stderr)
        return 2
    if not args.stop_time > 10.0:
        print(f"vehicles: error: --stop-time {args.stop_time:g} must be above the 10 s transient", file=sys.stderr)
        return 2
    tuning = Path(args.tuning) if args.tuning else None
    if tuning is not None and not all((tuning / f).is_file() for f in ("validation.md", "validation.csv",
                                                                          "evaluations.csv")):
        print(f"vehicles: error: --tuning {tuning}: no validation.md, validation.csv and evaluations.csv there "
              f"(python system/tune.py SPEC --out "
              f"{tuning} writes it)", file=sys.stderr)
        return 2
    command = "python system/vehicles.py " + " ".join(shlex.quote(a) for a in (argv or []))
    if args.from_runs:
        import json
        runs = Path(args.from_runs) / "runs.json"
        try:
            saved = json.loads(runs.read_text())
        except (OSError, ValueError) as e:
            print(f"vehicles: error: --from-runs {args.from_runs}: cannot read {runs.name}: {e}", file=sys.stderr)
            return 2
        out = Path(args.out) if "--out" in (argv or []) else Path(args.from_runs)
        print(study.write(saved, out, saved.get("command", command), tuning))
        return 0
    from quadrotor_cosim.system.cli import require
    missing = require("rotorpy", "dask.distributed", extra="rotorpy,sweep")
    if missing:
        print(missing, file=sys.stderr)
        return 2
    plan = study.plan(range(1, args.seeds + 1), args.stop_time, tuple(args.vehicles),
                      () if args.no_lag_sweep else study.LAGS_MS)
    saved = study.run(plan, args.workers, args.scheduler)
    saved["command"] = command.strip()
    md = study.write(saved, Path(args.out), saved["command"], tuning)
    print(f"{md} ({saved['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
