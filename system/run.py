"""Co-simulate a scenario: results.csv, metrics.json and figures in an output folder.

examples:
    quadrotor-cosim run --stop-time 2                  # the main job (scenario 'default'), 2 s
    quadrotor-cosim run hover --stop-time 1 --no-plots # a shipped scenario by name (scenarios list)
    quadrotor-cosim run default --start-time 1 --stop-time 2 --step 0.005
    quadrotor-cosim run hover --stop-time 1 --output 'plant.*' --output-interval 0.1
    quadrotor-cosim run --stop-time 1 --set controller.A1_x=2 --format mat --no-plots
    quadrotor-cosim run --native --stop-time 1 --no-plots   # every block native: out/default-native
    quadrotor-cosim run --stop-time 3 --no-plots --animate  # and the vehicle on its path (MP4 or GIF)
    quadrotor-cosim export hover hover.ssp             # (an archive to run next)
    quadrotor-cosim run hover.ssp --stop-time 1        # an SSP archive with its DefaultExperiment
    quadrotor-cosim run hover.ssp --stop-time 1 --timeout 60 --log-level info

A run takes a shipped scenario's name, a scenario .toml, an .ssp archive, an .fmu (alone, its
inputs at their start values or from --input-file), an .ssd, or a folder holding an unpacked
SSP or FMU. Missing or stale FMUs are built first (one line says how many). The default output
folder is out/<scenario> (out/<scenario>-native, -native-fmi3 for --native runs) under the
checkout, or ./out when installed; a folder holding another scenario's result is never reused.
--input-file: a CSV whose first column is time and whose header names unconnected inputs
(component.variable), applied as FMPy does (Reals interpolated linearly, others held).
Exit codes: 0 done, 1 the run failed or hit --timeout (results so far kept as
results.incomplete.csv), 2 bad input (nothing written), 130 interrupted by SIGINT/SIGTERM/SIGHUP
(results so far kept); --debug shows the traceback of an unexpected error.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


from quadrotor_cosim.system.engine import ALGORITHMS, ConfigurationError, SimulationError
from quadrotor_cosim.system.engine.errors import OutputError
from quadrotor_cosim.system.engine import cli, execution, postprocess, signals, staging
from quadrotor_cosim.system.engine.paths import check_path_text
from quadrotor_cosim.system.engine.scenario import Scenario
from quadrotor_cosim.system.engine import inputs, manifest
from quadrotor_cosim.system.engine.formats import FORMATS, check_format
from quadrotor_cosim.system.engine.scenario import FIGURE_FORMATS
from quadrotor_cosim.system import DISTRIBUTION
from quadrotor_cosim.system.project import OUT, SCENARIOS, load_scenario, resolve, select_native

SHOWN_WARNINGS = 5      # the rest are counted on the console and listed in metrics.json


def _real_time_factor(text: str) -> float:
    from quadrotor_cosim.system.engine.pacing import MAX_FACTOR, MIN_FACTOR
    try:
        f = float(text)
    except ValueError:
        f = None
    if f is None or not (MIN_FACTOR <= f <= MAX_FACTOR):
        raise argparse.ArgumentTypeError(f"expected a number from {MIN_FACTOR:g} to {MAX_FACTOR:g} "
                                         f"(x real time), got {text!r}")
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


def _beside(where, out) -> str:
    return "" if Path(where) == Path(out).resolve() else f"; the complete result in {out} is unchanged"


def _kept(e: BaseException, out: Path) -> str:
    where = getattr(e, "published_to", None)
    if getattr(e, "kept_in", None) is not None:
        return f"{out} is as it was"
    if not getattr(e, "published", False) or where is None:
        return f"nothing could be written; {out} is as it was"
    return f"partial results kept in {where}" + _beside(where, out)


def main(argv=None) -> int:
    """The command line (exit codes and the no-traceback rule: system/engine/cli.py)."""
    return cli.guarded(_main, argv)


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}") from None
    if not (0 < x < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return x


def _seconds(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if x != x or abs(x) == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds, got {text!r}")
    return x


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=f"{DISTRIBUTION} run", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default="default",
                    help="a shipped scenario's name, a scenario .toml, an .ssp, an .fmu, an .ssd or a folder "
                         "holding an unpacked SSP or FMU, told apart by content (default: default)")
    ap.add_argument("--out", help="output folder (default: out/<scenario>, out/<scenario>-native with --native)")
    ap.add_argument("--start-time", type=_seconds, metavar="T", help="start time [s] (default: the scenario's, 0)")
    ap.add_argument("--stop-time", type=_positive, metavar="T", help="stop time [s] (default: the scenario's)")
    ap.add_argument("--step", type=_positive, metavar="H",
                    help="communication step [s]; stop - start must be a whole number of steps (default: the scenario's, 0.01)")
    ap.add_argument("--algorithm", choices=ALGORITHMS, help="the co-simulation algorithm (default: the scenario's)")
    ap.add_argument("--seed", type=int, help="the noise seed (default: the scenario's)")
    ap.add_argument("--set", action="append", default=[], metavar="COMP.PARAM=VALUE",
                    help="set a parameter (repeatable), typed by the FMU's declaration")
    ap.add_argument("--output", action="append", default=[], metavar="PATTERN",
                    help="a variable the result files keep, 'component.variable' or a pattern ('plant.*', "
                         "'*.nis_*'; repeatable; recorded if it is not); default: every recorded one")
    ap.add_argument("--output-interval", type=_positive, metavar="DT",
                    help="seconds between the rows the result files keep, a whole number of steps (default: every step)")
    ap.add_argument("--input-file", metavar="CSV",
                    help="time and values of unconnected inputs, applied as FMPy does (Reals linearly interpolated)")
    ap.add_argument("--timeout", type=_positive, metavar="SECONDS",
                    help="stop the run after this much wall time (results so far kept, exit 1)")
    ap.add_argument("--log-level", choices=("error", "warning", "info", "debug"),
                    help="print the FMUs' messages at this level and above as they come (default: none printed "
                         "live; warnings are summarised at the end)")
    ap.add_argument("--fmu-logging", action="store_true",
                    help="the FMUs' debug logging on (fmi2SetDebugLogging, every category) and their messages printed")
    ap.add_argument("--no-plots", action="store_true", help="skip the figures")
    ap.add_argument("--animate", action="store_true",
                    help="also an animation of the vehicle on its path (animation.mp4 with ffmpeg, else .gif)")
    ap.add_argument("--format", default="csv", choices=FORMATS,
                    help="results file beside results.csv: mat (the Dymola/OpenModelica MAT v4 result layout), "
                         "mat5 (plain MAT v5 matrices), hdf5 (needs h5py)")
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
    return ap


class _Deadline:
    """should_stop of a run with --timeout: a stop request, or the wall-time limit (a failure)."""

    def __init__(self, seconds: float):
        import time
        self.seconds, self.clock = seconds, time.monotonic
        self.end = None      # counted from the first step (FMU builds and instantiation before it)

    def __call__(self) -> bool:
        if self.end is None:
            self.end = self.clock() + self.seconds
        elif self.clock() > self.end:
            raise SimulationError(f"--timeout: {self.seconds:g} s of wall time reached", None, float("nan"))
        return signals.stop_requested()


def _input_path(arg: str) -> str:
    """A file (or a folder holding an unpacked SSP or FMU) as given, else a shipped scenario of
    that name (``run hover``; ``out/default``, a result folder, does not hide ``default``)."""
    from quadrotor_cosim.system.project import shipped_files, shipped_path
    p = Path(arg)
    if p.is_file() or (p / "SystemStructure.ssd").is_file() or (p / "modelDescription.xml").is_file():
        return arg
    if p.exists() and not ({arg, f"{arg}.toml"} & set(shipped_files("scenario"))):
        return arg          # a folder of something else: kind_of says what it lacks
    return str(shipped_path("scenario", arg))


def _main(argv) -> int:
    args = parser().parse_args(argv)
    try:
        check_format(args.format)
        sc = inputs.load(_input_path(args.scenario),
                         {"stop_time": args.stop_time, "algorithm": args.algorithm, "start_time": args.start_time,
                          "step": args.step, "seed": args.seed, "figure_format": args.figure_format},
                         args.set, load_scenario, resolve)
        if args.native or args.native_fmi:
            sc = select_native(sc, args.native_fmi or 2)
        if args.output:   # recorded besides the default set, as a scenario's outputs
            sc.outputs = list(sc.outputs or []) + [p for p in args.output if p != "time"]
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.isolate:
        sc.isolate_all = True
    ident = sc.source or sc.path          # what the user handed over: the scenario, .ssp or .fmu
    if args.out:
        out = Path(args.out)
        check_path_text(out, "--out")
        owner = manifest.other_scenario(out, ident)
        # a scenario of the same file name from another folder is most likely an accident; any
        # other scenario may replace the result (published only when its own run ends: staging)
        if owner is not None and Path(owner).name == Path(ident).name:
            print(f"error: {out} holds the complete result of another scenario ({owner}); "
                  f"choose another --out or remove that folder", file=sys.stderr)
            return 2
    else:
        out = staging.default_out(ident, OUT, SCENARIOS)
        if args.native or args.native_fmi:   # never the Python run's folder
            out = out.with_name(out.name + ("-native-fmi3" if args.native_fmi == 3 else "-native"))
        out = manifest.distinct_folder(out, ident)
    stop = _Deadline(args.timeout) if args.timeout else signals.stop_requested
    try:
        info = execution.run_scenario(
            sc, out, progress=True, plots=False if args.no_plots else None, should_stop=stop,
            real_time=args.real_time, result_format=args.format,
            argv=sys.argv if argv is None else sys.argv[:1] + list(argv),
            output=args.output or None, output_interval=args.output_interval,
            input_file=args.input_file, log_level=args.log_level, fmu_logging=args.fmu_logging)
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OutputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except SimulationError as e:
        print(f"error: the run failed: {e}\n{_kept(e, out)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:
        where = getattr(e, "published_to", None)
        if where is None:
            print(f"interrupted; nothing was kept: {out} is as it was", file=sys.stderr)
        else:
            print(f"interrupted; partial results kept in {where} (marked incomplete)"
                  + _beside(where, out), file=sys.stderr)
        return 130
    print(f"{sc.name}: {sc.description}".rstrip(": "))
    print(_summary(sc, info))
    if args.animate:
        from quadrotor_cosim.system.engine.results import read_csv_columns
        from quadrotor_cosim.system.quadrotor.animation import animate
        cols = {"time"} | {f"{c}.{k}" for c in ("plant", "filter") for k in ("x", "y", "z", "phi", "theta", "psi")} \
            | {f"trajectory.{k}_d" for k in ("x", "y", "z")}
        print(f"animation: {animate(*read_csv_columns(out / info['results'], cols), out)}")
    print(f"output folder: {out}")
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    cli.install_exit_guard()
    exit_process(main())
