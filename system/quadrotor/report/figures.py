"""The report's figures: the per-seed paired differences of every claim, and the seed-1 overlays
of the two controllers (Figs 4-6 style) and the main job's 3D path (Fig 3), drawn from the rows
the runs kept."""
from __future__ import annotations

import math
from pathlib import Path

from quadrotor_cosim.system.project import SCENARIOS, load_scenario
from quadrotor_cosim.system.quadrotor import statistics as st
from quadrotor_cosim.system.quadrotor.plots import RASTER_DPI

from .experiments import EXPERIMENTS, INPUTS


def paired_figure(out: Path, stats: list[dict]) -> str:
    """Per-seed paired differences of every claim, in % of the reference side (|b|, or the paper)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = len(stats)
    cols = 4
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.1 * rows), squeeze=False)
    for ax, e in zip(axes.flat, stats):
        qs = e["quantities"]
        for i, q in enumerate(qs):
            ref = e["reference"][q] or 1.0
            ys = [100.0 * d / ref for d in e["differences"][q] if math.isfinite(d)]
            ax.plot([i] * len(ys), ys, "o", ms=2.5, alpha=0.55, color="tab:blue")
            m, ci = e["mean_difference"][q], e["ci95"][q]
            if math.isfinite(m):
                ax.plot([i - 0.3, i + 0.3], [100 * m / ref] * 2, color="k", lw=1.2)
            if ci is not None and all(math.isfinite(c) for c in ci):
                ax.errorbar([i + 0.25], [100 * m / ref], yerr=[[100 * (m - ci[0]) / ref], [100 * (ci[1] - m) / ref]],
                            fmt="none", ecolor="tab:red", capsize=2, lw=1)
            if not ys:
                ax.text(i, 0, "diverged", rotation=90, fontsize=6, ha="center", va="bottom")
        ax.axhline(0.0, color="0.4", lw=0.7)
        if e["kind"].startswith("magnitude"):
            for y in (-100 * st.MAGNITUDE_TOLERANCE, 100 * st.MAGNITUDE_TOLERANCE):
                ax.axhline(y, color="tab:green", lw=0.7, ls="--")
        elif e["kind"].startswith("equality"):
            for y in (-100 * st.EQUAL_TOLERANCE, 100 * st.EQUAL_TOLERANCE):
                ax.axhline(y, color="tab:green", lw=0.7, ls="--")
        ax.set_xticks(range(len(qs)))
        ax.set_xticklabels([q.replace("asif_switching.", "sw.").replace(" after transient", "")
                            .replace("position (whole run)", "pos") for q in qs], rotation=90, fontsize=6)
        ax.tick_params(axis="y", labelsize=7)
        ax.set_title(f"{e['id']}: {e['verdict']}", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle("Per-seed paired differences a − b in % of |b| (magnitude claims: ours − paper in % of the "
                 "paper); black: mean, red: 95 % CI, green: tolerance band", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    name = "fig_paired_differences.png"
    fig.savefig(out / name, dpi=RASTER_DPI)
    plt.close(fig)
    return name


FIGURE_RUNS = (("noise", "bioinspired"), ("noise", "conventional"),
               ("disturbance", "bioinspired"), ("disturbance", "conventional"))   # their rows are kept


def figure_traces(seed: int) -> list[tuple[str, int]]:
    """(scenario name, seed) of the runs whose rows the figures draw."""
    return [(EXPERIMENTS[exp][var][:-5], seed) for exp, var in FIGURE_RUNS]


def comparison_figures(out: Path, seed: int, traces: dict) -> list[str]:
    """Figs 4, 5 and 6 style overlays of the two controllers, one seed (the first), from the
    rows run_seeds kept (``traces``: {(scenario name, seed): api.Results})."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    made = []

    def run_key(exp, var):
        return (EXPERIMENTS[exp][var][:-5], seed)

    def load(exp, var):
        r = traces[run_key(exp, var)]
        return {c: r.data[:, i] for i, c in enumerate(r.columns)}

    if not all(run_key(k, v) in traces for k, v in FIGURE_RUNS):
        return made
    b, c = load("noise", "bioinspired"), load("noise", "conventional")
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for ax, u, unit in zip(axes, INPUTS, ("N", "N.m", "N.m", "N.m")):
        ax.plot(c["time"], c[f"controller.{u}"], lw=0.6, label="conventional", color="tab:red")
        ax.plot(b["time"], b[f"controller.{u}"], lw=0.9, label="bioinspired", color="tab:blue")
        ax.set_ylabel(f"{u} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(f"Control inputs under noise (paper Fig 5), seed {seed}: bioinspired vs conventional")
    axes[-1].set_xlabel("time [s]")
    fig.savefig(out / "fig5_controls_noise.png", dpi=RASTER_DPI, bbox_inches="tight")
    plt.close(fig)
    made.append("fig5_controls_noise.png")
    for key, title, name in (("noise", "Tracking error under noise (paper Fig 4)", "fig4_tracking_noise.png"),
                             ("disturbance", "Tracking error under disturbances (paper Fig 6)",
                              "fig6_tracking_disturbance.png")):
        b, c = load(key, "bioinspired"), load(key, "conventional")
        fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
        for ax, (a, r) in zip(axes, (("x", "x_d"), ("y", "y_d"), ("z", "z_d"), ("psi", "psi_d"))):
            ax.plot(c["time"], c[f"trajectory.{r}"] - c[f"plant.{a}"], lw=0.7, label="conventional", color="tab:red")
            ax.plot(b["time"], b[f"trajectory.{r}"] - b[f"plant.{a}"], lw=0.9, label="bioinspired", color="tab:blue")
            ax.set_ylabel(f"e_{a} [{'rad' if a == 'psi' else 'm'}]")
            ax.grid(alpha=0.3)
        axes[0].legend(loc="upper right")
        axes[0].set_title(f"{title}, seed {seed}")
        axes[-1].set_xlabel("time [s]")
        fig.savefig(out / name, dpi=RASTER_DPI, bbox_inches="tight")
        plt.close(fig)
        made.append(name)
    # Fig 3: 3D path of the main job (the run's own plots)
    from quadrotor_cosim.system.quadrotor import plots
    folder = out / "fig3_main_job"
    folder.mkdir(exist_ok=True)
    sc = load_scenario(SCENARIOS / EXPERIMENTS["noise"]["bioinspired"])
    main = traces[run_key("noise", "bioinspired")]
    if "path3d.png" in plots.plot_data(main.columns, main.data, folder, sc, only=("path3d",)):
        made.append(str((folder / "path3d.png").relative_to(out)))
    return made
