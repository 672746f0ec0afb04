"""The paper's experiments on external vehicles: RotorPy's multirotors as the plant (issue 27).

``python system/vehicles.py`` runs, on the ensemble driver, the main job (helix, noise, ASIF),
the disturbance scenario (Sec 4.2) and the KF estimation scenario on RotorPy's model of Table 1's
vehicle, the AscTec Hummingbird and the Crazyflie 2.0, each with aerodynamics and motor dynamics
on and off, the controller with Table 1's vehicle model (the scenario swaps the plant, nothing
else) and with the vehicle's own (scenarios/vehicles/<vehicle>.toml); the same seeds on our plant
give paired differences. A motor-lag sweep finds the lag at which Table 2's gains stop flying.
Writes DIR/vehicles.md, its figures and DIR/runs.json (every run's metrics: ``--from-runs``
writes the text again without running).

A run *flies* when it stays inside the scenario's bounds to its stop time and its position
RMSE after the transient is below FLIES_RMSE_M (our rule, not the paper's).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from quadrotor_cosim.system.quadrotor import statistics

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
OVERLAYS = SCENARIOS / "vehicles"
PLANT_FMU = "RotorPyQuadrotor"
FLIES_RMSE_M = 0.5           # m: "flies" needs the position RMSE after the transient below this (ours; helix radius 8 m)
VEHICLES = {"paper_plus": "Table 1 vehicle (+)", "hummingbird": "Hummingbird", "crazyflie": "Crazyflie 2.0"}
SHORT = {"paper_plus": "Table 1", "hummingbird": "Hummingbird", "crazyflie": "Crazyflie"}   # figure labels
CONFIGS = {                   # plant configuration -> (aero, motor_dynamics)
    "ideal": (False, False),
    "aero": (True, False),
    "motor": (False, True),
    "full": (True, True),
}
SCENARIO_FILES = {            # the experiments (scenario files under scenarios/)
    "main": "default.toml",                          # helix, noise, bioinspired + ASIF (Figs 3-5, Table 3 ASIF)
    "disturbance": "helix_disturbance_bioinspired.toml",   # Sec 4.2 disturbances (Fig 6)
    "kf": "estimation_nominal_kf.toml",              # Table 3's KF side
}
CONTROLLER_MODELS = ("table1", "vehicle")   # the controller's vehicle model: Table 1's, or the vehicle's overlay
LAGS_MS = (0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 72.0, 100.0)   # the motor-lag sweep (0: no lag)
LAG_VEHICLES = ("paper_plus", "crazyflie")
LAG_SEEDS = 3                 # the lag sweep runs on the first seeds only (its answer is a threshold)
METRICS = {   # column -> (label, unit)
    "tracking": ("position tracking RMSE after the transient", "m"),
    "est_position": ("estimation RMSE of x, y, z", "m"),
    "est_rates": ("estimation RMSE of the Euler-angle rates", "rad/s"),
}


@dataclass(frozen=True)
class Cell:
    """One configuration of the study, run once per seed."""

    experiment: str            # key of SCENARIO_FILES
    vehicle: str               # "ours" (our plant) or a RotorPy vehicle
    config: str = ""           # key of CONFIGS ("" for our plant)
    controller: str = "table1"
    tau_m_ms: Optional[float] = None   # lag sweep: the motor time constant

    @property
    def name(self) -> str:
        parts = [self.experiment, self.vehicle] + ([self.config, self.controller] if self.vehicle != "ours" else [])
        if self.tau_m_ms is not None:
            parts.append(f"lag{self.tau_m_ms:g}ms")
        return "/".join(parts)


@dataclass
class Plan:
    seeds: list
    stop_time: float
    cells: list = field(default_factory=list)


def overlay(vehicle: str) -> dict:
    """The controller's model of a vehicle: [parameters.controller] of its shipped overlay."""
    data = tomllib.loads((OVERLAYS / f"{vehicle}.toml").read_text(encoding="utf-8"))
    return dict(data["parameters"]["controller"])


