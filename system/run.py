"""Co-simulate a scenario: results.csv, metrics.json and plots in an output folder.

    python system/run.py                         # the default scenario (scenarios/default.toml)
    python system/run.py scenarios/hover.toml --out out/hover --stop-time 5
    python system/run.py SCENARIO.toml --algorithm jacobi --seed 7

Missing or stale FMUs are built first (build/fmus/, content hash of their sources).
Exit codes: 0 done, 1 the run failed (results so far kept as results.incomplete.csv),
2 bad input (nothing written), 130 interrupted (results so far kept).
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from system.master import ALGORITHMS, ConfigurationError, Master, SimulationError  # noqa: E402
from system.results import CsvStream, write_json  # noqa: E402
from system.scenario import DEFAULT_SCENARIO, ROOT, Scenario, build_system, load_scenario  # noqa: E402


_STOP = {"signal": None}


def _on_signal(signum, frame):
    # Only set a flag: an exception raised here could surface inside an FMU's Python code
    # (pythonfmu FMUs run in this interpreter) and corrupt its C layer. The master checks the
    # flag between steps, then stops, frees every FMU and keeps the results so far.
    _STOP["signal"] = signum


def stop_requested() -> bool:
    return _STOP["signal"] is not None


def run_scenario(sc: Scenario, out_dir: Path, progress: bool = False, plots: bool | None = None,
                 quiet: bool = True) -> dict:
    """Run one scenario into out_dir; returns the metrics dict (also written to metrics.json).

    Raises ConfigurationError before writing anything when the input is bad; on a
    failure during the run, keeps the partial results (marked incomplete) and re-raises.
    """
    from system import metrics as metrics_mod
    configs, links = build_system(sc)
    master = Master(configs, links, step=sc.step, algorithm=sc.algorithm, order=sc.order,
                    record=sc.outputs, bounds=sc.bounds)
    n_steps = master.steps_for(sc.stop_time)
    out_dir = Path(out_dir)
    stream = CsvStream(out_dir, master.record_names)
    bar = None
    report = None
    if progress:
        try:
            from tqdm import tqdm
            bar = tqdm(total=n_steps, unit="step", delay=2.0, mininterval=0.5, leave=False,
                       desc=sc.name, file=sys.stderr)
            last = [0]

            def report(done, total):
                if done - last[0] >= 100 or done == total:
                    bar.update(done - last[0])
                    last[0] = done
        except ImportError:  # pragma: no cover
            bar = None
    t0 = time.perf_counter()
    info = {"scenario": str(sc.path), "ssd": str(sc.ssd_path), "algorithm": sc.algorithm,
            "order": master.order, "step": sc.step, "stop_time": sc.stop_time, "seed": sc.seed,
            "fmus": {c.name: str(c.fmu) for c in configs},
            "warnings": master.warnings + [f"connection removed by 'drop': {d}"
                                           for d in getattr(sc, "dropped", [])]}
    try:
        done = master.run(sc.stop_time, stream, progress=report, should_stop=stop_requested)
    except BaseException as e:
        path = stream.close(complete=False)
        info.update(complete=False, steps_done=max(stream.rows - 1, 0), steps=n_steps,
                    error=f"{type(e).__name__}: {e}", results=path.name,
                    wall_time_s=time.perf_counter() - t0)
        write_json(out_dir / "metrics.json", info)
        raise
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    path = stream.close(complete=True)
    info.update(complete=True, steps=done, results=path.name, wall_time_s=wall,
                realtime_factor=sc.stop_time / wall if wall > 0 else None)
    info.update(metrics_mod.compute_from_csv(path, sc))
    write_json(out_dir / "metrics.json", info)
    if plots if plots is not None else sc.plots:
        from system import plots as plots_mod
        info["plots"] = plots_mod.make_plots(path, out_dir, sc)
        write_json(out_dir / "metrics.json", info)
    return info


def _summary(info: dict) -> str:
    lines = [f"{info['steps']} steps of {info['step']} s in {info['wall_time_s']:.2f} s wall "
             f"({info.get('realtime_factor') or 0:.0f}x real time), results: {info['results']}"]
    tr = info.get("tracking_rmse")
    if tr:
        lines.append("tracking RMSE [m, rad]: " + ", ".join(f"{k} {v:.4g}" for k, v in tr.items()
                                                            if isinstance(v, float)))
    er = info.get("estimation_rmse")
    if er:
        lines.append("estimation RMSE x1e-4: " + ", ".join(f"{k} {v * 1e4:.3g}" for k, v in er.items()))
    tv = info.get("control_total_variation")
    if tv:
        lines.append("control total variation: " + ", ".join(f"{k} {v:.4g}" for k, v in tv.items()))
    for w in info.get("warnings", [])[:5]:
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python system/run.py", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                    help=f"scenario TOML file (default: {DEFAULT_SCENARIO.relative_to(ROOT)})")
    ap.add_argument("--out", help="output folder (default: out/<scenario name>)")
    ap.add_argument("--stop-time", type=float, help="override the scenario's stop time [s]")
    ap.add_argument("--algorithm", choices=ALGORITHMS, help="override the co-simulation algorithm")
    ap.add_argument("--seed", type=int, help="override the noise seed")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    args = ap.parse_args(argv)
    try:
        sc = load_scenario(args.scenario, overrides={"stop_time": args.stop_time,
                                                     "algorithm": args.algorithm, "seed": args.seed})
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else ROOT / "out" / sc.name
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"error: cannot use {out} as the output folder: {e}", file=sys.stderr)
        return 2
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    _STOP["signal"] = None
    try:
        info = run_scenario(sc, out, progress=True, plots=False if args.no_plots else None)
    except ConfigurationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"error: the run failed: {e}\npartial results kept in {out}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted; partial results kept in {out} (marked incomplete)", file=sys.stderr)
        return 130
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    print(f"{sc.name}: {sc.description}".rstrip(": "))
    print(_summary(info))
    print(f"output folder: {out}")
    return 0


if __name__ == "__main__":
    from system.master import exit_process
    exit_process(main())
