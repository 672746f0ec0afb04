"""The sweep figure: each metric against each swept parameter, with 95 % confidence intervals.

A panel per (metric, swept parameter): x = the parameter's values (numeric axis, or its choices
in the sweep's order), y = the mean over the runs of that value (the seeds), error bars = the
95 % confidence interval of the mean, mean +/- t(0.975, n - 1) s / sqrt(n) (Student's t; no bar
for n = 1). When several parameters are swept, each combination of the other parameters is its
own line (never averaged over them: a parameter that changes the metric tenfold would hide the
rest). Runs of one variant differ only in their seed.
"""
from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Optional

from quadrotor_cosim.system.engine.scenario import TOP_KEYS
from quadrotor_cosim.system.engine.sweep import BASE_COLUMNS

METRICS = (
    ("tracking_position_rmse_m", "tracking position RMSE [m]"),
    ("estimation_position_rmse_m", "estimation RMSE of x, y, z (quadratic mean) [m]"),
)
FIGURE = "metrics_by_parameter"
CONFIDENCE = 0.95


def _num(s) -> Optional[float]:
    try:
        x = float(s)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _metric(row: dict, key: str) -> Optional[float]:
    if key == "estimation_position_rmse_m":
        e = [_num(row.get(f"estimation_rmse.{s}")) for s in ("x", "y", "z")]
        return math.sqrt(sum(x * x for x in e) / 3) if all(x is not None for x in e) else None
    return _num(row.get(key))


def swept_keys(rows: list[dict]) -> list[str]:
    """Scenario keys (dotted, e.g. parameters.filter.gamma) that take more than one value."""
    keys = [k for k in (rows[0] if rows else {}) if k not in BASE_COLUMNS and k.split(".")[0] in TOP_KEYS]
    return [k for k in keys if len({r.get(k) for r in rows}) > 1]


def mean_ci(xs: list[float]) -> tuple[float, float]:
    """(mean, half width of the 95 % confidence interval; nan for n = 1)."""
    from scipy.stats import t
    n = len(xs)
    m = sum(xs) / n
    if n < 2:
        return m, math.nan
    s = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1))
    return m, float(t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * s / math.sqrt(n)


def metrics_by_parameter(by_variant: dict[str, list[dict]], variants: list[str], out_dir: Path,
                         figure_format: str = "png") -> Optional[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from quadrotor_cosim.system.quadrotor.plots import FIGURE_FORMATS, RASTER_DPI

    rows = [r for v in variants for r in by_variant.get(v, [])]
    if not rows:
        return None
    keys = swept_keys(rows) or ["variant"]
    n_runs = len(rows)
    fig, axes = plt.subplots(len(METRICS), len(keys), figsize=(4.6 * len(keys), 3.4 * len(METRICS)),
                             squeeze=False)
    for j, key in enumerate(keys):
        values = list(dict.fromkeys(r.get(key) for r in rows))          # the sweep's order
        numeric = all(_num(v) is not None for v in values)
        if numeric:
            values.sort(key=float)
        others = [k for k in keys if k != key]
        groups = list(dict.fromkeys(tuple(r.get(k) for k in others) for r in rows))
        for i, (metric, label) in enumerate(METRICS):
            ax = axes[i][j]
            for g, group in enumerate(groups):
                xs, ms, hs = [], [], []
                for pos, v in enumerate(values):
                    ys = [y for r in rows if r.get(key) == v and tuple(r.get(k) for k in others) == group
                          for y in [_metric(r, metric)] if y is not None]
                    if ys:
                        m, h = mean_ci(ys)
                        xs.append(float(v) if numeric else pos)
                        ms.append(m)
                        hs.append(0.0 if math.isnan(h) else h)
                if not xs:
                    continue
                name = ", ".join(f"{k.split('.')[-1]} = {x}" for k, x in zip(others, group)) or None
                span = (float(values[-1]) - float(values[0])) if numeric and len(values) > 1 else 1.0
                shift = (g - (len(groups) - 1) / 2) * 0.012 * span   # overlapping bars side by side
                ax.errorbar([x + shift for x in xs], ms, yerr=hs, marker="o", ms=4, capsize=3, lw=1,
                            label=name)
            if not numeric:
                ax.set_xticks(range(len(values)))
                ax.set_xticklabels([str(v) for v in values], rotation=20, ha="right", fontsize=8)
            ax.set_xlabel(key)
            ax.set_ylabel(label, fontsize=9)
            ax.grid(True, alpha=0.3)
            if len(groups) > 1 and i == 0:
                ax.legend(fontsize=7)
    n_per = sorted({len(by_variant[v]) for v in variants if by_variant.get(v)})
    title = (f"{n_runs} runs ({'/'.join(map(str, n_per))} per variant): mean and 95 % confidence "
             f"interval of the mean (Student t) per swept value")
    # wrapped to the figure's width: one swept parameter makes a narrow figure
    fig.suptitle("\n".join(textwrap.wrap(title, max(40, int(14 * 4.6 * len(keys))))), fontsize=10)
    fig.tight_layout()
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"figure format {figure_format!r}: expected one of {', '.join(FIGURE_FORMATS)}")
    path = Path(out_dir) / f"{FIGURE}.{figure_format}"
    fig.savefig(path, dpi=RASTER_DPI, bbox_inches="tight")   # PNG at print resolution; svg/pdf vector
    plt.close(fig)
    return path