def overrides(cell: Cell) -> dict:
    """The scenario overrides of a cell (TOML shape)."""
    if cell.vehicle == "ours":
        return {}
    aero, motor = CONFIGS[cell.config]
    plant = {"vehicle": cell.vehicle, "aero": aero, "motor_dynamics": motor}
    if cell.tau_m_ms is not None:
        plant["motor_dynamics"] = cell.tau_m_ms > 0.0
        if cell.tau_m_ms > 0.0:
            plant["tau_m"] = cell.tau_m_ms / 1000.0
    params = {"plant": plant}
    if cell.controller == "vehicle":
        params["controller"] = overlay(cell.vehicle)
    return {"components": {"plant": {"fmu": PLANT_FMU}}, "parameters": params}


def plan(seeds, stop_time: float, vehicles=tuple(VEHICLES), lags=LAGS_MS) -> Plan:
    """The study's cells: on the main job every vehicle with everything off and on under both
    controller models, aero alone and motor lag alone under the vehicle's model; the disturbance
    and KF scenarios with everything on and the vehicle's model; our plant on every experiment;
    the lag sweep (aero on, the vehicle's model, tau_m swept) on the first LAG_SEEDS seeds."""
    p = Plan(list(seeds), float(stop_time))
    for exp in SCENARIO_FILES:
        p.cells.append(Cell(exp, "ours"))
    for v in vehicles:
        for config in CONFIGS:
            for ctl in CONTROLLER_MODELS if config in ("ideal", "full") else ("vehicle",):
                p.cells.append(Cell("main", v, config, ctl))
        for exp in ("disturbance", "kf"):
            p.cells.append(Cell(exp, v, "full", "vehicle"))
    for v in LAG_VEHICLES:
        if v in vehicles:
            for lag in lags:
                p.cells.append(Cell("main", v, "full", "vehicle", lag))
    return p


def seeds_of(p: Plan, cell: Cell) -> list:
    return p.seeds[:LAG_SEEDS] if cell.tau_m_ms is not None else p.seeds


# ----------------------------------------------------------------------------- running
def _summary(flat: Optional[dict]) -> dict:
    """The study's numbers of one run from its flat metrics (statistics._flat)."""
    if flat is None:
        return {"completed": 0.0, "failure": "did not run"}
    out = {k: flat[k] for k in ("completed", "failure", "failed_at_s") if k in flat}
    r = [flat.get(f"tracking_rmse_after_transient.{a}") for a in ("x", "y", "z")]
    if all(isinstance(x, float) for x in r):
        out["tracking"] = math.sqrt(sum(x * x for x in r))
    e = [flat.get(f"estimation_rmse.{a}") for a in ("x", "y", "z")]
    if all(isinstance(x, float) for x in e):
        out["est_position"] = math.sqrt(sum(x * x for x in e))
    e = [flat.get(f"estimation_rmse.{a}") for a in ("phi_dot", "theta_dot", "psi_dot")]
    if all(isinstance(x, float) for x in e):
        out["est_rates"] = math.sqrt(sum(x * x for x in e))
    out["cpu_s"] = flat.get("cpu_s")
    out["steps"] = flat.get("steps")
    return out


