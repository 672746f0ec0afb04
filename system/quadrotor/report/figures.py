"""The report's figures, drawn at the size they are printed (6.5 in wide, text of 8-10 pt,
``DPI`` dots per inch):

* one per claim (``fig_claim_<id>.png``): each quantity's per-seed paired differences, their mean
  and 95 % interval in % of the reference side, and the claim's practical-equivalence margin as
  a band; for a claim tested on an aggregate, the aggregate first and the per-state (per-axis)
  rows beside it in grey;
* Fig 3 (``fig3_paths.png``): the estimated positions of both laws and the reference in 3D, the
  start and the end of each marked;
* the estimation errors behind Tables 3 and 4 (``fig_table3_errors.png``, ``fig_table4_errors.png``):
  estimate - truth of every state, KF and ASIF, with sqrt(R);
* Figs 4-6 style overlays of the two controllers (tracking errors, inputs).

All from the first seed's rows the runs kept (``traces``: {(scenario name, seed): api.Results}).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quadrotor_cosim.components.common.interface import STATE_NAMES as STATES
from quadrotor_cosim.components.common.interface import STATE_UNIT
from quadrotor_cosim.system.quadrotor import statistics as st

from .experiments import EXPERIMENTS, INPUTS, noise_sigma

DPI = 200
PNG = {"compress_level": 4}   # zlib level 4: about the size of the default 6, written faster
WIDTH = 6.5          # inches: a page's text width
FONT = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "xtick.labelsize": 8, "ytick.labelsize": 8,
        "legend.fontsize": 8}
FIGURE_RUNS = (("noise", "bioinspired"), ("noise", "conventional"),
               ("disturbance", "bioinspired"), ("disturbance", "conventional"),
               ("table3", "kf"), ("table3", "asif"), ("table4", "kf"), ("table4", "asif"))   # their rows are kept
COLOR = {"bioinspired": "tab:blue", "conventional": "tab:red", "kf": "tab:red", "asif": "tab:blue"}
VERDICT_COLOR = {st.REPRODUCED: "tab:green", st.PARTLY: "tab:olive", st.NOT_REPRODUCED: "tab:red",
                 st.INCONCLUSIVE: "0.4"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update(FONT)
    return plt


def figure_traces(seed: int) -> list[tuple[str, int]]:
    """(scenario name, seed) of the runs whose rows the figures draw."""
    return [(EXPERIMENTS[exp][var][:-5], seed) for exp, var in FIGURE_RUNS]


def trace_column(name: str) -> bool:
    """The columns the figures read (traces.npz keeps only these)."""
    comp, _, var = name.partition(".")
    return comp in ("plant", "trajectory") or (comp == "filter" and var in STATES) or \
        (comp == "controller" and var in INPUTS)


def _rows(e: dict) -> list[tuple[str, dict, bool]]:
    """(quantity, part, beside) in drawing order, top first."""
    rows = [(q, e, False) for q in e["quantities"]]
    if e.get("breakdown"):
        rows += [(q, e["breakdown"], True) for q in e["breakdown"]["quantities"]]
    return rows


def claim_figure(out: Path, e: dict) -> str:
    """One claim, one panel: per quantity the per-seed differences in % of the reference, their mean
    and 95 % interval, the margin as a band."""
    plt = _plt()
    rows = _rows(e)
    height = 0.95 + 0.24 * len(rows)
    fig, ax = plt.subplots(figsize=(WIDTH, height))
    longest = max(len(q) + (9 if beside else 0) for q, _, beside in rows)
    fig.subplots_adjust(left=min(0.5, 0.1 + 0.0085 * longest), right=0.97, top=1 - 0.32 / height, bottom=0.5 / height)
    band_y, band_w, dots_x, dots_y, dots_c, bars = [], [], [], [], [], {False: ([], [], [], []), True: ([], [], [], [])}
    for i, (q, part, beside) in enumerate(rows):
        y = len(rows) - 1 - i
        ref = part["reference"][q] or 1.0
        mv = 100 * part["margin_values"][q] / ref if math.isfinite(ref) else math.nan
        if math.isfinite(mv) and mv > 0:
            band_y.append(y)
            band_w.append(mv)
        ys = [100 * d / ref for d in part["differences"][q] if math.isfinite(d) and math.isfinite(ref)]
        dots_x += ys
        dots_y += [y] * len(ys)
        dots_c += ["0.6" if beside else "tab:blue"] * len(ys)
        m, ci = part["mean_difference"][q], part["ci95"][q]
        if ci is not None and math.isfinite(m) and all(math.isfinite(c) for c in ci):
            bx, by, lo, hi = bars[beside]
            bx.append(100 * m / ref)
            by.append(y)
            lo.append(100 * (m - ci[0]) / ref)
            hi.append(100 * (ci[1] - m) / ref)
        elif not ys:
            ax.text(0, y, "no number (diverged)", va="center", ha="center", fontsize=8, color="tab:red")
    if band_y:
        ax.barh(band_y, [2 * w for w in band_w], left=[-w for w in band_w], height=0.8, color="tab:green",
                alpha=0.15, lw=0)
    ax.scatter(dots_x, dots_y, s=4, c=dots_c, alpha=0.6, lw=0)
    for beside, (bx, by, lo, hi) in bars.items():
        if bx:
            ax.errorbar(bx, by, xerr=[lo, hi], fmt="|", color="0.35" if beside else "k", capsize=3, lw=1.2, ms=9)
    ax.axvline(0.0, color="0.3", lw=0.7)
    labels = [q + (" (beside)" if beside else "") for q, _, beside in rows]
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels(labels[::-1])
    ax.set_ylim(-0.7, len(rows) - 0.3)
    what = "ours − paper [% of the paper's number]" if e["kind"].startswith("magnitude") else \
        f"{e['sides'][0]} − {e['sides'][1]} [% of {e['sides'][1]}]"
    ax.set_xlabel(what)
    ax.grid(axis="x", alpha=0.3)
    ax.set_title(f"{e['id']}: {e['label']} (n = {e['n_seeds']} seeds; band: margin {e['margin']['text']})",
                 color=VERDICT_COLOR.get(e["verdict"], "k"), loc="left", fontsize=8.5)
    name = f"fig_claim_{e['id']}.png"
    fig.savefig(out / name, dpi=DPI, pil_kwargs=PNG)
    plt.close(fig)
    return name


def _cols(r) -> dict:
    return {c: r.data[:, i] for i, c in enumerate(r.columns)}


def _run(traces: dict, exp: str, var: str, seed: int):
    r = traces.get((EXPERIMENTS[exp][var][:-5], seed))
    return None if r is None else _cols(r)


def fig3_paths(out: Path, seed: int, traces: dict) -> str | None:
    """Fig 3: the estimated 3D positions of both laws under noise and the reference."""
    b, c = _run(traces, "noise", "bioinspired", seed), _run(traces, "noise", "conventional", seed)
    if b is None or c is None:
        return None
    plt = _plt()
    fig = plt.figure(figsize=(WIDTH, 5.6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(b["trajectory.x_d"], b["trajectory.y_d"], b["trajectory.z_d"], "k--", lw=0.9, label="reference")
    for law, d in (("bioinspired", b), ("conventional", c)):
        ax.plot(d["filter.x"], d["filter.y"], d["filter.z"], lw=1.0, color=COLOR[law], label=f"{law} (estimate)")
        ax.scatter(d["filter.x"][-1:], d["filter.y"][-1:], d["filter.z"][-1:], marker="s", s=28, color=COLOR[law])
    start = ", ".join(f"{v:.0f}" if round(v) != 0 else "0" for v in (b["plant.x"][0], b["plant.y"][0], b["plant.z"][0]))
    ax.scatter(b["filter.x"][:1], b["filter.y"][:1], b["filter.z"][:1], marker="o", s=36, color="k",
               label=f"start, t = 0 ({start}) m")
    ax.scatter(b["trajectory.x_d"][:1], b["trajectory.y_d"][:1], b["trajectory.z_d"][:1], marker="^", s=36,
               color="k", label="reference at t = 0")
    ax.scatter([], [], [], marker="s", s=28, color="0.4", label=f"end, t = {b['time'][-1]:.0f} s")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_aspect("equal")
    ax.set_title(f"Fig 3: position estimates in 3D, both laws, noise of Sec 4.1 (seed {seed})")
    ax.legend(loc="upper left", fontsize=7.5)
    fig.tight_layout()
    fig.savefig(out / "fig3_paths.png", dpi=DPI, pil_kwargs=PNG)
    plt.close(fig)
    return "fig3_paths.png"


EVERY = 2   # the estimation-error figures draw every 2nd step (half the drawing time; the RMSE uses all)


def estimate_figure(out: Path, seed: int, traces: dict, exp: str, title: str) -> str | None:
    """Estimate - truth of every state, KF and ASIF (variable boundary), with +/- sqrt(R)."""
    runs = {f: _run(traces, exp, f, seed) for f in ("kf", "asif")}
    if any(r is None for r in runs.values()):
        return None
    sigma = noise_sigma(EXPERIMENTS[exp]["kf"])
    plt = _plt()
    fig, axes = plt.subplots(6, 2, figsize=(WIDTH, 8.6), sharex=True)
    for ax, s in zip(axes.T.ravel(), STATES):   # left: positions and velocities, right: angles and rates
        rmse = {}
        for f in ("kf", "asif"):
            d = runs[f]
            err = d[f"filter.{s}"] - d[f"plant.{s}"]
            rmse[f] = float(np.sqrt(np.mean(err ** 2)))
            ax.plot(d["time"][::EVERY], err[::EVERY], lw=0.35, color=COLOR[f],
                    label="KF" if f == "kf" else "ASIF (variable boundary)")
        for k in (-1, 1):
            ax.axhline(k * sigma[s], color="k", lw=0.6, ls="--")
        ax.set_ylabel(f"{s} [{STATE_UNIT[s]}]", fontsize=8)
        ax.set_title(f"RMSE ×1e-4: KF {rmse['kf'] / 1e-4:.3g}, ASIF {rmse['asif'] / 1e-4:.3g}", fontsize=7.5, pad=2)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"{title}: estimate − truth, seed {seed} (every {EVERY}nd step drawn; RMSE of every step); "
                 "dashed ±sqrt(R)", fontsize=9)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="upper center", ncol=2, bbox_to_anchor=(0.5, 0.975),
               frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.955))
    name = f"fig_{exp}_errors.png"
    fig.savefig(out / name, dpi=DPI, pil_kwargs=PNG)
    plt.close(fig)
    return name


def _overlay(out: Path, name: str, title: str, b: dict, c: dict, series) -> str:
    plt = _plt()
    fig, axes = plt.subplots(len(series), 1, figsize=(WIDTH, 1.55 * len(series) + 0.6), sharex=True)
    for ax, (label, key) in zip(axes, series):
        for law, d in (("conventional", c), ("bioinspired", b)):
            ax.plot(d["time"], key(d), lw=0.6 if law == "conventional" else 0.9, color=COLOR[law], label=law)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out / name, dpi=DPI, pil_kwargs=PNG)
    plt.close(fig)
    return name


def comparison_figures(out: Path, seed: int, traces: dict) -> list[str]:
    """Figs 4, 5 and 6 style overlays of the two controllers, one seed (the first)."""
    made = []
    b, c = _run(traces, "noise", "bioinspired", seed), _run(traces, "noise", "conventional", seed)
    if b is not None and c is not None:
        units = ("N", "N.m", "N.m", "N.m")
        made.append(_overlay(out, "fig5_controls_noise.png", f"Control inputs under noise (paper Fig 5), seed {seed}",
                             b, c, [(f"{u} [{un}]", lambda d, u=u: d[f"controller.{u}"]) for u, un in zip(INPUTS, units)]))
    for exp, title, name in (("noise", "Tracking error under noise (paper Fig 4)", "fig4_tracking_noise.png"),
                             ("disturbance", "Tracking error under disturbances (paper Fig 6)",
                              "fig6_tracking_disturbance.png")):
        b, c = _run(traces, exp, "bioinspired", seed), _run(traces, exp, "conventional", seed)
        if b is None or c is None:
            continue
        made.append(_overlay(out, name, f"{title}, seed {seed}: reference − true", b, c,
                             [(f"e_{a} [{'rad' if a == 'psi' else 'm'}]",
                               lambda d, a=a, r=r: d[f"trajectory.{r}"] - d[f"plant.{a}"])
                              for a, r in (("x", "x_d"), ("y", "y_d"), ("z", "z_d"), ("psi", "psi_d"))]))
    return made


FIGURE_WORKERS = 2   # processes drawing the figures (matplotlib is single-threaded; the report's runs are done)


_TRACES: dict = {}   # the rows the figures draw, set before the workers fork (shared, not pickled)


_TRACES_ARG = "<the traces>"   # stands for _TRACES in a job's arguments


def _draw(job):
    fn, args = job
    return fn(*[_TRACES if isinstance(a, str) and a == _TRACES_ARG else a for a in args])


def _map(jobs: list) -> list:
    """The figure jobs drawn in FIGURE_WORKERS forked processes where the platform forks, else here."""
    import multiprocessing
    if FIGURE_WORKERS < 2 or "fork" not in multiprocessing.get_all_start_methods() or len(jobs) < 4:
        return [_draw(j) for j in jobs]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(FIGURE_WORKERS, mp_context=multiprocessing.get_context("fork")) as ex:
        return list(ex.map(_draw, jobs))


def all_figures(out: Path, stats: list[dict], seed: int, traces: dict) -> dict:
    """Every figure of the report: {"claims": {id: file}, "overlays": [files in the Figures section]}."""
    _TRACES.clear()
    _TRACES.update({k: v for k, v in traces.items() if k[1] == seed})
    tr = _TRACES_ARG
    jobs = [(estimate_figure, (out, seed, tr, "table3", "Table 3, noise only")),   # the costly ones first
            (estimate_figure, (out, seed, tr, "table4", "Table 4, disturbances ×4")),
            (fig3_paths, (out, seed, tr)),
            (comparison_figures, (out, seed, tr))] + [(claim_figure, (out, e)) for e in stats]
    try:
        done = _map(jobs)
    finally:
        _TRACES.clear()
    overlays = [f for f in (done[2], done[0], done[1]) if f] + done[3]
    return {"claims": {e["id"]: f for e, f in zip(stats, done[4:])}, "overlays": overlays}
