"""The C master (system/engine/cstep/fmi2_master.c) against our Python master, one run.

    python benchmarks/chost.py [--scenario S] [--stop-time T] [--repeat N] [--no-wine] [--results PATH]

Every block native (system.project.select_native, as ``system/run.py --native``), the
scenario's algorithm. Interleaved repeats, median wall time of each:

  (a) our master: ``Master.run`` of the resolved system into a list of rows (FMUs already
      extracted and loaded by a first, untimed run; no CSV);
  (b) the C master, linux64: process start to exit (plan read, FMUs loaded, CSV of every
      recorded column at every point written to a pipe), and the C master's own clock() of its
      initialisation and steps;
  (c) the win64 build under wine with the FMUs' win64 DLLs, a warm prefix (its first start,
      which creates the prefix, is timed once and reported apart), the same two figures;
  (a') (b') (c') the same with one recorded column instead of all (the links' values are
      exchanged as before): what the stepping costs without the CSV of every column.

Ratios are to (a) measured in the same run. Every repeat's rows are compared with (a)'s.
Results go to stdout and to benchmarks/chost.md (--results to change). The machine is shared:
the load average is printed before and after.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from quadrotor_cosim.system.chost import EXE
from quadrotor_cosim.system.engine.cplan import HostError, compare_rows, compile_host, master_rows, run_host, write_plan
from quadrotor_cosim.system.project import DEFAULT_SCENARIO, load_scenario, resolve

ROOT = Path(__file__).resolve().parents[1]

CLOCK = re.compile(r", ([0-9.]+) s \(clock\(\)")


def own_clock(stderr: str) -> float:
    m = CLOCK.search(stderr)
    return float(m.group(1)) if m else float("nan")


def one_column(plan: Path) -> Path:
    """The plan with its first ``record`` line only."""
    lines = plan.read_text().splitlines()
    first = next(i for i, s in enumerate(lines) if s.startswith("record "))
    out = plan.with_name("plan_one_column.txt")
    out.write_text("\n".join(s for i, s in enumerate(lines) if i == first or not s.startswith("record ")) + "\n")
    return out


def master_wall(system, record) -> float:
    m = system.master(record=record)
    t0 = time.perf_counter()
    m.run(system.scenario.stop_time, lambda row: None)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    ap.add_argument("--stop-time", type=float)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-wine", action="store_true")
    ap.add_argument("--results", default=str(ROOT / "benchmarks" / "chost.md"))
    args = ap.parse_args(argv)
    load_before = os.getloadavg()[0]
    sc = load_scenario(args.scenario, overrides={"stop_time": args.stop_time}, native=True)
    system = resolve(sc)
    platforms = ["linux64"] if args.no_wine else ["linux64", "win64"]
    with tempfile.TemporaryDirectory(prefix="qcosim_chost_bench_") as tmp:
        tmp = Path(tmp)
        plan = write_plan(system, tmp / "plan")
        plan_one = one_column(plan)
        env = dict(os.environ, WINEPREFIX=str(tmp / "wineprefix"), WINEDEBUG="-all")
        exes = {p: compile_host(tmp / EXE[p], p) for p in platforms}
        columns, ours, _ = master_rows(system)            # untimed: extraction, loading
        first_wine = None
        if "win64" in exes:
            first_wine = run_host(exes["win64"], plan, under_wine=True, env=env).wall
        probe = system.master().probes[:1]
        walls = {k: [] for k in ["python", *platforms, "python1", *(p + "1" for p in platforms)]}
        clocks = {p: [] for p in [*platforms, *(p + "1" for p in platforms)]}
        ratios = {p: [] for p in platforms}
        worst = {p: (0, 0.0) for p in platforms}
        for _ in range(args.repeat):
            columns, ours, wall = master_rows(system)
            walls["python"].append(wall)
            for p in platforms:
                run = run_host(exes[p], plan, under_wine=p == "win64", env=env)
                walls[p].append(run.wall)
                clocks[p].append(own_clock(run.stderr))
                ratios[p].append(run.wall / wall)
                c = compare_rows(columns, ours, run.columns, run.rows)
                worst[p] = (c.identical, max(worst[p][1], c.max_rel))
            walls["python1"].append(master_wall(system, probe))
            for p in platforms:
                run = run_host(exes[p], plan_one, under_wine=p == "win64", env=env)
                walls[p + "1"].append(run.wall)
                clocks[p + "1"].append(own_clock(run.stderr))
    load_after = os.getloadavg()[0]
    med = {k: statistics.median(v) for k, v in walls.items()}
    lines = [f"# Benchmark: the C master vs our master, {Path(args.scenario).name}, every block native", "",
             f"Command: `python benchmarks/chost.py{' ' + ' '.join(argv) if argv else ''}`  ",
             f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  ",
             f"Run: {sc.stop_time:g} s simulated at {sc.step:g} s ({len(ours) - 1} steps), {sc.algorithm}, "
             f"{len(columns) - 1} recorded columns, median of {args.repeat} interleaved repeats; nproc "
             f"{os.cpu_count()}.  ",
             f"Load average (1 min) before / after: {load_before:.2f} / {load_after:.2f} (shared machine).", "",
             "| variant | wall s (median) | own clock() s | ratio to (a), per repeat | rows vs (a) |",
             "|---|---:|---:|---|---|",
             f"| (a) our master, Master.run, rows kept in memory | {med['python']:.3f} | - | 1 | - |"]
    labels = {"linux64": "(b) C master, linux64, process start to exit, CSV to a pipe",
              "win64": "(c) C master, win64 under wine (warm prefix), process start to exit"}
    for p in platforms:
        ident, rel = worst[p]
        same = "all columns bit-identical" if ident == len(columns) else \
            f"{ident} of {len(columns)} columns bit-identical, max relative difference {rel:.2e}"
        lines.append(f"| {labels[p]} | {med[p]:.3f} | {statistics.median(clocks[p]):.3f} | "
                     f"{', '.join(f'{r:.2f}' for r in ratios[p])} | {same} |")
    lines.append(f"| (a') our master, one recorded column, null sink | {med['python1']:.3f} | - | 1 | - |")
    for p in platforms:
        lines.append(f"| ({labels[p][1]}') as {labels[p][:3]}, one recorded column | {med[p + '1']:.3f} | "
                     f"{statistics.median(clocks[p + '1']):.3f} | {med[p + '1'] / med['python1']:.2f} (medians) | - |")
    n = len(ours) - 1
    lines += ["", "Per step from the C master's own clock(), one recorded column: " + ", ".join(
        f"{p} {statistics.median(clocks[p + '1']) / n * 1e6:.1f} µs" for p in platforms)
        + f"; our master (a') {med['python1'] / n * 1e6:.1f} µs (wall)."]
    if first_wine is not None:
        lines += ["", f"First wine start in a new prefix (creates it), the same run: {first_wine:.1f} s wall."]
    text = "\n".join(lines) + "\n"
    print(text)
    Path(args.results).write_text(text)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except HostError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
