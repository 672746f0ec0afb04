"""One scenario run into an output folder: results.csv, metrics.json, the application's artefacts.

Order of work: resolve and check everything, let the application's observer check its
settings and the columns (nothing is written before this point); take the folder's lock and a
private staging folder (staging.py); stream rows to the CSV and the observer; close the CSV; write
metrics.json; the observer's artefacts (plots); publish the staging folder as the output folder by
one rename. A failure or an interruption publishes what was computed, marked incomplete.
The manifest and the column units are written first (into the staging folder); a MAT/HDF5 copy
of the results after metrics.json.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable, Optional, Union

from .errors import SimulationError
from .formats import check_format, column_units, convert, write_units
from .manifest import write as write_manifest
from .pacing import Pacer
from .postprocess import Observer, make_observer
from .results import CsvStream, write_json
from .session import ObserverSink, Tee
from .scenario import Scenario, resolve
from .staging import Staging

Progress = Union[bool, Callable[[int, int], None]]


def _progress_bar(progress: Progress, total: int, desc: str):
    """(callback, closer) for a tqdm bar, a caller's callback, or none."""
    if callable(progress):
        return progress, None
    if not progress:
        return None, None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None, None
    bar = tqdm(total=total, unit="step", delay=2.0, mininterval=0.5, leave=False, desc=desc,
               file=sys.stderr)
    last = [0]

    def report(done, n):
        if done - last[0] >= 100 or done == n:
            bar.update(done - last[0])
            last[0] = done
    return report, bar


def run_scenario(sc: Scenario, out_dir: Path, progress: Progress = False, plots: Optional[bool] = None,
                 should_stop: Optional[Callable[[], bool]] = None, real_time: Optional[float] = None,
                 result_format: str = "csv", argv: Optional[list] = None, trace=None) -> dict:
    """Run one scenario into out_dir; returns the metrics dict (also written to metrics.json).

    ``real_time``: pace the steps against the wall clock at this factor (engine.pacing);
    ``result_format``: csv, mat, mat5 or hdf5 (engine.formats; the CSV is always written);
    ``argv``: the command line recorded in manifest.json (default sys.argv);
    ``trace``: a session.Trace that gets the rows too (the API's results in memory).

    Raises ConfigurationError before writing anything when the input is bad; on a failure
    during the run, keeps the partial results (marked incomplete) and re-raises.
    """
    check_format(result_format)
    resolved = resolve(sc)
    master = resolved.master()
    n_steps = master.steps_for(sc.stop_time)
    observer = make_observer(sc, sc.plots if plots is None else plots)
    observer.start(["time"] + master.record_names)
    options = {"real_time": real_time, "format": result_format, "argv": argv, "trace": trace}
    with Staging(Path(out_dir)) as staged:
        return _run_staged(sc, resolved, master, n_steps, observer, staged, progress, should_stop,
                           options)


def _write_failure(e: BaseException, rows: int, out_dir: Path) -> BaseException:
    """The exception to raise: a write error (disk full, ...) becomes a failure of the run."""
    if isinstance(e, OSError):
        return SimulationError(f"writing the results into {out_dir} failed after {rows} rows: "
                               f"{e.strerror or e}")
    return e


def _run_staged(sc: Scenario, resolved, master, n_steps: int, observer, staged: Staging,
                progress: Progress, should_stop, options: dict) -> dict:
    work = staged.path
    real_time, result_format = options["real_time"], options["format"]
    pacer = Pacer(sc.step, real_time) if real_time is not None else None
    units = column_units(resolved, master.record_names)
    stream = CsvStream(work, master.record_names)
    write_units(work, units)
    write_manifest(work, resolved, options["argv"], {"format": result_format, "real_time": real_time})
    columns = 1 + len(master.record_names)
    sinks = [stream] + ([] if type(observer) is Observer else [ObserverSink(observer, columns)]) + \
        ([options["trace"]] if options["trace"] is not None else [])
    sink = stream if len(sinks) == 1 else Tee(sinks, columns)
    if pacer is not None:   # paced row by row: no blocks
        def sink(row, inner=sink, pace=pacer):
            inner(row)
            pace(row)
    from . import cloop, csvtext
    cloop.module()              # the engine's C parts compile on first use (once per machine):
    csvtext.formatter()         # here, not inside the run's reported wall time
    report, bar = _progress_bar(progress, n_steps, sc.name)
    info = {"scenario": str(sc.path), "ssd": str(sc.ssd_path), "algorithm": sc.algorithm,
            "application": sc.application, "order": master.order, "step": sc.step,
            "stop_time": sc.stop_time, "seed": sc.seed,
            "fmus": {c.name: str(c.fmu) for c in resolved.components},
            "warnings": master.warnings + [f"connection removed by 'drop': {d}" for d in resolved.dropped]
            + [f"rows of a run that died were kept in {p}" for p in staged.recovered],
            "manifest": "manifest.json", "units": "results.units.json"}
    t0 = time.perf_counter()
    try:
        done = master.run(sc.stop_time, sink, progress=report, should_stop=should_stop)
    except BaseException as e:
        err = _write_failure(e, stream.rows, staged.out_dir)
        info.update(complete=False, steps_done=max(stream.rows - 1, 0), steps=n_steps,
                    error=f"{type(err).__name__}: {err}", wall_time_s=time.perf_counter() - t0)
        if pacer is not None:
            info["real_time"] = pacer.report()
        try:
            info["results"] = stream.close(complete=False).name
            try:
                info.update(observer.result(complete=False))
            except Exception:  # too few rows for the metrics: the run's error is what matters
                pass
            write_json(work / "metrics.json", info)
        except OSError:   # not even the incomplete marker can be written: keep the old result
            raise err from None
        staged.publish()
        err.published = True   # the caller may say that the partial results are kept
        if err is e:
            raise
        raise err from None
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    try:
        path = stream.close(complete=True)
        info.update(complete=True, steps=done, results=path.name, wall_time_s=wall,
                    realtime_factor=sc.stop_time / wall if wall > 0 else None)
        if pacer is not None:
            info["real_time"] = pacer.report()
        info.update(observer.result(complete=True))
        write_json(work / "metrics.json", info)
        converted = convert(result_format, path, units, resolved)   # after the CSV and metrics are safe
        if converted is not None:
            info["results_" + result_format] = converted.name
            write_json(work / "metrics.json", info)
    except OSError as e:
        raise _write_failure(e, stream.rows, staged.out_dir) from None
    try:
        extra = observer.after(path, work)
        if extra:
            info.update(extra)
            write_json(work / "metrics.json", info)
    except BaseException:   # the results are complete: publish them, then report the artefacts' error
        staged.publish()
        raise
    staged.publish()
    return info
