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
from quadrotor_cosim.components.common.interface import AXES, CONTROL_UNITS, STATE_UNIT, TRACKED
from quadrotor_cosim.components.common.interface import REFERENCE_NAMES as REFERENCES
from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.system.quadrotor.metrics import settings


FIGURE_FORMATS = ("png", "svg", "pdf")
RASTER_DPI = 300    # print resolution of PNGs
SYMBOL = {"x": "x", "vx": "v_x", "y": "y", "vy": "v_y", "z": "z", "vz": "v_z", "phi": "\\phi",
          "phi_dot": "\\dot\\phi", "theta": "\\theta", "theta_dot": "\\dot\\theta", "psi": "\\psi",
          "psi_dot": "\\dot\\psi"}


FIGURES = ("path3d", "tracking", "controls", "estimates", "attitude", "velocity", "rotors", "inputs",
           "innovations")
EXTRA = {"attitude": "attitude", "velocity": "velocity", "rotors": "rotor_speeds", "inputs": "inputs",
         "innovations": "innovations"}


def wanted_columns(s: dict) -> set:
    """The columns the figures read (the others of a long CSV are skipped)."""
    P, T, F, C, D = s["plant"], s["trajectory"], s["filter"], s["controller"], "disturbance"
    return {"time"} | {f"{P}.{k}" for k in STATES} | {f"{F}.{k}" for k in STATES} \
        | {f"{F}.{p}_{k}" for k in STATES for p in ("var", "innov", "nis")} \
        | {f"{T}.{r}" for r in REFERENCES} | {f"{C}.{u}" for u in CONTROLS} | {f"{C}.phi_d", f"{C}.theta_d"} \
        | {f"{P}.rotor_speed_{i}" for i in range(1, 5)} \
        | {f"{D}.{p}{k}" for p in ("w_", "v_") for k in STATES} | {f"{D}.d_{a}" for a in AXES}


