"""--end-to-end of benchmarks/bench.py (and its section of the full benchmark): run_scenario
without plots against the stepping loop alone on the full scenario, in interleaved repeats; the
CSV text alone; the CPU seconds of the parts of one run_scenario."""
from __future__ import annotations

import importlib
import os
import statistics
import time
from array import array
from collections import defaultdict
from unittest import mock

from quadrotor_cosim.benchmarks.bench_common import pc
from quadrotor_cosim.benchmarks.bench_ours import bench_master, bench_run_scenario
from quadrotor_cosim.system.engine import csvtext
from quadrotor_cosim.system.project import load_scenario, resolve


def bench_end_to_end(scen, reps: int) -> dict:
    """The full scenario: run_scenario without plots (setup, CSV, metrics, manifest: the whole)
    against the stepping loop alone (master.run with a null sink, first to last row), interleaved
    repeats, medians; run_scenario also with the CSV text made by Python's repr (the fallback of
    csvtext.py, and the formatter before issue 16) in the same repeats. Issue 16's target: the
    ratio at most 1.3."""
    full = load_scenario(scen)
    R = defaultdict(list)
    cpu = time.process_time
    for _ in range(reps):
        c0 = cpu()
        us, total, _ = bench_master(full, full.stop_time, "gauss-seidel", blocks=True)
        R["master_cpu_s"].append(cpu() - c0)
        R["loop_blocks_s"].append(us * 1e-6 * round(full.stop_time / full.step))   # bench_master: µs per step
        R["master_s"].append(total)
        us_rows, _, _ = bench_master(full, full.stop_time, "gauss-seidel")
        R["loop_rows_s"].append(us_rows * 1e-6 * round(full.stop_time / full.step))
        # the loop alone: the faster of the two sinks in this repeat (the ratio's denominator)
        R["loop_s"].append(min(R["loop_blocks_s"][-1], R["loop_rows_s"][-1]))
        c0 = cpu()
        _, wall, _ = bench_run_scenario(full, full.stop_time)
        R["run_cpu_s"].append(cpu() - c0)
        R["run_s"].append(wall)
        c0 = cpu()
        with repr_text_only():
            _, wall, _ = bench_run_scenario(full, full.stop_time)
        R["run_py_cpu_s"].append(cpu() - c0)
        R["run_py_s"].append(wall)
        chunks, cols = _chunks_of(full)
        R["format_s"].append(_time_csv_text(chunks, cols))
        with repr_text_only():
            R["format_py_s"].append(_time_csv_text(chunks, cols))
    med = {k: statistics.median(v) for k, v in R.items()}
    med["ratios"] = [r / lp for r, lp in zip(R["run_s"], R["loop_s"])]
    med["ratio"] = statistics.median(med["ratios"])
    med["min_ratio"] = min(R["run_s"]) / min(R["loop_s"])   # least disturbed of each: robust to bursts of load
    med["py_ratios"] = [r / lp for r, lp in zip(R["run_py_s"], R["loop_s"])]
    med["py_ratio"] = statistics.median(med["py_ratios"])
    med["cpu_ratio"] = statistics.median(r / m for r, m in zip(R["run_cpu_s"], R["master_cpu_s"]))
    med["py_cpu_ratio"] = statistics.median(r / m for r, m in zip(R["run_py_cpu_s"], R["master_cpu_s"]))
    med["stop_time"] = full.stop_time
    med["formatter"] = "orjson + layout fix" if csvtext.formatter() is not None else "Python repr (no C compiler)"
    return med


# what run_scenario does besides stepping: (module, attribute, label); CPU seconds of each
E2E_PARTS = [("quadrotor_cosim.system.engine.execution", "resolve", "resolve (FMU freshness check, descriptions)"),
             ("quadrotor_cosim.system.engine.master", "Master.instantiate", "instantiate the FMUs"),
             ("quadrotor_cosim.system.engine.master", "Master.initialise", "initialise"),
             ("quadrotor_cosim.system.engine.execution", "write_manifest", "manifest.json (hashes, versions, git)"),
             ("quadrotor_cosim.system.engine.execution", "column_units", "column units"),
             ("quadrotor_cosim.system.engine.results", "CsvStream.__call__", "CSV: rows taken in one by one (the flushes included)"),
             ("quadrotor_cosim.system.engine.results", "CsvStream.block", "CSV: row blocks taken in as doubles (the flushes included)"),
             ("quadrotor_cosim.system.engine.csvtext", "text", "CSV text of the rows (in the flushes)"),
             ("quadrotor_cosim.system.engine.csvtext", "repr_text", "CSV text by repr (the fallback: no C compiler, a NaN)"),
             ("quadrotor_cosim.system.engine.results", "CsvStream.close", "CSV close and rename (last chunk included)"),
             ("quadrotor_cosim.system.quadrotor.metrics", "StreamingMetrics.__call__", "metrics: rows taken in one by one"),
             ("quadrotor_cosim.system.quadrotor.metrics", "StreamingMetrics.block", "metrics: row blocks taken in (numpy sums included)"),
             ("quadrotor_cosim.system.quadrotor.metrics", "StreamingMetrics.result", "metrics: result"),
             ("quadrotor_cosim.system.engine.execution", "write_json", "metrics.json")]


