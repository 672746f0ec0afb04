"""Figures of a quadrotor run (paper Figs 3-5, estimation errors with the filter's sigma bands).

Every axis carries its unit, time is labelled in seconds; the 3D path has equal axes (a metre is
a metre on each); PNG at 300 dpi (print resolution), SVG or PDF (vector) on request
(``figure_format``: the scenario key or ``--figure-format``). The estimation-error panels show
estimate - truth with +/- 1 sigma and 2 sigma bands, sigma = sqrt of the filter's posterior
variance output ``var_<s>`` (eq 54), when the filter FMU declares it."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from quadrotor_cosim.components.common.interface import CONTROL_NAMES as CONTROLS
from quadrotor_cosim.components.common.interface import CONTROL_UNITS, STATE_UNIT, TRACKED
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor.metrics import settings


FIGURE_FORMATS = ("png", "svg", "pdf")
RASTER_DPI = 300    # print resolution of PNGs
SYMBOL = {"x": "x", "vx": "v_x", "y": "y", "vy": "v_y", "z": "z", "vz": "v_z", "phi": "\\phi",
          "phi_dot": "\\dot\\phi", "theta": "\\theta", "theta_dot": "\\dot\\theta", "psi": "\\psi",
          "psi_dot": "\\dot\\psi"}


def make_plots(csv_path: Path, out_dir: Path, scenario=None, figure_format: str | None = None) -> list[str]:
    """Figure files of a results CSV (read decimated: flat memory for any run length)."""
    from quadrotor_cosim.system.engine.results import read_csv_columns
    s = settings(getattr(scenario, "metrics", None))
    P, T, F, C = s["plant"], s["trajectory"], s["filter"], s["controller"]
    wanted = {"time"} | {f"{P}.{k}" for k in STATES} | {f"{F}.{k}" for k in STATES} \
        | {f"{F}.var_{k}" for k in STATES} \
        | {f"{T}.{r}" for r in TRACKED.values()} | {f"{C}.{u}" for u in CONTROLS}
    columns, data = read_csv_columns(csv_path, wanted)
    return plot_data(columns, data, out_dir, scenario, figure_format)


FIGURES = ("path3d", "tracking", "controls", "estimates")


def plot_data(columns: list[str], data, out_dir: Path, scenario=None, figure_format: str | None = None,
              only=FIGURES) -> list[str]:
    """Figure files of rows in memory (``data``: rows x ``columns``, time first); ``only``: which
    of FIGURES to draw."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s = settings(getattr(scenario, "metrics", None))
    P, T, F, C = s["plant"], s["trajectory"], s["filter"], s["controller"]
    fmt = figure_format or getattr(scenario, "figure_format", None) or "png"
    col = {c: i for i, c in enumerate(columns)}
    t = data[:, 0]
    title = getattr(scenario, "name", "")
    written = []

    def has(*names):
        return all(n in col for n in names)

    def save(fig, stem):
        name = f"{stem}.{fmt}"
        path = Path(out_dir) / name
        fig.savefig(path, dpi=RASTER_DPI, bbox_inches="tight")
        plt.close(fig)
        written.append(name)

    if "path3d" in only and has(f"{P}.x", f"{P}.y", f"{P}.z"):
        fig = plt.figure(figsize=(6.5, 5.5))
        ax = fig.add_subplot(projection="3d")
        ax.plot(data[:, col[f"{P}.x"]], data[:, col[f"{P}.y"]], data[:, col[f"{P}.z"]], label="vehicle")
        if has(f"{T}.x_d", f"{T}.y_d", f"{T}.z_d"):
            ax.plot(data[:, col[f"{T}.x_d"]], data[:, col[f"{T}.y_d"]], data[:, col[f"{T}.z_d"]],
                    "--", label="reference")
        if has(f"{F}.x", f"{F}.y", f"{F}.z"):
            ax.plot(data[:, col[f"{F}.x"]], data[:, col[f"{F}.y"]], data[:, col[f"{F}.z"]],
                    ":", lw=0.8, label="estimate")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_aspect("equal")           # the helix is not squashed along any axis
        ax.set_title(f"3D path (Fig 3) {title}")
        ax.legend()
        save(fig, "path3d")
    pairs = [(a, r) for a, r in TRACKED.items() if "tracking" in only and has(f"{P}.{a}", f"{T}.{r}")]
    if pairs:
        fig, axes = plt.subplots(len(pairs), 1, figsize=(8, 1.9 * len(pairs)), sharex=True)
        for ax, (a, r) in zip(np.atleast_1d(axes), pairs):
            ax.plot(t, data[:, col[f"{T}.{r}"]] - data[:, col[f"{P}.{a}"]])
            ax.set_ylabel(f"e_{a} [{'rad' if a == 'psi' else 'm'}]")
            ax.grid(alpha=0.3)
        np.atleast_1d(axes)[-1].set_xlabel("time [s]")
        np.atleast_1d(axes)[0].set_title(f"tracking error, reference - true (Figs 4, 6) {title}")
        save(fig, "tracking_error")
    ctl = [u for u in CONTROLS if "controls" in only and has(f"{C}.{u}")]
    if ctl:
        units = dict(zip(CONTROLS, CONTROL_UNITS))
        fig, axes = plt.subplots(len(ctl), 1, figsize=(8, 1.9 * len(ctl)), sharex=True)
        for ax, u in zip(np.atleast_1d(axes), ctl):
            ax.plot(t, data[:, col[f"{C}.{u}"]], lw=0.7)
            ax.set_ylabel(f"{u} [{units[u]}]")
            ax.grid(alpha=0.3)
        np.atleast_1d(axes)[-1].set_xlabel("time [s]")
        np.atleast_1d(axes)[0].set_title(f"control inputs (Fig 5) {title}")
        save(fig, "controls")
    est = [s_ for s_ in STATES if "estimates" in only and has(f"{F}.{s_}", f"{P}.{s_}")]
    if est:
        fig, axes = plt.subplots(6, 2, figsize=(11, 12), sharex=True)
        banded = False
        for ax, s_ in zip(axes.T.ravel(), est):     # left column positions, right column angles
            err = data[:, col[f"{F}.{s_}"]] - data[:, col[f"{P}.{s_}"]]
            ax.plot(t, err, lw=0.3, color="0.55", label="estimate - true")
            if has(f"{F}.var_{s_}"):
                sigma = np.sqrt(np.maximum(data[:, col[f"{F}.var_{s_}"]], 0.0))
                for k, style in ((1, "-"), (2, "--")):   # on top of the dense error trace
                    ax.plot(t, k * sigma, style, color="tab:red", lw=0.9,
                            label=f"$\\pm {k if k > 1 else ''}\\sigma$ (filter's posterior)")
                    ax.plot(t, -k * sigma, style, color="tab:red", lw=0.9)
                banded = True
                inside = float(np.mean(np.abs(err) <= sigma)) if len(err) else float("nan")
                ax.text(0.01, 0.97, f"inside $\\pm\\sigma$: {100 * inside:.0f} %", transform=ax.transAxes,
                        va="top", fontsize=7, bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
                lim = 3 * float(np.median(sigma[len(sigma) // 10:])) if len(sigma) > 10 else 0.0
                spread = float(np.percentile(np.abs(err), 99.5)) if len(err) else 0.0
                top = max(lim, spread)
                if top > 0:
                    ax.set_ylim(-1.15 * top, 1.15 * top)   # the first steps' large P would hide the rest
            ax.set_ylabel(f"$\\hat{{{SYMBOL[s_]}}} - {SYMBOL[s_]}$ [{STATE_UNIT[s_]}]")
            ax.grid(alpha=0.3)
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        what = "with the filter's posterior $\\pm\\sigma$, $\\pm 2\\sigma$ bands" if banded \
            else "(the filter declares no var_<state> outputs: no sigma bands)"
        fig.suptitle(f"estimation error, estimate - true, {what} {title}", y=0.995)
        fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="upper center", ncol=3, fontsize=8,
                   bbox_to_anchor=(0.5, 0.975), frameon=False)
        fig.tight_layout(rect=(0, 0, 1, 0.955))
        save(fig, "estimation_error")
    return written
