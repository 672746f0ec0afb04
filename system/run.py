"""Co-simulate a scenario: results.csv, metrics.json and plots in an output folder.

    python system/run.py                         # the default scenario (scenarios/default.toml)
    python system/run.py scenarios/hover.toml --out out/hover --stop-time 5
    python system/run.py SCENARIO.toml --algorithm jacobi --seed 7
    python system/run.py model.ssp                # an SSP archive with its DefaultExperiment
    python system/run.py model.fmu --stop-time 2  # one FMU alone, inputs at their start values
    python system/run.py --set controller.k1=3 --format mat --real-time 1
    python system/run.py SCENARIO.toml --isolate     # every FMU in its own worker process
    python system/run.py --native                # every block as its native FMU (no Python inside)
    python system/run.py --native-fmi 3          # ... their FMI 3.0 builds

Missing or stale FMUs are built first (build/fmus/, content hash of their sources).
Exit codes: 0 done, 1 the run failed (results so far kept as results.incomplete.csv),
2 bad input (nothing written), 130 interrupted by SIGINT/SIGTERM/SIGHUP (results so far kept);
--debug shows the traceback of an unexpected error (system/engine/cli.py).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


from quadrotor_cosim.system.engine import ALGORITHMS, ConfigurationError, SimulationError
from quadrotor_cosim.system.engine import cli, execution, postprocess, signals, staging
from quadrotor_cosim.system.engine.scenario import Scenario
from quadrotor_cosim.system.engine import inputs, manifest
from quadrotor_cosim.system.engine.formats import FORMATS, check_format
from quadrotor_cosim.system.engine.scenario import FIGURE_FORMATS
from quadrotor_cosim.system.project import DEFAULT_SCENARIO, OUT, ROOT, SCENARIOS, load_scenario, resolve, select_native

SHOWN_WARNINGS = 5      # the rest are counted on the console and listed in metrics.json


def _real_time_factor(text: str) -> float:
    try:
        f = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (f > 0 and f < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return f


def run_scenario(sc: Scenario, out_dir: Path, progress: bool = False, plots: bool | None = None,
                 **options) -> dict:
    """Run one scenario into out_dir (system.engine.execution.run_scenario; options: real_time,
    result_format, argv); stops between steps when this process got SIGTERM/SIGINT/SIGHUP
    (the one signal policy, system/engine/signals.py)."""
    return execution.run_scenario(sc, out_dir, progress=progress, plots=plots,
                                  should_stop=signals.stop_requested, **options)


def _summary(sc: Scenario, info: dict) -> str:
    lines = [f"{info['steps']} steps of {info['step']} s in {info['wall_time_s']:.2f} s wall "
             f"({info.get('realtime_factor') or 0:.0f}x real time), results: {info['results']}"]
    app = postprocess.application(sc.application)
    if app is not None:
        lines += app.summary(info)
    warnings = info.get("warnings", [])
    for w in warnings[:SHOWN_WARNINGS]:
        lines.append(f"warning: {w}")
    if len(warnings) > SHOWN_WARNINGS:
        lines.append(f"... and {len(warnings) - SHOWN_WARNINGS} more warnings (all in metrics.json)")
    rt = info.get("real_time")
    if rt:
        late = rt["lateness_ms"]
        lines.append(f"real time x{rt['factor']:g}: {rt['overruns']} of {rt['points']} steps late; "
                     f"lateness p50 {late['p50']:.3f} ms, p99 {late['p99']:.3f} ms, max {late['max']:.3f} ms")
    return "\n".join(lines)


def main(argv=None) -> int:
    """The command line (exit codes and the no-traceback rule: system/engine/cli.py)."""
    return cli.guarded(_main, argv)


def _main(argv) -> int:
    ap = argparse.ArgumentParser(
        prog="python system/run.py", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                    help=f"scenario TOML file, .ssp archive or .fmu, told apart by content "
                         f"(default: {DEFAULT_SCENARIO.relative_to(ROOT)})")
    ap.add_argument("--out", help="output folder (default: out/<path under scenarios/>, e.g. out/hover; "
                                  "out/<name>-<hash> for a scenario elsewhere)")
    ap.add_argument("--stop-time", type=float, help="override the scenario's stop time [s]")
    ap.add_argument("--algorithm", choices=ALGORITHMS, help="override the co-simulation algorithm")
    ap.add_argument("--seed", type=int, help="override the noise seed")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    ap.add_argument("--set", action="append", default=[], metavar="COMP.PARAM=VALUE",
                    help="set a parameter (repeatable), typed by the FMU's declaration")
    ap.add_argument("--format", default="csv", choices=FORMATS,
                    help="results file format beside results.csv (mat: MAT v5; hdf5: needs h5py)")
    ap.add_argument("--figure-format", choices=FIGURE_FORMATS,
                    help="file format of the figures: png (300 dpi), svg or pdf (default: the scenario's, png)")
    ap.add_argument("--real-time", nargs="?", type=_real_time_factor, const=1.0, metavar="FACTOR",
                    help="pace the steps against the wall clock (FACTOR x real time, default 1)")
    ap.add_argument("--native", action="store_true",
                    help="run every block that has a native build as its native FMU (<Model>C, FMI 2.0)")
    ap.add_argument("--native-fmi", type=int, choices=(2, 3), default=None,
                    help="with 3: the native FMI 3.0 builds (<Model>C_FMI3); implies --native")
    ap.add_argument("--isolate", action="store_true",
                    help="run every FMU in its own worker process (system/engine/isolation.py)")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    args = ap.parse_args(argv)
    try:
        check_format(args.format)
        sc = inputs.load(args.scenario, {"stop_time": args.stop_time, "algorithm": args.algorithm,
                                         "seed": args.seed, "figure_format": args.figure_format},
                         args.set, load_scenario, resolve)
        if args.native or args.native_fmi:
            sc = select_native(sc, args.native_fmi or 2)
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.isolate:
        sc.isolate_all = True
    if args.out:
        out = Path(args.out)
        owner = manifest.other_scenario(out, sc.path)
        # a scenario of the same file name from another folder is most likely an accident; any
        # other scenario may replace the result (published only when its own run ends: staging)
        if owner is not None and Path(owner).name == Path(sc.path).name:
            print(f"error: {out} holds the complete result of another scenario ({owner}); "
                  f"choose another --out or remove that folder", file=sys.stderr)
            return 2
    else:
        out = manifest.distinct_folder(staging.default_out(sc.path, OUT, SCENARIOS), sc.path)
    staging.check_writable(out)
    try:
        info = run_scenario(sc, out, progress=True, plots=False if args.no_plots else None,
                            real_time=args.real_time, result_format=args.format,
                            argv=sys.argv if argv is None else sys.argv[:1] + list(argv))
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        kept = f"partial results kept in {out}" if getattr(e, "published", False) else \
            f"nothing could be written; {out} is as it was"
        print(f"error: the run failed: {e}\n{kept}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted; partial results kept in {out} (marked incomplete)", file=sys.stderr)
        return 130
    print(f"{sc.name}: {sc.description}".rstrip(": "))
    print(_summary(sc, info))
    print(f"output folder: {out}")
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    cli.install_exit_guard()
    exit_process(main())
