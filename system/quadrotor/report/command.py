"""The report's command line (``python system/report.py``): options, the checks made before
anything is written (exit 2), the runs (or the runs of an earlier call, ``--reuse-runs``), then
every file of the report."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from quadrotor_cosim.system.engine import ConfigurationError
from quadrotor_cosim.system.engine.results import write_json
from quadrotor_cosim.system.project import OUT, ROOT, load_scenario
from quadrotor_cosim.system.quadrotor import statistics as st

from . import __doc__ as DOC
from . import docblocks, grids
from .claims import claims
from .experiments import SEEDS_DEFAULT, collect, experiment_jobs, scenario_files
from .figures import all_figures, figure_traces, trace_column
from .sensitivity import sensitivity
from .tables import build_tables, json_safe
from .text import Context, commit, write_report
from .verdicts import ReportInputError, readme_block, short_measure, update_readme, verdicts_markdown


def parser() -> argparse.ArgumentParser:
    from quadrotor_cosim.system import DISTRIBUTION
    ap = argparse.ArgumentParser(prog=f"{DISTRIBUTION} report", description=DOC,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(OUT / "report"), help="output folder (default out/report)")
    ap.add_argument("--seeds", type=int, default=SEEDS_DEFAULT,
                    help=f"noise seeds 1..N per scenario (default {SEEDS_DEFAULT}; 1: a quick look, no intervals)")
    ap.add_argument("--stop-time", type=float, help="shorten every run [s] (a smoke run)")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT)")
    ap.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    ap.add_argument("--python-blocks", action="store_true",
                    help="run the Python FMUs (default: every block's native build, bit-identical, where it can be built)")
    ap.add_argument("--update-readme", action="store_true",
                    help="rewrite README.md's generated verdict block from this report's verdicts.md, and the "
                         "generated blocks of docs/filter.md and docs/controller.md from its tables.json")
    ap.add_argument("--reuse-runs", action="store_true",
                    help="rebuild the report from the runs a previous call left in --out (no running)")
    ap.add_argument("--tuning", metavar="DIR",
                    help="include DIR/comparison.md of `quadrotor-cosim tune --compare ... --out DIR` "
                         "as the section on the equal-budget tuning of the two laws")
    ap.add_argument("--tuning-only", action="store_true",
                    help="with --tuning: only put that section into the existing --out/report.md (no runs)")
    ap.add_argument("--readme", default=str(ROOT / "README.md"), help=argparse.SUPPRESS)
    ap.add_argument("--docs", default=str(ROOT / "docs"), help=argparse.SUPPRESS)
    return ap


def tuning_only(args) -> int | None:
    """--tuning's checks; with --tuning-only, that section alone (0) or exit 2. None: go on."""
    from quadrotor_cosim.system.tuning import report_section
    try:
        if args.tuning_only and not args.tuning:
            raise ReportInputError("--tuning-only needs --tuning DIR (the folder of `python system/tune.py --compare`)")
        if args.tuning:
            report_section.check_folder(args.tuning)
        if args.tuning_only:
            report = Path(args.out) / "report.md"
            report_section.check_report(report)
            path = report_section.replace_section(report, report_section.section(args.tuning, report.parent, ROOT))
            print(f"tuning section from {args.tuning} written into {path}")
            return 0
    except (ReportInputError, report_section.SectionError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return None


def check(args) -> None:
    """Bad input raises ReportInputError, ConfigurationError or OSError, before anything is written."""
    if args.seeds < 1:
        raise ReportInputError(f"--seeds must be >= 1, got {args.seeds}")
    if args.workers < 1:
        raise ReportInputError(f"--workers must be >= 1, got {args.workers}")
    if args.stop_time is not None and not (math.isfinite(args.stop_time) and args.stop_time > 0):
        raise ReportInputError(f"--stop-time must be a positive number of seconds, got {args.stop_time}")
    if args.scheduler is not None and not args.serial:
        from quadrotor_cosim.system.engine.ensemble import check_address
        check_address(args.scheduler)        # malformed: at once (unreachable: when the runs start)
    if args.update_readme and not Path(args.readme).is_file():
        raise ReportInputError(f"--update-readme rewrites the verdict block of a source checkout's README.md, "
                               f"and {args.readme} does not exist (an installed package has none); the "
                               f"verdict table is written to --out as verdicts.md")
    if args.update_readme:
        readme_block(Path(args.readme))      # markers present, before anything is written
        docblocks.check(Path(args.docs))
    for name, p in scenario_files().items():   # every scenario loads before any run starts
        load_scenario(p, overrides={"stop_time": args.stop_time})


def reused_runs(args, out: Path, seeds: list[int]) -> tuple[dict, dict]:
    """(raw runs, run_info) of an earlier call in ``out``; ReportInputError if there are none
    or they were made with other seeds or stop time."""
    info_path = out / "runs" / "run_info.json"
    try:
        run_info = json.loads(info_path.read_text())
    except (OSError, ValueError) as e:
        raise ReportInputError(f"--reuse-runs: {info_path}: no record of a previous run ({e})") from None
    if run_info.get("seeds") != seeds or run_info.get("stop_time") != args.stop_time:
        raise ReportInputError(f"--reuse-runs: {info_path} records seeds 1..{len(run_info.get('seeds') or [])} and "
                               f"stop time {run_info.get('stop_time')}; pass the same --seeds and --stop-time")
    return st.load_runs(jobs(seeds), out), run_info


def jobs(seeds: list[int]) -> dict:
    """Every run of the report: the experiments on ``seeds``, the grids' new cells on theirs."""
    return {**experiment_jobs(seeds), **grids.grid_jobs(seeds)}


def new_runs(args, out: Path, seeds: list[int]) -> tuple[dict, dict]:
    """(raw runs, run_info) of every scenario and seed, run now; run_info saved in out/runs."""
    todo = jobs(seeds)
    load0 = os.getloadavg()[0]
    at = commit(out)
    t0 = time.perf_counter()
    raw = st.run_seeds(todo, out, stop_time=args.stop_time, workers=args.workers,
                       scheduler=args.scheduler, serial=args.serial, traces=figure_traces(seeds[0]),
                       native=False if args.python_blocks else None, trace_columns=trace_column)
    wall = time.perf_counter() - t0
    where, blocks = raw.pop("_where"), raw.pop("_blocks")
    cpu = [m.get("cpu_s", math.nan) for k, d in raw.items() if not k.startswith("_") for m in d.values() if m]
    run_info = {"runs": sum(len(j.seeds) for j in todo.values()), "seeds": seeds, "stop_time": args.stop_time,
                "wall_s": wall, "where": where, "blocks": blocks, "load": [load0, os.getloadavg()[0]],
                "cpu_s_total": math.fsum(c for c in cpu if math.isfinite(c)), "commit": at,
                "errors": raw["_errors"]}
    write_json(out / "runs" / "run_info.json", run_info)
    return raw, run_info


def write_all(args, out: Path, seeds: list[int], raw: dict, run_info: dict) -> Path:
    """Every file of the report from the runs: tables.json, verdicts.md, the figures, report.md."""
    raw.pop("_errors")
    traces = raw.pop("_traces")
    data = collect(raw, seeds)
    stats = claims(data)
    tables = build_tables(data, stats, seeds)
    tables["sensitivity"] = sensitivity(grids.collect(raw, data, seeds))
    tables["run"] = {k: v for k, v in run_info.items() if k != "errors"}
    figures = all_figures(out, stats, seeds[0], traces)
    write_json(out / "tables.json", json_safe(tables))
    verdicts_md = verdicts_markdown(stats, seeds)
    (out / "verdicts.md").write_text(verdicts_md)
    at = run_info["commit"] if not args.reuse_runs else commit(out)
    path = write_report(Context(out, data, tables, stats, figures, args, seeds, run_info, at))
    for e in stats:
        print(f"[{e['label']}] {e['id']}: {short_measure(e)}")
    print(f"{run_info['runs']} runs in {run_info['wall_s']:.0f} s wall; report: {path}")
    if args.update_readme:
        changed = update_readme(Path(args.readme), verdicts_md)
        print(f"README verdict block {'rewritten' if changed else 'unchanged'}: {args.readme}")
        saved = json.loads((out / "tables.json").read_text())   # the blocks from the file, as the test reads it
        for p in docblocks.update(Path(args.docs), saved):
            print(f"generated blocks rewritten: {p}")
    return path


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    done = tuning_only(args)
    if done is not None:
        return done
    out = Path(args.out)
    seeds = list(range(1, args.seeds + 1))
    try:
        check(args)
        if args.reuse_runs:
            raw, run_info = reused_runs(args, out, seeds)
    except (ReportInputError, ConfigurationError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not args.reuse_runs:
        try:
            raw, run_info = new_runs(args, out, seeds)
        except KeyboardInterrupt:
            print("interrupted: no report written (the finished runs are in runs/metrics.partial.jsonl)",
                  file=sys.stderr)
            return 130
    write_all(args, out, seeds, raw, run_info)
    return 0
