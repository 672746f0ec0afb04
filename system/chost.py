"""A scenario through the C master (system/engine/cstep/fmi2_master.c): no Python in the loop.

examples:
    quadrotor-cosim interop chost hover --native --stop-time 1 --compare --out hover_chost

Writes ``DIR/plan.txt`` and the system's FMUs unzipped under ``DIR/fmus/`` (system/engine/cplan.py),
compiles the C master for linux64 (``DIR/fmi2_master``) and runs it into ``DIR/results_linux64.csv``;
``--wine`` also compiles the win64 build (``DIR/fmi2_master.exe``, mingw-w64) and runs it under wine
with the FMUs' win64 DLLs into ``DIR/results_win64.csv``. ``--native``: every block that has a
native build runs it (system.project.select_native, as ``quadrotor-cosim run --native``); FMI 2.0 only.
``--compare`` runs our Python master with the same algorithm and prints, per platform, how many
columns are bit for bit the same and the largest difference. DIR defaults to out/<scenario>_chost.

Exit status: 0; 1 a build or run failed, or a comparison exceeds 1e-9 relative; 2 bad input.
"""
from __future__ import annotations

import os
from pathlib import Path

from quadrotor_cosim.system.engine import ConfigurationError
from quadrotor_cosim.system.engine.cplan import (HostError, check_binaries, compare_rows, compile_host, master_rows, run_host,
                                 write_plan)
from quadrotor_cosim.system.project import OUT, load_scenario, resolve

TOLERANCE = 1e-9   # issue 13 item 6: the C master against our master, relative
EXE = {"linux64": "fmi2_master", "win64": "fmi2_master.exe"}


def add_parser(sub) -> None:
    p = sub.add_parser("chost", help="run a scenario in the C master (linux64, and win64 under wine)",
                       description=__doc__, formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="a shipped scenario's name or a scenario .toml")
    p.add_argument("--native", action="store_true",
                   help="every block that has a native build runs it (as run --native)")
    p.add_argument("--wine", action="store_true", help="also run the win64 build under wine")
    p.add_argument("--compare", action="store_true", help="compare with our master, same algorithm")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), help="default: the scenario's")
    p.add_argument("--stop-time", type=float, help="stop time [s] (default: the scenario's)")
    p.add_argument("--out", help="output folder (default out/<scenario>_chost)")


def main(args) -> int:
    import sys
    try:
        sc = load_scenario(args.scenario, overrides={"stop_time": args.stop_time}, native=args.native)
        system = resolve(sc)
        out = Path(args.out) if args.out else OUT / f"{sc.name}_chost"
        platforms = ["linux64", "win64"] if args.wine else ["linux64"]
        notes = check_binaries(system.master(algorithm=args.algorithm), platforms)
        plan = write_plan(system, out, algorithm=args.algorithm, platforms=platforms)
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for note in notes:
        print(f"note: {note}{'; --native runs the native builds' if not args.native else ''}", file=sys.stderr)
    algorithm = args.algorithm or sc.algorithm
    print(f"plan: {plan}")
    runs = {}
    try:
        for platform in platforms:
            exe = compile_host(out / EXE[platform], platform)
            run = run_host(exe, plan, under_wine=platform == "win64")
            csv = out / f"results_{platform}.csv"
            text = ",".join(run.columns) + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in run.rows)
            csv.write_text(text, newline="\n")
            runs[platform] = run
            print(f"{platform}: {len(run.rows)} rows x {len(run.columns) - 1} columns in {run.wall:.2f} s wall "
                  f"({'under wine, ' if platform == 'win64' else ''}process start to exit) -> {csv}")
    except HostError as e:
        print(f"error: chost: {e}", file=sys.stderr)
        return 1
    if not args.compare:
        return 0
    columns, ours, wall = master_rows(system, algorithm)
    load = f"; load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    print(f"our master ({algorithm}): {len(ours)} rows in {wall:.2f} s wall (Master.run only){load}")
    worst = 0.0
    for platform, run in runs.items():
        try:
            c = compare_rows(columns, ours, run.columns, run.rows)
        except HostError as e:
            print(f"error: chost: {platform}: {e}", file=sys.stderr)
            return 1
        same = "bit for bit" if c.identical == c.columns else \
            f"max relative difference {c.max_rel:.3e} ({c.worst}), max absolute {c.max_abs:.3e}"
        print(f"{platform} vs our master over {c.rows} rows: {c.identical} of {c.columns} columns bit-identical; "
              f"{same}")
        worst = max(worst, c.max_rel)
    return 0 if worst < TOLERANCE else 1
