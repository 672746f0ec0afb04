"""The quadrotor application on the engine's post-processing interface (system/engine/postprocess.py).

A scenario with ``application = "quadrotor"`` gets its metrics (metrics.py) accumulated while
the run streams, and its plots (plots.py) drawn from results.csv once it is written.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from quadrotor_cosim.components.common.interface import CONTROL_NAMES, STATE_NAMES, TRACKED
from quadrotor_cosim.system.engine.postprocess import Application, Observer
from quadrotor_cosim.system.quadrotor import metrics, sweep_figures

SWEEP_COLUMNS = tuple(
    [f"tracking_rmse.{k}" for k in TRACKED]
    + [f"tracking_rmse_after_transient.{k}" for k in TRACKED]
    + ["tracking_position_rmse_after_transient_m", "tracking_position_rmse_m", "tracking_position_error_final_m"]
    + [f"estimation_rmse.{s}" for s in STATE_NAMES]
    + [f"control_total_variation.{u}" for u in CONTROL_NAMES]
    + [f"peaks.{u}" for u in (*CONTROL_NAMES, "phi", "theta")])
SUMMARY_COLUMNS = ("tracking_position_rmse_m", "tracking_rmse.x", "tracking_rmse.y", "tracking_rmse.z",
                   "estimation_rmse.x", "estimation_rmse.y", "estimation_rmse.z")


class QuadrotorObserver(Observer):
    # metrics.json leads with the tracking after the transient, the whole-run figures beside it
    lead = ("tracking_position_rmse_after_transient_m", "tracking_rmse_after_transient", "transient_s",
            "tracking_position_rmse_m", "tracking_rmse")

    def __init__(self, settings: dict, scenario, plots: bool):
        self.settings = settings
        self.scenario = scenario
        self.plots = plots
        self.stream: Optional[metrics.StreamingMetrics] = None

    def start(self, columns: list[str]) -> None:
        self.stream = metrics.StreamingMetrics(self.settings, columns)
        self.observe = self.stream     # rows go straight to the accumulator: one call per row
        self.observe_block = self.stream.block

    def observe(self, row) -> None:
        self.stream(row)

    def observe_block(self, data: bytes, columns: int) -> None:
        self.stream.block(data)

    def result(self, complete: bool) -> dict:
        return self.stream.result() if self.stream is not None else {}

    def after(self, results: Path, out_dir: Path) -> dict:
        if not self.plots:
            return {}
        from quadrotor_cosim.system.quadrotor import plots
        return {"plots": plots.make_plots(results, out_dir, self.scenario)}


class QuadrotorApplication(Application):
    name = "quadrotor"
    sweep_columns = SWEEP_COLUMNS
    summary_columns = SUMMARY_COLUMNS

    def check(self, settings: dict, where: str) -> None:
        metrics.settings(settings, where)

    def observer(self, settings: dict, scenario, plots: bool) -> QuadrotorObserver:
        return QuadrotorObserver(metrics.settings(settings, str(scenario.path)), scenario, plots)

    def summary(self, info: dict) -> list[str]:
        lines = []
        after, whole = info.get("tracking_rmse_after_transient"), info.get("tracking_rmse")
        if after:
            pos = info.get("tracking_position_rmse_after_transient_m")
            lines.append(f"tracking RMSE after the {info.get('transient_s', 0):g} s transient [m, rad]: "
                         + (f"position {pos:.4g}, " if isinstance(pos, float) else "")
                         + ", ".join(f"{k} {v:.4g}" for k, v in after.items() if isinstance(v, float)))
        if whole:
            pos = info.get("tracking_position_rmse_m")
            lines.append("  whole run, start-up included: " + (f"position {pos:.4g}, " if isinstance(pos, float) else "")
                         + ", ".join(f"{k} {v:.4g}" for k, v in whole.items() if isinstance(v, float)))
        er = info.get("estimation_rmse")
        if er:
            lines.append("estimation RMSE x1e-4: " + ", ".join(f"{k} {v * 1e4:.3g}" for k, v in er.items()))
        tv = info.get("control_total_variation")
        if tv:
            lines.append("control total variation: " + ", ".join(f"{k} {v:.4g}" for k, v in tv.items()))
        return lines

    def sweep_figure(self, by_variant: dict[str, list[dict]], variants: list[str],
                     out_dir: Path, figure_format: str = "png") -> Optional[Path]:
        """metrics_by_parameter.<png|svg|pdf>: each metric against each swept parameter, mean over the runs
        (seeds, and the other swept parameters when there are several: said in the title) with
        its 95 % confidence interval (Student t, n - 1 degrees of freedom; none for n = 1)."""
        return sweep_figures.metrics_by_parameter(by_variant, variants, out_dir, figure_format)
