"""One scenario run into an output folder: results.csv, metrics.json, the application's artefacts.

Order of work: resolve and check everything, let the application's observer check its
settings and the columns (nothing is written before this point); take the folder's lock and a
private staging folder (staging.py); stream rows to the CSV and the observer; close the CSV; write
metrics.json; the observer's artefacts (plots); publish the staging folder as the output folder by
one rename. A failure or an interruption publishes what was computed, marked incomplete (beside
a complete result of an earlier run, which it never replaces: staging.py).
The manifest and the column units are written first (into the staging folder); a MAT/HDF5 copy
of the results after metrics.json: its failure (a full disk, a column it cannot hold) leaves the
complete CSV and metrics.json published and is reported as an OutputError (exit status 1).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable, Optional, Union

from .errors import OutputError, SimulationError
from .formats import check_format, column_units, convert, write_units
from .manifest import write as write_manifest
from .pacing import Pacer, check_factor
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


class Selected:
    """The rows the result file keeps: the columns ``indices`` (0, time, first) of every
    ``every``-th point; the observer and a trace get every row (run --output, --output-interval)."""

    def __init__(self, inner, indices: list[int], columns: int, every: int = 1):
        self.inner, self.indices, self.columns, self.every = inner, list(indices), columns, every
        self.rows = 0    # points offered, kept or not
        self.all = self.indices == list(range(columns))

    def __call__(self, row) -> None:
        if self.rows % self.every == 0:
            self.inner(row if self.all else [row[i] for i in self.indices])
        self.rows += 1

    def block(self, data: bytes) -> None:
        import numpy as np
        rows = np.frombuffer(data, dtype=np.float64).reshape(-1, self.columns)
        first = (-self.rows) % self.every
        kept = rows[first::self.every]
        if not self.all:
            kept = kept[:, self.indices]
        if len(kept):
            self.inner.block(np.ascontiguousarray(kept).tobytes())
        self.rows += len(rows)


def selection(names: list[str], patterns: Optional[list[str]]) -> list[str]:
    """The recorded names a result keeps: those matching any of ``patterns`` (fnmatch), in record
    order; all when ``patterns`` is empty. ConfigurationError for a pattern that matches none."""
    import fnmatch
    if not patterns:
        return list(names)
    from .errors import ConfigurationError
    for pat in patterns:
        if pat != "time" and not any(fnmatch.fnmatchcase(n, pat) for n in names):
            raise ConfigurationError(f"--output {pat!r} matches no recorded variable (recorded: "
                                     f"{', '.join(names[:12])}{', ...' if len(names) > 12 else ''})")
    return [n for n in names if any(fnmatch.fnmatchcase(n, pat) for pat in patterns)]


class EchoLog(list):
    """The master's FMU log that also prints each message at or above ``level`` as it comes
    (run --log-level, --fmu-logging)."""
    LEVELS = {"debug": 0, "info": 0, "warning": 1, "error": 3}

    def __init__(self, level: str = "warning", stream=None):
        super().__init__()
        self.threshold = self.LEVELS[level]
        self.stream = stream

    def append(self, item) -> None:
        super().append(item)
        name, status, text = item
        if status >= self.threshold:
            from .compat import LOG_LABELS
            label = LOG_LABELS[status] if 0 <= status < len(LOG_LABELS) else str(status)
            print(f"[{label}] {name}: {text}", file=self.stream or sys.stderr, flush=True)


def run_scenario(sc: Scenario, out_dir: Path, progress: Progress = False, plots: Optional[bool] = None,
                 should_stop: Optional[Callable[[], bool]] = None, real_time: Optional[float] = None,
                 result_format: str = "csv", argv: Optional[list] = None, trace=None,
                 output: Optional[list[str]] = None, output_interval: Optional[float] = None,
                 input_file: Optional[Path] = None, log_level: Optional[str] = None,
                 fmu_logging: bool = False) -> dict:
    """Run one scenario into out_dir; returns the metrics dict (also written to metrics.json).

    ``real_time``: pace the steps against the wall clock at this factor (engine.pacing);
    ``result_format``: csv, mat, mat5 or hdf5 (engine.formats; the CSV is always written);
    ``argv``: the command line recorded in manifest.json (default sys.argv);
    ``trace``: a session.Trace that gets the rows too (the API's results in memory);
    ``output``: patterns of the recorded columns the result files keep (all: None);
    ``output_interval``: seconds between the rows they keep (a whole number of steps);
    ``input_file``: a CSV of time and unconnected inputs (inputfile.py); ``log_level``: the FMU
    messages printed as they come (error, warning, info, debug); ``fmu_logging``: the FMUs'
    debug logging on (fmi2SetDebugLogging).

    Raises ConfigurationError before writing anything when the input is bad; on a failure
    during the run, keeps the partial results (marked incomplete) and re-raises.
    """
    check_format(result_format)
    if real_time is not None:
        check_factor(real_time)
    resolved = resolve(sc)
    master = resolved.master()
    n_steps = master.steps_for(sc.stop_time)
    kept = selection(master.record_names, output)
    every = 1 if output_interval is None else _every(master, output_interval)
    if input_file is not None:
        from .inputfile import InputSignals, read
        connected = {(ln.dst, ln.dst_var) for ln in resolved.links}
        single = next(iter(resolved.descriptions)) if len(resolved.descriptions) == 1 else None
        master.signals = InputSignals(read(Path(input_file), resolved.descriptions, connected, single),
                                      Path(input_file))
    master.debug_logging = fmu_logging
    if log_level is not None or fmu_logging:
        master.log = EchoLog(log_level or ("debug" if fmu_logging else "warning"))
    observer = make_observer(sc, sc.plots if plots is None else plots)
    observer.start(["time"] + master.record_names)
    options = {"real_time": real_time, "format": result_format, "argv": argv, "trace": trace,
               "kept": kept, "every": every}
    from .archives import extracted
    for c in resolved.components:   # a full or unwritable TMPDIR fails here, before anything is written
        if not c.isolated:
            extracted(Path(c.fmu))
    with Staging(Path(out_dir), input_files(resolved)) as staged:
        return _run_staged(sc, resolved, master, n_steps, observer, staged, progress, should_stop,
                           options)


def _every(master, interval: float) -> int:
    """The points between two kept rows: ``interval`` a whole number of steps, else bad input."""
    from fractions import Fraction
    from .errors import ConfigurationError
    n = Fraction(repr(float(interval))) / master.timebase.step_fraction if interval > 0 else Fraction(0)
    if n.denominator != 1 or n < 1:
        raise ConfigurationError(f"--output-interval {interval!r} s is not a whole number of {master.step_size!r} s "
                                 f"steps (e.g. {float(max(1, round(float(n))) * master.timebase.step_fraction):g})")
    return int(n)


def input_files(resolved) -> list[Path]:
    """Every file a run reads: the scenario and the files it extends, the SSD, the FMUs, and the
    .ssp or .fmu a scenario was made for (an output folder may hold none of them)."""
    from .ownership import scenario_chain
    sc = resolved.scenario
    files = list(scenario_chain(sc.path)) + [sc.ssd_path] + [Path(c.fmu) for c in resolved.components]
    if getattr(sc, "source", None) is not None:
        files.append(Path(sc.source))
    return files


def _guard(stream: CsvStream, staged: Staging, whole: bool) -> bool:
    """Give the entry point's C guard (cli.guarded, cloop.guard) this run's journal: a native
    crash or an in-process FMU that does not return leaves every row computed so far on disk,
    and its one line says where the next run keeps them. ``whole``: the stream gets every column
    of every point (the C loop's rows); with --output or --output-interval the guard writes no
    rows of its own (the journal keeps the rows the stream took)."""
    from . import cloop, signals
    if not signals.installed() or stream.journal_fd < 0:
        return False
    return cloop.guard(stream.journal_fd if whole else -1,
                       f"the rows computed so far are on disk: the next run into {staged.shown} keeps them in "
                       f"{staged.crash_home}")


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
    pacer = Pacer(sc.step, real_time, should_stop=should_stop) if real_time is not None else None
    kept, every = options["kept"], options["every"]
    units = column_units(resolved, kept)
    stream = CsvStream(work, kept, journal=True)
    write_units(work, units)
    extra = {"format": result_format, "real_time": real_time}
    if kept != master.record_names:
        extra["output"] = kept
    if every != 1:
        extra["output_interval_steps"] = every
    write_manifest(work, resolved, options["argv"], extra)
    columns = 1 + len(master.record_names)
    result_sink = stream
    if every != 1 or kept != master.record_names:
        index = {n: j for j, n in enumerate(master.record_names, start=1)}
        result_sink = Selected(stream, [0] + [index[n] for n in kept], columns, every)
    sinks = [result_sink] + ([] if type(observer) is Observer else [ObserverSink(observer, columns)]) + \
        ([options["trace"]] if options["trace"] is not None else [])
    sink = result_sink if len(sinks) == 1 else Tee(sinks, columns)
    if pacer is not None:   # paced row by row: no blocks
        def sink(row, inner=sink, pace=pacer):
            inner(row)
            pace(row)
    from . import cloop, csvtext
    cloop.module()              # the engine's C parts compile on first use (once per machine):
    csvtext.formatter()         # here, not inside the run's reported wall time
    report, bar = _progress_bar(progress, n_steps, sc.name)
    info = {"scenario": str(sc.path), "input": str(getattr(sc, "source", None) or sc.path),
            "ssd": str(sc.ssd_path), "algorithm": sc.algorithm,
            "application": sc.application, "order": master.order, "step": sc.step,
            "stop_time": sc.stop_time, "seed": sc.seed,
            "fmus": {c.name: str(c.fmu) for c in resolved.components},
            "warnings": master.warnings + [f"connection removed by 'drop': {d}" for d in resolved.dropped]
            + [f"rows of a run that died were kept in {p}" for p in staged.recovered],
            "manifest": "manifest.json", "units": "results.units.json"}
    t0 = time.perf_counter()
    guarded = _guard(stream, staged, result_sink is stream)
    try:
        done = master.run(sc.stop_time, sink, progress=report, should_stop=should_stop)
    except BaseException as e:
        err = _write_failure(e, stream.rows, staged.out_dir)
        info.update(complete=False, steps_done=max(result_sink.rows - 1, 0), steps=n_steps,
                    error=f"{type(err).__name__}: {err}", wall_time_s=time.perf_counter() - t0)
        if pacer is not None:
            info["real_time"] = pacer.report()
        try:
            info["results"] = stream.close(complete=False).name
            try:
                info.update(observer.result(complete=False))
            except Exception:  # too few rows for the metrics: the run's error is what matters
                pass
            write_json(work / "metrics.json", info, first=observer.lead)
        except OSError:   # not even the incomplete marker can be written: keep the old result
            raise err from None
        err.published_to = staged.publish(complete=False)
        err.published = True   # the caller may say that the partial results are kept (and where)
        if err is e:
            raise
        raise err from None
    finally:
        if guarded:
            from . import cloop
            cloop.guard()       # armed as the entry point had it: no journal any more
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
        write_json(work / "metrics.json", info, first=observer.lead)
    except OSError as e:
        raise _write_failure(e, stream.rows, staged.out_dir) from None
    format_error = _convert(result_format, path, units, resolved, work, info, observer.lead)
    try:
        extra = observer.after(path, work)
        if extra:
            info.update(extra)
            write_json(work / "metrics.json", info, first=observer.lead)
    except BaseException:   # the results are complete: publish them, then report the artefacts' error
        staged.publish()
        raise
    where = staged.publish()
    if format_error is not None:
        err = OutputError(f"the run is complete, but writing its {format_error}; the complete results.csv "
                          f"and metrics.json are in {where}")
        err.published, err.published_to = True, where
        raise err
    return info


def _convert(fmt: str, csv_path: Path, units: dict, resolved, work: Path, info: dict,
             lead: tuple = ()) -> Optional[str]:
    """The MAT/HDF5 copy of a complete, written CSV (None: done or not asked for); what failed
    otherwise (its partial file removed, the failure in metrics.json), never touching the CSV."""
    if fmt == "csv":
        return None
    try:
        converted = convert(fmt, csv_path, units, resolved)
    except Exception as e:   # noqa: BLE001 - a full disk, a value the format cannot hold: the CSV stays
        for stale in work.glob("results.*.part"):
            try:
                stale.unlink()
            except OSError:
                pass
        what = e.strerror if isinstance(e, OSError) and e.strerror else f"{type(e).__name__}: {e}"
        info["format_error"] = f"--format {fmt}: {what}"
        try:
            write_json(work / "metrics.json", info, first=lead)
        except OSError:
            pass
        return f"--format {fmt} copy failed: {what}"
    if converted is not None:
        info["results_" + fmt] = converted.name
        try:
            write_json(work / "metrics.json", info, first=lead)
        except OSError as e:
            return f"metrics.json again (for results_{fmt}) failed: {e.strerror}"
    return None