def run(p: Plan, workers: int = 2, scheduler: Optional[str] = None, progress: bool = True) -> dict:
    """Every cell once per seed on one Pool. Returns the saved form: {"seeds", "stop_time",
    "runs": {cell name: {seed: summary}}, "wall_s", "where", "cells": [cell fields]}."""
    from quadrotor_cosim.system.api import LOADER, native_available
    from quadrotor_cosim.system.engine.ensemble import Pool, RunSpec, split_overrides
    from quadrotor_cosim.system.project import check_run
    native = 2 if native_available() else False
    specs = []
    for cell in p.cells:
        scenario = str(SCENARIOS / SCENARIO_FILES[cell.experiment])
        structure, params, _, _ = split_overrides(overrides(cell))
        structure["native"] = native
        check_run(scenario, structure, params)       # bad input: before anything runs
        for seed in seeds_of(p, cell):
            specs.append(RunSpec(run_id=f"{cell.name}/seed_{seed}", scenario=scenario, structure=structure,
                                 parameters=params, seed=seed, stop_time=p.stop_time, tag=(cell.name, seed)))
    runs: dict = {c.name: {} for c in p.cells}
    bar = None
    if progress:
        import sys
        from tqdm import tqdm
        bar = tqdm(total=len(specs), unit="run", desc="vehicles", file=sys.stderr, mininterval=1.0)

    def finish(res):
        name, seed = res["tag"]
        flat = statistics._flat(res) if (res.get("info") or res.get("status") == "ok") else None
        s = _summary(flat)
        if flat is None:
            s["failure"] = str(res.get("error", "did not run")).splitlines()[0][:300]
        runs[name][str(seed)] = s
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    try:
        with Pool(workers, scheduler) as pool:
            finished = pool.run(specs, LOADER, finish)
            where = pool.describe()
    finally:
        if bar is not None:
            bar.close()
    if not finished:
        raise KeyboardInterrupt("the study's runs were stopped")
    blocks = "native FMI 2.0 builds" if native else "Python FMUs"
    return {"seeds": p.seeds, "stop_time": p.stop_time, "runs": runs, "wall_s": time.perf_counter() - t0,
            "where": f"{blocks} (the RotorPy plant: its Python FMU) in {where}",
            "cells": [c.__dict__ for c in p.cells]}


# ----------------------------------------------------------------------------- the numbers
def flies(s: dict) -> bool:
    return s.get("completed") == 1.0 and s.get("tracking", math.inf) < FLIES_RMSE_M


def cell_stats(saved: dict, cell: Cell, metric: str) -> dict:
    """Mean and interval of a metric over the completed seeds of a cell, and its paired
    difference against our plant on the same seeds (both completed)."""
    mine = saved["runs"].get(cell.name, {})
    seeds = [str(s) for s in saved["seeds"] if str(s) in mine]
    base = saved["runs"].get(Cell(cell.experiment, "ours").name, {})
    a = [mine[s][metric] for s in seeds if s in mine and mine[s].get("completed") == 1.0 and metric in mine[s]]
    pairs = [(mine[s][metric], base[s][metric]) for s in seeds
             if s in mine and s in base and mine[s].get("completed") == 1.0 and base[s].get("completed") == 1.0
             and metric in mine[s] and metric in base[s]]
    out = {"n": len(a), "runs": sum(1 for s in seeds if s in mine), "mean": statistics.mean_ci(a)}
    out["flies"] = sum(1 for s in seeds if s in mine and flies(mine[s]))
    if pairs:
        out["paired"] = statistics.paired([x for x, _ in pairs], [y for _, y in pairs])
    return out


