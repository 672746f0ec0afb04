"""Evaluation rate of the tuner: candidates (and runs) per minute on 1 and 2 Dask workers.

    python benchmarks/tune_rate.py [--spec scenarios/tuning/default.toml] [--trials 8]
                                   [--seeds 5] [--workers 1 2] [--stop-time S] [--native]
                                   [--results benchmarks/tune_rate.md]

Runs a fresh study of the spec (its scenario, space and objective) with the given number of
candidates and seeds, once per worker count, on a new LocalCluster each (the cluster start is
timed separately and not counted), and prints candidates/min, runs/min and, from the measured
rate, an estimate (labelled as such) of the wall time of a 200-candidate, 5-seed study.
``--native`` measures, for each worker count, the Python blocks and then the native C blocks
(``tune.py --native``) one after the other, and states native / Python as a ratio within that
pair (the machine is shared: a ratio of two neighbouring measurements is the figure to trust,
and the two studies' candidates and scores are checked to be identical). With ``--results``
the table goes to that markdown file too. The load average is printed beside the figures.
"""
from __future__ import annotations

import argparse
import copy
import datetime
import os
import platform
import sys
import tempfile
import time
from pathlib import Path


def loadavg() -> str:
    with open("/proc/loadavg") as fh:
        return " ".join(fh.read().split()[:3])


def measure(spec, workers: int, trials: int) -> dict:
    from quadrotor_cosim.system.engine.ensemble import Pool
    from quadrotor_cosim.system.tuning import study as study_mod
    load_before = loadavg()
    t0 = time.perf_counter()
    pool = Pool(workers)
    start = time.perf_counter() - t0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t1 = time.perf_counter()
            st = study_mod.run_study(spec, Path(tmp), pool, trials, log=None)
            wall = time.perf_counter() - t1
            n = study_mod.counts(st)["complete"]
            told = [(t.params, t.user_attrs.get("scores")) for t in st.get_trials(deepcopy=False)
                    if t.state.name == "COMPLETE"]
    finally:
        pool.close()
    runs = n * len(spec.seeds)
    return {"workers": workers, "native": spec.native, "candidates": n, "runs": runs, "wall_s": wall,
            "cluster_start_s": start, "candidates_per_min": 60 * n / wall, "runs_per_min": 60 * runs / wall,
            "load": f"{load_before} -> {loadavg()}", "told": told}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default="scenarios/tuning/default.toml")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=5, help="seeds per candidate (1..N)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--stop-time", type=float, help="override the scenario's stop time")
    ap.add_argument("--native", action="store_true",
                    help="also measure the native C blocks beside the Python ones (ratio per worker count)")
    ap.add_argument("--results", help="write the table to this markdown file too")
    args = ap.parse_args(argv)
    from quadrotor_cosim.system.tuning.adapter import blocks_label
    from quadrotor_cosim.system.tuning.spec import load_spec
    # both block kinds are built here, before any cluster starts
    spec = load_spec(args.spec, native=0)
    if args.native:
        load_spec(args.spec, native=2)
    spec.seeds = list(range(1, args.seeds + 1))
    spec.holdout_seeds = [s + 1000 for s in spec.holdout_seeds]
    if args.stop_time:
        spec.stop_time = args.stop_time
    kinds = [0, 2] if args.native else [0]
    head = (f"spec {args.spec}: {args.trials} candidates x {args.seeds} seeds, batch {spec.batch}, "
            f"stop time {spec.stop_time or 'of the scenario'}; {os.cpu_count()} CPUs; load average before: "
            f"{loadavg()}")
    print(head, flush=True)
    rows, lines = [], []
    for w in args.workers:
        pair = {}
        for native in kinds:
            sp = copy.deepcopy(spec)
            sp.native = native
            r = measure(sp, w, args.trials)
            rows.append(r)
            pair[native] = r
            est = 200 * 5 / r["runs_per_min"]     # minutes: 1000 runs at the measured run rate
            print(f"{w} worker(s), {blocks_label(native)}: {r['candidates']} candidates ({r['runs']} runs) in "
                  f"{r['wall_s']:.1f} s (cluster start {r['cluster_start_s']:.1f} s, not counted): "
                  f"{r['candidates_per_min']:.2f} candidates/min, {r['runs_per_min']:.1f} runs/min; "
                  f"estimate (from this rate) for 200 candidates x 5 seeds: {est:.0f} min; "
                  f"load {r['load']}", flush=True)
        if args.native:
            ratio = pair[2]["runs_per_min"] / pair[0]["runs_per_min"]
            same = pair[2]["told"] == pair[0]["told"]
            lines.append(f"{w} worker(s): native / Python evaluation rate {ratio:.2f}x; candidates and "
                         f"scores identical: {same}")
            print(lines[-1], flush=True)
    print("load average after:", loadavg())
    if args.results:
        md = ["# Tuner evaluation rate", "",
              f"Command: `python benchmarks/tune_rate.py {' '.join(argv if argv is not None else sys.argv[1:])}`  ",
              f"Date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC  ",
              f"Machine: nproc {os.cpu_count()}, Python {platform.python_version()}, {platform.platform()}  ",
              head.split("; load")[0] + ". Cluster start not counted. The machine is shared: the load "
              "average (1, 5, 15 min) before -> after each measurement is given; compare rates within a "
              "row pair, not across runs.", "",
              "| workers | blocks | candidates | runs | wall s | candidates/min | runs/min | load average |",
              "|---:|---|---:|---:|---:|---:|---:|---|"]
        for r in rows:
            md.append(f"| {r['workers']} | {blocks_label(r['native'])} | {r['candidates']} | {r['runs']} | "
                      f"{r['wall_s']:.1f} | {r['candidates_per_min']:.2f} | {r['runs_per_min']:.1f} | {r['load']} |")
        md += [""] + [f"{x}  " for x in lines] + [f"Load average after: {loadavg()}", ""]
        Path(args.results).write_text("\n".join(md))
        print(f"written: {args.results}")
    return 0


if __name__ == "__main__":
    from quadrotor_cosim.system.engine import exit_process
    exit_process(main())