def end_to_end_parts(scen) -> list[tuple[str, float]]:
    """CPU seconds of each part of one run_scenario (no plots) of the full scenario, timed by
    wrapping the functions (E2E_PARTS) for that run only; and the whole run's CPU seconds."""
    full = load_scenario(scen)
    spent, saved = defaultdict(float), []
    for mod_name, attr, label in E2E_PARTS:
        owner = importlib.import_module(mod_name)
        *path, name = attr.split(".")
        for p in path:
            owner = getattr(owner, p)
        f = getattr(owner, name)
        saved.append((owner, name, f))

        def timed(*a, _f=f, _label=label, **k):
            c0 = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                spent[_label] += time.process_time() - c0
        setattr(owner, name, timed)
    try:
        c0 = time.process_time()
        bench_run_scenario(full, full.stop_time)
        whole = time.process_time() - c0
    finally:
        for owner, name, f in saved:
            setattr(owner, name, f)
    return [(label, spent[label]) for _, _, label in E2E_PARTS] + [("run_scenario, whole", whole)]


def repr_text_only():
    """``with repr_text_only():`` the CSV text by its fallback, repr (as without a C compiler)."""
    return mock.patch.object(csvtext, "formatter", lambda: None)


class _Chunks:
    """Block sink keeping the rows as CsvStream flushes them: chunks of at least 2000 rows of
    doubles, made of the stepping loop's blocks."""

    def __init__(self, width):
        self.width, self.chunks = width, [array("d")]

    def __call__(self, row):   # the Python loop's rows (no compiler)
        self.block(array("d", row).tobytes())

    def block(self, data):
        self.chunks[-1].frombytes(data)
        if len(self.chunks[-1]) >= 2000 * self.width:
            self.chunks.append(array("d"))


def _chunks_of(sc) -> tuple[list, int]:
    """The rows of one run as the CSV stream's chunks of doubles, and the row width."""
    m = resolve(sc).master()
    sink = _Chunks(1 + len(m.record_names))
    m.run(sc.stop_time, sink)
    return [c for c in sink.chunks if len(c)], sink.width


def _time_csv_text(chunks, cols) -> float:
    """Seconds csvtext.text takes for the chunks of one run (the CSV's text)."""
    t0 = pc()
    for c in chunks:
        csvtext.text(c, cols)
    return pc() - t0


def end_to_end_lines(e: dict) -> list[str]:
    return ["| run | wall s (median) | sim s / wall s |", "|---|---:|---:|",
            f"| stepping loop alone (master.run, null sink taking blocks as run_scenario's does) | "
            f"{e['loop_blocks_s']:.2f} | {e['stop_time'] / e['loop_blocks_s']:.0f} |",
            f"| stepping loop alone, rows one by one as lists to a null sink | {e['loop_rows_s']:.2f} | "
            f"{e['stop_time'] / e['loop_rows_s']:.0f} |",
            f"| master.run, null sink, incl. instantiation and initialisation | {e['master_s']:.2f} | "
            f"{e['stop_time'] / e['master_s']:.0f} |",
            f"| run_scenario without plots (CSV, metrics, manifest, units, setup) | {e['run_s']:.2f} | "
            f"{e['stop_time'] / e['run_s']:.0f} |",
            f"| the same, CSV text by Python's repr (the formatter before) | {e['run_py_s']:.2f} | "
            f"{e['stop_time'] / e['run_py_s']:.0f} |",
            f"| formatting the CSV rows alone, {e['formatter']} | {e['format_s']:.3f} | |",
            f"| formatting the CSV rows alone, Python repr | {e['format_py_s']:.3f} | |",
            "",
            f"run_scenario / stepping loop (the faster of its two rows in each repeat): {e['ratio']:.2f} "
            f"(median of the per-repeat ratios "
            f"{', '.join(f'{r:.2f}' for r in e['ratios'])}; target 1.3, issue 16; ratio of the minima "
            f"{e['min_ratio']:.2f}); CSV text by "
            f"Python's repr: {e['py_ratio']:.2f} ({', '.join(f'{r:.2f}' for r in e['py_ratios'])})  ",
            f"CPU time of this process, run_scenario / master.run incl. setup: {e['cpu_ratio']:.2f} "
            f"({e['run_cpu_s']:.2f} / {e['master_cpu_s']:.2f} s; less sensitive to other processes' load); "
            f"CSV text by Python's repr: {e['py_cpu_ratio']:.2f} "
            f"({e['run_py_cpu_s']:.2f} s)"]


def main(scen, reps: int) -> int:
    """--end-to-end: the repeats, then the parts of one more run_scenario; prints, writes nothing."""
    load0 = os.getloadavg()[0]
    e = bench_end_to_end(scen, reps)
    print("\n".join(end_to_end_lines(e)))
    print("\nCPU seconds of the parts of one more run_scenario (functions wrapped for that run):\n")
    print("| part | CPU s |\n|---|---:|")
    for label, sec in end_to_end_parts(scen):
        print(f"| {label} | {sec:.3f} |")
    print(f"load average (1 min) before / after: {load0:.2f} / {os.getloadavg()[0]:.2f}")
    return 0