def _fmt(x: Optional[float], digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


def _mean_text(m: dict) -> str:
    if m["n"] == 0 or not math.isfinite(m["mean"]):
        return "–"
    if m["half_width"] is None:
        return _fmt(m["mean"])
    return f"{_fmt(m['mean'])} ± {_fmt(m['half_width'], 2)}"


def _paired_text(st: dict) -> str:
    p = st.get("paired")
    if not p or not math.isfinite(p["mean_difference"]):
        return "–"
    if p["ci95"] is None:
        return f"{p['mean_difference']:+.3g} (1 seed)"
    lo, hi = p["ci95"]
    return f"{p['mean_difference']:+.3g} [{lo:+.3g}, {hi:+.3g}]"


def _failures(saved: dict, cell: Cell) -> str:
    """How the runs that did not complete ended: the earliest stop time and its reason."""
    rows = [s for s in saved["runs"].get(cell.name, {}).values() if s.get("completed") != 1.0]
    if not rows:
        return ""
    first = min(rows, key=lambda s: s.get("failed_at_s", math.inf) if math.isfinite(s.get("failed_at_s", math.nan))
                else math.inf)
    at = first.get("failed_at_s")
    reason = str(first.get("failure", ""))
    short = reason.split(":")[-1].strip()[:90] if reason else "incomplete"
    return f"{len(rows)} stopped (first at t = {_fmt(at, 3)} s: {short})" if at is not None and math.isfinite(at) \
        else f"{len(rows)} stopped ({short})"


def lag_limit(saved: dict, vehicle: str, lags=LAGS_MS) -> tuple:
    """(largest lag at which every seed flies, smallest lag at which one does not) in ms; None
    where the sweep has no such lag."""
    ok, bad = None, None
    for lag in sorted(lags):
        cell = Cell("main", vehicle, "full", "vehicle", lag)
        rows = saved["runs"].get(cell.name, {})
        if not rows:
            continue
        if all(flies(s) for s in rows.values()):
            if bad is None:
                ok = lag
        elif bad is None:
            bad = lag
    return ok, bad


# ----------------------------------------------------------------------------- the section
def _vehicle_table() -> list[str]:
    from quadrotor_cosim.components.rotorpy_plant.model import hover_speed, vehicle_params
    lines = ["| vehicle | layout | m [kg] | Ixx, Iyy, Izz [kg m²] | k_eta [N s²] | k_m [N m s²] | tau_m [ms] "
             "| rotor limit [rad/s] | hover [rad/s] | rotor drag k_d, k_z [kg/rad] | parasitic c_D [N/(m/s)²] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for v, label in VEHICLES.items():
        p = vehicle_params(v)
        r1 = [abs(float(c)) for c in p["rotor_pos"]["r1"][:2]]
        layout = "X" if min(r1) > 1e-9 else "+"
        wmax = p["rotor_speed_max"]
        lines.append(f"| {label} | {layout} | {p['mass']:g} | {p['Ixx']:.3g}, {p['Iyy']:.3g}, {p['Izz']:.3g} "
                     f"| {p['k_eta']:.3g} | {p['k_m']:.3g} | {1000 * p['tau_m']:g} "
                     f"| {'none' if math.isinf(wmax) else f'{wmax:g}'} | {hover_speed(p):.0f} "
                     f"| {p.get('k_d', 0):.3g}, {p.get('k_z', 0):.3g} | {p.get('c_Dx', 0):.3g}, {p.get('c_Dy', 0):.3g}, "
                     f"{p.get('c_Dz', 0):.3g} |")
    return lines


def _cells(saved: dict) -> list[Cell]:
    return [Cell(**c) for c in saved["cells"]]


def _metric_rows(saved: dict, cells: list[Cell]) -> list[str]:
    lines = ["| vehicle | aero | motor lag | controller's model | flies | "
             + " | ".join(f"{METRICS[m][0]} [{METRICS[m][1]}] (mean ± 95 % CI) | paired difference to our plant [95 % CI]"
                          for m in METRICS) + " | runs that stopped |",
             "|---|---|---|---|---|" + "---|---|" * len(METRICS) + "---|"]
    exp = cells[0].experiment if cells else "main"
    base = Cell(exp, "ours")
    n = len(saved["seeds"])
    cols = []
    for m in METRICS:
        st = cell_stats(saved, base, m)
        cols += [_mean_text(st["mean"]), "(baseline)"]
    lines.append(f"| our plant (`paper`, Table 1) | – | – | Table 1 | {cell_stats(saved, base, 'tracking')['flies']}/{n} | "
                 + " | ".join(cols) + f" | {_failures(saved, base)} |")
    for c in cells:
        aero, motor = CONFIGS[c.config]
        cols = []
        for m in METRICS:
            st = cell_stats(saved, c, m)
            cols += [_mean_text(st["mean"]), _paired_text(st)]
        lines.append(f"| {VEHICLES.get(c.vehicle, c.vehicle)} | {'on' if aero else 'off'} | {'on' if motor else 'off'} "
                     f"| {'Table 1' if c.controller == 'table1' else 'the vehicle'} "
                     f"| {cell_stats(saved, c, 'tracking')['flies']}/{n} | " + " | ".join(cols)
                     + f" | {_failures(saved, c)} |")
    return lines


def _lag_rows(saved: dict, vehicle: str) -> list[str]:
    lines = ["| motor time constant [ms] | flies | position tracking RMSE after the transient [m] | runs that stopped |",
             "|---|---|---|---|"]
    for c in _cells(saved):
        if c.vehicle == vehicle and c.tau_m_ms is not None:
            st = cell_stats(saved, c, "tracking")
            lag = "0 (no lag)" if c.tau_m_ms == 0 else f"{c.tau_m_ms:g}"
            lines.append(f"| {lag} | {st['flies']}/{st['runs']} | {_mean_text(st['mean'])} | {_failures(saved, c)} |")
    return lines


def figure_tracking(saved: dict, out: Path) -> Optional[str]:
    """Tracking RMSE of the main job per vehicle and configuration, both controller models."""
    cells = [c for c in _cells(saved) if c.experiment == "main" and c.vehicle != "ours" and c.tau_m_ms is None]
    if not cells:
        return None
    fig, ax = _axes((10, 4))
    labels, xs = [], 0
    for v in VEHICLES:
        for config in CONFIGS:
            for k, ctl in enumerate(CONTROLLER_MODELS):
                c = Cell("main", v, config, ctl)
                if c not in cells:
                    continue
                st = cell_stats(saved, c, "tracking")["mean"]
                if st["n"]:
                    ax.errorbar(xs + 0.2 * k, st["mean"], yerr=st["half_width"] or 0.0, fmt="o" if k else "s",
                                color=f"C{k}", label={0: "controller: Table 1 model", 1: "controller: the vehicle's model"}[k]
                                if xs == 0 else None, capsize=3)
                else:
                    ax.plot(xs + 0.2 * k, FLIES_RMSE_M * 4, "x", color=f"C{k}")
            labels.append(f"{SHORT[v]}\n{config}")
            xs += 1
    base = cell_stats(saved, Cell("main", "ours"), "tracking")["mean"]
    if base["n"]:
        ax.axhline(base["mean"], color="k", lw=0.8, ls="--", label="our plant")
    ax.axhline(FLIES_RMSE_M, color="r", lw=0.6, ls=":", label=f"'flies' limit {FLIES_RMSE_M} m")
    ax.set_yscale("log")
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, fontsize=7)
    return _finish(fig, ax, "Main job on RotorPy vehicles (x: no completed run)", out / "vehicles_tracking.png")


def _axes(size):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt.subplots(figsize=size)


def figure_lags(saved: dict, out: Path) -> Optional[str]:
    fig, ax = _axes((6, 3.5))
    drawn = False
    for k, v in enumerate(LAG_VEHICLES):
        pts = []
        for c in _cells(saved):
            if c.vehicle == v and c.tau_m_ms is not None:
                st = cell_stats(saved, c, "tracking")
                pts.append((max(c.tau_m_ms, 1.0), st["mean"]["mean"] if st["n"] == st["runs"] and st["n"] else math.nan))
        if pts:
            drawn = True
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=f"C{k}", label=VEHICLES[v])
            ax.plot([p[0] for p in pts if not math.isfinite(p[1])], [FLIES_RMSE_M * 4] * sum(1 for p in pts if not math.isfinite(p[1])),
                    "x", color=f"C{k}")
    if not drawn:
        import matplotlib.pyplot as plt
        plt.close(fig)
        return None
    ax.axhline(FLIES_RMSE_M, color="r", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("motor time constant [ms] (no lag drawn at 1 ms)")
    return _finish(fig, ax, "Table 2 gains against motor lag (aero on; x: a seed stopped)",
                   out / "vehicles_motor_lag.png")


def _finish(fig, ax, title: str, path: Path) -> str:
    """Label, save (through a temporary file: a figure is never half written) and close."""
    import matplotlib.pyplot as plt
    ax.set_ylabel("position RMSE after the transient [m]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=150)
    tmp.replace(path)
    plt.close(fig)
    return path.name


def markdown(saved: dict, out: Path, command: str, tuning: Optional[str] = None) -> str:
    """The section's text from the saved runs (numbers and figures; what they mean is in
    docs/vendor_plant.md)."""
    cells = _cells(saved)
    seeds = saved["seeds"]
    rp_runs = [s for c in cells if c.vehicle != "ours" for s in saved["runs"].get(c.name, {}).values()]
    cpu = sum(s.get("cpu_s") or 0.0 for s in rp_runs)
    steps = sum(s.get("steps") or 0 for s in rp_runs)
    our_runs = [s for c in cells if c.vehicle == "ours" for s in saved["runs"].get(c.name, {}).values()]
    our_cpu = sum(s.get("cpu_s") or 0.0 for s in our_runs)
    our_steps = sum(s.get("steps") or 0 for s in our_runs)
    L = ["# The paper's experiments on external vehicles: RotorPy's multirotors", "",
         f"Generated by `{command}` (system/quadrotor/vehicles.py); what the numbers mean, and the plant's "
         "contract and conversions: docs/vendor_plant.md. Do not edit: run the command again.", "",
         f"Every configuration ran on the seeds {', '.join(map(str, seeds))} for {saved['stop_time']:g} s "
         f"(the transient ends at 10 s, the RMSEs after it cover the remaining {saved['stop_time'] - 10:g} s), "
         f"with {saved['where']}. {len(rp_runs)} runs on RotorPy took {cpu:.0f} s of CPU for {steps} steps "
         f"({1000 * cpu / steps if steps else math.nan:.2f} ms per 0.01 s step, the whole loop), {len(our_runs)} on our "
         f"plant {our_cpu:.1f} s for {our_steps} steps ({1000 * our_cpu / our_steps if our_steps else math.nan:.3f} ms per "
         f"step); the study took {saved['wall_s']:.0f} s of wall time.", "",
         f"A run **flies** when it stays inside the scenario's bounds to its stop time and its position RMSE after "
         f"the transient is below {FLIES_RMSE_M} m (our rule). Paired differences are RotorPy minus our plant on "
         "the same seed (the same noise), over the seeds where both completed; 95 % Student t intervals.", "",
         "## The vehicles", ""] + _vehicle_table() + [
         "", "Table 1's vehicle has no aerodynamic coefficients of RotorPy's kind (Table 1 gives only the linear "
         "drag of eq 8): the Hummingbird's stand in, and its motor time constant (docs/vendor_plant.md).", ""]
    for exp, title in (("main", "Main job: helix under noise, bioinspired BSMC + ASIF"),
                       ("disturbance", "Disturbance scenario (Sec 4.2), bioinspired BSMC + ASIF"),
                       ("kf", "Estimation with the Kalman filter (Table 3's KF side)")):
        sel = [c for c in cells if c.experiment == exp and c.vehicle != "ours" and c.tau_m_ms is None]
        if not sel:
            continue
        L += [f"## {title}", "", f"Scenario `scenarios/{SCENARIO_FILES[exp]}`, plant swapped as listed.", ""]
        L += _metric_rows(saved, sel) + [""]
    fig = figure_tracking(saved, out)
    if fig:
        L += [f"![tracking on the RotorPy vehicles]({fig})", ""]
    if any(c.tau_m_ms is not None for c in cells):
        L += ["## Motor lag: where Table 2's gains stop flying", "",
              "The main job, aerodynamics on, the controller's model set from the vehicle, RotorPy's first-order "
              f"motor lag swept (`tau_m`), on the first {LAG_SEEDS} seeds.", ""]
        for v in LAG_VEHICLES:
            if not any(c.vehicle == v and c.tau_m_ms is not None for c in cells):
                continue
            ok, bad = lag_limit(saved, v, [c.tau_m_ms for c in cells if c.vehicle == v and c.tau_m_ms is not None])
            if bad is None:
                verdict = f"every seed flies at every lag of the sweep (up to {ok:g} ms)"
            elif ok is None:
                verdict = f"not every seed flies even at {bad:g} ms"
            else:
                verdict = f"every seed flies up to {ok:g} ms; from {bad:g} ms on, not every seed does"
            L += [f"### {VEHICLES[v]}: {verdict}", ""] + _lag_rows(saved, v) + [""]
        fig = figure_lags(saved, out)
        if fig:
            L += [f"![motor lag sweep]({fig})", ""]
    L += ["## Gains retuned per vehicle", ""]
    L += [tuning] if tuning else [
        "Not part of this run: `python system/tune.py scenarios/tuning/crazyflie.toml --out out/tuning/crazyflie` "
        "tunes Table 2's gains on the Crazyflie with the default study's budget, validated on held-out seeds; "
        "`python system/vehicles.py --from-runs DIR --tuning out/tuning/crazyflie` adds its validation here."]
    return "\n".join(L) + "\n"


def tuning_text(folder: Path) -> str:
    """A tuning folder (system/tune.py's output) as this section's subsection: the tuned and the
    baseline gains on the held-out seeds, from validation.csv and validation.md."""
    import csv
    folder = Path(folder)
    rows = list(csv.DictReader((folder / "validation.csv").open(encoding="utf-8")))
    head = (folder / "validation.md").read_text(encoding="utf-8")
    values = next((ln for ln in head.splitlines() if ln.startswith("Tuned values:")), "")
    title = next((ln[3:] for ln in head.splitlines() if ln.startswith("## ")), "Validation")
    with (folder / "evaluations.csv").open(encoding="utf-8") as fh:
        evaluations = sum(1 for _ in fh) - 1
    L = [f"### Retuned: {title[0].lower() + title[1:]}", "", f"{evaluations} candidates, each run on the spec's tuning "
         f"seeds (its budget); the best and the baseline on the held-out seeds {', '.join(sorted({r['seed'] for r in rows}))}:",
         "",
         "| gains | flies | position tracking RMSE after the transient [m] | torque total variation [N m] | "
         "peak tilt [rad] | first failure |", "|---|---|---|---|---|---|"]
    for cand, label in (("baseline", "Table 2 (the spec's baseline)"), ("tuned", "tuned")):
        mine = [r for r in rows if r["candidate"] == cand and r["scenario"] == "base"]
        ok = [r for r in mine if r["status"] == "ok"]

        def col(key):
            return _mean_text(statistics.mean_ci([float(r[key]) for r in ok if r[key] not in ("", None)]))
        fly = sum(1 for r in ok if float(r["tracking_position_rmse_after_transient_m"]) < FLIES_RMSE_M)
        bad = next((r["error"][:120] for r in mine if r["status"] != "ok"), "")
        L.append(f"| {label} | {fly}/{len(mine)} | {col('tracking_position_rmse_after_transient_m')} | "
                 f"{col('torque_total_variation')} | {col('peak_tilt_rad')} | {bad} |")
    return "\n".join(L + ["", values, ""]).strip()


def write(saved: dict, out: Path, command: str, tuning_dir: Optional[Path] = None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    runs = out / "runs.json"
    tmp = runs.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(saved, indent=1, sort_keys=True) + "\n")
    tmp.replace(runs)
    text = markdown(saved, out, command, tuning_text(tuning_dir) if tuning_dir else None)
    md = out / "vehicles.md"
    tmp = md.with_suffix(".md.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(md)
    return md


def report_lines(folder: Path) -> list[str]:
    """The main report's section: the main job with aero and motor lag on, per vehicle and
    controller model, from FOLDER/runs.json, and a link to FOLDER/vehicles.md."""
    L = ["## External vehicles: RotorPy's multirotors", ""]
    try:
        saved = json.loads((Path(folder) / "runs.json").read_text())
    except (OSError, ValueError):
        return L + ["Not made beside this report: `python system/vehicles.py --out DIR/vehicles` (DIR: this "
                    "report's folder) runs the paper's experiments on RotorPy's vehicles (docs/vendor_plant.md)."]
    n = len(saved["seeds"])
    base = cell_stats(saved, Cell("main", "ours"), "tracking")
    L += [f"The main job on RotorPy's vehicles with aerodynamics and motor lag on, seeds 1..{n}, "
          f"{saved['stop_time']:g} s (all experiments, the lag sweep and the retuned Crazyflie: "
          "[vehicles/vehicles.md](vehicles/vehicles.md)). Our plant: "
          f"{_mean_text(base['mean'])} m.", "",
          "| vehicle | controller's model | flies | position RMSE after the transient [m] | paired difference to our plant |",
          "|---|---|---|---|---|"]
    for v in VEHICLES:
        for ctl in CONTROLLER_MODELS:
            cell = Cell("main", v, "full", ctl)
            if cell.name not in saved["runs"]:
                continue
            st = cell_stats(saved, cell, "tracking")
            L.append(f"| {VEHICLES[v]} | {'Table 1' if ctl == 'table1' else 'the vehicle'} | {st['flies']}/{n} | "
                     f"{_mean_text(st['mean'])} | {_paired_text(st)} |")
    return L
