"""Parameter sweeps and Monte Carlo runs of a scenario on Dask distributed (system/engine/sweep.py).

examples:
    quadrotor-cosim scenarios list --kind sweep        # the shipped sweeps
    quadrotor-cosim scenarios copy seeds_and_scale my_sweep.toml --kind sweep
    quadrotor-cosim sweep my_sweep.toml --serial --out my_sweep --no-plots
    quadrotor-cosim sweep seeds_and_scale --workers 2 --out seeds_sweep --no-plots
    quadrotor-cosim sweep seeds_and_scale --workers 2 --out seeds_sweep --resume --no-plots

A sweep file (TOML) names a base scenario (``scenario = "default"``: a shipped one by name, or
a path relative to the sweep file), the seeds, fixed overrides ([set]) and what to vary ([grid]
or [random]); docs/performance.md describes the format. The runs use the project's FMU library
and applications (system/project.py) and go to out/sweeps/<sweep name> unless --out says
otherwise. Every block that has a native build runs it (bit-identical to the Python FMU,
docs/native.md) where the builds can be made; ``--python-blocks`` keeps the Python FMUs.
``--keep all`` writes every run's result folder under runs/ (by default only the table: the
metrics are streamed).
Exit code 0 when every run is ok, 1 if some failed, 2 on a bad sweep file, output folder or
scheduler address or a missing optional package (dask: one line naming the pip install,
as the console command prints), 130 interrupted (SIGINT, SIGTERM, SIGHUP); --debug shows a traceback.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


from quadrotor_cosim.system.api import LOADER, native_available
from quadrotor_cosim.system.cli import require
from quadrotor_cosim.system.engine import cli
from quadrotor_cosim.system.engine import sweep as _sweep
from quadrotor_cosim.system.engine.sweep import SweepError
from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.project import OUT, check_run, shipped_path
from quadrotor_cosim.system.quadrotor.plots import FIGURE_FORMATS


def run_sweep(sweep_file, out_dir=None, native=None, **kw) -> dict:
    """system.engine.sweep.run_sweep with the project's loader; default out/sweeps/<name>;
    ``native`` (default: where the builds can be made) runs the blocks' native builds."""
    if out_dir is None:
        out_dir = OUT / "sweeps" / Path(sweep_file).stem
    native = native_available() if native is None else native
    kw.setdefault("loader", LOADER)
    kw.setdefault("check", check_run)
    kw.setdefault("structure", {"native": 2 if native else False})
    res = _sweep.run_sweep(sweep_file, out_dir, **kw)
    res["blocks"] = "native FMI 2.0 builds" if native else "Python FMUs"
    return res


def main(argv=None) -> int:
    """The command line (exit codes and the no-traceback rule: system/engine/cli.py)."""
    return cli.guarded(_main, argv)


def _main(argv) -> int:
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} sweep", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep", help="a shipped sweep's name (scenarios list --kind sweep) or a sweep TOML file")
    ap.add_argument("--out", help="output folder (default out/sweeps/<sweep name>)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    ap.add_argument("--resume", action="store_true", help="continue: skip runs already in the table")
    ap.add_argument("--retry-failed", action="store_true", help="with --resume: run failed runs again")
    ap.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    ap.add_argument("--no-plots", action="store_true", help="skip summary.csv and the figure")
    ap.add_argument("--figure-format", choices=FIGURE_FORMATS, default="png",
                    help="file format of the sweep figure: png (300 dpi), svg or pdf (vector; default png)")
    ap.add_argument("--keep", choices=("metrics", "all"), default="metrics",
                    help="what a run keeps: its metrics in the table (default) or its result folder under runs/")
    ap.add_argument("--python-blocks", action="store_true",
                    help="run the Python FMUs (default: every block's native build, where it can be built)")
    args = ap.parse_args(argv)
    if args.workers < 1:
        print("error: --workers must be >= 1", file=sys.stderr)
        return 2
    missing = None if args.serial else require("dask.distributed")
    if missing:
        print(missing, file=sys.stderr)
        return 2
    try:
        res = run_sweep(shipped_path("sweep", args.sweep), args.out, scheduler=args.scheduler, workers=args.workers,
                        resume=args.resume, retry_failed=args.retry_failed, serial=args.serial,
                        plots=not args.no_plots, figure_format=args.figure_format, keep=args.keep,
                        native=False if args.python_blocks else None)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; finished runs are in the table, continue with --resume", file=sys.stderr)
        return 130
    print(f"{res['runs']} runs: {res['ran']} run now, {res['skipped']} skipped (already in the table); "
          f"{res['ok']} ok, {res['failed']} failed; {res['wall_s']:.1f} s wall; {res['blocks']} in {res['where']}")
    print(f"table: {res['table']}")
    for f in res["files"]:
        print(f"summary: {f}")
    return 0 if res["failed"] == 0 else 1


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    cli.install_exit_guard()
    exit_process(main())
