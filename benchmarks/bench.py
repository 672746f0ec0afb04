"""Speed of one communication step, ours against the floor and two third-party masters.

examples:
    quadrotor-cosim bench --smoke                   # 1 s, 1 repeat, quick check (results.md not written)

Without --smoke: the default scenario, 10 s, 5 repeats, into benchmarks/results.md (a
checkout) or --results FILE; --long adds a one-hour run (peak RSS); --layer compares only our
FMI layer with pythonfmu's binary (in a checkout: python benchmarks/bench.py ...).

In one process, interleaved repeats (median reported), microseconds per communication step:

  (a) floor: the model cores of the scenario called directly in one plain Python loop, no FMI,
      in the master's Gauss-Seidel data flow (benchmarks/floor.py); its last values are
      checked bit for bit against the master's;
  (b) our master (system/engine), Gauss-Seidel and Jacobi, null sink (stepping only), and
      run_scenario end to end (CSV streaming and metrics included);
  (b') (b) Gauss-Seidel with every Python FMU carrying pythonfmu 0.7.0's export binary instead of
      our FMI layer (components/pyfmu; same archive otherwise): the layer's speed-up, as a ratio
      within each repeat, and per call in the per-call table;
  (c) fmpy.ssp.simulate_ssp on the same system exported with system.interop.export_ssp
      (Jacobi, one get/set call per variable; ignores the SSD's parameter bindings, so it runs
      the FMUs' defaults; 1001 steps for 10 s); its stepping loop timed alone;
  (d) libcosim on the same .ssp (Jacobi): a tight ``simulate_until`` loop, no observer;
  (e) our master with the C plant (components/plant_c) swapped in by a scenario override
      ``[components.plant] fmu = ".../QuadrotorC.fmu"``; skipped with a message if the C plant
      or a C compiler is missing;
  (f) our master with every block native (``system.project.select_native``, what
      ``quadrotor-cosim run --native`` runs: components/native, FMI 2.0), Gauss-Seidel and
      Jacobi, null sink; its last values are compared with (b)'s;
  (g) the same native FMUs in libcosim and (h) in fmpy.ssp.simulate_ssp, from the .ssp of the
      native system (system.interop.export_ssp), as (d) and (c).

The native system's time per FMI call too, and the price of one raw ctypes call into a native
FMU (where the time that is not spent inside the FMUs goes).
  (i) our master with every FMU isolated in its own worker process (``run.py --isolate``,
      system/engine/isolation.py): one round trip per component and phase; the cost of isolation
      per step is (i) - (b) Gauss-Seidel.

Then the time per call of every FMU's fmi2DoStep, fmi2SetReal and fmi2GetReal (Gauss-Seidel,
measured around each C call), and the floor's time per model core. Results go to stdout and,
unless --smoke, to benchmarks/results.md (--results PATH to change).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadrotor_cosim.benchmarks import bench_end_to_end, bench_full, bench_layer, bench_report
from quadrotor_cosim.benchmarks.bench_common import ROOT
from quadrotor_cosim.system.project import DEFAULT_SCENARIO

# The parts, one job each: bench_common (clock, machine, scenarios), bench_ours (our master's
# rows), bench_others (the third-party masters), bench_calls (the per-call costs), bench_long
# (--long), bench_end_to_end (--end-to-end), bench_layer (--layer), bench_full (the full run's
# measurements), bench_report (results.md's text).


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="quadrotor-cosim bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help="scenario: a shipped name or a .toml (default: default)")
    ap.add_argument("--stop-time", type=float, default=None, help="simulated seconds per measurement (default 10, smoke 1)")
    ap.add_argument("--repeat", type=int, default=None, help="interleaved repeats, median reported (default 5, smoke 1)")
    ap.add_argument("--smoke", action="store_true", help="quick check: 1 s, 1 repeat, results.md not written")
    ap.add_argument("--long", action="store_true", help="also a one-hour simulated run: peak RSS")
    ap.add_argument("--long-time", type=float, default=3600.0, help="simulated seconds of --long (default 3600)")
    ap.add_argument("--results", help="Markdown output (default benchmarks/results.md; none with --smoke)")
    ap.add_argument("--end-to-end", action="store_true",
                    help="only run_scenario against the stepping loop on the full scenario (prints, writes nothing)")
    ap.add_argument("--layer", action="store_true",
                    help="only the FMI-layer comparison: (a), (b) and (b') alternated --repeat times "
                         "(default 15) and the per-call costs (prints, writes nothing)")
    args = ap.parse_args(argv)
    from quadrotor_cosim.system.project import scenario_path
    from quadrotor_cosim.system.engine import ConfigurationError
    try:
        args.scenario = str(scenario_path(args.scenario))   # a shipped scenario by name too
    except ConfigurationError as e:
        ap.error(str(e))
    if args.layer:
        return bench_layer.main(Path(args.scenario), args.stop_time or 5.0, args.repeat or 15)
    if args.end_to_end:
        return bench_end_to_end.main(Path(args.scenario), args.repeat or 3)
    stop = args.stop_time or (1.0 if args.smoke else 10.0)
    reps = args.repeat or (1 if args.smoke else 5)
    cmd = "python benchmarks/bench.py " + " ".join(argv if argv is not None else sys.argv[1:])
    from quadrotor_cosim.benchmarks.floor import Unsupported
    try:
        measured = bench_full.run(Path(args.scenario), stop, reps, args.smoke, args.long_time if args.long else None, cmd)
    except Unsupported as e:   # before anything is written
        print(f"bench: error: {args.scenario}: {e}; the full benchmark times the six-block closed loop "
              "(--end-to-end times any scenario)", file=sys.stderr)
        return 2
    text = bench_report.text(measured)
    print(text)
    out = args.results or (None if args.smoke else str(ROOT / "benchmarks" / "results.md"))
    if out:
        Path(out).write_text(text)
        print(f"written: {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    rc = main()
    # Leave without interpreter finalisation once the results are written: tearing down the
    # third-party FMU libraries at exit has sporadically aborted ("corrupted double-linked list",
    # docs/reliability.md); exit_process also removes the FMU extraction folders.
    from quadrotor_cosim.system.engine import exit_process
    exit_process(rc)