def _rotor_limit(out: Path, plant: str):
    """The plant's omega_max from the run's manifest.json (None: none recorded or no limit)."""
    import json
    try:
        m = json.loads((Path(out) / "manifest.json").read_text())
        v = float(m["components"][plant]["parameters"]["omega_max"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return v if v > 0 else None


def make_plots(csv_path: Path, out_dir: Path, scenario=None, figure_format: str | None = None) -> list[str]:
    """Figure files of a results CSV (read decimated: flat memory for any run length)."""
    from quadrotor_cosim.system.engine.results import read_csv_columns
    s = settings(getattr(scenario, "metrics", None))
    columns, data = read_csv_columns(csv_path, wanted_columns(s))
    return plot_data(columns, data, out_dir, scenario, figure_format,
                     rotor_limit=_rotor_limit(Path(csv_path).parent, s["plant"]))


def plot_data(columns: list[str], data, out_dir: Path, scenario=None, figure_format: str | None = None,
              only=FIGURES, transient: float | None = None, rotor_limit: float | None = None) -> list[str]:
    """Figure files of rows in memory (``data``: rows x ``columns``, time first); ``only``: which
    of FIGURES to draw; ``transient``: the time marked on the time plots (default the scenario's
    metrics.transient); ``rotor_limit``: omega_max drawn on the rotor speeds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    s = settings(getattr(scenario, "metrics", None))
    P, T, F, C = s["plant"], s["trajectory"], s["filter"], s["controller"]
    transient = s.get("transient") if transient is None else transient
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

    def mark(axes):
        if transient and t.size and t[0] < transient < t[-1]:
            for ax in np.ravel(axes):
                ax.axvline(transient, color="0.4", lw=0.8, ls="-.", label="end of transient")

    if "path3d" in only and has(f"{P}.x", f"{P}.y", f"{P}.z"):
        fig = plt.figure(figsize=(6.5, 5.5))
        ax = fig.add_subplot(projection="3d")
        px, py, pz = data[:, col[f"{P}.x"]], data[:, col[f"{P}.y"]], data[:, col[f"{P}.z"]]
        ax.plot(px, py, pz, lw=1.6, label="vehicle", zorder=2)
        if has(f"{T}.x_d", f"{T}.y_d", f"{T}.z_d"):
            ax.plot(data[:, col[f"{T}.x_d"]], data[:, col[f"{T}.y_d"]], data[:, col[f"{T}.z_d"]],
                    "--", color="tab:green", lw=1.0, label="reference")
        if has(f"{F}.x", f"{F}.y", f"{F}.z"):   # on top, in a colour of its own: it lies on the vehicle's path
            ax.plot(data[:, col[f"{F}.x"]], data[:, col[f"{F}.y"]], data[:, col[f"{F}.z"]],
                    "-", color="tab:red", lw=0.6, alpha=0.9, label="estimate", zorder=3)
        ax.scatter([px[0]], [py[0]], [pz[0]], marker="o", s=40, color="k", label=f"start (t = {t[0]:g} s)", zorder=4)
        ax.scatter([px[-1]], [py[-1]], [pz[-1]], marker="s", s=40, color="tab:purple",
                   label=f"end (t = {t[-1]:g} s)", zorder=4)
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
        mark(axes)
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
        mark(axes)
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
        mark(axes)
        what = "with the filter's posterior $\\pm\\sigma$, $\\pm 2\\sigma$ bands" if banded \
            else "(the filter declares no var_<state> outputs: no sigma bands)"
        fig.suptitle(f"estimation error, estimate - true, {what} {title}", y=0.995)
        fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="upper center", ncol=3, fontsize=8,
                   bbox_to_anchor=(0.5, 0.975), frameon=False)
        fig.tight_layout(rect=(0, 0, 1, 0.955))
        save(fig, "estimation_error")
    extra = dict(data=data, col=col, t=t, title=title, plt=plt, save=save, mark=mark, has=has,
                 names=(P, T, F, C), rotor_limit=rotor_limit)
    for key in ("attitude", "velocity", "rotors", "inputs", "innovations"):
        if key in only:
            globals()[f"_{key}"](**extra)
    return written


def _panels(plt, n: int, title: str, ncols: int = 1):
    rows = -(-n // ncols)
    fig, axes = plt.subplots(rows, ncols, figsize=(8 if ncols == 1 else 11, 1.9 * rows + 0.5), sharex=True,
                             squeeze=False)
    axes[0, 0].set_title(title)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.T.ravel()[:n] if ncols > 1 else axes[:, 0]


def _attitude(data, col, t, title, plt, save, mark, has, names, **_):
    P, T, _F, C = names
    rows = [(a, r) for a, r in (("phi", f"{C}.phi_d"), ("theta", f"{C}.theta_d"), ("psi", f"{T}.psi_d"))
            if has(f"{P}.{a}")]
    if not rows:
        return
    fig, axes = _panels(plt, len(rows), f"attitude against its reference (eq 31: phi_d, theta_d) {title}")
    for ax, (a, r) in zip(axes, rows):
        ax.plot(t, data[:, col[f"{P}.{a}"]], lw=0.9, label=f"${SYMBOL[a]}$ (true)")
        if r in col:
            ax.plot(t, data[:, col[r]], "--", lw=0.9, label=f"${SYMBOL[a]}_d$ (reference)")
        ax.set_ylabel(f"${SYMBOL[a]}$ [rad]")
        ax.grid(alpha=0.3)
    mark(axes)
    axes[0].legend(fontsize=7, loc="best")
    save(fig, "attitude")


def _velocity(data, col, t, title, plt, save, mark, has, names, **_):
    P, T, _F, _C = names
    rows = [(v, r) for v, r in (("vx", "vx_d"), ("vy", "vy_d"), ("vz", "vz_d"), ("psi_dot", "psi_dot_d"))
            if has(f"{P}.{v}")]
    if not rows:
        return
    fig, axes = _panels(plt, len(rows), f"velocity against the reference trajectory's {title}")
    for ax, (v, r) in zip(axes, rows):
        ax.plot(t, data[:, col[f"{P}.{v}"]], lw=0.9, label="true")
        if f"{T}.{r}" in col:
            ax.plot(t, data[:, col[f"{T}.{r}"]], "--", lw=0.9, label="reference")
        ax.set_ylabel(f"${SYMBOL[v]}$ [{STATE_UNIT[v]}]")
        ax.grid(alpha=0.3)
    mark(axes)
    axes[0].legend(fontsize=7, loc="best")
    save(fig, "velocity")


def _rotors(data, col, t, title, plt, save, mark, has, names, rotor_limit=None, **_):
    P = names[0]
    cols = [f"{P}.rotor_speed_{i}" for i in range(1, 5) if has(f"{P}.rotor_speed_{i}")]
    if not cols:
        return
    fig, axes = _panels(plt, 1, f"rotor speeds {title}")
    ax = axes[0]
    for i, c in enumerate(cols, start=1):
        ax.plot(t, data[:, col[c]], lw=0.8, label=f"rotor {i}")
    if rotor_limit:
        ax.axhline(rotor_limit, color="tab:red", lw=1.0, ls="--", label=f"limit omega_max = {rotor_limit:g} rad/s")
    else:
        ax.text(0.01, 0.03, "no limit (omega_max = 0)", transform=ax.transAxes, fontsize=7)
    ax.set_ylabel("rotor speed [rad/s]")
    ax.grid(alpha=0.3)
    mark(axes)
    ax.legend(fontsize=7, loc="best", ncol=3)
    save(fig, "rotor_speeds")


def _inputs(data, col, t, title, plt, save, mark, has, names, **_):
    D = "disturbance"
    groups = [("d (Sec 4.2 disturbance)", [f"{D}.d_{a}" for a in AXES]),
              ("w (process noise)", [f"{D}.w_{k}" for k in STATES]),
              ("v (measurement noise)", [f"{D}.v_{k}" for k in STATES])]
    groups = [(g, [c for c in cs if has(c)]) for g, cs in groups]
    groups = [(g, cs) for g, cs in groups if cs]
    if not groups:
        return
    fig, axes = _panels(plt, len(groups), f"disturbance and noise inputs {title}")
    for ax, (g, cs) in zip(axes, groups):
        for c in cs:
            ax.plot(t, data[:, col[c]], lw=0.4, label=c.split(".", 1)[1])
        ax.set_ylabel(f"{g}\n[state units]" if g[0] != "d" else "d [m/s2, rad/s2]", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="upper right", ncol=6)
    mark(axes)
    save(fig, "inputs")


def _innovations(data, col, t, title, plt, save, mark, has, names, **_):
    F = names[2]
    states = [k for k in STATES if has(f"{F}.innov_{k}")]
    if not states:
        return
    fig, axes = _panels(plt, len(states), f"innovations z - x- with +/- 2 sqrt(S) (S = innov / nis squared); "
                        f"NIS inside +/- 1.96 about 95 % of the time {title}", ncols=2)
    for ax, k in zip(axes, states):
        e = data[:, col[f"{F}.innov_{k}"]]
        ax.plot(t, e, lw=0.3, color="0.45", label="innovation")
        if has(f"{F}.nis_{k}"):
            nis = data[:, col[f"{F}.nis_{k}"]]
            with np.errstate(divide="ignore", invalid="ignore"):
                sd = np.where(nis != 0, np.abs(e / nis), np.nan)
            ax.plot(t, 2 * sd, color="tab:red", lw=0.8, label="+/- 2 sqrt(S)")
            ax.plot(t, -2 * sd, color="tab:red", lw=0.8)
            inside = float(np.mean(np.abs(nis) <= 1.96)) if len(nis) else float("nan")
            ax.text(0.01, 0.97, f"|NIS| <= 1.96: {100 * inside:.0f} %", transform=ax.transAxes, va="top",
                    fontsize=7, bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        ax.set_ylabel(f"$z_{{{SYMBOL[k]}}} - \\hat{{{SYMBOL[k]}}}^-$ [{STATE_UNIT[k]}]", fontsize=8)
        ax.grid(alpha=0.3)
    mark(axes)
    axes[0].legend(fontsize=7, loc="lower right")
    save(fig, "innovations")
